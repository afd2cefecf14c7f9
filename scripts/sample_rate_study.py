"""Does a faster log give a better estimate? The rover estimator at 20–200 Hz.

    python scripts/sample_rate_study.py          # writes docs/results/sample-rate.md
    python scripts/sample_rate_study.py --seeds 2 -o /tmp/s.md

The ``undulating`` preset's closed-loop trial (traction-qp + ekf) is run with the control
(and sensor) rate set to 20, 50, 100 and 200 Hz (physics at 400 Hz, or 200 Hz for the lower
rates, the presets' own). The trial's angle error is the closed loop's; its sensor log is then
replayed offline: through ``ekf`` with the terrain memory's weighting turned off
(``pair_params.memory_rate``, ``memory_length`` and ``memory_burst`` None: every sample's
memory reading counted in full, as before session 10; ``memory_rate`` None alone no longer
does that, since the chain pays for its readings from a bucket); through ``ekf`` on the same
log cut to 50 Hz (every 2nd or 4th row), the comparison on one and the same run; and through
``ekf --smooth``. Angle RMS [deg] over the rows where a wheel touches the ground, the mean of
the six wheels; mean ± std over seeds.

A second table runs the pair filter alone on the pair benchmark's kind of log (the terrain of
``tests/conftest.py``, l = 1 m, 0.2 m/s, 30 s, σα = 3°, σv = 0.002 m/s, a 0.01 rad/s gyro,
R = 1.5² of the noise), sampled at 50 and 200 Hz, with the rover chain's pair settings and with
``ekf``'s own defaults, the memory paid for from its bucket (the default since session 28),
weighted per second (50 Hz) or read in full: RMS after 5 s, rear / front, mean over the
seeds.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp

import numpy as np

from traction.bench import command_line, markdown_header, mean_std, publish, study_arguments
from traction.estimation import (
    ESTIMATORS,
    PAIR_ESTIMATORS,
    RoverLog,
    SensorNoise,
    rts_smooth_rover,
    run_rover_estimator,
)
from traction.rover import PRESETS
from traction.sim.planar import PlanarPair, measure
from traction.sim.profiles import Sines
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario

RATES = (20.0, 50.0, 100.0, 200.0)
COLUMNS = (
    "closed loop (ekf)",
    "offline ekf, memory read every sample in full",
    "offline ekf, the same log cut to 50 Hz",
    "offline ekf + RTS smoother",
    "closed-loop mean slip",
)
#: Pair settings: label -> ekf parameters.
#: The memory counted in full at every sample (no per-second weight, no bucket).
IN_FULL = {"memory_rate": None, "memory_length": None, "memory_burst": None}
#: The pair table's ways of counting the memory: ContactEKF settings on top of the pair's.
MEMORY_COUNTS: dict[str, dict[str, float | None]] = {
    "bucket (default)": {},
    "per second": {"memory_rate": 50.0, "memory_length": None, "memory_burst": None},
    "in full": IN_FULL,
}
PAIR_SETTINGS = {
    "the rover chain's": {
        "curvature_psd": 0.15,
        "sign_hypotheses": False,
        "chord_length": 0.1,
        "speed_scale_std": None,
    },
    "ekf's defaults": {},
}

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
    old = ESTIMATORS.make("ekf", rover, series.sensor_noise, pair_params=dict(IN_FULL))
    offline = run_rover_estimator(old, log)
    every = round(rate / 50.0)
    if every >= 2:
        cut = _every(log, every)
        est = run_rover_estimator(ESTIMATORS.make("ekf", rover, series.sensor_noise), cut)
        at_50 = float(np.nanmean(np.degrees(est.rms_error(cut))))
    else:
        at_50 = float("nan")
    smoothed = rts_smooth_rover(ESTIMATORS.make("ekf", rover, series.sensor_noise), log)
    return (
        rate,
        seed,
        (
            math.degrees(result.summary.mean_angle_rms),
            float(np.nanmean(np.degrees(offline.rms_error(log)))),
            at_50,
            float(np.nanmean(np.degrees(smoothed.rms_error(log)))),
            result.summary.mean_slip_all,
        ),
    )


def _every(log: RoverLog, k: int) -> RoverLog:
    """Every ``k``-th row of ``log``."""
    return RoverLog(
        **{
            f.name: None if getattr(log, f.name) is None else getattr(log, f.name)[::k]
            for f in dataclasses.fields(log)
        }
    )


def run_pair(
    job: tuple[float, str, str, int],
) -> tuple[tuple[float, str, str], float, float]:
    """((rate, settings, memory), rear RMS, front RMS) [deg] of one seed (second table)."""
    rate, settings, memory, seed = job
    profile = Sines.of([0.165, 0.055, 0.022], [6.0, 2.9, 1.6], [0.0, 1.0, 2.5])
    truth = PlanarPair(profile, wheelbase=1.0, wheel_radius=0.1).trajectory(
        np.arange(0.0, 30.0, 1.0 / rate), 0.2
    )
    noise = SensorNoise(math.radians(3.0), 0.002, 0.01)
    log = measure(truth, noise, np.random.default_rng(seed))
    est = PAIR_ESTIMATORS.make(
        "ekf", 1.0, noise.scaled(1.5), **PAIR_SETTINGS[settings], **MEMORY_COUNTS[memory]
    )
    rear, front = est.run(log).rms_error(log, 5.0)
    return (rate, settings, memory), math.degrees(rear), math.degrees(front)


def main() -> None:
    args = study_arguments(__doc__, seeds=3, output="docs/results/sample-rate.md")
    jobs = [(rate, seed) for rate in RATES for seed in range(args.seeds)]
    pair_jobs = [
        (rate, settings, memory, seed)
        for rate in (50.0, 200.0)
        for settings in PAIR_SETTINGS
        for memory in MEMORY_COUNTS
        for seed in range(args.seeds)
    ]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
        pair_results = pool.map(run_pair, pair_jobs)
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
        text = [
            "–" if math.isnan(runs[0][k]) else mean_std([r[k] for r in runs], 4 if k == 4 else 2)
            for k in range(len(COLUMNS))
        ]
        lines.append(f"| {rate:g} Hz | " + " | ".join(text) + " |")
    pairs: dict[tuple[float, str, str], list[tuple[float, float]]] = {}
    for key, rear, front in pair_results:
        pairs.setdefault(key, []).append((rear, front))
    lines += [
        "",
        f"The pair filter alone ({args.seeds} seeds; see the docstring), RMS rear / front [deg]:",
        "",
        "| pair settings | memory | 50 Hz | 200 Hz |",
        "|---|---|---|---|",
    ]
    for settings in PAIR_SETTINGS:
        for memory in MEMORY_COUNTS:
            cells = []
            for rate in (50.0, 200.0):
                rear, front = np.mean(pairs[(rate, settings, memory)], axis=0)
                cells.append(f"{rear:.2f} / {front:.2f}")
            lines.append(f"| {settings} | {memory} | " + " | ".join(cells) + " |")
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
