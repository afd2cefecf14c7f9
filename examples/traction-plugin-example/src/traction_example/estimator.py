"""Example estimator plugin: every contact angle is the low-passed body pitch."""

from __future__ import annotations

import math

import numpy as np

from traction.errors import ConfigError
from traction.estimation import (
    EstimateStatus,
    Estimator,
    RoverEstimate,
    RoverMeasurement,
    RoverNoise,
)
from traction.rover import RockerBogie


class PitchLowPass(Estimator):
    """γ_i = first-order low-pass of the body pitch, time constant ``tau`` [s].

    Args:
        rover: The geometry (unused here, but every estimator receives it).
        noise: Sensor noise (its pitch std is reported as the estimate's std).
        tau: Low-pass time constant in [s].
    """

    name = "pitch-lowpass"

    def __init__(self, rover: RockerBogie, noise: RoverNoise, *, tau: float = 0.2) -> None:
        if not tau > 0:  # ConfigError: the command line shows it as one line
            raise ConfigError(f"tau must be > 0 s, got {tau!r}")
        self.tau = tau
        super().__init__(rover, noise)  # calls reset()

    def reset(self) -> None:
        self._value = math.nan
        self._t = math.nan

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        m = measurement
        ok = not math.isnan(m.body_pitch)
        if ok:
            if math.isnan(self._value):
                self._value = m.body_pitch
            else:
                dt = max(0.0, m.t - self._t)
                a = dt / (self.tau + dt)
                self._value += a * (m.body_pitch - self._value)
            self._t = m.t
        value = 0.0 if math.isnan(self._value) else self._value
        status = EstimateStatus.OK if ok else EstimateStatus.DROPOUT
        return RoverEstimate(np.full(6, value), np.full(6, self.noise.pitch_std), (status,) * 6)
