"""How much do sensor spikes hurt the estimators, and how much does the outlier gate save?

    python scripts/outlier_study.py     # writes docs/results/estimation-outliers.md
    python scripts/outlier_study.py --seeds 3 -o /tmp/o.md

Runs the estimators with their defaults over the benchmark's terrain (``paper-planar``) with the
paper's noise (and R at 150 % of it, as in the benchmark), then with spikes added: each sample
of each channel (pitch, both speeds, and the gyro where there is one) is hit with probability
``rate`` by a spike of ``size`` times that channel's noise σ, with a random sign
(``traction.sim.planar.measure``'s ``spike_rate`` and ``spike_size``; the spikes are drawn
after the noise, so a seed's noise is the same with and without them). ``ekf`` and ``ekf-map``
run with their outlier gate (the default, 5σ of the innovation, 0.5 s hold) and without it
(``outlier_sigmas=None``). Mean ± standard deviation over seeds of the RMS error after the 5 s
transient, in degrees; "rejected / spikes" is the number of readings the gate left out (spikes
or not) against the number of spikes injected, summed over seeds.
"""

from __future__ import annotations

import math
import multiprocessing as mp

import numpy as np

from traction.bench import command_line, markdown_header, mean_std, publish, study_arguments
from traction.bench.estimation import load_planar_scenario
from traction.estimation import PAIR_ESTIMATORS
from traction.estimation.log import PairLog
from traction.sim.planar import measure

#: Column label -> (registry name, parameters).
ESTIMATORS: dict[str, tuple[str, dict[str, object]]] = {
    "ekf": ("ekf", {}),
    "ekf, no gate": ("ekf", {"outlier_sigmas": None}),
    "ekf-map": ("ekf-map", {}),
    "ekf-map, no gate": ("ekf-map", {"outlier_sigmas": None}),
    "ekf-paper": ("ekf-paper", {}),
}
#: (label, benchmark variant, spike rate per sample and channel, spike size in noise σ)
ROWS = (
    ("no spikes (the benchmark)", "paper", 0.0, 20.0),
    ("1 % spikes of 20σ", "paper", 0.01, 20.0),
    ("5 % spikes of 20σ", "paper", 0.05, 20.0),
    ("5 % spikes of 5σ", "paper", 0.05, 5.0),
    ("gyro variant, 1 % spikes of 20σ", "gyro", 0.01, 20.0),
)

Job = tuple[int, str, int]


def _spikes(log: PairLog, clean: PairLog) -> int:
    """How many readings of ``log`` differ from the spike-free ``clean`` log."""
    pairs = [(log.pitch, clean.pitch), (log.v_rear, clean.v_rear), (log.v_front, clean.v_front)]
    if log.pitch_rate is not None and clean.pitch_rate is not None:
        pairs.append((log.pitch_rate, clean.pitch_rate))
    return int(sum(np.count_nonzero(a != b) for a, b in pairs))


def run_one(job: Job) -> tuple[int, str, float, float, int, int]:
    """(row, estimator, rear RMS [deg], front RMS [deg], readings left out, spikes) of a seed."""
    row, label, seed = job
    name, params = ESTIMATORS[label]
    _, variant, rate, size = ROWS[row]
    sc = load_planar_scenario()
    truth = sc.truth()
    true = sc.true_noise(truth, variant)
    log = measure(truth, true, np.random.default_rng(seed), spike_rate=rate, spike_size=size)
    clean = measure(truth, true, np.random.default_rng(seed))
    est = PAIR_ESTIMATORS.make(name, sc.vehicle.wheelbase, true.scaled(sc.noise.r_factor), **params)
    result = est.run(log)
    rear, front = result.rms_error(log, sc.sampling.transient)
    gate = getattr(est, "gate", None)
    left_out = sum(gate.rejected) if gate is not None else 0
    return row, label, math.degrees(rear), math.degrees(front), left_out, _spikes(log, clean)


def main() -> None:
    args = study_arguments(__doc__, seeds=10, output="docs/results/estimation-outliers.md")
    jobs = [(r, n, s) for r in range(len(ROWS)) for n in ESTIMATORS for s in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    cells: dict[tuple[int, str], list[tuple[float, float, int, int]]] = {}
    for index, label, rear_deg, front_deg, left_out, spikes in results:
        cells.setdefault((index, label), []).append((rear_deg, front_deg, left_out, spikes))
    sc = load_planar_scenario()
    command = command_line()
    lines = [
        *markdown_header("Sensor spikes and the outlier gate", command),
        f"Terrain and vehicle of the benchmark (`{sc.name}`, see estimation.md); the paper's "
        f"noise (σα = {sc.noise.pitch_std_deg}°, σv = 10 % of the front-speed range; the gyro "
        f"variant adds a {sc.noise.gyro_std} rad/s gyro), R = (1.5·σ)², spikes as in the "
        f"script's docstring; {args.seeds} seeds; estimator defaults (nothing tuned here). RMS "
        "error [deg] after the 5 s transient, mean ± std over seeds, rear / front. *Rejected / "
        "spikes*: readings the gate left out (spikes or not) / spikes injected, over all seeds.",
        "",
        "| log | " + " | ".join(f"{n} rear | {n} front" for n in ESTIMATORS) + " | rejected / "
        "spikes, ekf | rejected / spikes, ekf-map |",
        "|---|" + "---|" * (2 * len(ESTIMATORS) + 2),
    ]
    for r, (label, *_rest) in enumerate(ROWS):
        text_cells = [label]
        for name in ESTIMATORS:
            rear, front, _, _ = (list(v) for v in zip(*cells[(r, name)], strict=True))
            text_cells += [mean_std(rear), mean_std(front)]
        for name in ("ekf", "ekf-map"):
            left_out = sum(c[2] for c in cells[(r, name)])
            spikes = sum(c[3] for c in cells[(r, name)])
            text_cells.append(f"{left_out} / {spikes}")
        lines.append("| " + " | ".join(text_cells) + " |")
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
