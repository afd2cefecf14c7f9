"""Simulated sensors: IMU, joint encoders, wheel encoders, with noise, bias and faults.

All randomness comes from the :class:`numpy.random.Generator` passed in, so a seed fixes the
noise. The wheel encoders measure the wheel spin ω, so r·ω carries the slip error exactly as on a
real rover.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from ..checks import is_finite_number
from ..errors import ConfigError
from ..estimation.rover_types import RoverMeasurement, RoverNoise
from .truth import Truth

__all__ = ["FaultSpec", "SensorModel", "SensorSpec"]


@dataclass(frozen=True)
class SensorSpec:
    """Sensor noise (standard deviations) and biases.

    Attributes:
        pitch_noise: IMU pitch and roll noise in [deg].
        pitch_bias: IMU pitch bias in [deg].
        rate_noise: Gyro noise in [deg/s].
        gyro: Whether the IMU reports rates.
        roll_bias: IMU roll bias in [deg].
        pitch_rate_bias: Gyro bias of the pitch rate in [deg/s] (with ``gyro``).
        roll_rate_bias: Gyro bias of the roll rate in [deg/s] (with ``gyro``).
        joint_noise: Rocker and bogie encoder noise in [deg].
        wheel_rate_noise: Wheel encoder noise in [rad/s].
    """

    pitch_noise: float = 0.5
    pitch_bias: float = 0.0
    rate_noise: float = 0.5
    gyro: bool = True
    joint_noise: float = 0.1
    wheel_rate_noise: float = 0.02
    roll_bias: float = 0.0
    pitch_rate_bias: float = 0.0
    roll_rate_bias: float = 0.0

    def __post_init__(self) -> None:
        for name in ("pitch_noise", "rate_noise", "joint_noise", "wheel_rate_noise"):
            v = getattr(self, name)
            if not (is_finite_number(v) and v >= 0):
                raise ConfigError(f"sensors.{name} must be >= 0, got {v}")
        for name, unit in (
            ("pitch_bias", "deg"),
            ("roll_bias", "deg"),
            ("pitch_rate_bias", "deg/s"),
            ("roll_rate_bias", "deg/s"),
        ):
            v = getattr(self, name)
            if not (is_finite_number(v)):
                raise ConfigError(f"sensors.{name} must be a finite number in [{unit}], got {v}")


@dataclass(frozen=True)
class FaultSpec:
    """Injected sensor faults.

    Attributes:
        dropout_rate: Probability per step that a whole measurement is NaN.
        spike_rate: Probability per step and channel of a spike.
        spike_size: Spike magnitude in units of the channel's noise.
        stuck_encoder: Index (0–5) of a wheel encoder that freezes, or -1 for none.
        stuck_after: Time after which it freezes, in [s].
    """

    dropout_rate: float = 0.0
    spike_rate: float = 0.0
    spike_size: float = 20.0
    stuck_encoder: int = -1
    stuck_after: float = 0.0

    def __post_init__(self) -> None:
        for name in ("dropout_rate", "spike_rate"):
            v = getattr(self, name)
            if not (is_finite_number(v) and 0.0 <= v < 1.0):
                raise ConfigError(f"faults.{name} must be a number in [0, 1), got {v!r}")
        if not (is_finite_number(self.spike_size) and self.spike_size >= 0):
            raise ConfigError(
                f"faults.spike_size must be a finite number >= 0, got {self.spike_size!r}"
            )
        if not is_finite_number(self.stuck_after):
            raise ConfigError(
                f"faults.stuck_after must be a finite time in [s], got {self.stuck_after}"
            )
        stuck = self.stuck_encoder
        if isinstance(stuck, bool) or not isinstance(stuck, int) or not -1 <= stuck <= 5:
            raise ConfigError(
                f"faults.stuck_encoder must be -1 (none) or 0..5, got {self.stuck_encoder}"
            )


class SensorModel:
    """Turns ground truth into a noisy :class:`RoverMeasurement`.

    Args:
        spec: Noise levels and biases.
        faults: Injected faults (dropouts, spikes, a stuck encoder).
        rng: Source of all randomness.
        oracle: Whether to pass the true contact angles through (for the ``truth`` estimator).
    """

    def __init__(
        self, spec: SensorSpec, faults: FaultSpec, rng: np.random.Generator, oracle: bool = True
    ) -> None:
        self._spec = spec
        self.faults = faults
        self.rng = rng
        self.oracle = oracle
        self._stuck_value: float | None = None
        # The spec is the scenario file's data, in degrees; the model works in radians,
        # converted once here.
        self._pitch_std = math.radians(spec.pitch_noise)
        self._rate_std = math.radians(spec.rate_noise)
        self._joint_std = math.radians(spec.joint_noise)
        self._pitch_bias = math.radians(spec.pitch_bias)
        self._roll_bias = math.radians(spec.roll_bias)
        self._pitch_rate_bias = math.radians(spec.pitch_rate_bias)
        self._roll_rate_bias = math.radians(spec.roll_rate_bias)

    @property
    def spec(self) -> SensorSpec:
        """Noise levels and biases (read-only: the model converted them when it was built)."""
        return self._spec

    def noise(self, slip_speed_std: float = 0.0) -> RoverNoise:
        """The noise an estimator should assume for these sensors.

        Args:
            slip_speed_std: Allowance for wheel slip and contact compliance in the wheel-centre
                speeds r·ω, in [m/s]; it is a model error, not sensor noise.

        Small floors (0.01°, 0.01°/s, 1e-4 rad/s) keep the estimators' R positive and their
        models humble when the sensors are noise-free.
        """
        s = self.spec
        floor = math.radians(0.01)
        return RoverNoise(
            pitch_std=max(floor, self._pitch_std),
            pitch_rate_std=max(floor, self._rate_std) if s.gyro else None,
            joint_std=max(floor, self._joint_std),
            wheel_rate_std=max(1e-4, s.wheel_rate_noise),
            slip_speed_std=slip_speed_std,
        )

    def measure(self, truth: Truth) -> RoverMeasurement:
        """One noisy sample of the sensors at ``truth``."""
        s, f, rng = self.spec, self.faults, self.rng
        pitch_std, rate_std, joint_std = self._pitch_std, self._rate_std, self._joint_std
        normal = rng.standard_normal(18)
        pitch = truth.body_pitch + self._pitch_bias + pitch_std * normal[0]
        roll = truth.body_roll + self._roll_bias + pitch_std * normal[1]
        pitch_rate = (
            truth.body_pitch_rate + self._pitch_rate_bias + rate_std * normal[2]
            if s.gyro
            else math.nan
        )
        roll_rate = (
            truth.body_roll_rate + self._roll_rate_bias + rate_std * normal[3]
            if s.gyro
            else math.nan
        )
        rockers = truth.rocker_angles + joint_std * normal[4:6]
        bogies = truth.bogie_angles + joint_std * normal[6:8]
        wheels = truth.wheel_rates + s.wheel_rate_noise * normal[8:14]

        if f.spike_rate > 0.0:
            spikes = rng.random(4) < f.spike_rate
            signs = np.where(rng.random(4) < 0.5, -1.0, 1.0)
            if spikes[0]:
                pitch += signs[0] * f.spike_size * pitch_std
            if spikes[1] and s.gyro:
                pitch_rate += signs[1] * f.spike_size * rate_std
            if spikes[2]:
                k = int(rng.integers(6))
                wheels[k] += signs[2] * f.spike_size * s.wheel_rate_noise
            if spikes[3]:
                k = int(rng.integers(2))
                bogies[k] += signs[3] * f.spike_size * joint_std
        if 0 <= f.stuck_encoder < 6 and truth.t >= f.stuck_after:
            if self._stuck_value is None:
                self._stuck_value = float(wheels[f.stuck_encoder])
            wheels[f.stuck_encoder] = self._stuck_value

        m = RoverMeasurement(
            t=truth.t,
            body_pitch=pitch,
            body_pitch_rate=pitch_rate,
            rocker_angles=rockers,
            bogie_angles=bogies,
            wheel_rates=wheels,
            body_roll=roll,
            body_roll_rate=roll_rate,
            truth_contact_angles=truth.contact_angles.copy() if self.oracle else None,
        )
        if f.dropout_rate > 0.0 and rng.random() < f.dropout_rate:
            nan2, nan6 = np.full(2, math.nan), np.full(6, math.nan)
            m = replace(
                m,
                body_pitch=math.nan,
                body_pitch_rate=math.nan,
                rocker_angles=nan2,
                bogie_angles=nan2,
                wheel_rates=nan6,
                body_roll=math.nan,
                body_roll_rate=math.nan,
            )
        return m

    def reset(self) -> None:
        """Forget fault state (the stuck encoder's frozen value)."""
        self._stuck_value = None
