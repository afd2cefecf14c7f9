"""Contact-angle estimation: closed-form kinematics, pair estimators, smoothing, CSV logs, and
the six-wheel rover estimators.

Two plugin families:

* :data:`ESTIMATORS` — six-wheel rover estimators (:class:`Estimator`), used by the trials;
  entry-point group ``traction.estimators``.
* :data:`PAIR_ESTIMATORS` — two-wheel estimators (:class:`PairEstimator`), used by
  ``traction estimate`` and inside the rover chain; entry-point group
  ``traction.pair_estimators``.

Both also accept ``"package.module:Class"`` strings, and suggest close matches for unknown names.
"""

from ..registry import Registry
from .base import PairEstimator
from .chain import ChainEstimator, EKFChain, EKFMapChain, KinematicChain, PaperEKFChain
from .ekf import ContactEKF
from .ekf_map import TerrainMapEKF
from .ekf_paper import PaperEKF
from .estimator import Estimator
from .flat import FlatEstimator
from .flat_rover import FlatRoverEstimator
from .gate import OutlierGate
from .kalman import KalmanPairEstimator
from .kinematic import KinematicEstimator
from .kinematics import KinematicSolution, KinematicStatus, contact_angles, contact_angles_acos
from .log import PairEstimates, PairLog, read_log_csv
from .rover_log import (
    RoverEstimates,
    RoverLog,
    estimate_rover_noise,
    read_rover_log_csv,
    run_rover_estimator,
)
from .rover_smoother import rts_smooth_rover
from .rover_track import (
    JointSignFit,
    RadiusFit,
    SignSuspicion,
    TrackCheck,
    check_track,
    joint_sign_fits,
    joint_sign_suspicions,
    joint_sign_warnings,
    track_warnings,
    wheel_radius_fit,
    wheel_radius_warnings,
)
from .rover_types import RoverEstimate, RoverMeasurement, RoverNoise
from .smoother import rts_smooth
from .truth import TruthEstimator
from .types import EstimateStatus, PairEstimate, PairMeasurement, SensorNoise

__all__ = [
    "ESTIMATORS",
    "PAIR_ESTIMATORS",
    "ChainEstimator",
    "ContactEKF",
    "EKFChain",
    "EKFMapChain",
    "EstimateStatus",
    "Estimator",
    "FlatEstimator",
    "FlatRoverEstimator",
    "JointSignFit",
    "KalmanPairEstimator",
    "KinematicChain",
    "KinematicEstimator",
    "KinematicSolution",
    "KinematicStatus",
    "OutlierGate",
    "PairEstimate",
    "PairEstimates",
    "PairEstimator",
    "PairLog",
    "PairMeasurement",
    "PaperEKF",
    "PaperEKFChain",
    "RadiusFit",
    "RoverEstimate",
    "RoverEstimates",
    "RoverLog",
    "RoverMeasurement",
    "RoverNoise",
    "SensorNoise",
    "SignSuspicion",
    "TerrainMapEKF",
    "TrackCheck",
    "TruthEstimator",
    "check_track",
    "contact_angles",
    "contact_angles_acos",
    "estimate_rover_noise",
    "joint_sign_fits",
    "joint_sign_suspicions",
    "joint_sign_warnings",
    "make_estimator",
    "make_pair_estimator",
    "read_log_csv",
    "read_rover_log_csv",
    "rts_smooth",
    "rts_smooth_rover",
    "run_rover_estimator",
    "track_warnings",
    "wheel_radius_fit",
    "wheel_radius_warnings",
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
        "ekf-map": TerrainMapEKF,
    },
)


def make_pair_estimator(
    name: str, wheelbase: float, noise: SensorNoise, **params: object
) -> PairEstimator:
    """Build the pair estimator ``name`` for a wheelbase [m] and sensor noise."""
    return PAIR_ESTIMATORS.make(name, wheelbase, noise, **params)


#: Six-wheel rover estimators by name.
ESTIMATORS: Registry[Estimator] = Registry(
    "estimator",
    "traction.estimators",
    Estimator,
    {
        "flat": FlatRoverEstimator,
        "kinematic": KinematicChain,
        "ekf-paper": PaperEKFChain,
        "ekf": EKFChain,
        "ekf-map": EKFMapChain,
        "truth": TruthEstimator,
    },
)


def make_estimator(name: str, rover: object, noise: RoverNoise, **params: object) -> Estimator:
    """Build the rover estimator ``name`` for a :class:`~traction.rover.RockerBogie`."""
    return ESTIMATORS.make(name, rover, noise, **params)
