"""What learning the front speed's scale costs where the speeds are perfectly scaled, on the
hardest ground for it: long waves only.

    python scripts/speed_scale_cost.py               # long waves, 20 seeds, paper noise and gyro
    python scripts/speed_scale_cost.py --terrain mirror-prone-reversing --variants paper

Eq. (1), ``v2 cos(γ2 − α) = v1 cos(γ1 − α)``, ties the speed ratio to the relative angles only
through their cosines. Where the relative angles stay small (waves 5–7 m long for a 1 m
wheelbase, the terrain of ``tests/test_ekf_map.py``'s mirror-lock test, from the training
family of ``scripts/tune_pair_ekf.py``) a scale 0.1 % off and angles of a few degrees explain
the same speeds, so a filter that learns the scale can trade the one for the other. This runs
``ekf`` and ``ekf-map`` with the scale learned (the default) and with the speeds taken as
equally scaled (``speed_scale_std=None``) on that terrain (or on ``--terrain``: the 3.5–4.9 m
waves of ``tests/test_sign_hypotheses.py``, driven forward or reversing from 8 m), 40 s at
0.2 m/s and 50 Hz, with the
paper's noise (σα = 3°, σv = 10 % of the front-speed range, R at 150 %) and with a gyro (σα̇
= 0.01 rad/s). It prints RMS error per wheel after 5 s: mean, median and max over the seeds.
docs/results/estimation-model-fit.md holds the run.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import warnings
from collections.abc import Callable

import numpy as np

from traction.estimation import PAIR_ESTIMATORS, SensorNoise
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import Sines

#: label: (registered name, settings).
CONFIGS: dict[str, tuple[str, dict[str, object]]] = {
    "ekf/no-scale": ("ekf", {"speed_scale_std": None}),
    "ekf": ("ekf", {}),
    "ekf-map/no-scale": ("ekf-map", {"speed_scale_std": None}),
    "ekf-map": ("ekf-map", {}),
}
VARIANTS = ("paper", "gyro")


def long_waves() -> PairTruth:
    """The long-wave terrain (as ``tests/test_ekf_map.py``'s ``_hard_terrain``)."""
    profile = Sines.of([0.0963, 0.0706, 0.0752], [6.815, 6.551, 4.961], [2.82, 2.13, 1.75])
    return PlanarPair(profile, 1.0, 0.1).trajectory(np.arange(0.0, 40.0, 0.02), 0.2)


def mirror_prone(speed: float = 0.2, start: float = 0.0) -> PairTruth:
    """3.5–4.9 m waves (as ``tests/test_sign_hypotheses.py``'s ``_mirror_prone_terrain``)."""
    profile = Sines.of([0.1407, 0.0971, 0.1345], [4.88, 3.484, 3.753], [3.63, 2.62, 0.01])
    return PlanarPair(profile, 1.0, 0.1).trajectory(np.arange(0.0, 40.0, 0.02), speed, start)


#: --terrain: the truth it drives.
TERRAINS: dict[str, Callable[[], PairTruth]] = {
    "long-waves": long_waves,
    "mirror-prone": mirror_prone,
    "mirror-prone-reversing": lambda: mirror_prone(-0.2, 8.0),
}


def _run(job: tuple[str, str, str, int]) -> tuple[float, float]:
    """(rear, front) RMS [deg] after 5 s."""
    terrain, label, variant, seed = job
    warnings.simplefilter("ignore")
    truth = TERRAINS[terrain]()
    sv = 0.1 * float(np.ptp(truth.v_front))
    true = SensorNoise(math.radians(3.0), sv, 0.01 if variant == "gyro" else None)
    log = measure(truth, true, np.random.default_rng(seed))
    name, params = CONFIGS[label]
    est = PAIR_ESTIMATORS.make(name, 1.0, true.scaled(1.5), **params)
    rear, front = est.run(log).rms_error(log, after=5.0)
    return math.degrees(rear), math.degrees(front)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--terrain", choices=sorted(TERRAINS), default="long-waves")
    parser.add_argument("--seeds", type=int, default=20, help="noise seeds [20]")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="paper, gyro")
    parser.add_argument("--workers", type=int, default=2, help="processes [2]")
    args = parser.parse_args()
    variants = args.variants.split(",")
    if unknown := sorted(set(variants) - set(VARIANTS)):
        parser.error(f"unknown variants {unknown}: choose from {', '.join(VARIANTS)}")
    if min(args.seeds, args.workers) < 1:
        parser.error("--seeds and --workers must be at least 1")
    cells = [(label, variant) for variant in variants for label in CONFIGS]
    jobs = [(args.terrain, *cell, seed) for cell in cells for seed in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        scores = pool.map(_run, jobs, chunksize=2)
    print(f"{args.terrain}, {args.seeds} seeds; RMS after 5 s [deg], rear / front\n")
    print("| estimator | noise | mean | median | max |")
    print("|---|---|---|---|---|")
    n = args.seeds
    for i, (label, variant) in enumerate(cells):
        a = np.array(scores[i * n : (i + 1) * n])
        mean, median, top = a.mean(axis=0), np.median(a, axis=0), a.max(axis=0)
        print(
            f"| {label} | {variant} | {mean[0]:.2f} / {mean[1]:.2f} | "
            f"{median[0]:.2f} / {median[1]:.2f} | {top[0]:.2f} / {top[1]:.2f} |"
        )


if __name__ == "__main__":
    main()
