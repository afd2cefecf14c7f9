"""Quasi-static force model of one side of a rocker-bogie rover (DESIGN.md §4).

Side view, as in :mod:`traction.rover`: ``x`` forward, ``z`` up, angles and moments
counter-clockwise positive, the moment of a force ``F`` applied at ``p`` about ``o`` being
``(p − o) × F = (p_x − o_x) F_z − (p_z − o_z) F_x``. Wheel order is rear, middle, front.

Unknowns ``x = [T_rear, T_mid, T_front, N_rear, N_mid, N_front]`` in [N]. Wheel ``i`` touches the
ground at contact angle ``γ_i`` (the terrain slope angle at the contact). The ground pushes on it
with the normal force ``N_i`` along the contact normal ``n_i = (−sin γ_i, cos γ_i)`` and the
traction ``T_i`` along the tangent ``t_i = (cos γ_i, sin γ_i)`` (positive forward, uphill on a
climb), at the contact point ``c_i = a_i − r n_i`` (``a_i`` the axle, ``r`` the wheel radius).

Wheel torque: the moment about the axle of the contact force is
``(c_i − a_i) × (T_i t_i + N_i n_i) = −r T_i (n_i × t_i) = r T_i`` because ``n_i × t_i = −1``;
the motor balances it with ``−r T_i`` (clockwise, the forward-rolling sense). This module calls
``τ_i = r T_i`` the *drive torque*, positive when it drives the rover forward.

Free bodies. Let the *side* be one rocker, its bogie and three wheels. The motors, the wheel
bearings and the bogie pivot are internal to it. Its external loads are the three contact forces,
the weights of its parts, and what the body applies at the rocker pivot: a force (no moment about
the pivot) and the torque ``M_s`` that the differential transmits. The differential enforces
``θ_left = −θ_right`` relative to the body; by virtual work ``M_left δθ_left + M_right δθ_right =
0`` it transmits *equal* torques to the two rockers, so the body's own moment about the pivot axis
(its weight and its d'Alembert force) is shared equally: ``M_s = ½ M_body``. On terrain that is the
same under both sides the pivot force is likewise half the body's load. With ``F`` = ``net_force``
(this side's share), the rows of ``A x = b`` are:

1. Forces along the horizontal ``e_f``: ``Σ (T_i cos γ_i − N_i sin γ_i) = F``. The wheels supply
   ``F`` beyond what balances gravity; it is balanced by the d'Alembert force ``−F e_f``, which
   stands for the inertia the speed loop asks to accelerate, or for any resistance it must beat.
2. Forces along the vertical ``e_u``: ``Σ (T_i sin γ_i + N_i cos γ_i) = W``, the side's weight
   share (:attr:`~traction.rover.RockerBogie.side_weight`).
3. Moment of everything on the side about the rocker pivot ``o``:
   ``Σ_i [T_i (c_i − o) × t_i + N_i (c_i − o) × n_i]`` ``+ Σ_j (g_j − o) × (−m_j g e_u)``
   ``+ (g_body − o) × (−½ m_body g e_u − F e_f) = 0``, where ``j`` runs over the rocker, the bogie
   and the three wheels at their centres of mass ``g_j`` (from
   :meth:`~traction.rover.RockerBogie.side_geometry`), and the last term is the body's half share.
   With ``e_u = (0, 1)``: ``T_i`` has the lever ``(c_i − o)_x sin γ_i − (c_i − o)_z cos γ_i``,
   ``N_i`` the lever ``(c_i − o)_x cos γ_i + (c_i − o)_z sin γ_i``, and
   ``b_3 = g Σ_j m_j (g_j − o)_x + ½ m_body g (g_body − o)_x − F (g_body − o)_z``.
4. Moment about the bogie pivot ``q`` of the forces on the bogie subsystem (bogie, middle and
   front wheels): the middle and front contact forces and the weights of the bogie and its two
   wheels; the pivot force has no moment about ``q`` and the rear wheel does not act on it.

Included: every weight at its centre of mass; the contact geometry (contact points on the rim,
not at the axles); the differential's equal torque sharing; the d'Alembert force of ``net_force``.

Neglected, and why:

* The d'Alembert force is lumped at the body's centre of mass: the rocker, bogie and wheels'
  share of the inertia (and with it any inertial term in row 4) is left out. Speeds are a few
  cm/s, so ``net_force`` is mostly a slow speed-loop correction, and the body dominates the mass.
* ``net_force`` acts along the horizontal, where DESIGN.md §4 says "along the path": a rover
  accelerating up a slope accelerates along it. The difference is the force's vertical part,
  ``F sin(slope)``; on a 20° climb of the fsrl-microrover the least ratio is 0.6134 with a
  horizontal force against 0.5809 along the slope at the controller's 2 m/s² clamp, 0.4228
  against 0.4182 at 0.5 m/s² (a review's check, session 20). The speed loop's integrator makes
  up what the direction misses; changing it would change every closed-loop result, so it was
  left as it is.
* Dynamics (link accelerations, gyroscopic terms), rolling resistance and the wheels' own
  rotational inertia: the rover moves quasi-statically.
* Lateral effects and load transfer between the left and right sides: each side is a planar
  chain loaded with half the body. The differential shares the pitch moment equally on any
  terrain; the vertical load splits equally as long as the body's centre of mass stays midway
  between the pivots, so on terrain that differs between the sides (the body rolls) the split is
  approximate.
* Wheel sinkage and compliance: a rigid wheel touches a rigid ground at one point.

For checking that the model does not depend on the frame it is written in, ``gravity_angle``
rotates the gravity vector (and with it the horizontal ``e_f = (cos δ, sin δ)`` and vertical
``e_u = (−sin δ, cos δ)`` directions of rows 1–2) by ``δ``; rows 1–2 then balance forces along the
rotated directions and the weights act along ``−e_u``. Rotating the pose, the contact angles and
gravity together by ``δ`` leaves the solutions ``x`` unchanged.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..checks import is_real_number
from ..errors import ConfigError
from ..rover import RockerBogie, SidePose

__all__ = ["contact_points", "equilibrium", "validate_contact_angles"]

FloatArray = NDArray[np.float64]

#: Number of equilibrium rows and of unknowns.
ROWS, UNKNOWNS = 4, 6


def validate_contact_angles(contact_angles: ArrayLike, gravity_angle: float = 0.0) -> FloatArray:
    """Return the contact angles as a float array of shape (3,) in [rad].

    Args:
        contact_angles: Rear, middle and front contact angles in [rad].
        gravity_angle: Rotation of the gravity vector from ``−z`` in [rad] (see
            :func:`equilibrium`); the angles are bounded about it.

    Raises:
        ConfigError: if they are not three finite numbers within ±π/2 of ``gravity_angle``
            (the ground under each wheel; ±π/2 is a vertical face).
    """
    try:
        gamma = np.asarray(contact_angles, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"contact_angles must be three numbers [rad] (rear, middle, front): {exc}"
        ) from exc
    if gamma.shape != (3,):
        raise ConfigError(
            f"contact_angles must have shape (3,) (rear, middle, front) in [rad], got shape "
            f"{gamma.shape}; pass one side at a time"
        )
    if not np.all(np.isfinite(gamma)):
        raise ConfigError(
            f"contact_angles must be finite [rad], got {gamma.tolist()}; replace a NaN from an "
            "estimator dropout by the last valid estimate before calling the force model"
        )
    # The ground touches a wheel below its axle: a contact angle past ±π/2 would put it above
    # (the force model then finds a distribution against ground that cannot be there).
    if np.any(np.abs(gamma - gravity_angle) > 0.5 * math.pi):
        hint = (
            "; they look like degrees: pass radians (math.radians)"
            if np.any(np.abs(gamma) > math.pi) and np.all(np.abs(gamma) < 90.0)
            else ""
        )
        about = f" of the gravity angle {gravity_angle}" if gravity_angle else ""
        raise ConfigError(
            f"contact_angles must be within ±π/2 rad{about} (±90°, a vertical face; the ground "
            f"is under the wheels), got {gamma.tolist()}{hint}"
        )
    return gamma


def _finite(name: str, value: float, unit: str) -> float:
    if not is_real_number(value):  # a string or a bool is a mistake, not a number
        raise ConfigError(f"{name} must be a number in [{unit}], got {value!r}")
    out = float(value)
    if not math.isfinite(out):
        raise ConfigError(f"{name} must be finite in [{unit}], got {value!r}")
    return out


def _validate_pose(pose: SidePose) -> None:
    if not isinstance(pose, SidePose):
        raise ConfigError(
            f"pose must be a SidePose(body_pitch, rocker_angle, bogie_angle) in [rad], got "
            f"{type(pose).__name__} {pose!r}"
        )
    for key in ("body_pitch", "rocker_angle", "bogie_angle"):
        _finite(f"pose.{key}", getattr(pose, key), "rad")


def contact_points(rover: RockerBogie, pose: SidePose, contact_angles: ArrayLike) -> FloatArray:
    """Contact points ``a_i − r n_i`` of the rear, middle and front wheels, shape (3, 2), in [m]
    relative to the rocker pivot.

    Raises:
        ConfigError: for malformed contact angles or a non-finite pose.
    """
    gamma = validate_contact_angles(contact_angles)
    _validate_pose(pose)
    axles = rover.side_geometry(pose).axles
    normals = np.stack([-np.sin(gamma), np.cos(gamma)], axis=1)
    return np.asarray(axles - rover.wheel_radius * normals, dtype=float)


def equilibrium(
    rover: RockerBogie,
    pose: SidePose,
    contact_angles: ArrayLike,
    net_force: float = 0.0,
    *,
    gravity_angle: float = 0.0,
) -> tuple[FloatArray, FloatArray]:
    """Quasi-static equilibrium of one side as ``A x = b`` (see the module docstring).

    Args:
        rover: The geometry and masses.
        pose: The side's configuration.
        contact_angles: Rear, middle and front contact angles in [rad].
        net_force: Horizontal force the wheels must supply beyond gravity, positive forward,
            in [N] (this side's share).
        gravity_angle: Rotation of the gravity vector from ``−z`` in [rad], counter-clockwise;
            0 in a level world frame.

    Returns:
        ``(A, b)``: ``A`` of shape (4, 6) and ``b`` of shape (4,), for the unknowns
        ``x = [T_rear, T_mid, T_front, N_rear, N_mid, N_front]`` in [N]. Rows 1–2 are force
        balances in [N], rows 3–4 moment balances about the rocker and bogie pivots in [N·m].

    Raises:
        ConfigError: if the contact angles are not three finite numbers within ±π/2 of the
            gravity angle, or the pose, the net force or the gravity angle are not finite.
    """
    delta = _finite("gravity_angle", gravity_angle, "rad")
    gamma = validate_contact_angles(contact_angles, delta)
    _validate_pose(pose)
    force = _finite("net_force", net_force, "N")
    A, b = _equilibrium_rows(rover, pose, gamma.tolist(), force, delta)
    return np.array(A).reshape(ROWS, UNKNOWNS), np.array(b)


class _SideFrame(NamedTuple):
    """What a side's equilibrium rows share for every set of contact angles: the wheel radius
    [m], the rocker pivot ``(ox, oz)``, the bogie pivot ``(qx, qz)`` and the axles [m], and the
    gravity angle ``delta`` [rad]."""

    r: float
    ox: float
    oz: float
    qx: float
    qz: float
    axles: list[list[float]]
    delta: float


def _side_frame(
    rover: RockerBogie, pose: SidePose, force: float, delta: float
) -> tuple[_SideFrame, list[float]]:
    """The side's :class:`_SideFrame` and the right-hand side ``b`` of :func:`equilibrium`,
    which does not depend on the contact angles; without validation."""
    geo = rover.side_geometry(pose)
    g = rover.gravity
    cd, sd = math.cos(delta), math.sin(delta)
    ox, oz = geo.rocker_pivot.tolist()
    qx, qz = geo.bogie_pivot.tolist()
    axles = geo.axles.tolist()

    def lever(point: list[float], pivot_x: float, pivot_z: float) -> float:
        """(point − pivot) × e_u: the lever arm of a vertical (along e_u) load [m]."""
        return (point[0] - pivot_x) * cd + (point[1] - pivot_z) * sd

    # Weights −m g e_u: their moment about a pivot is −m g lever; b holds minus the external moment.
    wheel_w = rover.wheel_mass * g
    rocker_arms = (
        rover.rocker_mass * g * lever(geo.rocker_cg.tolist(), ox, oz)
        + rover.bogie_mass * g * lever(geo.bogie_cg.tolist(), ox, oz)
        + wheel_w * sum(lever(a, ox, oz) for a in axles)
    )
    body = geo.body_cg.tolist()
    body_x, body_z = body[0] - ox, body[1] - oz
    # Half the body's weight, and the d'Alembert force −F e_f: (g_b − o) × (−F e_f).
    b3 = (
        rocker_arms
        + 0.5 * rover.body_mass * g * lever(body, ox, oz)
        + force * (body_x * sd - body_z * cd)
    )
    b4 = rover.bogie_mass * g * lever(geo.bogie_cg.tolist(), qx, qz) + wheel_w * (
        lever(axles[1], qx, qz) + lever(axles[2], qx, qz)
    )
    frame = _SideFrame(rover.wheel_radius, ox, oz, qx, qz, axles, delta)
    return frame, [force, rover.side_weight, b3, b4]


def _wheel_entries(frame: _SideFrame, i: int, gamma: float) -> tuple[float, ...]:
    """Wheel ``i``'s traction and normal-force coefficients in the four rows, as
    ``(t_1, n_1, t_2, n_2, t_3, n_3, t_4, n_4)`` (row 4's are 0 for the rear wheel)."""
    c, s = math.cos(gamma), math.sin(gamma)
    # t = (c, s), n = (-s, c); contact point p = axle - r n.
    axle = frame.axles[i]
    px, pz = axle[0] + frame.r * s, axle[1] - frame.r * c
    cr, sr = math.cos(gamma - frame.delta), math.sin(gamma - frame.delta)
    ax, az = px - frame.ox, pz - frame.oz
    t4 = n4 = 0.0
    if i > 0:
        bx, bz = px - frame.qx, pz - frame.qz
        t4, n4 = bx * s - bz * c, bx * c + bz * s
    # t·e_f, n·e_f; t·e_u, n·e_u; (p-o)×t, (p-o)×n; (p-q)×t, (p-q)×n.
    return (cr, -sr, sr, cr, ax * s - az * c, ax * c + az * s, t4, n4)


def _assemble_rows(entries: list[tuple[float, ...]]) -> list[float]:
    """``A`` of :func:`equilibrium`, row-major, from the three wheels' :func:`_wheel_entries`."""
    rows = [0.0] * (ROWS * UNKNOWNS)
    for i, e in enumerate(entries):
        for row in range(ROWS):
            rows[row * UNKNOWNS + i] = e[2 * row]
            rows[row * UNKNOWNS + 3 + i] = e[2 * row + 1]
    return rows


def _equilibrium_rows(
    rover: RockerBogie, pose: SidePose, gamma: list[float], force: float, delta: float
) -> tuple[list[float], list[float]]:
    """The rows of :func:`equilibrium` as plain lists (``A`` row-major), without validation.

    Scalar arithmetic on purpose: this runs in the control loop, where numpy's per-call overhead
    on three-element arrays would cost more than the arithmetic.
    """
    frame, b = _side_frame(rover, pose, force, delta)
    return _assemble_rows([_wheel_entries(frame, i, gamma[i]) for i in range(3)]), b
