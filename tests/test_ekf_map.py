"""The terrain-map EKF: its prior, its geometry and Jacobians, the sliding window, the guard."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.integrate import quad

from traction.bench.estimation import load_planar_scenario
from traction.errors import ConfigError
from traction.estimation import (
    EstimateStatus,
    PairLog,
    PairMeasurement,
    SensorNoise,
    TerrainMapEKF,
    rts_smooth,
)
from traction.estimation.ekf_map import _phi, _qbar, bridge_coefficients
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import Sines

from .conftest import NOISE, without_pitch_rate


@pytest.mark.parametrize("order", [3, 4, 5])
def test_prior_covariance_is_the_integral_of_the_transition(order: int) -> None:
    """Q(d) = ∫₀ᵈ Φ(s) e eᵀ Φ(s)ᵀ ds for the order-fold integrated white noise."""
    d = 0.37
    e = np.zeros(order)
    e[-1] = 1.0
    num = np.empty((order, order))
    for i in range(order):
        for j in range(order):

            def integrand(s: float, i: int = i, j: int = j) -> float:
                g = _phi(s, order) @ e
                return float(g[i] * g[j])

            num[i, j] = quad(integrand, 0, d)[0]
    np.testing.assert_allclose(_qbar(d, order), num, rtol=1e-10, atol=1e-14)


@pytest.mark.parametrize("order", [3, 4])
def test_bridge_interpolates_polynomials_exactly(order: int) -> None:
    """The bridge mean is the two-point Hermite interpolant: exact up to degree 2m − 1."""
    rng = np.random.default_rng(1)
    coef = rng.normal(size=2 * order)
    poly = np.polynomial.Polynomial(coef)

    def node(u: float) -> np.ndarray:
        return np.array([poly.deriv(k)(u) if k else poly(u) for k in range(order)])

    h = 0.5
    for tau in (0.0, 0.1, 0.25, 0.4999, h):
        A, B = bridge_coefficients(tau, h, order)
        np.testing.assert_allclose(A @ node(0.0) + B @ node(h), node(tau), atol=1e-10)


def _on_truth(est: TerrainMapEKF, profile: Sines, r: float, x0: float) -> np.ndarray:
    """A state whose map is the exact wheel-centre path (its derivatives at the nodes)."""
    pair = PlanarPair(profile, 1.0, r)
    x = np.zeros((est.dim, 1))
    x[0, 0], x[1, 0] = x0, 0.2
    est._first = math.floor(x0 / est.h) - 1
    us = np.linspace(x0 - 2.0, x0 + 3.0, 20001)
    cx, cy = pair.centre(us)[0].T
    for j in range(est._first, est._first + est.n_nodes):
        xj = j * est.h
        # derivatives of y(x) along the centre path by local polynomial fit
        sel = np.abs(cx - xj) < 0.05
        fit = np.polynomial.Polynomial.fit(cx[sel] - xj, cy[sel], 7).convert()
        for k in range(est.order):
            x[est._slot(j) + k, 0] = fit.deriv(k)(0.0) if k else fit(0.0)
    return x


def test_geometry_matches_the_exact_planar_pair() -> None:
    profile = Sines.of([0.165, 0.055, 0.022], [6.0, 2.9, 1.6], [0.0, 1.0, 2.5])
    pair = PlanarPair(profile, 1.0, 0.1)
    truth = pair.trajectory(np.arange(0.0, 20.0, 0.5), 0.2)
    est = TerrainMapEKF(1.0, NOISE, order=4, node_spacing=0.125)
    for k in range(0, len(truth.t), 5):
        x1 = float(truth.rear_centre[k, 0])
        x = _on_truth(est, profile, 0.1, x1)
        est._alpha = 0.0
        geo = est.geometry(x)
        assert geo.alpha == pytest.approx(truth.pitch[k], abs=1e-5)
        assert geo.gamma_rear == pytest.approx(truth.gamma_rear[k], abs=1e-4)
        assert geo.gamma_front == pytest.approx(truth.gamma_front[k], abs=1e-4)


def test_geometry_gradients_match_finite_differences() -> None:
    profile = Sines.of([0.165, 0.055, 0.022], [6.0, 2.9, 1.6], [0.0, 1.0, 2.5])
    est = TerrainMapEKF(1.0, NOISE)
    x = _on_truth(est, profile, 0.1, 1.37)
    rng = np.random.default_rng(2)
    x[2:] += 0.01 * rng.normal(size=(est.dim - 2, 1))
    geo = est.geometry(x)
    for name, grad in (
        ("alpha", geo.d_alpha),
        ("gamma_rear", geo.d_gamma_rear),
        ("gamma_front", geo.d_gamma_front),
    ):
        num = np.empty(est.dim)
        for i in range(est.dim):
            d = np.zeros((est.dim, 1))
            d[i] = 1e-6
            est._alpha = geo.alpha
            plus = getattr(est.geometry(x + d), name)
            est._alpha = geo.alpha
            minus = getattr(est.geometry(x - d), name)
            num[i] = (plus - minus) / 2e-6
        # the bridge table is sampled every h/4096: position derivatives are exact to that
        np.testing.assert_allclose(grad, num, atol=2e-3 * np.abs(grad).max(), err_msg=name)


def test_window_slides_by_the_prior_both_ways() -> None:
    """Driving forward then back: each slide predicts the new node from its neighbour."""
    est = TerrainMapEKF(1.0, NOISE)
    est.reset()
    kf = est.start_filter(_measurement(0.0, 0.05, 0.2))
    est._kf = kf
    start = est._first
    for _ in range(400):  # 0.2 m/s for 8 s: 1.6 m, several node spacings
        est.predict(kf, 0.02)
    assert est._first > start
    P = kf.P
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    assert np.linalg.eigvalsh(P).min() > -1e-12
    # the front-most node is the prior's prediction from its neighbour
    j = est._first + est.n_nodes - 1
    a, b = est._slot(j - 1), est._slot(j)
    m = est.order
    np.testing.assert_allclose(kf.x[b : b + m, 0], est._phi_fwd @ kf.x[a : a + m, 0], atol=1e-12)
    kf.x[1, 0] = -0.2
    for _ in range(800):
        est.predict(kf, 0.02)
    assert est._first < start


def _measurement(t: float, pitch: float, v: float) -> PairMeasurement:
    return PairMeasurement(t, pitch, v, v)


def test_tracks_nearly_exact_data(planar_truth: PairTruth) -> None:
    tiny = NOISE.scaled(0.01)
    log = measure(planar_truth, tiny, np.random.default_rng(2))
    rear, front = TerrainMapEKF(1.0, tiny).run(log).rms_error(log, after=2.0)
    assert math.degrees(rear) < 0.3 and math.degrees(front) < 0.3


def test_beats_the_memory_ekf_on_the_rear_wheel(planar_truth: PairTruth) -> None:
    """The map carries the front wheel's ground, with its correlations, to the rear wheel."""
    from traction.estimation import ContactEKF

    noise = NOISE.scaled(1.5)
    for seed in (0, 1):
        log = measure(planar_truth, NOISE, np.random.default_rng(seed))
        mapped = TerrainMapEKF(1.0, noise).run(log).rms_error(log, 5.0)
        memory = ContactEKF(1.0, noise).run(log).rms_error(log, 5.0)
        assert mapped[0] < 0.75 * memory[0], seed


def test_smoother_over_the_map_beats_the_filter(noisy_log: PairLog) -> None:
    noise = NOISE.scaled(1.5)
    filt = TerrainMapEKF(1.0, noise).run(noisy_log).rms_error(noisy_log, 5.0)
    smooth = rts_smooth(TerrainMapEKF(1.0, noise), noisy_log).rms_error(noisy_log, 5.0)
    assert smooth[1] < 0.6 * filt[1]
    # The map already holds the front wheel's past for the rear: smoothing adds little there
    # (on this seed it is within a few per cent either way), but it must not hurt.
    assert smooth[0] < 1.1 * filt[0]


def _hard_terrain() -> PairTruth:
    """Long waves only (5–7 m for a 1 m wheelbase): the relative angles stay small and the
    speeds barely change, so with the paper's noise model (σv = 10 % of the front-speed range)
    Eq. (1) is very sharp and cannot tell the sign. From the tuning script's training family."""
    profile = Sines.of([0.0963, 0.0706, 0.0752], [6.815, 6.551, 4.961], [2.82, 2.13, 1.75])
    return PlanarPair(profile, 1.0, 0.1).trajectory(np.arange(0.0, 40.0, 0.02), 0.2)


def test_guard_restarts_a_filter_locked_on_the_mirrored_terrain() -> None:
    """With the speeds taken as equally scaled, two of the three seeds lock on the mirrored
    terrain (9.9 and 13.6 deg front RMS), which the guard's restarts bring to 2.5 and 2.1. The
    learned speed scale (the default) changes which seeds lock: seed 1 still does (5.0 deg,
    2.5 guarded), seed 2 no longer (1.4), and seed 0 ends at 4.6 deg with no restart, the
    guard not firing (0.7 without the scale; docs/results/estimation-model-fit.md). The three
    seeds test the guard without it; seed 1 tests it on the default."""
    truth = _hard_terrain()
    sv = 0.1 * float(np.ptp(truth.v_front))
    true = SensorNoise(math.radians(3.0), sv)
    unguarded, guarded = [], []
    restarts = 0
    for seed in range(3):
        log = measure(truth, true, np.random.default_rng(seed))
        bare = TerrainMapEKF(1.0, true.scaled(1.5), guard=False, speed_scale_std=None)
        unguarded.append(bare.run(log).rms_error(log, 5.0)[1])
        est = TerrainMapEKF(1.0, true.scaled(1.5), speed_scale_std=None)
        guarded.append(est.run(log).rms_error(log, 5.0)[1])
        restarts += est.restarts
    assert restarts > 0
    assert max(guarded) < 0.6 * max(unguarded)
    log = measure(truth, true, np.random.default_rng(1))
    bare = TerrainMapEKF(1.0, true.scaled(1.5), guard=False)
    est = TerrainMapEKF(1.0, true.scaled(1.5))
    assert est.run(log).rms_error(log, 5.0)[1] < 0.6 * bare.run(log).rms_error(log, 5.0)[1]
    assert est.restarts > 0


def test_guard_leaves_a_filter_that_is_right_alone() -> None:
    # On the benchmark's terrain with precise speeds the filter keeps the right sign; its
    # pitch-only twin is the one that strays (by more than its own 3σ). Restarting then would
    # replace the better estimate by the worse: only the mirror signature may trigger it.
    profile = Sines.of([0.165, 0.055, 0.022], [6.0, 2.9, 1.6], [0.0, 1.0, 2.5])
    truth = PlanarPair(profile, 1.0, 0.1).trajectory(np.arange(0.0, 20.0, 0.02), 0.2)
    for seed in (1, 3):
        log = measure(truth, NOISE, np.random.default_rng(seed))
        est = TerrainMapEKF(1.0, NOISE.scaled(1.5))
        guarded = est.run(log)
        bare = TerrainMapEKF(1.0, NOISE.scaled(1.5), guard=False).run(log)
        assert est.restarts == 0
        np.testing.assert_allclose(guarded.gamma_front, bare.gamma_front, atol=1e-12)


def test_pitch_solve_stays_on_the_front_wheel_side() -> None:
    # A far-off starting guess must not land on a solution with the front wheel behind.
    est = TerrainMapEKF(1.0, NOISE, guard=False)
    x = est.start_filter(PairMeasurement(0.0, 0.1, 0.2, 0.2)).x  # a straight path
    for guess in (0.1, 0.8, 1.2, 1.45, -1.4):
        assert est.pitch_of(x, guess) == pytest.approx(0.1, abs=1e-6)


def test_bad_tuning_is_rejected() -> None:
    with pytest.raises(ConfigError, match="order"):
        TerrainMapEKF(1.0, NOISE, order=7)
    with pytest.raises(ConfigError, match="node_spacing"):
        TerrainMapEKF(1.0, NOISE, node_spacing=0.8)
    with pytest.raises(ConfigError, match="curvature_psd"):
        TerrainMapEKF(1.0, NOISE, curvature_psd=-1.0)
    with pytest.raises(ConfigError, match="guard_sigmas"):
        TerrainMapEKF(1.0, NOISE, guard_sigmas=0.0)
    with pytest.raises(ConfigError, match="pitch_rate_model_std"):
        TerrainMapEKF(1.0, NOISE, pitch_rate_model_std=-0.1)
    TerrainMapEKF(1.0, NOISE, order=np.int64(4), curvature_psd=np.float32(2.0))  # numpy is fine
    for key, value in (
        ("order", 4.0),
        ("sign_gate", "10"),
        ("guard_sigmas", "3"),
        ("pitch_rate_model_std", None),
        ("curvature_psd", True),
    ):
        with pytest.raises(ConfigError, match=key):
            TerrainMapEKF(1.0, NOISE, **{key: value})


def test_measured_pitch_rate_helps_the_front_wheel(planar_truth: PairTruth) -> None:
    gyro = SensorNoise(NOISE.pitch_std, NOISE.speed_std, pitch_rate_std=math.radians(0.5))
    with_gyro = measure(planar_truth, gyro, np.random.default_rng(4))
    without = without_pitch_rate(with_gyro)
    a = TerrainMapEKF(1.0, gyro).run(with_gyro).rms_error(with_gyro, 5.0)
    b = TerrainMapEKF(1.0, gyro).run(without).rms_error(without, 5.0)
    assert a[1] < 0.5 * b[1]


def test_a_guard_restart_on_a_dropout_row_is_flagged_as_a_dropout(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # As for a fresh start: a row whose inputs are incomplete says so, restart or not.
    truth = _hard_terrain()
    log = measure(truth, NOISE, np.random.default_rng(0))
    pitch = log.pitch.copy()
    pitch[200:205] = np.nan
    log = dataclasses.replace(log, pitch=pitch)
    monkeypatch.setattr(TerrainMapEKF, "_mirrored", lambda *_args: True)
    est = TerrainMapEKF(1.0, NOISE.scaled(1.5))
    status = est.run(log).status[:400]
    assert est.restarts > 100
    assert set(status[200:205]) == {EstimateStatus.DROPOUT.value}
    assert set(status[1:200]) == {EstimateStatus.RESTARTED.value}


def test_a_speed_its_gate_leaves_out_does_not_reach_its_twin() -> None:
    """On the benchmark (no gyro, so the pitch-only twin runs), three samples of 50 m/s on
    the rear speed: the filter's gate leaves them out, and so must its twin's. Reading the
    rear speed alone, the twin took them for a jump of the pair's speed from the third on,
    and the filter restarted from it: 0.75 / 4.67° became 1.20 / 9.93° for the rest of the
    run."""
    sc = load_planar_scenario()
    truth = sc.truth()
    noise = sc.true_noise(truth, "paper")
    steps = list(measure(truth, noise, np.random.default_rng(0)).measurements())
    burst = list(steps)
    for k in range(1000, 1003):
        burst[k] = dataclasses.replace(burst[k], v_rear=50.0)
    true = np.column_stack([truth.gamma_rear, truth.gamma_front])
    rms = []
    for ms in (steps, burst):
        est = TerrainMapEKF(1.0, noise.scaled(sc.noise.r_factor))
        assert est.guard is not None
        out = np.array([(e.gamma_rear, e.gamma_front) for e in map(est.step, ms)])
        rms.append(np.sqrt(np.mean((out[1500:] - true[1500:]) ** 2, axis=0)))
        assert est.restarts == 0
    np.testing.assert_allclose(rms[1], rms[0], atol=math.radians(0.02))
