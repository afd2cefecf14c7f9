"""Ground truth of the simulated rover at one control step."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["Truth", "slip_ratio"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Truth:
    """What really happened, at the end of a control step. Per-wheel arrays have shape (6,)
    (left rear, middle, front, right rear, middle, front).

    Attributes:
        t: Simulated time in [s].
        body_position: The body's centre of mass in the world, in [m] (PyBullet's base frame;
            it sits ``body_cg`` from the rocker pivot, 2 cm above it on the presets).
        body_velocity: Its linear velocity in [m/s], averaged over the last control period.
        body_pitch: Nose-up pitch in [rad].
        body_roll: Roll (left side up positive) in [rad].
        body_pitch_rate: In [rad/s].
        body_roll_rate: In [rad/s].
        rocker_angles: (left, right) relative to the body, nose-up positive, in [rad].
        bogie_angles: (left, right) relative to the rockers, in [rad].
        rocker_rates: In [rad/s].
        bogie_rates: In [rad/s].
        wheel_rates: Wheel spin rates, forward rolling positive, in [rad/s].
        contact_angles: Terrain slope angle at each wheel's contact point in [rad] (NaN when
            the wheel is off the ground).
        normal_angles: Contact angle implied by the contact normal in [rad] (cross-check).
        in_contact: Whether each wheel touches the ground.
        wheel_velocity: Wheel-centre velocities, shape (6, 3), in [m/s], averaged over the last
            control period.
        slip: Slip ratio (DESIGN.md §6) over the last control period, from the wheel centre's
            displacement along the contact tangent and the wheel's spin angle relative to the
            ground; NaN where undefined.
        normal_force: Total normal force on each wheel in [N].
        traction_force: Friction force along the path tangent on each wheel in [N].
        torques: Torques applied over the step in [N·m].
        slip_speed: How fast each wheel's rim slides over the ground, ``|r ω − v_t|`` in
            [m/s], from the same spin and tangential speed as ``slip`` (NaN off the ground);
            None where a backend does not give it.
    """

    t: float
    body_position: FloatArray
    body_velocity: FloatArray
    body_pitch: float
    body_roll: float
    body_pitch_rate: float
    body_roll_rate: float
    rocker_angles: FloatArray
    bogie_angles: FloatArray
    rocker_rates: FloatArray
    bogie_rates: FloatArray
    wheel_rates: FloatArray
    contact_angles: FloatArray
    normal_angles: FloatArray
    in_contact: NDArray[np.bool_]
    wheel_velocity: FloatArray
    slip: FloatArray
    normal_force: FloatArray
    traction_force: FloatArray
    torques: FloatArray
    slip_speed: FloatArray | None = None


def slip_ratio(v: FloatArray, r_omega: FloatArray, eps: float = 1e-4) -> FloatArray:
    """Slip ratio per DESIGN.md §6: driving (rω ≥ v) ``1 − v/(rω)``, braking (v > rω)
    ``rω/v − 1``, clipped to [−1, 1]; NaN where both speeds are below ``eps`` [m/s].

    Signs are handled for reversing: the formulas apply to the magnitudes along the direction
    of travel.
    """
    v = np.asarray(v, float)
    w = np.asarray(r_omega, float)
    direction = np.where(np.abs(w) >= np.abs(v), np.sign(w), np.sign(v))
    va, wa = v * direction, w * direction
    with np.errstate(divide="ignore", invalid="ignore"):
        driving = 1.0 - va / wa
        braking = wa / va - 1.0
        s = np.where(wa >= va, driving, braking)
    s = np.clip(s, -1.0, 1.0)
    return np.where((np.abs(v) < eps) & (np.abs(w) < eps), np.nan, s)
