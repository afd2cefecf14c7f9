"""A test for a wheel slipping: does the pitch agree better without one wheel's speed?

The pair filters take an encoder's speed for the wheel centre's (Eq. 1 and 2). A driven wheel
that slips turns faster than its centre moves, so for as long as it slips its reading is too
high, and the rigidity constraint explains the extra speed with the angles: without a gyro a
front wheel reading 10 % high for 2 s cost ``ekf`` about 19° at the front for the next 20 s
(docs/results/estimation-slip.md). One reading cannot tell a slip from real motion: a wheel
rolling onto a bump speeds up alone too. What tells them apart is the pitch that follows: the
angles a slip implies would turn the body, and it does not turn.

So where one wheel's reading jumps off the other's (:meth:`SlipTest.jumped`), the filter
forks: a copy of it (the *twin*) goes on without that wheel's speed, the filter itself with
it, both on the same readings otherwise. Each step adds to a log-likelihood ratio the
difference of their predictive log densities of the pitch reading (which both read and which
the slip does not touch; not a gyro's pitch rate, see :data:`SLIP_EVIDENCE`).
Where it passes :data:`SLIP_EVIDENCE` within :data:`SLIP_TEST_TIME`, the twin was right:
the filter takes the twin's state and keeps that wheel's speed out (:class:`SlipHold`) until
its difference from the other wheel's is back nearer the one before the jump than the
slipping one (:data:`BACK_ROWS` rows in a row), or for :data:`SLIP_MAX` at most. Otherwise
the twin is dropped and nothing changed. A test costs a second filter for its length; on the
benchmark's logs one starts on about every other log, and none proves its twin right.

The constants were set on the slip episodes of ``scripts/slip_episodes.py`` (benchmark
terrain) and checked for false alarms on bumps and rough ground; see the slip page.
"""

from __future__ import annotations

import math
import statistics
from collections import deque
from dataclasses import dataclass, field
from typing import Protocol

from .gate import OutlierGate, signed_gap
from .stack import Sensor
from .types import PairEstimate, PairMeasurement

__all__ = [
    "BACK_ROWS",
    "SHIFT_SIGMAS",
    "SLIP_EVIDENCE",
    "SLIP_MAX",
    "SLIP_TEST_TIME",
    "TRIGGER_SIGMAS",
    "Forkable",
    "SlipHold",
    "SlipTest",
    "SlipTrial",
]

#: A row's front-less-rear speed difference this many of its σ off the median of the last
#: three starts a test (dimensionless).
TRIGGER_SIGMAS = 3.0
#: Or the mean of the last three differences this many of its σ off the mean of the ten before
#: (a smaller jump, seen a row or two late; dimensionless).
SHIFT_SIGMAS = 3.5
#: Log-likelihood ratio (in nats) of the pitch readings for the twin without the wheel's speed
#: over the filter with it at which the wheel is taken to slip. A gyro's pitch rate is not
#: weighed: with it the test also found slips under a gyro (a front wheel 10 % high for 2 s:
#: 3.98° → 1.31° front RMS over the 7 s after), but a filter without a speed, its prediction
#: wider, explained a gyro on rough ground better where nothing slipped (47 of 51 tests taken
#: over on ``scripts/slip_false_alarms.py``'s roughest terrain, 2 seeds: front 16.1° → 18.7°).
SLIP_EVIDENCE = 2.0
#: Longest test, in [s]: a twin not proven right by then is dropped.
SLIP_TEST_TIME = 3.0
#: Longest a wheel's speed is held out as slipping, in [s], from the test's start.
SLIP_MAX = 10.0
#: Rows in a row whose difference lies nearer the one before the jump than the slipping one,
#: after which a held-out wheel's speed is read again.
BACK_ROWS = 3
#: How fast the slipping difference is followed while a wheel is held out (per row).
_LEVEL_GAIN = 0.1
#: :data:`SHIFT_SIGMAS` times the spread of a mean of three less a mean of ten, in σ.
_SHIFT_SD = SHIFT_SIGMAS * math.sqrt(1.0 / 3.0 + 1.0 / 10.0)
#: Rows kept: the three that a trigger compares and the ten before them.
_HISTORY = 13


class Forkable(Protocol):
    """What :class:`SlipTest` needs of a filter."""

    gate: OutlierGate
    #: The log predictive density of the last step's pitch reading (NaN: none was read).
    pitch_loglik: float
    #: Tests started and wheels found slipping (diagnostics).
    slip_tests: int
    slips: int

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        """One filter step."""

    def fork(self) -> Forkable:
        """An independent copy of the filter, with no slip test of its own."""

    def adopt(self, twin: Forkable) -> None:
        """Take over the state of ``twin`` (from :meth:`fork`)."""

    def running(self) -> bool:
        """Whether the filter has started (a test needs a state to fork)."""


@dataclass
class SlipTrial:
    """A test in progress: the twin without wheel speed ``sensor`` and the evidence so far."""

    sensor: int
    #: When the test started, in [s].
    start: float
    #: The wheel's difference from the other wheel's speed before the jump [m/s] (signed so
    #: that the wheel's own reading counts positive).
    before: float
    twin: Forkable
    #: Log-likelihood ratio of the pitch readings, twin over filter [nats].
    evidence: float = 0.0
    #: The wheel's signed differences [m/s] read during the test.
    during: list[float] = field(default_factory=list)


@dataclass
class SlipHold:
    """Wheel speed ``sensor`` held out as slipping since ``start`` [s]."""

    sensor: int
    start: float
    before: float
    #: The slipping difference [m/s], followed while held.
    level: float
    #: Rows in a row back nearer ``before`` than ``level``.
    back: int = 0


class SlipTest:
    """The fork-and-compare test for one pair filter (see the module docstring).

    Args:
        speed_std: Standard deviation of a wheel speed reading in [m/s] (the filter's R).
    """

    def __init__(self, speed_std: float) -> None:
        #: Standard deviation of the difference of two readings [m/s].
        self.difference_std = math.sqrt(2.0) * speed_std
        self.trial: SlipTrial | None = None
        self.hold: SlipHold | None = None
        self.clear()

    def clear(self) -> None:
        """Forget the readings, any test and any hold (the filter restarted)."""
        self._forget()
        self.trial = None
        self.hold = None

    def _forget(self) -> None:
        """Forget the readings (so that the rows before do not make a jump)."""
        #: Per wheel (rear, front), its last readings, on rows with both.
        self._speeds: tuple[deque[float], deque[float]] = (
            deque(maxlen=_HISTORY),
            deque(maxlen=_HISTORY),
        )

    def _differences(self) -> list[float]:
        """The front-less-rear differences [m/s] of the rows kept, oldest first."""
        return [f - r for r, f in zip(*self._speeds, strict=True)]

    @staticmethod
    def _difference(m: PairMeasurement) -> float:
        """The front-less-rear speed reading [m/s], NaN unless both are read."""
        return m.v_front - m.v_rear

    def jumped(self, m: PairMeasurement) -> int | None:
        """The wheel speed (a :class:`Sensor`) whose reading in ``m`` jumped up off the
        other's, or None.

        A jump: the difference is :data:`TRIGGER_SIGMAS` off the median of the last three, or
        the mean of it and the two before :data:`SHIFT_SIGMAS` off the mean of the ten before
        those (a smaller jump, seen a row or two late). The wheel is the one whose own
        reading moved more by the same measure, and it counts only where that reading moved
        up, in the direction of motion: a driven wheel slipping turns faster than its centre
        moves. So the end of a slip, where the reading falls back, starts no test (with the
        slip's start missed, a test there held the good reading out for 10 s), and neither
        does a braked wheel skidding."""
        d = self._difference(m)
        if not math.isfinite(d) or len(self._speeds[0]) < 3:
            return None
        sd = self.difference_std
        last = self._differences()
        readings = (m.v_rear, m.v_front)
        moves: list[float] | None = None
        if abs(d - sorted(last[-3:])[1]) > TRIGGER_SIGMAS * sd:
            moves = [
                z - sorted(list(w)[-3:])[1] for w, z in zip(self._speeds, readings, strict=True)
            ]
        elif len(last) >= 12:
            shift = abs((last[-2] + last[-1] + d) / 3.0 - sum(last[-12:-2]) / 10.0)
            if shift > _SHIFT_SD * sd:
                moves = []
                for w, z in zip(self._speeds, readings, strict=True):
                    r = list(w)
                    moves.append((r[-2] + r[-1] + z) / 3.0 - sum(r[-12:-2]) / 10.0)
        if moves is None:
            return None
        wheel = 1 if abs(moves[1]) >= abs(moves[0]) else 0
        if moves[wheel] * readings[wheel] <= 0.0:
            return None  # the reading fell, or the wheel stands still
        return Sensor.V_FRONT if wheel == 1 else Sensor.V_REAR

    def _before(self, sensor: int) -> float:
        """The wheel's signed difference before the jump: the median of the ten before the
        last three where there are twelve, else of the last three."""
        last = self._differences()
        base = last[-12:-2] if len(last) >= 12 else last[-3:]
        return signed_gap(sensor, statistics.median(base))

    def observe(self, m: PairMeasurement) -> None:
        """Add the readings of a step (after it ran)."""
        d = self._difference(m)
        if math.isfinite(d):
            self._speeds[0].append(m.v_rear)
            self._speeds[1].append(m.v_front)
            if self.trial is not None:
                self.trial.during.append(signed_gap(self.trial.sensor, d))

    def before_step(self, flt: Forkable, m: PairMeasurement) -> None:
        """End a hold whose wheel reads like the other again, or start a test where a wheel's
        reading jumped (forking ``flt``)."""
        hold = self.hold
        if hold is not None:
            d = self._difference(m)
            if math.isfinite(d):
                now = signed_gap(hold.sensor, d)
                if abs(now - hold.before) < abs(now - hold.level):
                    hold.back += 1
                else:
                    hold.back = 0
                    hold.level += _LEVEL_GAIN * (now - hold.level)
            if hold.back >= BACK_ROWS or m.t - hold.start > SLIP_MAX:
                flt.gate.held_out = frozenset()
                self.hold = None
                self._forget()  # the rows of the hold are no level to jump from
            return
        gate = flt.gate
        if self.trial is not None or gate.sigmas is None or not flt.running():
            return
        if gate.settling(m.t):
            return
        sensor = self.jumped(m)
        if sensor is None:
            return
        flt.slip_tests += 1
        twin = flt.fork()
        twin.gate.held_out = frozenset((sensor,))
        self.trial = SlipTrial(sensor, m.t, self._before(sensor), twin)

    def after_step(self, flt: Forkable, m: PairMeasurement) -> bool:
        """Weigh the step's evidence; where it proves the twin right, make ``flt`` take it over
        and hold the wheel out. Returns whether it did (the step's estimate is the twin's)."""
        trial = self.trial
        if trial is None:
            return False
        a, b = trial.twin.pitch_loglik, flt.pitch_loglik
        if math.isfinite(a) and math.isfinite(b):
            trial.evidence += a - b
        if trial.evidence > SLIP_EVIDENCE:
            self.take_over(flt, trial)
            return True
        if m.t - trial.start > SLIP_TEST_TIME:
            self.trial = None
        return False

    def take_over(self, flt: Forkable, trial: SlipTrial) -> None:
        """Make ``flt`` take ``trial``'s twin over and hold its wheel out: where the evidence
        proves the twin right, or where ``flt`` broke down during the test (started afresh,
        which cleared the test) while the twin ran on."""
        flt.adopt(trial.twin)
        level = statistics.median(trial.during) if trial.during else trial.before
        self.hold = SlipHold(trial.sensor, trial.start, trial.before, level)
        self.trial = None
        flt.slips += 1
