"""Does a fresh start after a speed gap cost more when it starts k rows after the returning row?

    python scripts/start_row_study.py                       # ekf, gyro+paper, 6 s, 8x8 runs
    python scripts/start_row_study.py --estimators ekf,ekf-map --seeds 8 --gaps 6
    python scripts/start_row_study.py --check               # equality checks against the estimator

As ``scripts/speed_gap_study.py``: both speeds emptied from t = 20 s for D s, on the 8 training
terrains, noise drawn per terrain (``default_rng([1000 + seed, terrain])``), R at 150 %. A
fresh filter depends on nothing before its first row, so a start k rows after the returning
row r0 is a fresh estimator run on the log sliced from row r0 + k (``--check`` confirms this
against the estimator's own ``afresh`` restart, k = 1, and against a start from the
returning row, k = 0). The log is also cut at the end of the scored window (the filter is
causal). Every k is scored on the SAME rows:

* ``main``: [t_r + 0.5 s, t_r + 10 s) (t_r: the returning row's time);
* ``early``: [t_r + 0.5 s, t_r + 2 s);
* ``late``: [t_r + 2 s, t_r + 10 s);
* ``legacy``: [t_r, t_r + 10 s), rows before the start reporting the pitch as both angles,
  as the estimator does (what speed_gap_study.py scores: table 1 is k = 0, table 4 k = 1).

Prints, per estimator, variant, gap and window, mean ± std over runs for every k, and the
paired difference against k = 0 (mean ± standard error of the mean over runs, and how many
runs got worse).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
import multiprocessing as mp
import warnings

import numpy as np
from speed_gap_study import START, _noise  # scripts/speed_gap_study.py
from tune_pair_ekf import training_terrains  # scripts/tune_pair_ekf.py

from traction.estimation import PAIR_ESTIMATORS, SensorNoise
from traction.estimation.log import PairLog
from traction.sim.planar import PairTruth, measure

OFFSETS = (0, 1, 2, 3, 5, 10)
AFTER = 10.0
WINDOWS = {
    "main": (0.5, AFTER),
    "early": (0.5, 2.0),
    "late": (2.0, AFTER),
    "legacy": (0.0, AFTER),
    "from0.1": (0.1, AFTER),  # the earlier ad-hoc check's window (first 0.1 s unscored)
    "settle": (0.2, 0.5),  # after the k = 10 start, before "main"
}


@functools.lru_cache(maxsize=1)
def _terrains(count: int) -> list[PairTruth]:
    return training_terrains(count)


def _assumed(true: SensorNoise) -> SensorNoise:
    return SensorNoise(
        1.5 * true.pitch_std,
        1.5 * true.speed_std,
        None if true.pitch_rate_std is None else 1.5 * true.pitch_rate_std,
    )


def _slice(log: PairLog, rows: slice) -> PairLog:
    return dataclasses.replace(
        log,
        **{
            f.name: getattr(log, f.name)[rows]
            for f in dataclasses.fields(log)
            if getattr(log, f.name) is not None
        },
    )


def _setup(
    variant: str, gap: float, terrain: int, seed: int, terrains: int, shared: bool = False
) -> tuple[PairTruth, SensorNoise, PairLog, int, int]:
    """The truth, true noise and speed-gap log of one run, the returning row and the end of
    the scored span. ``shared``: noise from ``default_rng(1000 + seed)``, the same on every
    terrain (how tables 1-4 of docs/results/estimation-speed-gaps.md were made)."""
    truth = _terrains(terrains)[terrain]
    true = _noise(truth, variant)
    rng = np.random.default_rng(1000 + seed if shared else [1000 + seed, terrain])
    log = measure(truth, true, rng)
    log = log.without_speeds((log.t >= START) & (log.t < START + gap))
    r0 = int(np.searchsorted(log.t, START + gap))  # the returning row
    end = int(np.searchsorted(log.t, log.t[r0] + AFTER))
    return truth, true, log, r0, end


def fresh_estimates(
    name: str, assumed: SensorNoise, log: PairLog, start: int, end: int
) -> tuple[np.ndarray, np.ndarray]:
    """(γ1, γ2) [rad] on rows start..end-1 of a fresh estimator started at row ``start``."""
    est = PAIR_ESTIMATORS.make(name, 1.0, assumed).run(_slice(log, slice(start, end)))
    return est.gamma_rear, est.gamma_front


def _score(job: tuple[str, str, float, int, int, int, bool]) -> np.ndarray:
    """Scores [deg], shape (len(OFFSETS), len(WINDOWS))."""
    name, variant, gap, terrain, seed, terrains, shared = job
    warnings.simplefilter("ignore")
    truth, true, log, r0, end = _setup(variant, gap, terrain, seed, terrains, shared)
    assumed = _assumed(true)
    t = log.t[r0:end] - log.t[r0]
    g1_true, g2_true = truth.gamma_rear[r0:end], truth.gamma_front[r0:end]
    out = np.zeros((len(OFFSETS), len(WINDOWS)))
    for i, k in enumerate(OFFSETS):
        g1 = log.pitch[r0:end].copy()  # rows before the start report the pitch
        g2 = log.pitch[r0:end].copy()
        g1[k:], g2[k:] = fresh_estimates(name, assumed, log, r0 + k, end)
        for j, (a, b) in enumerate(WINDOWS.values()):
            w = (t >= a - 1e-9) & (t < b - 1e-9)
            err = np.concatenate([g1[w] - g1_true[w], g2[w] - g2_true[w]])
            out[i, j] = math.degrees(float(np.sqrt(np.mean(err**2))))
    return out


def check(name: str, variant: str, gap: float, terrain: int, seed: int, terrains: int) -> None:
    """The slicing against the estimator itself: k = 1 against its ``afresh`` restart (from
    the row after), k = 0 against a restart from the returning row itself."""
    from traction.estimation.kalman import KalmanPairEstimator

    _, true, log, r0, end = _setup(variant, gap, terrain, seed, terrains)
    assumed = _assumed(true)
    for k in (0, 1):
        est = PAIR_ESTIMATORS.make(name, 1.0, assumed)
        if not isinstance(est, KalmanPairEstimator):
            raise SystemExit(f"{name} is not a Kalman pair estimator")
        for f in (est, getattr(est, "guard", None)):
            if isinstance(f, KalmanPairEstimator):
                f.MAX_SPEED_GAP = 0.5 * gap
                f.SPEED_CHECK_GAP = math.inf
        if k == 0:
            est._start_from_next = est._start_afresh  # type: ignore[method-assign]  # from r0
        full = est.run(log)
        g1, g2 = fresh_estimates(name, assumed, log, r0 + k, end)
        d = max(
            float(np.max(np.abs(full.gamma_rear[r0 + k : end] - g1))),
            float(np.max(np.abs(full.gamma_front[r0 + k : end] - g2))),
        )
        print(
            f"check {name} {variant} {gap:g} s terrain {terrain} seed {seed} k={k}: "
            f"max |full - sliced| = {d:.3g} rad; restart row status {full.status[r0]}"
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--estimators", default="ekf")
    ap.add_argument("--variants", default="gyro,paper")
    ap.add_argument("--gaps", default="6")
    ap.add_argument("--terrains", type=int, default=8)
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--shared-noise", action="store_true", help="default_rng(1000 + seed)")
    ap.add_argument("--first-seed", type=int, default=0)
    ap.add_argument("--check", action="store_true", help="only the equality checks")
    ap.add_argument("--dump", help="save all scores to this .npz")
    args = ap.parse_args()
    names = args.estimators.split(",")
    variants = args.variants.split(",")
    gaps = [float(g) for g in args.gaps.split(",")]
    if args.check:
        for name in names:
            for variant in variants:
                for terrain, seed in ((0, 0), (3, 1)):
                    check(name, variant, gaps[0], terrain, seed, args.terrains)
        return
    cells = [(n, v, g) for n in names for v in variants for g in gaps]
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    runs = [(k, s) for k in range(args.terrains) for s in seeds]
    jobs = [(*c, k, s, args.terrains, args.shared_noise) for c in cells for k, s in runs]
    with mp.Pool(args.workers) as pool:
        scores = pool.map(_score, jobs, chunksize=4)
    n = len(runs)
    table = {c: np.array(scores[i * n : (i + 1) * n]) for i, c in enumerate(cells)}
    if args.dump:
        np.savez(args.dump, **{"|".join(map(str, c)): a for c, a in table.items()})
    print(
        f"{'shared' if args.shared_noise else 'per-terrain'} noise; "
        f"{args.terrains} terrains x {args.seeds} seeds = {n} runs per cell; RMS [deg] of "
        "both wheels; diff = paired (k - k0), mean ± s.e.m., worse = runs with diff > 0\n"
    )
    for c, arr in table.items():
        for j, wname in enumerate(WINDOWS):
            a, b = WINDOWS[wname]
            print(f"## {c[0]} {c[1]} {c[2]:g} s, window {wname} [{a:g}, {b:g}) s after return")
            print("| k | mean ± std | diff vs k=0 (± sem) | worse |")
            print("|---|---|---|---|")
            base = arr[:, 0, j]
            for i, k in enumerate(OFFSETS):
                x = arr[:, i, j]
                d = x - base
                print(
                    f"| {k} | {x.mean():.3f} ± {x.std(ddof=1):.3f} | "
                    f"{d.mean():+.3f} ± {d.std(ddof=1) / math.sqrt(len(d)):.3f} | "
                    f"{int((d > 0).sum())}/{len(d)} |"
                )
            print()


if __name__ == "__main__":
    main()
