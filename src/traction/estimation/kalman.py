"""Shared machinery of the filterpy-based pair estimators: one step template, one recorder.

A :class:`KalmanPairEstimator` owns one filterpy ``ExtendedKalmanFilter`` and calls only its
``predict`` and ``update``. Subclasses say how to start the filter, how to predict over a time
step and which measurements to stack into the update. With recording on, every step's prior,
posterior and transition matrix are kept, which is what the RTS smoother
(:mod:`traction.estimation.smoother`) needs.
"""

from __future__ import annotations

import abc
import dataclasses
import itertools
import math
from collections import deque
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..errors import ConfigError, NumericalError
from .base import PairEstimator, Progress, check_time_stamp, is_real_number
from .log import MAX_MEDIAN_STEP, PairEstimates, PairLog
from .types import EstimateStatus, PairEstimate, PairMeasurement

__all__ = [
    "KalmanPairEstimator",
    "KalmanStep",
    "MeasurementStack",
    "OutlierGate",
    "Sensor",
    "SparseMatrix",
    "StopDetector",
    "step_status",
]

#: Standard deviation reported before the filter has started, in [rad].
UNKNOWN_ANGLE_STD = math.radians(30.0)


class Sensor(IntEnum):
    """The raw sensor readings of a pair measurement: the rows an :class:`OutlierGate` may
    leave out (pseudo-measurements are never gated)."""

    PITCH = 0
    V_REAR = 1
    V_FRONT = 2
    PITCH_RATE = 3


@dataclass(frozen=True)
class SparseMatrix:
    """A square matrix kept as its nonzero entries: a recorded transition matrix, which is
    mostly zeros (ekf-map's 26 × 26 F has about 35 nonzeros), costs a tenth of its dense size.
    :meth:`dense` gives back exactly the matrix it was made from.

    Attributes:
        size: Number of rows (and columns).
        index: Flat (row-major) indices of the nonzero entries.
        values: The nonzero entries.
    """

    size: int
    index: np.ndarray
    values: np.ndarray

    @classmethod
    def of(cls, matrix: np.ndarray) -> SparseMatrix:
        """The nonzero entries of a square ``matrix``."""
        flat = np.asarray(matrix, dtype=float).ravel()
        index = np.flatnonzero(flat)
        return cls(matrix.shape[0], index, flat[index])

    def dense(self) -> np.ndarray:
        """The matrix, as a new array."""
        out = np.zeros(self.size * self.size)
        out[self.index] = self.values
        return out.reshape(self.size, self.size)


@dataclass(frozen=True)
class KalmanStep:
    """What the filter did at one step (for smoothing).

    Attributes:
        transition: Transition matrix from the previous step (identity when no time passed),
            kept sparse; :attr:`F` is the matrix itself.
        x_prior: State after the prediction, shape (n, 1).
        P_prior: Covariance after the prediction.
        x_post: State after the update.
        P_post: Covariance after the update.
        context: What else the estimator needs to read angles off this step's state (see
            :meth:`KalmanPairEstimator.angles`); None for most estimators.
        restart: Whether the filter was restarted at this step (its posterior does not follow
            from the previous step by ``F``): smoothing does not cross it.
    """

    transition: SparseMatrix
    x_prior: np.ndarray
    P_prior: np.ndarray
    x_post: np.ndarray
    P_post: np.ndarray
    context: object = None
    restart: bool = False

    @classmethod
    def of(
        cls,
        F: np.ndarray,
        x_prior: np.ndarray,
        P_prior: np.ndarray,
        x_post: np.ndarray,
        P_post: np.ndarray,
        context: object = None,
    ) -> KalmanStep:
        """A step with the dense transition matrix ``F`` (stored sparse)."""
        return cls(SparseMatrix.of(F), x_prior, P_prior, x_post, P_post, context)

    @property
    def F(self) -> np.ndarray:  # noqa: N802 (the usual symbol)
        """Transition matrix from the previous step (a new dense array)."""
        return self.transition.dense()


class MeasurementStack:
    """Rows of one stacked EKF update: ``z ≈ h(x) + v`` linearised as ``H``, with variances ``R``.

    Reused from step to step (call :meth:`clear` first) so that the per-step cost stays small.

    Args:
        dim_x: State dimension.
        max_rows: Most rows one update may hold.
    """

    def __init__(self, dim_x: int, max_rows: int = 16) -> None:
        self.dim_x = dim_x
        self._H = np.zeros((max_rows, dim_x))
        self._n = 0
        self._pending = False  # next_row() handed out row n, not pushed yet
        self.z: list[float] = []
        self.hx: list[float] = []
        self.var: list[float] = []
        #: Per row: the :class:`Sensor` it reads, or -1 for a pseudo-measurement.
        self.sensor: list[int] = []
        #: Per row: the variance of the sensor's own noise (``var`` unless the row's R is
        #: inflated beyond it), for the outlier gate's tests against the sensor's own readings.
        self.noise: list[float] = []
        self._index: list[int] = []  # per row: the state index of a direct row, else -1

    def __len__(self) -> int:
        return self._n

    def clear(self) -> None:
        """Remove every row."""
        self._H[: self._n + self._pending] = 0.0
        self._n = 0
        self._pending = False
        self.z.clear()
        self.hx.clear()
        self.var.clear()
        self.sensor.clear()
        self.noise.clear()
        self._index.clear()

    def _fresh_row(self) -> np.ndarray:
        """Row ``n``, all zeros (rows past ``n`` are kept zero, but one that :meth:`next_row`
        handed out and nobody pushed is zeroed again here)."""
        if self._n >= self._H.shape[0]:
            raise ConfigError(
                f"a measurement stack of {self._H.shape[0]} rows is full: create it with a "
                "larger max_rows"
            )
        row = self._H[self._n]
        if self._pending:
            row[:] = 0.0
            self._pending = False
        return row

    def _append(
        self,
        z: float,
        hx: float,
        var: float,
        sensor: Sensor | None,
        noise: float | None,
        index: int = -1,
    ) -> None:
        self._n += 1
        self.z.append(z)
        self.hx.append(hx)
        self.var.append(var)
        self.sensor.append(-1 if sensor is None else int(sensor))
        self._index.append(index)
        self.noise.append(var if noise is None else noise)

    def add(
        self,
        row: np.ndarray,
        z: float,
        hx: float,
        var: float,
        sensor: Sensor | None = None,
        noise: float | None = None,
    ) -> None:
        """Add one scalar measurement with Jacobian ``row``, value ``z``, prediction ``hx`` and
        variance ``var``; ``sensor`` names the raw reading it is (None for a
        pseudo-measurement), ``noise`` the variance of that sensor's own noise where ``var``
        is inflated beyond it (None: ``var``)."""
        self._fresh_row()[:] = row
        self._append(z, hx, var, sensor, noise)

    def next_row(self) -> np.ndarray:
        """The (zeroed) Jacobian row the next :meth:`push` will add, to fill in place."""
        row = self._fresh_row()
        self._pending = True
        return row

    def push(
        self,
        z: float,
        hx: float,
        var: float,
        sensor: Sensor | None = None,
        noise: float | None = None,
    ) -> None:
        """Add the row filled through :meth:`next_row`, with value ``z`` and prediction ``hx``
        (``var``, ``sensor`` and ``noise`` as for :meth:`add`)."""
        self._pending = False
        self._append(z, hx, var, sensor, noise)

    def direct(
        self,
        index: int,
        z: float,
        hx: float,
        var: float,
        sensor: Sensor | None = None,
        noise: float | None = None,
    ) -> None:
        """Add a direct measurement of state component ``index`` (currently ``hx``; ``var``,
        ``sensor`` and ``noise`` as for :meth:`add`)."""
        self._fresh_row()[index] = 1.0
        self._append(z, hx, var, sensor, noise, index)

    def innovation_ratios(self, P: np.ndarray) -> dict[int, float]:
        """Squared normalised innovation ``y² / S`` of every sensor row, by :class:`Sensor`,
        for a prior covariance ``P`` (each row on its own: ``S = h P hᵀ + R``; the largest
        where one sensor has several rows)."""
        out: dict[int, float] = {}
        for i, sensor in enumerate(self.sensor):
            if sensor < 0:
                continue
            j = self._index[i]
            if j >= 0:
                spread = P.item(j, j)
            else:
                h = self._H[i]
                spread = float(h @ P @ h)
            y = self.z[i] - self.hx[i]
            ratio = y * y / (spread + self.var[i])
            out[sensor] = max(ratio, out.get(sensor, ratio))
        return out

    def readings(self) -> dict[int, tuple[float, float]]:
        """The raw reading and the variance of the sensor's own noise of every sensor row, by
        :class:`Sensor` (the first row where one sensor has several). Not the row's ``R``: a
        filter may inflate that (``ekf-map`` does for the front speed while a sign is
        uncertain), and a reading's test against the sensor's own recent readings must not
        widen with it."""
        out: dict[int, tuple[float, float]] = {}
        for i, sensor in enumerate(self.sensor):
            if sensor >= 0 and sensor not in out:
                out[sensor] = (self.z[i], self.noise[i])
        return out

    def drop(self, sensors: Collection[int]) -> None:
        """Remove the rows of these :class:`Sensor` readings."""
        if not sensors:
            return
        keep = [i for i, sensor in enumerate(self.sensor) if sensor not in sensors]
        if len(keep) == self._n:
            return
        n = len(keep)
        self._H[:n] = self._H[keep]
        self._H[n : self._n + self._pending] = 0.0
        self._pending = False
        self.z[:] = [self.z[i] for i in keep]
        self.hx[:] = [self.hx[i] for i in keep]
        self.var[:] = [self.var[i] for i in keep]
        self.sensor[:] = [self.sensor[i] for i in keep]
        self.noise[:] = [self.noise[i] for i in keep]
        self._index[:] = [self._index[i] for i in keep]
        self._n = n

    def apply(self, kf: ExtendedKalmanFilter) -> None:
        """Run one filterpy update with the stacked rows (no-op when empty)."""
        if not self._n:
            return
        H = self._H[: self._n].copy()
        hx = np.array(self.hx).reshape(-1, 1)
        try:
            kf.update(
                np.array(self.z).reshape(-1, 1), lambda _x: H, lambda _x: hx, R=np.diag(self.var)
            )
        except (ValueError, np.linalg.LinAlgError) as exc:  # inf/NaN or a singular S
            raise NumericalError(
                f"the Kalman update failed ({exc}): the filter has diverged; check the noise "
                "settings against the log and the estimator's tuning"
            ) from exc


#: A step within 0.1 % of ``1 / rate`` counts as a whole reading (see :func:`reading_weakening`).
_WHOLE_STEP = 0.999


def reading_weakening(dt: float, rate: float | None) -> float:
    """The factor on the variance of a reading whose error is correlated from step to step
    (the terrain memory's), so that it carries at most ``rate`` [Hz] independent readings per
    second: ``1 / (rate · dt)`` for a step of ``dt`` [s] shorter than ``1 / rate``, else 1
    (and 1 always for ``rate`` None, or before the first step).

    Read every sample as if independent, such a reading would be worth more the faster the
    log: a 200 Hz log would lean four times as hard on the memory as a 50 Hz one of the same
    run, and came out worse (docs/results/sample-rate.md).
    """
    if rate is None or dt <= 0.0 or rate * dt >= _WHOLE_STEP:
        return 1.0
    return 1.0 / (rate * dt)


#: The readings a filter's start takes its state from (not tested against it while it settles).
_SEEDING = frozenset((Sensor.PITCH, Sensor.V_REAR, Sensor.V_FRONT))
#: The seeding readings tested against their own recent median instead, all of them: a lone
#: spike cannot move the median of three, and a real change of level (wheels starting from
#: rest in one sample) costs one reading, believed from the second.
_MEDIAN_TESTED = _SEEDING
#: The readings that change level legitimately, faster than the filter can follow: the wheel
#: speeds (wheels starting, stopping, reversing, slipping). Once the filter has settled, an
#: outlier among them must also lie off its own recent readings. The pitch and the pitch rate
#: of a rigid body do not jump; where they seem to, the filter's test alone decides (on rough
#: ground that keeps sharp features the smooth terrain model cannot explain out of it).
_LEVEL_TESTED = frozenset((Sensor.V_REAR, Sensor.V_FRONT))
#: Shortest time between two steps that counts as a gap in the log for the gate, in [s]: a log
#: whose median step is this or more is refused, so a regular step is never one.
_MIN_GAP = MAX_MEDIAN_STEP


def signed_gap(sensor: int, gap: float) -> float:
    """A front-less-rear speed difference ``gap`` [m/s] as seen from wheel speed ``sensor``:
    its reading less the other wheel's."""
    return gap if sensor == Sensor.V_FRONT else -gap


@dataclass(frozen=True, slots=True)
class GateCounts:
    """A snapshot of an :class:`OutlierGate`'s diagnostic counts, per :class:`Sensor`.

    Attributes:
        rejected: Readings left out.
        ratio_sums: Sum of the squared normalised innovations of the readings kept once the
            filter had settled (dimensionless).
        kept: How many readings that sum covers.
    """

    rejected: tuple[int, ...]
    ratio_sums: tuple[float, ...]
    kept: tuple[int, ...]


class OutlierGate:
    """Leaves a sensor reading out of an update where it disagrees with the prediction.

    A reading whose innovation is more than ``sigmas`` of its own standard deviations
    (``y² > sigmas² · (h P hᵀ + R)``) is an outlier: a spike from an encoder glitch, a wheel
    spinning or an impact on the inclinometer, which one EKF update would otherwise take at
    face value. Where both wheel speeds changed level (lay off the median of their last three
    readings, see :meth:`_off_recent`) within the last ``hold``, a wheel speed back in line with
    its own recent readings is believed, which lets a real change of level through from its
    third reading: wheels starting from rest jump from 0 to full speed in one sample, which the
    filter cannot predict, and without it both speeds were left out for the whole ``hold`` after
    every stop. A wheel spinning or slipping alone is not a change of the pair's motion and
    stays left out (up to the hold) while the two wheels' difference stays off the one before,
    even where the filter's own test would take it in again (see :meth:`_still_off`).
    Each :class:`Sensor` is tested on its own. With several filter components (a
    Gaussian sum), a reading is left out only where *every* component finds it an outlier, so
    that all components weigh the same readings. A sensor that keeps disagreeing for longer
    than ``hold`` is believed again, until it agrees once more or goes missing: by then the
    filter, not the sensor, is more likely wrong (a persistent bias cannot be rejected
    forever). The pitch and the speeds are not tested against the filter during the first
    ``hold`` after it starts: the filter takes its first state from (some of) them, so a spike in
    the first sample would make every good reading after it look like an outlier. Instead, while
    the filter settles, a pitch or speed reading is an outlier where it is more than ``sigmas``
    of its own noise (``√R``), plus an allowance for the sensor's own motion, from the median of
    itself and the two readings before it, which a lone spike cannot move (the second reading
    is compared with the first; see :meth:`_off_median`). A real change of level (wheels
    jumping from rest to full speed in one sample) costs one reading: the median has caught up
    by the second. (Until session 9 the speeds were not tested then, and one speed spike of
    ten times its neighbours sent ``ekf`` to 78° for a second.) The pitch rate, which the start
    does not use, is tested against the filter from the first step. A reading that is not finite (an
    infinite value) is always left out.

    Args:
        sigmas: The gate's width, in innovation standard deviations (dimensionless); None to
            never leave a reading out.
        hold: Longest run of one sensor's rejections, in [s].
    """

    def __init__(self, sigmas: float | None, hold: float) -> None:
        if sigmas is not None and not (
            is_real_number(sigmas) and math.isfinite(sigmas) and sigmas > 0
        ):
            raise ConfigError(f"outlier_sigmas must be a number > 0 or None, got {sigmas!r}")
        if not (is_real_number(hold) and math.isfinite(hold) and hold >= 0):
            raise ConfigError(f"outlier_hold must be a time >= 0 in [s], got {hold!r}")
        self.sigmas = sigmas
        self.hold = float(hold)
        self._threshold = math.inf if sigmas is None else float(sigmas) ** 2
        self.reset()

    def reset(self) -> None:
        """Forget the rejection runs and counts, the filter's start and :attr:`held_out`."""
        #: Sensors left out of every update whatever their innovation (a wheel speed found
        #: slipping, see :mod:`traction.estimation.slip`): :meth:`update` drops their rows
        #: before testing the others and returns them among the sensors left out, without
        #: counting them in :attr:`rejected`.
        self.held_out: frozenset[int] = frozenset()
        self._since = [math.nan] * len(Sensor)
        self._start = math.nan
        self._last = math.nan  # time of the last step the gate saw
        self._level_at = [math.nan] * len(Sensor)  # per sensor, its last change of level
        #: The front speed's last three readings less the rear's, on rows with both.
        self._recent_gap: deque[float] = deque(maxlen=3)
        #: Per wheel speed, where its current run of rejections began at a change of its level
        #: alone, the median of its last three readings less the other wheel's then; NaN
        #: otherwise (see :meth:`_still_off`).
        self._gap_before = [math.nan] * len(Sensor)
        #: Per wheel speed, that difference on the run's first row (NaN as above).
        self._gap_first = [math.nan] * len(Sensor)
        #: Per sensor, its last three raw readings.
        self._recent: list[deque[float]] = [deque(maxlen=3) for _ in Sensor]
        #: Readings left out since the last reset, per :class:`Sensor`.
        self.rejected = [0] * len(Sensor)
        #: Per :class:`Sensor`, the sum of the squared normalised innovations ``y² / S`` of
        #: the readings kept once the filter had settled, and their count (see
        #: :meth:`innovation_means`).
        self.ratio_sums = [0.0] * len(Sensor)
        self.kept = [0] * len(Sensor)

    def start(self, t: float) -> None:
        """The filter (re)started at time ``t`` [s]: no gating of the pitch and the speeds for
        the next ``hold`` (the pitch rate is gated at once). The first :meth:`select` after
        :meth:`reset` sets the start the same way."""
        self._start = t
        self._since = [math.nan] * len(Sensor)
        self._gap_before = [math.nan] * len(Sensor)
        self._gap_first = [math.nan] * len(Sensor)

    def copy_runs(self, other: OutlierGate) -> None:
        """Take over ``other``'s filter start and rejection runs (not its counts): for a
        filter restarted from ``other``'s filter."""
        self._start = other._start
        self._last = other._last
        self._level_at = [
            theirs if not math.isnan(theirs) else mine
            for theirs, mine in zip(other._level_at, self._level_at, strict=True)
        ]
        self._since = list(other._since)
        self._gap_before = list(other._gap_before)
        self._gap_first = list(other._gap_first)
        if other._recent_gap:
            self._recent_gap = deque(other._recent_gap, maxlen=3)
        # A sensor the other filter does not read (a pitch-only twin has no front speed) keeps
        # its own recent readings.
        self._recent = [
            deque(theirs, maxlen=3) if theirs else mine
            for theirs, mine in zip(other._recent, self._recent, strict=True)
        ]

    def select(
        self,
        t: float,
        ratios: Sequence[dict[int, float]],
        readings: Mapping[int, tuple[float, float]] | None = None,
    ) -> frozenset[int]:
        """The sensors to leave out at time ``t`` [s], given every component's
        :meth:`MeasurementStack.innovation_ratios` and the raw ``readings`` with their variances
        (:meth:`MeasurementStack.readings`; None: no median test, so the pitch and the speeds
        are not tested while the filter settles and the filter's test alone decides after)."""
        if not ratios:
            return frozenset()
        present = set().union(*ratios)
        if self._threshold == math.inf:  # no gate: only the innovation statistics
            self._settle_after_gap(t)
            if not self.settling(t):
                for sensor in present:
                    values = [r.get(sensor, math.inf) for r in ratios]
                    if all(math.isfinite(v) for v in values):
                        self._tally(sensor, values)
            if math.isnan(self._start):
                self._start = t
            return frozenset()
        for sensor in range(len(Sensor)):
            if sensor not in present:
                self._since[sensor] = math.nan  # a missing reading ends a run
        self._settle_after_gap(t)
        warming = self.settling(t)
        if math.isnan(self._start):
            self._start = t  # the first step after a reset starts the filter
        threshold = self._threshold
        # When did each wheel speed last change level (lie off its own recent readings)?
        level_changed: dict[int, bool] = {}
        if readings is not None:
            for speed in _LEVEL_TESTED:
                if speed in present:
                    level_changed[speed] = self._off_recent(speed, readings.get(speed))
                    if level_changed[speed]:
                        self._level_at[speed] = t
        # This row's front-less-rear speed difference and its variance (None: not both read).
        row_gap = None if readings is None else self._gap(readings)
        out = []
        for sensor in present:
            values = [r.get(sensor, 0.0) for r in ratios]
            if not all(math.isfinite(v) for v in values):
                out.append(sensor)
                self.rejected[sensor] += 1
                continue
            if warming and sensor in _SEEDING:
                outlier = (
                    readings is not None
                    and sensor in _MEDIAN_TESTED
                    and self._off_median(sensor, readings.get(sensor))
                )
            else:
                # Off the filter; a wheel speed also off its own recent readings, unless only
                # this wheel disagrees with the filter: a rigid pair starts, stops and reverses
                # as one, while a spinning or slipping wheel changes speed alone.
                off_filter = all(v > threshold for v in values) and (
                    readings is None
                    or sensor not in _LEVEL_TESTED
                    or level_changed.get(sensor, True)
                    or not self._pair_changed(t, present)
                )
                # A wheel slipping alone stays out while the wheels' difference stays off.
                outlier = off_filter or self._still_off(t, sensor, row_gap, level_changed)
            if outlier:
                since = self._since[sensor]
                if math.isnan(since):
                    self._since[sensor] = since = t
                    lone = (
                        row_gap is not None
                        and sensor in _LEVEL_TESTED
                        and level_changed.get(sensor, False)
                        and not self._pair_changed(t, present)
                        and len(self._recent_gap) == 3
                    )
                    if lone and row_gap is not None:
                        before = sorted(self._recent_gap)[1]
                        self._gap_before[sensor] = signed_gap(sensor, before)
                        self._gap_first[sensor] = signed_gap(sensor, row_gap[0])
                    else:
                        self._gap_before[sensor] = self._gap_first[sensor] = math.nan
                if t - since <= self.hold:
                    out.append(sensor)
                    self.rejected[sensor] += 1
                    continue
            else:
                self._since[sensor] = math.nan
            if not warming:
                self._tally(sensor, values)
        if readings is not None:
            for sensor, (z, _) in readings.items():
                if math.isfinite(z):
                    self._recent[sensor].append(z)
            if row_gap is not None:
                self._recent_gap.append(row_gap[0])
        return frozenset(out)

    def _settle_after_gap(self, t: float) -> None:
        """After a gap in the log longer than the hold (and than any regular step of a log the
        reader accepts) before ``t`` [s], settle afresh: the filter predicted through it, so
        its prediction is no better than at a start (and the readings from before the gap say
        nothing about the ones after it)."""
        if t - self._last > max(self.hold, _MIN_GAP):
            self.start(t)
            for recent in self._recent:
                recent.clear()
        self._last = t

    def _tally(self, sensor: int, values: Sequence[float]) -> None:
        """Count a kept reading of ``sensor`` in :meth:`innovation_means`, with the best of
        the components' squared normalised innovations ``values``."""
        self.ratio_sums[sensor] += min(values)
        self.kept[sensor] += 1

    def innovation_means(self) -> dict[Sensor, tuple[float, int]]:
        """Per sensor with any, the mean squared normalised innovation ``y² / S`` of the
        readings kept once the filter had settled, and how many (the best-fitting component's,
        in a Gaussian sum; kept without a gate too, ``sigmas=None``). About 1 where the model
        and the noise settings fit the log, less where R is larger than the noise; well above
        1 where the readings disagree with the prediction more than the filter expects: R too
        small, or a log the model does not fit (docs/results/estimation-model-fit.md). The
        wheel speeds' means are far below 1 by design (their random walk is kept loose so
        that the filter follows every change of speed at once) and say little."""
        return {Sensor(i): (self.ratio_sums[i] / n, n) for i, n in enumerate(self.kept) if n > 0}

    def counts(self) -> GateCounts:
        """The diagnostic counts (:attr:`rejected`, :attr:`ratio_sums`, :attr:`kept`)."""
        return GateCounts(tuple(self.rejected), tuple(self.ratio_sums), tuple(self.kept))

    def restore_counts(self, counts: GateCounts) -> None:
        """Set the diagnostic counts to ``counts`` (from :meth:`counts`)."""
        self.rejected = list(counts.rejected)
        self.ratio_sums = list(counts.ratio_sums)
        self.kept = list(counts.kept)

    def settling(self, t: float) -> bool:
        """Whether the filter is still settling at time ``t`` [s]: the first step after a
        reset, or less than ``hold`` after its start."""
        return math.isnan(self._start) or t - self._start < self.hold

    def _off_median(self, sensor: int, reading: tuple[float, float] | None) -> bool:
        """Whether ``(z, R)`` lies more than ``sigmas · √R`` plus twice the sensor's recent
        change per reading from the median of itself and the two readings before it.

        The recent change is the smaller of the last two steps between readings (a spike
        among them makes one step large, not both): a moving pitch puts the median one step
        behind, and a lone spike moves neither the median nor the smaller step. With one
        reading before it, ``z`` is compared with that one at ``sigmas · √(2R)`` (which of the
        two is wrong is unknown, but leaving out a good second reading costs little); with
        none, it passes.
        """
        recent = self._recent[sensor]
        if reading is None or not recent:
            return False
        z, var = reading
        if len(recent) == 1:
            return (z - recent[0]) ** 2 > 2.0 * self._threshold * var
        median = sorted((recent[-2], recent[-1], z))[1]
        steps = [abs(b - a) for a, b in itertools.pairwise(recent)]
        allowance = math.sqrt(self._threshold * var) + 2.0 * min(steps)
        return abs(z - median) > allowance

    @staticmethod
    def _gap(readings: Mapping[int, tuple[float, float]]) -> tuple[float, float] | None:
        """The front speed reading less the rear's [m/s] and that difference's variance, or
        None unless both are read and finite."""
        front, rear = readings.get(Sensor.V_FRONT), readings.get(Sensor.V_REAR)
        if front is None or rear is None:
            return None
        if not (math.isfinite(front[0]) and math.isfinite(rear[0])):
            return None
        return front[0] - rear[0], front[1] + rear[1]

    def _still_off(
        self,
        t: float,
        sensor: int,
        row_gap: tuple[float, float] | None,
        level_changed: Mapping[int, bool],
    ) -> bool:
        """Whether wheel speed ``sensor``, within the hold of a run of rejections that began at
        a change of its level alone (see :meth:`_pair_changed`), still differs from the other
        wheel's reading by more than ``sigmas`` standard deviations from what it did before
        the run: a wheel slipping or spinning alone, which stays left out up to the hold even
        where the filter's own test would take it in again. The difference between the two
        wheels, not a wheel's own level, is compared, so that the pair speeding up or slowing
        down does not keep good readings out; and the reading must lie nearer the run's first
        difference than the one before (the jump lasts: after a spike the good readings
        drifting with the ground are believed, as before). On a row where the other wheel's
        reading is off its own recent ones (a spike on it), the difference says nothing and
        the wheel stays out. Without this, ``ekf``, whose front
        speed is a state with a loose random walk, took a front wheel slipping 20 % for 0.5 s
        in from its fourth reading on (on the benchmark terrain, σv = 0.002 m/s): after three
        predictions without the reading its innovation lay within 5σ again
        (docs/results/estimation-slip.md)."""
        before, since = self._gap_before[sensor], self._since[sensor]
        if math.isnan(before) or math.isnan(since) or t - since > self.hold or row_gap is None:
            return False
        other = Sensor.V_REAR if sensor == Sensor.V_FRONT else Sensor.V_FRONT
        if level_changed.get(other, False):
            return True  # the other wheel jumped too (a spike on it): the difference says nothing
        now = signed_gap(sensor, row_gap[0])
        off = abs(now - before)
        # Off the difference before, and nearer the run's first (a jump that lasts, not a
        # spike followed by readings that drift with the ground).
        return (
            off > math.sqrt(self._threshold * row_gap[1])
            and abs(now - self._gap_first[sensor]) < off
        )

    def _pair_changed(self, t: float, present: Collection[int]) -> bool:
        """Whether every wheel speed read at this step (``present``) changed level within the
        last ``hold`` before ``t`` [s]: a change of the pair's motion, not one wheel spinning
        or slipping. (With one speed read, as in a pitch-only twin or while the other drops
        out, that one decides.)"""
        return all(
            t - self._level_at[speed] <= self.hold for speed in _LEVEL_TESTED if speed in present
        )

    def _off_recent(self, sensor: int, reading: tuple[float, float] | None) -> bool:
        """Whether ``(z, R)`` lies more than ``sigmas · √R`` plus three times the sensor's
        recent change per reading from the median of the sensor's last three readings (the
        wheel speeds' test after the filter has settled).

        Unlike :meth:`_off_median`, ``z`` is not among the three: a spike one or two readings
        back cannot then let a second spike of the same sign through (at 5 % spikes per
        sample that let 5 % of them in). A change of level costs two readings instead of one.
        Below three readings (a sensor's first after a reset) the reading counts as off them,
        and the filter's test alone decides.
        """
        recent = self._recent[sensor]
        if reading is None or len(recent) < 3:
            return True
        z, var = reading
        median = sorted(recent)[1]
        # The motion allowance: on a ramp the median is two steps behind z. The smallest of
        # the three differences between the readings is one or two steps whichever reading a
        # spike hit (the smallest step between neighbours is not: a spike in the middle
        # makes both large, and at 5 % spikes that let 5 % of them through).
        a, b, c = recent
        step = min(abs(b - a), abs(c - b), abs(c - a))
        allowance = math.sqrt(self._threshold * var) + 3.0 * step
        return abs(z - median) > allowance

    def update(
        self, t: float, updates: Sequence[tuple[MeasurementStack, ExtendedKalmanFilter]]
    ) -> frozenset[int]:
        """Run each filter's stacked update at time ``t`` [s] without the readings
        :meth:`select` leaves out (decided on all of them together) and those of
        :attr:`held_out`; return those sensors."""
        held: frozenset[int] = frozenset()
        if self.held_out and updates:
            held = self.held_out.intersection(updates[0][0].sensor)
            for stack, _ in updates:
                stack.drop(held)
        tested = updates and self.sigmas is not None
        rejected = self.select(
            t,
            [stack.innovation_ratios(kf.P) for stack, kf in updates],
            updates[0][0].readings() if tested else None,
        )
        for stack, kf in updates:
            stack.drop(rejected)
            stack.apply(kf)
        return rejected | held


class StopDetector:
    """Whether each wheel stands still, from the mean of its raw speed readings over the last
    ``window`` seconds.

    A wheel is stopped while that mean is within ``sigmas`` of its own standard deviation,
    ``σ_v / √n`` for ``n`` readings, of zero. Averaging is what tells a slow wheel from a
    stopped one: a single reading (or the filter's speed state, which follows the readings
    closely) cannot tell 0.025 m/s from 0 with a noise of 0.01 m/s, but the mean of 25 readings
    can. ``sigmas = 0`` never counts a wheel as stopped.

    Args:
        speed_std: Speed noise σ_v in [m/s].
        sigmas: Width of the test, in standard deviations of the mean (dimensionless).
        window: Averaging window in [s].
    """

    def __init__(self, speed_std: float, sigmas: float, window: float = 0.5) -> None:
        self.speed_std = speed_std
        self.sigmas = sigmas
        self.window = window
        self._readings: tuple[deque[tuple[float, float]], ...] = (deque(), deque())
        self._sums = [0.0, 0.0]
        self._stopped = [False, False]

    def clear(self) -> None:
        """Forget every reading."""
        for readings in self._readings:
            readings.clear()
        self._sums = [0.0, 0.0]
        self._stopped = [False, False]

    def add(self, t: float, v_rear: float, v_front: float) -> None:
        """Take the speed readings [m/s] at time ``t`` [s] (NaN: none for that wheel)."""
        for wheel, v in enumerate((v_rear, v_front)):
            readings = self._readings[wheel]
            if math.isfinite(v):
                readings.append((t, v))
                self._sums[wheel] += v
            while readings and readings[0][0] < t - self.window - 1e-12:
                self._sums[wheel] -= readings.popleft()[1]
            n = len(readings)
            if n == 0:
                self._sums[wheel] = 0.0
                self._stopped[wheel] = False
            else:
                mean = self._sums[wheel] / n
                self._stopped[wheel] = abs(mean) < self.sigmas * self.speed_std / math.sqrt(n)

    def stopped(self, wheel: int) -> bool:
        """Whether wheel ``wheel`` (0 rear, 1 front) stands still, as of the last :meth:`add`."""
        return self._stopped[wheel]

    @property
    def both_stopped(self) -> bool:
        """Whether both wheels stand still, as of the last :meth:`add`."""
        return self._stopped[0] and self._stopped[1]


#: Contact angle and standard deviation [rad] at which an estimate counts as diverged: 90°,
#: ground beyond vertical (the filters restart there, the smoother keeps the forward row).
DIVERGED = 0.5 * math.pi


def plausible(gamma_rear: float, gamma_front: float, rear_std: float, front_std: float) -> bool:
    """Whether an estimate has not diverged: both contact angles within ±:data:`DIVERGED` and
    their standard deviations finite and under it (a Gaussian-sum filter's components can run
    off to either side of a sane-looking mean). NaN counts as diverged."""
    return (
        abs(gamma_rear) < DIVERGED
        and abs(gamma_front) < DIVERGED
        and rear_std < DIVERGED
        and front_std < DIVERGED
    )


def _plausible(estimate: PairEstimate) -> bool:
    """:func:`plausible` of a :class:`PairEstimate`."""
    return plausible(
        estimate.gamma_rear, estimate.gamma_front, estimate.gamma_rear_std, estimate.gamma_front_std
    )


def _pitch_only(m: PairMeasurement, status: EstimateStatus) -> PairEstimate:
    """The estimate before any filter runs: the pitch (0 if missing) as both angles, with
    :data:`UNKNOWN_ANGLE_STD`."""
    p = 0.0 if math.isnan(m.pitch) else m.pitch
    return PairEstimate(p, p, UNKNOWN_ANGLE_STD, UNKNOWN_ANGLE_STD, status)


def step_status(
    m: PairMeasurement, rejected: Collection[int], stopped: bool = False
) -> EstimateStatus:
    """A gated filter step's status: a dropout (some input NaN), else an outlier left out, else
    stationary where ``stopped`` (both wheels stand still, so the angles are held, not
    observed), else OK."""
    if not m.complete:
        return EstimateStatus.DROPOUT
    if rejected:
        return EstimateStatus.OUTLIER
    return EstimateStatus.STATIONARY if stopped else EstimateStatus.OK


#: Default prior spread of a learned speed scale's log (dimensionless): the pair filters learn
#: the front speed reading's scale against the rear's unless ``speed_scale_std=None``. Chosen
#: with its random walk on the training terrains of ``scripts/model_fit_study.py``; the prior
#: matters little (0.01 to 0.05 mostly within 0.05°, 0.05 best or nearly), the random walk
#: more (docs/results/estimation-model-fit.md, "Prior and random walk of the learned scale").
SPEED_SCALE_STD = 0.05
#: Default random walk of a learned speed scale's log, in [1/s].
SPEED_SCALE_PSD = 1e-8
#: Largest |log| of a learned speed scale (a factor of e^0.5 ≈ 1.65 either way): past it the
#: filter has diverged, and a fresh start forgets the scale.
MAX_LOG_SCALE = 0.5


def checked_scale_psd(std: float | None, psd: float | None) -> float:
    """The checked random walk [1/s] of a learned speed scale's log, :data:`SPEED_SCALE_PSD`
    unless ``psd`` is given; ``std`` is the scale's prior spread (None: not learned).

    Raises:
        ConfigError: for a ``psd`` without ``std``, or one that is not a number >= 0.
    """
    if psd is None:
        return SPEED_SCALE_PSD
    if std is None:
        raise ConfigError(
            "speed_scale_psd is the random walk of a learned speed scale, which "
            "speed_scale_std=None turns off: drop speed_scale_psd, or leave speed_scale_std at "
            "its default (0.05)"
        )
    if not (is_real_number(psd) and math.isfinite(psd) and psd >= 0):
        raise ConfigError(f"speed_scale_psd must be a number >= 0 in [1/s], got {psd!r}")
    return float(psd)


def checked_scale_mean(std: float | None, mean: float | None) -> float:
    """The log of a learned speed scale's checked prior mean ``mean`` (dimensionless; None:
    1, the readings equally scaled); ``std`` is the scale's prior spread (None: not learned).

    Raises:
        ConfigError: for a ``mean`` without ``std``, or one that is not a number > 0 within a
            factor e^:data:`MAX_LOG_SCALE` of 1.
    """
    if mean is None:
        return 0.0
    if std is None:
        raise ConfigError(
            "speed_scale_mean is the prior mean of a learned speed scale, which "
            "speed_scale_std=None turns off (the rover chains' pair filters default to it): "
            "pass speed_scale_std too (the ± traction estimate printed with the scale, say), "
            "or drop speed_scale_mean"
        )
    if not (is_real_number(mean) and math.isfinite(mean) and mean > 0):
        raise ConfigError(f"speed_scale_mean must be a number > 0, got {mean!r}")
    log_mean = math.log(mean)
    if abs(log_mean) > MAX_LOG_SCALE:
        raise ConfigError(
            f"speed_scale_mean must be within a factor {math.exp(MAX_LOG_SCALE):.3g} of 1, got "
            f"{mean!r}: are the two wheel speeds in the same units?"
        )
    return log_mean


def sane_calibration(log_scale: float, var: float) -> tuple[float, float] | None:
    """``(log_scale, var)`` where a fresh start may keep it (finite, within
    :data:`MAX_LOG_SCALE`), else None."""
    if math.isfinite(log_scale) and abs(log_scale) <= MAX_LOG_SCALE and math.isfinite(var):
        return log_scale, max(var, 0.0)
    return None


def check_log_scale(log_scale: float, name: str) -> float:
    """``e^log_scale``, the learned front speed scale.

    Raises:
        NumericalError: past :data:`MAX_LOG_SCALE` (the filter has diverged).
    """
    if not abs(log_scale) <= MAX_LOG_SCALE:
        raise NumericalError(
            f"{name}: the learned front speed scale reached {math.exp(min(log_scale, 700)):.3g} "
            "times the rear's; the filter has diverged (are the speeds in the same units?)"
        )
    return math.exp(log_scale)


@dataclass(frozen=True, slots=True)
class Kept:
    """What a fresh start of a :class:`KalmanPairEstimator` keeps from before it.

    Attributes:
        counters: The diagnostic counters named by ``KEPT_COUNTERS``, by attribute name.
        gate: The outlier gate's counts (None without a gate).
        calibration: What the filter learned of the sensors rather than of the ground (a
            learned speed scale: see :meth:`KalmanPairEstimator.calibration`), or None.
    """

    counters: dict[str, int]
    gate: GateCounts | None
    calibration: tuple[float, float] | None = None


class KalmanPairEstimator(PairEstimator):
    """Base of the EKF pair estimators: start, predict, update, report, record.

    Subclasses define ``REAR`` and ``FRONT`` (the state indices of γ1 and γ2) and implement
    :meth:`start_filter`, :meth:`predict` and :meth:`update`.
    """

    REAR: int
    FRONT: int
    _record_on = False
    #: A learned front speed scale (``speed_scale_std`` of the subclasses): its prior spread
    #: (None: not learned), random walk [1/s] and state index (see :meth:`_learn_speed_scale`).
    speed_scale_std: float | None = None
    speed_scale_psd: float = SPEED_SCALE_PSD
    scale_index: int | None = None
    #: The log of the learned scale's prior mean (``speed_scale_mean`` of the subclasses).
    speed_scale_log_mean: float = 0.0
    #: Longest time step the filter predicts over, in [s]: after a longer gap between two rows
    #: (a paused log, a clock jump) the filter starts afresh from the next complete row, since
    #: a prediction over minutes of unknown motion is worth nothing and can run away. Measured
    #: on 4 seeds of an undulating terrain at 0.2 m/s (front and rear RMS over the 5 s after
    #: the gap): predicting through is better for gaps up to 5 s (ekf 3.1° against 4.1°
    #: restarted), restarting beyond (10 s: ekf 3.7° against 4.0°, ekf-map 5.2° against 16°).
    MAX_GAP = 5.0
    #: Longest run of rows without any wheel speed (the pitch still logged: stuck or unlogged
    #: encoders) that the filter predicts through, in [s]; when a speed comes back after a
    #: longer one, it starts afresh from the row after (one wheel's speed alone keeps it
    #: going; the row itself reports the pitch, see :meth:`_start_from_next`). See
    #: :data:`SPEED_CHECK_GAP` for shorter runs, and docs/results/estimation-speed-gaps.md
    #: (``scripts/speed_gap_study.py``) for the figures behind both.
    MAX_SPEED_GAP = 17.0
    #: After a run without any wheel speed longer than this [s] (and up to
    #: :data:`MAX_SPEED_GAP`), the returning speeds are checked (on the first
    #: :data:`SPEED_CHECK_ROWS` rows with a speed): where the outlier gate leaves one out (the
    #: prediction through the run disagrees with it), the filter starts afresh from the row
    #: after; where it takes them, the filter goes on.
    #: ``inf``: never checked. A filter without an outlier gate (``ekf-paper``, or with
    #: ``outlier_sigmas=None``) is never checked.
    SPEED_CHECK_GAP = 5.0
    #: How many rows with a speed are checked after such a run (longer than
    #: :data:`SPEED_CHECK_GAP`), from the one the speeds come back on; the filter starts afresh
    #: where the gate leaves a speed out on any of them. Nothing tests the first returning
    #: reading well: an encoder coming back may spike, and after seconds of prediction the
    #: gate may be too wide to see it. A spike taken in then makes the filter leave the good
    #: readings after it out, which the second row's check catches (``ekf-map``: 13° RMS
    #: after a 1.4× spike with one row checked; docs/results/estimation-speed-gaps.md).
    SPEED_CHECK_ROWS = 2
    #: Diagnostic counters that a fresh start keeps (attribute names).
    KEPT_COUNTERS: tuple[str, ...] = ("fresh_starts",)
    #: Fresh starts after which a run in which no start got past its first two steps
    #: sanely is an error (:meth:`check_run`).
    GIVE_UP_STARTS = 3

    def reset(self) -> None:
        self._kf: ExtendedKalmanFilter | None = None
        self._t = math.nan
        self._t_data = math.nan  # time of the last row with any reading
        self._t_speeds = math.nan  # time of the last row with a wheel speed
        self._rows_to_check = 0  # rows with a speed still to check after a speed gap
        #: Where the next filter starts a learned speed scale's log, None: its prior.
        self._scale_start: tuple[float, float] | None = None
        #: How often the filter started afresh after a time gap or from a diverged state.
        self.fresh_starts = 0
        self._starting_afresh = False
        self._age = 0  # steps since the filter's (fresh) start
        self._ran_sanely = False  # whether any start has run sanely past its first two steps
        #: Every step's prior and posterior since the filter started, when recording is on.
        self.recording: list[KalmanStep] | None = [] if self._record_on else None

    def check_run(self) -> None:
        """Raise where the run so far never got going: :data:`GIVE_UP_STARTS` fresh starts or
        more and no start (the first included) that ran sanely past its first two steps.
        Rows the filter cannot start from (one wheel's speed far off the other's: a wheel
        slipping or an encoder reading zero for a few samples) report the pitch, flagged
        ``restarted``; a filter that diverges from every row is misconfigured, or the log's
        units are off. :meth:`run` and :func:`~traction.estimation.smoother.rts_smooth` call
        this at the end; a closed loop stepping the filter does not (it keeps the pitch rows).

        Raises:
            NumericalError: naming the count.
        """
        if self.fresh_starts >= self.GIVE_UP_STARTS and not self._ran_sanely:
            raise NumericalError(
                f"the estimate diverged (an angle or its standard deviation past 90 deg) after "
                f"each of {self.fresh_starts} fresh starts and never ran sanely: check the noise "
                "settings against the log and the estimator's tuning, or whether the wheel "
                "speeds disagree throughout the log"
            )

    def run(self, log: PairLog, progress: Progress | None = None) -> PairEstimates:
        """Reset, run over a whole log, then :meth:`check_run`."""
        result = super().run(log, progress)
        self.check_run()
        return result

    def record(self, on: bool = True) -> None:
        """Keep (or stop keeping) every step's prior and posterior; takes effect now."""
        self._record_on = on
        self.recording = [] if on else None

    @abc.abstractmethod
    def start_filter(self, m: PairMeasurement) -> ExtendedKalmanFilter:
        """Create the filter from the first complete measurement."""

    @abc.abstractmethod
    def predict(self, kf: ExtendedKalmanFilter, dt: float) -> np.ndarray:
        """Set ``kf.F`` and ``kf.Q`` for a step of ``dt`` [s], call ``kf.predict()``; return F."""

    @abc.abstractmethod
    def update(self, kf: ExtendedKalmanFilter, m: PairMeasurement) -> EstimateStatus:
        """Stack the available measurements into one ``kf.update``; return the step's status."""

    def elapsed(self, t: float) -> float:
        """The time [s] since the previous step, which becomes ``t``.

        Raises:
            MeasurementError: if ``t`` is not finite or earlier than the previous stamp.
        """
        check_time_stamp(self._t, t)
        dt = t - self._t
        self._t = t
        return dt

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        """One step, with safeguards around :meth:`filter_step`: after a time gap longer than
        :data:`MAX_GAP`, where the estimate has diverged (a contact angle not finite or past
        ±90°, where the ground would be beyond vertical, or its standard deviation past
        90°), and where the step's arithmetic broke down
        (:class:`~traction.errors.NumericalError`), the filter starts afresh from this
        measurement and the row is flagged ``restarted`` (``dropout`` if its inputs are
        incomplete). Where a wheel speed comes back after a run without any longer than
        :data:`MAX_SPEED_GAP`, the row is flagged so too but reports its pitch as both angles,
        with :data:`UNKNOWN_ANGLE_STD`, and the filter starts from the next complete row (see
        :meth:`_start_from_next`). After a run longer than :data:`SPEED_CHECK_GAP`, the speeds
        of the first :data:`SPEED_CHECK_ROWS` rows with any are checked: on the first of them
        where the outlier gate leaves one out, that row is reported and the filter restarted
        in the same way. Where the fresh start is no better (the row itself is wild: an angle
        past ±90° or a standard deviation past 90° after it), the row reports its pitch in the
        same way and the filter starts from the next complete row. A
        filter that breaks down within two steps of its start raises (then the settings or
        the log, not one reading, are at fault); so does :meth:`run` where the filter never
        ran sanely (see :meth:`check_run`). Counters (:data:`KEPT_COUNTERS`, the outlier
        gate's) carry over, as they stood before the step that failed (the fresh start's
        step counts that row once). A run of rows with no reading at all (every cell empty)
        counts as a gap between the rows around it."""
        m = measurement
        has_data = not (
            math.isnan(m.pitch)
            and math.isnan(m.v_rear)
            and math.isnan(m.v_front)
            and math.isnan(m.pitch_rate)
        )
        estimate = self._guarded_step(m, has_data)
        if has_data:
            self._t_data = m.t
        if self.has_speed(m):
            self._t_speeds = m.t
        return estimate

    def has_speed(self, measurement: PairMeasurement) -> bool:
        """Whether ``measurement`` holds a wheel speed this filter reads (either, here)."""
        return not (math.isnan(measurement.v_rear) and math.isnan(measurement.v_front))

    def _guarded_step(self, measurement: PairMeasurement, has_data: bool) -> PairEstimate:
        """:meth:`step` but for the time of the last row with a reading."""
        m = measurement
        since_data = m.t - self._t_data if has_data else 0.0
        since_speeds = m.t - self._t_speeds if self.has_speed(m) else 0.0
        if not self._starting_afresh:
            if m.t - self._t > self.MAX_GAP or since_data > self.MAX_GAP:
                return self._start_afresh(m, self._counters())
            if since_speeds > self.MAX_SPEED_GAP:
                return self._start_from_next(m, self._counters())
        if since_speeds > self.SPEED_CHECK_GAP and self.gated:
            self._rows_to_check = self.SPEED_CHECK_ROWS
        check = self._rows_to_check > 0 and self.has_speed(m)
        if check:
            self._rows_to_check -= 1
        counters = self._counters()
        try:
            estimate = self.filter_step(measurement)
        except NumericalError:
            if self._starting_afresh or self._age < 2:
                raise  # a filter fails at once even fresh: the settings or the log are wrong
            return self._start_afresh(m, counters)
        self._age += 1
        if self._starting_afresh:
            return estimate
        if check and self._left_out_speeds(counters):
            return self._start_from_next(m, counters)
        if not _plausible(estimate):
            return self._start_afresh(m, counters)
        if self._age > 2:
            self._ran_sanely = True
        return estimate

    @property
    def gated(self) -> bool:
        """Whether this filter has an outlier gate that can leave readings out."""
        gate = getattr(self, "gate", None)
        return isinstance(gate, OutlierGate) and gate.sigmas is not None

    def _left_out_speeds(self, counters: Kept) -> bool:
        """Whether the outlier gate left a wheel speed out since ``counters`` were taken."""
        gate = getattr(self, "gate", None)
        before = counters.gate
        if not isinstance(gate, OutlierGate) or before is None:
            return False
        return any(gate.rejected[s] > before.rejected[s] for s in (Sensor.V_REAR, Sensor.V_FRONT))

    def _counters(self) -> Kept:
        """What a fresh start keeps: :data:`KEPT_COUNTERS`, the outlier gate's counts and the
        sensor calibration learned so far (see :class:`Kept`)."""
        gate = getattr(self, "gate", None)
        return Kept(
            {name: getattr(self, name) for name in self.KEPT_COUNTERS},
            gate.counts() if isinstance(gate, OutlierGate) else None,
            self.calibration(),
        )

    def _learn_speed_scale(
        self, std: float | None, psd: float | None, index: int, mean: float | None = None
    ) -> None:
        """Set up the learned front speed scale: its log is state ``index`` with prior mean
        ``log(mean)`` (None: 0, see :func:`checked_scale_mean`) and spread ``std`` (None: not
        learned), and random walk ``psd`` (see :func:`checked_scale_psd`). Call before the
        state's dimension is fixed; ``std`` is checked by the caller."""
        self.speed_scale_std = None if std is None else float(std)
        self.speed_scale_psd = checked_scale_psd(std, psd)
        self.speed_scale_log_mean = checked_scale_mean(std, mean)
        self.scale_index = None if std is None else index

    def _scale_prior(self) -> tuple[float, float]:
        """``(mean, variance)`` a new filter gives the scale's log: what the filter before a
        fresh start learned (:meth:`keep_calibration`), else ``log(speed_scale_mean)`` and
        ``speed_scale_std²``."""
        return self._scale_start or (self.speed_scale_log_mean, (self.speed_scale_std or 0.0) ** 2)

    def _scale_state(self) -> tuple[float, float] | None:
        """``(mean, variance)`` of the scale's log in the current filter, None without one."""
        kf, i = self._kf, self.scale_index
        if i is None or kf is None:
            return None
        return float(kf.x[i, 0]), float(kf.P[i, i])

    def speed_scale(self) -> tuple[float, float] | None:
        """The front speed reading's scale against the rear's as estimated so far, ``e^b``,
        and its standard deviation (dimensionless; from the most likely component); None
        without ``speed_scale_std`` or before the filter starts."""
        state = self._scale_state()
        if state is None:
            return None
        scale = math.exp(state[0])
        return scale, scale * math.sqrt(max(state[1], 0.0))

    def calibration(self) -> tuple[float, float] | None:
        """What the filter has learned of the sensors, which a fresh start keeps (the ground
        it forgets): ``(mean, variance)`` of a learned speed scale's log (see
        :func:`sane_calibration`), or None. Between a fresh start and the filter's first
        complete row, the calibration kept for it (so a second restart before then keeps it
        too)."""
        if self._kf is None:
            return self._scale_start
        state = self._scale_state()
        return None if state is None else sane_calibration(*state)

    def keep_calibration(self, calibration: tuple[float, float] | None) -> None:
        """Start the next filter from ``calibration`` (from :meth:`calibration`)."""
        self._scale_start = calibration

    def _start_afresh(self, measurement: PairMeasurement, counters: Kept) -> PairEstimate:
        """Start the filter afresh from ``measurement``, with the diagnostic ``counters`` (from
        :meth:`_counters`) restored. Rows of a speed-gap check still pending stay pending: a
        filter started from the first returning row has taken that row's speeds in untested
        (with a spike there, ``ekf`` stayed on it, 22 deg RMS after, where the next row's
        check restarts it)."""
        pending = self._rows_to_check
        self._restore(counters)
        self._rows_to_check = pending
        self.fresh_starts += 1
        self._starting_afresh = True
        try:
            estimate = self.filter_step(measurement)
        finally:
            self._starting_afresh = False
        if estimate.status == EstimateStatus.DROPOUT:
            return estimate
        if not _plausible(estimate):
            # The row itself is wild (one wheel's speed far off the other's, which no rigid
            # pair can have): report the pitch, as before any start, and start the filter
            # from the next complete row instead. The counts keep this row; the calibration
            # is the one from before it (the wild row would have taught the fresh filter a
            # wrong speed scale: a 2 m/s rear reading among 0.2 m/s ones on the first row
            # left ekf 4.0 deg front RMS after 5 s, against 2.8 without the spike).
            self._restore(dataclasses.replace(self._counters(), calibration=counters.calibration))
            return _pitch_only(measurement, EstimateStatus.RESTARTED)
        return dataclasses.replace(estimate, status=EstimateStatus.RESTARTED)

    def _start_from_next(self, measurement: PairMeasurement, counters: Kept) -> PairEstimate:
        """Reset the filter (``counters`` as for :meth:`_start_afresh`) and report
        ``measurement`` as its pitch: the filter starts from the next complete row. For the
        first row with speeds after a long run without: nothing can test its readings (an
        encoder coming back may spike, and the gate may just have left them out), and a
        filter started from a spike takes it as its speed."""
        self._restore(counters)
        self.fresh_starts += 1
        status = EstimateStatus.RESTARTED if measurement.complete else EstimateStatus.DROPOUT
        return _pitch_only(measurement, status)

    def _restore(self, counters: Kept) -> None:
        """Reset the filter, keeping the diagnostic ``counters`` (from :meth:`_counters`)."""
        sane = self._ran_sanely
        self.reset()
        self._ran_sanely = sane
        for name, value in counters.counters.items():
            setattr(self, name, value)
        gate = getattr(self, "gate", None)
        if isinstance(gate, OutlierGate) and counters.gate is not None:
            gate.restore_counts(counters.gate)
        self.keep_calibration(counters.calibration)

    def filter_step(self, measurement: PairMeasurement) -> PairEstimate:
        """One filter step (what :meth:`step` safeguards; subclasses extend this one)."""
        m = measurement
        if self._kf is None:
            check_time_stamp(math.nan, m.t)
            if not m.complete:
                if self.recording is not None:
                    self.recording.clear()  # a smoother only covers the filtered span
                return _pitch_only(m, EstimateStatus.DROPOUT)
            self._kf = self.start_filter(m)
            self._t = m.t
        kf = self._kf
        dt = self.elapsed(m.t)
        F = self.predict(kf, dt) if dt > 0 else np.eye(kf.dim_x)
        recording = self.recording
        if recording is None:
            status = self.update(kf, m)
        else:
            x_prior, P_prior = kf.x.copy(), kf.P.copy()
            status = self.update(kf, m)
            recording.append(
                KalmanStep.of(F, x_prior, P_prior, kf.x.copy(), kf.P.copy(), self.context())
            )
        return self.report(kf.x, kf.P, status)

    def context(self) -> object:
        """What :meth:`angles` needs besides a state to read the angles off it (recorded per
        step for smoothing); None unless a subclass needs more."""
        return None

    def angles(
        self, x: np.ndarray, P: np.ndarray, context: object = None
    ) -> tuple[float, float, float, float]:
        """``(γ1, γ2, σ1, σ2)`` in [rad] of a state and covariance recorded with ``context``."""
        r, f = self.REAR, self.FRONT
        return (
            float(x[r, 0]),
            float(x[f, 0]),
            math.sqrt(max(float(P[r, r]), 0.0)),
            math.sqrt(max(float(P[f, f]), 0.0)),
        )

    def report(self, x: np.ndarray, P: np.ndarray, status: EstimateStatus) -> PairEstimate:
        """Estimate from the current state and covariance."""
        return PairEstimate(*self.angles(x, P, self.context()), status)
