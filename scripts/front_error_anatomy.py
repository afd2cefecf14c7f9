"""Where does the online front-wheel error come from? Systematic lag against noise.

    python scripts/front_error_anatomy.py     # writes docs/results/estimation-front-error.md
    python scripts/front_error_anatomy.py --seeds 4 -o /tmp/a.md

On the benchmark's terrain with the paper's noise (``paper-planar``, R = 150 % of the true
noise), every seed sees the same ground, so the error of an estimator splits exactly into

* a **systematic** part, the error averaged over seeds at each instant (what the estimator does
  to this terrain whatever the noise: lag, the prior's extrapolation, a mirror lock common to
  all seeds), and
* a **random** part, the rest (what the noise does),

with total² = systematic² + random² (RMS over the samples after the transient, pooled over
seeds). The systematic part is then regressed on the true front angle's rate and acceleration,
``b(t) ≈ −τ γ̇2(t) − c γ̈2(t)``: τ [s] is the estimator's effective lag, and the share of the
systematic part that this explains is reported.

The estimators run at their defaults, and ``ekf`` also with its terrain prior's
``curvature_psd`` scaled (a faster or slower filter), to show the trade-off between the two
parts. Two *oracle* rows, which are not estimators, give ``ekf`` the true rear contact angle and
curvature at every step (as a terrain-memory reading of negligible variance): what is left of
the front error then cannot be blamed on the rear wheel. This is a diagnosis on the benchmark
terrain, not a tuning: the defaults stay those chosen on the training terrains.
"""

from __future__ import annotations

import math
import multiprocessing as mp
from typing import Any

import numpy as np

from traction.bench import command_line, markdown_header, publish, study_arguments
from traction.bench.estimation import load_planar_scenario
from traction.estimation import (
    PAIR_ESTIMATORS,
    ContactEKF,
    PairEstimate,
    PairEstimator,
    PairMeasurement,
    SensorNoise,
    rts_smooth,
)
from traction.estimation import ekf as ekf_module
from traction.sim.planar import PairTruth, measure

#: Row label -> (registry name or ORACLE, parameters, smoothed?).
ORACLE = "ekf given the true rear angle"
ROWS: dict[str, tuple[str, dict[str, object], bool]] = {
    "ekf (default, curvature_psd 1.5)": ("ekf", {}, False),
    "ekf, curvature_psd 0.375 (slower)": ("ekf", {"curvature_psd": 0.375}, False),
    "ekf, curvature_psd 6 (faster)": ("ekf", {"curvature_psd": 6.0}, False),
    "ekf, curvature_psd 24 (faster still)": ("ekf", {"curvature_psd": 24.0}, False),
    "ekf, one hypothesis": ("ekf", {"sign_hypotheses": False}, False),
    "ekf-map (default)": ("ekf-map", {}, False),
    "ekf + RTS smoother (offline)": ("ekf", {}, True),
    "oracle: ekf given the true rear angle": (ORACLE, {}, False),
    "oracle: the same without the chord rule": (ORACLE, {"chord_std": None}, False),
}


class RearOracle(ContactEKF):
    """``ekf`` told the true rear contact angle and curvature at every step (a diagnostic, not
    an estimator: it reads the truth). It uses ``ContactEKF``'s terrain-memory hook, replacing
    the rear wheel's remembered reading by the truth with negligible variance.

    Args:
        truth: The true trajectory, sampled at the log's time stamps.
        kwargs: ``ContactEKF`` settings.
    """

    def __init__(self, wheelbase: float, noise: SensorNoise, truth: PairTruth, **kwargs: Any):
        super().__init__(wheelbase, noise, **kwargs)
        dt = float(truth.t[1] - truth.t[0])
        self._truth_t0, self._truth_dt = float(truth.t[0]), dt
        self._gamma = truth.gamma_rear
        self._kappa = np.gradient(truth.gamma_rear, dt) / np.maximum(np.abs(truth.v_rear), 1e-9)
        self._index = 0

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        self._index = round((measurement.t - self._truth_t0) / self._truth_dt)
        return super().step(measurement)

    def _memory_readings(self, pitch: float, angle_rear: float, angle_front: float) -> list[Any]:
        rear, kappa = ekf_module._G1, ekf_module._K1
        readings = super()._memory_readings(pitch, angle_rear, angle_front)
        out = [r for r in readings if r[0] != rear]
        i = self._index
        out.append((rear, kappa, float(self._gamma[i]), 1e-10, float(self._kappa[i]), 1e-8))
        return out


def run_one(job: tuple[str, int]) -> tuple[str, int, np.ndarray, np.ndarray]:
    """(row, seed, front error [rad], rear error [rad]) after the transient."""
    label, seed = job
    name, params, smooth = ROWS[label]
    sc = load_planar_scenario()
    truth = sc.truth()
    true = sc.true_noise(truth, "paper")
    log = measure(truth, true, np.random.default_rng(seed))
    assumed = true.scaled(sc.noise.r_factor)
    if name == ORACLE:
        est: PairEstimator = RearOracle(sc.vehicle.wheelbase, assumed, truth, **params)
    else:
        est = PAIR_ESTIMATORS.make(name, sc.vehicle.wheelbase, assumed, **params)
    result = rts_smooth(est, log) if smooth else est.run(log)
    keep = truth.t >= truth.t[0] + sc.sampling.transient
    return (
        label,
        seed,
        (result.gamma_front - truth.gamma_front)[keep],
        (result.gamma_rear - truth.gamma_rear)[keep],
    )


def anatomy(errors: np.ndarray, rate: np.ndarray, accel: np.ndarray) -> dict[str, float]:
    """Split errors (seeds × samples, [rad]) into systematic and random parts; fit the lag.

    Args:
        errors: Estimate minus truth, one row per seed, in [rad].
        rate: True angle rate at the same samples, in [rad/s].
        accel: True angle acceleration, in [rad/s²].

    Returns:
        ``total``, ``systematic``, ``random`` RMS in [rad], ``lag`` τ in [s] and
        ``explained``, the fraction of the systematic mean square the lag fit removes.
    """
    bias = errors.mean(axis=0)
    total = float(np.sqrt(np.mean(errors**2)))
    systematic = float(np.sqrt(np.mean(bias**2)))
    random = float(np.sqrt(np.mean((errors - bias) ** 2)))
    design = np.column_stack([-rate, -accel])
    coef, *_ = np.linalg.lstsq(design, bias, rcond=None)
    resid = bias - design @ coef
    explained = 1.0 - float(np.mean(resid**2) / np.mean(bias**2)) if systematic > 0 else 0.0
    return {
        "total": total,
        "systematic": systematic,
        "random": random,
        "lag": float(coef[0]),
        "explained": explained,
    }


def main() -> None:
    args = study_arguments(__doc__, seeds=20, output="docs/results/estimation-front-error.md")
    jobs = [(label, s) for label in ROWS for s in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    sc = load_planar_scenario()
    truth = sc.truth()
    keep = truth.t >= truth.t[0] + sc.sampling.transient
    dt = float(truth.t[1] - truth.t[0])
    rates = {}
    for wheel, gamma in (("front", truth.gamma_front), ("rear", truth.gamma_rear)):
        rate = np.gradient(gamma, dt)
        rates[wheel] = (rate[keep], np.gradient(rate, dt)[keep])
    command = command_line()
    lines = [
        *markdown_header(
            "Anatomy of the online front-wheel error (benchmark, paper noise)", command
        ),
        f"Terrain, vehicle and noise of the benchmark's paper variant (`{sc.name}`, see "
        f"estimation.md), {args.seeds} seeds. total² = systematic² + random² (see the script's "
        "docstring): *systematic* is the error common to all seeds at each instant, *random* the "
        "rest. *Lag* τ and *explained* come from fitting the systematic part with "
        "−τ γ̇ − c γ̈ of the true angle. RMS in degrees, after the 5 s transient.",
        "",
        "| estimator | front total | front systematic | front random | front lag τ [s] "
        "| lag fit explains | rear total | rear systematic | rear random |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for label in ROWS:
        rows = sorted((r for r in results if r[0] == label), key=lambda r: r[1])
        front = anatomy(np.array([r[2] for r in rows]), *rates["front"])
        rear = anatomy(np.array([r[3] for r in rows]), *rates["rear"])
        lines.append(
            f"| {label} | {math.degrees(front['total']):.2f} "
            f"| {math.degrees(front['systematic']):.2f} | {math.degrees(front['random']):.2f} "
            f"| {front['lag']:.2f} | {100 * front['explained']:.0f} % "
            f"| {math.degrees(rear['total']):.2f} | {math.degrees(rear['systematic']):.2f} "
            f"| {math.degrees(rear['random']):.2f} |"
        )
    # The chord rule's model error along the true trajectory (ContactEKF's cubic rule).
    k_rear = np.gradient(truth.gamma_rear, dt) / np.maximum(np.abs(truth.v_rear), 1e-9)
    k_front = np.gradient(truth.gamma_front, dt) / np.maximum(np.abs(truth.v_front), 1e-9)
    l = sc.vehicle.wheelbase
    chord = truth.pitch - (
        0.5 * (truth.gamma_rear + truth.gamma_front) + l * (k_rear - k_front) / 12.0
    )
    lines += [
        "",
        "The chord rule's exact residual α − [(γ1 + γ2)/2 + l (κ1 − κ2)/12] along the true "
        f"trajectory: {math.degrees(float(np.sqrt(np.mean(chord[keep] ** 2)))):.2f}° RMS, "
        f"{math.degrees(float(np.max(np.abs(chord[keep])))):.2f}° at worst.",
        "",
    ]
    publish(lines, args.output)


if __name__ == "__main__":
    main()
