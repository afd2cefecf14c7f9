"""The PyBullet world: isolation, determinism, validation, ground truth and sensors."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction.control import make_controller
from traction.errors import ConfigError
from traction.estimation import make_estimator
from traction.rover import RockerBogie, SidePose
from traction.sim.sensors import FaultSpec, SensorSpec
from traction.sim.terrain import Flat, Ramp, Step, Undulating
from traction.sim.world import DEFAULT_X_RANGE, World, check_proxy_contact, scenario_x_range
from traction.trials.scenario import PRESET_SCENARIOS, Scenario, TerrainSpec, load_scenario

ROVER = RockerBogie.preset("fsrl-microrover")
UNDULATING = Undulating(
    (0.0231, 0.0077, 0.00308), (0.84, 0.406, 0.224), (0.0, 1.0, 2.5), start=0.3, fade=0.2
)


def _drive(world: World, steps: int, seed_torque: float = 0.0) -> np.ndarray:
    """Drive with the wheel-PI baseline; return body positions per step."""
    controller = make_controller("wheel-pi", ROVER, world.control_dt)
    estimator = make_estimator("flat", ROVER, world.sensor_noise())
    out = []
    for _ in range(steps):
        m = world.sensors()
        cmd = controller.step(m, estimator.step(m), 0.05)
        world.step(cmd.torques + seed_torque)
        out.append(world.truth().body_position)
    return np.array(out)


def test_same_seed_same_torques_same_trajectory() -> None:
    runs = []
    for _ in range(2):
        with World(ROVER, UNDULATING, seed=3) as w:
            w.reset(0.0)
            runs.append((_drive(w, 60), w.sensors().body_pitch))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    assert runs[0][1] == runs[1][1]


def test_two_worlds_in_one_process_do_not_interfere() -> None:
    with World(ROVER, Flat(), seed=1) as alone:
        alone.reset(0.0)
        reference = _drive(alone, 40)
    a = World(ROVER, Flat(), seed=1)
    b = World(ROVER, Ramp(math.radians(15), start=0.2), seed=2)
    try:
        a.reset(0.0)
        b.reset(0.0)
        assert a.client_id != b.client_id
        ca = make_controller("wheel-pi", ROVER, a.control_dt)
        ea = make_estimator("flat", ROVER, a.sensor_noise())
        positions = []
        for k in range(40):
            m = a.sensors()
            a.step(ca.step(m, ea.step(m), 0.05).torques)
            b.step(np.full(6, 0.2 * math.sin(k)))  # something different in the other world
            positions.append(a.truth().body_position)
        np.testing.assert_array_equal(np.array(positions), reference)
    finally:
        a.close()
        b.close()


def test_at_rest_forces_balance_the_weight() -> None:
    with World(ROVER, Ramp(math.radians(20), start=-2.0)) as w:
        w.reset(0.0)
        tr = w.truth()
    weight = ROVER.total_mass * ROVER.gravity
    assert tr.normal_force.sum() == pytest.approx(weight * math.cos(math.radians(20)), rel=0.01)
    # braked on the incline: the tractions hold the rover, up the slope
    assert tr.traction_force.sum() == pytest.approx(weight * math.sin(math.radians(20)), rel=0.01)
    assert np.all(tr.traction_force > 0)
    np.testing.assert_allclose(tr.contact_angles, math.radians(20), atol=1e-6)
    np.testing.assert_allclose(tr.normal_angles, math.radians(20), atol=math.radians(0.1))
    assert math.degrees(tr.body_pitch) == pytest.approx(20.0, abs=0.05)
    # the differential holds the rockers opposite (here both at zero) despite the body's moment
    assert abs(tr.rocker_angles.sum()) < math.radians(0.01)


def test_contact_normals_agree_with_the_exact_slope_while_driving() -> None:
    """With the tangent-plane contact, Bullet's contact normals match the exact slope at every
    step. (On a heightfield they do not while rolling: crossing triangle edges tilts them by up
    to ~4°, the artefact documented in traction.sim.terrain; static spheres agree within 0.2°,
    see test_sim_terrain.)"""
    for contact in ("proxy",):
        with World(ROVER, UNDULATING, contact=contact) as w:
            w.reset(0.0)
            controller = make_controller("wheel-pi", ROVER, w.control_dt)
            est = make_estimator("flat", ROVER, w.sensor_noise())
            worst = 0.0
            for _ in range(250):
                m = w.sensors()
                w.step(controller.step(m, est.step(m), 0.05).torques)
                tr = w.truth()
                ok = tr.in_contact
                worst = max(
                    worst, float(np.max(np.abs(tr.normal_angles[ok] - tr.contact_angles[ok])))
                )
            assert math.degrees(worst) < 1.0, contact


def test_slip_speed_is_the_rims_sliding_speed_behind_the_slip_ratio() -> None:
    """The slip speed |rω − v_t| and the slip ratio come from the same spin (relative to the
    ground) and tangential speed: driving, |rω − v_t| = s·|v_t|/(1 − s); braking, −s·|v_t|
    (climbing the incline, then braking against the wheels). The old figure took the
    encoder's rate and |v|·sign(ω): a locked wheel sliding counted as no slip."""
    with World(ROVER, Ramp(math.radians(20.0), start=0.3, blend=0.06)) as w:
        w.reset(0.25)
        controller = make_controller("wheel-pi", ROVER, w.control_dt)
        est = make_estimator("flat", ROVER, w.sensor_noise())
        checked = 0
        for k in range(200):
            m = w.sensors()
            torques = controller.step(m, est.step(m), 0.05).torques
            w.step(torques if k < 120 else -torques)  # drive, then brake against the wheels
            tr = w.truth()
            assert tr.slip_speed is not None
            angles = np.nan_to_num(tr.contact_angles)
            v_t = tr.wheel_velocity[:, 0] * np.cos(angles) + tr.wheel_velocity[:, 2] * np.sin(
                angles
            )
            for i in np.flatnonzero(tr.in_contact & (np.abs(tr.slip) < 0.999)):
                s, v = tr.slip[i], abs(v_t[i])
                want = s * v / (1.0 - s) if s >= 0 else -s * v
                assert tr.slip_speed[i] == pytest.approx(want, rel=1e-6, abs=1e-9), (k, i)
                checked += 1
            assert np.all(np.isnan(tr.slip_speed[~tr.in_contact]))
        assert checked > 500


def test_step_has_a_real_face() -> None:
    """Driving into a 30 mm step: the front wheel's contact normal tilts far up at the edge."""
    with World(ROVER, Step(0.03, start=0.25)) as w:
        assert w.contact == "mesh"
        w.reset(0.0)
        steepest = 0.0
        controller = make_controller("wheel-pi", ROVER, w.control_dt)
        est = make_estimator("flat", ROVER, w.sensor_noise())
        for _ in range(250):
            m = w.sensors()
            w.step(controller.step(m, est.step(m), 0.04).torques)
            angles = w.truth().contact_angles
            steepest = max(steepest, float(np.nanmax(angles)))
    assert math.degrees(steepest) > 30.0


def test_noise_free_six_wheel_chain_recovers_the_contact_angles() -> None:
    """Issue 4: fed noise-free simulated sensors, the chain recovers the true contact angles
    within 2° (RMS per wheel) on the undulating terrain while the rover drives."""
    zero = SensorSpec(pitch_noise=0.0, rate_noise=0.0, joint_noise=0.0, wheel_rate_noise=0.0)
    with World(ROVER, UNDULATING, sensors=zero) as w:
        w.reset(0.0)
        controller = make_controller("wheel-pi", ROVER, w.control_dt)
        ekf = make_estimator("ekf", ROVER, w.sensor_noise())
        errors = []
        for k in range(1000):
            truth = w.truth()
            m = w.sensors()
            est = ekf.step(m)
            if k >= 100:
                errors.append(est.contact_angles - truth.contact_angles)
            w.step(controller.step(m, est, 0.05).torques)
        assert w.truth().body_position[0] > 0.9  # it drove over the undulations
    rms = np.degrees(np.sqrt(np.nanmean(np.array(errors) ** 2, axis=0)))
    assert np.all(rms < 2.0), rms


def test_sensors_are_seeded_and_faults_injected() -> None:
    faults = FaultSpec(dropout_rate=0.2, stuck_encoder=2, stuck_after=0.1)
    with World(ROVER, Flat(), seed=5, faults=faults) as w:
        w.reset(0.0)
        ms = []
        for _ in range(50):
            ms.append(w.sensors())
            w.step(np.full(6, 0.05))
    dropped = [math.isnan(m.body_pitch) for m in ms]
    assert 3 <= sum(dropped) <= 20
    assert all(np.all(np.isnan(m.wheel_rates)) for m, d in zip(ms, dropped, strict=True) if d)
    stuck = [m.wheel_rates[2] for m in ms[10:] if not math.isnan(m.wheel_rates[2])]
    assert len(set(stuck)) == 1  # frozen
    live = [m.wheel_rates[0] for m in ms[10:] if not math.isnan(m.wheel_rates[0])]
    assert len(set(live)) > 1


def test_spikes() -> None:
    faults = FaultSpec(spike_rate=0.5, spike_size=50.0)
    spec = SensorSpec(pitch_noise=0.1)
    with World(ROVER, Flat(), seed=2, sensors=spec, faults=faults) as w:
        w.reset(0.0)
        pitches = [w.sensors().body_pitch for _ in range(40)]
    assert max(abs(v) for v in pitches) > math.radians(2.0)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"physics_dt": 0.05, "control_dt": 0.02}, "longer than control_dt"),
        ({"physics_dt": 0.003, "control_dt": 0.02}, "whole multiple"),
        ({"physics_dt": -1.0}, "physics_dt must be > 0"),
        ({"contact": "magic"}, "contact must be"),
    ],
)
def test_bad_world_parameters(kwargs: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        World(ROVER, Flat(), **kwargs)  # type: ignore[arg-type]


def test_step_needs_mesh_contact_and_torques_are_checked() -> None:
    with pytest.raises(ConfigError, match="Step needs contact='mesh'"):
        World(ROVER, Step(0.03), contact="proxy")
    with World(ROVER, Flat()) as w:
        w.reset(0.0)
        with pytest.raises(ConfigError, match="shape"):
            w.step(np.zeros(5))
        with pytest.raises(ConfigError, match="finite"):
            w.step(np.array([0, 0, 0, 0, 0, math.nan]))


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: Ramp(math.nan), "angle"),
        (lambda: Undulating((0.01,), (-1.0,)), "wavelength"),
        (lambda: Step(0.0), "step_height"),
    ],
)
def test_bad_terrains(build: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        build()  # type: ignore[operator]


def test_a_corner_sharper_than_the_wheel_is_rejected() -> None:
    with pytest.raises(ConfigError, match="too sharply curved"):
        World(ROVER, Ramp(math.radians(20), start=0.3, blend=0.01))


@pytest.mark.parametrize(
    ("blend", "match"),
    [
        (0.0, "sharp concave corner at x = 0.300"),  # curvature 0 either side of the kink
        (1e-5, "too sharply curved"),  # a blend shorter than the regular 0.25 mm sampling
    ],
)
def test_a_corner_with_no_rounding_is_rejected(blend: float, match: str) -> None:
    """Both used to pass the check and climbed on one tangent plane at an inside corner."""
    with pytest.raises(ConfigError, match=match):
        World(ROVER, Ramp(math.radians(20), start=0.3, blend=blend))
    # A sharp corner at the top of a ramp is convex: one contact point, accepted.
    check_proxy_contact(Ramp(math.radians(-20), start=0.3, blend=0.0), ROVER.wheel_radius)


def test_a_refused_terrain_leaves_no_physics_server(monkeypatch: pytest.MonkeyPatch) -> None:
    """The check runs before PyBullet connects, and a failure while building disconnects."""
    import traction.sim.world as world_module

    calls: list[str] = []
    real = world_module.p.connect
    monkeypatch.setattr(
        world_module.p, "connect", lambda *a, **k: calls.append("connect") or real(*a, **k)
    )
    with pytest.raises(ConfigError):
        World(ROVER, Ramp(math.radians(20), start=0.3, blend=0.0))
    assert calls == []

    def broken(self: object, client: int, grid: object) -> list[int]:
        raise ConfigError("simulated build failure")

    monkeypatch.setattr(Step, "build", broken)
    opened: list[int] = []
    monkeypatch.setattr(
        world_module.p, "connect", lambda *a, **k: opened.append(real(*a, **k)) or opened[-1]
    )
    with pytest.raises(ConfigError, match="simulated build failure"):
        World(ROVER, Step(0.03, start=0.3))
    assert len(opened) == 1
    assert not world_module.p.isConnected(physicsClientId=opened[0])


def test_the_terrain_covers_a_scenario_far_from_the_origin() -> None:
    """A scenario starting at x = 5 m had no ground built under it (the world covered
    -1..4 m whatever the scenario said): the rover fell and tipped over."""
    for name in PRESET_SCENARIOS:  # the presets' range is unchanged, and so their trials
        sc = load_scenario(name)
        assert scenario_x_range(ROVER, sc.start_x, sc.goal.distance) == DEFAULT_X_RANGE
    low, high = scenario_x_range(ROVER, 5.0, 1.0)
    assert low == DEFAULT_X_RANGE[0] and high >= 6.5
    sc = Scenario("far", TerrainSpec("step", start=5.6, height=0.03), start_x=5.0)
    world = World.from_scenario(ROVER, sc, 0)
    try:
        world.reset(x=sc.start_x)
        for _ in range(50):
            world.step(np.zeros(6))
        truth = world.truth()
        assert abs(truth.body_pitch) < 0.2 and abs(float(truth.body_position[0]) - 5.0) < 0.5
        assert np.all(truth.in_contact) and np.min(truth.normal_force) > 0.0  # on the ground
    finally:
        world.close()


@pytest.mark.parametrize("preset", ["fsrl-microrover", "sojourner"])
def test_simulated_normal_forces_match_the_force_model_at_rest(preset: str) -> None:
    """Issue 4: on flat ground at rest the simulated normal forces match the quasi-static model's
    lever-arm solution (no traction) within 5 %."""
    from traction.control.statics import equilibrium

    rover = RockerBogie.preset(preset)
    with World(rover, Flat()) as w:
        w.reset(0.0)
        for _ in range(25):
            w.step(np.zeros(6))
        tr = w.truth()
        side_poses = [
            SidePose(tr.body_pitch, float(tr.rocker_angles[s]), float(tr.bogie_angles[s]))
            for s in (0, 1)
        ]
    for side, pose in enumerate(side_poses):
        A, b = equilibrium(rover, pose, np.zeros(3))
        normal, *_ = np.linalg.lstsq(A[:, 3:], b, rcond=None)  # tractions zero at rest
        np.testing.assert_allclose(A[:, 3:] @ normal, b, atol=1e-9)  # the lever rule is exact
        simulated = tr.normal_force[3 * side : 3 * side + 3]
        np.testing.assert_allclose(simulated, normal, rtol=0.05)


def test_imu_biases_add_to_the_true_angles_and_rates() -> None:
    """Issue 4's IMU: pitch, roll and their rates, each with its bias (noise off here)."""
    spec = SensorSpec(
        pitch_noise=0.0,
        rate_noise=0.0,
        joint_noise=0.0,
        wheel_rate_noise=0.0,
        pitch_bias=1.0,
        roll_bias=-2.0,
        pitch_rate_bias=0.5,
        roll_rate_bias=-0.25,
    )
    with World(ROVER, Flat(), seed=3, sensors=spec) as w:
        w.reset(0.0)
        w.step(np.full(6, 0.05))
        truth, m = w.truth(), w.sensors()
    assert m.body_pitch - truth.body_pitch == pytest.approx(math.radians(1.0), abs=1e-12)
    assert m.body_roll - truth.body_roll == pytest.approx(math.radians(-2.0), abs=1e-12)
    assert m.body_pitch_rate - truth.body_pitch_rate == pytest.approx(math.radians(0.5), abs=1e-12)
    assert m.body_roll_rate - truth.body_roll_rate == pytest.approx(math.radians(-0.25), abs=1e-12)


@pytest.mark.parametrize("name", ["roll_bias", "pitch_rate_bias", "roll_rate_bias"])
def test_imu_biases_must_be_finite(name: str) -> None:
    with pytest.raises(ConfigError, match=f"sensors.{name} must be a finite number"):
        SensorSpec(**{name: math.nan})
