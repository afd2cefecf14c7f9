"""The closed form applied sample by sample (paper §2), holding the last value when degenerate."""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from ..errors import ConfigError
from .base import PairEstimator, check_time_stamp
from .kinematics import (
    KinematicStatus,
    KinematicTolerances,
    closed_form_jacobian,
    solve_pair,
)
from .types import EstimateStatus, PairEstimate, PairMeasurement, SensorNoise, usable_readings

__all__ = ["KinematicEstimator", "LineFit"]

_STATUS = {
    KinematicStatus.SOLVED: EstimateStatus.OK,
    KinematicStatus.STATIONARY: EstimateStatus.STATIONARY,
    KinematicStatus.PIVOT: EstimateStatus.PIVOT,
    KinematicStatus.EQUAL_ANGLES: EstimateStatus.EQUAL_ANGLES,
    KinematicStatus.INCONSISTENT: EstimateStatus.INCONSISTENT,
}


class LineFit:
    """Causal least-squares line through the pitch samples of the last ``window`` seconds.

    Gives the pitch and its rate at the newest sample, and their noise standard deviations for a
    white pitch noise of ``pitch_std``.

    Args:
        window: Length of the fit window in [s].
        pitch_std: Pitch noise standard deviation in [rad].
    """

    def __init__(self, window: float, pitch_std: float) -> None:
        self.window = window
        self.pitch_std = pitch_std
        self._samples: deque[tuple[float, float]] = deque()

    def clear(self) -> None:
        """Drop every sample."""
        self._samples.clear()

    def add(self, t: float, pitch: float) -> None:
        """Add a sample at time ``t`` [s]; samples older than the window are dropped."""
        self._samples.append((t, pitch))
        self.expire(t)

    def expire(self, t: float) -> None:
        """Drop the samples older than the window before time ``t`` [s]."""
        while self._samples and self._samples[0][0] < t - self.window - 1e-12:
            self._samples.popleft()

    def __len__(self) -> int:
        return len(self._samples)

    def span(self) -> float:
        """Time between the oldest and the newest sample in [s] (0 below two samples)."""
        if len(self._samples) < 2:
            return 0.0
        return self._samples[-1][0] - self._samples[0][0]

    def fit(self) -> tuple[float, float, float, float] | None:
        """``(pitch, rate, pitch_std, rate_std)`` at the newest sample, or None below 3 samples."""
        n = len(self._samples)
        if n < 3:
            return None
        last = self._samples[-1][0]
        line = _line([t - last for t, _ in self._samples], [y for _, y in self._samples])
        if line is None:
            return None
        value, slope, tm, sxx = line
        rate_std = self.pitch_std / math.sqrt(sxx)
        value_std = self.pitch_std * math.sqrt(1.0 / n + tm * tm / sxx)
        return value, slope, value_std, rate_std

    def predict(self, t: float) -> tuple[float, float] | None:
        """The line's value at time ``t`` [s] and the spread of a new sample about it, or None
        below 3 samples.

        The spread combines the line's own uncertainty at ``t`` with the larger of the noise
        ``pitch_std`` and the RMS residual of the samples about the line (so a curving signal,
        which a line fits less well, gets a wider spread).
        """
        if len(self._samples) < 3:
            return None
        return self._predict(list(self._samples), t)

    def remove_outlier(self, sigmas: float) -> bool:
        """Remove the sample farthest off the line through the others, if it is more than
        ``sigmas`` of :meth:`predict`'s spreads off; return whether one was removed (never
        below 4 samples)."""
        n = len(self._samples)
        if n < 4:
            return False
        samples = list(self._samples)
        worst, worst_z = -1, sigmas
        for i, (ti, yi) in enumerate(samples):
            line = self._predict(samples[:i] + samples[i + 1 :], ti)
            if line is not None:
                z = abs(yi - line[0]) / line[1]
                if z > worst_z:
                    worst, worst_z = i, z
        if worst < 0:
            return False
        del self._samples[worst]
        return True

    def _predict(self, samples: list[tuple[float, float]], t: float) -> tuple[float, float] | None:
        ts = [ti - t for ti, _ in samples]
        y = [yi for _, yi in samples]
        line = _line(ts, y)
        if line is None:
            return None
        value, slope, tm, sxx = line
        n = len(ts)
        residual = [yi - (value + slope * ti) for ti, yi in zip(ts, y, strict=True)]
        spread2 = float(np.dot(residual, residual))  # the same BLAS sum as on arrays
        scatter2 = max(self.pitch_std**2, spread2 / max(n - 2, 1))
        return value, math.sqrt(scatter2 * (1.0 + 1.0 / n + tm * tm / sxx))


def _sum(values: list[float]) -> float:
    """``sum(values)`` added in numpy's order (its pairwise summation: one running sum below 8
    values, else 8 interleaved partial sums, then the rest one by one), so that the scalar
    line fit below gives the numbers numpy's ``mean`` and ``sum`` give, at a tenth of the cost
    on a window of a few tens of samples."""
    n = len(values)
    if n < 8:
        total = 0.0
        for v in values:
            total += v
        return total
    if n > 128:  # numpy splits longer arrays in halves
        half = (n // 2) - (n // 2) % 8
        return _sum(values[:half]) + _sum(values[half:])
    r = values[:8]
    i = 8
    while i + 8 <= n:
        for j in range(8):
            r[j] += values[i + j]
        i += 8
    total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for v in values[i:]:
        total += v
    return total


def _line(ts: list[float], y: list[float]) -> tuple[float, float, float, float] | None:
    """Least-squares line through ``(ts, y)``: ``(value at ts = 0, slope, mean of ts,
    Σ (ts − mean)²)``, or None when the times do not spread."""
    n = len(ts)
    tm = _sum(ts) / n
    d = [t - tm for t in ts]
    sxx = _sum([v * v for v in d])
    if sxx <= 0.0:
        return None
    ym = _sum(y) / n
    slope = _sum([a * (b - ym) for a, b in zip(d, y, strict=True)]) / sxx
    return ym - slope * tm, slope, tm, sxx


class KinematicEstimator(PairEstimator):
    """Signed closed-form solution at every sample; holds the last value in degenerate cases.

    With a gyro (the measurement carries a pitch rate) the closed form runs on the raw sample.
    Otherwise pitch and pitch rate come from a causal least-squares line fit over
    ``rate_window`` seconds of pitch samples.
    Standard deviations come from linearising the closed form about the sample.

    Args:
        wheelbase: Wheel-centre distance l in [m].
        noise: Sensor noise.
        rate_window: Pitch line-fit window in [s].
        tolerances: Degenerate-case thresholds; by default a wheel is stopped below 3 σ_v.
    """

    name = "kinematic"

    def __init__(
        self,
        wheelbase: float,
        noise: SensorNoise,
        *,
        rate_window: float = 0.25,
        tolerances: KinematicTolerances | None = None,
    ) -> None:
        if not (math.isfinite(rate_window) and rate_window > 0):
            raise ConfigError(f"rate_window must be > 0 s, got {rate_window!r}")
        self.rate_window = rate_window
        self.tolerances = tolerances or KinematicTolerances(
            speed=3.0 * noise.speed_std, rate_ratio=1e-3, speed_ratio=1e-3, sine=0.05
        )
        self._fit = LineFit(rate_window, noise.pitch_std)
        super().__init__(wheelbase, noise)

    def reset(self) -> None:
        self._fit.clear()
        self._last: PairEstimate | None = None
        self._t_last = math.nan

    def _held(self, status: EstimateStatus, pitch: float) -> PairEstimate:
        if self._last is None:
            # Nothing solved yet: the only prior is flat ground under the body.
            std = math.radians(30.0)
            return PairEstimate(pitch, pitch, std, std, status)
        last = self._last
        return PairEstimate(
            last.gamma_rear, last.gamma_front, last.gamma_rear_std, last.gamma_front_std, status
        )

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        m = usable_readings(measurement)
        check_time_stamp(self._t_last, m.t)
        self._t_last = m.t
        if not math.isnan(m.pitch):
            self._fit.add(m.t, m.pitch)
        fit = self._fit.fit()
        fallback_pitch = 0.0 if self._last is None else self._last.gamma_rear
        if not m.complete or fit is None:
            status = EstimateStatus.DROPOUT if not m.complete else EstimateStatus.WARM_UP
            return self._held(status, m.pitch if not math.isnan(m.pitch) else fallback_pitch)
        pitch, rate, pitch_std, rate_std = fit
        if m.has_pitch_rate:
            # With a gyro the closed form runs on the raw sample, as in the paper.
            pitch, pitch_std = m.pitch, self.noise.pitch_std
            rate, rate_std = m.pitch_rate, self.noise.pitch_rate_std or rate_std
        g_rear, g_front, kstatus = solve_pair(
            pitch, rate, m.v_rear, m.v_front, self.wheelbase, self.tolerances
        )
        if kstatus != KinematicStatus.SOLVED:
            held = self._held(_STATUS[kstatus], pitch)
            if kstatus == KinematicStatus.PIVOT:
                # One angle is known; the other is held.
                g_r = g_rear if math.isfinite(g_rear) else held.gamma_rear
                g_f = g_front if math.isfinite(g_front) else held.gamma_front
                held = PairEstimate(
                    g_r, g_f, held.gamma_rear_std, held.gamma_front_std, EstimateStatus.PIVOT
                )
            return held
        jac = closed_form_jacobian(pitch, rate, m.v_rear, m.v_front, self.wheelbase)
        var_in = np.array(
            [pitch_std**2, rate_std**2, self.noise.speed_std**2, self.noise.speed_std**2]
        )
        var = (jac**2) @ var_in
        cap = math.radians(90.0)
        std_r = min(cap, math.sqrt(float(var[0]))) if np.isfinite(var[0]) else cap
        std_f = min(cap, math.sqrt(float(var[1]))) if np.isfinite(var[1]) else cap
        est = PairEstimate(g_rear, g_front, std_r, std_f)
        self._last = est
        return est
