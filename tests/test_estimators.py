"""Contract test over every registered pair estimator, plus estimator-specific checks."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator

import numpy as np
import pytest

from traction.errors import ConfigError, MeasurementError, NumericalError, UnknownNameError
from traction.estimation import (
    PAIR_ESTIMATORS,
    ContactEKF,
    EstimateStatus,
    PairEstimate,
    PairLog,
    PairMeasurement,
    PaperEKF,
    SensorNoise,
    TerrainMapEKF,
    make_pair_estimator,
    rts_smooth,
)
from traction.estimation.base import with_progress
from traction.estimation.chain import EKFChain
from traction.estimation.kalman import SPEED_SCALE_STD, UNKNOWN_ANGLE_STD
from traction.estimation.log import PairEstimates
from traction.estimation.smoother import smooth_steps
from traction.estimation.stack import KalmanStep, MeasurementStack, Sensor
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import RampProfile, Sines

from .conftest import NOISE, without_pitch_rate


def _with_dropouts(log: PairLog) -> PairLog:
    pitch, v_rear, v_front = log.pitch.copy(), log.v_rear.copy(), log.v_front.copy()
    pitch[100:110] = np.nan  # pitch only
    v_front[300:305] = np.nan  # one speed
    pitch[500:520] = v_rear[500:520] = v_front[500:520] = np.nan  # everything
    return PairLog(log.t, pitch, v_rear, v_front, None, log.gamma_rear, log.gamma_front)


@pytest.mark.parametrize("name", PAIR_ESTIMATORS.names())
def test_contract(name: str, noisy_log: PairLog) -> None:
    """Same seed → identical output; NaN in → finite out, flagged; right shapes and units."""
    log = _with_dropouts(noisy_log)
    first = PAIR_ESTIMATORS.make_seeded(0, name, 1.0, NOISE).run(log)
    second = PAIR_ESTIMATORS.make_seeded(0, name, 1.0, NOISE).run(log)
    for key in ("gamma_rear", "gamma_front", "gamma_rear_std", "gamma_front_std"):
        a, b = getattr(first, key), getattr(second, key)
        assert a.shape == (len(log),)
        np.testing.assert_array_equal(
            a,
            b,
            err_msg=f"{key}: two estimators built alike differ (randomness not drawn from the "
            "rng keyword argument, or state shared between instances)",
        )
        assert np.all(np.isfinite(a)), key
    np.testing.assert_array_equal(first.status, second.status)
    assert np.all(first.gamma_rear_std >= 0)
    # radians, not degrees: angles within ±π and typically close to the truth (±0.6 rad here)
    assert np.max(np.abs(first.gamma_front)) <= math.pi
    assert np.median(np.abs(first.gamma_front - log.gamma_front)) < 0.5  # type: ignore[operator]
    dropped = log.dropout
    assert np.all(first.status[dropped] == EstimateStatus.DROPOUT.value)
    assert not np.any(first.status[~dropped] == EstimateStatus.DROPOUT.value)
    # reset() really forgets: a second run on the same object gives the same result
    est = PAIR_ESTIMATORS.make_seeded(0, name, 1.0, NOISE)
    est.run(log)
    np.testing.assert_array_equal(
        est.run(log).gamma_front,
        first.gamma_front,
        err_msg="after reset() the estimator did not start afresh",
    )


@pytest.mark.parametrize("name", PAIR_ESTIMATORS.names())
@pytest.mark.parametrize(
    ("channel", "corrupt"),
    [
        ("pitch", math.inf),
        ("pitch", 1e308),
        ("v_rear", -math.inf),
        ("v_rear", 1e308),
        ("v_rear", 50.0),
        ("v_front", 50.0),
        ("pitch_rate", math.inf),
        ("pitch_rate", 1e308),
    ],
)
def test_a_corrupt_reading_burst_is_survived_quietly(
    name: str, channel: str, corrupt: float, noisy_log: PairLog
) -> None:
    """Three samples of a corrupt reading (an infinite pitch, a speed of 1e308 or of 50 m/s,
    250 times the pair's): finite estimates throughout, no numpy warning, and the last third
    of the log estimated as well as without them. Before, an infinite pitch gave ``flat`` an
    infinite angle and ``ekf-paper`` NaN, and 50 m/s on the rear speed restarted ``ekf-map``
    from its pitch-only twin, which had believed it (0.75 / 4.67° became 1.20 / 9.93° for
    the rest of the benchmark's run)."""
    import warnings

    clean = list(noisy_log.measurements())
    burst = list(clean)
    for k in range(400, 403):
        burst[k] = dataclasses.replace(burst[k], **{channel: corrupt})
    truth = np.column_stack([noisy_log.gamma_rear, noisy_log.gamma_front])  # type: ignore[arg-type]
    tail = slice(2 * len(clean) // 3, None)
    rms = []
    for ms in (clean, burst):
        est = PAIR_ESTIMATORS.make_seeded(0, name, 1.0, NOISE)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            outs = [est.step(m) for m in ms]
        values = np.array(
            [(o.gamma_rear, o.gamma_front, o.gamma_rear_std, o.gamma_front_std) for o in outs]
        )
        assert np.all(np.isfinite(values))
        assert np.max(np.abs(values[:, :2])) <= math.pi  # (flat said 1e308 rad)
        rms.append(np.sqrt(np.mean((values[tail, :2] - truth[tail]) ** 2, axis=0)))
    np.testing.assert_array_less(rms[1], rms[0] + math.radians(0.1))


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
@pytest.mark.parametrize("corrupt", [1e308, 1e6])
def test_a_speed_past_any_wheels_is_missing_even_without_the_gate(
    name: str, corrupt: float, noisy_log: PairLog
) -> None:
    """With the outlier gate off, a speed of 1e308 m/s raised from inside ``ekf``'s mixture
    (ValueError) and ``ekf-map``'s window (NumericalError): a speed past MAX_WHEEL_SPEED is
    now missing, as NaN is, whatever the gate."""
    ms = list(noisy_log.measurements())
    for k in range(400, 403):
        ms[k] = dataclasses.replace(ms[k], v_rear=corrupt)
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE, outlier_sigmas=None)
    outs = [est.step(m) for m in ms]
    assert all(outs[k].status == EstimateStatus.DROPOUT for k in range(400, 403))
    assert all(math.isfinite(o.gamma_rear) and math.isfinite(o.gamma_front) for o in outs)


@pytest.mark.parametrize("name", PAIR_ESTIMATORS.names())
def test_leading_dropouts_give_finite_output(name: str) -> None:
    est = make_pair_estimator(name, 1.0, NOISE)
    out = est.step(PairMeasurement(0.0, math.nan, math.nan, math.nan))
    assert math.isfinite(out.gamma_rear) and math.isfinite(out.gamma_front_std)
    assert out.status == EstimateStatus.DROPOUT


@pytest.mark.parametrize("name", [n for n in PAIR_ESTIMATORS.names() if n != "flat"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, 0.5])
def test_bad_time_stamps_are_errors(name: str, bad: float, noisy_log: PairLog) -> None:
    """Every estimator that integrates over time refuses a stamp that is not finite or goes
    back, at the first step and later (``flat`` ignores time)."""
    est = make_pair_estimator(name, 1.0, NOISE)
    ms = list(noisy_log.measurements())[:60]
    for m in ms[:50]:
        est.step(m)
    with pytest.raises(MeasurementError, match="time stamps must be finite and non-decreasing"):
        est.step(dataclasses.replace(ms[50], t=bad))
    if not math.isfinite(bad):
        est.reset()
        with pytest.raises(MeasurementError):
            est.step(dataclasses.replace(ms[0], t=bad))


def _rms_deg(log: PairLog, name: str, **params: object) -> tuple[float, float]:
    est = make_pair_estimator(name, 1.0, NOISE.scaled(1.5), **params).run(log)
    rear, front = est.rms_error(log, after=5.0)
    return math.degrees(rear), math.degrees(front)


def test_ekf_beats_the_paper_filter_and_no_estimation(noisy_log: PairLog) -> None:
    flat = _rms_deg(noisy_log, "flat")
    paper = _rms_deg(noisy_log, "ekf-paper")
    ekf = _rms_deg(noisy_log, "ekf")
    assert ekf[0] < paper[0] < flat[0]
    assert ekf[1] < paper[1] < flat[1]


def test_filters_converge_on_nearly_exact_data(planar_truth: PairTruth) -> None:
    """With tiny noise, the EKF must track the truth closely: a model error would show here."""
    tiny = NOISE.scaled(0.01)
    log = measure(planar_truth, tiny, np.random.default_rng(2))
    est = ContactEKF(1.0, tiny).run(log)
    rear, front = est.rms_error(log, after=2.0)
    assert math.degrees(rear) < 0.5 and math.degrees(front) < 0.5


def test_kinematic_estimator_is_exact_on_exact_data_with_a_gyro(planar_truth: PairTruth) -> None:
    tr = planar_truth
    log = PairLog(
        tr.t, tr.pitch, tr.v_rear, tr.v_front, tr.pitch_rate, tr.gamma_rear, tr.gamma_front
    )
    noise = NOISE.__class__(1e-6, 1e-9, pitch_rate_std=1e-9)
    est = make_pair_estimator("kinematic", 1.0, noise, rate_window=0.05).run(log)
    ok = est.status == EstimateStatus.OK.value
    assert ok.mean() > 0.95
    # the pitch is line-fitted over a short window: exact up to curvature within the window
    np.testing.assert_allclose(est.gamma_front[ok], tr.gamma_front[ok], atol=2e-3)


def test_measured_pitch_rate_helps(planar_truth: PairTruth) -> None:
    gyro = NOISE.__class__(NOISE.pitch_std, NOISE.speed_std, pitch_rate_std=math.radians(0.5))
    with_gyro = measure(planar_truth, gyro, np.random.default_rng(4))
    without = without_pitch_rate(with_gyro)
    for name in ("ekf", "ekf-paper"):
        a = make_pair_estimator(name, 1.0, gyro).run(with_gyro).rms_error(with_gyro, 5.0)
        b = make_pair_estimator(name, 1.0, gyro).run(without).rms_error(without, 5.0)
        assert a[1] < b[1], name


def test_smoother_beats_its_filter(noisy_log: PairLog) -> None:
    filt_calls: list[tuple[int, int]] = []
    smooth_calls: list[tuple[int, int]] = []
    filtered = PaperEKF(1.0, NOISE).run(noisy_log, lambda *a: filt_calls.append(a))
    smoothed = rts_smooth(PaperEKF(1.0, NOISE), noisy_log, lambda *a: smooth_calls.append(a))
    # Progress: every thousand rows and at the end, the same for both.
    n = len(noisy_log)
    assert filt_calls == smooth_calls
    assert filt_calls == [(k, n) for k in range(1000, n + 1, 1000)] + [(n, n)] * (n % 1000 > 0)
    filt = filtered.rms_error(noisy_log, 5.0)
    smooth = smoothed.rms_error(noisy_log, 5.0)
    assert smooth[0] < filt[0] and smooth[1] < filt[1]
    # The terrain-memory EKF's rear estimate already uses the front's past (a smoother of sorts);
    # smoothing helps where the online filter lacks the future: the front.
    filt = ContactEKF(1.0, NOISE).run(noisy_log).rms_error(noisy_log, 5.0)
    smooth = rts_smooth(ContactEKF(1.0, NOISE), noisy_log).rms_error(noisy_log, 5.0)
    assert smooth[1] < 0.7 * filt[1]
    assert smooth[0] < 1.25 * filt[0]


@pytest.mark.parametrize("name", ["ekf", "ekf-map", "ekf-paper"])
def test_smoothing_frees_the_recording_without_changing_the_result(
    name: str, noisy_log: PairLog
) -> None:
    # rts_smooth consumes its recording as the backward pass goes (long logs); the result
    # must equal the backward pass over the whole recording, kept (smooth_steps).
    est = make_pair_estimator(name, 1.0, NOISE)
    est.record(True)  # type: ignore[attr-defined]
    est.run(noisy_log)
    steps = list(est.recording)  # type: ignore[attr-defined]
    assert len(steps) == len(noisy_log.t)
    xs, Ps = smooth_steps(steps)
    assert len(steps) == len(noisy_log.t)  # smooth_steps leaves its input alone
    want = np.array([est.angles(x, P, s.context) for x, P, s in zip(xs, Ps, steps, strict=True)])  # type: ignore[attr-defined]
    got = rts_smooth(make_pair_estimator(name, 1.0, NOISE), noisy_log)
    np.testing.assert_array_equal(got.gamma_rear, want[:, 0])
    np.testing.assert_array_equal(got.gamma_front, want[:, 1])
    np.testing.assert_array_equal(got.gamma_front_std, want[:, 3])


def test_a_recorded_transition_is_kept_exactly() -> None:
    rng = np.random.default_rng(0)
    F = np.eye(7)
    F[0, 1:5] = rng.normal(size=4)
    F[3, 5] = -1e-300  # tiny and negative entries survive too
    step = KalmanStep.of(F, np.zeros((7, 1)), np.eye(7), np.zeros((7, 1)), np.eye(7))
    assert step.transition.values.size == np.count_nonzero(F)
    np.testing.assert_array_equal(step.F, F)
    assert step.F is not step.F  # a new array each time: the record cannot be altered


def test_smoother_refuses_estimators_without_a_model(noisy_log: PairLog) -> None:
    with pytest.raises(ConfigError, match="Kalman"):
        rts_smooth(make_pair_estimator("flat", 1.0, NOISE), noisy_log)


@pytest.mark.parametrize("scaled", [False, True])
def test_ekf_jacobians_match_finite_differences(scaled: bool) -> None:
    """With and without the learned speed scale (the state's eighth entry, a random walk)."""
    est = ContactEKF(1.0, NOISE, speed_scale_std=SPEED_SCALE_STD if scaled else None)
    dim = est.dim
    assert dim == (8 if scaled else 7)
    rng = np.random.default_rng(5)
    for _ in range(20):
        x = np.array(
            [
                [
                    rng.uniform(-0.4, 0.4),
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-0.3, 0.3),
                    rng.uniform(-0.5, 0.5),
                    rng.uniform(-0.5, 0.5),
                    rng.normal(),
                    rng.normal(),
                    *([rng.uniform(-0.05, 0.05)] if scaled else []),
                ]
            ]
        ).T
        num_f = np.empty((dim, dim))
        num_r = np.empty(dim)
        for j in range(dim):
            d = np.zeros((dim, 1))
            d[j] = 1e-7
            num_f[:, j] = ((est.rates(x + d) - est.rates(x - d)) / 2e-7)[:, 0]
            num_r[j] = (est.rigidity(x + d) - est.rigidity(x - d)) / 2e-7
        np.testing.assert_allclose(est.rates_jacobian(x), num_f, atol=1e-7)
        np.testing.assert_allclose(est.rigidity_jacobian(x), num_r, atol=1e-7)


@pytest.mark.parametrize("scaled", [False, True])
def test_ekf_scalar_step_matches_its_reference_model(scaled: bool) -> None:
    """``predict`` and ``update`` are written out in scalars for speed; they must be the model
    that ``rates``, ``rates_jacobian``, ``propagate``, ``process_noise``, ``rigidity`` and
    ``rigidity_jacobian`` define (forward and reversing, with and without a gyro; with the
    front speed's scale as an eighth state, read as ``e^b v2``)."""
    rng = np.random.default_rng(11)
    dim = 8 if scaled else 7
    cases = ((0.2, None, True), (-0.2, None, True), (0.2, 0.02, True), (0.2, None, False))
    for speed, gyro, mixture in cases:
        noise = SensorNoise(NOISE.pitch_std, NOISE.speed_std, gyro)
        scale_std = 0.05 if scaled else None
        est = ContactEKF(
            1.3, noise, memory=False, speed_scale_std=scale_std, sign_hypotheses=mixture
        )
        est.step(PairMeasurement(0.0, 0.1, speed, speed))
        kf = est._kf
        assert kf is not None and kf.x.shape == (dim, 1)
        x = [0.1, speed, 1.05 * speed, 0.02, 0.3, 0.4, -0.6] + ([0.013] if scaled else [])
        kf.x = np.array([x]).T
        kf.P = np.diag(rng.uniform(1e-4, 1e-2, dim))
        x0, P0, dt = kf.x.copy(), kf.P.copy(), 0.02
        F = est.predict(kf, dt)
        est._dt = dt
        F_ref = np.eye(dim) + dt * est.rates_jacobian(x0)
        np.testing.assert_allclose(F, F_ref, atol=1e-15)
        np.testing.assert_allclose(kf.x, est.propagate(x0), atol=1e-15)
        P_ref = F_ref @ P0 @ F_ref.T + est.process_noise(x0, dt)
        np.testing.assert_allclose(kf.P, P_ref, atol=1e-15)
        x1, P1 = kf.x.copy(), kf.P.copy()
        m = PairMeasurement(dt, 0.12, speed, 1.04 * speed, math.nan if gyro is None else 0.05)
        est.update(kf, m)
        # The same update from the reference rows.
        eye = np.eye(dim)
        front, front_hx = eye[2], x1[2, 0]
        if scaled:
            e_b = math.exp(x1[7, 0])
            front, front_hx = e_b * eye[2] + e_b * x1[2, 0] * eye[7], e_b * x1[2, 0]
        rows = [eye[0], eye[1], front]
        hx = [x1[0, 0], x1[1, 0], front_hx]
        z = [m.pitch, m.v_rear, m.v_front]
        sv2 = noise.speed_std**2
        var = [noise.pitch_std**2, sv2, sv2]
        if gyro is not None:
            rows.append(est.rates_jacobian(x1)[0])
            hx.append(est.rates(x1)[0, 0])
            z.append(m.pitch_rate)
            var.append(gyro**2)
        assert est.chord_std is not None
        rows += [est.rigidity_jacobian(x1), est._chord_row]
        hx += [est.rigidity(x1), est._chord_row @ x1[:, 0]]
        z += [0.0, 0.0]
        # Eq. (1)'s variance, weakened by 1 + sign_gate · var(θ) / θ² per wheel (sign_gate
        # 1 without the mixture, 0 with it), var(θ) = h P hᵀ for θ = γ − α.
        inflate = 1.0
        for g in (3, 4):
            h = eye[g] - eye[0]
            rel = x1[g, 0] - x1[0, 0]
            inflate += (0.0 if mixture else 1.0) * float(h @ P1 @ h) / (rel * rel + 1e-12)
        var += [(3.0 * noise.speed_std) ** 2 * min(inflate, 1e6), est.chord_std**2]
        H, R = np.array(rows), np.diag(var)
        K = P1 @ H.T @ np.linalg.inv(H @ P1 @ H.T + R)
        np.testing.assert_allclose(kf.x[:, 0], x1[:, 0] + K @ (np.array(z) - hx), atol=1e-12)
        # And the covariance (filterpy's Joseph form).
        A = eye - K @ H
        np.testing.assert_allclose(kf.P, A @ P1 @ A.T + K @ R @ K.T, atol=1e-14)


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_a_filter_learns_the_front_speed_scale(name: str, noisy_log: PairLog) -> None:
    """Front speeds read 2 % high: taking the speeds as equally scaled the filter is far off
    (ekf 22.6 deg front RMS, ekf-map 14.6 deg on this log); with the scale as a state, the
    default, it learns it (docs/results/estimation-model-fit.md), and the smoother runs on it
    too."""
    log = dataclasses.replace(noisy_log, v_front=1.02 * noisy_log.v_front)
    rms = []
    for params in ({"speed_scale_std": None}, {}):
        est = PAIR_ESTIMATORS.make(name, 1.0, NOISE, **params)
        rear, front = est.run(log).rms_error(noisy_log, after=5.0)
        rms.append(math.degrees(max(rear, front)))
    assert rms[0] > 10.0, rms
    learned = est.speed_scale()  # type: ignore[attr-defined]
    assert learned is not None
    assert learned[0] == pytest.approx(1.02, abs=0.002) and learned[1] < 0.002
    assert rms[1] < 0.25 * rms[0], rms
    assert est.speed_scale_std == SPEED_SCALE_STD  # type: ignore[attr-defined]
    smoothed = rts_smooth(PAIR_ESTIMATORS.make(name, 1.0, NOISE), log)
    assert math.degrees(max(smoothed.rms_error(noisy_log, after=5.0))) < rms[1]
    off = PAIR_ESTIMATORS.make(name, 1.0, NOISE, speed_scale_std=None)
    off.run(log)
    assert off.speed_scale() is None  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_speed_scale_settings_are_checked(name: str) -> None:
    for params, match in (
        ({"speed_scale_std": 0.0}, "speed_scale_std"),
        ({"speed_scale_std": None, "speed_scale_psd": 1e-6}, "drop speed_scale_psd"),
        ({"speed_scale_std": 0.05, "speed_scale_psd": -1.0}, "speed_scale_psd must be"),
        ({"speed_scale_std": None, "speed_scale_mean": 1.01}, "pass speed_scale_std too"),
        ({"speed_scale_mean": 0.0}, "speed_scale_mean must be a number > 0"),
        ({"speed_scale_mean": math.nan}, "speed_scale_mean must be a number > 0"),
        ({"speed_scale_mean": "1.01"}, "speed_scale_mean must be a number > 0"),
        ({"speed_scale_mean": 2.0}, "same units"),
    ):
        with pytest.raises(ConfigError, match=match):
            PAIR_ESTIMATORS.make(name, 1.0, NOISE, **params)
    constant = PAIR_ESTIMATORS.make(name, 1.0, NOISE, speed_scale_std=0.05, speed_scale_psd=0.0)
    assert constant.speed_scale_psd == 0.0  # type: ignore[attr-defined]


def test_ekf_map_without_front_speed_learns_no_scale() -> None:
    """The pitch-only twin reads no front speed, so it has no scale to learn; asking for
    another than the default without the front speed says how to fix it."""
    est = TerrainMapEKF(1.0, NOISE)
    assert est.speed_scale_std == SPEED_SCALE_STD and est.dim == est.map_dim + 1
    assert est.guard is not None and est.guard.speed_scale_std is None
    assert est.guard.dim == est.guard.map_dim
    for params in ({"speed_scale_std": 0.02}, {"speed_scale_mean": 1.01}):
        with pytest.raises(ConfigError, match="leave them out with front_speed=False"):
            TerrainMapEKF(1.0, NOISE, front_speed=False, **params)
    for alone in (
        TerrainMapEKF(1.0, NOISE, front_speed=False),
        TerrainMapEKF(1.0, NOISE, front_speed=False, speed_scale_std=None),
    ):
        assert alone.speed_scale_std is None and alone.dim == alone.map_dim


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_a_calibrated_speed_scale_is_where_the_filter_starts(name: str, noisy_log: PairLog) -> None:
    """Front speeds read 2 % high and the scale is known from an earlier log
    (``speed_scale_mean`` with its ± as ``speed_scale_std``): the filter starts there and
    stays, where from the default prior it is still 0.5 % or more off after 2 s (ekf 1.0098,
    ekf-map 1.0134 on this log)."""
    log = dataclasses.replace(noisy_log, v_front=1.02 * noisy_log.v_front)
    after_2s = []
    for params in ({}, {"speed_scale_mean": 1.02, "speed_scale_std": 1e-3}):
        est = PAIR_ESTIMATORS.make(name, 1.0, NOISE, **params)
        for i, m in enumerate(log.measurements()):
            est.step(m)
            if i == 0 and params:  # one update in: where the prior put it
                start = est.calibration()  # type: ignore[attr-defined]
                assert start == pytest.approx((math.log(1.02), 1e-6), rel=0.02)
            if i == 100:
                break
        learned = est.speed_scale()  # type: ignore[attr-defined]
        assert learned is not None
        after_2s.append(learned)
    assert abs(after_2s[0][0] - 1.02) > 0.005, after_2s
    assert after_2s[1][0] == pytest.approx(1.02, abs=1e-3) and after_2s[1][1] < 1.1e-3, after_2s


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_a_fresh_start_keeps_the_learned_speed_scale(name: str, noisy_log: PairLog) -> None:
    """The scale belongs to the robot, not to the ground: after a 6 s pause (a fresh start)
    the filter starts from the scale it had learned, not from the prior."""
    log = dataclasses.replace(noisy_log, v_front=1.02 * noisy_log.v_front)
    late = log.t >= 15.0
    paused = dataclasses.replace(log, t=np.where(late, log.t + 6.0, log.t))
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE, speed_scale_std=0.05)
    steps = list(paused.measurements())
    first = int(np.argmax(late))
    for m in steps[:first]:
        est.step(m)
    before = est.speed_scale()  # type: ignore[attr-defined]
    est.step(steps[first])
    assert est.fresh_starts == 1  # type: ignore[attr-defined]
    after = est.speed_scale()  # type: ignore[attr-defined]
    assert before is not None and after is not None
    assert before[0] == pytest.approx(1.02, abs=0.003)
    assert after[0] == pytest.approx(before[0], abs=1e-3) and after[1] < 2.0 * before[1]
    # A second restart before the new filter has started (its first row had the pitch only,
    # then another pause) keeps the scale too: it was waiting for that filter.
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE)
    for m in steps[:first]:
        est.step(m)
    before = est.speed_scale()  # type: ignore[attr-defined]
    nan = math.nan
    pitch_only = dataclasses.replace(steps[first], v_rear=nan, v_front=nan, pitch_rate=nan)
    assert est.step(pitch_only).status == EstimateStatus.DROPOUT
    assert est.speed_scale() is None  # type: ignore[attr-defined]  # no filter yet
    later = [dataclasses.replace(m, t=m.t + 6.0) for m in steps[first + 1 :]]
    est.step(later[0])
    assert est.fresh_starts == 2  # type: ignore[attr-defined]
    after = est.speed_scale()  # type: ignore[attr-defined]
    assert before is not None and after is not None
    assert after[0] == pytest.approx(before[0], abs=1e-3) and after[1] < 2.0 * before[1]


def test_ekf_front_speed_row_matches_finite_differences() -> None:
    """The learned scale's measurement ``e^b v2``: its row in the stacked update against finite
    differences of the predicted reading."""
    est = ContactEKF(1.0, NOISE, memory=False, speed_scale_std=0.05)
    est.step(PairMeasurement(0.0, 0.1, 0.2, 0.2))
    kf = est._kf
    assert kf is not None
    m = PairMeasurement(0.02, 0.1, 0.2, 0.21)
    kf.x = np.array([[0.1, 0.2, 0.21, 0.05, 0.2, 0.3, -0.4, 0.03]]).T

    def front(x: np.ndarray) -> tuple[np.ndarray, float]:
        kf.x = x
        stack = MeasurementStack(8)
        est._stack_rows(stack, kf, m, [])
        i = list(stack.sensor).index(Sensor.V_FRONT)
        return stack._H[i].copy(), float(stack.hx[i])

    x0 = kf.x.copy()
    row, _ = front(x0)
    for j in range(8):
        d = np.zeros((8, 1))
        d[j] = 1e-7
        numeric = (front(x0 + d)[1] - front(x0 - d)[1]) / 2e-7
        assert row[j] == pytest.approx(numeric, abs=1e-7), j


def test_the_chord_rule_counts_distance_with_a_correlation_length() -> None:
    std = math.radians(2.0)
    white = ContactEKF(0.5, NOISE)
    est = ContactEKF(0.5, NOISE, chord_length=0.1)  # one reading per 0.05 m of travel
    for e in (white, est):
        e.step(PairMeasurement(0.0, 0.1, 0.25, 0.25))
    assert est._chord_var is None and white._chord_var == std**2  # a start has not moved
    kf = est._kf
    assert kf is not None
    t = 0.0

    def after(dt: float, v1: float, v2: float) -> float | None:
        nonlocal t
        kf.x[1, 0], kf.x[2, 0] = v1, v2
        t += dt
        assert white.elapsed(t) == est.elapsed(t) == pytest.approx(dt)
        assert white._chord_var == std**2
        return est._chord_var

    assert after(0.02, 0.25, 0.25) == pytest.approx(10.0 * std**2)  # 5 mm of travel
    assert after(0.02, 0.2, -0.3) == pytest.approx(10.0 * std**2)  # reversing counts too
    assert after(0.02, 5.0, 5.0) == pytest.approx(std**2)  # a full reading at most
    assert after(0.0, 0.25, 0.25) is None  # a repeated time stamp: no travel
    # Creeping, 0.024 mm per step: no row until 1/100 of the length (0.5 mm, after 20.8
    # steps), then one reading of 0.504 mm's worth.
    assert [after(0.02, 1.2e-3, 1.2e-3) for _ in range(20)] == [None] * 20
    assert after(0.02, 1.2e-3, 1.2e-3) == pytest.approx(0.05 / 0.000504 * std**2)
    # Partial travel does not survive a fresh start (a gap in the log longer than MAX_GAP).
    after(0.02, 1.2e-3, 1.2e-3)
    count = est._chord_count
    assert count is not None and count.travel > 0.0
    est.step(PairMeasurement(t + 10.0, 0.1, 0.25, 0.25))
    assert count.travel == 0.0 and est._chord_var is None
    with pytest.raises(ConfigError, match="chord_length"):
        ContactEKF(0.5, NOISE, chord_length=0.0)


def test_the_memory_counts_distance_with_a_correlation_length() -> None:
    """``memory_length`` weakens each memory reading by the travel since the last, as the
    chord rule: one full reading per length, none standing; per second (without a length)
    every step is read whole at 50 Hz, however little the pair moved."""
    per_second = ContactEKF(0.5, NOISE, memory_length=None, memory_burst=None)
    # one reading per 5 mm of travel, no bucket
    est = ContactEKF(0.5, NOISE, memory_length=0.01, memory_burst=None)
    for e in (per_second, est):
        e.step(PairMeasurement(0.0, 0.1, 0.25, 0.25))
    kf = est._kf
    assert kf is not None and est._memory_weakening is None  # a start has not moved
    t = 0.0

    def after(dt: float, v1: float, v2: float) -> float | None:
        nonlocal t
        kf.x[1, 0], kf.x[2, 0] = v1, v2
        t += dt
        est.elapsed(t)
        per_second.elapsed(t)
        assert per_second._memory_weakening == (None if dt == 0.0 else 1.0)
        return est._memory_weakening

    assert after(0.02, 0.125, 0.125) == pytest.approx(2.0)  # 2.5 mm: half a reading
    assert after(0.02, 0.1, -0.15) == pytest.approx(2.0)  # reversing counts too
    assert after(0.02, 5.0, 5.0) == 1.0  # a full reading at most
    assert after(0.0, 0.25, 0.25) is None  # a repeated time stamp: no travel
    # Creeping at 1.2 mm/s: no reading until 1/100 of the length (0.05 mm, after 2.1 steps),
    # then one of 0.072 mm's worth; standing, none at all.
    assert [after(0.02, 1.2e-3, 1.2e-3) for _ in range(2)] == [None] * 2
    assert after(0.02, 1.2e-3, 1.2e-3) == pytest.approx(0.005 / 0.000072)
    assert est.memory_distance == pytest.approx(0.005)
    # Standing (both wheels' stop tests on), the travel is zero: no reading, however long.
    for k in range(60):
        est.stops.add(t + 0.02 * k, 0.0, 0.0)
    assert est.stops.stopped(0) and est.stops.stopped(1)
    assert [after(0.02, 1.2e-3, 1.2e-3) for _ in range(50)] == [None] * 50
    with pytest.raises(ConfigError, match="memory_length"):
        ContactEKF(0.5, NOISE, memory_length=-1.0)


def test_a_crawl_over_wrongly_remembered_ground_learns_as_much_as_a_drive() -> None:
    """Crawling over remembered ground, a pair whose memory is counted per second reads each
    cell many times over, and its rear wheel follows the memory far more than driving over
    the same ground does (4.6–4.8° against 0.3–1.1° of the 10° error, over four seeds);
    counted per distance, it pulls about as hard as driving (0.2–0.7°: the pitch, read per
    second, then weighs more against it). The Sojourner at 0.01 m/s: the bogie pair
    followed a wrong memory to −15° on flat ground, and the traction QP braked for a
    downhill that was not there."""
    noise = SensorNoise(math.radians(0.5), 0.002, 0.01)
    wrong = math.radians(-10.0)
    for seed in range(4):
        pulled = _memory_pull(noise, wrong, seed)
        assert pulled[(None, 0.01)] > 2.0 * pulled[(None, 0.2)], (seed, pulled)
        assert pulled[(0.01, 0.01)] < 0.25 * pulled[(None, 0.01)], (seed, pulled)


def _memory_pull(
    noise: SensorNoise, wrong: float, seed: int
) -> dict[tuple[float | None, float], float]:
    """How far [deg] a pair's rear estimate follows ``wrong`` [rad] remembered over flat
    ground, per (``memory_length``, speed [m/s]), over 0.2 m."""
    pulled: dict[tuple[float | None, float], float] = {}
    for length in (None, 0.01):
        for speed in (0.2, 0.01):
            rng = np.random.default_rng(seed)
            est = ContactEKF(
                0.3, noise, memory_length=length, memory_burst=None, sign_hypotheses=False
            )
            # The front wheel "remembers" -10 deg over the metre ahead of the rear wheel.
            for k in range(400):
                est.memory.write(1, 0.0025 * k, wrong, math.radians(2.0) ** 2, 0.0, 1.0)
            steps = round(0.2 / (speed * 0.02))  # 0.2 m of flat ground
            for k in range(steps):
                v = speed + 0.002 * rng.standard_normal(2)
                pitch = noise.pitch_std * rng.standard_normal()
                e = est.step(PairMeasurement(0.02 * k, pitch, *v))
            pulled[(length, speed)] = -math.degrees(e.gamma_rear)
    return pulled


@pytest.mark.parametrize(
    ("sign_hypotheses", "counted"),
    [
        (True, {"memory_length": None, "memory_burst": None}),
        (False, {"memory_length": None, "memory_burst": None}),
        # paid by distance from a bucket the crawl does not empty (1,000 readings, half spent)
        (False, {"memory_length": 0.01, "memory_burst": 10.0}),
        (True, {"memory_length": 0.01, "memory_burst": 10.0}),
    ],
)
def test_standing_still_on_wrongly_remembered_ground_does_not_follow_it(
    sign_hypotheses: bool, counted: dict[str, float]
) -> None:
    """Standing, every memory reading repeats the same cells' errors: read per second, a pair
    converges to them (on the Sojourner's step the bogie pair, stalled at a face, followed its
    memory to -13 deg on flat ground, and the QP braked for it). Once both wheels' stop tests
    are on, the memory is not read. Here a pair crawls 0.1 m over ground remembered at
    -10 deg and then stands for 30 s; before the rule the rear angle went on 4.0 deg towards
    the memory while it stood, now 0.4 deg (in the stop test's first 0.5 s). The same with
    the memory paid for by distance from a bucket (as the rover chain does): standing, the
    bucket is neither spent nor filled."""
    noise = SensorNoise(math.radians(0.5), 0.002, 0.01)
    wrong = math.radians(-10.0)
    rng = np.random.default_rng(0)
    est = ContactEKF(0.3, noise, sign_hypotheses=sign_hypotheses, **counted)
    for k in range(400):  # -10 deg "remembered" under both wheels
        for wheel in (0, 1):
            est.memory.write(wheel, 0.0025 * k - 0.3, wrong, math.radians(2.0) ** 2, 0.0, 1.0)
    angles = []  # rear, front [deg]
    spent = 0.0  # from the memory bucket while both wheels stood
    bucket = est._memory_bucket
    assert (bucket is None) == (counted["memory_burst"] is None)
    for speed, steps in ((0.01, 500), (0.0, 1500)):  # 10 s crawling, 30 s standing
        for _ in range(steps):
            v = speed + 0.002 * rng.standard_normal(2)
            pitch = noise.pitch_std * rng.standard_normal()
            before = 0.0 if bucket is None else bucket.tokens
            e = est.step(PairMeasurement(0.02 * len(angles), pitch, *v))
            angles.append((math.degrees(e.gamma_rear), math.degrees(e.gamma_front)))
            if est.stops.both_stopped and bucket is not None:
                spent += abs(bucket.tokens - before)
        assert e.status is (EstimateStatus.STATIONARY if speed == 0 else EstimateStatus.OK)
    assert spent == 0.0
    path = np.array(angles)
    # Towards the memory while standing, at most (the stop test takes 0.5 s to come on).
    towards = float(np.max(path[499] - path[500:]))
    assert path[499, 1] < -5.0 and towards < 1.0, (path[499], towards)


def test_a_memory_bucket_that_keeps_up_reads_exactly_as_per_second(noisy_log: PairLog) -> None:
    # At 0.2 m/s and 50 Hz the pair travels about 4 mm a step; paying 4 mm per reading (the
    # default) the bucket never runs dry and every step reads the memory at full weight, as
    # the per-second count does: the benchmark is unchanged.
    plain = ContactEKF(1.0, NOISE, memory_length=None, memory_burst=None).run(noisy_log)
    default = ContactEKF(1.0, NOISE)
    bucket = default.run(noisy_log)
    alone = ContactEKF(1.0, NOISE, memory_length=0.008, memory_burst=None).run(noisy_log)
    # (and the bucket is still nearly full: the gain keeps up, it is not living on savings)
    bucket_state = default._memory_bucket
    assert default.memory_bucket is not None and bucket_state is not None
    assert bucket_state.tokens > 0.9 * default.memory_bucket, bucket_state.tokens
    np.testing.assert_array_equal(bucket.gamma_rear, plain.gamma_rear)
    np.testing.assert_array_equal(bucket.gamma_front, plain.gamma_front)
    # (while a length of two steps' travel without a bucket reads at half weight)
    assert not np.array_equal(alone.gamma_rear, plain.gamma_rear)


def test_a_memory_bucket_stops_a_crawling_pair_following_its_own_memory() -> None:
    """The Sojourner's bogie (0.23 m) crawling up a 20 deg ramp at its 0.01 m/s: counted per
    second, the memory's loop (the front wheel writes, the middle wheel reads it a wheelbase
    later, the pair hands it back to the front) ran away and tripled the error on the uniform
    incline (seed 0: rear 4.3 deg against 1.7 deg without the memory). Paid for by distance,
    as the rover chain does, it is back near the memory-off figure (1.9 deg)."""
    pair = PlanarPair(RampProfile(math.radians(20.0), start=0.35, blend=0.08), 0.23, 0.065)
    truth = pair.trajectory(np.arange(0.0, 130.0, 0.02), 0.01)
    noise = SensorNoise(math.radians(0.52), 0.0013, math.radians(1.12))
    log = measure(truth, noise, np.random.default_rng(0))
    chain = {k: v for k, v in EKFChain.default_pair_params.items() if "memory" not in k}
    rms = {}
    for label, extra in (
        ("off", {"memory": False}),
        ("per second", {"memory_length": None, "memory_burst": None}),
        ("bucket", {"memory_length": 0.0071, "memory_burst": 1.0}),
    ):
        est = ContactEKF(0.23, noise, speed_scale_std=None, **chain, **extra)  # type: ignore[arg-type]
        rms[label] = math.degrees(est.run(log).rms_error(log, 5.0)[0])
    assert rms["per second"] > 2.0 * rms["off"] and rms["bucket"] < 1.3 * rms["off"], rms
    # A log whose speeds come on every other row (100 Hz, encoders at 50 Hz) pays for the
    # speed-less rows' readings too: 1.9 deg, where reading those unpaid at the per-second
    # weight gave 2.8 deg.
    fast = pair.trajectory(np.arange(0.0, 130.0, 0.01), 0.01)
    half = measure(fast, noise, np.random.default_rng(0))
    speedless = np.arange(half.t.size) % 2 == 1
    half = dataclasses.replace(
        half,
        v_rear=np.where(speedless, np.nan, half.v_rear),
        v_front=np.where(speedless, np.nan, half.v_front),
    )
    est = ContactEKF(0.23, noise, speed_scale_std=None, **chain)  # type: ignore[arg-type]
    every_other = math.degrees(est.run(half).rms_error(half, 5.0)[0])
    assert every_other < 1.3 * rms["off"], (every_other, rms)


@pytest.mark.parametrize(
    ("sign_hypotheses", "spacing"),
    [(False, 0.0025), (True, 0.0025), (False, 0.004)],
)
def test_a_memory_offset_learns_a_wrong_remembered_level_and_takes_it_off(
    sign_hypotheses: bool, spacing: float
) -> None:
    """With ``memory_offset_length`` the remembered angles' mean disagreement with the filter
    is learned over that much travel and taken off each reading. Ground remembered 10 deg
    below the truth, driven over for 0.2 m (2.7 offset lengths): the learned offset is
    within 1.5 deg of the -10 deg, and the rear estimate follows the wrong level by at least
    0.5 deg less than without the offset (seeds 0-3, one hypothesis: 0.31, 1.12, 0.31,
    0.92 deg without, -0.49, 0.30, -0.51, 0.11 deg with). The same with the sign mixture,
    and with the ground remembered every 4 mm, so that the rear wheel finds two written
    3 mm cells on 17 of the 50 steps only: a version that let the travel between readings
    fade the offset instead of counting towards it learned -3.0 deg there (the pull is not
    compared there: read on a third of the steps, the memory pulls less to begin with)."""
    noise = SensorNoise(math.radians(0.5), 0.002, 0.01)
    wrong = math.radians(-10.0)
    for seed in range(4):
        pulled, offset = {}, {}
        for length in (None, 0.25):
            rng = np.random.default_rng(seed)
            est = ContactEKF(
                0.3, noise, memory_offset_length=length, sign_hypotheses=sign_hypotheses
            )
            for k in range(round(1.0 / spacing)):
                est.memory.write(1, spacing * k, wrong, math.radians(2.0) ** 2, 0.0, 1.0)
            e = _drive_flat(est, rng, iter(range(50)), 50)  # 0.2 m at 0.2 m/s
            pulled[length] = -math.degrees(e.gamma_rear)
            learned = est._memory_offset
            offset[length] = 0.0 if learned is None else math.degrees(learned.offset[0])
        assert offset[None] == 0.0 and offset[0.25] == pytest.approx(-10.0, abs=1.5), offset
        if spacing < 0.003:  # (read on a third of the steps, the memory pulls less anyway)
            assert pulled[0.25] < pulled[None] - 0.5, (seed, pulled)
    with pytest.raises(ConfigError, match="memory_offset_length must be a number > 0"):
        ContactEKF(0.3, noise, memory_offset_length=0.0)


def _drive_flat(
    est: ContactEKF, rng: np.random.Generator, clock: Iterator[int], steps: int
) -> PairEstimate:
    """``steps`` (at least one) 50 Hz steps of a pair at 0.2 m/s on flat ground (pitch
    0.5 deg, speeds 0.002 m/s of noise); ``clock`` numbers them. Returns the last estimate."""
    for _ in range(steps):
        v = 0.2 + 0.002 * rng.standard_normal(2)
        pitch = math.radians(0.5) * rng.standard_normal()
        estimate = est.step(PairMeasurement(0.02 * next(clock), pitch, *v))
    return estimate


def test_a_memory_offset_fades_over_a_stretch_without_readings() -> None:
    """An offset learned over 0.2 m of ground remembered 10 deg low fades over the stretch
    without readings that follows (the memory forgotten: the rear wheel reads again only on
    the front wheel's new writes, a wheelbase on): by exp(-gap / length), 0.35 here (seeds
    0-3: 0.36-0.39, the first reading back included). A reset clears it."""
    noise = SensorNoise(math.radians(0.5), 0.002, 0.01)
    for seed in range(4):
        rng = np.random.default_rng(seed)
        est = ContactEKF(0.3, noise, memory_offset_length=1.0, sign_hypotheses=False)
        for k in range(400):
            est.memory.write(1, 0.0025 * k, math.radians(-10.0), 4e-4, 0.0, 1.0)
        clock = iter(range(1000))
        _drive_flat(est, rng, clock, 50)
        learned = est._memory_offset.offset[0]
        assert math.degrees(learned) < -3.0, learned
        est.memory.clear()
        while est.memory.read(0, est._x_rear) is None:
            _drive_flat(est, rng, clock, 1)
        _drive_flat(est, rng, clock, 1)  # the first reading back
        assert 0.3 < est._memory_offset.offset[0] / learned < 0.45, (
            seed,
            est._memory_offset.offset,
        )
        est.reset()
        assert est._memory_offset.offset == [0.0, 0.0] and est._memory_offset.travel == [0.0, 0.0]


def test_a_memory_offset_starts_learning_at_the_first_reading() -> None:
    """The travel before a wheel's first memory reading (here the first 0.28 m, before the
    rear wheel reaches ground the front wheel has seen) does not count towards learning the
    offset: the first reading, 10 deg off, moves it by 0.13 deg (a version that counted that
    travel took -6.2 deg from this one reading), and the next 0.2 m of travel, 0.67 offset
    lengths, by 4.5 deg."""
    noise = SensorNoise(math.radians(0.5), 0.002, 0.01)
    rng = np.random.default_rng(0)
    est = ContactEKF(0.3, noise, memory_offset_length=1.0, sign_hypotheses=False)
    clock = iter(range(1000))
    _drive_flat(est, rng, clock, 70)
    assert est.memory.read(0, est._x_rear) is None and est._memory_offset.offset == [0.0, 0.0]
    for j in range(200):  # the ground ahead of the rear wheel "remembered" 10 deg low
        est.memory.write(1, est._x_rear + 0.0025 * j, math.radians(-10.0), 4e-4, 0.0, 1.0)
    _drive_flat(est, rng, clock, 1)
    assert -0.5 < math.degrees(est._memory_offset.offset[0]) < 0.0, est._memory_offset
    _drive_flat(est, rng, clock, 50)
    assert -7.0 < math.degrees(est._memory_offset.offset[0]) < -3.0, est._memory_offset


def test_a_memory_bucket_needs_a_length() -> None:
    with pytest.raises(ConfigError, match=r"memory_burst is 1\.0 .*pass memory_burst=none"):
        ContactEKF(1.0, NOISE, memory_length=None)
    with pytest.raises(ConfigError, match="must be at least memory_length"):
        ContactEKF(1.0, NOISE, memory_length=0.004, memory_burst=0.001)
    with pytest.raises(ConfigError, match="memory_burst must be a number > 0"):
        ContactEKF(1.0, NOISE, memory_length=0.01, memory_burst=-1.0)


@pytest.mark.parametrize("sign_hypotheses", [True, False])
def test_a_chord_rule_counted_per_distance_works_with_and_without_the_mixture(
    sign_hypotheses: bool, noisy_log: PairLog
) -> None:
    # The rover chain runs the pair without sign hypotheses; the pair filter's default has
    # them. Either way the rule, read once per 0.1 wheelbase of travel, keeps the common mode
    # of the two angles: on this log the rear error is 0.8 deg with it, 2.1-2.6 deg without.
    result = ContactEKF(1.0, NOISE, chord_length=0.1, sign_hypotheses=sign_hypotheses).run(
        noisy_log
    )
    rear, front = (math.degrees(e) for e in result.rms_error(noisy_log, 5.0))
    assert np.all(np.isfinite(result.gamma_rear)) and rear < 1.5 and front < 4.0, (rear, front)


def test_standing_still_the_correlated_chord_rule_adds_nothing() -> None:
    # Standing, every step's chord reading repeats the last one's error; counted as white it
    # shrinks the angles' spread from the 20 deg prior at once and keeps it there.
    noise = SensorNoise(math.radians(0.5), 0.002, 0.01)
    spreads = {}
    for length in (None, 0.1):
        rng = np.random.default_rng(0)
        est = ContactEKF(0.3, noise, chord_length=length)
        for k in range(300):
            still = 0.002 * rng.standard_normal(2)
            pitch = 0.1 + noise.pitch_std * rng.standard_normal()
            e = est.step(PairMeasurement(0.02 * k, pitch, *still, 0.01 * rng.standard_normal()))
        spreads[length] = math.degrees(e.gamma_rear_std)
    assert spreads[None] < 15.0 < 19.0 < spreads[0.1]


def test_ekf_works_reversing(planar_truth: PairTruth) -> None:
    """Drive the same ground backwards (time reversed, speeds negated)."""
    tr = planar_truth
    rev = PairLog(
        tr.t,
        tr.pitch[::-1].copy(),
        -tr.v_rear[::-1],
        -tr.v_front[::-1],
        None,
        tr.gamma_rear[::-1].copy(),
        tr.gamma_front[::-1].copy(),
    )
    noisy = measure(
        PairTruth(
            tr.t,
            tr.u_rear[::-1],
            tr.u_front[::-1],
            tr.rear_centre[::-1],
            tr.front_centre[::-1],
            rev.pitch,
            -tr.pitch_rate[::-1],
            rev.v_rear,
            rev.v_front,
            rev.gamma_rear,
            rev.gamma_front,
        ),
        NOISE,
        np.random.default_rng(6),
    )
    ekf = make_pair_estimator("ekf", 1.0, NOISE.scaled(1.5)).run(noisy).rms_error(noisy, 5.0)
    flat = make_pair_estimator("flat", 1.0, NOISE).run(noisy).rms_error(noisy, 5.0)
    assert ekf[0] < 0.5 * flat[0] and ekf[1] < 0.5 * flat[1]


def test_unknown_estimator_suggests_close_matches() -> None:
    with pytest.raises(UnknownNameError, match="did you mean 'ekf'"):
        PAIR_ESTIMATORS.get("ekff")


def test_a_plugin_shadowed_by_a_built_in_name_is_warned_about(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # An installed plugin registering 'ekf' was never run, without a word.
    import importlib.metadata
    import warnings

    from traction import registry
    from traction.estimation.base import PairEstimator
    from traction.registry import Registry

    own = importlib.metadata.EntryPoint("ekf", "traction.estimation.ekf:ContactEKF", "g")
    theirs = importlib.metadata.EntryPoint("ekf", "my_rover.filters:BetterEKF", "g")
    installed = [own]
    monkeypatch.setattr(registry, "entry_points", lambda group: installed)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # traction's own entry point for its built-in: silent
        assert Registry("e", "g", PairEstimator, {"ekf": ContactEKF}).get("ekf") is ContactEKF
    installed.append(theirs)
    fresh = Registry("pair estimator", "g", PairEstimator, {"ekf": ContactEKF})
    with pytest.warns(UserWarning, match=r"registers the built-in name 'ekf' \(my_rover"):
        assert fresh.get("ekf") is ContactEKF
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per name
        fresh.get("ekf")


def test_a_module_in_the_current_folder_gets_a_pythonpath_hint(
    tmp_path: object, monkeypatch: pytest.MonkeyPatch
) -> None:
    from pathlib import Path

    folder = Path(str(tmp_path))
    (folder / "my_pair_plugin_x.py").write_text("X = 1\n")
    monkeypatch.chdir(folder)
    with pytest.raises(ConfigError, match=r"in the current folder.*PYTHONPATH=\."):
        PAIR_ESTIMATORS.get("my_pair_plugin_x:X")
    with pytest.raises(ConfigError) as missing:
        PAIR_ESTIMATORS.get("no_such_module_here_x:X")
    assert "PYTHONPATH" not in str(missing.value)


def test_module_class_strings_load() -> None:
    est = PAIR_ESTIMATORS.make("traction.estimation.flat:FlatEstimator", 1.0, NOISE)
    assert est.name == "flat"
    with pytest.raises(ConfigError, match="does not derive"):
        PAIR_ESTIMATORS.get("traction.errors:ConfigError")


@pytest.mark.parametrize(
    ("params", "match"),
    [({"curvature_psd": -1.0}, "curvature_psd"), ({"speed_psd": math.nan}, "speed_psd")],
)
def test_bad_tuning_is_rejected(params: dict[str, float], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ContactEKF(1.0, NOISE, **params)  # type: ignore[arg-type]


def test_bad_wheelbase_is_rejected() -> None:
    with pytest.raises(ConfigError, match="wheelbase"):
        make_pair_estimator("ekf", -1.0, NOISE)


def test_unknown_tuning_parameter_is_an_error_with_close_matches() -> None:
    with pytest.raises(ConfigError, match="did you mean 'curvature_psd'"):
        PAIR_ESTIMATORS.make("ekf", 1.0, NOISE, curvature_pds=1.0)
    with pytest.raises(ConfigError, match="has no parameter 'nonsense'"):
        PAIR_ESTIMATORS.make("ekf-map", 1.0, NOISE, nonsense=1)


KALMAN = ["ekf", "ekf-map", "ekf-paper"]


def _with_gap(log: PairLog, row: int, seconds: float = 600.0) -> PairLog:
    """``log`` paused for ``seconds`` before row ``row`` (a clock jump)."""
    t = log.t.copy()
    t[row:] += seconds
    return dataclasses.replace(log, t=t)


@pytest.mark.parametrize("name", KALMAN)
def test_a_time_gap_starts_the_filter_afresh(name: str, planar_truth: PairTruth) -> None:
    # A log paused for 10 minutes (or a clock jump): predicting over the gap ran the angles
    # away to thousands of degrees (ekf: 2231 deg RMS) while flagging them 'ok'.
    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    gapped = _with_gap(log, 500)
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
    result = est.run(gapped)
    assert np.all(np.abs(result.gamma_front) < 0.5 * math.pi)
    assert est.fresh_starts == 1  # type: ignore[attr-defined]
    assert result.status[500] == EstimateStatus.RESTARTED.value
    clean = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5)).run(log)
    # After the gap the filter settles again as it did from the start.
    after = slice(750, None)
    err = np.sqrt(np.mean((result.gamma_front[after] - planar_truth.gamma_front[after]) ** 2))
    ref = np.sqrt(np.mean((clean.gamma_front[after] - planar_truth.gamma_front[after]) ** 2))
    assert err < 2.0 * ref + math.radians(1.0), (math.degrees(err), math.degrees(ref))


def test_a_diverged_ekf_starts_afresh_and_keeps_its_counters() -> None:
    # A rear-speed glitch in the first row (1 m/s where 0.2 is normal, 400 sigma), which the
    # filter starts from, sent ekf's mixture to 12,000 deg with a spread of about 1 deg,
    # flagged 'ok', for the rest of the log.
    pair = PlanarPair(Sines.of([0.1, 0.03], [4.0, 1.7]), wheelbase=1.0, wheel_radius=0.1)
    truth = pair.trajectory(np.arange(0, 20, 0.02), v_rear=0.2)
    noise = SensorNoise(pitch_std=math.radians(3), speed_std=0.002)
    log = measure(truth, noise, np.random.default_rng(0), spike_rate=0.01)
    v_rear = log.v_rear.copy()
    v_rear[0] = 1.0
    glitched = dataclasses.replace(log, v_rear=v_rear)
    est = PAIR_ESTIMATORS.make("ekf", 1.0, noise.scaled(1.5))
    result = est.run(glitched)
    assert np.all(np.abs(result.gamma_rear) < 0.5 * math.pi)
    assert np.all(np.abs(result.gamma_front) < 0.5 * math.pi)
    restarted = result.status == EstimateStatus.RESTARTED.value
    assert est.fresh_starts == np.count_nonzero(restarted) >= 1  # type: ignore[attr-defined]
    late = slice(500, None)
    err = np.sqrt(np.mean((result.gamma_front[late] - truth.gamma_front[late]) ** 2))
    assert err < math.radians(5.0), math.degrees(err)


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_a_fresh_start_keeps_the_counters(name: str, planar_truth: PairTruth) -> None:
    # Restart late, after the gate, the sign splits and ekf-map's guard have counted: the counts
    # must run on, not start again from zero.
    log = measure(planar_truth, NOISE, np.random.default_rng(0), spike_rate=0.02)
    gapped = _with_gap(log, 700)
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
    est.reset()
    names = ["splits"] if name == "ekf" else ["restarts"]
    before: dict[str, int] = {}
    for k, m in enumerate(gapped.measurements()):
        if k == 700:
            before = {n: getattr(est, n) for n in names}
            before["rejected"] = sum(est.gate.rejected)  # type: ignore[attr-defined]
        est.step(m)
    assert est.fresh_starts == 1  # type: ignore[attr-defined]
    assert before["rejected"] > 0 and sum(est.gate.rejected) > before["rejected"]  # type: ignore[attr-defined]
    for n in names:
        assert getattr(est, n) >= before[n]
    if name == "ekf":
        assert before["splits"] > 0


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_a_step_that_diverges_is_counted_once(
    name: str, planar_truth: PairTruth, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A step whose estimate diverges is run again on a fresh filter: what the failed attempt
    # counted (a reading left out, a sign split) must not stay in the counts.
    log = measure(planar_truth, NOISE, np.random.default_rng(0), spike_rate=0.05)
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
    est.reset()
    gate = est.gate  # type: ignore[attr-defined]
    measurements = list(log.measurements())
    k = 0
    for k, m in enumerate(measurements):
        before = sum(gate.rejected)
        est.step(m)
        if k > 100 and sum(gate.rejected) > before:
            break  # step k left a reading out
    assert k < len(measurements) - 1
    # Replay up to step k, then make step k's attempt diverge after it has counted.
    est.reset()
    for m in measurements[:k]:
        est.step(m)
    counted = sum(gate.rejected)
    names = [n for n in est.KEPT_COUNTERS if n != "fresh_starts"]  # type: ignore[attr-defined]
    kept = {n: getattr(est, n) for n in names}
    original = type(est).filter_step

    def diverging(self: object, m: object) -> object:
        estimate = original(self, m)  # type: ignore[arg-type]
        if not self._starting_afresh:  # type: ignore[attr-defined]
            return dataclasses.replace(estimate, gamma_front=2.0)
        return estimate

    monkeypatch.setattr(type(est), "filter_step", diverging)
    assert est.step(measurements[k]).status == EstimateStatus.RESTARTED
    assert est.fresh_starts == 1  # type: ignore[attr-defined]
    # The fresh filter's first step leaves nothing out and splits (or restarts) at most once.
    assert sum(gate.rejected) == counted
    for n in names:
        assert 0 <= getattr(est, n) - kept[n] <= 1, n


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_a_numerical_breakdown_starts_afresh(name: str, planar_truth: PairTruth) -> None:
    # A speed glitch of 99 m/s while the filter settles, before 1 s without rows, which
    # reaches the filter with the gate off: ekf-map aborted the whole run ("the rear wheel
    # would move 99 m in one step"; a glitch past MAX_WHEEL_SPEED is missing, not a glitch).
    # With the gate on (since session 9 it tests the speeds while the filter settles too) the
    # glitch is left out and nothing restarts.
    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    keep = np.r_[0:4, 54 : len(log)]  # rows 4–53 missing: 1 s without a row
    v_rear = log.v_rear.copy()
    v_rear[3] = 99.0
    glitched = dataclasses.replace(
        log,
        t=log.t[keep],
        pitch=log.pitch[keep],
        v_rear=v_rear[keep],
        v_front=log.v_front[keep],
        gamma_rear=None if log.gamma_rear is None else log.gamma_rear[keep],
        gamma_front=None if log.gamma_front is None else log.gamma_front[keep],
    )
    gated = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
    gated.run(glitched)
    assert gated.fresh_starts == 0  # type: ignore[attr-defined]
    assert gated.gate.rejected[Sensor.V_REAR] >= 1  # type: ignore[attr-defined]
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5), outlier_sigmas=None)
    result = est.run(glitched)
    assert est.fresh_starts >= 1  # type: ignore[attr-defined]
    late = slice(500, None)
    truth = planar_truth.gamma_front[keep]
    err = np.sqrt(np.mean((result.gamma_front[late] - truth[late]) ** 2))
    assert err < math.radians(5.0)


@pytest.mark.parametrize("name", KALMAN)
def test_smoothing_covers_every_stretch_between_fresh_starts(
    name: str, planar_truth: PairTruth
) -> None:
    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    gapped = _with_gap(log, 500)
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
    forward = est.run(gapped)
    smoothed = rts_smooth(est, gapped)
    assert smoothed.status[500] == EstimateStatus.RESTARTED.value
    # The stretch before the gap is smoothed, as if it were a log of its own.
    first = dataclasses.replace(
        log,
        **{
            f.name: getattr(log, f.name)[:500]
            for f in dataclasses.fields(log)
            if getattr(log, f.name) is not None
        },
    )
    alone = rts_smooth(PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5)), first)
    np.testing.assert_allclose(smoothed.gamma_front[:500], alone.gamma_front, atol=1e-9)
    assert not np.allclose(smoothed.gamma_front[:500], forward.gamma_front[:500])


def _stop_and_go(gyro: bool, seed: int, stop: tuple[float, float]) -> tuple[PairTruth, PairLog]:
    """A 0.3 m rover-scale pair at 0.1 m/s that stands still from ``stop[0]`` to ``stop[1]``
    [s] (the wheels stop and start at once)."""
    pair = PlanarPair(Sines.of([0.03, 0.01], [1.2, 0.5]), wheelbase=0.3, wheel_radius=0.05)
    truth = pair.trajectory(
        np.arange(0.0, 30.0, 0.02), lambda t: 0.0 if stop[0] <= t < stop[1] else 0.1, 0.5
    )
    noise = SensorNoise(math.radians(0.5), 0.002, 0.01 if gyro else None)
    return truth, measure(truth, noise, np.random.default_rng(seed))


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_standing_still_leaves_the_angles_uncertain(name: str) -> None:
    # Standing still, the speeds and the pitch rate hold no information on the angles (only on
    # their common mode, through the pitch). Linearised at a speed estimate that is noise, the
    # gyro's noise was read as information: on seed 3 ekf's rear angle drifted 14 deg while its
    # sigma shrank from 20 to 8 deg, and the error when the wheels started reached 57 deg.
    for seed in range(4):
        truth, log = _stop_and_go(True, seed, (0.0, 5.0))
        noise = SensorNoise(math.radians(0.5), 0.002, 0.01).scaled(1.5)
        result = PAIR_ESTIMATORS.make(name, 0.3, noise).run(log)
        still = slice(50, 250)
        assert np.min(result.gamma_rear_std[still]) > math.radians(10.0)
        z = (result.gamma_rear[still] - truth.gamma_rear[still]) / result.gamma_rear_std[still]
        assert np.max(np.abs(z)) < 3.0
        moving = slice(750, None)  # 10 s after the start
        err = np.abs(result.gamma_front[moving] - truth.gamma_front[moving])
        assert math.degrees(float(np.max(err))) < 10.0


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_rows_standing_still_are_flagged_stationary(name: str) -> None:
    """Standing still the angles are held, not observed: those rows say so (they were 'ok')."""
    _, log = _stop_and_go(False, 0, (10.0, 20.0))
    noise = SensorNoise(math.radians(0.5), 0.002).scaled(1.5)
    status = PAIR_ESTIMATORS.make(name, 0.3, noise).run(log).status
    still = status == EstimateStatus.STATIONARY.value
    # The stop detector averages 0.5 s of speed readings: it sees the stop within that, and
    # the start within a few readings of it.
    assert np.all(still[(log.t >= 10.6) & (log.t < 20.0)])
    assert not np.any(still[(log.t < 10.0) | (log.t >= 20.2)])
    # A dropout keeps its own flag.
    gapped = dataclasses.replace(
        log, pitch=np.where(np.abs(log.t - 15.0) < 0.01, np.nan, log.pitch)
    )
    status = PAIR_ESTIMATORS.make(name, 0.3, noise).run(gapped).status
    assert status[np.abs(log.t - 15.0) < 0.01].tolist() == [EstimateStatus.DROPOUT.value]


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
@pytest.mark.parametrize("gyro", [False, True])
def test_wheels_starting_again_are_not_outliers(name: str, gyro: bool) -> None:
    # The speeds jump from 0.1 to 0 m/s and back in one sample when the wheels stop and start:
    # off the filter, but changes of level, not spikes. The gate left both speeds out for its
    # whole 0.5 s hold (26 readings each), and the front error after the restart reached
    # 25 deg. Now each change of level costs two readings per speed.
    truth, log = _stop_and_go(gyro, 0, (10.0, 20.0))
    noise = SensorNoise(math.radians(0.5), 0.002, 0.01 if gyro else None).scaled(1.5)
    est = PAIR_ESTIMATORS.make(name, 0.3, noise)
    result = est.run(log)
    rejected = est.gate.rejected  # type: ignore[attr-defined]
    assert rejected[Sensor.V_REAR] <= 4 and rejected[Sensor.V_FRONT] <= 4, rejected
    after = slice(1000, 1250)  # the 5 s after the restart
    err = np.sqrt(np.mean((result.gamma_front[after] - truth.gamma_front[after]) ** 2))
    assert math.degrees(float(err)) < 4.0


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
@pytest.mark.parametrize("gyro", [False, True])
def test_a_start_from_rest_costs_two_speed_readings(name: str, gyro: bool) -> None:
    # Standing for 5 s, then 0.1 m/s from one sample to the next. ekf-map left the rear speed
    # out for 8-17 readings: the level test compared the front speed's jump with its row's R,
    # which ekf-map inflates while a sign is uncertain, so the front speed never seemed to
    # change level and the rear seemed to change alone, like a wheel spinning.
    noise = SensorNoise(math.radians(0.5), 0.002, 0.01 if gyro else None).scaled(1.5)
    for seed in range(4):
        _, log = _stop_and_go(gyro, seed, (0.0, 5.0))
        est = PAIR_ESTIMATORS.make(name, 0.3, noise)
        est.run(log)
        rejected = est.gate.rejected  # type: ignore[attr-defined]
        assert rejected[Sensor.V_REAR] <= 2 and rejected[Sensor.V_FRONT] <= 2, (seed, rejected)


def test_the_gate_tests_a_reading_against_the_sensor_noise_not_an_inflated_r() -> None:
    stack = MeasurementStack(3)
    stack.add(np.array([1.0, 0.0, 0.0]), 0.5, 0.4, 9.0, Sensor.V_FRONT, noise=1e-4)
    stack.direct(1, 0.2, 0.1, 4e-4, Sensor.V_REAR)
    assert stack.readings() == {Sensor.V_FRONT: (0.5, 1e-4), Sensor.V_REAR: (0.2, 4e-4)}
    stack.drop({Sensor.V_FRONT})
    assert stack.readings() == {Sensor.V_REAR: (0.2, 4e-4)} and stack.var == [4e-4]


@pytest.mark.parametrize("name", KALMAN)
def test_a_long_run_of_empty_rows_counts_as_a_gap(name: str) -> None:
    # 10 s of rows with every cell empty: predicting through them (ekf-map reached -85 deg with
    # a 2 deg sigma, and 60 deg RMS over the log) is worse than starting afresh, which is what a
    # 10 s gap between two rows gets.
    profile = Sines.of([0.165, 0.055, 0.022], [6.0, 2.9, 1.6], [0.0, 1.0, 2.5])
    truth = PlanarPair(profile, 1.0, 0.1).trajectory(np.arange(0.0, 40.0, 0.02), 0.2)
    log = measure(truth, NOISE, np.random.default_rng(0))
    empty = (log.t >= 10.0) & (log.t < 20.0)
    cells = {}
    for field in ("pitch", "v_rear", "v_front", "pitch_rate"):
        if getattr(log, field) is not None:
            values = getattr(log, field).copy()
            values[empty] = np.nan
            cells[field] = values
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
    result = est.run(dataclasses.replace(log, **cells))
    back = int(np.argmax(log.t >= 20.0))
    # Started afresh at the first row with readings (or earlier, diverged while predicting).
    assert est.fresh_starts >= 1  # type: ignore[attr-defined]
    after = slice(back + 250, None)  # 5 s after the data come back
    err = np.sqrt(np.mean((result.gamma_rear[after] - truth.gamma_rear[after]) ** 2))
    assert math.degrees(float(err)) < 3.0


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_a_wheel_spinning_alone_stays_an_outlier(name: str) -> None:
    # The front encoder reads 3x for 0.2 s, eight times (a wheel spinning): its speed changes
    # level alone, unlike the pair's when it starts or stops, and must stay left out. Believed
    # after two readings, it took ekf's front error from 2.6 to 25 deg (review).
    truth, log = _stop_and_go(False, 0, (99.0, 99.0))
    v_front = log.v_front.copy()
    for start in range(100, 1500, 175):
        v_front[start : start + 10] *= 3.0
    noise = SensorNoise(math.radians(0.5), 0.002).scaled(1.5)
    est = PAIR_ESTIMATORS.make(name, 0.3, noise)
    result = est.run(dataclasses.replace(log, v_front=v_front))
    assert est.gate.rejected[Sensor.V_FRONT] >= 60  # type: ignore[attr-defined]
    err = np.sqrt(np.mean((result.gamma_front - truth.gamma_front)[250:] ** 2))
    assert math.degrees(float(err)) < 4.0


def _rms_at(rate_hz: float, memory_rate: float | None, seeds: int = 2) -> np.ndarray:
    """Mean RMS error (rear, front) [deg] after 5 s of ``ekf`` with the rover chain's pair
    settings, on a 30 s log sampled at ``rate_hz``."""
    profile = Sines.of([0.165, 0.055, 0.022], [6.0, 2.9, 1.6], [0.0, 1.0, 2.5])
    truth = PlanarPair(profile, wheelbase=1.0, wheel_radius=0.1).trajectory(
        np.arange(0.0, 30.0, 1.0 / rate_hz), 0.2
    )
    noise = dataclasses.replace(NOISE, pitch_rate_std=0.01)
    out = []
    for seed in range(seeds):
        log = measure(truth, noise, np.random.default_rng(seed))
        est = PAIR_ESTIMATORS.make(
            "ekf",
            1.0,
            noise.scaled(1.5),
            curvature_psd=0.15,
            sign_hypotheses=False,
            chord_length=0.1,
            memory_rate=memory_rate,
            memory_length=None,
            memory_burst=None,
        )
        out.append(np.degrees(est.run(log).rms_error(log, 5.0)))
    return np.mean(out, axis=0)


def test_a_faster_log_is_not_estimated_worse() -> None:
    """Terrain-memory readings repeat the same remembered ground from sample to sample; read
    in full at every sample, a 200 Hz log leaned four times as hard on them as a 50 Hz one and
    came out worse (1.41°/1.49° against 0.86°/1.07°, this setup). Weighted per second, the
    four times more samples help."""
    at_50 = _rms_at(50.0, 50.0)
    np.testing.assert_array_equal(at_50, _rms_at(50.0, None))  # nothing changes at 50 Hz
    at_200 = _rms_at(200.0, 50.0)
    assert np.all(at_200 < at_50), (at_50, at_200)
    assert np.all(_rms_at(200.0, None) > at_50)  # what the weighting fixes


def test_progress_is_reported_once_per_thousand_rows_and_after_the_last() -> None:
    calls: list[tuple[int, int]] = []
    assert list(with_progress(range(2500), lambda *a: calls.append(a), 3000, 500)) == list(
        range(2500)
    )
    assert calls == [(1500, 3000), (2500, 3000), (3000, 3000)]
    calls.clear()
    assert list(with_progress([], lambda *a: calls.append(a), 0)) == []
    assert calls == [(0, 0)]
    assert list(with_progress(iter("ab"), None, 2)) == ["a", "b"]


@pytest.fixture(scope="module")
def long_log() -> PairLog:
    """40 s of the shared fixture's terrain and noise (room for long speed gaps)."""
    profile = Sines.of([0.165, 0.055, 0.022], [6.0, 2.9, 1.6], [0.0, 1.0, 2.5])
    truth = PlanarPair(profile, wheelbase=1.0, wheel_radius=0.1).trajectory(
        np.arange(0.0, 40.0, 0.02), 0.2
    )
    return measure(truth, NOISE, np.random.default_rng(0))


def _without_speeds(log: PairLog, start: float, gap: float, scale: float = 1.0) -> PairLog:
    """``log`` without both speeds for ``gap`` [s] from ``start``, and its speeds after the
    gap times ``scale``."""
    out = (log.t >= start) & (log.t < start + gap)
    later = log.t >= start + gap
    return dataclasses.replace(
        log,
        v_rear=np.where(out, np.nan, np.where(later, scale * log.v_rear, log.v_rear)),
        v_front=np.where(out, np.nan, np.where(later, scale * log.v_front, log.v_front)),
    )


@pytest.mark.parametrize("name", ["ekf", "ekf-map", "ekf-paper"])
def test_a_filter_starts_afresh_when_speeds_return_after_a_long_run_without_them(
    long_log: PairLog, name: str
) -> None:
    limit = 17.0
    assert limit == PAIR_ESTIMATORS.get(name).MAX_SPEED_GAP  # type: ignore[attr-defined]
    for gap, restarts in ((limit - 1.5, False), (limit + 1.0, True)):
        log = _without_speeds(long_log, 2.0, gap)
        est = PAIR_ESTIMATORS.make(name, 1.0, NOISE)
        est.SPEED_CHECK_GAP = math.inf  # type: ignore[attr-defined]  # the cap alone
        result = est.run(log)
        out = (log.t >= 2.0) & (log.t < 2.0 + gap)
        back = int(np.argmax(log.t >= 2.0 + gap))  # the first row with speeds again
        assert set(result.status[out]) == {EstimateStatus.DROPOUT.value}
        assert (result.status[back] == EstimateStatus.RESTARTED.value) is restarts, gap
        assert est.fresh_starts == int(restarts)  # type: ignore[attr-defined]
        assert np.all(np.isfinite(result.gamma_front))
    # One wheel's speed alone keeps the filter going: no fresh start.
    out = (long_log.t >= 2.0) & (long_log.t < 3.0 + limit)
    one = dataclasses.replace(long_log, v_front=np.where(out, np.nan, long_log.v_front))
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE)
    assert EstimateStatus.RESTARTED.value not in set(est.run(one).status)
    assert est.fresh_starts == 0  # type: ignore[attr-defined]


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_speeds_that_return_against_the_prediction_start_the_filter_afresh(
    long_log: PairLog, name: str
) -> None:
    """After more than SPEED_CHECK_GAP without speeds, returning speeds the outlier gate
    leaves out (here the pair came back three times as fast) restart the filter at once;
    speeds in line with the prediction, or a shorter run, do not."""
    assert PAIR_ESTIMATORS.get(name).SPEED_CHECK_GAP == 5.0  # type: ignore[attr-defined]
    for gap, scale, restarts in ((8.0, 3.0, True), (8.0, 1.0, False), (4.0, 3.0, False)):
        log = _without_speeds(long_log, 5.0, gap, scale)
        est = PAIR_ESTIMATORS.make(name, 1.0, NOISE)
        result = est.run(log)
        back = int(np.argmax(log.t >= 5.0 + gap))
        assert (result.status[back] == EstimateStatus.RESTARTED.value) is restarts, (gap, scale)
        assert est.fresh_starts == int(restarts), (gap, scale)  # type: ignore[attr-defined]
        assert np.all(np.isfinite(result.gamma_front))


def _spiked_return(long_log: PairLog) -> tuple[PairLog, PairLog, int]:
    """``long_log`` without speeds from 5 to 13 s, and the same with the rear speed × 1.4 on
    the row they come back on (at the index returned)."""
    log = _without_speeds(long_log, 5.0, 8.0)
    back = int(np.argmax(log.t >= 13.0))
    spiked = dataclasses.replace(log, v_rear=log.v_rear.copy())
    spiked.v_rear[back] *= 1.4
    return log, spiked, back


def _rms_after_deg(est: PairEstimates, truth: PairLog, rows: np.ndarray) -> float:
    """RMS error of both wheels [deg] over ``rows``."""
    err = np.concatenate(
        [
            est.gamma_rear[rows] - truth.gamma_rear[rows],  # type: ignore[index]
            est.gamma_front[rows] - truth.gamma_front[rows],  # type: ignore[index]
        ]
    )
    return math.degrees(float(np.sqrt(np.mean(err**2))))


def test_a_spike_on_the_first_row_after_a_speed_gap_is_not_started_from(
    long_log: PairLog,
) -> None:
    """Taking the speeds as equally scaled, the gate leaves the spike out and the check
    restarts the filter: from the next row, not from the spike (a filter started from it took
    it as its speed: ekf 22 deg RMS after). Learning their scale (the default), the filter's
    prediction is wide enough to take the spike in; the check of the second returning row
    catches that and restarts it from the row after (2.27 deg RMS after without the spike,
    3.15 with it)."""
    log, spiked, back = _spiked_return(long_log)
    after = (log.t >= 13.0) & (log.t < 23.0)
    for params, restarted in (({"speed_scale_std": None}, back), ({}, back + 1)):
        errors = []
        for run in (log, spiked):
            result = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE, **params).run(run)
            errors.append(_rms_after_deg(result, long_log, after))
        assert result.status[restarted] == EstimateStatus.RESTARTED.value, params  # spiked run
        assert result.gamma_rear_std[restarted] == UNKNOWN_ANGLE_STD  # that row: the pitch
        assert errors[1] < errors[0] + 1.0, (params, errors)


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_the_speed_gap_check_survives_a_restart_on_the_returning_row(
    name: str, long_log: PairLog, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Where the first row with speeds after a long gap forces a fresh start (here a
    NumericalError made to happen there), the fresh filter starts from that row's speeds
    untested; the check of the second returning row still runs, and restarts it from the row
    after where the row was a spike. Before, the restart cleared the check: with a ×1.4 rear
    spike, ekf stayed on it (21.9 deg RMS after against 3.1 without the spike)."""
    log, spiked, back = _spiked_return(long_log)
    after = (log.t >= 13.0) & (log.t < 23.0)
    broken = float(log.t[back])
    errors = []
    for run in (log, spiked):
        est = PAIR_ESTIMATORS.make(name, 1.0, NOISE)
        step = est.filter_step

        def failing(m: PairMeasurement, est: object = est, step: object = step) -> object:
            if m.t == broken and not est._starting_afresh:  # type: ignore[attr-defined]
                raise NumericalError("made to fail on the returning row")
            return step(m)  # type: ignore[operator]

        monkeypatch.setattr(est, "filter_step", failing)
        result = est.run(run)
        errors.append(_rms_after_deg(result, long_log, after))
        assert result.status[back] == EstimateStatus.RESTARTED.value
    assert result.status[back + 1] == EstimateStatus.RESTARTED.value  # the spiked run
    assert result.gamma_rear_std[back + 1] == UNKNOWN_ANGLE_STD
    assert errors[1] < errors[0] + 1.0, errors


def test_a_spike_taken_in_after_a_speed_gap_is_caught_on_the_next_row(
    long_log: PairLog,
) -> None:
    """After 8 s without speeds ekf-map's prediction is too wide for the gate to see the
    spike, which it takes in; then it leaves the good speeds after it out, and the check of
    the second returning row restarts it from the row after that. With one row checked, it
    stayed on the spike: 13 deg RMS after, against 2.4 without it
    (docs/results/estimation-speed-gaps.md)."""
    log, spiked, back = _spiked_return(long_log)
    est = PAIR_ESTIMATORS.make("ekf-map", 1.0, NOISE)
    assert est.SPEED_CHECK_ROWS == 2  # type: ignore[attr-defined]
    rows = list(spiked.measurements())
    est.reset()
    out = [est.step(m) for m in rows[: back + 1]]
    learned = est.calibration()  # type: ignore[attr-defined]
    assert learned is not None  # the speed scale, which a fresh start keeps
    out += [est.step(m) for m in rows[back + 1 :]]
    result = PairEstimates.from_steps(spiked.t, out)
    assert result.status[back] == EstimateStatus.OK.value  # taken in
    assert result.status[back + 1] == EstimateStatus.RESTARTED.value
    assert result.gamma_rear_std[back + 1] == UNKNOWN_ANGLE_STD
    # From the row after on, a fresh filter from the scale learned before: the spike is
    # forgotten.
    fresh = PAIR_ESTIMATORS.make("ekf-map", 1.0, NOISE)
    fresh.keep_calibration(learned)  # type: ignore[attr-defined]
    steps = [fresh.step(m) for m in rows[back + 2 :]]
    np.testing.assert_array_equal(result.gamma_front[back + 2 :], [e.gamma_front for e in steps])
    np.testing.assert_array_equal(result.gamma_rear[back + 2 :], [e.gamma_rear for e in steps])
    # One row checked: the filter goes on from the spike, far off.
    after = (log.t >= 13.0) & (log.t < 23.0)
    one = PAIR_ESTIMATORS.make("ekf-map", 1.0, NOISE)
    one.SPEED_CHECK_ROWS = 1  # type: ignore[attr-defined]
    clean = PAIR_ESTIMATORS.make("ekf-map", 1.0, NOISE).run(log)
    taken = _rms_after_deg(one.run(spiked), long_log, after)
    assert taken > _rms_after_deg(clean, long_log, after) + 5.0


def test_ekf_map_twin_starts_afresh_after_a_speed_gap_while_the_map_goes_on(
    long_log: PairLog,
) -> None:
    est = PAIR_ESTIMATORS.make("ekf-map", 1.0, NOISE)
    twin = est.guard  # type: ignore[attr-defined]
    assert twin is not None and twin.MAX_SPEED_GAP == est.TWIN_SPEED_GAP == 5.0  # type: ignore[attr-defined]
    est.run(_without_speeds(long_log, 5.0, 8.0))
    assert (twin.fresh_starts, est.fresh_starts) == (1, 0)  # type: ignore[attr-defined]
    # The twin reads no front speed: a front speed alone does not end its run without speeds.
    out = (long_log.t >= 5.0) & (long_log.t < 13.0)
    rear_out = dataclasses.replace(long_log, v_rear=np.where(out, np.nan, long_log.v_rear))
    est.run(rear_out)
    assert (twin.fresh_starts, est.fresh_starts) == (1, 0)  # type: ignore[attr-defined]


def test_names_moved_out_of_kalman_still_import_from_it() -> None:
    """Plugins written before session 20 import these from traction.estimation.kalman."""
    from traction.estimation import gate, stack, stops
    from traction.estimation import kalman as old

    assert old.MeasurementStack is stack.MeasurementStack
    assert old.SparseMatrix is stack.SparseMatrix
    assert old.KalmanStep is stack.KalmanStep
    assert old.Sensor is stack.Sensor
    assert old.OutlierGate is gate.OutlierGate
    assert old.StopDetector is stops.StopDetector


def _linear_gaussian_steps(
    n: int, restart_at: int | None = None
) -> tuple[list[KalmanStep], dict[str, np.ndarray]]:
    """A Kalman filter run by hand on a constant-velocity model with position readings (its
    steps as a recording filter keeps them) and the model, for the batch posterior."""
    rng = np.random.default_rng(5)
    dt = 0.1
    F = np.array([[1.0, dt], [0.0, 1.0]])
    Q = np.array([[dt**3 / 3, dt**2 / 2], [dt**2 / 2, dt]]) * 0.5
    H, R = np.array([[1.0, 0.0]]), np.array([[0.04]])
    m0, P0 = np.array([[0.0], [1.0]]), np.diag([0.5, 0.3])
    z = rng.normal(0.0, 1.0, n)
    steps, x, P = [], m0, P0
    for k in range(n):
        if k == 0 or k == restart_at:
            x_prior, P_prior, F_k = m0.copy(), P0.copy(), np.eye(2)
        else:
            x_prior, P_prior, F_k = F @ x, F @ P @ F.T + Q, F
        S = H @ P_prior @ H.T + R
        K = P_prior @ H.T @ np.linalg.inv(S)
        x = x_prior + K @ (z[k] - H @ x_prior)
        P = (np.eye(2) - K @ H) @ P_prior
        step = KalmanStep.of(F_k, x_prior, P_prior, x, P)
        steps.append(dataclasses.replace(step, restart=(k == restart_at)))
    return steps, {"F": F, "Q": Q, "H": H, "R": R, "m0": m0, "P0": P0, "z": z}


def _batch_posterior(model: dict[str, np.ndarray], n: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and covariance of all n states given all readings, in information form."""
    F, Q, H, R, m0, P0, z = (model[k] for k in ("F", "Q", "H", "R", "m0", "P0", "z"))
    dim = 2 * n
    info, vec = np.zeros((dim, dim)), np.zeros(dim)
    Qi, Ri, P0i = np.linalg.inv(Q), np.linalg.inv(R), np.linalg.inv(P0)
    info[:2, :2] += P0i
    vec[:2] += (P0i @ m0)[:, 0]
    for k in range(n):
        s = slice(2 * k, 2 * k + 2)
        info[s, s] += H.T @ Ri @ H
        vec[s] += (H.T @ Ri)[:, 0] * z[k]
        if k + 1 < n:
            t = slice(2 * k + 2, 2 * k + 4)
            info[s, s] += F.T @ Qi @ F
            info[t, t] += Qi
            info[s, t] -= F.T @ Qi
            info[t, s] -= Qi @ F
    cov = np.linalg.inv(info)
    return cov @ vec, cov


def test_the_rts_pass_is_the_batch_posterior_and_stops_at_a_restart() -> None:
    # Nothing checked the smoothed covariances, nor the pass at a filter's fresh start.
    n = 12
    steps, model = _linear_gaussian_steps(n)
    xs, Ps = smooth_steps(steps)
    mean, cov = _batch_posterior(model, n)
    for k in range(n):
        s = slice(2 * k, 2 * k + 2)
        np.testing.assert_allclose(xs[k][:, 0], mean[s], atol=1e-10)
        np.testing.assert_allclose(Ps[k], cov[s, s], atol=1e-10)
        assert np.all(np.diag(Ps[k]) <= np.diag(steps[k].P_post) + 1e-15)
    # A restart at step 6: steps 0-5 are smoothed as a run of their own.
    cut, _ = _linear_gaussian_steps(n, restart_at=6)
    xs, Ps = smooth_steps(cut)
    np.testing.assert_array_equal(xs[5], cut[5].x_post)
    np.testing.assert_array_equal(Ps[5], cut[5].P_post)
    head, _ = smooth_steps(cut[:6])
    for k in range(6):
        np.testing.assert_allclose(xs[k], head[k], atol=1e-14)
