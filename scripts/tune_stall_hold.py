"""Choose traction-qp's stall-observer hold time on training steps that are not presets.

    python scripts/tune_stall_hold.py     # writes docs/results/stall-hold-tuning.md
    python scripts/tune_stall_hold.py --holds 0.25,0.5 --seeds 2 -o /tmp/t.md

The stall observer (``traction.control.stall``) takes over once all of a side's wheels have
stood still for ``stall_hold_time``. Its first default, 0.5 s, was set before any
measurement, and on the ``step`` preset (the evaluation scenario) shorter holds slipped less
(``docs/results/closed-loop-stall.md``). This script chooses it where that choice belongs: on
training scenarios that are not presets. Three vertical steps, each with its own height,
friction and target speed, none the preset's (30 mm, μ 0.8, 0.04 m/s), and the three training
terrains of ``scripts/tune_rover_start.py`` (a rough track, bumps, a 12° ramp), on which the
observer should stay idle. traction-qp + ``ekf``, ``--seeds`` trial seeds per terrain and hold;
and on the steps also traction-qp + ``truth`` (the true angles), as a guard: the observer must
not spoil an estimate that already sees the face.

Printed per hold: success and mean |slip| per terrain (mean over seeds), the mean over the
step terrains, and the worst step trial's slip. The rule, applied by the script: among the
holds that climb every step trial (``ekf`` and ``truth``) and never engage the observer on a
smooth terrain (where there is no face: a side standing still there is a false alarm, such as
a start from rest taken for a stall), take the one with the lowest mean ``ekf`` step slip; then the
longest hold whose mean step slip is within one standard deviation (over that best hold's
step trials) of it. A longer hold is the safer one: it is less likely to take a momentary
stop for a stall.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import statistics
from pathlib import Path

import numpy as np
from tune_rover_start import TRAINING  # this folder is on the path when run as a script

from traction.bench import command_line, markdown_header, publish
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import scenario_from_dict

GOAL = {"distance": 0.9, "timeout": 40.0, "stuck_time": 6.0}
STEPS = {
    "train-step-15": {"height": 0.015, "friction": 0.5, "target_speed": 0.06},
    "train-step-20": {"height": 0.020, "friction": 0.6, "target_speed": 0.05},
    "train-step-25": {"height": 0.025, "friction": 1.0, "target_speed": 0.03},
}
#: The training terrains of scripts/tune_rover_start.py, where no stall is expected.
SMOOTH = TRAINING
TERRAINS = (*STEPS, *SMOOTH)


def _scenario(name: str) -> object:
    if name in STEPS:
        s = STEPS[name]
        return scenario_from_dict(
            {
                "name": name,
                "rover": "fsrl-microrover",
                "target_speed": s["target_speed"],
                "start_x": -0.25,
                "terrain": {"kind": "step", "height": s["height"], "start": 0.3},
                "friction": {"default": s["friction"]},
                "goal": GOAL,
            }
        )
    return scenario_from_dict(
        {
            "name": name,
            "rover": "fsrl-microrover",
            "target_speed": 0.05,
            "friction": {"default": 0.5},
            "terrain": SMOOTH[name],
            "goal": GOAL,
        }
    )


Result = tuple[str, str, float | None, int, bool, float, int]


def run_one(job: tuple[str, str, float | None, int]) -> Result:
    """(estimator, terrain, hold [s] or None for the observer off, seed, success, mean slip,
    steps on which the observer replaced an estimate) of one closed-loop trial."""
    estimator, terrain, hold, seed = job
    params = {"stall_observer": False} if hold is None else {"stall_hold_time": hold}
    spec = TrialSpec(
        _scenario(terrain),  # type: ignore[arg-type]
        estimator,
        "traction-qp",
        seed,
        controller_params=params,
    )
    result = run_trial(spec)
    s, series = result.summary, result.series
    if series is None:  # pragma: no cover - run_trial records by default
        raise RuntimeError("the trial kept no series")
    model = series.array("model_angles")
    engaged = int(np.count_nonzero((model != series.array("estimated_angles")).any(axis=1)))
    return estimator, terrain, hold, seed, s.outcome == "success", s.mean_slip_all, engaged


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--holds",
        default="off,0.05,0.1,0.15,0.25,0.5,1",
        help="candidate hold times [s]; 'off': the observer off, for reference",
    )
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--workers", "-j", type=int, default=2)
    ap.add_argument("--output", "-o", type=Path, default=Path("docs/results/stall-hold-tuning.md"))
    args = ap.parse_args()
    if args.seeds < 2:
        ap.error("--seeds must be at least 2 (the rule compares spreads)")
    holds = [None if v.strip() == "off" else float(v) for v in args.holds.split(",")]
    jobs = [("ekf", t, h, s) for h in holds for t in TERRAINS for s in range(args.seeds)]
    jobs += [("truth", t, h, s) for h in holds for t in STEPS for s in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    lines = [
        *markdown_header("traction-qp's stall-observer hold time (training steps)", command_line()),
        "traction-qp + `ekf` in closed loop on three training steps and three smooth training "
        f"terrains, none of them presets (see the script's docstring), {args.seeds} seeds "
        "each; the last column, traction-qp + `truth` on the three steps. A cell: successes, "
        "then the mean |slip| (mean over seeds).",
        "",
        "| hold [s] | "
        + " | ".join(TERRAINS)
        + " | steps: mean slip (std over trials) | steps: worst trial | truth on the steps "
        "| smooth terrains: trials on which the observer engaged |",
        "|---|" + "---|" * (len(TERRAINS) + 4),
    ]
    for h in holds:
        mine = [r for r in results if r[2] == h and r[0] == "ekf"]
        cells = []
        for t in TERRAINS:
            runs = [r for r in mine if r[1] == t]
            cells.append(
                f"{sum(r[4] for r in runs)}/{len(runs)}, {statistics.fmean(r[5] for r in runs):.4f}"
            )
        steps = [r[5] for r in mine if r[1] in STEPS]
        truth = [r for r in results if r[2] == h and r[0] == "truth"]
        lines.append(
            f"| {'off' if h is None else f'{h:g}'} | "
            + " | ".join(cells)
            + f" | {statistics.fmean(steps):.4f} ({statistics.stdev(steps):.4f}) "
            f"| {max(steps):.4f} | {sum(r[4] for r in truth)}/{len(truth)}, "
            f"{statistics.fmean(r[5] for r in truth):.4f} | "
            f"{sum(r[6] > 0 for r in mine if r[1] in SMOOTH)}/"
            f"{sum(1 for r in mine if r[1] in SMOOTH)} |"
        )
    lines.append("")
    chosen = choose(results)
    lines.append(
        "Chosen by the rule (see the docstring): "
        + ("none (no hold climbed every step trial)" if chosen is None else f"{chosen:g} s")
        + "."
    )
    lines.append("")
    publish(lines, args.output)


def choose(results: list[Result]) -> float | None:
    """The docstring's rule over the holds run (the observer off is never chosen)."""
    holds = sorted({r[2] for r in results if r[2] is not None})
    steps = {h: [r for r in results if r[2] == h and r[1] in STEPS] for h in holds}
    idle = {h for h in holds if not any(r[6] for r in results if r[2] == h and r[1] in SMOOTH)}
    climbing = [h for h in holds if h in idle and all(r[4] for r in steps[h])]
    if not climbing:
        return None
    ekf = {h: [r[5] for r in steps[h] if r[0] == "ekf"] for h in climbing}
    mean = {h: statistics.fmean(ekf[h]) for h in climbing}
    best = min(climbing, key=lambda h: mean[h])
    margin = statistics.stdev(ekf[best])
    return max(h for h in climbing if mean[h] <= mean[best] + margin)


if __name__ == "__main__":
    main()
