"""Whether a pair's wheels stand still: :class:`StopDetector`."""

from __future__ import annotations

import math
from collections import deque

__all__ = ["StopDetector"]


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
