"""Why does traction-qp slip more with ``ekf`` than with ``flat`` on ``rough``?

    python scripts/rough_slip_anatomy.py       # writes docs/results/closed-loop-rough.md
    python scripts/rough_slip_anatomy.py --seeds 2 -o /tmp/r.md

Two measurements on the ``rough`` preset with ``traction-qp``, trial seeds 0 … ``--seeds`` − 1:

* **What kind of angle error costs slip.** Besides ``truth``, ``flat`` and ``ekf``, the
  controller is given the *true* angles degraded in one known way at a time (a diagnostic
  estimator, :class:`Degraded`, not a plugin anyone should use): white noise, correlated
  noise (a first-order autoregression with a given correlation time), or a first-order
  low-pass (a lag). Its noise is seeded by the trial seed. ``ekf`` and ``flat`` are also
  low-passed. The angle RMS is the trials' own figure (mean over the six wheels and the seeds);
  the speed range is the body's forward speed over all seeds after the first 2 s (the
  preset's target is 0.05 m/s); the slip bursts are the wheel-steps slipping by more than 0.2
  in the last 0.1 m before the goal.
* **Where along the track the slip comes from.** The mean |slip| over wheels and steps is
  split by the body's travel into 0.1 m bins counted back from the goal. Each bin's share is
  what its steps add to the trial's mean. The last 0.1 m before the goal is shown on its own.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from traction.bench import command_line, markdown_header, publish
from traction.checks import is_finite_number
from traction.errors import ConfigError
from traction.estimation import (
    ESTIMATORS,
    Estimator,
    RoverEstimate,
    RoverMeasurement,
    RoverNoise,
)
from traction.estimation.types import EstimateStatus
from traction.rover import RockerBogie
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario

SCENARIO = "rough"
CONTROLLER = "traction-qp"
BIN = 0.1  # [m] position bins of the slip split
SETTLE = 2.0  # [s] left out of the speed range (the start from rest)


class Degraded(Estimator):
    """Another estimator's angles (by default the truth's), degraded in a known way.

    Args:
        rover: The geometry.
        noise: Sensor noise (passed to the inner estimator).
        base: The inner estimator's name.
        white: Standard deviation of white noise added to every angle, in [rad].
        correlated: Standard deviation of a first-order autoregressive noise, in [rad].
        correlation_time: Its correlation time, in [s].
        lowpass: Time constant of a first-order low-pass applied before the noise, in [s];
            0 for none.
        seed: Seed of the noise.

    Raises:
        ConfigError: for a negative σ or time constant, or a correlation time ≤ 0.
    """

    name = "degraded"

    def __init__(
        self,
        rover: RockerBogie,
        noise: RoverNoise,
        *,
        base: str = "truth",
        white: float = 0.0,
        correlated: float = 0.0,
        correlation_time: float = 0.5,
        lowpass: float = 0.0,
        seed: int = 0,
    ) -> None:
        for key, value in (("white", white), ("correlated", correlated), ("lowpass", lowpass)):
            if not (is_finite_number(value) and value >= 0):
                raise ConfigError(f"{key} must be a number >= 0, got {value!r}")
        if not (is_finite_number(correlation_time) and correlation_time > 0):
            raise ConfigError(f"correlation_time must be > 0 s, got {correlation_time!r}")
        self.inner = ESTIMATORS.make(base, rover, noise)
        self.white, self.correlated = white, correlated
        self.correlation_time, self.lowpass, self.seed = correlation_time, lowpass, seed
        super().__init__(rover, noise)

    def reset(self) -> None:
        self.inner.reset()
        self._rng = np.random.default_rng(self.seed)
        self._ar = np.zeros(6)
        self._lp: np.ndarray | None = None
        self._t = math.nan

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        angles = np.asarray(self.inner.step(measurement).contact_angles, dtype=float)
        dt = 0.0 if math.isnan(self._t) else measurement.t - self._t
        self._t = measurement.t
        if self.lowpass > 0:
            if self._lp is None:
                self._lp = angles.copy()
            self._lp = self._lp + (1.0 - math.exp(-dt / self.lowpass)) * (angles - self._lp)
            angles = self._lp.copy()
        if self.correlated > 0 and dt > 0:
            phi = math.exp(-dt / self.correlation_time)
            step = math.sqrt(1.0 - phi * phi) * self.correlated
            self._ar = phi * self._ar + step * self._rng.standard_normal(6)
        angles = angles + self._ar + self.white * self._rng.standard_normal(6)
        return RoverEstimate(
            np.clip(angles, -math.pi, math.pi), np.full(6, 0.01), (EstimateStatus.OK,) * 6
        )


D = math.radians
#: Row label -> (estimator, parameters); "degraded" rows get the trial seed as their seed.
ROWS: dict[str, tuple[str, dict[str, object]]] = {
    "truth": ("truth", {}),
    "flat": ("flat", {}),
    "ekf": ("ekf", {}),
    "truth + white noise 3°": ("degraded", {"white": D(3)}),
    "truth + white noise 6°": ("degraded", {"white": D(6)}),
    "truth + correlated noise 6°, 0.1 s": (
        "degraded",
        {"correlated": D(6), "correlation_time": 0.1},
    ),
    "truth + correlated noise 6°, 0.5 s": (
        "degraded",
        {"correlated": D(6), "correlation_time": 0.5},
    ),
    "truth low-passed, 0.3 s": ("degraded", {"lowpass": 0.3}),
    "truth low-passed, 1 s": ("degraded", {"lowpass": 1.0}),
    "flat low-passed, 0.3 s": ("degraded", {"base": "flat", "lowpass": 0.3}),
    "ekf low-passed, 0.1 s": ("degraded", {"base": "ekf", "lowpass": 0.1}),
    "ekf low-passed, 0.3 s": ("degraded", {"base": "ekf", "lowpass": 0.3}),
}
SPLIT_ROWS = ("truth", "flat", "ekf")


def run_one(job: tuple[str, int]) -> tuple[str, int, dict[str, Any]]:
    """One trial: its summary figures and the slip split by position."""
    label, seed = job
    name, params = ROWS[label]
    params = {**params, "seed": seed} if name == "degraded" else dict(params)
    result = run_trial(TrialSpec(load_scenario(SCENARIO), name, CONTROLLER, seed, params))
    s, series = result.summary, result.series
    if series is None:  # pragma: no cover - run_trial records by default
        raise RuntimeError("the trial kept no series")
    x = series.array("x")
    t = series.array("t")
    speed = series.array("speed")[t >= t[0] + SETTLE]
    # As the trial's mean slip: |slip| over the wheel-steps in contact where it is defined.
    slip = np.abs(series.array("slip"))
    counted = series.array("in_contact") & np.isfinite(slip)
    slip = np.where(counted, slip, 0.0)
    n = int(np.count_nonzero(counted))
    # Bins counted back from where the trial ended (the goal, for a success): bin 0 holds
    # the last BIN metres of travel.
    bins = np.floor((x[-1] - x) / BIN).astype(int).clip(min=0)
    split = {int(b): float(slip[bins == b].sum() / n) for b in np.unique(bins)}
    return (
        label,
        seed,
        {
            "slip": s.mean_slip_all,
            "angle": math.degrees(statistics.fmean(s.angle_rms)),
            "success": s.outcome == "success",
            "time": s.time,
            "split": split,
            "speed": (float(speed.min()), float(speed.max())),
            "bursts": int(np.count_nonzero(slip[bins == 0] > 0.2)),
        },
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--workers", "-j", type=int, default=2)
    ap.add_argument("--output", "-o", type=Path, default=Path("docs/results/closed-loop-rough.md"))
    args = ap.parse_args()
    if args.seeds < 2:
        ap.error("--seeds must be at least 2 (the tables give a spread over seeds)")
    if args.workers < 1:
        ap.error("--workers must be at least 1")
    # Registered before the pool forks, so that its workers know the name too.
    ESTIMATORS.register(Degraded.name, Degraded)
    jobs = [(label, seed) for label in ROWS for seed in range(args.seeds)]
    with mp.get_context("fork").Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    by: dict[str, list[dict[str, Any]]] = {}
    for label, _seed, figures in results:
        by.setdefault(label, []).append(figures)

    lines = markdown_header("Where traction-qp's slip on `rough` comes from", command_line())
    lines += [
        f"`{SCENARIO}` preset, `{CONTROLLER}`, trial seeds 0–{args.seeds - 1}; see the script's "
        "docstring. Mean slip: mean |slip ratio| over wheels and steps in contact (mean ± std "
        "over seeds); angle RMS: the trials' own figure, mean over wheels and seeds.",
        "",
        "## What kind of angle error costs slip",
        "",
        "| angles given to the controller | mean slip | angle RMS [deg] | success | time [s] "
        "| speed min–max [m/s] | wheel-steps slipping > 0.2 in the last 0.1 m |",
        "|---|---|---|---|---|---|---|",
    ]
    for label in ROWS:
        runs = by[label]
        slips = [r["slip"] for r in runs]
        lines.append(
            f"| {label} | {statistics.fmean(slips):.4f} ± {statistics.stdev(slips):.4f} | "
            f"{statistics.fmean(r['angle'] for r in runs):.2f} | "
            f"{sum(r['success'] for r in runs)}/{len(runs)} | "
            f"{statistics.fmean(r['time'] for r in runs):.1f} | "
            f"{min(r['speed'][0] for r in runs):.3f}–{max(r['speed'][1] for r in runs):.3f} | "
            f"{statistics.fmean(r['bursts'] for r in runs):.0f} |"
        )
    lines += [
        "",
        f"## Where along the track ({BIN:g} m bins of the body's travel, counted back from the "
        "goal)",
        "",
        "Each cell: what the bin's steps add to the trial's mean slip (×10⁻⁴), mean over seeds; "
        f"a column is named by its bin's distance before the goal [m]. The last column, 0–{BIN:g} "
        "m, ends where the trial met the goal.",
        "",
    ]
    deepest = max(b for label in SPLIT_ROWS for r in by[label] for b in r["split"])
    order = list(range(deepest, 0, -1))
    head = " | ".join(f"{b * BIN:.1f}–{(b + 1) * BIN:.1f}" for b in order)
    lines += [
        f"| angles | mean slip | without the last {BIN:g} m | {head} | 0–{BIN:g} |",
        "|---|---|---|" + "---|" * len(order) + "---|",
    ]
    for label in SPLIT_ROWS:
        runs = by[label]
        cells = [statistics.fmean(r["split"].get(b, 0.0) for r in runs) for b in order]
        last = statistics.fmean(r["split"].get(0, 0.0) for r in runs)
        total = statistics.fmean(r["slip"] for r in runs)
        lines.append(
            f"| {label} | {total:.4f} | {total - last:.4f} | "
            + " | ".join(f"{c * 1e4:.0f}" for c in cells)
            + f" | {last * 1e4:.0f} |"
        )
    publish(lines, args.output)


if __name__ == "__main__":
    main()
