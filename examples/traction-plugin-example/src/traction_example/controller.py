"""Example controller plugin: the same torque on every wheel, from a body speed PI loop."""

from __future__ import annotations

import numpy as np

from traction.control import Command, Controller
from traction.estimation import RoverEstimate, RoverMeasurement
from traction.rover import RockerBogie


class EqualTorque(Controller):
    """Six equal torques ``τ = kp e + ki ∫e`` on the body speed error ``e`` [m/s].

    Args:
        rover: Geometry and motor limit.
        dt: Control period in [s].
        kp: In [N·m/(m/s)].
        ki: In [N·m/m].
    """

    name = "equal-torque"

    def __init__(self, rover: RockerBogie, dt: float, *, kp: float = 2.0, ki: float = 4.0) -> None:
        self.kp, self.ki = kp, ki
        super().__init__(rover, dt)  # calls reset()

    def reset(self) -> None:
        self._integral = 0.0

    def step(
        self, measurement: RoverMeasurement, estimate: RoverEstimate, target_speed: float
    ) -> Command:
        rates = measurement.wheel_rates[np.isfinite(measurement.wheel_rates)]
        speed = self.rover.wheel_radius * float(np.median(rates)) if rates.size else 0.0
        error = target_speed - speed
        self._integral += error * self.dt
        torque = self.kp * error + self.ki * self._integral
        return Command(torques=self.saturate(np.full(6, torque)))
