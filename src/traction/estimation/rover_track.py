"""A check of a rover log's sign conventions: do the wheels of each side ride one track?

The three wheels of a side roll over the same ground, one after the other. With the right
signs, the heights at which the pitch and the joint angles put the three axles, laid out
along the distance the wheel encoders measured, fit a single wheel-centre track ``c(x)``
to within the sensors' noise. A flipped ``bogie_<side>`` or ``pitch`` column tilts the
bogie or the whole side the wrong way at every bump, and wheel rates of the wrong sign lay
the axles out along the track in reverse: either way the heights no longer agree.

For each side, :func:`joint_sign_fits` fits the track by linear least squares under the
log's signs and under each sign flip, and reports each fit's RMS height residual:

* unknowns: the track height on a grid of cells along x, and the rocker pivot's height at
  every row (eliminated in closed form);
* equations: ``c(x_w) - Z = z_w`` for the rear, middle and front axle ``w`` at every moving
  row, with ``(x_w, z_w)`` relative to the rocker pivot from :class:`~traction.rover.RockerBogie`;
* a small penalty on the track's second difference, so that cells no axle visits stay
  defined; rows more than five robust standard deviations off the first solve are left out
  of the second (spikes);
* the pivot's horizontal travel: the wheel speeds ``r ω`` times the cosine of the track's
  slope under each wheel (the body pitch's on the first pass, the fitted track's, at most
  35°, on two more), less the axles' own horizontal motion about the pivot.

Flipping every angle at once mirrors the ground upside down, which fits as well to first
order. So the sixteen sign combinations of a side fall into eight classes
(:data:`SIGN_CLASSES`), each with its mirror. When a side's rocker barely moves, as on
ground that is the same under both sides, flipping the rocker changes nothing, and a flipped
bogie cannot be told from a flipped pitch: both are named.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg import solveh_banded

from ..rover import SIDE_NAMES, RockerBogie
from .rover_log import SIDES, RoverLog

__all__ = [
    "JointSignFit",
    "SignSuspicion",
    "joint_sign_fits",
    "joint_sign_suspicions",
    "joint_sign_warnings",
    "track_residual",
]

FloatArray = NDArray[np.float64]

#: The sign classes, by the columns each flips: ``pitch`` (with ``pitch_rate``), the side's
#: ``rocker`` and ``bogie`` angles, and ``omega``, the side's three wheel rates. A class stands
#: for its mirror too (every angle flipped, the ground upside down), which fits as well to
#: first order. The first is the log as it is.
SIGN_CLASSES: tuple[tuple[str, ...], ...] = (
    (),
    ("bogie",),
    ("rocker",),
    ("pitch",),
    ("omega",),
    ("omega", "bogie"),
    ("omega", "rocker"),
    ("omega", "pitch"),
)
#: A class fits clearly worse than the best when its residual is this many times the best's.
WORSE_RATIO = 2.0
#: Classes within this factor of the best residual cannot be told apart.
TIE_RATIO = 1.5
#: Fewest moving rows, and least travel in rover lengths, for a verdict.
MIN_ROWS = 100
MIN_TRAVEL_LENGTHS = 1.5
#: Most rows fitted; longer logs are sampled evenly.
MAX_ROWS = 3000
#: Slowest mean wheel speed of a row that counts as moving [m/s].
MOVING_SPEED = 0.005
_PASSES = 3
#: Steepest track slope the travel is corrected for (tan 35°).
MAX_SLOPE = math.tan(math.radians(35.0))
#: Rows whose residual passes this many robust standard deviations are left out.
OUTLIER_SCALES = 5.0


@dataclass(frozen=True)
class JointSignFit:
    """How well one side's axle heights fit one track under each sign class.

    Attributes:
        side: ``"l"`` or ``"r"``.
        residuals_m: RMS height residual [m] of each class of :data:`SIGN_CLASSES`, in its
            order (a class's is the smaller of its two mirror-image fits).
        rows: Rows fitted (moving, complete).
        travel_m: Distance the side travelled over those rows [m].
    """

    side: str
    residuals_m: tuple[float, ...]
    rows: int
    travel_m: float

    @property
    def best(self) -> float:
        """The smallest residual [m]."""
        return min(self.residuals_m)

    @property
    def logged_fits(self) -> bool:
        """Whether the log's own signs fit about as well as any flip."""
        return self.residuals_m[0] <= WORSE_RATIO * self.best

    def better_flips(self) -> list[tuple[str, ...]]:
        """The classes other than the log's that fit within :data:`TIE_RATIO` of the best."""
        return [
            flips
            for flips, r in zip(SIGN_CLASSES[1:], self.residuals_m[1:], strict=True)
            if r <= TIE_RATIO * self.best
        ]


def _axles(
    rover: RockerBogie, rocker_pitch: FloatArray, bogie_pitch: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Rear, middle and front axle (x, z) relative to the rocker pivot, each shape (n, 3) [m]."""
    cr, sr = np.cos(rocker_pitch), np.sin(rocker_pitch)
    cb, sb = np.cos(bogie_pitch), np.sin(bogie_pitch)

    def turn(c: FloatArray, s: FloatArray, p: tuple[float, float]) -> tuple[FloatArray, FloatArray]:
        return c * p[0] - s * p[1], s * p[0] + c * p[1]

    px, pz = turn(cr, sr, rover.bogie_pivot)
    rx, rz = turn(cr, sr, rover.rear_axle)
    mx, mz = turn(cb, sb, rover.middle_axle)
    fx, fz = turn(cb, sb, rover.front_axle)
    return np.stack([rx, px + mx, px + fx], axis=1), np.stack([rz, pz + mz, pz + fz], axis=1)


def _fill(values: FloatArray) -> FloatArray:
    """Carry each column's last finite value forward (and the first back) over NaN."""
    out = values.copy()
    for k in range(out.shape[1]):
        col = out[:, k]
        ok = np.isfinite(col)
        if not np.any(ok):
            col[:] = 0.0
            continue
        idx = np.where(ok, np.arange(col.size), 0)
        np.maximum.accumulate(idx, out=idx)
        first = int(np.argmax(ok))
        idx[:first] = first
        out[:, k] = col[idx]
    return out


def _solve_banded(N: sp.sparray | sp.spmatrix, rhs: FloatArray) -> FloatArray:
    """Solve ``N c = rhs`` for a sparse symmetric positive definite banded ``N``.

    The track's normal matrix couples cells as far apart as the rear and front axles, a
    bandwidth of about 60 cells however long the log, so a banded Cholesky factorisation
    costs far less than a general sparse one.
    """
    coo = sp.coo_matrix(N)
    upper = coo.row <= coo.col
    rows, cols, vals = coo.row[upper], coo.col[upper], coo.data[upper]
    band = int(np.max(cols - rows)) if cols.size else 0
    ab = np.zeros((band + 1, N.shape[0]))
    np.add.at(ab, (band + rows - cols, cols), vals)
    return np.asarray(solveh_banded(ab, rhs), dtype=float)


def _fit_track(
    x: FloatArray, z: FloatArray, cell: float, smooth: float, span: float
) -> tuple[float, FloatArray, float]:
    """Least-squares track through axle positions ``x``, ``z`` (shape (n, 3)) [m].

    Returns the RMS residual [m], the track's slope at the cells (a central difference over
    ``span`` [m] either side), and the first cell's x [m].
    """
    x0 = float(x.min())
    cells = math.ceil((float(x.max()) - x0) / cell) + 2
    u = (x - x0) / cell
    i = np.floor(u).astype(np.int64)
    f = u - i
    n = x.shape[0]
    # Each row's three equations less their mean: the pivot height drops out exactly.
    rows = np.repeat(np.arange(3 * n), 6).reshape(n, 3, 6)
    cols = np.broadcast_to(np.concatenate([i, i + 1], axis=1)[:, None, :], (n, 3, 6))
    w = np.concatenate([1.0 - f, f], axis=1)[:, None, :]
    centre = np.eye(3)[None, :, :] - 1.0 / 3.0
    vals = np.concatenate([centre, centre], axis=2) * w
    A = sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * n, cells))
    b = (z - z.mean(axis=1, keepdims=True)).ravel()
    D = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(cells - 2, cells), dtype=float)
    smoothing = smooth**2 * (D.T @ D) + 1e-12 * sp.identity(cells)
    keep = np.ones(n)
    for _ in range(2):
        # The second solve leaves out the rows far off the first: a spike in one angle
        # would otherwise count against every sign hypothesis alike.
        weights = sp.diags(np.repeat(keep, 3))
        c = _solve_banded(A.T @ weights @ A + smoothing, A.T @ (weights @ b))
        # The residual of three centred equations has two degrees of freedom per row.
        per_row = np.sqrt(np.sum((A @ c - b).reshape(n, 3) ** 2, axis=1) / 2.0)
        scale = 1.4826 * float(np.median(per_row[keep > 0]))
        keep = (per_row <= OUTLIER_SCALES * max(scale, 1e-9)).astype(float)
    kept = per_row[keep > 0]
    rms = float(np.sqrt(np.mean(kept**2))) if kept.size else math.nan
    # The slope over about a wheel radius either side: the cells' own differences are noise.
    k = max(1, round(span / cell))
    padded = np.concatenate([np.full(k, c[0]), c, np.full(k, c[-1])])
    slope = (padded[2 * k :] - padded[: -2 * k]) / (2 * k * cell)
    return rms, slope, x0


def track_residual(
    log: RoverLog,
    rover: RockerBogie,
    side: int,
    signs: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
) -> tuple[float, int, float]:
    """RMS height residual [m] of one side's axles about their best common track.

    Args:
        log: The rover log.
        rover: Its geometry.
        side: 0 for the left side, 1 for the right.
        signs: Factors (±1) on the pitch, the rocker angle, the bogie angle and the side's
            wheel rates.

    Returns:
        The residual [m] (NaN when too few rows move), the rows fitted and the distance
        travelled over them [m].
    """
    pitch_sign, rocker_sign, bogie_sign, wheel_sign = signs
    pitch = pitch_sign * log.pitch
    rocker = rocker_sign * log.rocker_angles[:, side]
    bogie = bogie_sign * log.bogie_angles[:, side]
    speed = wheel_sign * rover.wheel_radius * log.wheel_rates[:, 3 * side : 3 * side + 3]
    logged = np.isfinite(speed)
    complete = np.isfinite(pitch) & np.isfinite(rocker) & np.isfinite(bogie)
    complete &= np.all(logged, axis=1)
    count = np.count_nonzero(logged, axis=1)
    wheel = np.where(logged, speed, 0.0)
    # The side's mean wheel speed over the wheels logged in each row (0 where none is).
    mean_speed = wheel.sum(axis=1) / np.maximum(count, 1)
    rows = np.flatnonzero(complete & (np.abs(mean_speed) > MOVING_SPEED))
    if rows.size < MIN_ROWS:
        return math.nan, int(rows.size), 0.0
    if rows.size > MAX_ROWS:
        rows = rows[np.linspace(0, rows.size - 1, MAX_ROWS).round().astype(np.int64)]
    ax, az = _axles(rover, pitch + rocker, pitch + rocker + bogie)
    ax, az = _fill(ax), _fill(az)
    dt = np.diff(log.t, prepend=log.t[0])
    cos_slope = np.repeat(np.cos(_fill(pitch[:, None])), 3, axis=1)
    length = math.dist(rover.rear_axle, rover.front_axle)
    cell = length / 60.0
    rms, x = math.nan, np.zeros(0)
    for _ in range(_PASSES):
        # The horizontal speed of the logged wheels, carried over the rows without one.
        forward = np.where(
            count > 0, (wheel * cos_slope).sum(axis=1) / np.maximum(count, 1), np.nan
        )
        travel = np.cumsum(_fill(forward[:, None])[:, 0] * dt)
        pivot_x = travel - np.mean(ax - ax[0], axis=1)
        x = pivot_x[:, None] + ax
        rms, slope, x0 = _fit_track(x[rows], az[rows], cell, 0.01, rover.wheel_radius)
        under = np.interp(x, x0 + cell * np.arange(slope.size), slope)
        # No steeper than a rover can drive: under a wrong sign the fitted track can be
        # steep, which would shorten the travel and leave the track freer to fit.
        cos_slope = 1.0 / np.sqrt(1.0 + np.minimum(under**2, MAX_SLOPE**2))
    span = float(np.ptp(x[rows, 0]))
    return rms, int(rows.size), span


def joint_sign_fits(log: RoverLog, rover: RockerBogie) -> list[JointSignFit]:
    """Each side's :class:`JointSignFit`, for the sides with enough moving rows and travel."""
    fits = []
    length = math.dist(rover.rear_axle, rover.front_axle)
    for k, side in enumerate(SIDES):
        residuals = []
        rows, travel = 0, 0.0
        for flips in SIGN_CLASSES:
            a, b, c, w = (
                -1.0 if f in flips else 1.0 for f in ("pitch", "rocker", "bogie", "omega")
            )
            here, n, span = track_residual(log, rover, k, (a, b, c, w))
            mirror, _, _ = track_residual(log, rover, k, (-a, -b, -c, w))
            residuals.append(min(here, mirror))
            if not flips:  # the rows and travel as logged
                rows, travel = n, span
        if (
            rows >= MIN_ROWS
            and travel >= MIN_TRAVEL_LENGTHS * length
            and all(math.isfinite(r) for r in residuals)
        ):
            fits.append(JointSignFit(side, tuple(residuals), rows, travel))
    return fits


@dataclass(frozen=True)
class SignSuspicion:
    """Columns of a rover log whose sign looks wrong, and the evidence.

    Attributes:
        sides: The sides (``"l"``, ``"r"``) whose wheels do not fit one track as logged.
        alternatives: Sets of columns, any one of whose flips would make them fit:
            ``"pitch"`` stands for the pitch with its rate, ``"omega_l"`` / ``"omega_r"``
            for a side's three wheel rates.
        logged_m: Each of those sides' RMS height residual with the log's signs [m].
        flipped_m: The same with the best flip [m].
    """

    sides: tuple[str, ...]
    alternatives: tuple[tuple[str, ...], ...]
    logged_m: tuple[float, ...]
    flipped_m: tuple[float, ...]

    def names(self, column: str) -> bool:
        """Whether ``column`` is in one of the alternatives."""
        return any(column in a for a in self.alternatives)


def _alternatives(fit: JointSignFit) -> list[tuple[str, ...]]:
    """The smallest column sets whose flip fits ``fit``'s side about best (a set that adds a
    column to another one's, such as a still rocker, says nothing more)."""
    sets = [frozenset(flips) for flips in fit.better_flips()]
    return [
        tuple(f if f == "pitch" else f"{f}_{fit.side}" for f in flips)
        for flips, mine in zip(fit.better_flips(), sets, strict=True)
        if not any(other < mine for other in sets)
    ]


def _kinds(columns: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(c.split("_")[0] for c in columns)


def joint_sign_suspicions(log: RoverLog, rover: RockerBogie) -> list[SignSuspicion]:
    """The sign mistakes :func:`joint_sign_fits` points to (empty if the log's signs fit, or
    the log cannot tell).

    A side whose log signs fit clears the pitch (a flipped pitch would show on both sides).
    When both sides are off and the same kind of flip fits both (the pitch, both bogies, all
    six wheel rates), that is one suspicion for both sides.
    """
    fits = joint_sign_fits(log, rover)
    bad = [f for f in fits if not f.logged_fits]
    cleared = len(bad) < len(fits)
    suspects: list[list[tuple[str, ...]]] = []
    for fit in bad:
        sets = _alternatives(fit)
        if cleared and any("pitch" not in a for a in sets):
            sets = [a for a in sets if "pitch" not in a]
        suspects.append(sets)
    if len(bad) == 2:
        left, right = suspects
        common = [a for a in left if _kinds(a) in {_kinds(b) for b in right}]
        if common:
            both = []
            for a in common:
                b = next(b for b in right if _kinds(b) == _kinds(a))
                both.append(tuple(dict.fromkeys(a + b)))  # the pitch once
            return [
                SignSuspicion(
                    ("l", "r"),
                    tuple(both),
                    tuple(f.residuals_m[0] for f in bad),
                    tuple(f.best for f in bad),
                )
            ]
    return [
        SignSuspicion((f.side,), tuple(sets), (f.residuals_m[0],), (f.best,))
        for f, sets in zip(bad, suspects, strict=True)
    ]


_CONVENTIONS = (
    "the pitch must be positive nose up (pitch_rate its rate), rocker_<side> positive with its "
    "bogie end up, bogie_<side> positive with its front wheel up, wheel rates positive driving "
    "forwards"
)


def _say(columns: tuple[str, ...]) -> str:
    if {"omega_l", "omega_r"} <= set(columns):
        columns = tuple(c for c in columns if c != "omega_r")
        rates = ["all six wheel rates"]
    else:
        rates = []
    words = []
    for c in columns:
        if c == "omega_l" and rates:
            words += rates
        elif c.startswith("omega_"):
            side = c.removeprefix("omega_")
            words.append(f"omega_{side}r, omega_{side}m, omega_{side}f")
        else:
            words.append(c)
    return " and ".join(words)


def joint_sign_warnings(log: RoverLog, rover: RockerBogie) -> list[str]:
    """:func:`joint_sign_suspicions` as sentences for ``traction estimate-rover``."""
    out = []
    for s in joint_sign_suspicions(log, rover):
        figures = [
            f"{1e3 * a:.3g} mm RMS against {1e3 * b:.3g} mm"
            for a, b in zip(s.logged_m, s.flipped_m, strict=True)
        ]
        flips = " or of ".join(_say(a) for a in s.alternatives)
        if len(s.sides) == 2:
            where = (
                "neither side's wheel heights from the pitch and joint angles fit one track "
                f"along the distance their wheel rates give (left {figures[0]}, right "
                f"{figures[1]} with a flip)"
            )
        else:
            side = SIDE_NAMES[SIDES.index(s.sides[0])]
            where = (
                f"the {side} wheels' heights from the pitch and joint angles do not fit one "
                f"track along the distance their wheel rates give ({figures[0]} with a flip)"
            )
        out.append(f"{where}: the sign of {flips} looks wrong; {_CONVENTIONS}")
    return out
