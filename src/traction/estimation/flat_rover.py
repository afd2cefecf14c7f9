"""The six-wheel "no estimation" baseline: every contact angle equals the body pitch."""

from __future__ import annotations

import math

import numpy as np

from .estimator import Estimator
from .rover_types import RoverEstimate, RoverMeasurement
from .types import EstimateStatus

__all__ = ["FlatRoverEstimator"]


class FlatRoverEstimator(Estimator):
    """γ_i = body pitch for all six wheels: the ground is taken as a plane under the rover.

    This is what a traction controller without contact-angle estimation assumes; it is right on
    flat ground and on a uniform incline, wrong wherever the wheels sit on different slopes.
    """

    name = "flat"

    def reset(self) -> None:
        self._pitch = 0.0

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        # A pitch past ±π (or ±inf) is a corrupt reading: missing, as NaN is.
        ok = abs(measurement.body_pitch) <= math.pi
        if ok:
            self._pitch = measurement.body_pitch
        status = EstimateStatus.OK if ok else EstimateStatus.DROPOUT
        return RoverEstimate(
            np.full(6, self._pitch), np.full(6, self.noise.pitch_std), (status,) * 6
        )
