"""A check of a rover log's sign conventions: do the wheels of each side ride one track?

The three wheels of a side roll over the same ground, one after the other. With the right
signs, the heights at which the pitch and the joint angles put the three axles, laid out
along the distance the wheel encoders measured, fit a single wheel-centre track ``c(x)``
to within the sensors' noise. A flipped ``bogie_<side>`` or ``pitch`` column tilts the
bogie or the whole side the wrong way at every bump, and wheel rates of the wrong sign lay
the axles out along the track in reverse: either way the heights no longer agree.

For each side, :func:`joint_sign_fits` fits the track by linear least squares under the
log's signs and under each sign flip, and reports each fit's RMS height residual:

* unknowns: the track height on a grid of cells along x (coarser than a 75th of the
  rover's length only where the rows are too few for it), the rocker pivot's height at
  every row (eliminated in closed form), and a constant height offset of the middle and the
  front axle from the rear one (a joint encoder's zero offset; a tilted IMU tilts the whole
  track instead);
* equations: ``c(x_w) - Z - k_w = z_w`` for the rear, middle and front axle ``w`` at every
  moving row (the median wheel faster than 5 % of the top speed; at most 3,000 rows), with
  ``(x_w, z_w)`` relative to the rocker pivot from :class:`~traction.rover.RockerBogie`;
* a small penalty on the track's second difference, so that cells no axle visits stay
  defined; rows more than five times the median row's residual off the first solve are left
  out of the second (spikes), and wheel rates past ten times the top speed (glitches) are
  left out throughout;
* the pivot's horizontal travel: the median wheel speed ``r ω`` times the cosine of the
  track's slope under the wheel (the body pitch's on the first pass, the fitted track's, at
  most 35°, on two more), less the axles' own horizontal motion about the pivot;
* the residual's RMS per degree of freedom: two per row, less one per cell visited and the
  two offsets.

Flipping every angle at once mirrors the ground upside down, which fits as well to first
order, and is therefore never reported. So the sixteen sign combinations of a side fall
into eight classes (:data:`SIGN_CLASSES`), each a flip and its mirror.
:func:`joint_sign_suspicions` then looks for the smallest sets of columns (the pitch, each
side's rocker, bogie and wheel rates) whose flip puts every judged side in a class that
fits within 1.5 times its best: the pitch is shared, so a side that fits as logged rules
out flipping the pitch alone. When a side's rocker barely moves, as on ground that is the
same under both sides, flipping the rocker changes nothing, and a flipped bogie cannot be
told from a flipped pitch: both are named.

The same fit checks the wheel radius (:func:`wheel_radius_fit`): the distance between two
axles crossing the same ground is the radius times the wheel turns between them, so with the
log's signs the residual is smallest near the true radius relative to the geometry's axle
spacing. :func:`track_warnings` gives both checks' findings as sentences.

The fits are small banded solves; they run with one BLAS thread, because on a busy machine
the threads of a multithreaded BLAS only wait on each other (up to 200 ms a solve instead of
0.4 ms).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import solveh_banded
from threadpoolctl import threadpool_limits

from ..rover import SIDE_NAMES, RockerBogie
from .log import white_noise_std
from .rover_log import SIDES, RoverLog

__all__ = [
    "JointSignFit",
    "RadiusFit",
    "SignSuspicion",
    "TrackCheck",
    "check_track",
    "joint_sign_fits",
    "joint_sign_suspicions",
    "joint_sign_warnings",
    "track_residual",
    "track_warnings",
    "wheel_radius_fit",
    "wheel_radius_warnings",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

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
MIN_TRAVEL_LENGTHS = 1.2
#: The noise floor of a fit's residual: the log's pitch and joint noise over this many rover
#: lengths (about the axles' lever arms about the pivot).
FLOOR_LENGTHS = 0.4
#: Most rows fitted; longer logs are sampled evenly.
MAX_ROWS = 3000
#: Slowest median wheel speed of a row that counts as moving, as a share of the rover's top
#: speed.
MOVING_SHARE = 0.05
#: A wheel speed past this many times the top speed is a glitch, left out.
GLITCH_SPEEDS = 10.0
_PASSES = 3
#: Steepest track slope the travel is corrected for (tan 35°).
MAX_SLOPE = math.tan(math.radians(35.0))
#: Factors on the rover's wheel radius that :func:`wheel_radius_fit` tries first.
RADIUS_SCALES = tuple(float(v) for v in np.geomspace(0.4, 2.5, 9))
#: A best radius within this factor of the rover's is not warned about...
RADIUS_TOLERANCE = 1.25
#: ...nor one whose residual the rover's own radius is within this factor of.
RADIUS_WORSE_RATIO = 1.5
#: A radius verdict needs the residual this many times the best's at radii this factor
#: either side of the best.
RADIUS_SHARPNESS = 1.5
RADIUS_SHARPNESS_STEP = 1.4
#: Bisections towards the best radius where a sharpness probe's radius is not judged
#: (1.4^(1/8): to about 4 %).
_PROBE_BISECTIONS = 3
#: Least travel, in rover lengths, at a radius the radius search counts (other than the
#: rover's own, which needs :data:`MIN_TRAVEL_LENGTHS`).
RADIUS_MIN_TRAVEL_LENGTHS = 2.4
#: Rows whose residual passes this many times the median row's are left out.
OUTLIER_SCALES = 5.0


@dataclass(frozen=True)
class JointSignFit:
    """How well one side's axle heights fit one track under each sign class.

    Attributes:
        side: ``"l"`` or ``"r"``.
        residuals_m: RMS height residual [m] of each class of :data:`SIGN_CLASSES`, in its
            order (a class's is the smaller of its two mirror-image fits).
        rows: Rows fitted (moving, complete).
        travel_m: Extent of the rear axle's track over those rows, as logged [m].
        floor_m: The residual the pitch and joint noise alone would give, roughly: their
            white noise (from the log) over :data:`FLOOR_LENGTHS` rover lengths [m]. Below it no fit
            counts as better than another.
    """

    side: str
    residuals_m: tuple[float, ...]
    rows: int
    travel_m: float
    floor_m: float = 0.0

    @property
    def best(self) -> float:
        """The smallest residual [m]."""
        return min(self.residuals_m)

    @property
    def logged_fits(self) -> bool:
        """Whether the log's own signs fit about as well as any flip (within
        :data:`WORSE_RATIO` of the best or of the noise floor)."""
        return self.residuals_m[0] <= WORSE_RATIO * max(self.best, self.floor_m)

    def fits_with(self, flips: frozenset[str]) -> bool:
        """Whether flipping ``flips`` (of ``pitch``, ``rocker``, ``bogie``, ``omega``) fits
        within :data:`TIE_RATIO` of the best (or of the noise floor)."""
        return self.residuals_m[_class_of(flips)] <= TIE_RATIO * max(self.best, self.floor_m)


_ANGLES = frozenset({"pitch", "rocker", "bogie"})


def _class_of(flips: frozenset[str]) -> int:
    """The index in :data:`SIGN_CLASSES` of the class holding ``flips`` or its mirror."""
    mirror = (flips - _ANGLES) | (_ANGLES - flips)
    for k, members in enumerate(SIGN_CLASSES):
        if frozenset(members) in (flips, mirror):
            return k
    raise ValueError(f"not a sign flip: {sorted(flips)}")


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


#: Each row's three equations less their mean (the pivot height drops out exactly): the
#: centring projection, symmetric and idempotent.
_CENTRE = np.eye(3) - 1.0 / 3.0
#: The centring between the six (cell, weight) terms of a row: rear, middle and front axle at
#: their lower cell, then the same at the upper.
_CENTRE6 = np.tile(_CENTRE, (2, 2))


class _BandPattern:
    """Where summed entries land in the upper band of a symmetric matrix, in
    :func:`scipy.linalg.solveh_banded`'s layout (shape ``(band + 1, size)``): entries below
    the diagonal are left out (their mirror images above it are among the entries)."""

    def __init__(self, rows: IntArray, cols: IntArray, band: int, size: int) -> None:
        self.upper = rows <= cols
        self.flat = (band + rows[self.upper] - cols[self.upper]) * size + cols[self.upper]
        self.shape = (band + 1, size)

    def sum(self, values: FloatArray) -> FloatArray:
        """The banded matrix of ``values`` (one per entry given to the constructor)."""
        total = self.shape[0] * self.shape[1]
        summed = np.bincount(self.flat, weights=values[self.upper], minlength=total)
        return np.asarray(summed, dtype=float).reshape(self.shape)


def _second_difference_band(cells: int, band: int) -> FloatArray:
    """``Dᵀ D`` of the track's second difference over ``cells`` cells, in the layout of
    :class:`_BandPattern`: ``D``'s row ``s`` has the taps 1, −2, 1 at cells ``s`` to ``s + 2``."""
    taps = (1.0, -2.0, 1.0)
    start = np.arange(cells - 2)
    out = np.zeros((band + 1, cells))
    for p, q in itertools.product(range(3), repeat=2):
        if q >= p:  # the upper band only; (s + p, s + q) lands on row band - (q - p)
            out[band - (q - p), start + q] += taps[p] * taps[q]
    return out


def _median3(values: FloatArray) -> FloatArray:
    """``np.nanmedian(values, axis=1)`` for three columns (NaN where a row is all NaN), up to
    the sign of a zero and overflow, without the masked arrays numpy takes for short rows."""
    ordered = np.sort(values, axis=1)  # NaN last
    finite = np.count_nonzero(~np.isnan(values), axis=1)
    out = np.full(values.shape[0], np.nan)
    out[finite == 3] = ordered[finite == 3, 1]
    out[finite == 2] = (ordered[finite == 2, 0] + ordered[finite == 2, 1]) / 2.0
    out[finite == 1] = ordered[finite == 1, 0]
    return out


def _fit_track(
    x: FloatArray,
    z: FloatArray,
    min_cell: float,
    smooth: float,
    span: float,
) -> tuple[float, FloatArray, float, float]:
    """Least-squares track through axle positions ``x``, ``z`` (shape (n, 3)) [m].

    Besides the track and the pivot's height at every row, the middle and front axles each
    get a constant height offset from the rear's: a joint encoder's zero offset, or a
    geometry whose axles are not level at zero angles, then costs nothing.

    The normal equations are assembled in banded form directly: a row's three centred
    equations ``C (Â c − [0, k₁, k₂]) = C z`` (``Â`` interpolating the track at the three
    axles, ``C`` the centring projection) add ``Âᵀ C Â`` to the track's normal matrix, since
    ``Cᵀ C = C``; the two offsets border it and are eliminated by their Schur complement.

    Args:
        min_cell: The track's finest cell [m]; coarser where the rows are too few for it
            (at least two rows per cell on average).
        smooth: Weight of the track's second differences [1].
        span: Half-width of the slope's central difference [m].

    Returns:
        The RMS residual per degree of freedom [m], the track's slope at the cells, the first
        cell's x [m] and the cell [m].
    """
    n = x.shape[0]
    x0 = float(x.min())
    cell = max(min_cell, 2.0 * (float(x.max()) - x0) / n)
    cells = math.ceil((float(x.max()) - x0) / cell) + 2
    u = (x - x0) / cell
    i = np.floor(u).astype(np.int64)
    f = u - i
    # Per row, the six (cell, weight) terms interpolating the track at the three axles.
    index = np.concatenate([i, i + 1], axis=1)
    interp = np.concatenate([1.0 - f, f], axis=1)
    # The band: the widest row's cells, and the smoothing's two.
    band = min(max(2, int(np.max(index.max(axis=1) - index.min(axis=1)))), cells - 1)
    pattern = _BandPattern(
        np.repeat(index, 6, axis=1).ravel(), np.tile(index, (1, 6)).ravel(), band, cells
    )
    pair_values = np.asarray(interp[:, :, None] * interp[:, None, :] * _CENTRE6, dtype=float)
    pair_values = pair_values.reshape(n, 36)
    smoothing = smooth**2 * _second_difference_band(cells, band)
    smoothing[band] += 1e-12
    b = z - z.mean(axis=1, keepdims=True)  # the centred heights (C z = z - mean)
    # A row's terms against the right-hand sides: its centred heights, and the offsets'
    # columns of -C.
    b_terms = (interp * np.tile(b, 2)).ravel()
    k_terms = -(interp[:, :, None] * _CENTRE6[None, :, 1:3]).reshape(n * 6, 2)
    terms = (b_terms, k_terms[:, 0], k_terms[:, 1])
    flat_index = index.ravel()
    keep = np.ones(n)
    for _ in range(2):
        # The second solve leaves out the rows far off the first: a spike in one angle
        # would otherwise count against every sign hypothesis alike.
        weight6 = np.repeat(keep, 6)
        normal = smoothing + pattern.sum((pair_values * keep[:, None]).ravel())
        rhs = np.column_stack(
            [np.bincount(flat_index, weights=weight6 * t, minlength=cells) for t in terms]
        )
        solved = np.asarray(solveh_banded(normal, rhs), dtype=float)
        cross = rhs[:, 1:]
        schur = float(np.sum(keep)) * _CENTRE[1:, 1:] - cross.T @ solved[:, 1:]
        k = np.linalg.solve(schur, -(keep @ b)[1:] - cross.T @ solved[:, 0])
        c = solved[:, 0] - solved[:, 1:] @ k
        # The residual of three centred equations has two degrees of freedom per row.
        track = (1.0 - f) * c[i] + f * c[i + 1]
        residual = (track - np.concatenate([[0.0], k])) @ _CENTRE - b
        per_row = np.sqrt(np.sum(residual**2, axis=1) / 2.0)
        scale = float(np.median(per_row[keep > 0]))
        new_keep = (per_row <= OUTLIER_SCALES * max(scale, 1e-9)).astype(float)
        if np.array_equal(new_keep, keep):
            break  # no spike: a second solve would repeat the first
        keep = new_keep
    kept = keep > 0
    # Per degree of freedom: two per row kept, less one per cell those rows touch (the
    # smoothing is weak) and the two offsets. Otherwise a longer track (more cells) would
    # fit better.
    touched = np.zeros(cells, dtype=bool)
    touched[i[kept]] = touched[i[kept] + 1] = True
    visited = int(np.count_nonzero(touched))
    dof = 2 * int(np.count_nonzero(kept)) - visited - k.size
    rms = float(np.sqrt(2.0 * np.sum(per_row[kept] ** 2) / dof)) if dof > 0 else math.nan
    # The slope over about a wheel radius either side: the cells' own differences are noise.
    half = max(1, round(span / cell))
    padded = np.concatenate([np.full(half, c[0]), c, np.full(half, c[-1])])
    slope = (padded[2 * half :] - padded[: -2 * half]) / (2 * half * cell)
    return rms, slope, x0, cell


def _length(rover: RockerBogie) -> float:
    """Rear-to-front axle distance at zero joint angles [m]: the rover length the check's
    thresholds use (the front axle is given in the bogie's frame, so through its pivot)."""
    x, z = _axles(rover, np.zeros(1), np.zeros(1))
    return math.hypot(float(x[0, 2] - x[0, 0]), float(z[0, 2] - z[0, 0]))


def _plausible_rates(log: RoverLog, rover: RockerBogie, side: int) -> FloatArray:
    """The side's three wheel rates [rad/s], NaN past any rate the wheels can turn at (a
    counter wrap, say)."""
    rates = log.wheel_rates[:, 3 * side : 3 * side + 3]
    plausible = np.abs(rates) * rover.wheel_radius <= GLITCH_SPEEDS * rover.top_speed
    return np.where(plausible, rates, np.nan)


def _moving_rows(log: RoverLog, rover: RockerBogie, side: int) -> NDArray[np.int64]:
    """The rows a side's fit uses: complete, and moving by the rover's own radius (the same
    rows whatever radius or signs are tried)."""
    rates = _plausible_rates(log, rover, side)
    angles = (log.pitch, log.rocker_angles[:, side], log.bogie_angles[:, side])
    complete = np.logical_and.reduce([np.isfinite(a) for a in angles])
    complete &= np.all(np.isfinite(rates), axis=1)
    moving = np.abs(_median3(rates)) * rover.wheel_radius
    return np.flatnonzero(complete & (np.nan_to_num(moving) > MOVING_SHARE * rover.top_speed))


def track_residual(
    log: RoverLog,
    rover: RockerBogie,
    side: int,
    signs: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
    wheel_radius: float | None = None,
) -> tuple[float, int, float]:
    """RMS height residual [m] of one side's axles about their best common track.

    Args:
        log: The rover log.
        rover: Its geometry.
        side: 0 for the left side, 1 for the right.
        signs: Factors (±1) on the pitch, the rocker angle, the bogie angle and the side's
            wheel rates.
        wheel_radius: The wheel radius the rates are turned into speeds with [m]
            [default: the rover's].

    Returns:
        The residual [m] (NaN when too few rows move), the rows fitted and the distance
        travelled over them [m].
    """
    pitch_sign, rocker_sign, bogie_sign, wheel_sign = signs
    pitch = pitch_sign * log.pitch
    rocker = rocker_sign * log.rocker_angles[:, side]
    bogie = bogie_sign * log.bogie_angles[:, side]
    radius = rover.wheel_radius if wheel_radius is None else wheel_radius
    rows = _moving_rows(log, rover, side)
    if rows.size < MIN_ROWS:
        return math.nan, int(rows.size), 0.0
    if rows.size > MAX_ROWS:
        rows = rows[np.linspace(0, rows.size - 1, MAX_ROWS).round().astype(np.int64)]
    speed = wheel_sign * radius * _plausible_rates(log, rover, side)
    ax, az = _axles(rover, pitch + rocker, pitch + rocker + bogie)
    ax, az = _fill(ax), _fill(az)
    dt = np.diff(log.t, prepend=log.t[0])
    cos_slope = np.repeat(np.cos(_fill(pitch[:, None])), 3, axis=1)
    min_cell = _length(rover) / 75.0
    for _ in range(_PASSES):
        # The horizontal speed: the median wheel's (one slipping or dead wheel does not
        # count), carried over the rows without one.
        forward = _median3(speed * cos_slope)
        travel = np.cumsum(_fill(forward[:, None])[:, 0] * dt)
        pivot_x = travel - np.mean(ax - ax[0], axis=1)
        x = pivot_x[:, None] + ax
        rms, slope, x0, cell = _fit_track(x[rows], az[rows], min_cell, 0.01, radius)
        under = np.interp(x, x0 + cell * np.arange(slope.size), slope)
        # No steeper than a rover can drive: under a wrong sign the fitted track can be
        # steep, which would shorten the travel and leave the track freer to fit.
        cos_slope = 1.0 / np.sqrt(1.0 + np.minimum(under**2, MAX_SLOPE**2))
    span = float(np.ptp(x[rows, 0]))
    return rms, int(rows.size), span


def joint_sign_fits(log: RoverLog, rover: RockerBogie) -> list[JointSignFit]:
    """Each side's :class:`JointSignFit`, for the sides with enough moving rows and travel."""
    with _one_blas_thread():
        return _sign_fits(log, rover)


def _one_blas_thread() -> threadpool_limits:
    """The banded solves are small: BLAS threads only wait on each other, and on a busy
    machine a solve took up to 200 ms instead of 0.4 ms."""
    return threadpool_limits(limits=1, user_api="blas")


def _sign_fits(log: RoverLog, rover: RockerBogie) -> list[JointSignFit]:
    fits = []
    length = _length(rover)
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
            noise = math.hypot(
                white_noise_std(log.pitch, 0.0),
                max(
                    white_noise_std(log.rocker_angles[:, k], 0.0),
                    white_noise_std(log.bogie_angles[:, k], 0.0),
                ),
            )
            floor = FLOOR_LENGTHS * length * noise
            fits.append(JointSignFit(side, tuple(residuals), rows, travel, floor))
    return fits


@dataclass(frozen=True)
class RadiusFit:
    """How well the log fits one track per side as a function of the wheel radius.

    The travel between two axles crossing the same ground is the wheel radius times the
    wheel turns between them, against the axles' spacing in the rover's geometry; so a
    wrong radius (or a wrong axle spacing) makes the heights disagree.

    Attributes:
        scales: Factors on the rover's wheel radius tried, increasing.
        residuals_m: RMS height residual over the sides fitted at each scale [m]
            (infinite at a scale at which a side does not travel far enough).
        best_scale: The scale of the smallest residual (refined between the grid's points).
        best_m: That residual [m].
        given_m: The residual at the rover's own radius [m].
    """

    scales: tuple[float, ...]
    residuals_m: tuple[float, ...]
    best_scale: float
    best_m: float
    given_m: float

    @property
    def off(self) -> bool:
        """Whether the rover's radius fits clearly worse than one outside
        [1 / :data:`RADIUS_TOLERANCE`, :data:`RADIUS_TOLERANCE`] times it (never when the
        log is too short to judge the rover's radius at all)."""
        outside = not (1.0 / RADIUS_TOLERANCE <= self.best_scale <= RADIUS_TOLERANCE)
        judged = math.isfinite(self.given_m)
        return judged and outside and self.given_m > RADIUS_WORSE_RATIO * self.best_m


def _radius_residual(
    log: RoverLog,
    rover: RockerBogie,
    sides: list[int],
    scale: float,
    lengths: float = RADIUS_MIN_TRAVEL_LENGTHS,
) -> float:
    """The sides' RMS residual with the wheel radius times ``scale`` [m]; infinite (not
    judged) where a side then travels less than ``lengths`` rover lengths (a track on which
    the wheels barely reach each other's ground fits almost anything). Every side must be
    judged, so that the residuals compared across radii are always over the same sides."""
    length = _length(rover)
    values = []
    for k in sides:
        residual, _, travel = track_residual(log, rover, k, wheel_radius=scale * rover.wheel_radius)
        if not (travel >= lengths * length and math.isfinite(residual)):
            return math.inf
        values.append(residual)
    return float(np.sqrt(np.mean(np.square(values)))) if values else math.inf


def _radius_probe(
    log: RoverLog, rover: RockerBogie, sides: list[int], best: float, factor: float
) -> float:
    """The residual at ``factor`` times the best scale ``best``, or, where that radius is not
    judged (too little travel: a smaller radius travels less), at the smallest judged radius
    between it and the best, found to about 4 % by bisection; infinite if none is."""
    target = best * factor
    value = _radius_residual(log, rover, sides, target)
    if math.isfinite(value):
        return value
    unjudged, judged, found = target, best, math.inf
    for _ in range(_PROBE_BISECTIONS):
        middle = math.sqrt(unjudged * judged)
        residual = _radius_residual(log, rover, sides, middle)
        if math.isfinite(residual):
            judged, found = middle, residual
        else:
            unjudged = middle
    return found


def wheel_radius_fit(
    log: RoverLog, rover: RockerBogie, sides: Sequence[int] | None = None
) -> RadiusFit | None:
    """The residual of the log's own signs against the wheel radius (:class:`RadiusFit`).

    A coarse grid of :data:`RADIUS_SCALES`, then a golden-section search between the best
    point's neighbours. A radius at which a side does not travel far enough is not judged
    (an infinite residual, :func:`_radius_residual`).

    Args:
        sides: The sides fitted (0 left, 1 right) [default: both]; leave out a side whose
            signs are in doubt, which would fit badly at any radius.

    Returns:
        The fit, or None where no side has enough moving rows, and travel at some radius
        tried, for a verdict, or where the log does not pin the radius down: the smallest
        residual must lie inside the range tried and be :data:`RADIUS_SHARPNESS` times
        smaller than the residual at :data:`RADIUS_SHARPNESS_STEP` times the radius found
        and at its inverse, or, where that smaller radius is not judged, at the smallest
        judged radius above it (none: no verdict).
    """
    with _one_blas_thread():
        return _radius_fit(log, rover, range(len(SIDES)) if sides is None else sides)


def _radius_fit(log: RoverLog, rover: RockerBogie, candidates: Iterable[int]) -> RadiusFit | None:
    sides = [k for k in candidates if _moving_rows(log, rover, k).size >= MIN_ROWS]
    if not sides:
        return None
    scales = [float(v) for v in RADIUS_SCALES]
    # Each side on the coarse grid alone; kept are the sides judged at the most radii (a side
    # logged over too little travel, such as one whose bogie encoder died early, would leave
    # every radius unjudged for both, vetoing the other side's verdict).
    single = {k: [_radius_residual(log, rover, [k], v) for v in scales] for k in sides}
    judged = {k: sum(math.isfinite(r) for r in values) for k, values in single.items()}
    most = max(judged.values())
    sides = [k for k in sides if judged[k] == most]
    residuals = [
        math.inf
        if not all(math.isfinite(single[k][i]) for k in sides)
        else float(np.sqrt(np.mean(np.square([single[k][i] for k in sides]))))
        for i in range(len(scales))
    ]
    if not any(math.isfinite(r) for r in residuals):
        return None
    k = int(np.argmin(residuals))
    # Only a clear minimum inside the range is a verdict: on mostly flat ground (a ramp
    # after a flat, say) the residual hardly depends on the radius, and it keeps falling
    # towards the longest tracks.
    if k in (0, len(scales) - 1):
        return None
    lo, hi = scales[k - 1], scales[k + 1]
    golden = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - golden * (hi - lo), lo + golden * (hi - lo)
    fa, fb = (_radius_residual(log, rover, sides, v) for v in (a, b))
    for _ in range(6):  # to about 3 % of the radius
        if fa < fb:
            hi, b, fb = b, a, fa
            a = hi - golden * (hi - lo)
            fa = _radius_residual(log, rover, sides, a)
        else:
            lo, a, fa = a, b, fb
            b = lo + golden * (hi - lo)
            fb = _radius_residual(log, rover, sides, b)
    best_scale, best = min([(scales[k], residuals[k]), (a, fa), (b, fb)], key=lambda p: p[1])
    # The residual must turn clearly back up on both sides. Where the radii below the best
    # are too small to be judged, the search was cut short there: on a short log only the
    # larger radii travel far enough, and the smallest of them looks best while the residual
    # is still falling into the cut-off. So the lower side is then judged at the smallest
    # radius that is judged.
    sides_of = [
        _radius_probe(log, rover, sides, best_scale, f)
        for f in (1.0 / RADIUS_SHARPNESS_STEP, RADIUS_SHARPNESS_STEP)
    ]
    if not math.isfinite(sum(sides_of)) or min(sides_of) < RADIUS_SHARPNESS * best:
        return None
    # The rover's own radius is judged on as little travel as the sign check: a short track
    # that fits it too well only makes a warning less likely.
    given = _radius_residual(log, rover, sides, 1.0, MIN_TRAVEL_LENGTHS)
    return RadiusFit(tuple(scales), tuple(residuals), best_scale, best, given)


def wheel_radius_warnings(
    log: RoverLog, rover: RockerBogie, sides: Sequence[int] | None = None
) -> list[str]:
    """A sentence when :func:`wheel_radius_fit` finds the rover's wheel radius clearly off."""
    return _radius_sentences(wheel_radius_fit(log, rover, sides), rover)


def _radius_sentences(fit: RadiusFit | None, rover: RockerBogie) -> list[str]:
    if fit is None or not fit.off:
        return []
    radius = fit.best_scale * rover.wheel_radius
    figures = (
        f"{1e3 * fit.given_m:.3g} mm RMS at the geometry's radius against {1e3 * fit.best_m:.3g} mm"
    )
    hint = " (is it the diameter?)" if 1.7 < 1.0 / fit.best_scale < 2.3 else ""
    return [
        f"the wheels' heights fit one track best with a wheel radius of {radius:.3g} m, "
        f"{fit.best_scale:.2g} times the {rover.wheel_radius:g} m of the {rover.name} "
        f"geometry ({figures}): is "
        f"--rover's wheel_radius{hint} or the axles' spacing wrong? the estimates take the "
        "wheel speeds as radius times the wheel rates"
    ]


@dataclass(frozen=True)
class SignSuspicion:
    """Columns of a rover log whose sign looks wrong, and the evidence.

    Attributes:
        sides: The sides (``"l"``, ``"r"``) whose wheels do not fit one track as logged.
        alternatives: Sets of columns whose flip, all of a set at once, makes every judged
            side fit; each set holds no smaller one; the fewest columns first. ``"pitch"``
            stands for the pitch with its rate, ``"omega_l"`` / ``"omega_r"`` for a side's
            three wheel rates.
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


#: Most columns flipped at once in an alternative.
MAX_FLIPS = 4


def joint_sign_suspicions(
    log: RoverLog, rover: RockerBogie, fits: list[JointSignFit] | None = None
) -> list[SignSuspicion]:
    """The sign mistakes :func:`joint_sign_fits` points to: none if the log's signs fit (or
    the log cannot tell), else one suspicion with every smallest set of columns whose flip
    makes all the judged sides fit at once, simplest first (those with more than one
    column beyond the fewest are left out).

    The pitch is shared by both sides, so a side that fits as logged rules out a flip of
    the pitch alone. Each class holds a flip and its mirror (the other angles flipped), so a
    set may name two columns together: ``rocker_l`` and ``bogie_l`` for a side whose pitch
    looks flipped while the other side clears the pitch.

    Args:
        fits: :func:`joint_sign_fits` of the log, if already made.
    """
    fits = joint_sign_fits(log, rover) if fits is None else fits
    bad = [f for f in fits if not f.logged_fits]
    if not bad:
        return []
    columns = ["pitch"]
    for fit in fits:
        columns += [f"rocker_{fit.side}", f"bogie_{fit.side}", f"omega_{fit.side}"]
    found: list[frozenset[str]] = []
    for size in range(1, MAX_FLIPS + 1):
        for combo in itertools.combinations(columns, size):
            chosen = frozenset(combo)
            if any(smaller <= chosen for smaller in found):
                continue
            if all(fit.fits_with(_side_flips(chosen, fit.side)) for fit in fits):
                found.append(chosen)
    order = {c: k for k, c in enumerate(columns)}
    fewest = min((len(a) for a in found), default=0)
    alternatives = sorted(
        (tuple(sorted(a, key=order.__getitem__)) for a in found if len(a) <= fewest + 1),
        key=lambda a: (len(a), [order[c] for c in a]),
    )
    return [
        SignSuspicion(
            tuple(f.side for f in bad),
            tuple(alternatives),
            tuple(f.residuals_m[0] for f in bad),
            tuple(f.best for f in bad),
        )
    ]


def _side_flips(columns: frozenset[str], side: str) -> frozenset[str]:
    """What flipping ``columns`` flips on one side, as ``pitch``/``rocker``/``bogie``/``omega``."""
    return frozenset(c.split("_")[0] for c in columns if c == "pitch" or c.endswith(f"_{side}"))


_CONVENTIONS = (
    "the pitch must be positive nose up (pitch_rate its rate), rocker_<side> positive with its "
    "bogie end up, bogie_<side> positive with its front wheel up, wheel rates positive driving "
    "forwards"
)


def _all_rates(columns: tuple[str, ...]) -> bool:
    return set(columns) == {"omega_l", "omega_r"}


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


def joint_sign_warnings(
    log: RoverLog, rover: RockerBogie, fits: list[JointSignFit] | None = None
) -> list[str]:
    """:func:`joint_sign_suspicions` as sentences for ``traction estimate-rover``."""
    return _sign_sentences(joint_sign_suspicions(log, rover, fits))


def _sign_sentences(suspicions: Sequence[SignSuspicion]) -> list[str]:
    out = []
    for s in suspicions:
        figures = [
            f"{1e3 * a:.3g} mm RMS against {1e3 * b:.3g} mm"
            for a, b in zip(s.logged_m, s.flipped_m, strict=True)
        ]
        if not s.alternatives:  # no set of at most MAX_FLIPS columns makes every side fit
            continue
        first, *others = s.alternatives
        several = len(first) > 1 and not _all_rates(first)
        verdict = (
            f"the signs of {_say(first)} look wrong"
            if several
            else f"the sign of {_say(first)} looks wrong"
        )
        instead = ", or with ".join(
            f"{_say(a)} flipped" + (" together" if len(a) > 1 and not _all_rates(a) else "")
            for a in others
        )
        also = f"; it fits as well with {instead} instead" if others else ""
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
        out.append(f"{where}: {verdict}{also} ({_CONVENTIONS})")
    return out


@dataclass(frozen=True)
class TrackCheck:
    """What the one-track check found in a log (:func:`check_track`).

    Attributes:
        fits: The sides' :class:`JointSignFit` (those with a verdict).
        suspicions: :func:`joint_sign_suspicions` of those fits.
        radius: :func:`wheel_radius_fit` on the sides whose signs are not in doubt, or None
            (no verdict, or no such side).
        rover: The geometry checked against.
    """

    fits: tuple[JointSignFit, ...]
    suspicions: tuple[SignSuspicion, ...]
    radius: RadiusFit | None
    rover: RockerBogie

    def warnings(self) -> list[str]:
        """The sign warnings, then the wheel radius's, as sentences."""
        return _sign_sentences(self.suspicions) + _radius_sentences(self.radius, self.rover)

    def summary(self) -> str:
        """One line saying what was judged and how it came out."""
        length = _length(self.rover)
        if not self.fits:
            return (
                "one-track check (signs, wheel radius): no verdict; it needs "
                f"{MIN_ROWS} moving rows and {MIN_TRAVEL_LENGTHS * length:.2g} m "
                f"({MIN_TRAVEL_LENGTHS:g} rover lengths) of driving on a side"
            )
        names = dict(zip(SIDES, SIDE_NAMES, strict=True))
        residuals = ", ".join(f"{names[f.side]} {1e3 * f.residuals_m[0]:.3g} mm" for f in self.fits)
        signs = "the signs look wrong" if self.suspicions else "the signs fit"
        if self.radius is None:
            radius = "wheel radius: no verdict"
        else:
            found = self.radius.best_scale * self.rover.wheel_radius
            radius = (
                f"wheel radius {found:.3g} m fits best (the geometry's "
                f"{self.rover.wheel_radius:g} m)"
            )
        return f"one-track check: {signs} (RMS as logged: {residuals}); {radius}"


def check_track(log: RoverLog, rover: RockerBogie) -> TrackCheck:
    """Run the one-track check: the sign fits and suspicions, then the wheel radius on the
    sides whose signs are not in doubt."""
    fits = joint_sign_fits(log, rover)
    doubted = {SIDES.index(f.side) for f in fits if not f.logged_fits}
    fitted = {SIDES.index(f.side) for f in fits}
    # The radius on the sides whose signs fit; a side with no sign fit (too little of it
    # logged) cannot be judged at any radius, and the radius fit needs every side it is given
    # judged (a bogie encoder dead after 250 rows vetoed the other side's verdict).
    sides = [k for k in range(len(SIDES)) if k in fitted and k not in doubted]
    radius = wheel_radius_fit(log, rover, sides) if sides else None
    suspicions = joint_sign_suspicions(log, rover, fits)
    return TrackCheck(tuple(fits), tuple(suspicions), radius, rover)


def track_warnings(log: RoverLog, rover: RockerBogie) -> list[str]:
    """Everything the one-track check finds in a log, as sentences
    (:meth:`TrackCheck.warnings` of :func:`check_track`)."""
    return check_track(log, rover).warnings()
