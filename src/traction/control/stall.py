"""Contact angles of a stalled rover from its statics: what kinematics cannot see.

A rover whose wheels have stopped against an obstacle tells its kinematic estimators nothing:
pitch, joint angles and wheel speeds all stand still, so the estimated contact angles stay at
their last (flat-ground) values while the wheel at the face is pushed back by a normal force
tilted by tens of degrees. The force model then distributes the torque as for flat ground, the
wheel at the face never gets the torque that would lift it, and the rover stays stuck
(``docs/results/closed-loop-analysis.md``, the ``step`` preset).

The applied torques carry the missing information. A stalled side is static, so its ground
forces balance its weights with no d'Alembert force, and each wheel's traction is its torque over
the wheel radius (the wheels do not accelerate). The side's four equilibrium rows
(:func:`~traction.control.statics.equilibrium`) then hold four unknowns: the three normal forces
and the contact angle of one wheel, the others kept at their estimates.
:func:`stalled_contact_angle` solves them: the angle at which the 4 × 4 matrix
``[A_N(γ) | b(γ) − A_T(γ) T]`` is singular, so that some normal forces ``N`` balance the side,
with all of them positive.

Statics alone cannot say *which* wheel meets the face: every hypothesis has a solution. The
:class:`StallObserver` picks the leading wheel in the direction of travel (the one on ground no
wheel has crossed) and remembers, by odometry, where that face was; a later stall with a trailing
wheel at a remembered face is put on that wheel. This is Iagnemma and Dubowsky's force-based
view of the contact, used only where their kinematic estimator is blind.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from ..checks import is_finite_number
from ..errors import ConfigError
from ..rover import RockerBogie, SidePose
from .base import check_period
from .statics import (
    _assemble_rows,
    _side_frame,
    _validate_pose,
    _wheel_entries,
    validate_contact_angles,
)

__all__ = ["StallObserver", "StalledAngle", "stalled_contact_angle"]

FloatArray = NDArray[np.float64]

#: Wheel indices within a side.
REAR, MIDDLE, FRONT = 0, 1, 2

#: Grid points whose determinants are computed in one call (the default 1° grid to 85° is one).
_GRID_BATCH = 128


class _Face(NamedTuple):
    """A face a side met: where along the travelled distance [m], in which direction of travel
    (+1 forward, −1 reversing), and after how much path travelled either way [m]."""

    position: float
    direction: float
    path: float


@dataclass
class _Episode:
    """One stall of one side: the wheel solved for, whether its face is not yet remembered,
    the last angle solved for it [rad] (NaN before the first), and how far the side's median
    wheel has rolled since the stall began [m]."""

    wheel: int
    new_face: bool
    angle: float
    rolled: float


@dataclass(frozen=True)
class StalledAngle:
    """A stalled side's force-consistent contact angle for one wheel.

    Attributes:
        wheel: 0 rear, 1 middle, 2 front.
        angle: The wheel's contact angle in [rad].
        normal_forces: The three normal forces that balance the side with it, in [N].
    """

    wheel: int
    angle: float
    normal_forces: FloatArray


def _matrices(A: FloatArray, b: FloatArray, tractions: FloatArray) -> FloatArray:
    """``[A_N | b − A_T T]`` for a stack of equilibrium matrices ``A`` (shape (..., 4, 6))."""
    rhs = b - A[..., :3] @ tractions
    return np.concatenate([A[..., 3:], rhs[..., None]], axis=-1)


def stalled_contact_angle(
    rover: RockerBogie,
    pose: SidePose,
    contact_angles: FloatArray,
    tractions: FloatArray,
    wheel: int,
    *,
    max_angle: float = math.radians(85.0),
    resolution: float = math.radians(1.0),
) -> StalledAngle | None:
    """The contact angle of ``wheel`` at which a static side balances its tractions.

    Starting from the wheel's current angle, the search goes the way the net traction pushes
    (up for a forward push, which a face resists by tilting its normal back), over a grid of
    ``resolution`` up to ``max_angle`` in magnitude, and refines the first sign change of the
    determinant by bisection. The first root with all normal forces positive is returned.

    Args:
        rover: Geometry and masses.
        pose: The side's measured body pitch, rocker and bogie angles.
        contact_angles: Rear, middle and front contact angles in [rad]; all but ``wheel`` are
            kept.
        tractions: The three wheels' tractions ``τ / r`` in [N], forward positive.
        wheel: 0 rear, 1 middle, 2 front.
        max_angle: Largest magnitude searched, in [rad].
        resolution: Grid step of the search, in [rad].

    Returns:
        The solution, or None when no angle within range balances the side with positive
        normal forces (no push, a push too small to need a face beyond the current angle, or
        one no single wheel can explain).

    Raises:
        ConfigError: for a malformed wheel index, contact angles, pose, tractions or search
            settings.
    """
    if wheel not in (REAR, MIDDLE, FRONT):
        raise ConfigError(f"wheel must be 0 (rear), 1 (middle) or 2 (front), got {wheel!r}")
    gamma = validate_contact_angles(contact_angles).tolist()
    _validate_pose(pose)
    try:
        T = np.asarray(tractions, dtype=float)
    except (TypeError, ValueError) as exc:
        raise ConfigError(
            f"tractions must be three numbers [N] (rear, middle, front): {exc}"
        ) from exc
    if T.shape != (3,) or not np.all(np.isfinite(T)):
        raise ConfigError(
            f"tractions must be three finite numbers [N] (rear, middle, front), got {T.tolist()}"
        )
    if not (is_finite_number(max_angle) and 0 < max_angle < 0.5 * math.pi):
        raise ConfigError(f"max_angle must be in (0, π/2) rad, got {max_angle!r}")
    if not (is_finite_number(resolution) and resolution > 0):
        raise ConfigError(f"resolution must be a number > 0 [rad], got {resolution!r}")
    push = float(np.sum(T))
    if push == 0.0:
        return None
    direction = 1.0 if push > 0 else -1.0
    start = gamma[wheel]
    if direction * start >= max_angle:
        return None  # already at the end of the range the search covers

    # Only the wheel's own coefficients change with its angle: the geometry, the right-hand side
    # and the other wheels' columns are computed once.
    frame, b_list = _side_frame(rover, pose, 0.0, 0.0)
    b_vec = np.array(b_list)
    base = _assemble_rows([_wheel_entries(frame, i, gamma[i]) for i in range(3)])
    slots = [(2 * row, 6 * row + wheel) for row in range(4)]

    def rows(angle: float) -> list[float]:
        """``A`` row-major with ``wheel`` at ``angle``."""
        trial = base.copy()
        e = _wheel_entries(frame, wheel, angle)
        for k, j in slots:
            trial[j], trial[j + 3] = e[k], e[k + 1]
        return trial

    def matrix(angle: float) -> FloatArray:
        """``[A_N | b − A_T T]`` with ``wheel`` at ``angle``."""
        return _matrices(np.array(rows(angle)).reshape(4, 6), b_vec, T)

    def refine(lo: float, f_lo: float, hi: float) -> StalledAngle | None:
        """Bisect the sign change between ``lo`` and ``hi``; the root if it is physical."""
        a, fa, b_ = lo, f_lo, hi
        for _ in range(30):  # bisection to ~resolution / 2**30
            mid = 0.5 * (a + b_)
            fm = float(np.linalg.det(matrix(mid)))
            if math.copysign(1.0, fm) == math.copysign(1.0, fa):
                a, fa = mid, fm
            else:
                b_ = mid
        angle = 0.5 * (a + b_)
        M = matrix(angle)
        A_N, rhs = M[:, :3], M[:, 3]
        normals = np.asarray(np.linalg.lstsq(A_N, rhs, rcond=None)[0], dtype=np.float64)
        balanced = np.linalg.norm(A_N @ normals - rhs) <= 1e-6 * (1.0 + np.linalg.norm(rhs))
        return StalledAngle(wheel, angle, normals) if balanced and np.all(normals > 0.0) else None

    # The grid's determinants in batches (one call for the default grid), then the first sign
    # change that refines to a physical root.
    span = max_angle - direction * start
    steps = max(1, math.ceil(span / resolution))
    lo, f_lo, have_lo = start, 0.0, False
    for first in range(0, steps + 1, _GRID_BATCH):
        grid = [
            start + direction * min(k * resolution, span) if k else start
            for k in range(first, min(first + _GRID_BATCH, steps + 1))
        ]
        stack = np.array([rows(angle) for angle in grid]).reshape(len(grid), 4, 6)
        for hi, f_hi in zip(grid, np.linalg.det(_matrices(stack, b_vec, T)).tolist(), strict=True):
            if have_lo and (f_lo == 0.0 or math.copysign(1.0, f_lo) != math.copysign(1.0, f_hi)):
                solution = refine(lo, f_lo, hi)
                if solution is not None:
                    return solution
            lo, f_lo, have_lo = hi, f_hi, True
    return None


class StallObserver:
    """Replaces the contact angle of the wheel at a face while a side stands stalled.

    A side *stands still* when a speed is asked for and, over the last ``hold_time``, each of
    its three wheels turned (on the mean of its encoder readings) less than ``stall_fraction``
    of what the target speed would have turned it. It *stalls* when it first stands still,
    and the stall lasts until its median wheel has rolled ``release_distance``. While it
    lasts, the observer
    solves :func:`stalled_contact_angle` for one wheel from the torques applied in the previous
    period and hands the controller that angle in place of the estimate.

    Which wheel: one standing (by odometry, the integral of the body speed) within
    ``face_tolerance`` of a face remembered from an earlier stall met in the same direction of
    travel, the nearest such; otherwise the leading wheel in the direction of travel, and its
    position is remembered as a face once statics puts one there. The odometry integrates
    the wheel encoders, so it over-counts where the wheels slip: the tolerance grows by
    ``odometry_slip`` of the distance travelled since the face was met.

    Which angle: while the side's wheels stand still, statics' (when it finds one beyond the
    estimate by at least ``min_change``); where it finds none, or once a wheel starts to roll
    (statics no longer holds), the last solved angle is held until the stall ends; but never
    short of the estimate in the direction of travel.

    Args:
        rover: Geometry and masses.
        dt: Control period in [s].
        stall_fraction: Mean wheel speed over the window below which a wheel counts as
            standing still, as a fraction of the target speed.
        hold_time: The window over which a side's wheels must have stood still before it counts
            as stalled, in [s] (``round(hold_time / dt)`` control periods, at least one).
            Longer than a start from rest, so that the speed loop's acceleration is not taken
            for a face; the default was chosen on training steps
            (docs/results/stall-hold-tuning.md).
        face_tolerance: How close (along the travelled distance) a wheel must stand to a
            remembered face to be put against it, in [m]; default the wheel radius.
        odometry_slip: Growth of that tolerance per metre travelled since the face was met
            (dimensionless): the odometry's error from wheel slip. 0.25 by default: on the
            Sojourner's step (examples/scenarios/sojourner-step.toml, seed 0) the odometry
            over-counted the 0.21 m from the front wheel's stall to the middle wheel's by
            0.07 m, and the middle wheel stood 0.0653 m from the face by odometry, just
            beyond the radius.
        min_change: Smallest change from the estimate worth reporting, in [rad]; below it the
            estimate is kept (a stalled rover on flat ground barely pushes).
        release_distance: A stall ends when the side's median wheel has rolled this far since
            it began, in [m] (default the wheel radius), or when the target speed is zero.
            Statics is solved only while all three wheels stand still; in between the last
            solved angle is held, so a wheel that starts to climb keeps the torque that
            started it.
    """

    def __init__(
        self,
        rover: RockerBogie,
        dt: float,
        *,
        stall_fraction: float = 0.1,
        hold_time: float = 0.15,
        face_tolerance: float | None = None,
        odometry_slip: float = 0.25,
        min_change: float = math.radians(3.0),
        release_distance: float | None = None,
    ) -> None:
        tolerance = rover.wheel_radius if face_tolerance is None else face_tolerance
        release = rover.wheel_radius if release_distance is None else release_distance
        for key, v in (
            ("stall_fraction", stall_fraction),
            ("hold_time", hold_time),
            ("release_distance", release),
        ):
            if not (is_finite_number(v) and v > 0):
                raise ConfigError(f"stall observer: {key} must be a number > 0, got {v!r}")
        for key, v in (
            ("face_tolerance", tolerance),
            ("odometry_slip", odometry_slip),
            ("min_change", min_change),
        ):
            if not (is_finite_number(v) and v >= 0):
                raise ConfigError(f"stall observer: {key} must be a number >= 0, got {v!r}")
        self.rover = rover
        self.dt = check_period(dt)
        self.stall_fraction = float(stall_fraction)
        self.hold_time = float(hold_time)
        self.face_tolerance = float(tolerance)
        self.odometry_slip = float(odometry_slip)
        self.min_change = float(min_change)
        self.release_distance = float(release)
        self.reset()

    def reset(self) -> None:
        """Forget the odometry, the remembered faces and the stall timers."""
        self._distance = 0.0
        #: The path length travelled, either way [m].
        self._path = 0.0
        # Per side, every face met.
        self._faces: list[list[_Face]] = [[], []]
        n = max(1, round(self.hold_time / self.dt))
        self._windows: list[deque[FloatArray]] = [deque(maxlen=n), deque(maxlen=n)]
        # Per side, during a stall: the wheel solved for, and whether its face is new (not yet
        # remembered); None between stalls.
        self._episode: list[_Episode | None] = [None, None]

    @property
    def active(self) -> tuple[bool, bool]:
        """Whether each side (left, right) counts as stalled at the last update."""
        return (self._episode[0] is not None, self._episode[1] is not None)

    @property
    def faces(self) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """The remembered faces per side, as positions along the travelled distance [m]."""
        return (
            tuple(face.position for face in self._faces[0]),
            tuple(face.position for face in self._faces[1]),
        )

    def update(
        self,
        poses: tuple[SidePose, SidePose],
        contact_angles: FloatArray,
        wheel_rates: FloatArray,
        applied_torques: FloatArray,
        target_speed: float,
        speed: float,
    ) -> FloatArray:
        """The contact angles for the force model this step.

        Args:
            poses: Each side's measured pose (left, right).
            contact_angles: The estimator's six contact angles in [rad].
            wheel_rates: The six measured wheel rates in [rad/s] (NaN for a dropout).
            applied_torques: The six torques applied over the last period, in [N·m].
            target_speed: The speed asked for, in [m/s].
            speed: The controller's body speed estimate, in [m/s] (for odometry).

        Returns:
            Six contact angles in [rad]: the estimates, with one wheel's replaced on each
            stalled side where statics gives an angle.
        """
        if math.isfinite(speed):
            self._distance += speed * self.dt
            self._path += abs(speed) * self.dt
        out = np.array(contact_angles, dtype=float)
        r = self.rover.wheel_radius
        threshold = self.stall_fraction * abs(target_speed) / r
        direction = 1.0 if target_speed >= 0 else -1.0
        for side in range(2):
            rates = np.asarray(wheel_rates[3 * side : 3 * side + 3], dtype=float)
            finite = bool(np.all(np.isfinite(rates)))
            window = self._windows[side]
            window.append(rates)
            # Standing still: over the last hold_time, every wheel of the side turned less than
            # stall_fraction of what the target speed would have turned it. A mean over the
            # window, not each reading: at low speeds the encoder noise alone can exceed the
            # threshold.
            still = False
            if target_speed != 0.0 and len(window) == window.maxlen:
                recent = np.asarray(window)  # (window, 3), converted once for both tests
                with np.errstate(over="ignore"):  # a corrupt 1e308 rad/s reading: not still
                    still = bool(np.isfinite(recent).all()) and bool(
                        np.all(np.abs(recent.mean(axis=0)) < threshold)
                    )
            pose = poses[side]
            episode = self._episode[side]
            if episode is None:
                if not still:
                    continue
                wheel, new_face = self._which_wheel(side, pose, direction)
                episode = self._episode[side] = _Episode(wheel, new_face, math.nan, 0.0)
            else:
                if finite:
                    episode.rolled += float(np.median(rates)) * r * self.dt
                if target_speed == 0.0 or abs(episode.rolled) >= self.release_distance:
                    # The side has rolled on (or no speed is asked for): the estimates take
                    # over.
                    self._episode[side] = None
                    continue
            angles = out[3 * side : 3 * side + 3]
            wheel = episode.wheel
            estimate = float(angles[wheel])
            # Statics holds while the wheels do not accelerate: beyond the window's mean, the
            # latest reading must also sit within the noise of the window (three of its sample
            # standard deviations, or the threshold, whichever is wider), so that a wheel
            # starting to roll ends the solving at once.
            if still:
                spread = recent.std(axis=0, ddof=1) if len(recent) > 1 else np.zeros(3)
                still = bool(np.all(np.abs(rates) < np.maximum(threshold, 3.0 * spread)))
            if still:
                # Standing still: statics holds, and its angle replaces the estimate.
                solution = stalled_contact_angle(
                    self.rover, pose, angles, applied_torques[3 * side : 3 * side + 3] / r, wheel
                )
                if solution is not None and abs(solution.angle - estimate) >= self.min_change:
                    episode.angle = solution.angle
                    if episode.new_face:
                        position = float(self._positions(pose)[wheel])
                        self._faces[side].append(_Face(position, direction, self._path))
                        episode.new_face = False
            if math.isfinite(episode.angle):
                # The last solved angle is held where statics finds none (the push needs a face
                # steeper than the search covers, or a wheel starts to roll), but never short of
                # the estimate in the direction of the push: a face the estimator sees as
                # steeper is steeper. (Withdrawing it instead made the statics–QP loop
                # oscillate: the QP's torques for a steeper face imply a steeper one still, up
                # to the end of the search, where the angle fell back to the estimate.)
                out[3 * side + wheel] = direction * max(
                    direction * episode.angle, direction * estimate
                )
        return out

    def _positions(self, pose: SidePose) -> FloatArray:
        """The three wheels' positions along the travelled distance [m]."""
        axles = self.rover.side_geometry(pose).axles
        return self._distance + np.asarray(axles[:, 0], dtype=float)

    def _which_wheel(self, side: int, pose: SidePose, direction: float) -> tuple[int, bool]:
        """The wheel to solve for at the start of a stall, and whether its face is new. Only
        faces met in the same direction of travel count: a step up driving forward is a step
        down reversing."""
        positions = self._positions(pose)
        best, best_gap = -1, math.inf
        for face in self._faces[side]:
            if face.direction != direction:
                continue
            tolerance = self.face_tolerance + self.odometry_slip * (self._path - face.path)
            for wheel in range(3):
                gap = abs(float(positions[wheel]) - face.position)
                if gap <= tolerance and gap <= best_gap:
                    best, best_gap = wheel, gap
        if best >= 0:
            return best, False
        return (FRONT if direction > 0 else REAR), True
