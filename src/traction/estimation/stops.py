"""Whether a pair's wheels stand still: :class:`StopDetector`."""

from __future__ import annotations

import math
from collections import deque

from ..errors import ConfigError

__all__ = ["StopDetector"]

#: Readings up to this speed [m/s] leave the running sum without a loss that matters (its
#: rounding, 1e-13 m/s here); past it the sum is taken afresh when one leaves.
_EXACT_SPEED = 1e3


class StopDetector:
    """Whether each wheel stands still, from the mean of its raw speed readings over the last
    ``window`` seconds.

    A wheel is stopped while that mean is within ``sigmas`` of its own standard deviation,
    ``σ_v / √n`` for ``n`` readings, of zero. Averaging is what tells a slow wheel from a
    stopped one: a single reading (or the filter's speed state, which follows the readings
    closely) cannot tell 0.025 m/s from 0 with a noise of 0.01 m/s, but the mean of 25 readings
    can. ``sigmas = 0`` never counts a wheel as stopped.

    With ``release_sigmas`` the test has hysteresis: a wheel that has stood still for a whole
    window counts as moving again only once its mean leaves ``release_sigmas`` standard
    deviations of zero. Over a long stop the mean of pure noise leaves ``sigmas`` = 3 now and
    then (0.3 % of its samples, for a few samples each time); a wider release keeps the wheel
    stopped through them. A shorter stop (a start from rest, say) is released at ``sigmas``.

    Args:
        speed_std: Speed noise σ_v in [m/s].
        sigmas: Width of the test, in standard deviations of the mean (dimensionless).
        window: Averaging window in [s].
        release_sigmas: Width a stopped wheel's mean must leave to count as moving again
            (dimensionless, at least ``sigmas``); None for no hysteresis.
    """

    def __init__(
        self,
        speed_std: float,
        sigmas: float,
        window: float = 0.5,
        release_sigmas: float | None = None,
    ) -> None:
        if release_sigmas is not None and not release_sigmas >= sigmas:
            raise ConfigError(
                f"release_sigmas must be >= sigmas ({sigmas}), got {release_sigmas!r}"
            )
        self.speed_std = speed_std
        self.sigmas = sigmas
        self.window = window
        self.release_sigmas = release_sigmas
        self._readings: tuple[deque[tuple[float, float]], ...] = (deque(), deque())
        self.clear()

    def clear(self) -> None:
        """Forget every reading."""
        for readings in self._readings:
            readings.clear()
        self._sums = [0.0, 0.0]
        self._stopped = [False, False]
        self._since = [math.nan, math.nan]  # when each wheel was last found stopped [s]

    def add(self, t: float, v_rear: float, v_front: float) -> None:
        """Take the speed readings [m/s] at time ``t`` [s] (NaN: none for that wheel)."""
        for wheel, v in enumerate((v_rear, v_front)):
            readings = self._readings[wheel]
            if math.isfinite(v):
                readings.append((t, v))
                self._sums[wheel] += v
            refresh = False
            while readings and readings[0][0] < t - self.window - 1e-12:
                old = readings.popleft()[1]
                self._sums[wheel] -= old
                refresh = refresh or abs(old) > _EXACT_SPEED
            if refresh:
                # A huge reading (a corrupt 1e20 m/s) leaving the window takes the others'
                # digits with it from a running sum (1e20 + 5 − 1e20 = 0: the wheel then
                # looked stopped for the rest of the run): sum the window afresh.
                self._sums[wheel] = sum(v for _, v in readings)
            n = len(readings)
            if n == 0:
                self._sums[wheel] = 0.0
                self._stopped[wheel] = False
            else:
                mean = self._sums[wheel] / n
                width = self.sigmas
                held = self._stopped[wheel] and t - self._since[wheel] >= self.window - 1e-9
                if held and self.release_sigmas is not None:
                    width = self.release_sigmas
                stopped = abs(mean) < width * self.speed_std / math.sqrt(n)
                if stopped and not self._stopped[wheel]:
                    self._since[wheel] = t
                self._stopped[wheel] = stopped

    def stopped(self, wheel: int) -> bool:
        """Whether wheel ``wheel`` (0 rear, 1 front) stands still, as of the last :meth:`add`."""
        return self._stopped[wheel]

    @property
    def both_stopped(self) -> bool:
        """Whether both wheels stand still, as of the last :meth:`add`."""
        return self._stopped[0] and self._stopped[1]
