"""How far is ``ekf`` from the best causal estimate its own model allows? A particle filter.

    python scripts/particle_bound.py      # writes docs/results/estimation-particle-bound.md
    python scripts/particle_bound.py --seeds 2 --particles 2000 20000 -o /tmp/b.md

``ekf`` is an approximation twice over: it linearises (with a two-component sign mixture for
the front wheel's sign ambiguity), and its model (a curvature random walk per wheel, the
rigidity constraint, the chord rule, the terrain memory) is itself a choice. This study
separates the two. A bootstrap particle filter runs **exactly ``ekf``'s model**: the same
midpoint propagation, the same process noise (sampled per particle, with the angle-curvature
correlation), the same measurement and pseudo-measurement variances, the same initial spread
and the same terrain-memory readings (the mixture's mean and variance stored against odometry,
inflated as ``ekf`` does). As the number of particles grows it converges to the exact Bayesian
filter of that model: the lowest mean-square error any causal estimator *with this model* can
reach. If it does no better than ``ekf``, then ``ekf``'s inference is not what limits it, and
only a different model or more information (a gyro) can help.

Two *oracle* rows give both filters the true rear angle and curvature at every step (``ekf``
as a memory reading of negligible variance, as in ``front_error_anatomy.py``; the particles by
setting them): the front error left is then the pitch and speeds' limit.

Benchmark terrain and paper noise (``paper-planar``), RMS after the 5 s transient, in degrees.
The particle filter costs tens of milliseconds per step (the table gives its seconds per
seed); it is a diagnostic, not an estimator.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing as mp
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from traction.bench import command_line, mean_std, publish
from traction.bench.estimation import load_planar_scenario
from traction.estimation import ContactEKF, SensorNoise
from traction.estimation.log import PairLog
from traction.estimation.memory import TerrainMemory
from traction.sim.planar import PairTruth, measure

sys.path.insert(0, str(Path(__file__).resolve().parent))
from front_error_anatomy import RearOracle

_A, _V1, _V2, _G1, _G2, _K1, _K2 = range(7)


@dataclass(frozen=True)
class Run:
    """One row's result on one seed."""

    label: str
    seed: int
    rear_deg: float
    front_deg: float
    seconds: float
    resamples: int
    steps: int


def particle_filter(
    log: PairLog,
    model: ContactEKF,
    particles: int,
    rng: np.random.Generator,
    rear_truth: tuple[np.ndarray, np.ndarray] | None = None,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Posterior-mean contact angles [rad] of a bootstrap particle filter on ``model``'s state
    space model, and how often it resampled.

    Args:
        log: The measurements (no dropouts, no pitch rate).
        model: The ``ContactEKF`` whose settings define the model.
        particles: Number of particles.
        rng: Randomness for the particles.
        rear_truth: The true rear angle [rad] and curvature [1/m] per sample (the oracle),
            or None.
    """
    n, l = particles, model.wheelbase
    noise = model.noise
    sa2, sv2 = noise.pitch_std**2, noise.speed_std**2
    rig2 = model.rigidity_std**2
    chord2 = None if model.chord_std is None else model.chord_std**2
    lag = model.odometry_std * l
    inflation = model.memory_inflation
    memory = TerrainMemory(model.memory.cell)
    t, pitch, v_rear, v_front = log.t, log.pitch, log.v_rear, log.v_front
    X = np.empty((7, n))
    X[_A] = pitch[0] + rng.normal(0.0, noise.pitch_std, n)
    X[_V1] = v_rear[0] + rng.normal(0.0, noise.speed_std, n)
    X[_V2] = v_front[0] + rng.normal(0.0, noise.speed_std, n)
    X[_G1] = pitch[0] + rng.normal(0.0, model.initial_angle_std, n)
    X[_G2] = pitch[0] + rng.normal(0.0, model.initial_angle_std, n)
    X[_K1] = rng.normal(0.0, 1.0, n)
    X[_K2] = rng.normal(0.0, 1.0, n)
    w = np.full(n, 1.0 / n)
    rear, front = np.empty(len(t)), np.empty(len(t))
    x_rear = 0.0
    resamples = 0
    for i in range(len(t)):
        if i > 0:
            dt = float(t[i] - t[i - 1])
            a, v1, v2, g1, g2, k1, k2 = X
            h = 0.5 * dt
            am = a + h * (v2 * np.sin(g2 - a) - v1 * np.sin(g1 - a)) / l
            g1m, g2m = g1 + h * k1 * v1, g2 + h * k2 * v2
            a_next = a + dt * (v2 * np.sin(g2m - am) - v1 * np.sin(g1m - am)) / l
            X = np.array([a_next, v1, v2, g1 + dt * k1 * v1, g2 + dt * k2 * v2, k1, k2])
            X[_A] += rng.normal(0.0, math.sqrt(model.pitch_psd * dt), n)
            X[_V1] += rng.normal(0.0, math.sqrt(model.speed_psd * dt), n)
            X[_V2] += rng.normal(0.0, math.sqrt(model.speed_psd * dt), n)
            q = model.curvature_psd
            for g, k, v in ((_G1, _K1, v1), (_G2, _K2, v2)):
                ds = np.abs(v) * dt
                q_gg = q * ds**3 / 3.0 + model.angle_psd * ds
                q_gk = np.where(v >= 0, q, -q) * ds**2 / 2.0
                q_kk = q * ds
                c_kk = np.sqrt(q_kk)  # Cholesky factor of the 2x2 block, per particle
                c_gk = q_gk / np.maximum(c_kk, 1e-300)
                c_gg = np.sqrt(np.maximum(q_gg - c_gk**2, 0.0))
                e1, e2 = rng.standard_normal(n), rng.standard_normal(n)
                X[k] += c_kk * e1
                X[g] += c_gk * e1 + c_gg * e2
            x_rear += dt * float(w @ (X[_V1] * np.cos(X[_G1])))  # ekf's odometry, same rule
        if rear_truth is not None:
            X[_G1], X[_K1] = rear_truth[0][i], rear_truth[1][i]
        a, v1, v2, g1, g2, k1, k2 = X
        ll = -0.5 * (
            (pitch[i] - a) ** 2 / sa2
            + (v_rear[i] - v1) ** 2 / sv2
            + (v_front[i] - v2) ** 2 / sv2
            + (v1 * np.cos(g1 - a) - v2 * np.cos(g2 - a)) ** 2 / rig2
        )
        if chord2 is not None:
            ll -= 0.5 * (-a + 0.5 * (g1 + g2) + l * (k1 - k2) / 12.0) ** 2 / chord2
        if rear_truth is None:
            # ekf's terrain-memory readings, read at the mean prior pitch's front position.
            x_front = x_rear + l * math.cos(float(w @ a))
            for wheel, pos, g, k in ((0, x_rear, _G1, _K1), (1, x_front, _G2, _K2)):
                seen = memory.read(wheel, pos)
                if seen is not None:
                    gamma, gvar, kappa, kvar = seen
                    gvar = inflation * gvar + (kappa * lag) ** 2
                    ll -= 0.5 * (
                        (X[g] - gamma) ** 2 / gvar + (X[k] - kappa) ** 2 / (inflation * kvar)
                    )
        logw = np.log(np.maximum(w, 1e-300)) + ll
        w = np.exp(logw - logw.max())
        w /= w.sum()
        mean = X @ w
        rear[i], front[i] = mean[_G1], mean[_G2]
        if rear_truth is None:
            var = ((X - mean[:, None]) ** 2) @ w
            x_front = x_rear + l * math.cos(float(mean[_A]))
            for wheel, pos, g, k in ((0, x_rear, _G1, _K1), (1, x_front, _G2, _K2)):
                memory.write(
                    wheel, pos, float(mean[g]), float(var[g]), float(mean[k]), float(var[k])
                )
        if 1.0 / float(w @ w) < n / 2:  # systematic resampling at half the sample size
            positions = (rng.random() + np.arange(n)) / n
            X = X[:, np.minimum(np.searchsorted(np.cumsum(w), positions), n - 1)]
            w = np.full(n, 1.0 / n)
            resamples += 1
    return rear, front, resamples


def run_one(job: tuple[str, int, int]) -> Run:
    """One (row, particles or 0 for ekf, seed)."""
    label, particles, seed = job
    sc = load_planar_scenario()
    truth: PairTruth = sc.truth()
    true: SensorNoise = sc.true_noise(truth, "paper")
    assumed = true.scaled(sc.noise.r_factor)
    log = measure(truth, true, np.random.default_rng(seed))
    l = sc.vehicle.wheelbase
    oracle = label.startswith("oracle")
    # The particle filter's model has seven states: the speeds equally scaled, as in the log.
    params: dict[str, object] = {"speed_scale_std": None}
    if "without the chord" in label:
        params["chord_std"] = None
    start = time.perf_counter()
    resamples = 0
    if particles == 0:
        est = (
            RearOracle(l, assumed, truth, **params)
            if oracle
            else ContactEKF(l, assumed, speed_scale_std=None)
        )
        result = est.run(log)
        rear, front = result.gamma_rear, result.gamma_front
    else:
        dt = float(truth.t[1] - truth.t[0])
        kappa = np.gradient(truth.gamma_rear, dt) / np.maximum(np.abs(truth.v_rear), 1e-9)
        model = ContactEKF(l, assumed, **params)  # type: ignore[arg-type]
        rear, front, resamples = particle_filter(
            log,
            model,
            particles,
            np.random.default_rng(10_000 + seed),
            (truth.gamma_rear, kappa) if oracle else None,
        )
    seconds = time.perf_counter() - start
    keep = truth.t >= truth.t[0] + sc.sampling.transient

    def rms(err: np.ndarray) -> float:
        return math.degrees(float(np.sqrt(np.mean(err[keep] ** 2))))

    return Run(
        label,
        seed,
        rms(rear - truth.gamma_rear),
        rms(front - truth.gamma_front),
        seconds,
        resamples,
        len(log.t),
    )


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--particles", type=int, nargs="+", default=[5000, 20000, 50000, 200000])
    ap.add_argument(
        "--oracle-particles", type=int, default=50000, help="particles of the oracle rows"
    )
    ap.add_argument("--workers", "-j", type=int, default=2)
    ap.add_argument(
        "--output", "-o", type=Path, default=Path("docs/results/estimation-particle-bound.md")
    )
    args = ap.parse_args()
    if args.seeds < 2 or min(args.particles) < 100:
        ap.error("--seeds must be at least 2 and --particles at least 100")
    top = args.oracle_particles
    rows: list[tuple[str, int]] = [("ekf (default)", 0)]
    rows += [(f"particle filter, ekf's model, {n:,} particles", n) for n in args.particles]
    rows += [
        ("oracle: ekf given the true rear angle", 0),
        (f"oracle: particle filter given the true rear angle, {top:,} particles", top),
        ("oracle: ekf given the true rear angle, without the chord rule", 0),
        (
            f"oracle: particle filter given the true rear angle, without the chord rule, "
            f"{top:,} particles",
            top,
        ),
    ]
    jobs = [(label, n, seed) for label, n in rows for seed in range(args.seeds)]
    jobs.sort(key=lambda j: -j[1])  # longest first, for the pool
    with mp.Pool(args.workers) as pool:
        runs = pool.map(run_one, jobs, chunksize=1)
    lines = [
        "# The best causal estimate under `ekf`'s own model: a particle filter",
        "",
        "Produced by:",
        "",
        "```",
        command_line(),
        "```",
        "",
        f"Benchmark terrain and paper noise (`paper-planar`), {args.seeds} seeds (the same "
        "noise for every row of a seed), RMS after the 5 s transient. The particle filter runs "
        "`ekf`'s model exactly (see the script's docstring); as its particle count grows it "
        "approaches the exact Bayesian filter of that model.",
        "",
        "| estimator | rear RMS [deg] | front RMS [deg] | s per seed | resampled, % of steps |",
        "|---|---|---|---|---|",
    ]
    for label, _ in rows:
        mine = sorted((r for r in runs if r.label == label), key=lambda r: r.seed)
        secs = float(np.median([r.seconds for r in mine]))
        share = (
            f"{100.0 * float(np.mean([r.resamples / r.steps for r in mine])):.0f}"
            if "particle" in label
            else "–"
        )
        lines.append(
            f"| {label} | {mean_std([r.rear_deg for r in mine])} "
            f"| {mean_std([r.front_deg for r in mine])} | {secs:.1f} | {share} |"
        )
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
