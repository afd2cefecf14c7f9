"""After a long run without wheel speeds (the pitch still logged), should a filter start afresh?

    python scripts/speed_gap_study.py                  # 8 terrains x 3 variants x 2 noise seeds
    python scripts/speed_gap_study.py --terrains 2 --seeds 1 --policies through,shipped

A stuck or unlogged encoder leaves a pair log with the pitch but no speeds; ``traction
estimate`` turns readings no rigid pair gives into such dropouts. Over the run the filter
predicts from the pitch alone; when the speeds come back it either goes on from its predicted
state or starts afresh. This compares the ``POLICIES`` for that choice (the shipped one:
``KalmanPairEstimator.MAX_SPEED_GAP`` and ``SPEED_CHECK_GAP``, ``ekf-map``'s
``TWIN_SPEED_GAP``) on the *training* terrains of ``scripts/tune_pair_ekf.py`` (never the
benchmark's), with both speeds emptied from t = 20 s for D seconds, for the paper's noise,
the gyro variant and a quiet log (see ``VARIANTS``). The score is the RMS error of both
wheels over the 10 s after the speeds return (mean ± std over terrains and seeds).
docs/results/estimation-speed-gaps.md holds the runs."""

from __future__ import annotations

import argparse
import functools
import math
import multiprocessing as mp
import warnings

import numpy as np
from tune_pair_ekf import GYRO_STD, training_terrains  # scripts/tune_pair_ekf.py

from traction.estimation import PAIR_ESTIMATORS, SensorNoise
from traction.estimation.kalman import KalmanPairEstimator
from traction.estimation.log import PairEstimates, PairLog
from traction.sim.planar import PairTruth, measure

START = 20.0  # [s] when the speeds drop out
AFTER = 10.0  # [s] scored after they return
GAPS = (3.0, 6.0, 10.0, 20.0)
ESTIMATORS = ("ekf", "ekf-map", "ekf-paper")


@functools.lru_cache(maxsize=1)
def _terrains(count: int) -> list[PairTruth]:
    """The training trajectories, built once per process (they take seconds)."""
    return training_terrains(count)


#: The noise variants: the benchmark's ("paper", "gyro") and a quieter log with a gyro
#: ("quiet": 1° of pitch noise, 0.002 m/s on the speeds, as from a good encoder).
VARIANTS = ("paper", "gyro", "quiet")


def _noise(truth: PairTruth, variant: str) -> SensorNoise:
    if variant == "quiet":
        return SensorNoise(math.radians(1.0), 0.002, GYRO_STD)
    speed = 0.1 * float(np.ptp(truth.v_front))
    return SensorNoise(math.radians(3.0), speed, GYRO_STD if variant == "gyro" else None)


#: What happens when the speeds return after a gap of D seconds: "through", every filter goes
#: on; "afresh", every filter starts afresh; "twin" (``ekf-map`` without a gyro), the main
#: filter goes on while its pitch-only twin, which restarts it when it finds it on the
#: mirrored terrain, starts afresh; "check", every filter goes on unless its outlier gate
#: leaves a returning speed out (on the first ``SPEED_CHECK_ROWS`` rows), and then starts
#: afresh; "check+twin", the main filter as in "check" and the twin afresh; "shipped", the
#: estimator's own settings; "one-row", the shipped settings but with only the first
#: returning row checked (``SPEED_CHECK_ROWS`` 1: the shipped policy before session 14).
POLICIES = ("through", "afresh", "twin", "check", "check+twin", "shipped", "one-row")


def _score(job: tuple[str, str, float, str, int, int, int, bool]) -> float:
    name, variant, gap, policy, terrain_count, terrain, seed, shared = job
    warnings.simplefilter("ignore")
    truth = _terrains(terrain_count)[terrain]
    true = _noise(truth, variant)
    # Noise seed ``seed`` of terrain ``terrain``; ``shared``: the same draws on every terrain
    # (how tables 1-3 were made, which made the terrains' runs correlated).
    rng = np.random.default_rng(1000 + seed if shared else [1000 + seed, terrain])
    log = measure(truth, true, rng)
    log = log.without_speeds((log.t >= START) & (log.t < START + gap))
    assumed = SensorNoise(
        1.5 * true.pitch_std,
        1.5 * true.speed_std,
        None if true.pitch_rate_std is None else 1.5 * true.pitch_rate_std,
    )
    estimator = PAIR_ESTIMATORS.make(name, 1.0, assumed)
    if not isinstance(estimator, KalmanPairEstimator):
        raise SystemExit(f"{name} is not a Kalman pair estimator: it has no MAX_SPEED_GAP")
    # On the instance (ekf-map overrides the class's value) and on ekf-map's pitch-only twin,
    # itself a filter that would otherwise keep its class's value.
    twin = getattr(estimator, "guard", None)
    if policy in ("twin", "check+twin") and twin is None:
        return math.nan  # no twin: the same as "through"
    if policy in ("shipped", "one-row"):
        if policy == "one-row":
            estimator.SPEED_CHECK_ROWS = 1
        return _error(truth, log, gap, estimator.run(log))
    estimator.MAX_SPEED_GAP = 0.5 * gap if policy == "afresh" else math.inf
    if isinstance(twin, KalmanPairEstimator):
        twin.MAX_SPEED_GAP = math.inf if policy in ("through", "check") else 0.5 * gap
    for f in (estimator, twin):
        if isinstance(f, KalmanPairEstimator):
            f.SPEED_CHECK_GAP = 1.0 if policy.startswith("check") else math.inf
    return _error(truth, log, gap, estimator.run(log))


def _error(truth: PairTruth, log: PairLog, gap: float, est: PairEstimates) -> float:
    """RMS error [deg] of both wheels over the ``AFTER`` seconds after the speeds return."""
    after = (log.t >= START + gap) & (log.t < START + gap + AFTER)
    err = np.concatenate(
        [
            est.gamma_rear[after] - truth.gamma_rear[after],
            est.gamma_front[after] - truth.gamma_front[after],
        ]
    )
    return math.degrees(float(np.sqrt(np.mean(err**2))))


def training_parser(doc: str) -> argparse.ArgumentParser:
    """A study's parser with the options every training-terrain study takes: ``--terrains``,
    ``--seeds`` and ``--workers`` (its description is ``doc``'s first paragraph)."""
    parser = argparse.ArgumentParser(description=doc.split("\n\n")[0])
    parser.add_argument("--terrains", type=int, default=8, help="training terrains [8]")
    parser.add_argument("--seeds", type=int, default=2, help="noise seeds per terrain [2]")
    parser.add_argument("--workers", type=int, default=2, help="processes [2]")
    return parser


def main() -> None:
    parser = training_parser(__doc__)
    parser.add_argument(
        "--gaps", default=",".join(f"{g:g}" for g in GAPS), help="dropout lengths [s]"
    )
    parser.add_argument("--estimators", default=",".join(ESTIMATORS), help="pair estimators")
    parser.add_argument("--variants", default=",".join(VARIANTS), help="noise variants")
    parser.add_argument("--policies", default=",".join(POLICIES), help="policies (POLICIES)")
    parser.add_argument(
        "--shared-noise",
        action="store_true",
        help="the same noise draws on every terrain (as tables 1-3 and table 4's first run were "
        "made; by default each terrain has its own)",
    )
    args = parser.parse_args()
    if min(args.terrains, args.seeds, args.workers) < 1:
        parser.error("--terrains, --seeds and --workers must be at least 1")
    gaps = [float(g) for g in args.gaps.split(",")]
    names = args.estimators.split(",")
    variants = args.variants.split(",")
    policies = args.policies.split(",")
    if unknown := sorted(set(policies) - set(POLICIES)):
        parser.error(f"unknown policies {unknown}: choose from {', '.join(POLICIES)}")
    cells = [
        (name, variant, gap, policy)
        for variant in variants
        for gap in gaps
        for name in names
        for policy in policies
    ]
    runs = [(k, s) for k in range(args.terrains) for s in range(args.seeds)]
    jobs = [(*cell, args.terrains, k, s, args.shared_noise) for cell in cells for k, s in runs]
    with mp.Pool(args.workers) as pool:
        scores = pool.map(_score, jobs, chunksize=16)
    n = len(runs)
    table = {cell: np.array(scores[i * n : (i + 1) * n]) for i, cell in enumerate(cells)}
    print(
        f"RMS error [deg] of both wheels over the {AFTER:g} s after the speeds return; "
        f"{args.terrains} training terrains x {args.seeds} noise seeds, mean ± std (worst)\n"
    )
    print(f"| variant | speeds out for | estimator | {' | '.join(policies)} | better |")
    print("|---" * (len(policies) + 4) + "|")
    for variant in variants:
        for gap in gaps:
            for name in names:
                cells_ = {p: table[(name, variant, gap, p)] for p in policies}
                scored = {p: c for p, c in cells_.items() if np.all(np.isfinite(c))}
                better = min(scored, key=lambda p: float(scored[p].mean()))
                text = [
                    f"{c.mean():.2f} ± {c.std():.2f} ({c.max():.1f})" if p in scored else "—"
                    for p, c in cells_.items()
                ]
                print(f"| {variant} | {gap:g} s | {name} | {' | '.join(text)} | {better} |")


if __name__ == "__main__":
    main()
