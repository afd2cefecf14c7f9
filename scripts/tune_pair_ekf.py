"""Tune a two-wheel estimator on random *training* terrains, never on the benchmark terrain.

    python scripts/tune_pair_ekf.py                      # the grid behind ekf's defaults
    python scripts/tune_pair_ekf.py --estimator ekf --grid '{}'
    python scripts/tune_pair_ekf.py --grid '{"curvature_psd": [1, 2], "sign_gate": [10]}'
    python scripts/tune_pair_ekf.py --estimator ekf --smooth --grid '{"chord_length": [null, 0.1]}'

The training family: sums of three sines with wavelengths 1.4–7 m, slope amplitudes 0.05–0.25
and random phases, scaled so that the pitch spans 22–38° peak to peak (the benchmark's 30° ± 8°),
for the paper's 1 m vehicle at 0.2 m/s and 50 Hz; terrains from seed 2026, noise seeds 1000+.
Noise as in the benchmark: σα = 3°, σv = 10 % of the front-speed range ("paper") or 0.02 m/s
("hard"), and with ``--variants`` the paper's noise plus a 0.01 rad/s gyro ("gyro"); R at 150 %.
Prints mean ± std, the worst run and the count of runs over 5° per grid point; with
``--smooth``, of the offline RTS smoother over the estimator. The defaults of
``TerrainMapEKF`` (``ekf-map``) came from this grid: order 4, node spacing 0.5, curvature_psd 2,
sign_gate 10, guard_sigmas 3: the lowest mean front error among the points with no run over 5° in
either variant; ``ContactEKF``'s (``ekf``) sign-mixture settings came from ``--estimator ekf``
grids (see docs/results/estimation-training.md).
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import multiprocessing as mp

import numpy as np

from traction.estimation import PAIR_ESTIMATORS, SensorNoise, rts_smooth
from traction.estimation.kalman import KalmanPairEstimator
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import Sines

T = np.arange(0.0, 60.0, 0.02)


def training_terrains(n: int, seed: int = 2026) -> list[PairTruth]:
    """``n`` random training trajectories (see the module docstring)."""
    rng = np.random.default_rng(seed)
    out: list[PairTruth] = []
    while len(out) < n:
        lam = rng.uniform(1.4, 7.0, 3)
        amp = rng.uniform(0.05, 0.25, 3) * lam / (2 * np.pi)
        phase = rng.uniform(0, 2 * np.pi, 3)
        target = math.radians(rng.uniform(22, 38))

        def drive(a: np.ndarray) -> PairTruth:
            profile = Sines.of(list(a), list(lam), list(phase))  # noqa: B023
            return PlanarPair(profile, 1.0, 0.1).trajectory(T, 0.2)

        for _ in range(3):  # rescale to the drawn pitch range (nonlinear, so iterate)
            amp = amp * target / np.ptp(drive(amp).pitch)
        out.append(drive(amp))
    return out


#: The "gyro" variant's pitch-rate noise in [rad/s] (the benchmark's gyro variant).
GYRO_STD = 0.01

Job = tuple[str, dict[str, object], str, list[PairTruth], int, bool]


def evaluate(job: Job) -> tuple[str, np.ndarray]:
    name, params, variant, terrains, seeds, smooth = job
    rows = []
    for i, tr in enumerate(terrains):
        sv = 0.02 if variant == "hard" else 0.1 * float(np.ptp(tr.v_front))
        true = SensorNoise(math.radians(3.0), sv, GYRO_STD if variant == "gyro" else None)
        for s in range(seeds):
            log = measure(tr, true, np.random.default_rng(1000 + 100 * i + s))
            est = PAIR_ESTIMATORS.make(name, 1.0, true.scaled(1.5), **params)
            result = rts_smooth(est, log) if smooth else est.run(log)
            rows.append(np.degrees(result.rms_error(log, 5.0)))
    return variant, np.array(rows)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--estimator", default="ekf-map")
    ap.add_argument("--terrains", type=int, default=6)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--grid",
        default='{"curvature_psd": [1, 2, 5], "sign_gate": [4, 10, 25]}',
        help="JSON object: parameter -> list of values",
    )
    ap.add_argument(
        "--variants",
        default="paper,hard",
        help='noise variants, comma-separated: "paper", "hard", "gyro" (the paper\'s noise '
        "plus a 0.01 rad/s gyro)",
    )
    ap.add_argument(
        "--smooth",
        action="store_true",
        help="score the offline RTS smoother over the estimator instead of the filter",
    )
    args = ap.parse_args()
    variants = [v.strip() for v in args.variants.split(",") if v.strip()]
    unknown = sorted(set(variants) - {"paper", "hard", "gyro"})
    if unknown:
        ap.error(f"unknown variant(s) {', '.join(unknown)}: use paper, hard, gyro")
    if args.smooth and not issubclass(PAIR_ESTIMATORS.get(args.estimator), KalmanPairEstimator):
        ap.error(f"--smooth needs a Kalman filter; {args.estimator!r} has no model to smooth")
    grid = json.loads(args.grid)
    terrains = training_terrains(args.terrains)
    combos = [dict(zip(grid, values, strict=True)) for values in itertools.product(*grid.values())]
    jobs = [
        (args.estimator, c, v, terrains, args.seeds, args.smooth) for c in combos for v in variants
    ]
    with mp.Pool(args.workers) as pool:
        for job, (variant, rows) in zip(jobs, pool.imap(evaluate, jobs), strict=True):
            rear, front = rows[:, 0], rows[:, 1]
            print(
                f"{json.dumps(job[1])} {variant:5s} rear {rear.mean():.2f} ± {rear.std():.2f}  "
                f"front {front.mean():.2f} ± {front.std():.2f}  worst {front.max():.2f}  "
                f">5°: {(front > 5).sum()}/{len(front)}",
                flush=True,
            )


if __name__ == "__main__":
    main()
