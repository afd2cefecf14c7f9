"""Test plugins (importable by worker processes as ``tests.plugins:…``)."""

from __future__ import annotations

import math

import numpy as np

from traction.estimation import (
    EstimateStatus,
    Estimator,
    PairEstimate,
    PairEstimator,
    PairMeasurement,
    RoverEstimate,
    RoverMeasurement,
)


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


class FailingPairEstimator(PairEstimator):
    """A pair-estimator plugin that raises on its third step."""

    name = "failing"

    def reset(self) -> None:
        self._n = 0

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        self._n += 1
        if self._n >= 3:
            raise ZeroDivisionError("plugin bug")
        return PairEstimate(0.0, 0.0, 1.0, 1.0, EstimateStatus.OK)


class NaNPairEstimator(FailingPairEstimator):
    """A pair-estimator plugin that outputs NaN (breaking the contract)."""

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        return PairEstimate(math.nan, 0.0, 1.0, 1.0, EstimateStatus.OK)
