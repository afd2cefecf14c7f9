"""Typed data exchanged with two-wheel (pair) estimators."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from ..errors import ConfigError

__all__ = [
    "MAX_RATE",
    "MAX_WHEEL_SPEED",
    "EstimateStatus",
    "PairEstimate",
    "PairMeasurement",
    "SensorNoise",
    "reading",
    "usable_readings",
]

#: Wheel speed (a rim's, r·|ω|) past which a reading is a corrupt value, not a speed, in
#: [m/s]: no wheeled rover's rim moves at 360 km/h. The estimators read such a speed as
#: missing (:func:`reading`); the log commands warn of such cells.
MAX_WHEEL_SPEED = 100.0

#: Angular rate past which a gyro's or a joint encoder's rate reading is a corrupt value, in
#: [rad/s] (a MEMS gyro's range is about 35 rad/s): read as missing, as :data:`MAX_WHEEL_SPEED`.
MAX_RATE = 100.0


class EstimateStatus(StrEnum):
    """What an estimator could use at a step.

    ``OK`` means every measurement was used. ``DROPOUT`` means some input was NaN and the
    estimator predicted through it (the Kalman filters hold their last estimate instead past
    5 s of rows with no reading at all). The closed-form cases
    (``STATIONARY``, ``PIVOT``, ``EQUAL_ANGLES``, ``INCONSISTENT``) mean the closed form was
    degenerate at this step: the kinematic estimator held its last value, the paper's EKF
    skipped its pseudo-measurements.
    ``STATIONARY`` from ``ekf`` and ``ekf-map`` means both wheels stood still (their stop
    detector's test), where the angles cannot be observed: they are held, with their σ.
    ``RESTARTED`` means the estimator restarted at this step: ``ekf-map`` found itself on the
    wrong (mirrored) solution and restarted from a more robust twin, or a Kalman estimator
    started afresh after a time gap over ``KalmanPairEstimator.MAX_GAP``, when the wheel speeds
    came back after a run without them longer than ``MAX_SPEED_GAP`` (or longer than
    ``SPEED_CHECK_GAP`` and against the prediction on one of the first ``SPEED_CHECK_ROWS``
    rows with them), or from a diverged state
    (a restart on a row with missing inputs is flagged ``DROPOUT``). ``OUTLIER`` means
    a sensor reading disagreed with the prediction by far more than its noise and was left out
    (see :class:`~traction.estimation.gate.OutlierGate`). ``WARM_UP`` means the estimator
    has too few recent samples to estimate anything (the kinematic estimator's pitch-rate fit
    needs two pitch samples in its window: at the start, or after a long pitch dropout); it
    holds its last value, or reports the pitch with a 30° spread before any.
    """

    OK = "ok"
    DROPOUT = "dropout"
    STATIONARY = "stationary"
    PIVOT = "pivot"
    EQUAL_ANGLES = "equal-angles"
    INCONSISTENT = "inconsistent"
    RESTARTED = "restarted"
    OUTLIER = "outlier"
    WARM_UP = "warm-up"


@dataclass(frozen=True, slots=True)
class PairMeasurement:
    """One sample of the sensors of a wheel pair.

    Attributes:
        t: Time stamp in [s].
        pitch: Body pitch α in [rad] (rear-to-front centre line from horizontal).
        v_rear: Signed rear wheel-centre speed in [m/s], typically r·ω from the encoder.
        v_front: Signed front wheel-centre speed in [m/s].
        pitch_rate: Measured pitch rate α̇ in [rad/s], or NaN when there is no gyro.
    """

    t: float
    pitch: float
    v_rear: float
    v_front: float
    pitch_rate: float = math.nan

    @property
    def has_pitch_rate(self) -> bool:
        """Whether a pitch-rate reading is present."""
        return not math.isnan(self.pitch_rate)

    @property
    def complete(self) -> bool:
        """Whether pitch and both speeds are present (no dropout)."""
        return not (math.isnan(self.pitch) or math.isnan(self.v_rear) or math.isnan(self.v_front))


def reading(value: float, limit: float) -> float:
    """``value``, or NaN where it cannot be a reading: past ``limit`` in magnitude (π for an
    angle [rad], :data:`MAX_WHEEL_SPEED` for a speed [m/s], :data:`MAX_RATE` for a rate
    [rad/s]) or not finite. NaN stays NaN."""
    return value if abs(value) <= limit else math.nan


def usable_readings(measurement: PairMeasurement) -> PairMeasurement:
    """``measurement`` with every reading that cannot be one as NaN (:func:`reading`):
    missing, as in a dropout (``measurement`` itself where there is none). The built-in
    estimators read their measurements through it: an infinite pitch had ``flat`` report an
    infinite angle and ``ekf-paper`` a NaN, and a 1e308 m/s speed broke ``ekf`` and
    ``ekf-map`` where their outlier gate was off."""
    m = measurement
    if not (
        abs(m.pitch) > math.pi  # (False for NaN)
        or abs(m.v_rear) > MAX_WHEEL_SPEED
        or abs(m.v_front) > MAX_WHEEL_SPEED
        or abs(m.pitch_rate) > MAX_RATE
    ):
        return m  # (the common case, without a new measurement)
    return PairMeasurement(
        m.t,
        reading(m.pitch, math.pi),
        reading(m.v_rear, MAX_WHEEL_SPEED),
        reading(m.v_front, MAX_WHEEL_SPEED),
        reading(m.pitch_rate, MAX_RATE),
    )


@dataclass(frozen=True, slots=True)
class PairEstimate:
    """Contact angles estimated at one step.

    Attributes:
        gamma_rear: Rear contact angle γ1 in [rad].
        gamma_front: Front contact angle γ2 in [rad].
        gamma_rear_std: Standard deviation of γ1 in [rad].
        gamma_front_std: Standard deviation of γ2 in [rad].
        status: What the estimator could use at this step.
    """

    gamma_rear: float
    gamma_front: float
    gamma_rear_std: float
    gamma_front_std: float
    status: EstimateStatus = EstimateStatus.OK


@dataclass(frozen=True)
class SensorNoise:
    """Standard deviations of the sensor noise an estimator should assume.

    Attributes:
        pitch_std: Pitch noise in [rad].
        speed_std: Wheel-centre speed noise in [m/s] (encoder noise plus slip).
        pitch_rate_std: Gyro noise in [rad/s]; None when the pitch rate is not measured.
    """

    pitch_std: float
    speed_std: float
    pitch_rate_std: float | None = None

    def __post_init__(self) -> None:
        for name in ("pitch_std", "speed_std", "pitch_rate_std"):
            value = getattr(self, name)
            if value is None and name == "pitch_rate_std":
                continue
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0.0):
                raise ConfigError(f"{name} must be a positive number, got {value!r}")

    def scaled(self, factor: float) -> SensorNoise:
        """The same noise with every standard deviation multiplied by ``factor``."""
        rate = None if self.pitch_rate_std is None else self.pitch_rate_std * factor
        return SensorNoise(self.pitch_std * factor, self.speed_std * factor, rate)
