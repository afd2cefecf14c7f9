"""How much a reading whose error is correlated from step to step is worth.

A pseudo-measurement such as the terrain memory's remembered angle or the chord rule repeats
its error for as long as the ground under it is the same. Read at every sample as if
independent, it would be worth more the faster the log and the slower the vehicle, and the
filter would converge to its error. Three ways of counting it, each as a factor on the
reading's variance (one over the share of a full reading it carries):

* per second (:func:`reading_weakening`): at most ``rate`` full readings per second;
* per distance (:class:`DistanceCount`): one full reading per ``length`` of travel;
* from a bucket (:class:`ReadingBucket`): readings gained by travel, saved up to a capacity
  and spent at most at the per-second rate.
"""

from __future__ import annotations

__all__ = ["MAX_WEAKENING", "DistanceCount", "ReadingBucket", "reading_weakening"]

#: The most a reading's variance is inflated: no row carries less than 1/100 of a reading (a
#: nearly empty row with a huge variance would only make the update's innovation covariance
#: ill-conditioned).
MAX_WEAKENING = 100.0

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


class DistanceCount:
    """A reading whose error is correlated over ``length`` of travel, counted per distance.

    The travel since the last reading, ``d``, grows step by step; once it reaches
    ``length / MAX_WEAKENING`` the reading is taken with its variance times
    ``max(1, length / d)``, ``d / length`` of a full reading, and ``d`` starts again from zero.
    So the information per distance is one reading per ``length`` for steps shorter than it (a
    longer step, only possible across a gap in a log, counts as one reading), and none while
    standing.

    Args:
        length: The correlation length in [m].
    """

    def __init__(self, length: float) -> None:
        self.length = length
        #: Travel [m] since the last reading.
        self.travel = 0.0

    def clear(self) -> None:
        """Forget the travel counted so far."""
        self.travel = 0.0

    def weakening(self, travel: float) -> float | None:
        """Count a step of ``travel`` [m]; return the factor on this step's reading's variance
        [-], or None not to read it yet."""
        total = self.travel + travel
        if total * MAX_WEAKENING < self.length:
            self.travel = total
            return None
        self.travel = 0.0
        return max(1.0, self.length / total)


class ReadingBucket:
    """Readings paid for by travel and saved up: a token bucket that gains one reading per
    ``length`` of travel and holds at most ``capacity`` readings (full at the start).

    Args:
        length: The travel [m] that pays for one full reading.
        capacity: The most readings the bucket holds [-].
    """

    def __init__(self, length: float, capacity: float) -> None:
        self.length = length
        self.capacity = capacity
        #: Readings saved up [-].
        self.tokens = capacity

    def clear(self) -> None:
        """Fill the bucket again."""
        self.tokens = self.capacity

    def spend(self, travel: float, most: float) -> float | None:
        """Gain the readings a step of ``travel`` [m] pays for and spend up to ``most`` of them
        [-] on this step's reading; return the factor on its variance [-] (one over what it
        spends), or None not to read it (less than ``1 / MAX_WEAKENING`` of a reading in the
        bucket, which then keeps what it holds)."""
        tokens = min(self.capacity, self.tokens + travel / self.length)
        weight = min(most, tokens)
        if weight * MAX_WEAKENING < 1.0:
            self.tokens = tokens
            return None
        self.tokens = tokens - weight
        return 1.0 / weight
