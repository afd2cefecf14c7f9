"""Exact two-wheel contact-angle kinematics (paper §2, corrected as in DESIGN.md §2).

A planar wheel pair: rear wheel 1 and front wheel 2, wheel centres a distance ``l`` apart, body
pitch ``α`` (the angle of the rear-to-front centre line from horizontal), contact angles ``γ1`` and
``γ2`` (the terrain slope angles at the contact points, equal to the wheel-centre path's tangent
angles) and signed wheel-centre speeds ``v1`` and ``v2`` along those tangents. Rigidity gives

    (1)  v1 cos(γ1 − α) = v2 cos(γ2 − α)
    (2)  v2 sin(γ2 − α) − v1 sin(γ1 − α) = l α̇

With θ = γ2 − α, β = α − γ1, a = l α̇ / v1 and b = v2 / v1 these read b sin θ + sin β = a and
cos β = b cos θ. Squaring and adding gives the **signed** solution used here,

    sin θ = (a² + b² − 1) / (2 a b),   β = atan2(a − b sin θ, b cos θ),   |θ| < π/2,

which keeps the sign of both relative angles on crests and in dips. The paper's printed acos form,
Eqs. (6)–(7), is kept in :func:`contact_angles_acos` for comparison; it always returns θ ≥ 0.

Every function is vectorised over numpy arrays (scalars work too). Internally the equations are
multiplied through by ``v1`` so that nothing is divided by a speed that may be zero.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError

__all__ = [
    "KinematicSolution",
    "KinematicStatus",
    "KinematicTolerances",
    "closed_form_jacobian",
    "contact_angles",
    "contact_angles_acos",
    "solve_pair",
]

FloatArray = NDArray[np.float64]


class KinematicStatus(IntEnum):
    """Which case of the closed form applied to a sample."""

    #: Both angles solved from Eqs. (1)–(2).
    SOLVED = 0
    #: Both wheels (nearly) stopped: any contact angles are consistent, nothing is observable.
    STATIONARY = 1
    #: One wheel stopped and the pair rotates about it (paper Eqs. 8–10): only the moving wheel's
    #: angle is known, the other is NaN.
    PIVOT = 2
    #: α̇ ≈ 0 and v2/v1 ≈ 1: only γ1 = γ2 is known (flat ground, a straight incline, or terrain
    #: periodic with the wheelbase). Both angles are NaN.
    EQUAL_ANGLES = 3
    #: The measurements admit no solution (|sin θ| > 1 beyond tolerance, or the wheels move in
    #: opposite directions). Both angles are NaN.
    INCONSISTENT = 4

    @property
    def label(self) -> str:
        """Lower-case, dash-separated name used in CSV files and plots."""
        return self.name.lower().replace("_", "-")


@dataclass(frozen=True)
class KinematicTolerances:
    """Thresholds that decide the degenerate cases.

    Attributes:
        speed: A wheel-centre speed with ``|v| <= speed`` counts as stopped, in [m/s].
        rate_ratio: ``|a| = |l α̇ / v1| <= rate_ratio`` counts as α̇ ≈ 0 (dimensionless).
        speed_ratio: ``|v2 / v1 − 1| <= speed_ratio`` counts as b ≈ 1 (dimensionless).
        sine: ``|sin θ|`` up to ``1 + sine`` is clipped to 1; beyond it the sample is inconsistent.
    """

    speed: float = 1e-6
    rate_ratio: float = 1e-9
    speed_ratio: float = 1e-9
    sine: float = 1e-9

    def __post_init__(self) -> None:
        for name in ("speed", "rate_ratio", "speed_ratio", "sine"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value >= 0.0):
                raise ConfigError(f"tolerance {name} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True)
class KinematicSolution:
    """Closed-form contact angles of a wheel pair.

    Attributes:
        gamma_rear: Rear-wheel contact angle γ1 in [rad], NaN where not determined.
        gamma_front: Front-wheel contact angle γ2 in [rad], NaN where not determined.
        status: :class:`KinematicStatus` value per sample (an ``int8`` array).
    """

    gamma_rear: FloatArray
    gamma_front: FloatArray
    status: NDArray[np.int8]

    @property
    def solved(self) -> NDArray[np.bool_]:
        """Mask of the samples where both angles were solved."""
        return self.status == KinematicStatus.SOLVED


def _broadcast(
    pitch: ArrayLike, pitch_rate: ArrayLike, v_rear: ArrayLike, v_front: ArrayLike, wheelbase: float
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    if not (np.isfinite(wheelbase) and wheelbase > 0.0):
        raise ConfigError(f"wheelbase must be a positive length in [m], got {wheelbase!r}")
    arrays = np.broadcast_arrays(
        np.asarray(pitch, dtype=float),
        np.asarray(pitch_rate, dtype=float),
        np.asarray(v_rear, dtype=float),
        np.asarray(v_front, dtype=float),
    )
    return arrays[0], arrays[1], arrays[2], arrays[3]


def contact_angles(
    pitch: ArrayLike,
    pitch_rate: ArrayLike,
    v_rear: ArrayLike,
    v_front: ArrayLike,
    wheelbase: float,
    tolerances: KinematicTolerances | None = None,
) -> KinematicSolution:
    """Solve Eqs. (1)–(2) for both contact angles with the signed closed form.

    Args:
        pitch: Body pitch α in [rad].
        pitch_rate: Body pitch rate α̇ in [rad/s].
        v_rear: Signed rear wheel-centre speed v1 in [m/s] (negative when reversing).
        v_front: Signed front wheel-centre speed v2 in [m/s].
        wheelbase: Wheel-centre distance l in [m].
        tolerances: Thresholds of the degenerate cases; defaults suit exact data.

    Returns:
        The contact angles and a per-sample status. Inputs holding NaN give NaN angles and the
        status ``INCONSISTENT``.
    """
    tol = tolerances or KinematicTolerances()
    alpha, rate, v1, v2 = _broadcast(pitch, pitch_rate, v_rear, v_front, wheelbase)
    p = wheelbase * rate  # l α̇ = a v1
    with np.errstate(divide="ignore", invalid="ignore"):
        sin_theta = (p * p + v2 * v2 - v1 * v1) / (2.0 * p * v2)
        overshoot = np.abs(sin_theta) - 1.0
        sin_theta = np.clip(sin_theta, -1.0, 1.0)
        cos_theta = np.sqrt(1.0 - sin_theta * sin_theta)
        sign = np.where(v1 < 0.0, -1.0, 1.0)
        beta = np.arctan2(sign * (p - v2 * sin_theta), sign * v2 * cos_theta)
        gamma_front = alpha + np.arcsin(sin_theta)
        gamma_rear = alpha - beta

        rear_stopped = np.abs(v1) <= tol.speed
        front_stopped = np.abs(v2) <= tol.speed
        stationary = rear_stopped & front_stopped
        # Pivot about the rear wheel (paper Eq. 10, generalised to reversing): sin θ = sgn(l α̇/v2).
        pivot_rear = rear_stopped & ~front_stopped
        pivot_rear_ok = pivot_rear & (np.abs(np.abs(p / v2) - 1.0) <= tol.sine + 1e-12)
        # Mirror case, pivot about the front wheel: sin β = l α̇ / v1 = ±1, γ2 unknown.
        pivot_front = front_stopped & ~rear_stopped
        pivot_front_ok = pivot_front & (np.abs(np.abs(p / v1) - 1.0) <= tol.sine + 1e-12)

        moving = ~rear_stopped & ~front_stopped
        ratio = v2 / v1
        equal = (
            moving & (np.abs(p / v1) <= tol.rate_ratio) & (np.abs(ratio - 1.0) <= tol.speed_ratio)
        )
        bad = ~np.isfinite(sin_theta) | (overshoot > tol.sine) | (ratio <= 0.0)
        bad |= ~np.isfinite(alpha) | ~np.isfinite(rate) | ~np.isfinite(v1) | ~np.isfinite(v2)

    status = np.full(alpha.shape, KinematicStatus.SOLVED, dtype=np.int8)
    status[moving & bad & ~equal] = KinematicStatus.INCONSISTENT
    status[equal] = KinematicStatus.EQUAL_ANGLES
    status[(pivot_rear & ~pivot_rear_ok) | (pivot_front & ~pivot_front_ok)] = (
        KinematicStatus.INCONSISTENT
    )
    status[pivot_rear_ok | pivot_front_ok] = KinematicStatus.PIVOT
    status[stationary] = KinematicStatus.STATIONARY
    nonfinite = ~(np.isfinite(alpha) & np.isfinite(rate) & np.isfinite(v1) & np.isfinite(v2))
    status[nonfinite] = KinematicStatus.INCONSISTENT

    solved = status == KinematicStatus.SOLVED
    out_rear = np.where(solved, gamma_rear, np.nan)
    out_front = np.where(solved, gamma_front, np.nan)
    with np.errstate(invalid="ignore"):
        front_pivot = alpha + 0.5 * np.pi * np.sign(p * v2)
        rear_pivot = alpha - 0.5 * np.pi * np.sign(p * v1)
    out_front = np.where(pivot_rear_ok & (status == KinematicStatus.PIVOT), front_pivot, out_front)
    out_rear = np.where(pivot_front_ok & (status == KinematicStatus.PIVOT), rear_pivot, out_rear)
    return KinematicSolution(gamma_rear=out_rear, gamma_front=out_front, status=status)


def solve_pair(
    pitch: float,
    pitch_rate: float,
    v_rear: float,
    v_front: float,
    wheelbase: float,
    tolerances: KinematicTolerances,
) -> tuple[float, float, KinematicStatus]:
    """Scalar twin of :func:`contact_angles` for per-step use in estimators (about 20× faster on
    one sample than the vectorised form). Same cases, same results; a test keeps them equal.

    Args:
        pitch: Pair pitch α in [rad].
        pitch_rate: Pitch rate α̇ in [rad/s].
        v_rear: Signed rear wheel-centre speed in [m/s].
        v_front: Signed front wheel-centre speed in [m/s].
        wheelbase: Wheel-centre distance l in [m].
        tolerances: When a case counts as degenerate.

    Returns:
        ``(gamma_rear, gamma_front, status)``, the angles in [rad], NaN where undetermined.
    """
    nan = math.nan
    values = (pitch, pitch_rate, v_rear, v_front)
    if not all(math.isfinite(v) for v in values):
        return nan, nan, KinematicStatus.INCONSISTENT
    v1, v2 = v_rear, v_front
    p = wheelbase * pitch_rate
    rear_stopped = abs(v1) <= tolerances.speed
    front_stopped = abs(v2) <= tolerances.speed
    if rear_stopped and front_stopped:
        return nan, nan, KinematicStatus.STATIONARY
    if rear_stopped or front_stopped:
        moving = v1 if front_stopped else v2
        if abs(abs(p / moving) - 1.0) > tolerances.sine + 1e-12:
            return nan, nan, KinematicStatus.INCONSISTENT
        turn = 0.5 * math.pi * math.copysign(1.0, p * moving) if p != 0.0 else 0.0
        if rear_stopped:
            return nan, pitch + turn, KinematicStatus.PIVOT
        return pitch - turn, nan, KinematicStatus.PIVOT
    ratio = v2 / v1
    if abs(p / v1) <= tolerances.rate_ratio and abs(ratio - 1.0) <= tolerances.speed_ratio:
        return nan, nan, KinematicStatus.EQUAL_ANGLES
    den = 2.0 * p * v2
    if ratio <= 0.0 or den == 0.0:
        return nan, nan, KinematicStatus.INCONSISTENT
    s = (p * p + v2 * v2 - v1 * v1) / den
    if abs(s) - 1.0 > tolerances.sine:
        return nan, nan, KinematicStatus.INCONSISTENT
    s = min(1.0, max(-1.0, s))
    c = math.sqrt(1.0 - s * s)
    sign = -1.0 if v1 < 0.0 else 1.0
    beta = math.atan2(sign * (p - v2 * s), sign * v2 * c)
    return pitch - beta, pitch + math.asin(s), KinematicStatus.SOLVED


def contact_angles_acos(
    pitch: ArrayLike,
    pitch_rate: ArrayLike,
    v_rear: ArrayLike,
    v_front: ArrayLike,
    wheelbase: float,
) -> tuple[FloatArray, FloatArray]:
    """The paper's printed Eqs. (6)–(7), kept for comparison: ``γ1 = α − acos(h)``,
    ``γ2 = acos(h / b) + α`` with ``h = √(2a² + 2b² + 2a²b² − a⁴ − b⁴ − 1) / (2a)``.

    Because acos returns values in [0, π], this form gives θ = γ2 − α ≥ 0 and β = α − γ1 ≥ 0 for
    a > 0: it loses the sign whenever the front contact lies below the body axis or the rear
    contact above it (crests and dips). NaN where the square root or acos has no real value.

    Returns:
        ``(gamma_rear, gamma_front)`` in [rad].
    """
    alpha, rate, v1, v2 = _broadcast(pitch, pitch_rate, v_rear, v_front, wheelbase)
    with np.errstate(divide="ignore", invalid="ignore"):
        a = wheelbase * rate / v1
        b = v2 / v1
        radicand = 2 * a**2 + 2 * b**2 + 2 * a**2 * b**2 - a**4 - b**4 - 1.0
        h = np.sqrt(radicand) / (2.0 * a)
        gamma_rear = alpha - np.arccos(h)
        gamma_front = np.arccos(h / b) + alpha
    return gamma_rear, gamma_front


def closed_form_jacobian(
    pitch: float, pitch_rate: float, v_rear: float, v_front: float, wheelbase: float
) -> FloatArray:
    """Jacobian of the signed closed form at one solved sample.

    Returns:
        A 2×4 array: rows (γ1, γ2), columns (α, α̇, v1, v2), in [rad/rad], [rad/(rad/s)],
        [rad/(m/s)], [rad/(m/s)]. Used to propagate sensor noise into the pseudo-measurement
        covariance (paper §3.2). Entries are infinite near the degenerate cases.
    """
    v1, v2 = float(v_rear), float(v_front)
    p = wheelbase * float(pitch_rate)
    s = (p * p + v2 * v2 - v1 * v1) / (2.0 * p * v2)
    s = min(1.0, max(-1.0, s))
    c = np.sqrt(max(1.0 - s * s, 1e-300))
    ds_dp = (p * p - v2 * v2 + v1 * v1) / (2.0 * p * p * v2)
    ds_dv1 = -v1 / (p * v2)
    ds_dv2 = (v2 * v2 - p * p + v1 * v1) / (2.0 * p * v2 * v2)
    # θ = asin(s); β = atan2(Y, X) with Y = p − v2 s, X = v2 c (the sign of v1 cancels).
    x_, y_ = v2 * c, p - v2 * s
    norm2 = x_ * x_ + y_ * y_

    def d_beta(dp: float, dv2: float, ds: float) -> float:
        dy = dp - s * dv2 - v2 * ds
        dx = c * dv2 - v2 * (s / c) * ds
        return (x_ * dy - y_ * dx) / norm2

    dtheta = np.array([ds_dp * wheelbase, ds_dv1, ds_dv2]) / c  # w.r.t. (α̇, v1, v2)
    dbeta = np.array(
        [
            d_beta(wheelbase, 0.0, ds_dp * wheelbase),
            d_beta(0.0, 0.0, ds_dv1),
            d_beta(0.0, 1.0, ds_dv2),
        ]
    )
    jac = np.empty((2, 4))
    jac[0, 0], jac[0, 1:] = 1.0, -dbeta
    jac[1, 0], jac[1, 1:] = 1.0, dtheta
    return jac
