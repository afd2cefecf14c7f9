"""The outlier gate of the pair filters: which sensor readings an update leaves out.

See :class:`OutlierGate`.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass

from filterpy.kalman import ExtendedKalmanFilter

from ..checks import is_finite_number
from ..errors import ConfigError
from .log import MAX_MEDIAN_STEP
from .stack import MeasurementStack, Sensor

__all__ = [
    "GateCounts",
    "OutlierGate",
    "signed_gap",
]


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


#: The widest gate [innovation standard deviations] (wider is no gate: pass None).
_MAX_SIGMAS = 1e6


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
            is_finite_number(sigmas) and 0 < sigmas <= _MAX_SIGMAS  # squared below: finite
        ):
            raise ConfigError(
                f"outlier_sigmas must be a number in (0, {_MAX_SIGMAS:g}] or None (none: no "
                f"gate), got {sigmas!r}"
            )
        if not (is_finite_number(hold) and hold >= 0):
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
