"""Are the estimators' standard deviations honest? Normalised errors against the truth.

    python scripts/std_calibration.py       # writes docs/results/estimation-std-calibration.md
    python scripts/std_calibration.py --seeds 2 --trial-seeds 1 -o /tmp/c.md

Every estimate carries a standard deviation σ per angle. Where σ is honest, the normalised
error z = (estimate − truth) / σ has an RMS of about 1 and about 95 % of its samples lie within
±2σ (95.4 % for a Gaussian error). An RMS well below 1 means σ is too large (conservative),
well above 1 too small (overconfident).

Two parts, each pooled over the samples after the start-up and over seeds:

* **Pair estimators** on the estimation benchmark (``paper-planar``, its three noise variants,
  R = 150 % of the true noise as in ``traction bench estimation``), seeds 0 … ``--seeds`` − 1,
  after its 5 s transient; the offline smoothers too.
* **Rover estimators in closed loop**: each scenario preset run with ``traction-qp`` and the
  rover estimator, trial seeds 0 … ``--trial-seeds`` − 1, scored on the wheels in contact
  after the first 2 s, against the true contact angles of the simulation (its contact points'
  geometry, as in the trials' error figures).

The "per seed" column gives the spread over seeds of the per-seed RMS of z (mean ± std).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import statistics
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from traction.bench import command_line, markdown_header, publish
from traction.bench.estimation import MAP_SMOOTHER, SMOOTHER, SMOOTHERS, load_planar_scenario
from traction.estimation import PAIR_ESTIMATORS, rts_smooth
from traction.rover import FRONT, MIDDLE, REAR
from traction.sim.planar import measure
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario, preset_names

#: Row label -> (registry name, settings, smoothed?, R as a multiple of the true noise; None:
#: the benchmark's). The diagnostic rows (not defaults) give ``ekf`` R at the true noise
#: (what ``traction estimate`` assumes when it estimates the noise from the log), count its
#: chord rule per distance (``chord_length``, see ``ContactEKF``), or keep the rule white with
#: twice its σ (4° against 2°, 0.0698 rad), to tell a repeated model error from a σ that is
#: merely too small.
PAIR_ROWS: dict[str, tuple[str, dict[str, object], bool, float | None]] = {
    "ekf-paper": ("ekf-paper", {}, False, None),
    "ekf": ("ekf", {}, False, None),
    "ekf-map": ("ekf-map", {}, False, None),
    SMOOTHER: (SMOOTHERS[SMOOTHER], {}, True, None),
    MAP_SMOOTHER: (SMOOTHERS[MAP_SMOOTHER], {}, True, None),
    "ekf, R at the true noise (diagnostic)": ("ekf", {}, False, 1.0),
    "ekf, chord_length 0.1 (diagnostic)": ("ekf", {"chord_length": 0.1}, False, None),
    "ekf, chord_length 0.1, + RTS smoother (diagnostic)": (
        "ekf",
        {"chord_length": 0.1},
        True,
        None,
    ),
    "ekf, white rule of 4°, + RTS smoother (diagnostic)": (
        "ekf",
        {"chord_std": 0.0698},
        True,
        None,
    ),
}
VARIANT_TITLES = {
    "paper": "paper noise (σv = 10 % of the front-speed range)",
    "hard": "harder (σv = 0.02 m/s)",
    "gyro": "paper noise plus a gyro (σα̇ = 0.01 rad/s)",
}
ROVER_ROWS = ("ekf", "ekf-map")
CONTROLLER = "traction-qp"
START = 2.0  # [s] left out of the closed-loop scores (the filters' start-up)


@dataclass(frozen=True)
class Scores:
    """Normalised errors of one row and seed: ``z`` per wheel group, errors in [rad], σ [rad]."""

    z: tuple[np.ndarray, ...]
    err: tuple[np.ndarray, ...]
    std: tuple[np.ndarray, ...]


def run_pair(job: tuple[str, str, int]) -> tuple[str, str, int, Scores]:
    """One pair estimator (or smoother) on one benchmark log: (rear, front) scores."""
    variant, label, seed = job
    name, params, smooth, r_factor = PAIR_ROWS[label]
    sc = load_planar_scenario()
    truth = sc.truth()
    true = sc.true_noise(truth, variant)
    assumed = true.scaled(sc.noise.r_factor if r_factor is None else r_factor)
    log = measure(truth, true, np.random.default_rng(seed))
    est = PAIR_ESTIMATORS.make(name, sc.vehicle.wheelbase, assumed, **params)
    result = rts_smooth(est, log) if smooth else est.run(log)
    keep = result.t >= result.t[0] + sc.sampling.transient
    errs = (
        (result.gamma_rear - truth.gamma_rear)[keep],
        (result.gamma_front - truth.gamma_front)[keep],
    )
    stds = (result.gamma_rear_std[keep], result.gamma_front_std[keep])
    return variant, label, seed, _scores(errs, stds)


def run_rover(job: tuple[str, str, int]) -> tuple[str, str, int, Scores]:
    """One closed-loop trial: (rear, middle, front) scores, both sides pooled."""
    scenario, name, seed = job
    series = run_trial(TrialSpec(load_scenario(scenario), name, CONTROLLER, seed)).series
    if series is None:  # pragma: no cover - run_trial records by default
        raise RuntimeError("the trial kept no series")
    t = series.array("t")
    keep = (t >= t[0] + START)[:, None] & series.array("in_contact")
    err = series.array("estimated_angles") - series.array("true_angles")
    std = series.array("estimated_std")
    groups = [[w for w in range(6) if w % 3 == k] for k in (REAR, MIDDLE, FRONT)]
    errs = tuple(np.concatenate([err[keep[:, w], w] for w in g]) for g in groups)
    stds = tuple(np.concatenate([std[keep[:, w], w] for w in g]) for g in groups)
    return scenario, name, seed, _scores(errs, stds)


def _scores(errs: tuple[np.ndarray, ...], stds: tuple[np.ndarray, ...]) -> Scores:
    return Scores(tuple(e / s for e, s in zip(errs, stds, strict=True)), errs, stds)


def _cells(runs: list[Scores], group: int) -> list[str]:
    """RMS z, share within ±2σ, per-seed RMS z, median σ [deg], RMS error [deg]."""
    z = np.concatenate([r.z[group] for r in runs])
    err = np.concatenate([r.err[group] for r in runs])
    std = np.concatenate([r.std[group] for r in runs])
    per_seed = [float(np.sqrt(np.mean(r.z[group] ** 2))) for r in runs]
    spread = f" ± {statistics.stdev(per_seed):.2f}" if len(per_seed) > 1 else " (one seed)"
    return [
        f"{math.sqrt(float(np.mean(z**2))):.2f}",
        f"{100.0 * float(np.mean(np.abs(z) < 2.0)):.1f} %",
        f"{statistics.fmean(per_seed):.2f}{spread}",
        f"{math.degrees(float(np.median(std))):.2f}",
        f"{math.degrees(math.sqrt(float(np.mean(err**2)))):.2f}",
    ]


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seeds", type=int, default=10, help="benchmark noise seeds")
    ap.add_argument("--trial-seeds", type=int, default=3, help="closed-loop trial seeds")
    ap.add_argument("--workers", "-j", type=int, default=2)
    ap.add_argument(
        "--output", "-o", type=Path, default=Path("docs/results/estimation-std-calibration.md")
    )
    args = ap.parse_args()
    if args.seeds < 2 or args.trial_seeds < 1:
        ap.error("--seeds must be at least 2 and --trial-seeds at least 1")
    if args.workers < 1:
        ap.error("--workers must be at least 1")
    pair_jobs = [(v, n, s) for v in VARIANT_TITLES for n in PAIR_ROWS for s in range(args.seeds)]
    scenarios = preset_names()
    trial_seeds = range(args.trial_seeds)
    rover_jobs = [(sc, n, s) for sc in scenarios for n in ROVER_ROWS for s in trial_seeds]
    with mp.Pool(args.workers) as pool:
        pair = pool.map(run_pair, pair_jobs)
        rover = pool.map(run_rover, rover_jobs)
    by: dict[tuple[str, str], list[Scores]] = {}
    for key_a, key_b, _seed, scores in [*pair, *rover]:
        by.setdefault((key_a, key_b), []).append(scores)

    head = "| RMS z | within ±2σ | RMS z per seed | median σ [deg] | RMS error [deg] |"
    lines = markdown_header("Are the reported standard deviations honest?", command_line())
    lines += [
        "z = (estimate − truth) / σ, pooled over samples and seeds. Honest σ: RMS z ≈ 1 and "
        "about 95 % of samples within ±2σ; below 1 the σ is conservative, above 1 "
        "overconfident. See the script's docstring for the set-up.",
        "",
        f"## Pair estimators on the benchmark ({args.seeds} seeds, after the 5 s transient)",
    ]
    for variant, title in VARIANT_TITLES.items():
        lines += [
            "",
            f"### {title.capitalize()}",
            "",
            "| estimator | wheel " + head,
            "|---|---|---|---|---|---|---|",
        ]
        for name in PAIR_ROWS:
            for group, wheel in enumerate(("rear", "front")):
                cells = _cells(by[(variant, name)], group)
                lines.append(f"| {name} | {wheel} | " + " | ".join(cells) + " |")
    lines += [
        "",
        f"## Rover estimators in closed loop ({CONTROLLER}, trial seeds 0–{args.trial_seeds - 1}, "
        f"both sides pooled, wheels in contact after {START:g} s)",
        "",
        "| scenario | estimator | wheel " + head,
        "|---|---|---|---|---|---|---|---|",
    ]
    for scenario in scenarios:
        for name in ROVER_ROWS:
            for group, wheel in enumerate(("rear", "middle", "front")):
                cells = _cells(by[(scenario, name)], group)
                lines.append(f"| {scenario} | {name} | {wheel} | " + " | ".join(cells) + " |")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
