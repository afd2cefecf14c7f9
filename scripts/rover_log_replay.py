"""Rover sensor logs replayed offline: does ``traction estimate-rover`` on a log reproduce the
closed loop, and what does estimating the noise from the log itself cost?

    python scripts/rover_log_replay.py          # writes docs/results/rover-log-replay.md
    python scripts/rover_log_replay.py --seeds 2 -o /tmp/r.md

For each preset and seed, one closed-loop trial (traction-qp + ekf) is run and its sensor log
(``sensors.csv``, what the estimator was given) is taken. Offline, the log is then run through:

* ``ekf`` with the trial's own noise (``World.sensor_noise()``): the replay, which must give
  the closed loop's estimates exactly (the script counts rows that differ);
* ``ekf`` and ``ekf-map`` with the noise ``traction estimate-rover`` assumes when none is given:
  estimated from the log (:func:`~traction.estimation.estimate_rover_noise`), slip 2 % of the top
  speed;
* ``ekf`` and ``ekf-map`` smoothed offline (``traction estimate-rover --smooth``, the same noise
  from the log): the bogie pairs RTS-smoothed, the rear wheels built on the smoothed middle
  ones;
* ``flat`` (γ = the bogie's or rocker's pitch), the no-estimation baseline.

The angle error is the RMS over the rows where a wheel touches the ground, averaged over the
six wheels (the trials' "angle RMS"); mean ± std over seeds. The noise table gives the log's
estimate over the true value per channel (1.00 is exact).
"""

from __future__ import annotations

import math
import multiprocessing as mp

import numpy as np

from traction.bench import command_line, markdown_header, mean_std, publish, study_arguments
from traction.cli.estimate_rover import SLIP_SHARE_OF_TOP_SPEED
from traction.estimation import (
    ESTIMATORS,
    estimate_rover_noise,
    rts_smooth_rover,
    run_rover_estimator,
)
from traction.rover import PRESETS
from traction.sim.world import World
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario

SCENARIOS = ("incline-20", "undulating", "low-friction-patch", "rough")
#: Column label -> (estimator, noise: "trial" or "log", smoothed).
ROWS = {
    "ekf, the trial's noise (replay)": ("ekf", "trial", False),
    "ekf, noise from the log": ("ekf", "log", False),
    "ekf-map, noise from the log": ("ekf-map", "log", False),
    "ekf + RTS smoother (offline)": ("ekf", "log", True),
    "ekf-map + RTS smoother (offline)": ("ekf-map", "log", True),
    "flat": ("flat", "log", False),
}
CHANNELS = ("pitch", "pitch rate", "joints", "wheel rates")

Job = tuple[str, int]


def run_one(job: Job) -> tuple[str, int, dict[str, float], int, tuple[float, ...]]:
    """(scenario, seed, mean angle RMS [deg] per row, rows differing in the replay, noise
    ratios per channel)."""
    name, seed = job
    sc = load_scenario(name)
    result = run_trial(TrialSpec(sc, "ekf", "traction-qp", seed))
    series = result.series
    if series is None or result.summary.outcome == "error":
        raise RuntimeError(f"{name} seed {seed}: {result.summary.error}")
    log = series.sensor_log()
    rover = PRESETS[sc.rover]
    world = World.from_scenario(rover, sc, seed)
    try:
        true_noise = world.sensor_noise()
    finally:
        world.close()
    guessed = estimate_rover_noise(log, SLIP_SHARE_OF_TOP_SPEED * rover.top_speed)
    rms: dict[str, float] = {}
    differing = 0
    for label, (estimator, noise_from, smooth) in ROWS.items():
        noise = true_noise if noise_from == "trial" else guessed
        chain = ESTIMATORS.make(estimator, rover, noise)
        est = rts_smooth_rover(chain, log) if smooth else run_rover_estimator(chain, log)
        rms[label] = float(np.nanmean(np.degrees(est.rms_error(log))))
        if noise_from == "trial" and estimator == "ekf" and not smooth:
            closed = series.array("estimated_angles")
            differing = int(np.count_nonzero(np.any(est.contact_angles != closed, axis=1)))
    ratios = (
        guessed.pitch_std / true_noise.pitch_std,
        (guessed.pitch_rate_std or math.nan) / (true_noise.pitch_rate_std or math.nan),
        guessed.joint_std / true_noise.joint_std,
        guessed.wheel_rate_std / true_noise.wheel_rate_std,
    )
    return name, seed, rms, differing, ratios


def main() -> None:
    args = study_arguments(__doc__, seeds=5, output="docs/results/rover-log-replay.md")
    jobs = [(name, seed) for name in SCENARIOS for seed in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    by_scenario: dict[str, list[tuple[dict[str, float], int, tuple[float, ...]]]] = {}
    for name, _seed, rms, differing, ratios in results:
        by_scenario.setdefault(name, []).append((rms, differing, ratios))
    lines = [
        *markdown_header("Rover sensor logs replayed offline", command_line()),
        f"Each preset's closed-loop trial (traction-qp + ekf), {args.seeds} seeds; its sensor "
        "log (`sensors.csv`) run offline as `traction estimate-rover` runs it. Angle RMS [deg] "
        "over the rows where a wheel touches the ground, the mean of the six wheels, "
        "mean ± std over seeds (see the script's docstring).",
        "",
        "| scenario | " + " | ".join(ROWS) + " | replay rows differing from the closed loop |",
        "|---|" + "---|" * (len(ROWS) + 1),
    ]
    for name in SCENARIOS:
        runs = by_scenario[name]
        cells = [mean_std([r[0][label] for r in runs]) for label in ROWS]
        differing = sum(r[1] for r in runs)
        lines.append(f"| {name} | " + " | ".join(cells) + f" | {differing} |")
    lines += [
        "",
        "Noise estimated from the log over the true noise, mean ± std over seeds:",
        "",
        "| scenario | " + " | ".join(CHANNELS) + " |",
        "|---|" + "---|" * len(CHANNELS),
    ]
    for name in SCENARIOS:
        runs = by_scenario[name]
        cells = []
        for k in range(len(CHANNELS)):
            values = [r[2][k] for r in runs]
            cells.append("–" if any(math.isnan(v) for v in values) else mean_std(values))
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
