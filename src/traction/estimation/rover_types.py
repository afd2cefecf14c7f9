"""Typed data exchanged with six-wheel (rover) estimators.

Arrays of six follow the package's wheel order: left rear, left middle, left front, right rear,
right middle, right front. Arrays of two are (left, right).
"""

from __future__ import annotations

import contextlib
import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError
from .types import EstimateStatus

__all__ = ["RoverEstimate", "RoverMeasurement", "RoverNoise"]

#: The values of :class:`EstimateStatus`, for a status given as its plain string.
_STATUS_VALUES = frozenset(s.value for s in EstimateStatus)

FloatArray = NDArray[np.float64]


def _vector(name: str, value: object, size: int) -> FloatArray:
    arr = _read_only(np.array(value, dtype=float))
    if arr.shape != (size,):
        raise ConfigError(f"{name} must have shape ({size},), got {arr.shape}")
    return arr


def _read_only(arr: FloatArray) -> FloatArray:
    """``arr`` (a copy the caller owns), made read-only: a frozen measurement or estimate
    whose arrays could be written would pass a plugin's in-place edit (``v *= r``) on to the
    controller and the trial's records."""
    arr.flags.writeable = False
    return arr


def freeze_field(obj: object, name: str) -> None:
    """Replace a frozen dataclass's array field ``name`` by a read-only copy, so that a
    plugin returning one buffer updated in place does not rewrite what was recorded before
    (a value that cannot be read as numbers is left for the trial's check, which names the
    plugin)."""
    value = getattr(obj, name)
    if value is not None:
        with contextlib.suppress(TypeError, ValueError):
            object.__setattr__(obj, name, _read_only(np.array(value, dtype=float)))


@dataclass(frozen=True)
class RoverMeasurement:
    """One sample of a rocker-bogie rover's sensors.

    Attributes:
        t: Time stamp in [s].
        body_pitch: IMU pitch in [rad] (NaN on dropout).
        body_pitch_rate: Gyro pitch rate in [rad/s] (NaN when absent).
        rocker_angles: Rocker encoders (left, right), relative to the body, in [rad].
        bogie_angles: Bogie encoders (left, right), relative to the rockers, in [rad].
        wheel_rates: Wheel encoder angular rates ω (six) in [rad/s]; r·ω includes slip.
        rocker_rates: Rocker encoder rates in [rad/s], NaN when the encoders give angles only.
        bogie_rates: Bogie encoder rates in [rad/s], NaN when absent.
        body_roll: IMU roll in [rad] (NaN when absent).
        body_roll_rate: Gyro roll rate in [rad/s] (NaN when absent).
        truth_contact_angles: The simulator's true contact angles (six) in [rad], for the
            ``truth`` oracle estimator only; None on a real robot.
    """

    t: float
    body_pitch: float
    body_pitch_rate: float
    rocker_angles: FloatArray
    bogie_angles: FloatArray
    wheel_rates: FloatArray
    rocker_rates: FloatArray = field(default_factory=lambda: np.full(2, math.nan))
    bogie_rates: FloatArray = field(default_factory=lambda: np.full(2, math.nan))
    body_roll: float = math.nan
    body_roll_rate: float = math.nan
    truth_contact_angles: FloatArray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "rocker_angles", _vector("rocker_angles", self.rocker_angles, 2))
        object.__setattr__(self, "bogie_angles", _vector("bogie_angles", self.bogie_angles, 2))
        object.__setattr__(self, "wheel_rates", _vector("wheel_rates", self.wheel_rates, 6))
        object.__setattr__(self, "rocker_rates", _vector("rocker_rates", self.rocker_rates, 2))
        object.__setattr__(self, "bogie_rates", _vector("bogie_rates", self.bogie_rates, 2))
        if self.truth_contact_angles is not None:
            object.__setattr__(
                self,
                "truth_contact_angles",
                _vector("truth_contact_angles", self.truth_contact_angles, 6),
            )


@dataclass(frozen=True)
class RoverEstimate:
    """Contact angles of all six wheels at one step.

    Attributes:
        contact_angles: In [rad], six.
        contact_angle_std: Standard deviations in [rad], six.
        status: What each wheel's estimator could use at this step.
    """

    contact_angles: FloatArray
    contact_angle_std: FloatArray
    status: tuple[EstimateStatus, ...]

    def __post_init__(self) -> None:
        freeze_field(self, "contact_angles")
        freeze_field(self, "contact_angle_std")
        status = self.status
        if isinstance(status, list) or (
            isinstance(status, tuple) and not all(type(s) is EstimateStatus for s in status)
        ):
            object.__setattr__(
                self,
                "status",
                tuple(
                    EstimateStatus(s) if isinstance(s, str) and s in _STATUS_VALUES else s
                    for s in status
                ),
            )


@dataclass(frozen=True)
class RoverNoise:
    """Sensor noise a rover estimator should assume (standard deviations).

    Attributes:
        pitch_std: IMU pitch in [rad].
        pitch_rate_std: Gyro rate in [rad/s]; None when there is no gyro.
        joint_std: Rocker and bogie encoders in [rad].
        wheel_rate_std: Wheel encoder ω in [rad/s].
        slip_speed_std: Extra wheel-centre speed error from slip in [m/s].
        joint_rate_std: Rocker and bogie encoder *rates* in [rad/s], where the encoders give
            them (``RoverMeasurement.rocker_rates``); None to take ``joint_std`` over the
            0.2 s window the estimators fit missing rates over.
    """

    pitch_std: float
    pitch_rate_std: float | None
    joint_std: float
    wheel_rate_std: float
    slip_speed_std: float = 0.0
    joint_rate_std: float | None = None

    def __post_init__(self) -> None:
        for name in ("pitch_std", "joint_std", "wheel_rate_std"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise ConfigError(f"{name} must be > 0, got {v!r}")
        if self.pitch_rate_std is not None and not (
            math.isfinite(self.pitch_rate_std) and self.pitch_rate_std > 0
        ):
            raise ConfigError(f"pitch_rate_std must be > 0 or None, got {self.pitch_rate_std!r}")
        if self.joint_rate_std is not None and not (
            math.isfinite(self.joint_rate_std) and self.joint_rate_std > 0
        ):
            raise ConfigError(f"joint_rate_std must be > 0 or None, got {self.joint_rate_std!r}")
        if not (math.isfinite(self.slip_speed_std) and self.slip_speed_std >= 0):
            raise ConfigError(f"slip_speed_std must be >= 0, got {self.slip_speed_std!r}")
