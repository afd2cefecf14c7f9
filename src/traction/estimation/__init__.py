"""Contact-angle estimation: closed-form kinematics, pair estimators, smoothing, CSV logs.

Pair (two-wheel) estimators are plugins registered in :data:`PAIR_ESTIMATORS`; third-party ones
load from the ``traction.pair_estimators`` entry-point group or from ``module:Class`` strings.
"""

from ..registry import Registry
from .base import PairEstimator
from .ekf import ContactEKF
from .ekf_paper import PaperEKF
from .flat import FlatEstimator
from .kalman import KalmanPairEstimator
from .kinematic import KinematicEstimator
from .kinematics import KinematicSolution, KinematicStatus, contact_angles, contact_angles_acos
from .log import PairEstimates, PairLog, read_log_csv
from .smoother import rts_smooth
from .types import EstimateStatus, PairEstimate, PairMeasurement, SensorNoise

__all__ = [
    "PAIR_ESTIMATORS",
    "ContactEKF",
    "EstimateStatus",
    "FlatEstimator",
    "KalmanPairEstimator",
    "KinematicEstimator",
    "KinematicSolution",
    "KinematicStatus",
    "PairEstimate",
    "PairEstimates",
    "PairEstimator",
    "PairLog",
    "PairMeasurement",
    "PaperEKF",
    "SensorNoise",
    "contact_angles",
    "contact_angles_acos",
    "make_pair_estimator",
    "read_log_csv",
    "rts_smooth",
]

#: Two-wheel estimators by name.
PAIR_ESTIMATORS: Registry[PairEstimator] = Registry(
    "pair estimator",
    "traction.pair_estimators",
    PairEstimator,
    {
        "flat": FlatEstimator,
        "kinematic": KinematicEstimator,
        "ekf-paper": PaperEKF,
        "ekf": ContactEKF,
    },
)


def make_pair_estimator(
    name: str, wheelbase: float, noise: SensorNoise, **params: object
) -> PairEstimator:
    """Build the pair estimator ``name`` for a wheelbase [m] and sensor noise."""
    return PAIR_ESTIMATORS.make(name, wheelbase, noise, **params)
