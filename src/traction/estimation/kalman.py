"""Shared machinery of the filterpy-based pair estimators: one step template, one recorder.

The pieces the template uses live beside it: the stacked update's rows in
:mod:`~traction.estimation.stack`, the outlier gate in :mod:`~traction.estimation.gate` and
the stop detector in :mod:`~traction.estimation.stops`.

A :class:`KalmanPairEstimator` owns one filterpy ``ExtendedKalmanFilter`` and calls only its
``predict`` and ``update``. Subclasses say how to start the filter, how to predict over a time
step and which measurements to stack into the update. With recording on, every step's prior,
posterior and transition matrix are kept, which is what the RTS smoother
(:mod:`traction.estimation.smoother`) needs.
"""

from __future__ import annotations

import abc
import dataclasses
import math
from collections.abc import Collection
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..checks import is_finite_number
from ..errors import ConfigError, NumericalError
from .base import PairEstimator, Progress, check_time_stamp
from .gate import GateCounts, OutlierGate
from .log import PairEstimates, PairLog
from .stack import KalmanStep, MeasurementStack, Sensor, SparseMatrix
from .stops import StopDetector
from .types import EstimateStatus, PairEstimate, PairMeasurement, usable_readings

__all__ = [
    "KalmanPairEstimator",
    "KalmanStep",
    "Kept",
    "MeasurementStack",
    "OutlierGate",
    "PropagatedEKF",
    "Sensor",
    "SparseMatrix",
    "StopDetector",
    "plausible",
    "step_status",
]
# KalmanStep, MeasurementStack, OutlierGate, Sensor, SparseMatrix and StopDetector live in
# stack.py, gate.py and stops.py since session 20; they stay importable from here, where
# plugins written before found them.


class PropagatedEKF(ExtendedKalmanFilter):
    """filterpy's EKF whose state prediction is computed outside: :meth:`predict_x`
    (filterpy's documented extension point) moves the state to ``x_next``, which the estimator
    sets before each ``predict()``; ``F`` and ``Q`` are set as attributes as usual. The
    prediction is held by the filter, not a callback into the estimator, so that a copy of an
    estimator propagates its own filters. Without an ``x_next`` the state stays as it is."""

    x: np.ndarray

    def __init__(self, dim_x: int, dim_z: int) -> None:
        super().__init__(dim_x, dim_z)
        self.x_next: np.ndarray | None = None

    def predict_x(self, u: object = 0) -> None:
        if self.x_next is not None:
            self.x = self.x_next
            self.x_next = None


#: Standard deviation reported before the filter has started, in [rad].
UNKNOWN_ANGLE_STD = math.radians(30.0)

#: Causes of a fresh start (:attr:`KalmanPairEstimator.restart_causes`): a time gap (or a run
#: of rows with no reading) longer than ``MAX_GAP``; the wheel speeds back after more than
#: ``MAX_SPEED_GAP`` without; a speed left out on a row checked after a speed gap; a diverged
#: estimate; a numerical breakdown.
GAP, SPEED_GAP, SPEED_CHECK, DIVERGED_START, BREAKDOWN = (
    "time gap",
    "speed gap",
    "speed check",
    "diverged",
    "breakdown",
)
RESTART_CAUSES = (GAP, SPEED_GAP, SPEED_CHECK, DIVERGED_START, BREAKDOWN)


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
    if not (is_finite_number(psd) and psd >= 0):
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
    if not (is_finite_number(mean) and mean > 0):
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
        #: The fresh starts by cause (:data:`RESTART_CAUSES`), for a log's summary.
        self.restart_causes: dict[str, int] = {}
        #: The last estimate a step returned (held through a long run of empty rows).
        self._last_estimate: PairEstimate | None = None
        self._t_row = math.nan  # time of the last row stepped or held
        self._holding = False  # whether rows are being held (see step())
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
        step counts that row once). Through a run of rows with no reading (every reading
        empty, the time stamp given), the filter predicts for up to :data:`MAX_GAP`, or until
        the prediction diverges or breaks down; from there it holds its last estimate (flagged
        ``dropout``, with at least :data:`UNKNOWN_ANGLE_STD` of spread), and the next row with
        a reading starts it afresh: the run counts as a gap. Fresh starts are counted by
        cause in :attr:`restart_causes`."""
        m = usable_readings(measurement)
        # Every row, held or stepped: a fresh start forgets the filter's own last stamp.
        check_time_stamp(self._t_row, m.t)
        has_data = not (
            math.isnan(m.pitch)
            and math.isnan(m.v_rear)
            and math.isnan(m.v_front)
            and math.isnan(m.pitch_rate)
        )
        last = self._last_estimate
        if (
            not has_data
            and last is not None
            and (self._holding or m.t - self._t_data > self.MAX_GAP)
        ):
            # Past MAX_GAP of rows with no reading (or where predicting through them diverged
            # sooner), prediction is no estimate: hold the last one, with at least
            # UNKNOWN_ANGLE_STD. The filter is not stepped; the next row with a reading starts
            # it afresh, a gap. Predicted on, ekf's front angle drifted to 86° over 30 s of
            # empty rows, and ekf-map's spread passed 90° within 3 s (each a "divergence").
            self._t_row = m.t
            return self._hold(last)
        estimate = self._guarded_step(m, has_data)
        self._t_row = m.t
        self._last_estimate = estimate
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
            if m.t - self._t > self.MAX_GAP or since_data > self.MAX_GAP or self._holding:
                return self._start_afresh(m, self._counters(), GAP)
            if since_speeds > self.MAX_SPEED_GAP:
                return self._start_from_next(m, self._counters(), SPEED_GAP)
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
            if not has_data and self._last_estimate is not None:
                return self._hold(self._last_estimate)  # predicting through empty rows
            return self._start_afresh(m, counters, BREAKDOWN)
        self._age += 1
        if self._starting_afresh:
            return estimate
        if check and self._left_out_speeds(counters):
            return self._start_from_next(m, counters, SPEED_CHECK)
        if not _plausible(estimate):
            if not has_data and self._last_estimate is not None:
                # Diverged while predicting through rows with no reading: nothing was read
                # wrong, the run is a gap. Hold until a reading comes, which starts afresh.
                return self._hold(self._last_estimate)
            return self._start_afresh(m, counters, DIVERGED_START)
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

    def _hold(self, last: PairEstimate) -> PairEstimate:
        """Hold ``last`` through the rows with no reading from here on (see :meth:`step`):
        flagged ``dropout``, with at least :data:`UNKNOWN_ANGLE_STD` of spread."""
        self._holding = True
        return PairEstimate(
            last.gamma_rear,
            last.gamma_front,
            max(last.gamma_rear_std, UNKNOWN_ANGLE_STD),
            max(last.gamma_front_std, UNKNOWN_ANGLE_STD),
            EstimateStatus.DROPOUT,
        )

    def _count_restart(self, cause: str) -> None:
        """Count a fresh start in :attr:`fresh_starts` and, by ``cause``, in
        :attr:`restart_causes`."""
        self.fresh_starts += 1
        self.restart_causes[cause] = self.restart_causes.get(cause, 0) + 1

    def _start_afresh(
        self, measurement: PairMeasurement, counters: Kept, cause: str
    ) -> PairEstimate:
        """Start the filter afresh from ``measurement``, with the diagnostic ``counters`` (from
        :meth:`_counters`) restored. Rows of a speed-gap check still pending stay pending: a
        filter started from the first returning row has taken that row's speeds in untested
        (with a spike there, ``ekf`` stayed on it, 22 deg RMS after, where the next row's
        check restarts it)."""
        pending = self._rows_to_check
        self._restore(counters)
        self._rows_to_check = pending
        self._count_restart(cause)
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

    def _start_from_next(
        self, measurement: PairMeasurement, counters: Kept, cause: str
    ) -> PairEstimate:
        """Reset the filter (``counters`` as for :meth:`_start_afresh`) and report
        ``measurement`` as its pitch: the filter starts from the next complete row. For the
        first row with speeds after a long run without: nothing can test its readings (an
        encoder coming back may spike, and the gate may just have left them out), and a
        filter started from a spike takes it as its speed."""
        self._restore(counters)
        self._count_restart(cause)
        status = EstimateStatus.RESTARTED if measurement.complete else EstimateStatus.DROPOUT
        return _pitch_only(measurement, status)

    def _restore(self, counters: Kept) -> None:
        """Reset the filter, keeping the diagnostic ``counters`` (from :meth:`_counters`)."""
        sane, causes = self._ran_sanely, self.restart_causes
        self.reset()
        self._ran_sanely, self.restart_causes = sane, causes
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
