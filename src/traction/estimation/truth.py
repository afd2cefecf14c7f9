"""The oracle: the simulator's true contact angles, an upper bound for any estimator."""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError
from .estimator import Estimator
from .rover_types import RoverEstimate, RoverMeasurement
from .types import EstimateStatus

__all__ = ["TruthEstimator"]


class TruthEstimator(Estimator):
    """Returns ``measurement.truth_contact_angles`` (with zero standard deviation).

    Only the simulation fills that field; on a real robot's data this estimator refuses to run.
    Where the truth itself is NaN (a wheel off the ground) the last known angle is held.
    """

    name = "truth"

    def reset(self) -> None:
        self._last = np.zeros(6)

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        truth = measurement.truth_contact_angles
        if truth is None:
            raise ConfigError(
                "the 'truth' estimator needs the simulator's ground truth "
                "(RoverMeasurement.truth_contact_angles); use it only in simulated trials"
            )
        known = np.isfinite(truth)
        self._last = np.where(known, truth, self._last)
        status = tuple(EstimateStatus.OK if k else EstimateStatus.DROPOUT for k in known)
        return RoverEstimate(self._last.copy(), np.zeros(6), status)
