"""The stop test of a pair's wheels: :class:`~traction.estimation.stops.StopDetector`."""

from __future__ import annotations

import pytest

from traction.errors import ConfigError
from traction.estimation.stops import StopDetector

SIGMA = 0.001  # [m/s]
DT = 0.02  # [s]; a 0.5 s window holds 26 readings


def test_a_mean_within_three_sigmas_of_zero_is_a_stop() -> None:
    detector = StopDetector(SIGMA, 3.0)
    assert all(_flags(detector, [0.0] * 50))
    # Readings of 4 σ/√n: moving once the window's mean reaches 3 σ/√n.
    assert not _flags(detector, [4.0 * SIGMA / 26**0.5] * 50, t0=1.0)[-1]
    assert not detector.stopped(0) and not detector.stopped(1)


def _flags(detector: StopDetector, speeds: list[float], t0: float = 0.0) -> list[bool]:
    """``both_stopped`` after each of ``speeds`` [m/s], one reading per DT from ``t0``."""
    out = []
    for k, v in enumerate(speeds):
        detector.add(t0 + k * DT, v, v)
        out.append(detector.both_stopped)
    return out


def test_hysteresis_holds_a_long_stop_through_a_noise_excursion() -> None:
    """A wheel stopped for a whole window is released only beyond ``release_sigmas``."""
    long_stop = StopDetector(SIGMA, 3.0, release_sigmas=6.0)
    excursion = 4.5 * SIGMA / 26**0.5  # a mean beyond 3 σ, within 6
    flags = _flags(long_stop, [0.0] * 50 + [excursion] * 50)
    assert all(flags)
    plain = StopDetector(SIGMA, 3.0)
    assert not all(_flags(plain, [0.0] * 50 + [excursion] * 50))  # without: released
    assert not _flags(long_stop, [7.0 * SIGMA / 26**0.5] * 50, t0=2.0)[-1]


def test_a_stop_shorter_than_the_window_is_released_as_without_hysteresis() -> None:
    """A start from rest: 0.1 s stopped, then a mean that rises past 3 σ within the window."""
    speeds = [0.0] * 5 + [5.5 * SIGMA / 26**0.5] * 40
    held = _flags(StopDetector(SIGMA, 3.0, release_sigmas=6.0), speeds)
    plain = _flags(StopDetector(SIGMA, 3.0), speeds)
    assert held == plain
    assert held[0] and not held[-1]


def test_clear_forgets_the_stop_and_its_hold() -> None:
    detector = StopDetector(SIGMA, 3.0, release_sigmas=6.0)
    _flags(detector, [0.0] * 50)
    detector.clear()
    assert not detector.both_stopped
    speeds = [0.0] * 5 + [5.5 * SIGMA / 26**0.5] * 40
    assert _flags(detector, speeds, t0=5.0) == _flags(StopDetector(SIGMA, 3.0), speeds)


def test_a_release_inside_the_stop_test_is_refused() -> None:
    with pytest.raises(ConfigError, match="release_sigmas must be >= sigmas"):
        StopDetector(SIGMA, 3.0, release_sigmas=2.0)


@pytest.mark.parametrize("corrupt", [1e20, 1e308, -1e300])
def test_a_huge_reading_leaving_the_window_takes_no_other_reading_with_it(corrupt: float) -> None:
    """A running sum loses the other readings' digits to a huge one (1e20 + 5 − 1e20 = 0):
    before, a wheel rolling at 0.2 m/s looked stopped for the rest of the run once a corrupt
    1e20 m/s reading had left the window."""
    detector = StopDetector(speed_std=0.01, sigmas=3.0, window=0.5, release_sigmas=6.0)
    for k in range(200):
        t = 0.02 * k
        detector.add(t, 0.2, corrupt if 50 <= k < 53 else 0.2)
        if t > 1.6:  # the corrupt readings left the window at 1.56 s
            assert not detector.stopped(1), t
    # and it still stops: the sum over the window is right again
    for k in range(200, 260):
        detector.add(0.02 * k, 0.2, 0.0)
    assert detector.stopped(1)
