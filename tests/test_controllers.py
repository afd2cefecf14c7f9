"""Contract test over every registered controller, and the traction-qp fallback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction.control import CONTROLLERS, Command, make_controller, traction_controller
from traction.control.traction_qp import TractionSolution
from traction.errors import ConfigError
from traction.estimation import EstimateStatus, RoverEstimate, RoverMeasurement
from traction.rover import RockerBogie

ROVER = RockerBogie.preset("fsrl-microrover")


def _measurement(t: float, rng: np.random.Generator, nan: bool = False) -> RoverMeasurement:
    m = RoverMeasurement(
        t=t,
        body_pitch=0.1 + 0.01 * rng.standard_normal(),
        body_pitch_rate=0.01 * rng.standard_normal(),
        rocker_angles=np.array([0.02, -0.02]),
        bogie_angles=np.array([0.01, 0.01]),
        wheel_rates=1.2 + 0.05 * rng.standard_normal(6),
    )
    if nan:
        m = RoverMeasurement(
            t, math.nan, math.nan, np.full(2, math.nan), np.full(2, math.nan), np.full(6, math.nan)
        )
    return m


def _estimate(angles: np.ndarray) -> RoverEstimate:
    return RoverEstimate(angles, np.full(6, 0.01), (EstimateStatus.OK,) * 6)


@pytest.mark.parametrize("name", CONTROLLERS.names())
def test_contract(name: str) -> None:
    """Same inputs → identical torques, and reset() forgets; NaN inputs → finite torques;
    shape (6,), saturated."""
    _check_contract(lambda: CONTROLLERS.make_seeded(0, name, ROVER, 0.02))


@pytest.mark.parametrize(
    "settings",
    [
        {"rolling_rates": True},
        {"spin_feedforward": True},
        {"rolling_rates": True, "encoder_noise": 0.01},
        {"kinematic_targets": True},
    ],
)
def test_traction_qp_settings_keep_the_contract(settings: dict[str, object]) -> None:
    _check_contract(lambda: make_controller("traction-qp", ROVER, 0.02, **settings))


_CONTRACT_STEPS = 250


def _check_contract(make: object) -> None:
    def run(controller: object) -> np.ndarray:
        rng = np.random.default_rng(0)
        out = []
        for k in range(_CONTRACT_STEPS):  # 5 s: a fault that sets in after a while shows
            m = _measurement(0.02 * k, rng, nan=(k == 10 or 150 <= k < 160))
            angles = np.full(6, 0.1) + 0.02 * rng.standard_normal(6)
            cmd = controller.step(m, _estimate(angles), 0.05)  # type: ignore[attr-defined]
            assert isinstance(cmd, Command)
            out.append(cmd.torques)
        return np.array(out)

    controller = make()  # type: ignore[operator]
    first = run(controller)
    assert first.shape == (_CONTRACT_STEPS, 6), f"torques of shape {first.shape[1:]}, not (6,)"
    bad = np.flatnonzero(~np.all(np.isfinite(first), axis=1))
    assert not bad.size, f"torques not finite from step {bad[:1]} (NaN inputs at 10, 150-159)"
    assert np.all(np.abs(first) <= ROVER.motor_torque_limit + 1e-12), (
        "torques past the motor limit: pass them through self.saturate()"
    )
    controller.reset()
    np.testing.assert_array_equal(
        first, run(controller), err_msg="after reset() the controller did not start afresh"
    )
    np.testing.assert_array_equal(
        first,
        run(make()),  # type: ignore[operator]
        err_msg="two controllers built alike differ (randomness not drawn from the rng "
        "keyword argument, or state shared between instances)",
    )


def test_rolling_rates_take_the_links_rotation_out_of_the_encoder_rates() -> None:
    """With the body pitching at 0.05 rad/s and the rockers and bogies turning at known rates,
    once the fits are full each wheel's rolling rate is its encoder rate less its link's."""
    controller = make_controller("traction-qp", ROVER, 0.02, rolling_rates=True)
    body, rocker, bogie = 0.05, np.array([0.02, -0.01]), np.array([0.03, 0.04])
    for k in range(40):
        t = 0.02 * k
        m = RoverMeasurement(t, body * t, body, rocker * t, bogie * t, np.full(6, 1.5))
        rolling = controller._rolling_rates(m)  # type: ignore[attr-defined]
    rocker_pitch = body + rocker
    bogie_pitch = rocker_pitch + bogie
    want = 1.5 - np.array(
        [
            rocker_pitch[0],
            bogie_pitch[0],
            bogie_pitch[0],
            rocker_pitch[1],
            bogie_pitch[1],
            bogie_pitch[1],
        ]
    )
    np.testing.assert_allclose(rolling, want, atol=1e-9)


def test_encoder_noise_must_be_positive() -> None:
    with pytest.raises(ConfigError, match="encoder_noise must be > 0"):
        make_controller("traction-qp", ROVER, 0.02, encoder_noise=-1.0)


@pytest.mark.parametrize("value", [None, "4", -1.0, math.nan])
def test_traction_qp_gains_must_be_numbers(value: object) -> None:
    with pytest.raises(ConfigError, match="speed_kp must be a number >= 0"):
        make_controller("traction-qp", ROVER, 0.02, speed_kp=value)


def test_traction_qp_flags_unavoidable_slip_and_applies_the_least_slip_prone_torques() -> None:
    controller = make_controller("traction-qp", ROVER, 0.02)
    rng = np.random.default_rng(1)
    # All wheels on an 80° slope: the motors can hold the rover, but only at |T|/N near
    # tan 80° = 5.7, past the optimiser's ratio_limit (1): slip is unavoidable.
    angles = np.full(6, 1.4)
    cmd = controller.step(_measurement(0.0, rng), _estimate(angles), 0.05)
    assert cmd.qp_found == (False, False)
    assert cmd.fallback
    assert [s.split(":", 1)[0] for s in cmd.qp_status] == ["ratio-limit", "ratio-limit"]
    assert all(5.0 < r < 6.5 for r in cmd.max_ratio)
    assert np.all(np.isfinite(cmd.torques))


class _NoDistribution:
    """An optimiser that finds no distribution at all (NaN tractions, as TractionOptimizer
    reports when even its diagnosis fails)."""

    def __init__(self, rover: RockerBogie) -> None:
        self.rover = rover

    def solve(self, pose: object, angles: object, net_force: float = 0.0) -> TractionSolution:
        nan = np.full(3, math.nan)
        return TractionSolution(nan, nan, nan, math.nan, False, "solver: infeasible", 0.0)


def test_traction_qp_splits_the_demand_equally_without_a_distribution(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The documented last resort: each wheel of the side gets a third of ``r`` times the
    side's traction demand (its net force share plus its weight along the mean slope)."""
    monkeypatch.setattr(traction_controller, "TractionOptimizer", _NoDistribution)
    controller = make_controller("traction-qp", ROVER, 0.02, wheel_gain=0.0)
    target = 0.05
    rates = np.full(6, target / ROVER.wheel_radius)  # at the target speed: no speed-loop force
    m = RoverMeasurement(0.0, 0.1, 0.0, np.zeros(2), np.zeros(2), rates)
    angles = np.array([0.1, 0.2, 0.3, 0.0, 0.0, 0.3])
    cmd = controller.step(m, _estimate(angles), target)
    assert cmd.fallback and not any(cmd.qp_found)
    assert cmd.net_force == 0.0
    for side in range(2):
        demand = ROVER.side_weight * math.sin(float(np.mean(angles[3 * side : 3 * side + 3])))
        want = np.full(3, ROVER.wheel_radius * demand / 3.0)
        np.testing.assert_allclose(cmd.torques[3 * side : 3 * side + 3], want, rtol=1e-12)


def test_traction_qp_distributes_by_normal_force_on_a_slope() -> None:
    """On a uniform 20° slope at constant speed the optimal tractions are proportional to the
    normal forces, so the wheels carrying more load get more torque."""
    controller = make_controller("traction-qp", ROVER, 0.02)
    pitch = math.radians(20)
    m = RoverMeasurement(0.0, pitch, 0.0, np.zeros(2), np.zeros(2), np.full(6, 0.05 / 0.035))
    cmd = controller.step(m, _estimate(np.full(6, pitch)), 0.05)
    assert all(cmd.qp_found)
    assert cmd.max_ratio[0] == pytest.approx(math.tan(pitch), rel=1e-6)
    left = cmd.torques[:3]
    assert left[0] > left[2]  # the rear wheel carries the most load on a climb


def test_traction_qp_holds_the_last_pose_through_a_joint_dropout() -> None:
    # A pose dropout must give the force model the last measured pose, not flat and level.
    rng = np.random.default_rng(3)
    first = _measurement(0.0, rng)
    later = _measurement(0.02, rng)
    dropped = RoverMeasurement(
        later.t,
        math.nan,
        later.body_pitch_rate,
        np.full(2, math.nan),
        np.full(2, math.nan),
        later.wheel_rates,
    )
    held = RoverMeasurement(
        later.t,
        first.body_pitch,
        later.body_pitch_rate,
        first.rocker_angles,
        first.bogie_angles,
        later.wheel_rates,
    )
    estimate = _estimate(np.array([0.1, 0.15, 0.2, 0.1, 0.15, 0.2]))
    out = []
    for second in (dropped, held):
        controller = make_controller("traction-qp", ROVER, 0.02)
        controller.step(first, estimate, 0.05)
        out.append(controller.step(second, estimate, 0.05).torques)
    np.testing.assert_allclose(out[0], out[1], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("stall_observer", [True, False])
def test_traction_qp_holds_the_last_angle_through_a_nan_estimate(stall_observer: bool) -> None:
    """A NaN contact angle from a caller's estimator gives the force model the wheel's last
    finite angle (before any, the body pitch: flat ground), not an exception (it raised
    ConfigError from the force model before)."""
    rng = np.random.default_rng(4)
    first, later = _measurement(0.0, rng), _measurement(0.02, rng)
    angles = np.array([0.1, 0.15, 0.2, 0.1, 0.15, 0.2])
    gap = angles.copy()
    gap[2] = math.nan
    out = []
    for second in (gap, angles):
        controller = make_controller("traction-qp", ROVER, 0.02, stall_observer=stall_observer)
        controller.step(first, _estimate(angles), 0.05)
        cmd = controller.step(later, _estimate(second), 0.05)
        assert cmd.model_angles is not None and np.all(np.isfinite(cmd.model_angles))
        out.append(cmd.torques)
    np.testing.assert_array_equal(out[0], out[1])
    # With no finite angle yet, the wheel is taken on flat ground: the body pitch.
    controller = make_controller("traction-qp", ROVER, 0.02, stall_observer=stall_observer)
    cmd = controller.step(first, _estimate(gap), 0.05)
    assert cmd.model_angles is not None
    assert cmd.model_angles[2] == first.body_pitch
    np.testing.assert_array_equal(np.delete(cmd.model_angles, 2), np.delete(angles, 2))


@pytest.mark.parametrize("stall_observer", [True, False])
def test_traction_qp_holds_an_estimate_past_a_vertical_face_at_the_face(
    stall_observer: bool,
) -> None:
    """A contact angle past ±π/2 from a caller's estimator (the ground above the axle) is held
    at ±π/2 for the force model, which refuses such angles; the command is the one the limit
    gives."""
    rng = np.random.default_rng(5)
    first, later = _measurement(0.0, rng), _measurement(0.02, rng)
    angles = np.array([0.1, 0.15, 0.2, 0.1, 0.15, 0.2])
    past, limit = angles.copy(), angles.copy()
    past[[2, 3]] = 2.0, -1.8
    limit[[2, 3]] = 0.5 * math.pi, -0.5 * math.pi
    commands = []
    for given in (past, limit):
        controller = make_controller("traction-qp", ROVER, 0.02, stall_observer=stall_observer)
        controller.step(first, _estimate(angles), 0.05)
        commands.append(controller.step(later, _estimate(given), 0.05))
    assert commands[0].model_angles is not None
    np.testing.assert_array_equal(commands[0].model_angles, limit)
    np.testing.assert_array_equal(commands[0].torques, commands[1].torques)
    assert np.all(np.isfinite(commands[0].torques))


@pytest.mark.parametrize("name", CONTROLLERS.names())
@pytest.mark.parametrize("target", [math.nan, math.inf])
def test_a_non_finite_target_speed_is_refused(name: str, target: float) -> None:
    """A NaN target read as full acceleration in traction-qp before (min(max_accel, nan))."""
    controller = make_controller(name, ROVER, 0.02)
    with pytest.raises(ConfigError, match="target_speed"):
        controller.step(_measurement(0.0, np.random.default_rng(0)), _estimate(np.zeros(6)), target)


def test_the_control_period_may_be_a_numpy_scalar() -> None:
    from traction.control.base import check_period

    assert check_period(np.float32(0.02)) == pytest.approx(0.02)
    with pytest.raises(ConfigError, match="positive period"):
        check_period(True)


def test_kinematic_targets_keep_every_wheel_on_the_ground() -> None:
    """On uniform ground every wheel turns at v*/r; on uneven ground the targets are the
    tangential speeds of a rigid motion of the side with no normal velocity at any wheel."""
    from traction.control.statics import equilibrium
    from traction.rover import SidePose

    controller = make_controller("traction-qp", ROVER, 0.02, kinematic_targets=True)
    v, r = 0.05, ROVER.wheel_radius
    for angles, pitch in ((np.zeros(6), 0.0), (np.full(6, math.radians(20)), math.radians(20))):
        controller._pose = [SidePose(pitch, 0.0, 0.0)] * 2  # type: ignore[attr-defined]
        rates = controller._kinematic_rates(v, angles)  # type: ignore[attr-defined]
        np.testing.assert_allclose(rates, v / r, rtol=1e-12)
    pose = SidePose(0.05, 0.02, -0.03)
    controller._pose = [pose] * 2  # type: ignore[attr-defined]
    angles = np.array([0.0, 0.1, 0.3, 0.05, 0.2, -0.1])
    rates = controller._kinematic_rates(v, angles)  # type: ignore[attr-defined]
    for side in range(2):
        A, _ = equilibrium(ROVER, pose, angles[3 * side : 3 * side + 3])
        J = A.T
        speeds = r * rates[3 * side : 3 * side + 3]
        # The speeds are J's tangent rows applied to a motion whose normal rows vanish.
        q = np.linalg.solve(np.vstack([J[3:], J[:1]]), np.array([0.0, 0.0, 0.0, speeds[0]]))
        np.testing.assert_allclose(J[:3] @ q, speeds, rtol=1e-9)
        assert np.median(speeds) == pytest.approx(v)
    assert len(set(np.round(rates[:3], 9))) == 3  # uneven ground: three different rates


def test_kinematic_targets_do_not_combine_with_rolling_rates() -> None:
    with pytest.raises(ConfigError, match="leave rolling_rates off"):
        make_controller("traction-qp", ROVER, 0.02, kinematic_targets=True, rolling_rates=True)


def test_wheel_pi_gains_dead_encoder_and_anti_windup() -> None:
    # WheelPI had no test of its own beyond the contract (a mutation review).
    from traction.control.wheel_pi import WheelPI

    dt, r = 0.02, ROVER.wheel_radius
    pi = WheelPI(ROVER, dt)
    assert pi.kp == pytest.approx(0.25 * ROVER.spin_inertia / dt) and pi.ki == 2.0 * pi.kp
    target = 0.05  # [m/s]
    rates = np.array([0.0, 0.2, 0.4, math.nan, 0.3, 0.1]) * target / r

    def measured(k: int, wheel_rates: np.ndarray) -> RoverMeasurement:
        return RoverMeasurement(dt * k, 0.0, 0.0, np.zeros(2), np.zeros(2), wheel_rates)

    first = pi.step(measured(0, rates), _estimate(np.zeros(6)), target).torques
    error = target / r - np.nan_to_num(rates, nan=target / r)
    np.testing.assert_allclose(first, pi.kp * error)  # from rest: the proportional part
    assert first[3] == 0.0  # a dead encoder: no action on its wheel
    second = pi.step(measured(1, rates), _estimate(np.zeros(6)), target).torques
    np.testing.assert_allclose(second, pi.kp * error + pi.ki * error * dt)  # one step integrated
    # Held against the motor limit (a large error) the integrator stops where the torque is
    # saturated and grows where it is not; once the error turns it acts at once.
    stalled = WheelPI(ROVER, dt, kp=ROVER.motor_torque_limit / (0.5 * target / r))
    stuck = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.9]) * target / r
    for k in range(50):
        torques = stalled.step(measured(k, stuck), _estimate(np.zeros(6)), target).torques
    assert np.all(torques[:5] == ROVER.motor_torque_limit)
    np.testing.assert_array_equal(stalled._integral[:5], np.zeros(5))  # not wound up
    assert stalled._integral[5] > 0.0
    over = np.full(6, 1.5) * target / r  # now too fast: the torques reverse at once
    released = stalled.step(measured(50, over), _estimate(np.zeros(6)), target).torques
    assert np.all(released[:5] < 0.0)


def test_traction_qp_speed_loop_is_a_pi_on_the_median_wheel_speed() -> None:
    dt, r, target = 0.02, ROVER.wheel_radius, 0.05
    c = make_controller("traction-qp", ROVER, dt, stall_observer=False)
    # Five wheels at 0.8 of the target's rate, one spinning at 10 times it: the body speed is
    # the median, 0.8 · target (a mean would read 2.2 · target and brake).
    rates = np.full(6, 0.8 * target / r)
    rates[5] = 10 * target / r
    error = 0.2 * target
    net = []
    for k in range(3):
        m = RoverMeasurement(k * dt, 0.0, 0.0, np.zeros(2), np.zeros(2), rates)
        net.append(c.step(m, _estimate(np.zeros(6)), target).net_force)
    for k, f in enumerate(net):  # F = m (kp e + ki ∫e dt), shared by the two sides
        want = ROVER.total_mass * (c.speed_kp * error + c.speed_ki * error * dt * k)
        assert f == pytest.approx(want, rel=1e-12)
    # The wheel feedback adds k_w (v*/r − ω) to each wheel's QP torque, wheel by wheel: the
    # same controller without it differs by exactly that.
    bare = make_controller("traction-qp", ROVER, dt, stall_observer=False, wheel_gain=0.0)
    for k in range(4):
        m = RoverMeasurement(k * dt, 0.0, 0.0, np.zeros(2), np.zeros(2), rates)
        without = bare.step(m, _estimate(np.zeros(6)), target).torques
    torques = c.step(m, _estimate(np.zeros(6)), target).torques
    lag = c.wheel_gain * (target / r - rates)
    assert np.all(np.abs(torques) < ROVER.motor_torque_limit)  # unsaturated: the sum shows
    np.testing.assert_allclose(torques - without, lag, rtol=1e-6, atol=1e-9)


def test_traction_qp_speed_integral_does_not_wind_up_at_the_acceleration_limit() -> None:
    dt, r, target = 0.02, ROVER.wheel_radius, 0.05
    c = make_controller("traction-qp", ROVER, dt, stall_observer=False, max_accel=0.01)
    still = RoverMeasurement(0.0, 0.0, 0.0, np.zeros(2), np.zeros(2), np.zeros(6))
    for _ in range(200):  # standing still, the demand held at the limit for 4 s
        cmd = c.step(still, _estimate(np.zeros(6)), target)
    assert cmd.net_force == pytest.approx(ROVER.total_mass * 0.01)
    # Once too fast, the demand reverses at once: no integral wound up meanwhile.
    fast = RoverMeasurement(4.0, 0.0, 0.0, np.zeros(2), np.zeros(2), np.full(6, 2 * target / r))
    assert c.step(fast, _estimate(np.zeros(6)), target).net_force < 0.0


def test_traction_qp_gives_each_side_its_own_contact_angles() -> None:
    # Left wheels on a 17° slope, right ones on flat ground (a cross-slope ridge): the left side
    # needs the traction that holds it on the slope, the right side none.
    dt, r, target = 0.02, ROVER.wheel_radius, 0.05
    c = make_controller("traction-qp", ROVER, dt, stall_observer=False, wheel_gain=0.0)
    m = RoverMeasurement(0.0, 0.0, 0.0, np.zeros(2), np.zeros(2), np.full(6, target / r))
    cmd = c.step(m, _estimate(np.array([0.3, 0.3, 0.3, 0.0, 0.0, 0.0])), target)
    assert all(cmd.qp_found)
    assert np.sum(cmd.torques[:3]) > 0.5 * r * ROVER.side_weight * math.sin(0.3)
    assert abs(np.sum(cmd.torques[3:])) < 1e-3 * r * ROVER.side_weight


def test_traction_qp_holds_its_pose_over_a_reading_that_is_no_angle() -> None:
    """A body pitch or joint angle past ±π (a corrupt 1e6 rad reading) is held over, as a
    NaN is: the force model is given the last pose, not one turned a million radians."""
    from dataclasses import replace

    rng = np.random.default_rng(7)
    first, later = _measurement(0.0, rng), _measurement(0.02, rng)
    corrupt = replace(later, body_pitch=1e6, rocker_angles=np.array([1e6, later.rocker_angles[1]]))
    held = replace(
        later,
        body_pitch=math.nan,
        rocker_angles=np.array([math.nan, later.rocker_angles[1]]),
    )
    estimate = _estimate(np.full(6, 0.1))
    torques = []
    for second in (corrupt, held):
        controller = make_controller("traction-qp", ROVER, 0.02)
        controller.step(first, estimate, 0.05)
        torques.append(controller.step(second, estimate, 0.05).torques)
    np.testing.assert_array_equal(torques[0], torques[1])


@pytest.mark.parametrize("name", CONTROLLERS.names())
@pytest.mark.parametrize(
    "channel",
    [
        "body_pitch",
        "body_pitch_rate",
        "rocker_angles",
        "bogie_angles",
        "wheel_rates",
        "rocker_rates",
        "estimate",
    ],
)
@pytest.mark.parametrize("corrupt", [math.inf, 1e308])
def test_corrupt_readings_give_finite_torques_quietly(
    name: str, channel: str, corrupt: float
) -> None:
    """Three samples of an infinite or 1e308 reading on one channel (or contact angle):
    finite torques throughout and no numpy warning on the terminal (the stall observer's
    window mean overflowed on a 1e308 rad/s wheel rate)."""
    import warnings
    from dataclasses import replace

    rng = np.random.default_rng(6)
    controller = make_controller(name, ROVER, 0.02)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for k in range(60):
            m, estimate = _measurement(0.02 * k, rng), _estimate(np.full(6, 0.05))
            if 30 <= k < 33:
                if channel == "estimate":
                    estimate = _estimate(np.array([corrupt, 0.05, 0.05, 0.05, 0.05, 0.05]))
                elif channel in ("body_pitch", "body_pitch_rate"):
                    m = replace(m, **{channel: corrupt})
                else:
                    values = getattr(m, channel).copy()
                    values[0] = corrupt
                    m = replace(m, **{channel: values})
            torques = controller.step(m, estimate, 0.05).torques
            assert np.all(np.isfinite(torques)), (k, torques)
