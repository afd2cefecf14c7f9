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

from traction.bench.estimation import load_planar_scenario
from traction.estimation import PAIR_ESTIMATORS, SensorNoise
from traction.estimation.kalman import KalmanPairEstimator
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import Sines

#: Prior spread of a "/known" scale's log.
KNOWN_SCALE_STD = 1e-3
#: label: (registered name, settings). A "/calibrated" label starts from the scale (and its
#: ±) the same estimator learned on a calibration drive: the benchmark scenario with another
#: noise seed, the same noise variant and front scale. A "/known" label starts from the true
#: scale with a spread of 0.1 % (wheel radii measured to 0.1 mm in 100).
CONFIGS: dict[str, tuple[str, dict[str, object]]] = {
    "ekf/no-scale": ("ekf", {"speed_scale_std": None}),
    "ekf": ("ekf", {}),
    "ekf/calibrated": ("ekf", {}),
    "ekf/known": ("ekf", {"speed_scale_std": KNOWN_SCALE_STD}),
    "ekf-map/no-scale": ("ekf-map", {"speed_scale_std": None}),
    "ekf-map": ("ekf-map", {}),
    "ekf-map/calibrated": ("ekf-map", {}),
    "ekf-map/known": ("ekf-map", {"speed_scale_std": KNOWN_SCALE_STD}),
}
VARIANTS = ("paper", "gyro")
#: Noise seeds of the calibration drives start here (the scored runs use 0, 1, ...).
CALIBRATION_SEED = 1000
#: Windows [s] of the extra RMS columns: the first one is the scale's learning transient.
WINDOWS = ((5.0, 15.0), (15.0, 40.0))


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


def _noise(truth: PairTruth, variant: str) -> SensorNoise:
    """The paper's noise on ``truth`` (σv 10 % of its front-speed range), or with a gyro."""
    sv = 0.1 * float(np.ptp(truth.v_front))
    return SensorNoise(math.radians(3.0), sv, 0.01 if variant == "gyro" else None)


def _calibration(name: str, variant: str, seed: int, front_scale: float) -> dict[str, float]:
    """``speed_scale_mean`` and ``speed_scale_std`` as ``name`` learned them on a
    calibration drive (the benchmark scenario, noise seed ``CALIBRATION_SEED + seed``)."""
    truth = load_planar_scenario().truth()
    true = _noise(truth, variant)
    rng = np.random.default_rng(CALIBRATION_SEED + seed)
    log = measure(truth, true, rng, slip_front=1.0 - 1.0 / front_scale)
    est = PAIR_ESTIMATORS.make(name, 1.0, true.scaled(1.5))
    est.run(log)
    learned = est.calibration() if isinstance(est, KalmanPairEstimator) else None
    if learned is None:
        raise RuntimeError(f"{name} learned no speed scale on the calibration drive")
    return {"speed_scale_mean": math.exp(learned[0]), "speed_scale_std": math.sqrt(learned[1])}


def _rms(error: np.ndarray, keep: np.ndarray) -> float:
    return math.degrees(math.sqrt(float(np.mean(error[keep] ** 2))))


def _run(job: tuple[str, str, str, int, float]) -> list[float]:
    """Rear and front RMS [deg] after 5 s, then over each of :data:`WINDOWS`."""
    terrain, label, variant, seed, front_scale = job
    warnings.simplefilter("ignore")
    truth = TERRAINS[terrain]()
    true = _noise(truth, variant)
    log = measure(truth, true, np.random.default_rng(seed), slip_front=1.0 - 1.0 / front_scale)
    name, params = CONFIGS[label]
    if label.endswith("/calibrated"):
        params = {**params, **_calibration(name, variant, seed, front_scale)}
    elif label.endswith("/known"):
        params = {**params, "speed_scale_mean": front_scale}
    est = PAIR_ESTIMATORS.make(name, 1.0, true.scaled(1.5), **params)
    out = est.run(log)
    rear, front = out.rms_error(log, after=5.0)
    scores = [math.degrees(rear), math.degrees(front)]
    for start, end in WINDOWS:
        keep = (log.t >= start) & (log.t < end)
        scores.append(_rms(out.gamma_rear - truth.gamma_rear, keep))
        scores.append(_rms(out.gamma_front - truth.gamma_front, keep))
    return scores


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--terrain", choices=sorted(TERRAINS), default="long-waves")
    parser.add_argument("--seeds", type=int, default=20, help="noise seeds [20]")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="paper, gyro")
    parser.add_argument("--workers", type=int, default=2, help="processes [2]")
    parser.add_argument(
        "--front-scale",
        type=float,
        default=1.0,
        help="the front speed reading's true scale against the rear's [1]",
    )
    parser.add_argument(
        "--configs", default=",".join(CONFIGS), help=f"labels [{','.join(CONFIGS)}]"
    )
    args = parser.parse_args()
    variants = args.variants.split(",")
    if unknown := sorted(set(variants) - set(VARIANTS)):
        parser.error(f"unknown variants {unknown}: choose from {', '.join(VARIANTS)}")
    labels = args.configs.split(",")
    if unknown := sorted(set(labels) - set(CONFIGS)):
        parser.error(f"unknown configs {unknown}: choose from {', '.join(CONFIGS)}")
    if min(args.seeds, args.workers) < 1:
        parser.error("--seeds and --workers must be at least 1")
    if not 0.5 < args.front_scale < 2.0:
        parser.error("--front-scale must be between 0.5 and 2")
    cells = [(label, variant) for variant in variants for label in labels]
    jobs = [
        (args.terrain, *cell, seed, args.front_scale)
        for cell in cells
        for seed in range(args.seeds)
    ]
    with mp.Pool(args.workers) as pool:
        scores = pool.map(_run, jobs, chunksize=2)
    print(
        f"{args.terrain}, front scale {args.front_scale:g}, {args.seeds} seeds; RMS [deg], "
        "rear / front: after 5 s (mean, median, max), then the mean over each window\n"
    )
    windows = " | ".join(f"{a:g}–{b:g} s" for a, b in WINDOWS)
    print(f"| estimator | noise | mean | median | max | {windows} |")
    print("|---|---|---|---|---|" + "---|" * len(WINDOWS))
    n = args.seeds
    for i, (label, variant) in enumerate(cells):
        a = np.array(scores[i * n : (i + 1) * n])
        mean, median, top = a.mean(axis=0), np.median(a, axis=0), a.max(axis=0)
        spans = " | ".join(
            f"{mean[2 + 2 * w]:.2f} / {mean[3 + 2 * w]:.2f}" for w in range(len(WINDOWS))
        )
        print(
            f"| {label} | {variant} | {mean[0]:.2f} / {mean[1]:.2f} | "
            f"{median[0]:.2f} / {median[1]:.2f} | {top[0]:.2f} / {top[1]:.2f} | {spans} |"
        )


if __name__ == "__main__":
    main()
