"""Angle error and slip by phase of a climb: why a lower angle RMS need not mean less slip.

    python scripts/closed_loop_phases.py            # writes docs/results/closed-loop-phases.md
    python scripts/closed_loop_phases.py --seeds 2 -o /tmp/p.md

Runs traction-qp with the given rover estimators on one preset (default ``incline-20``, the
paper's experiment) and splits each trial by the body's position ``x`` (its centre of mass, as
recorded in the trial series; on ``incline-20`` it starts at 0.14 m) into phases:

* *start*: the first ``--settle`` metres driven, where the estimators converge from their
  initial guess and the rover accelerates from rest;
* *transition*: from there until every wheel stands on the incline (body ``x`` of
  ``--on-incline``; on ``incline-20`` the rear wheels finish crossing the corner at 0.49 m);
* *incline*: the rest, every wheel on the 20° slope, where the friction margin is tightest
  (tan 20° = 0.96 μ) and most of the climb is spent.

For each phase: the mean |slip| over wheels and steps, the RMS contact-angle error per wheel
position (rear, middle, front; both sides pooled), the *jitter* of the estimate (RMS of the
step-to-step change of its error, all wheels: the noise the QP passes on to the torques) and the
torque jitter (RMS step-to-step change of the commanded torques [N·m]). The trial summary's
single angle RMS pools all phases, so the start transient, with errors of 20° and more, weighs
heavily in it. Mean ± std over seeds.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
from pathlib import Path

import numpy as np

from traction.bench import command_line, markdown_header, mean_std, publish
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario

PHASES = ("start", "transition", "incline")

Job = tuple[str, str, int, float, float]
Cells = tuple[float, float, float, float, float, float]


def run_one(job: Job) -> tuple[str, int, dict[str, Cells]]:
    """(estimator, seed, phase -> (mean |slip|, RMS error rear, middle, front [deg], error
    jitter [deg], torque jitter [N·m]))."""
    preset, estimator, seed, settle, on_incline = job
    series = run_trial(TrialSpec(load_scenario(preset), estimator, "traction-qp", seed)).series
    if series is None or not len(series):
        raise RuntimeError(f"{estimator} seed {seed}: the trial recorded no step")
    x = series.array("x")
    slip = np.abs(series.array("slip").astype(float))
    err = np.degrees(series.array("estimated_angles") - series.array("true_angles"))
    torque = series.array("torques").astype(float)
    start = x[0] + settle
    masks = {
        "start": x < start,
        "transition": (x >= start) & (x < on_incline),
        "incline": x >= on_incline,
    }
    out = {}
    for phase, m in masks.items():
        if np.count_nonzero(m) < 2:
            out[phase] = (math.nan,) * 6
            continue
        per_wheel = np.sqrt(np.mean(err[m] ** 2, axis=0))  # lr lm lf rr rm rf
        rms = [float(np.sqrt((per_wheel[w] ** 2 + per_wheel[w + 3] ** 2) / 2)) for w in range(3)]
        jitter = float(np.sqrt(np.mean(np.diff(err[m], axis=0) ** 2)))
        torque_jitter = float(np.sqrt(np.mean(np.diff(torque[m], axis=0) ** 2)))
        # (No slip is defined at the first step: nanmean.)
        out[phase] = (float(np.nanmean(slip[m])), *rms, jitter, torque_jitter)
    return estimator, seed, out


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--preset", default="incline-20")
    ap.add_argument("--estimators", default="flat,ekf,ekf-map,truth")
    ap.add_argument("--seeds", type=int, default=12)
    ap.add_argument("--settle", type=float, default=0.06, help="start phase length [m]")
    ap.add_argument(
        "--on-incline", type=float, default=0.52, help="body x with every wheel on it [m]"
    )
    ap.add_argument("--workers", "-j", type=int, default=2)
    ap.add_argument("--output", "-o", type=Path, default=Path("docs/results/closed-loop-phases.md"))
    args = ap.parse_args()
    if args.seeds < 2:
        ap.error("--seeds must be at least 2 (the table gives a spread)")
    names = [n.strip() for n in args.estimators.split(",") if n.strip()]
    jobs = [
        (args.preset, n, s, args.settle, args.on_incline) for n in names for s in range(args.seeds)
    ]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    command = command_line()
    lines = [
        *markdown_header(f"Slip and angle error by phase of the climb ({args.preset})", command),
        f"traction-qp with each estimator, {args.seeds} seeds; phases by the body's x (centre of "
        f"mass): *start* the first {args.settle} m driven, *transition* until x = "
        f"{args.on_incline} m (every wheel on the incline from there), *incline* the rest. "
        "Mean |slip| over wheels and steps; RMS angle error [deg] per wheel position, both "
        "sides pooled; mean ± std over seeds (see the script's docstring).",
        "",
        "| estimator | phase | mean slip | rear error | middle error | front error "
        "| error jitter | torque jitter [N·m] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name in names:
        rows = [r[2] for r in results if r[0] == name]
        for phase in PHASES:
            cols = list(zip(*(r[phase] for r in rows), strict=True))
            lines.append(
                f"| {name} | {phase} | {mean_std(list(cols[0]), 4)} | "
                + " | ".join(mean_std(list(c), 2) for c in cols[1:5])
                + f" | {mean_std(list(cols[5]), 4)} |"
            )
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
