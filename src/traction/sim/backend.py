"""The simulation-backend interface the trial runner drives (upkie-style swappable backends)."""

from __future__ import annotations

import abc
from typing import Self

import numpy as np
from numpy.typing import NDArray

from ..estimation.rover_types import RoverMeasurement, RoverNoise
from .truth import Truth

__all__ = ["Backend"]


class Backend(abc.ABC):
    """A simulated (or replayed) rover that the trial loop can drive.

    Attributes:
        control_dt: Control period in [s]: :meth:`step` advances this much.
    """

    control_dt: float

    @abc.abstractmethod
    def reset(self, x: float = 0.0) -> None:
        """Place the rover, settled, with its rear axles at path position ``x`` [m]."""

    @abc.abstractmethod
    def step(self, torques: NDArray[np.float64]) -> None:
        """Apply six wheel torques [N·m] (saturated at the motor limit) for one control period."""

    @abc.abstractmethod
    def sensors(self) -> RoverMeasurement:
        """The noisy measurement at the current state."""

    @abc.abstractmethod
    def truth(self) -> Truth:
        """The ground truth at the current state (the trial's figures come from it: its
        ``slip`` and ``in_contact`` make the mean slip; without a ``slip_speed`` the trial's
        ``slip_distance`` is NaN)."""

    @abc.abstractmethod
    def sensor_noise(self) -> RoverNoise:
        """The noise an estimator should assume for :meth:`sensors`."""

    @abc.abstractmethod
    def side_points(self) -> NDArray[np.float64]:
        """Side-view points (2 sides, 5 points, x and z) [m]: rocker pivot, bogie pivot, rear,
        middle and front axles."""

    @abc.abstractmethod
    def close(self) -> None:
        """Release the backend's resources."""

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
