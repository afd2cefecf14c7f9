"""Choose the rover chain's initial contact-angle spread in closed loop, on training terrains.

    python scripts/tune_rover_start.py     # writes docs/results/rover-start-tuning.md
    python scripts/tune_rover_start.py --spreads 20,10,5 --seeds 2 -o /tmp/t.md

The chain's filters start from the flat-ground guess (each contact angle equal to its wheel
pair's pitch) with a prior standard deviation, the *spread*. Starting from rest, the wheel
speeds are a few hundredths of a metre per second and their noise is several per cent of them.
In session 4 a wide prior let the start-up noise throw the angles far off (20–45° on some seeds)
and the controller stalled; most of that came from the start-up joint-rate fits, which the pair
filter no longer sees, and the spread now hardly matters. This script runs traction-qp + ``ekf``
closed-loop trials on three training terrains that are not scenario presets (those of
``scripts/tune_rover_ekf.py``, as scenarios: a rough track, bumps and a 12° ramp, each with a
flat start), for each candidate spread (passed to the bogie pair filter as ``initial_angle_std``
and to the rear filter). It prints the mean slip per terrain and overall, and the worst trial's.
The presets are the held-out test: their figures are in docs/results/closed-loop.md.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import statistics
from pathlib import Path

from traction.bench import command_line, markdown_header, publish
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import scenario_from_dict

BASE = {
    "rover": "fsrl-microrover",
    "target_speed": 0.05,
    "friction": {"default": 0.5},
    "goal": {"distance": 0.9, "timeout": 40.0, "stuck_time": 4.0},
}
TRAINING = {
    "train-rough": {
        "kind": "rough",
        "slope_rms": 0.15,
        "longest": 1.2,
        "shortest": 0.1,
        "start": 0.3,
        "same_tracks": True,
        "terrain_seed": 101,
    },
    "train-bumps": {
        "kind": "bumps",
        "centres": [0.5, 0.8, 1.1],
        "heights": [0.015, -0.01, 0.02],
        "widths": [0.2, 0.25, 0.3],
    },
    "train-ramp": {"kind": "ramp", "angle": 12.0, "start": 0.4, "blend": 0.08},
}


def run_one(job: tuple[str, float, int]) -> tuple[str, float, int, float]:
    """(terrain, spread [deg], seed, mean slip) of one closed-loop trial."""
    terrain, spread, seed = job
    sc = scenario_from_dict({**BASE, "name": terrain, "terrain": TRAINING[terrain]})
    params = {"initial_angle_std": math.radians(spread)}
    spec = TrialSpec(sc, "ekf", "traction-qp", seed, estimator_params=params)
    return terrain, spread, seed, run_trial(spec, record=False).summary.mean_slip_all


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--spreads", default="20,10,5", help="candidate spreads [deg]")
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--workers", "-j", type=int, default=2)
    ap.add_argument("--output", "-o", type=Path, default=Path("docs/results/rover-start-tuning.md"))
    args = ap.parse_args()
    spreads = [float(v) for v in args.spreads.split(",")]
    jobs = [(t, d, s) for d in spreads for t in TRAINING for s in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    lines = [
        *markdown_header(
            "Rover chain: the initial contact-angle spread (training terrains)", command_line()
        ),
        "traction-qp + `ekf` in closed loop on three training terrains that are not presets "
        f"(see the script's docstring), {args.seeds} seeds each; mean |slip| per terrain "
        "(mean over seeds), overall, and the worst trial's.",
        "",
        "| spread | " + " | ".join(TRAINING) + " | mean | worst trial |",
        "|---|" + "---|" * (len(TRAINING) + 2),
    ]
    for d in spreads:
        mine = [r for r in results if r[1] == d]
        per = [statistics.fmean(r[3] for r in mine if r[0] == t) for t in TRAINING]
        mean = statistics.fmean(r[3] for r in mine)
        worst = max(r[3] for r in mine)
        lines.append(
            f"| {d:g}° | " + " | ".join(f"{v:.5f}" for v in per) + f" | {mean:.5f} | {worst:.5f} |"
        )
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
