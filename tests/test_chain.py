"""Six-wheel estimation chain: exactness on exact data, contract over every rover estimator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from traction.errors import ConfigError, UnknownNameError
from traction.estimation import (
    ESTIMATORS,
    PAIR_ESTIMATORS,
    EstimateStatus,
    RoverMeasurement,
    RoverNoise,
)
from traction.estimation.chain import RateFit, SideChain
from traction.rover import RockerBogie
from traction.sim.planar import PlanarSide, SideTruth, side_measurements
from traction.sim.profiles import Sines
from traction.trials.runner import check_estimate

ROVER = RockerBogie.preset("fsrl-microrover")
EXACT = RoverNoise(pitch_std=1e-6, pitch_rate_std=1e-6, joint_std=1e-6, wheel_rate_std=1e-6)
NOISY = RoverNoise(
    pitch_std=math.radians(0.5),
    pitch_rate_std=math.radians(0.5),
    joint_std=math.radians(0.1),
    wheel_rate_std=0.05,
)


@pytest.fixture(scope="module")
def side_truth() -> SideTruth:
    profile = Sines.of([0.02, 0.006], [0.9, 0.37], [0.0, 1.0])
    return PlanarSide(profile, ROVER).trajectory(np.arange(0.0, 8.0, 0.02), 0.05)


def _noisy(ms: list[RoverMeasurement], seed: int) -> list[RoverMeasurement]:
    rng = np.random.default_rng(seed)
    out = []
    for m in ms:
        out.append(
            replace(
                m,
                body_pitch=m.body_pitch + NOISY.pitch_std * rng.standard_normal(),
                body_pitch_rate=m.body_pitch_rate
                + (NOISY.pitch_rate_std or 0.0) * rng.standard_normal(),
                rocker_angles=m.rocker_angles + NOISY.joint_std * rng.standard_normal(2),
                bogie_angles=m.bogie_angles + NOISY.joint_std * rng.standard_normal(2),
                wheel_rates=m.wheel_rates + NOISY.wheel_rate_std * rng.standard_normal(6),
                rocker_rates=np.full(2, math.nan),
                bogie_rates=np.full(2, math.nan),
            )
        )
    return out


def test_side_truth_is_consistent(side_truth: SideTruth) -> None:
    """The poses reproduce the axles, and each axle sits one wheel radius off the ground."""
    for k in range(0, side_truth.t.size, 37):
        from traction.rover import SidePose

        pose = SidePose(float(side_truth.body_pitch[k]), 0.0, float(side_truth.bogie_angle[k]))
        g = ROVER.side_geometry(pose, side_truth.rocker_pivot[k])
        np.testing.assert_allclose(g.axles, side_truth.axles[k], atol=1e-12)
    dt = 0.02
    rates = np.gradient(side_truth.body_pitch, dt)
    np.testing.assert_allclose(rates[2:-2], side_truth.body_pitch_rate[2:-2], atol=1e-4)


def test_kinematic_chain_recovers_exact_angles_wherever_solved(side_truth: SideTruth) -> None:
    est = ESTIMATORS.make("kinematic", ROVER, EXACT)
    outs = [est.step(m) for m in side_measurements(side_truth, ROVER)]
    angles = np.array([o.contact_angles for o in outs])
    ok = np.array([[s == EstimateStatus.OK for s in o.status] for o in outs])
    truth = np.concatenate([side_truth.contact_angles] * 2, axis=1)
    assert ok.mean() > 0.95
    assert np.max(np.abs(angles - truth)[ok]) < 1e-6


@pytest.mark.parametrize("name", ESTIMATORS.names())
def test_contract(name: str, side_truth: SideTruth) -> None:
    """Same seed → identical output, and reset() forgets; NaN in → finite out; the trials'
    per-step check (shapes (6,), radians within ±π, std ≥ 0, statuses)."""
    ms = _noisy(side_measurements(side_truth, ROVER), seed=3)
    ms[50] = replace(ms[50], body_pitch=math.nan, wheel_rates=np.full(6, math.nan))
    ms[51] = replace(ms[51], bogie_angles=np.array([math.nan, 0.0]))
    est = ESTIMATORS.make_seeded(0, name, ROVER, NOISY)  # a random plugin takes rng
    runs = [[est.step(m) for m in ms]]
    est.reset()  # the same instance, reset, must start afresh
    runs.append([est.step(m) for m in ms])
    fresh = ESTIMATORS.make_seeded(0, name, ROVER, NOISY)
    runs.append([fresh.step(m) for m in ms])
    for k, (a, b, c) in enumerate(zip(*runs, strict=True)):
        check_estimate(name, a)
        forgot = f"step {k}: after reset() the estimator did not start afresh"
        np.testing.assert_array_equal(a.contact_angles, b.contact_angles, err_msg=forgot)
        np.testing.assert_array_equal(a.contact_angle_std, b.contact_angle_std, err_msg=forgot)
        np.testing.assert_array_equal(
            a.contact_angles,
            c.contact_angles,
            err_msg=f"step {k}: two estimators built alike differ (randomness not drawn from "
            "the rng keyword argument, or state shared between instances)",
        )
    angles = np.array([e.contact_angles for e in runs[0]])
    assert np.max(np.abs(angles)) <= math.pi  # radians
    if name != "truth":
        assert EstimateStatus.DROPOUT in runs[0][50].status


#: Corrupt readings, three samples each: (channel, index in its array, value).
_CORRUPT_BURSTS = [
    *(("wheel_rates", wheel, value) for wheel in (0, 1, 2) for value in (1e308, -1e308, 1e20)),
    ("body_pitch", 0, math.inf),
    ("body_pitch", 0, 1e6),
    ("rocker_angles", 0, 1e308),
    ("bogie_angles", 0, -math.inf),
    ("bogie_angles", 0, -1e20),
    ("body_pitch_rate", 0, math.inf),
    ("body_pitch_rate", 0, 1e20),
    ("rocker_rates", 0, -math.inf),
]


@pytest.mark.parametrize("name", ESTIMATORS.names())
@pytest.mark.parametrize(("channel", "index", "corrupt"), _CORRUPT_BURSTS)
def test_a_corrupt_reading_burst_is_survived_quietly(
    name: str, channel: str, index: int, corrupt: float, side_truth: SideTruth
) -> None:
    """Three samples of a reading that cannot be one (a wheel past 100 m/s, an angle past ±π,
    a rate that is not finite) are missing, as in a dropout: finite estimates throughout, no
    numpy warning on the terminal, and the last 3 s as good as without the burst. Before, a
    1e308 rad/s middle wheel threw the chain's odometry and rear memory off (12.9° against
    0.9°), an infinite pitch or joint angle raised ValueError in most chains and gave
    ``flat`` an infinite angle, and a 1e6 rad pitch threw ``ekf-paper``'s rear wheels off for
    good."""
    import warnings

    clean = _noisy(side_measurements(side_truth, ROVER), seed=5)
    burst = list(clean)
    for k in range(100, 103):
        m = burst[k]
        if channel in ("body_pitch", "body_pitch_rate"):
            burst[k] = replace(m, **{channel: corrupt})
        else:
            values = getattr(m, channel).copy()
            values[index] = corrupt
            burst[k] = replace(m, **{channel: values})
    truth = np.concatenate([side_truth.contact_angles] * 2, axis=1)
    rms = []
    for ms in (clean, burst):
        est = ESTIMATORS.make_seeded(0, name, ROVER, NOISY)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            outs = [est.step(m) for m in ms]
        for out in outs:
            check_estimate(name, out)
        angles = np.array([o.contact_angles for o in outs])
        rms.append(float(np.sqrt(np.mean((angles[-150:] - truth[-150:]) ** 2))))
    assert rms[1] <= rms[0] + math.radians(0.2), np.degrees(rms)


def test_ekf_chains_beat_no_estimation(side_truth: SideTruth) -> None:
    ms = _noisy(side_measurements(side_truth, ROVER), seed=4)
    truth = np.concatenate([side_truth.contact_angles] * 2, axis=1)
    rms = {}
    for name in ("flat", "ekf", "ekf-map"):
        est = ESTIMATORS.make(name, ROVER, NOISY)
        angles = np.array([est.step(m).contact_angles for m in ms])
        rms[name] = np.sqrt(np.mean((angles[100:] - truth[100:]) ** 2, axis=0))
    assert np.all(rms["ekf"] < 0.6 * rms["flat"]), rms
    assert np.all(rms["ekf-map"] < 0.6 * rms["flat"]), rms


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_the_outlier_gate_stays_quiet_on_gaussian_noise(name: str, side_truth: SideTruth) -> None:
    for seed in range(4):
        est = ESTIMATORS.make(name, ROVER, NOISY)
        statuses = [est.step(m).status for m in _noisy(side_measurements(side_truth, ROVER), seed)]
        assert EstimateStatus.OUTLIER not in {s for row in statuses for s in row}, seed
        for side in est.sides:  # type: ignore[attr-defined]
            rates = (side._body_rate, side._rocker_rate, side._bogie_rate)
            assert [r.spikes for r in rates] == [0, 0, 0], seed
            assert side.gated <= 2, seed  # the rear gate: 0 or 1 of 400 directions left out


def test_truth_refuses_real_data(side_truth: SideTruth) -> None:
    m = replace(side_measurements(side_truth, ROVER)[0], truth_contact_angles=None)
    with pytest.raises(ConfigError, match="simulator's ground truth"):
        ESTIMATORS.make("truth", ROVER, NOISY).step(m)


def test_registry_errors() -> None:
    with pytest.raises(UnknownNameError, match="did you mean 'ekf'"):
        ESTIMATORS.get("ekf2")
    with pytest.raises(ConfigError, match="shape"):
        RoverMeasurement(0.0, 0.0, 0.0, np.zeros(3), np.zeros(2), np.zeros(6))


def test_rear_direction_matches_the_rover_kinematics() -> None:
    """The chain's closed-form rear-axle velocity equals RockerBogie.axle_velocities, and its
    linearised variance matches finite differences."""
    from traction.estimation import PAIR_ESTIMATORS
    from traction.estimation.chain import SideChain
    from traction.rover import REAR, SidePose, SideRates

    chain = SideChain(ROVER, NOISY, PAIR_ESTIMATORS.get("flat"))
    rng = np.random.default_rng(9)
    for _ in range(30):
        pose = SidePose(*rng.uniform(-0.3, 0.3, 3))
        rates = SideRates(*rng.uniform(-0.5, 0.5, 3))
        gamma_mid, v_mid = rng.uniform(-0.4, 0.4), rng.uniform(0.02, 0.08)
        # reference: velocities from the geometry, shifted so the middle axle moves as given
        rel = ROVER.axle_velocities(pose, rates)
        v_m = v_mid * np.array([math.cos(gamma_mid), math.sin(gamma_mid)])
        v_r = rel[REAR] + v_m - rel[1]
        args = (
            pose.rocker_pitch,
            pose.bogie_pitch,
            rates.rocker_pitch_rate,
            rates.bogie_pitch_rate,
        )
        gamma, _, offset = chain.rear_direction(*args, v_mid, gamma_mid, 1.0)
        assert gamma == pytest.approx(math.atan2(v_r[1], v_r[0]), abs=1e-12)
        axles = ROVER.side_geometry(pose).axles
        assert offset == pytest.approx(axles[REAR, 0] - axles[1, 0], abs=1e-12)
        # variance: one input at a time against a numerical derivative
        stds = (0.01, 0.002, 0.003, 0.004, 0.005)
        _, var, _ = chain.rear_direction(*args, v_mid, gamma_mid, 1.0, stds)
        h = 1e-7
        body, rock, bog = rates.body_pitch_rate, rates.rocker_rate, rates.bogie_rate
        variants = [
            (
                pose.rocker_pitch,
                pose.bogie_pitch,
                body + rock,
                body + rock + bog,
                v_mid,
                gamma_mid + h,
            ),
            (
                pose.rocker_pitch,
                pose.bogie_pitch,
                body + rock,
                body + rock + bog,
                v_mid + h,
                gamma_mid,
            ),
            (
                pose.rocker_pitch,
                pose.bogie_pitch,
                body + h + rock,
                body + h + rock + bog,
                v_mid,
                gamma_mid,
            ),
            (
                pose.rocker_pitch,
                pose.bogie_pitch,
                body + rock + h,
                body + rock + h + bog,
                v_mid,
                gamma_mid,
            ),
            (
                pose.rocker_pitch,
                pose.bogie_pitch,
                body + rock,
                body + rock + bog + h,
                v_mid,
                gamma_mid,
            ),
        ]
        numeric = sum(
            (((chain.rear_direction(*v, 1.0)[0] - gamma) / h) * sd) ** 2
            for v, sd in zip(variants, stds, strict=True)
        )
        assert var == pytest.approx(numeric, rel=1e-4)


@pytest.mark.parametrize("dropped", ["everything", "bogie encoders"])
def test_rear_odometry_covers_dropouts(side_truth: SideTruth, dropped: str) -> None:
    # The rear filter places the rear wheel on the remembered ground by the middle wheel's
    # odometry: a dropout (of everything, or of the pose alone) must not lose distance.
    ms = side_measurements(side_truth, ROVER)
    true_dx = float(side_truth.axles[-1, 1, 0] - side_truth.axles[0, 1, 0])
    mask = np.random.default_rng(0).random(len(ms)) < 0.05
    nan2 = np.full(2, math.nan)
    if dropped == "everything":
        drop = {
            "body_pitch": math.nan,
            "body_pitch_rate": math.nan,
            "rocker_angles": nan2,
            "bogie_angles": nan2,
            "wheel_rates": np.full(6, math.nan),
        }
    else:
        drop = {"bogie_angles": nan2}
    est = ESTIMATORS.make("ekf", ROVER, EXACT)
    for m, d in zip(ms, mask, strict=True):
        est.step(replace(m, **drop) if d else m)  # type: ignore[arg-type]
    for side in est.sides:  # type: ignore[attr-defined]
        assert side._x_mid == pytest.approx(true_dx, abs=2e-3)


def test_a_chain_with_another_pair_estimator_gets_none_of_the_class_tuning() -> None:
    # EKFMapChain's default tuning is for ekf-map; choosing another pair must not pass it on.
    for name, pair in (("ekf-map", "ekf"), ("ekf", "ekf-map"), ("ekf", "kinematic")):
        est = ESTIMATORS.make(name, ROVER, EXACT, pair=pair)
        assert est.sides[0].pair.name == pair  # type: ignore[attr-defined]
        # ... but whichever pair filter it runs, the chain does not learn the speed scale
        # (the pair estimators do by default).
        assert getattr(est.sides[0].pair, "speed_scale_std", None) is None  # type: ignore[attr-defined]
    for name in ("ekf", "ekf-map"):
        assert ESTIMATORS.make(name, ROVER, EXACT).sides[0].pair.speed_scale_std is None  # type: ignore[attr-defined]
        learning = ESTIMATORS.make(name, ROVER, EXACT, pair_params={"speed_scale_std": 0.05})
        assert learning.sides[0].pair.speed_scale_std == 0.05  # type: ignore[attr-defined]


def test_the_initial_spread_reaches_both_filters() -> None:
    est = ESTIMATORS.make("ekf", ROVER, EXACT)
    side = est.sides[0]  # type: ignore[attr-defined]
    assert side.pair.initial_angle_std == pytest.approx(math.radians(10.0))  # EKFChain's
    assert side.initial_rear_std == pytest.approx(math.radians(10.0))
    wide = ESTIMATORS.make("ekf", ROVER, EXACT, initial_angle_std=math.radians(20.0))
    assert wide.sides[0].pair.initial_angle_std == pytest.approx(math.radians(20.0))  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match="initial angle spread"):
        ESTIMATORS.make("ekf", ROVER, EXACT, initial_angle_std=-1.0)


def _worst_errors_with_a_bogie_spike(
    truth: SideTruth, sample: int, seed: int, steps: int | None = None, **params: object
) -> tuple[list[float], object]:
    """Worst angle error [rad] of ``ekf`` on the noisy side log (its first ``steps`` samples)
    without and with a 20-sigma spike on one bogie encoder at ``sample``; and the estimator of
    the spiked run."""
    angles_true = np.concatenate([truth.contact_angles[:steps]] * 2, axis=1)
    clean = _noisy(side_measurements(truth, ROVER), seed=seed)[:steps]
    bogies = clean[sample].bogie_angles.copy()
    bogies[1] += 20.0 * NOISY.joint_std
    spiked = list(clean)
    spiked[sample] = replace(clean[sample], bogie_angles=bogies)
    worst = []
    for ms in (clean, spiked):
        est = ESTIMATORS.make("ekf", ROVER, NOISY, **params)
        angles = np.array([est.step(m).contact_angles for m in ms])
        worst.append(float(np.max(np.abs(angles - angles_true))))
    return worst, est


@pytest.mark.parametrize("gate", [True, False])
@pytest.mark.parametrize("sample", [1, 2, 5])
def test_a_joint_encoder_spike_at_the_start_does_not_throw_the_chain(
    gate: bool, sample: int, side_truth: SideTruth
) -> None:
    # A rate fitted to the first three joint-encoder samples is far noisier than the pair noise
    # assumes, and a spike in them makes a rate of tens of degrees per second: the pair's pitch
    # rate and the rear direction wait for a full fit window. Checked without the outlier gate
    # too. Before the fix, a spike at sample 2 (the first three-sample fit) cost 54-82 deg, with
    # the gate or without; now it costs nothing on these seeds.
    params = {} if gate else {"pair_params": {"outlier_sigmas": None}}
    for seed in range(4):
        worst, _ = _worst_errors_with_a_bogie_spike(side_truth, sample, seed, 50, **params)
        assert worst[1] < worst[0] + math.radians(3.0), (seed, np.degrees(worst))


@pytest.mark.parametrize("rate", [24.0, 50.0, 100.0])
def test_a_rate_fit_is_full_once_its_window_has_filled_at_any_rate(rate: float) -> None:
    fitted = RateFit(math.radians(0.1))
    dt = 1.0 / rate
    full = [fitted.update(k * dt, 0.01 * k, math.nan, None) and fitted.full for k in range(40)]
    first = full.index(True)
    assert all(full[first:])  # stays full at a steady rate
    # Not before the window holds as many samples as it ever can (it keeps 0.2 s of them).
    assert first * dt <= 0.2 + 1e-9 < (first + 1) * dt


def test_a_rate_fit_stays_full_under_jitter_and_empties_after_a_dropout() -> None:
    rng = np.random.default_rng(0)
    fitted = RateFit(math.radians(0.1))
    t = 0.02 * np.arange(200) + rng.uniform(-0.003, 0.003, 200)
    full = [
        fitted.update(float(tk), 0.01 * k, math.nan, None) and fitted.full for k, tk in enumerate(t)
    ]
    assert all(full[20:])
    # 0.6 s without the angle: the first samples back are too few to fit, so not full.
    fitted.update(float(t[-1]) + 0.62, 0.0, math.nan, None)
    assert not fitted.full
    # A measured rate is always full.
    fitted.update(float(t[-1]) + 0.64, 0.0, 0.1, 0.01)
    assert fitted.full


def _from_rest(t: np.ndarray) -> np.ndarray:
    """Standing for 0.3 s, then up to 5 cm/s over 0.5 s."""
    return 0.05 * np.clip((np.asarray(t) - 0.3) / 0.5, 0.0, 1.0)


@pytest.mark.parametrize("sample", [1, 3, 8, 15])
def test_a_bogie_encoder_spike_in_a_standing_start_does_not_throw_the_chain(
    sample: int,
) -> None:
    # At rest nothing corrects a wrong angle quickly. A 20-sigma bogie spike (2 deg) anywhere in
    # the first 0.3 s went into the bogie rate's line fit and, once the window was full, tilted
    # the pair's pitch rate and the rear direction for a whole window: 5-13 deg extra error on
    # average over these seeds, 28 deg at worst. The rate fits now leave such samples out.
    profile = Sines.of([0.02, 0.006], [0.9, 0.37], [0.0, 1.0])
    truth_side = PlanarSide(profile, ROVER).trajectory(np.arange(0.0, 3.0, 0.02), _from_rest)
    for seed in range(4):
        worst, est = _worst_errors_with_a_bogie_spike(truth_side, sample, seed)
        assert worst[1] < worst[0] + math.radians(1.0), (seed, np.degrees(worst))
        assert est.sides[1]._bogie_rate.spikes == 1  # type: ignore[attr-defined]


@pytest.mark.parametrize("rate", [20.0, 24.0, 50.0])
def test_a_rate_fit_finds_a_spike_down_to_20_hz(rate: float) -> None:
    std = math.radians(0.1)
    t = np.arange(0.0, 1.0, 1.0 / rate)
    angle = 0.05 * t
    angle[len(t) // 2] += 20.0 * std
    fitted = RateFit(std)
    for tk, a in zip(t, angle, strict=True):
        fitted.update(float(tk), float(a), math.nan, None)
    assert fitted.spikes == 1


def test_a_rate_fit_leaves_a_spike_out_and_follows_a_change_of_level() -> None:
    rng = np.random.default_rng(1)
    std = math.radians(0.1)
    t = 0.02 * np.arange(100)
    angle = 0.2 * np.sin(2.0 * t) + std * rng.standard_normal(t.size)  # 0.4 rad/s at most
    clean, spiked = RateFit(std), RateFit(std)
    glitch = angle.copy()
    glitch[[2, 40]] += 20.0 * std  # one among the first samples, one later on
    for k in range(t.size):
        expected, _ = clean.update(float(t[k]), float(angle[k]), math.nan, None)
        got, _ = spiked.update(float(t[k]), float(glitch[k]), math.nan, None)
        if k >= 5:  # each window lacks at most the spike: within the fit's noise of the clean
            assert abs(got - expected) < 0.02, k
    assert (clean.spikes, spiked.spikes) == (0, 2)
    # A real change of level (a wheel dropping off a step): after a run of more than two
    # outlying samples the window restarts from them and follows the new level.
    level = RateFit(std)
    for k in range(30):
        level.update(0.02 * k, 0.0 if k < 15 else 0.1, math.nan, None)
    assert level.spikes == 0
    assert level._fit.predict(0.6)[0] == pytest.approx(0.1)  # type: ignore[index]


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_a_long_stop_leaves_the_rear_angle_where_it_was(name: str, side_truth: SideTruth) -> None:
    """Standing still, the rear filter learns nothing: neither from the memory (the same
    remembered ground, read again every step) nor from the direction of a velocity that is
    noise. The 8 s drive over the sines ends in a 30 s stop with noisy sensors; over the stop
    the rear estimate moves by well under a degree on every seed. (Before session 23 the
    memory, read each step, pulled it to the ground the middle wheel had remembered there,
    and the odd noise reading above the per-sample speed test turned it: a Sojourner's rear
    estimate went from 9° to 18° in a 20 s stall.)"""
    drive = side_measurements(side_truth, ROVER)
    last = drive[-1]
    dt = 0.02
    stop = [
        replace(last, t=last.t + dt * (k + 1), body_pitch_rate=0.0, wheel_rates=np.zeros(6))
        for k in range(round(30.0 / dt))
    ]
    moved = []
    for seed in range(4):
        ms = _noisy(drive + stop, seed)
        est = ESTIMATORS.make(name, ROVER, NOISY)
        rear = np.array([est.step(m).contact_angles[[0, 3]] for m in ms])
        settled = len(drive) + round(1.0 / dt)  # the stop tests' windows have filled
        moved.append(np.max(np.abs(rear[settled:] - rear[settled]), axis=0))
    assert np.degrees(np.max(moved)) < 0.2, np.degrees(moved)


def test_a_crawl_too_slow_to_end_a_stop_still_counts_its_distance(side_truth: SideTruth) -> None:
    """After a stop long enough for the stop test's hysteresis, a crawl at 0.8 mm/s (below the
    speed that ends the stop) keeps the odometry the terrain memory is read by: the middle
    wheel's distance grows by the crawl's 16 mm within 3 mm. (A first version of session
    23's fix stopped the odometry while standing, and lost all of it.)"""
    drive = side_measurements(side_truth, ROVER)
    last, dt, crawl = drive[-1], 0.02, 0.0008
    r = ROVER.wheel_radius
    stop = [
        replace(last, t=last.t + dt * (k + 1), body_pitch_rate=0.0, wheel_rates=np.zeros(6))
        for k in range(100)
    ]
    slow = [
        replace(
            last,
            t=stop[-1].t + dt * (k + 1),
            body_pitch_rate=0.0,
            wheel_rates=np.full(6, crawl / r),
        )
        for k in range(1000)
    ]
    est = ESTIMATORS.make("ekf", ROVER, NOISY)
    side = est.sides[0]  # type: ignore[attr-defined]
    for m in _noisy(drive + stop, 5):
        est.step(m)
    assert side._stops.both_stopped
    before = side._x_mid
    for m in _noisy(slow, 6):
        est.step(m)
    assert side._stops.both_stopped  # the crawl never ended the stop ...
    assert side._x_mid - before == pytest.approx(
        crawl * 1000 * dt, abs=0.003
    )  # ... nor its distance


def _rocking(last: RoverMeasurement, seconds: float, pitch_lag: int) -> list[RoverMeasurement]:
    """A side rocking on the spot after ``last``: the wheels turn ±0.02 m/s, their sign
    flipping every two samples, and the body pitches ±0.5° with its bogie countering, the
    pitch's flips ``pitch_lag`` samples behind the wheels'. The wheels do not roll on the
    ground, so the rear velocity's direction is not the ground's."""
    dt, r = 0.02, ROVER.wheel_radius
    out = []
    for k in range(round(seconds / dt)):
        s = 1.0 if (k // 2) % 2 == 0 else -1.0
        q = 1.0 if ((k + pitch_lag) // 2) % 2 == 0 else -1.0
        out.append(
            replace(
                last,
                t=last.t + dt * (k + 1),
                body_pitch=last.body_pitch + q * math.radians(0.5),
                body_pitch_rate=q * math.radians(10.0),
                bogie_angles=last.bogie_angles - q * math.radians(0.5),
                wheel_rates=np.full(6, s * 0.02 / r),
            )
        )
    return out


def _rear_moved(
    side_truth: SideTruth, rocking: list[RoverMeasurement], seed: int, **params: object
) -> tuple[np.ndarray, int]:
    """How far [deg] each rear estimate moves over ``rocking`` after the drive, and how many
    directions the rear gates left out."""
    drive = side_measurements(side_truth, ROVER)
    est = ESTIMATORS.make("ekf", ROVER, NOISY, **params)
    rear = np.array([est.step(m).contact_angles[[0, 3]] for m in _noisy(drive + rocking, seed)])
    k = len(drive)
    gated = sum(side.gated for side in est.sides)  # type: ignore[attr-defined]
    return np.degrees(np.max(np.abs(rear[k:] - rear[k - 1]), axis=0)), gated


def test_the_rear_gate_leaves_out_the_directions_of_a_rocking_rover(
    side_truth: SideTruth,
) -> None:
    """Rocking at a face, the rear velocity's direction swings between about −74° and +36°
    on level ground. Taken at its stated spread it throws the rear estimate 34–39° off in
    10 s; behind the innovation gate it moves less than half as far: the directions that
    get through are those taken once the gate has been shut for ``rear_gate_hold`` (0.5 s),
    which lets a real change of ground in."""
    rocking = _rocking(side_measurements(side_truth, ROVER)[-1], 10.0, pitch_lag=1)
    for seed in range(3):
        open_, none_gated = _rear_moved(side_truth, rocking, seed, rear_gate=math.inf)
        shut, gated = _rear_moved(side_truth, rocking, seed, rear_gate=3.0)
        assert none_gated == 0 and gated > 100
        assert np.all(open_ > 25.0) and np.all(shut < 0.5 * open_), (open_, shut)


def test_the_rear_gate_lets_directions_that_agree_in_after_its_hold(
    side_truth: SideTruth,
) -> None:
    """Directions that agree on a new angle (here about −72°) are left out, but one gets in
    each time the gate has been shut for its hold, so the estimate follows them, slowly:
    21–24° of the way in 4 s (the terrain memory carries a real change of ground faster).
    With an endless hold it would never follow."""
    rocking = _rocking(side_measurements(side_truth, ROVER)[-1], 4.0, pitch_lag=0)
    followed, _ = _rear_moved(side_truth, rocking, 0, rear_gate=3.0)
    stuck, _ = _rear_moved(side_truth, rocking, 0, rear_gate=3.0, rear_gate_hold=math.inf)
    assert np.all(followed > 15.0) and np.all(stuck < 2.0), (followed, stuck)


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("rear_gate", 0.0, "rear_gate must be a number > 0"),
        ("rear_gate", math.nan, "rear_gate must be a number > 0"),
        ("rear_gate_hold", -1.0, "rear_gate_hold must be a number >= 0"),
    ],
)
def test_rear_gate_settings_are_checked(key: str, value: float, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        SideChain(ROVER, NOISY, lambda b, n: PAIR_ESTIMATORS.make("ekf", b, n), **{key: value})


def test_the_rear_filter_starts_again_after_a_gap() -> None:
    """After 7 s of rows with no reading the bogie pair starts afresh but the rear filter
    carried on, its spread frozen at 0.9°: the 3σ gate then left the right directions out,
    16° off in the second after (a review's case). It starts again now, as the pair does."""
    profile = Sines.of([0.02, 0.006], [0.9, 0.37], [0.0, 1.0])
    truth = PlanarSide(profile, ROVER).trajectory(np.arange(0.0, 30.0, 0.02), 0.05)
    ms = _noisy(side_measurements(truth, ROVER), 0)
    nan2 = np.full(2, math.nan)
    blank = {
        "body_pitch": math.nan,
        "body_pitch_rate": math.nan,
        "rocker_angles": nan2,
        "bogie_angles": nan2,
        "wheel_rates": np.full(6, math.nan),
    }
    est = ESTIMATORS.make("ekf", ROVER, NOISY)
    out = [est.step(replace(m, **blank) if 500 <= k < 850 else m) for k, m in enumerate(ms)]  # type: ignore[arg-type]
    assert [side.rear_restarts for side in est.sides] == [1, 1]  # type: ignore[attr-defined]
    assert out[850].status[0] == out[850].status[3] == EstimateStatus.RESTARTED
    angles = np.array([o.contact_angles for o in out[850:900]])
    error = np.degrees(np.abs(angles[:, [0, 3]] - truth.contact_angles[850:900, [0]]))
    assert float(error.max()) < 10.0
    # As at a start: until a direction comes in (the fitted joint rates need a new window)
    # its spread is the initial one (10° for ekf), not the one before the gap; and it then
    # grows by one row's travel, not by the 7 s of the gap (a mutation review's cases).
    assert out[499].contact_angle_std[0] < math.radians(3.0)
    assert out[850].contact_angle_std[0] == pytest.approx(math.radians(10.0))
    assert out[850].contact_angle_std[3] == pytest.approx(math.radians(10.0))
    assert out[851].contact_angle_std[0] == pytest.approx(math.radians(10.0), abs=math.radians(0.2))


def test_a_misspelt_pair_setting_is_named_with_its_close_match() -> None:
    # Through the Python API it was a bare TypeError from the pair filter's constructor.
    from traction.errors import UnknownParameterError

    rover = RockerBogie.preset("fsrl-microrover")
    with pytest.raises(UnknownParameterError, match="did you mean 'curvature_psd'"):
        ESTIMATORS.make("ekf", rover, NOISY, pair_params={"curvature_pds": 1.0})


def test_a_rover_estimator_given_as_the_chain_s_pair_is_named_as_such() -> None:
    with pytest.raises(ConfigError, match="pair 'truth' is a rover \\(six-wheel\\) estimator"):
        ESTIMATORS.make("ekf", ROVER, NOISY, pair="truth")
    with pytest.raises(UnknownNameError, match="did you mean 'ekf'"):
        ESTIMATORS.make("ekf", ROVER, NOISY, pair="ekff")


def test_the_rear_filter_s_scalar_update_and_the_pair_s_noise() -> None:
    # A mutation review: the rear filter's measurement variance doubled, or the pair pitch's
    # joint noise counted once, passed every test (the rear's check was < 0.6 × flat).
    side = SideChain(ROVER, NOISY, lambda b, n: PAIR_ESTIMATORS.make("ekf", b, n))
    side._gamma_rear, side._var_rear = 0.1, 0.04
    side._kalman(0.3, 0.01)  # prior 0.1 ± 0.2, reading 0.3 ± 0.1
    assert side._gamma_rear == pytest.approx(0.1 + 0.8 * 0.2)
    assert side._var_rear == pytest.approx(1.0 / (1.0 / 0.04 + 1.0 / 0.01))
    # The bogie pair's pitch is body pitch + rocker + bogie encoder: their variances add.
    expected = math.sqrt(NOISY.pitch_std**2 + 2.0 * NOISY.joint_std**2)
    assert side.pair_noise.pitch_std == pytest.approx(expected)
    wheel = math.hypot(ROVER.wheel_radius * NOISY.wheel_rate_std, NOISY.slip_speed_std)
    assert side.pair_noise.speed_std == pytest.approx(wheel)


def test_a_random_pair_estimator_in_a_chain_is_seeded_through_it(side_truth: SideTruth) -> None:
    # A chain built its pair estimators without an rng: a random one ran unseeded, and the
    # same trial seed gave other results.
    ms = _noisy(side_measurements(side_truth, ROVER), seed=3)[:200]
    pair = "tests.plugins:JitterPairEstimator"

    def run(seed: int) -> np.ndarray:
        est = ESTIMATORS.make_seeded(seed, "ekf", ROVER, NOISY, pair=pair)
        first = np.array([est.step(m).contact_angles for m in ms])
        est.reset()
        again = np.array([est.step(m).contact_angles for m in ms])
        np.testing.assert_array_equal(first, again)  # reset() rewinds the streams
        return first

    a, b, other = run(0), run(0), run(1)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, other)


# --- from a mutation review (session 32): each test kills a mutation the suite missed ---


def _resplit(ms):
    """The same drive with part of the body pitch moved into the rockers (from t = 1 s): the
    rocker pitch (body + rocker), and so every link and wheel, is unchanged."""
    out = []
    for m in ms:
        t = m.t
        d = 0.05 * math.sin(2.0 * (t - 1.0)) if t > 1.0 else 0.0
        dr = 0.1 * math.cos(2.0 * (t - 1.0)) if t > 1.0 else 0.0
        out.append(
            replace(
                m,
                body_pitch=m.body_pitch - d,
                body_pitch_rate=m.body_pitch_rate - dr,
                rocker_angles=m.rocker_angles + d,
                rocker_rates=m.rocker_rates + dr,
            )
        )
    return out


@pytest.mark.parametrize("name", ["ekf", "kinematic"])
def test_only_the_rocker_pitch_matters_not_how_it_splits_into_body_and_rocker(
    name: str, side_truth: SideTruth
) -> None:
    """A side's links hang from the rocker: body pitch and rocker angle enter only through
    their sum (and their rates through theirs). Moving pitch from the body into both rockers
    changes no estimate."""
    ms = side_measurements(side_truth, ROVER)[:300]
    a, b = ESTIMATORS.make(name, ROVER, EXACT), ESTIMATORS.make(name, ROVER, EXACT)
    for m, n in zip(ms, _resplit(ms), strict=True):
        ea, eb = a.step(m), b.step(n)
        np.testing.assert_allclose(eb.contact_angles, ea.contact_angles, atol=1e-9, rtol=0)


def test_each_side_is_estimated_from_its_own_columns(side_truth: SideTruth) -> None:
    """Left and right on different ground (the right side a second behind): each side's
    estimates are those of a chain fed that side's columns on the left."""
    ms = side_measurements(side_truth, ROVER)
    lag = 50
    both, solo = ESTIMATORS.make("ekf", ROVER, EXACT), ESTIMATORS.make("ekf", ROVER, EXACT)
    for k in range(lag, 300):
        m, late = ms[k], ms[k - lag]
        mixed = replace(
            m,
            rocker_angles=np.array([0.0, 0.02]),
            bogie_angles=np.array([m.bogie_angles[0], late.bogie_angles[1]]),
            bogie_rates=np.array([m.bogie_rates[0], late.bogie_rates[1]]),
            wheel_rates=np.concatenate([m.wheel_rates[:3], late.wheel_rates[3:]]),
        )
        right = replace(
            mixed,
            rocker_angles=mixed.rocker_angles[::-1].copy(),
            bogie_angles=mixed.bogie_angles[::-1].copy(),
            bogie_rates=mixed.bogie_rates[::-1].copy(),
            rocker_rates=mixed.rocker_rates[::-1].copy(),
            wheel_rates=np.concatenate([mixed.wheel_rates[3:], mixed.wheel_rates[:3]]),
        )
        e, s = both.step(mixed), solo.step(right)
        np.testing.assert_array_equal(e.contact_angles[3:], s.contact_angles[:3])
        np.testing.assert_array_equal(e.contact_angles[:3], s.contact_angles[3:])


def test_a_bogie_whose_axles_are_not_level_is_solved_exactly() -> None:
    """The pair's pitch is the bogie pitch plus the axle line's offset (``bogie_pair_offset``):
    both presets have level bogie axles (offset 0), so a rover whose front axle sits 1 cm
    above the middle one checks that the offset is applied."""

    rover = replace(ROVER, front_axle=(ROVER.front_axle[0], ROVER.front_axle[1] + 0.01))
    assert abs(rover.bogie_pair_offset) > 0.05
    profile = Sines.of([0.02, 0.006], [0.9, 0.37], [0.0, 1.0])
    truth = PlanarSide(profile, rover).trajectory(np.arange(0.0, 4.0, 0.02), 0.05)
    est = ESTIMATORS.make("kinematic", rover, EXACT)
    outs = [est.step(m) for m in side_measurements(truth, rover)]
    angles = np.array([o.contact_angles for o in outs])
    ok = np.array([[s == EstimateStatus.OK for s in o.status] for o in outs])
    want = np.concatenate([truth.contact_angles] * 2, axis=1)
    assert ok.mean() > 0.9
    assert np.max(np.abs(angles - want)[ok]) < 1e-6


def test_a_wheel_standing_on_the_ground_stands_whatever_its_bogie_does() -> None:
    """Encoders read the spin relative to the wheel's link: a rover standing still with its
    bogie rocking reads the bogie's rate on the middle and front encoders and nothing on the
    rear one (on the rocker). Every wheel is standing: the rear wheel's status says so."""

    est = ESTIMATORS.make("ekf", ROVER, EXACT)
    for k in range(100):
        t = 0.02 * k
        b = 0.05 * math.sin(3.0 * t)
        db = 0.15 * math.cos(3.0 * t)
        m = RoverMeasurement(
            t=t,
            body_pitch=0.0,
            body_pitch_rate=0.0,
            rocker_angles=np.zeros(2),
            bogie_angles=np.full(2, b),
            wheel_rates=np.array([0.0, db, db, 0.0, db, db]),
            rocker_rates=np.zeros(2),
            bogie_rates=np.full(2, db),
        )
        e = est.step(m)
    assert e.status[0] == EstimateStatus.STATIONARY
    assert e.status[3] == EstimateStatus.STATIONARY


def _still(t: float, pitch: float = 0.0, rates=(0.0,) * 6, gyro: bool = True):

    return RoverMeasurement(
        t=t,
        body_pitch=pitch,
        body_pitch_rate=0.0 if gyro else math.nan,
        rocker_angles=np.zeros(2),
        bogie_angles=np.zeros(2),
        wheel_rates=np.array(rates, float),
        rocker_rates=np.zeros(2),
        bogie_rates=np.zeros(2),
    )


def test_standing_on_a_slope_the_rear_wheel_takes_the_body_pitch() -> None:
    """With no direction to go by (standing still from the start) the rear angle is the
    flat-ground guess, the body pitch: on a 10° slope, 10°."""
    est = ESTIMATORS.make("ekf", ROVER, EXACT)
    for k in range(20):
        e = est.step(_still(0.02 * k, math.radians(10.0)))
    assert e.contact_angles[0] == pytest.approx(math.radians(10.0))
    assert e.contact_angles[3] == pytest.approx(math.radians(10.0))


@pytest.mark.parametrize("speed", [0.05, -0.05])
def test_the_rear_wheel_is_not_standing_while_the_middle_wheel_rolls(speed: float) -> None:
    """The stop test needs the rear and the middle wheel both standing, either way of travel:
    a rear encoder reading nothing while the middle wheel rolls is no stop."""

    w = speed / ROVER.wheel_radius
    est = ESTIMATORS.make("ekf", ROVER, EXACT)
    for k in range(50):
        e = est.step(_still(0.02 * k, rates=(0.0, w, w, 0.0, w, w)))
    assert e.status[0] != EstimateStatus.STATIONARY
    assert e.status[3] != EstimateStatus.STATIONARY


def test_without_a_gyro_no_direction_is_taken_before_the_body_rate_fit_is_full() -> None:
    """No gyro, encoder rates given: the joint rates are measured from the first row but the
    body rate is a line fit, far noisier than stated over its first samples; the rear filter
    keeps its prior (10° for ``ekf``) until that fit's window has filled (0.2 s)."""
    noise = replace(EXACT, pitch_rate_std=None)
    est = ESTIMATORS.make("ekf", ROVER, noise)
    w = 0.05 / ROVER.wheel_radius
    stds = [
        est.step(_still(0.02 * k, rates=(w,) * 6, gyro=False)).contact_angle_std[0]
        for k in range(8)
    ]
    np.testing.assert_allclose(stds[1:], math.radians(10.0), atol=math.radians(0.1))


def test_the_rear_spread_grows_over_a_rear_encoder_dropout() -> None:
    """The rear angle's variance grows with the rear wheel's travel; a second without its
    encoder (the rear speed missing) leaves a gap that the next row covers: the spread stated
    then is about twice the spread before the dropout, not one row's growth."""

    profile = Sines.of([0.02, 0.006], [0.9, 0.37], [0.0, 1.0])
    truth = PlanarSide(profile, ROVER).trajectory(np.arange(0.0, 6.0, 0.02), 0.05)
    est = ESTIMATORS.make("ekf", ROVER, NOISY)
    out = []
    for k, m in enumerate(_noisy(side_measurements(truth, ROVER), 0)[:260]):
        if 200 <= k < 250:
            w = m.wheel_rates.copy()
            w[[0, 3]] = math.nan
            m = replace(m, wheel_rates=w)
        out.append(est.step(m))
    before, after = out[199].contact_angle_std[0], out[250].contact_angle_std[0]
    assert after > 1.5 * before, (math.degrees(before), math.degrees(after))


def test_a_run_of_two_spikes_is_left_out_and_a_run_of_three_is_a_change_of_level() -> None:
    """``_SPIKE_RUN`` (2): two outlying samples in a row are spikes, left out of the fit; a
    third in a row makes the run a change of level, from which the window restarts."""
    from traction.estimation.chain import RateFit

    std = math.radians(0.1)
    two = RateFit(std)
    for k in range(40):
        a = 20.0 * std if k in (20, 21) else 0.0
        rate, _ = two.update(0.02 * k, a, math.nan, None)
    assert two.spikes == 2
    assert rate == pytest.approx(0.0, abs=1e-9)  # the flat line, untouched by the spikes
    three = RateFit(std)
    for k in range(23):
        three.update(0.02 * k, 20.0 * std if k >= 20 else 0.0, math.nan, None)
    assert three.spikes == 0
    assert three._fit.predict(0.44)[0] == pytest.approx(20.0 * std)  # type: ignore[index]


def test_reset_forgets_a_stop_and_the_gate_s_count(side_truth: SideTruth) -> None:
    """reset() forgets everything: after a drive that ends rocking on the spot (directions
    gated) and then standing 2 s (a stop), a reset chain gives what a new one gives."""

    ms = _noisy(side_measurements(side_truth, ROVER), 0)
    rocking = _rocking(ms[150], 2.0, pitch_lag=1)
    standing = [
        replace(rocking[-1], t=rocking[-1].t + 0.02 * (k + 1), wheel_rates=np.zeros(6))
        for k in range(100)
    ]
    used = ESTIMATORS.make("ekf", ROVER, NOISY)
    for m in ms[:150] + rocking + standing:
        used.step(m)
    assert sum(side.gated for side in used.sides) > 0  # type: ignore[attr-defined]
    used.reset()
    assert [side.gated for side in used.sides] == [0, 0]  # type: ignore[attr-defined]
    fresh = ESTIMATORS.make("ekf", ROVER, NOISY)
    later = standing[-1].t + 0.02  # the clock runs on through the reset
    for m in side_measurements(side_truth, ROVER)[:100]:  # measured rates: directions at once
        m = replace(m, t=m.t + later)
        a, b = used.step(m), fresh.step(m)
        np.testing.assert_array_equal(a.contact_angles, b.contact_angles)
        assert a.status == b.status


def test_rate_fit_clear_forgets_the_last_measured_rate_s_spread() -> None:
    """After clear() the first rate without a measurement or a fit has the initial spread, not
    the last measured rate's (which clear() kept)."""
    fit = RateFit(0.01)
    first = fit.update(0.0, 0.0, math.nan, None)
    for k in range(20):
        fit.update(0.02 * k, 0.001 * k, 0.3, 0.123)
    fit.clear()
    assert fit.update(1.0, 0.0, math.nan, None) == first
