"""A wheel slipping for a while: how much does it cost the pair filters, and for how long?

    python scripts/slip_episodes.py     # writes docs/results/estimation-slip.md
    python scripts/slip_episodes.py --seeds 3 -o /tmp/s.md

A driven wheel that slips turns faster than its centre moves, so its encoder reads high; the
filters take an encoder's speed as the wheel centre's (Eq. 1 and 2). Where the slip lasts
longer than a spike, the outlier gate (5σ, a 0.5 s hold) cannot leave it out, and the
rigidity constraint explains the extra speed with the angles. This drives the benchmark's
terrain and pair (``paper-planar``: l = 1 m, 0.2 m/s, 50 Hz, 60 s) and makes one wheel's
speed reading ``factor`` times the truth for ``duration`` seconds from t = 20 s
(:data:`EPISODES`), with three sensor sets (:data:`NOISES`): the benchmark's paper noise
(σα = 3°, σv = 10 % of the front-speed range, 0.0015 m/s), the tests' noise (σα = 3°,
σv = 0.002 m/s) and the same with a gyro (σα̇ = 0.01 rad/s); R at 150 % of the noise, as in
the benchmark.
Each filter runs with the front speed's scale learned (the default) and without
(``speed_scale_std=None``): a learned scale can take a slip in for good; ``ekf`` also with
its slip test (``slip_test=True``, :mod:`traction.estimation.slip`).

Per cell: the front and rear RMS error [deg] over windows after the slip starts (mean over
seeds), and the learned scale at the end (mean over seeds). A row without slip is the
reference.
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
import warnings
from dataclasses import dataclass

import numpy as np

from traction.bench import command_line, markdown_header, publish, study_arguments
from traction.bench.estimation import load_planar_scenario
from traction.estimation import PAIR_ESTIMATORS, SensorNoise
from traction.estimation.kalman import KalmanPairEstimator
from traction.sim.planar import PairTruth, measure


@dataclass(frozen=True)
class Episode:
    """One wheel's speed reading ``factor`` times the truth for ``duration`` [s] from
    :data:`SLIP_START`; ``wheel`` is ``"front"`` or ``"rear"``."""

    label: str
    wheel: str
    factor: float
    duration: float


#: When the slip starts [s].
SLIP_START = 20.0
EPISODES = (
    Episode("no slip", "front", 1.0, 0.0),
    Episode("front +5 % for 2 s", "front", 1.05, 2.0),
    Episode("front +10 % for 2 s", "front", 1.10, 2.0),
    Episode("front +20 % for 0.5 s", "front", 1.20, 0.5),
    Episode("rear +10 % for 2 s", "rear", 1.10, 2.0),
)
#: label: (registered name, settings).
CONFIGS: dict[str, tuple[str, dict[str, object]]] = {
    "ekf": ("ekf", {}),
    "ekf/no-scale": ("ekf", {"speed_scale_std": None}),
    "ekf/slip-test": ("ekf", {"slip_test": True}),
    "ekf-map": ("ekf-map", {}),
    "ekf-map/no-scale": ("ekf-map", {"speed_scale_std": None}),
}
NOISES = ("paper", "sv 0.002", "sv 0.002 + gyro")
#: RMS windows [s], from the slip's start.
WINDOWS = ((20.0, 27.0), (27.0, 40.0), (40.0, 60.0))


def _noise(truth: PairTruth, label: str) -> SensorNoise:
    pitch = math.radians(3.0)
    if label == "paper":
        return SensorNoise(pitch, 0.1 * float(np.ptp(truth.v_front)))
    return SensorNoise(pitch, 0.002, 0.01 if label.endswith("gyro") else None)


def _run(job: tuple[int, str, str, int]) -> list[float]:
    """Per window rear and front RMS [deg], then the learned scale (NaN: not learned)."""
    episode_index, noise_label, label, seed = job
    warnings.simplefilter("ignore")
    episode = EPISODES[episode_index]
    truth = load_planar_scenario().truth()
    noise = _noise(truth, noise_label)
    log = measure(truth, noise, np.random.default_rng(seed))
    column = "v_front" if episode.wheel == "front" else "v_rear"
    speeds = getattr(log, column).copy()
    slipping = (log.t >= SLIP_START) & (log.t < SLIP_START + episode.duration)
    speeds[slipping] *= episode.factor
    log = dataclasses.replace(log, **{column: speeds})
    name, params = CONFIGS[label]
    est = PAIR_ESTIMATORS.make(name, 1.0, noise.scaled(1.5), **params)
    out = est.run(log)
    scores: list[float] = []
    for start, end in WINDOWS:
        keep = (log.t >= start) & (log.t < end)
        for estimate, true in (
            (out.gamma_rear, truth.gamma_rear),
            (out.gamma_front, truth.gamma_front),
        ):
            scores.append(math.degrees(math.sqrt(float(np.mean((estimate - true)[keep] ** 2)))))
    learned = est.speed_scale() if isinstance(est, KalmanPairEstimator) else None
    scores.append(math.nan if learned is None else learned[0])
    return scores


def main() -> None:
    args = study_arguments(__doc__, 10, "docs/results/estimation-slip.md")
    cells = [(e, n, c) for n in NOISES for e in range(len(EPISODES)) for c in CONFIGS]
    jobs = [(*cell, seed) for cell in cells for seed in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        scores = pool.map(_run, jobs, chunksize=2)
    lines = markdown_header("A wheel slipping for a while (benchmark terrain)", command_line())
    windows = " | ".join(f"{a - SLIP_START:g}–{b - SLIP_START:g} s after" for a, b in WINDOWS)
    lines += [
        f"Benchmark terrain and pair, 60 s; one wheel's speed reading too high from t = "
        f"{SLIP_START:g} s (see the script's docstring); {args.seeds} seeds; estimator "
        "defaults, and the same without the learned speed scale. RMS error [deg] over each "
        "window from the slip's start, rear / front, mean over seeds; *scale*: the learned "
        "front/rear scale at the end (mean over seeds).",
        "",
        f"| noise | slip | estimator | {windows} | scale |",
        "|---|---|---|" + "---|" * len(WINDOWS) + "---|",
    ]
    n = args.seeds
    for i, (episode_index, noise_label, label) in enumerate(cells):
        a = np.array(scores[i * n : (i + 1) * n])
        mean = a.mean(axis=0)
        spans = " | ".join(
            f"{mean[2 * w]:.2f} / {mean[2 * w + 1]:.2f}" for w in range(len(WINDOWS))
        )
        scale = "–" if math.isnan(mean[-1]) else f"{mean[-1]:.4f}"
        lines.append(
            f"| {noise_label} | {EPISODES[episode_index].label} | {label} | {spans} | {scale} |"
        )
    publish(lines, args.output)


if __name__ == "__main__":
    main()
