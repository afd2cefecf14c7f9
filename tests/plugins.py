"""Test plugins (importable by worker processes as ``tests.plugins:…``)."""

from __future__ import annotations

import numpy as np

from traction.estimation import EstimateStatus, Estimator, RoverEstimate, RoverMeasurement


class ExplodingEstimator(Estimator):
    """Raises on the fifth step: a broken third-party plugin."""

    name = "exploding"

    def reset(self) -> None:
        self._n = 0

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        self._n += 1
        if self._n >= 5:
            raise RuntimeError("plugin bug")
        return RoverEstimate(np.zeros(6), np.ones(6), (EstimateStatus.OK,) * 6)
