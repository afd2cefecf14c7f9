"""Which sensor limits the online contact-angle estimate? A sensitivity study on the benchmark.

    python scripts/sensor_sensitivity.py     # writes docs/results/estimation-sensitivity.md
    python scripts/sensor_sensitivity.py --seeds 4 -o /tmp/s.md

Runs ``ekf``, ``ekf`` with one hypothesis (its sign gate instead of the sign mixture) and
``ekf-map`` (their defaults; nothing is tuned here) over the benchmark's terrain
(``paper-planar``) with the paper's noise, then with one sensor changed at a time: the pitch
noise scaled down, the speed noise scaled down, and a gyro added. R is 150 % of the true noise
throughout, as in the benchmark. For each row it also reports the *mirror share*: the fraction
of the front wheel's squared error made on samples where the estimate sits on the wrong side of
the pitch (sign(γ̂2 − α) ≠ sign(γ2 − α) with |γ2 − α| > 2° and |γ̂2 − α| > 1°), i.e. the part a
perfect sign decision could remove. Mean ± standard deviation over seeds of the RMS error after
the 5 s transient, in degrees.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import statistics

import numpy as np

from traction.bench import command_line, markdown_header, mean_std, publish, study_arguments
from traction.bench.estimation import load_planar_scenario
from traction.estimation import PAIR_ESTIMATORS, SensorNoise
from traction.sim.planar import measure

#: Column label -> (registry name, parameters).
ESTIMATORS: dict[str, tuple[str, dict[str, object]]] = {
    "ekf": ("ekf", {}),
    "ekf 1 hyp.": ("ekf", {"sign_hypotheses": False}),
    "ekf-map": ("ekf-map", {}),
}
#: (label, pitch-noise factor, speed-noise factor, gyro σ [rad/s] or None)
ROWS = (
    ("paper noise (the benchmark)", 1.0, 1.0, None),
    ("pitch noise × 0.5 (1.5°)", 0.5, 1.0, None),
    ("pitch noise × 0.3 (0.9°)", 0.3, 1.0, None),
    ("pitch noise × 0.1 (0.3°)", 0.1, 1.0, None),
    ("speed noise × 0.3", 1.0, 0.3, None),
    ("speed noise × 0.1", 1.0, 0.1, None),
    ("+ gyro 0.02 rad/s", 1.0, 1.0, 0.02),
    ("+ gyro 0.01 rad/s", 1.0, 1.0, 0.01),
    ("+ gyro 0.005 rad/s", 1.0, 1.0, 0.005),
)

Job = tuple[int, str, int]


def run_one(job: Job) -> tuple[int, str, float, float, float]:
    """(row, estimator, rear RMS [deg], front RMS [deg], mirror share) of one seed."""
    row, label, seed = job
    name, params = ESTIMATORS[label]
    sc = load_planar_scenario()
    truth = sc.truth()
    base = sc.true_noise(truth, "paper")
    _, fp, fv, gyro = ROWS[row]
    true = SensorNoise(base.pitch_std * fp, base.speed_std * fv, gyro)
    log = measure(truth, true, np.random.default_rng(seed))
    est = PAIR_ESTIMATORS.make(name, sc.vehicle.wheelbase, true.scaled(sc.noise.r_factor), **params)
    result = est.run(log)
    rear, front = result.rms_error(log, sc.sampling.transient)
    keep = truth.t >= sc.sampling.transient
    err = (result.gamma_front - truth.gamma_front)[keep]
    rel = (truth.gamma_front - truth.pitch)[keep]
    rel_hat = (result.gamma_front - truth.pitch)[keep]
    wrong = (
        (np.sign(rel) != np.sign(rel_hat))
        & (np.abs(rel) > math.radians(2.0))
        & (np.abs(rel_hat) > math.radians(1.0))
    )
    share = float(np.sum(err[wrong] ** 2) / np.sum(err**2))
    return row, label, math.degrees(rear), math.degrees(front), share


def main() -> None:
    args = study_arguments(__doc__, seeds=10, output="docs/results/estimation-sensitivity.md")
    jobs = [(r, n, s) for r in range(len(ROWS)) for n in ESTIMATORS for s in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    cells: dict[tuple[int, str], list[tuple[float, float, float]]] = {}
    for index, label, rear_deg, front_deg, mirror in results:
        cells.setdefault((index, label), []).append((rear_deg, front_deg, mirror))
    sc = load_planar_scenario()
    base = sc.true_noise(sc.truth(), "paper")
    command = command_line()
    lines = [
        *markdown_header("Which sensor limits the online estimate? (sensitivity study)", command),
        f"Terrain and vehicle of the benchmark (`{sc.name}`, see estimation.md); paper noise "
        f"σα = {sc.noise.pitch_std_deg}°, σv = {base.speed_std:.5f} m/s (10 % of the "
        f"front-speed range), no gyro; one sensor changed per row; R = (1.5·σ)²; "
        f"{args.seeds} seeds; estimator defaults (nothing tuned here). RMS error [deg] after "
        "the 5 s transient, mean ± std over seeds. *Mirror share*: fraction of the front "
        "wheel's squared error made on the wrong side of the pitch, which a perfect sign "
        "decision could remove (see the script's docstring).",
        "",
        "| sensors | "
        + " | ".join(f"{n} rear | {n} front | {n} mirror share" for n in ESTIMATORS)
        + " |",
        "|---|" + "---|" * (3 * len(ESTIMATORS)),
    ]
    for r, (label, *_rest) in enumerate(ROWS):
        text_cells = [label]
        for name in ESTIMATORS:
            rear, front, share = (list(v) for v in zip(*cells[(r, name)], strict=True))
            text_cells += [mean_std(rear), mean_std(front), f"{statistics.fmean(share):.2f}"]
        lines.append("| " + " | ".join(text_cells) + " |")
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
