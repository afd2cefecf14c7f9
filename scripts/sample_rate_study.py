"""Does a faster log give a better estimate? The rover estimator at 20–200 Hz.

    python scripts/sample_rate_study.py          # writes docs/results/sample-rate.md
    python scripts/sample_rate_study.py --seeds 2 -o /tmp/s.md

The ``undulating`` preset's closed-loop trial (traction-qp + ekf) is run with the control
(and sensor) rate set to 20, 50, 100 and 200 Hz (physics at 400 Hz, or 200 Hz for the lower
rates, the presets' own). The trial's angle error is the closed loop's; its sensor log is then
replayed offline through ``ekf`` with the terrain memory's per-second weighting turned off
(``pair_params.memory_rate = None``: every sample's memory reading counted in full, as before
session 10) and through ``ekf --smooth``. Angle RMS [deg] over the rows where a wheel touches
the ground, the mean of the six wheels; mean ± std over seeds.
"""

from __future__ import annotations

import multiprocessing as mp

import numpy as np

from traction.bench import command_line, markdown_header, mean_std, publish, study_arguments
from traction.estimation import ESTIMATORS, rts_smooth_rover, run_rover_estimator
from traction.rover import PRESETS
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario

RATES = (20.0, 50.0, 100.0, 200.0)
COLUMNS = (
    "closed loop (ekf)",
    "offline ekf, memory read every sample in full",
    "offline ekf + RTS smoother",
    "closed-loop mean slip",
)

Job = tuple[float, int]


def run_one(job: Job) -> tuple[float, int, tuple[float, ...]]:
    """(rate [Hz], seed, the figures of COLUMNS)."""
    rate, seed = job
    sc = load_scenario("undulating").with_params(
        {"rates.control": rate, "rates.physics": max(200.0, 2.0 * rate)}
    )
    result = run_trial(TrialSpec(sc, "ekf", "traction-qp", seed))
    series = result.series
    if series is None or series.sensor_noise is None or result.summary.outcome == "error":
        raise RuntimeError(f"{rate} Hz seed {seed}: {result.summary.error}")
    log = series.sensor_log()
    rover = PRESETS[sc.rover]
    old = ESTIMATORS.make("ekf", rover, series.sensor_noise, pair_params={"memory_rate": None})
    offline = run_rover_estimator(old, log)
    smoothed = rts_smooth_rover(ESTIMATORS.make("ekf", rover, series.sensor_noise), log)
    return (
        rate,
        seed,
        (
            result.summary.mean_angle_rms_deg,
            float(np.nanmean(np.degrees(offline.rms_error(log)))),
            float(np.nanmean(np.degrees(smoothed.rms_error(log)))),
            result.summary.mean_slip_all,
        ),
    )


def main() -> None:
    args = study_arguments(__doc__, seeds=3, output="docs/results/sample-rate.md")
    jobs = [(rate, seed) for rate in RATES for seed in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    cells: dict[float, list[tuple[float, ...]]] = {}
    for rate, _seed, figures in results:
        cells.setdefault(rate, []).append(figures)
    lines = [
        *markdown_header("The rover estimator at 20–200 Hz", command_line()),
        f"`undulating`, traction-qp + ekf, {args.seeds} seeds per rate; angle RMS [deg] over "
        "the rows where a wheel touches the ground, mean of the six wheels, mean ± std over "
        "seeds (see the script's docstring).",
        "",
        "| rate | " + " | ".join(COLUMNS) + " |",
        "|---|" + "---|" * len(COLUMNS),
    ]
    for rate in RATES:
        runs = cells[rate]
        text = [mean_std([r[k] for r in runs], 4 if k == 3 else 2) for k in range(len(COLUMNS))]
        lines.append(f"| {rate:g} Hz | " + " | ".join(text) + " |")
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
