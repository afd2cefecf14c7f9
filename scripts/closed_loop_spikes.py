"""Sensor spikes in closed loop: what the outlier gate is worth to traction.

    python scripts/closed_loop_spikes.py     # writes docs/results/closed-loop-spikes.md
    python scripts/closed_loop_spikes.py --seeds 2 -o /tmp/s.md

Runs traction-qp + ``ekf`` on presets with the scenario's spike faults set (``faults.spike_rate``
per step and channel: the body pitch, the gyro, one wheel encoder, one bogie encoder, each spike
``faults.spike_size`` = 20 times that channel's noise, see ``traction.sim.sensors``), with the
bogie-pair filters' outlier gate (the default) and without it (``outlier_sigmas=None``), and
``flat`` for reference. Mean |slip| over wheels and steps, mean ± std over seeds, and the mean
RMS contact-angle error [deg]. The spike-free rows repeat the presets as they are.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
import statistics

from traction.bench import command_line, markdown_header, mean_std, publish, study_arguments
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario

PRESETS = ("incline-20", "rough")
SPIKE_RATES = (0.0, 0.01, 0.03)
#: Column label -> (rover estimator, its parameters).
CONFIGS: dict[str, tuple[str, dict[str, object]]] = {
    "ekf": ("ekf", {}),
    "ekf, no gate": ("ekf", {"pair_params": {"outlier_sigmas": None}}),
    "flat": ("flat", {}),
}

Job = tuple[str, float, str, int]


def run_one(job: Job) -> tuple[Job, float, float, str]:
    """(job, mean slip, mean angle RMS [deg], outcome) of one trial."""
    preset, rate, label, seed = job
    sc = load_scenario(preset)
    sc = dataclasses.replace(sc, faults=dataclasses.replace(sc.faults, spike_rate=rate))
    estimator, params = CONFIGS[label]
    summary = run_trial(
        TrialSpec(sc, estimator, "traction-qp", seed, estimator_params=params), record=False
    ).summary
    return job, summary.mean_slip_all, math.degrees(summary.mean_angle_rms), summary.outcome


def main() -> None:
    args = study_arguments(__doc__, seeds=10, output="docs/results/closed-loop-spikes.md")
    jobs = [
        (p, r, c, s)
        for p in PRESETS
        for r in SPIKE_RATES
        for c in CONFIGS
        for s in range(args.seeds)
    ]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    cells: dict[tuple[str, float, str], list[tuple[float, float, str]]] = {}
    for (preset, rate, label, _seed), slip, rms, outcome in results:
        cells.setdefault((preset, rate, label), []).append((slip, rms, outcome))
    lines = [
        *markdown_header("Sensor spikes in closed loop (traction-qp)", command_line()),
        f"Spike faults as in the script's docstring (20σ spikes); {args.seeds} seeds per cell. "
        "Mean |slip| over wheels and steps, mean ± std over seeds; angle RMS [deg] is the mean "
        "over wheels and seeds; success is the share of trials reaching the goal.",
        "",
        "| preset | spike rate | "
        + " | ".join(f"{c} slip | {c} angle RMS | {c} success" for c in CONFIGS)
        + " |",
        "|---|---|" + "---|" * (3 * len(CONFIGS)),
    ]
    for preset in PRESETS:
        for rate in SPIKE_RATES:
            row = [f"`{preset}`", f"{100 * rate:g} %"]
            for label in CONFIGS:
                slip, rms, outcome = zip(*cells[(preset, rate, label)], strict=True)
                success = sum(o == "success" for o in outcome) / len(outcome)
                row += [
                    mean_std(slip, 4),
                    f"{statistics.fmean(rms):.2f}",
                    f"{100 * success:.0f} %",
                ]
            lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
