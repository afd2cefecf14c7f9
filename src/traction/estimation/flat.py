"""The "no estimation" baseline: both contact angles equal the body pitch."""

from __future__ import annotations

import math

from .base import PairEstimator
from .types import EstimateStatus, PairEstimate, PairMeasurement, usable_readings

__all__ = ["FlatEstimator"]


class FlatEstimator(PairEstimator):
    """γ_rear = γ_front = α, as if the ground were a plane through both contacts.

    This is what a traction controller without contact-angle estimation assumes. Its reported
    standard deviation is only the pitch noise: it knows nothing about the terrain's shape. On a
    dropout it holds the last pitch (0 before any pitch has been seen).
    """

    name = "flat"

    def reset(self) -> None:
        self._pitch = 0.0

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        m = usable_readings(measurement)
        status = EstimateStatus.OK if m.complete else EstimateStatus.DROPOUT
        if not math.isnan(m.pitch):
            self._pitch = m.pitch
        std = self.noise.pitch_std
        return PairEstimate(self._pitch, self._pitch, std, std, status)
