"""What a pair's wheels saw of the ground, remembered by position: :class:`TerrainMemory`.

The rear wheel crosses the ground the front wheel crossed a wheelbase of travel earlier (and
the front wheel, reversing, the rear's): ``ekf`` and the rover chains read the other wheel's
remembered contact angle and curvature as a measurement.
"""

from __future__ import annotations

import math

from ..checks import is_finite_number
from ..errors import ConfigError

__all__ = ["MEMORY_HORIZON", "MemoryOffset", "TerrainMemory"]

#: How far from where a wheel writes its memory keeps what it wrote, in wheelbases (of the
#: pair; of the rover's rear-to-front axle distance for the six-wheel chain's rear filter):
#: the memory is read a wheelbase behind the leading wheel, and ground left much further
#: behind is placed by odometry that has drifted since. Without a horizon the memory grew by
#: a cell per step for ever (about 10 MB per 50,000 steps of ``ekf``), and so did the cost of
#: copying it for a fork.
MEMORY_HORIZON = 50.0


class TerrainMemory:
    """Contact angles and curvatures remembered against horizontal position, per wheel.

    Positions are binned in cells of ``cell`` metres; a cell keeps the latest value written to
    it. :meth:`read` returns what the *other* wheel wrote, linearly interpolated between the two
    nearest written cells around the position (None when the other wheel has not been there).
    With a ``horizon``, a wheel's cells further than that from where it writes are forgotten
    (from time to time: every cell within the horizon is always kept), so the memory stays
    bounded on a long run.

    Args:
        cell: Cell length in [m].
        horizon: Distance [m] from a wheel's latest write within which its cells are kept;
            None to keep every cell.
    """

    def __init__(self, cell: float, horizon: float | None = None) -> None:
        if not (is_finite_number(cell) and cell > 0):
            raise ConfigError(f"the memory's cell must be a length > 0 in [m], got {cell!r}")
        if horizon is not None and not (is_finite_number(horizon) and horizon > 0):
            raise ConfigError(
                f"the memory's horizon must be a length > 0 in [m] or None, got {horizon!r}"
            )
        self.cell = cell
        self.horizon = horizon
        #: The horizon in cells (None: no horizon).
        self._span = None if horizon is None else max(1, math.ceil(horizon / cell))
        self._cells: tuple[dict[int, tuple[float, float, float, float, float]], ...] = ({}, {})

    def clear(self) -> None:
        """Forget everything."""
        for cells in self._cells:
            cells.clear()

    def __deepcopy__(self, memo: dict[int, object]) -> TerrainMemory:
        """A copy that shares the remembered values (immutable tuples): the cells' dicts are
        copied, not their contents, so a fork (:meth:`ContactEKF.fork`) costs at most the
        cells within the horizon, however far the vehicle has gone."""
        twin = TerrainMemory(self.cell, self.horizon)
        twin._cells = tuple(dict(cells) for cells in self._cells)
        return twin

    def write(
        self,
        wheel: int,
        x: float,
        gamma: float,
        gamma_var: float,
        kappa: float,
        kappa_var: float,
        height: float = 0.0,
    ) -> None:
        """Remember wheel ``wheel``'s (0 rear, 1 front) estimate at position ``x`` [m], and the
        height [m] of its centre there (from any datum the wheel keeps to; only differences
        are used, by :meth:`chord_error`)."""
        cells = self._cells[wheel]
        k = round(x / self.cell)
        cells[k] = (gamma, gamma_var, kappa, kappa_var, height)
        span = self._span
        if span is not None and len(cells) > 4 * span:
            # Keep ±span cells about this one: at most 2·span + 1, so the next pass is at
            # least 2·span writes of new cells away (amortised, a constant cost per write).
            for far in [i for i in cells if abs(i - k) > span]:
                del cells[far]

    def read(self, wheel: int, x: float) -> tuple[float, float, float, float] | None:
        """The other wheel's remembered ``(γ, var γ, κ, var κ)`` at ``x`` for wheel ``wheel``
        (0 rear, 1 front): the angle in [rad], its variance in [rad²], the curvature in [rad/m]
        and its variance in [rad²/m²], at the horizontal odometry position ``x`` in [m]."""
        seen = self._at(1 - wheel, x)
        return None if seen is None else seen[:4]

    def _at(self, wheel: int, x: float) -> tuple[float, float, float, float, float] | None:
        """What wheel ``wheel`` wrote at ``x``: ``(γ, var γ, κ, var κ, height)``, linearly
        interpolated between the two nearest cells (the larger variances), None unless both
        are written."""
        cells = self._cells[wheel]
        u = x / self.cell
        lo = math.floor(u)
        a, b = cells.get(lo), cells.get(lo + 1)
        if a is None or b is None:
            return None
        w = u - lo
        return (
            (1 - w) * a[0] + w * b[0],
            max(a[1], b[1]),
            (1 - w) * a[2] + w * b[2],
            max(a[3], b[3]),
            (1 - w) * a[4] + w * b[4],
        )

    def chord_error(self, wheel: int, x0: float, x1: float) -> float | None:
        """The chord rule's error [rad] on the ground wheel ``wheel`` (0 rear, 1 front)
        remembered between ``x0`` and ``x1`` [m] (``x0 < x1``), or None where it has not been
        at both.

        The chord's direction is ``atan2(Δy, Δx)``, with ``Δy`` the rise of the wheel's
        centre between the two places, from the heights it wrote there (its speed times the
        sine of its contact angle, integrated as it drove: the remembered ground between,
        whatever its shape). The rule (:class:`~traction.estimation.ekf.ContactEKF`)
        estimates that direction from the ends alone, ``(γ0 + γ1)/2 + L (κ0 − κ1)/12`` over
        the chord's length ``L``, which is exact for a cubic slope profile and wrong where
        the profile is not smooth: with a step's face between the wheels, both ends on level
        ground, the rule says level where the chord climbs the step. The difference, chord
        minus rule, is returned. Each end is read as :meth:`read` does, or from the one
        written cell next to it (the leading wheel has not reached the next cell yet).
        """
        a, b = self._near(wheel, x0), self._near(wheel, x1)
        if a is None or b is None:
            return None
        run, rise = x1 - x0, b[4] - a[4]
        length = math.hypot(run, rise)
        rule = 0.5 * (a[0] + b[0]) + length * (a[2] - b[2]) / 12.0
        return math.atan2(rise, run) - rule

    def _near(self, wheel: int, x: float) -> tuple[float, float, float, float, float] | None:
        """As :meth:`_at`, or else the nearer of the two cells around ``x`` that is written
        (None if neither is)."""
        seen = self._at(wheel, x)
        if seen is not None:
            return seen
        cells = self._cells[wheel]
        u = x / self.cell
        lo = math.floor(u)
        order = (lo, lo + 1) if u - lo < 0.5 else (lo + 1, lo)
        return next((cells[i] for i in order if i in cells), None)


class MemoryOffset:
    """The remembered angles' learned offset, per wheel: an exponential mean, over ``length``
    of travel, of the disagreement between a wheel's memory readings and the filter's
    predicted angle, each reading weighted by the travel since the wheel's last one.

    The memory closes a loop around a pair: the front wheel writes its estimate, the rear
    wheel reads it a wheelbase later, and the pair's rules between the two angles hand the
    rear wheel's error back to the front. An error the loop passes on whole, wheelbase after
    wheelbase, is a slow one, the level of the remembered angles rather than the terrain's
    shape under a wheel. Taking off their mean disagreement with the filter over the last
    ``length`` of travel keeps the shape, which the memory is for, and leaves the level to
    the wheels' own sensors. (The offset's own error, a small share of the reading's when
    ``length`` spans many readings, is not added to its variance.)

    Args:
        length: The travel [m] the mean is taken over.
        gap: Readings of a wheel more than this travel [m] apart end a run of them: the
            offset fades over the gap, and the first reading back counts only its own step's
            travel (alone it is noise). Closer readings (a log whose step is longer than a
            memory cell reads the memory only on some steps) count every metre between.
    """

    def __init__(self, length: float, gap: float) -> None:
        self.length = length
        self.gap = gap
        self.clear()

    def clear(self) -> None:
        """Forget the offsets learned."""
        #: Per wheel (rear, front): the learned offset [rad].
        self.offset = [0.0, 0.0]
        #: Per wheel: the travel [m] since its offset was last updated.
        self.travel = [0.0, 0.0]
        #: This step's travel [m] (:meth:`advance`).
        self.step = 0.0

    def advance(self, travel: float) -> None:
        """Count a step of ``travel`` [m] (once per filter step, read or not)."""
        self.step = travel
        self.travel[0] += travel
        self.travel[1] += travel

    def learn(self, wheel: int, disagreement: float) -> float:
        """The offset [rad] of ``wheel`` (0 rear, 1 front) to take off this step's reading,
        and learn from its ``disagreement`` [rad] (the remembered angle less the predicted
        one)."""
        offset = self.offset[wheel]
        travel = self.travel[wheel]
        self.travel[wheel] = 0.0
        step = self.step
        if travel - step > self.gap:
            # A stretch without readings before this step: the offset has faded over it, and
            # this first reading back counts only its own step's travel.
            offset *= math.exp(-(travel - step) / self.length)
            travel = step
        rate = -math.expm1(-travel / self.length)
        self.offset[wheel] = offset + rate * (disagreement - offset)
        return offset
