"""The usual rover baseline: an independent velocity PI loop on every wheel."""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ..estimation.rover_types import RoverEstimate, RoverMeasurement
from ..rover import RockerBogie
from .base import Command, Controller, check_period, check_target_speed

__all__ = ["WheelPI"]


class WheelPI(Controller):
    """Every wheel is commanded the same angular rate ``v / r`` and tracks it with its own PI.

    The contact angles are ignored: this is how most rovers drive. Integrators are clamped
    (conditional integration) while the torque is saturated, so they do not wind up.

    The default gains follow from the control period: a torque step on a free-spinning wheel
    (``rover.spin_inertia``) must not overshoot within one period, so ``kp = 0.25 I / dt``
    (a quarter of the deadbeat gain), and the integrator's corner sits at 2 rad/s
    (``ki = 2 kp``).

    Args:
        rover: Geometry, inertia and motor limit.
        dt: Control period in [s].
        kp: Proportional gain in [N·m/(rad/s)].
        ki: Integral gain in [N·m/rad].
    """

    name = "wheel-pi"

    def __init__(
        self, rover: RockerBogie, dt: float, *, kp: float | None = None, ki: float | None = None
    ) -> None:
        dt = check_period(dt)
        self.kp = kp if kp is not None else 0.25 * rover.spin_inertia / dt
        self.ki = ki if ki is not None else 2.0 * self.kp
        for key, v in (("kp", self.kp), ("ki", self.ki)):
            if not (math.isfinite(v) and v >= 0):
                raise ConfigError(f"{key} must be >= 0, got {v!r}")
        super().__init__(rover, dt)

    def reset(self) -> None:
        self._integral = np.zeros(6)

    def step(
        self, measurement: RoverMeasurement, estimate: RoverEstimate, target_speed: float
    ) -> Command:
        target = check_target_speed(target_speed) / self.rover.wheel_radius
        rates = np.nan_to_num(measurement.wheel_rates, nan=target)  # a dead encoder: no action
        error = target - rates
        raw = self.kp * error + self.ki * self._integral
        torques = self.saturate(raw)
        # Conditional integration: only integrate where not pushing further into saturation.
        free = (np.abs(raw) < self.rover.motor_torque_limit) | (np.sign(raw) != np.sign(error))
        self._integral += np.where(free, error * self.dt, 0.0)
        return Command(torques=torques)
