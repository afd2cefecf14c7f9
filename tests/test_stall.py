"""The stall observer: contact angles of a stalled side from the torques it applies."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from traction.control import make_controller
from traction.control.stall import StallObserver, stalled_contact_angle
from traction.control.statics import equilibrium
from traction.errors import ConfigError
from traction.estimation import EstimateStatus, RoverEstimate, RoverMeasurement
from traction.plots import plot_trial_angles
from traction.rover import RockerBogie, SidePose
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario

ROVER = RockerBogie.preset("fsrl-microrover")
POSE = SidePose(0.0, 0.0, 0.0)
DT = 0.02
#: Tractions [N] whose only root (rear wheel, reversing) needs a pulling normal force.
REJECTED = np.array([6.0, -6.2, -8.4])


def _static_side(angles: np.ndarray, pushers: float, wheel: int) -> tuple[np.ndarray, np.ndarray]:
    """Tractions and normal forces of a side at rest on ``angles``, the two wheels other than
    ``wheel`` pushing with ``pushers`` [N] each: the four equilibrium rows (no d'Alembert
    force) solved for ``wheel``'s traction and the three normal forces."""
    A, b = equilibrium(ROVER, POSE, angles, 0.0)
    known = [i for i in range(3) if i != wheel]
    T = np.zeros(3)
    T[known] = pushers
    unknown = [wheel, 3, 4, 5]
    x = np.linalg.solve(A[:, unknown], b - A[:, known] @ T[known])
    T[wheel] = x[0]
    return T, x[1:]


@pytest.mark.parametrize(
    ("wheel", "angle", "pushers"),
    [(2, math.radians(60.0), 2.0), (2, math.radians(25.0), 1.0), (1, math.radians(40.0), 2.0)],
)
def test_statics_recovers_the_angle_of_the_wheel_at_a_face(
    wheel: int, angle: float, pushers: float
) -> None:
    truth = np.zeros(3)
    truth[wheel] = angle
    T, N = _static_side(truth, pushers, wheel)
    assert np.all(N > 0)  # a physical case
    got = stalled_contact_angle(ROVER, POSE, np.zeros(3), T, wheel)
    assert got is not None
    assert got.wheel == wheel
    assert got.angle == pytest.approx(angle, abs=1e-6)
    np.testing.assert_allclose(got.normal_forces, N, rtol=1e-5)


def test_a_backward_push_searches_downwards() -> None:
    """Reversing against a face behind the rear wheel: the face's normal tilts forward, the
    angle is negative."""
    truth = np.array([math.radians(-50.0), 0.0, 0.0])
    T, _ = _static_side(truth, -2.0, 0)
    got = stalled_contact_angle(ROVER, POSE, np.zeros(3), T, 0)
    assert got is not None
    assert got.angle == pytest.approx(truth[0], abs=1e-6)


def test_no_push_or_an_impossible_push_gives_no_angle() -> None:
    assert stalled_contact_angle(ROVER, POSE, np.zeros(3), np.zeros(3), 2) is None
    # Tractions far beyond the side's weight: no face within 85° balances them at all.
    assert stalled_contact_angle(ROVER, POSE, np.zeros(3), np.full(3, 500.0), 2) is None
    # Reversing with the rear wheel pulling forward against the others: the determinant has a
    # root (near −36°), but there the middle wheel's normal force would pull; no angle.
    assert stalled_contact_angle(ROVER, POSE, np.zeros(3), REJECTED, 0) is None
    # An estimate already past the searched range: nothing to search.
    assert stalled_contact_angle(ROVER, POSE, np.array([0, 0, 1.55]), np.ones(3), 2) is None


def test_the_roots_the_search_rejects_are_real() -> None:
    """The rejected case above does have a root, where a normal force is negative: the search
    rejects it on purpose, it does not miss it."""
    grid = np.radians(np.arange(0.0, -85.0, -0.5))
    dets, normals = [], []
    for g in grid:
        A, b = equilibrium(ROVER, POSE, np.array([g, 0.0, 0.0]), 0.0)
        rhs = b - A[:, :3] @ REJECTED
        dets.append(np.linalg.det(np.column_stack([A[:, 3:], rhs])))
        normals.append(np.linalg.lstsq(A[:, 3:], rhs, rcond=None)[0])
    crossings = np.flatnonzero(np.diff(np.sign(dets)) != 0)
    assert len(crossings) == 1
    assert np.any(normals[int(crossings[0])] < 0)


def _reference_search(
    rover: RockerBogie, pose: SidePose, angles: np.ndarray, T: np.ndarray, wheel: int
) -> float | None:
    """The search as the docstring states it, one public :func:`equilibrium` per point: walk a
    1° grid from the estimate in the push's direction to 85°, bisect each sign change of
    det [A_N | b − A_T T] 30 times, keep the first root with positive, balancing normals."""

    def det_at(angle: float) -> tuple[float, np.ndarray, np.ndarray]:
        trial = angles.copy()
        trial[wheel] = angle
        A, b = equilibrium(rover, pose, trial, 0.0)
        rhs = b - A[:, :3] @ T
        return float(np.linalg.det(np.column_stack([A[:, 3:], rhs]))), A[:, 3:], rhs

    direction = math.copysign(1.0, float(np.sum(T)))
    start, end = float(angles[wheel]), math.radians(85.0)
    span = end - direction * start
    if np.sum(T) == 0.0 or span <= 0.0:
        return None
    steps = math.ceil(span / math.radians(1.0))
    points = [start] + [
        start + direction * min(k * math.radians(1.0), span) for k in range(1, steps + 1)
    ]
    for lo, hi in itertools.pairwise(points):
        f_lo = det_at(lo)[0]
        if f_lo != 0.0 and math.copysign(1.0, f_lo) == math.copysign(1.0, det_at(hi)[0]):
            continue
        a, b_ = lo, hi
        for _ in range(30):
            mid = 0.5 * (a + b_)
            if math.copysign(1.0, det_at(mid)[0]) == math.copysign(1.0, det_at(a)[0]):
                a = mid
            else:
                b_ = mid
        root = 0.5 * (a + b_)
        _, A_N, rhs = det_at(root)
        N = np.linalg.lstsq(A_N, rhs, rcond=None)[0]
        if np.linalg.norm(A_N @ N - rhs) <= 1e-6 * (1 + np.linalg.norm(rhs)) and np.all(N > 0):
            return root
    return None


def test_the_batched_search_finds_the_roots_of_a_point_by_point_search() -> None:
    """The search computes the geometry once and the grid's determinants in one batch; on
    random sides of both rovers it returns the root (or the absence of one) that a plain
    point-by-point search over the public equilibrium rows returns."""
    rng = np.random.default_rng(7)
    found = 0
    for k in range(120):
        rover = RockerBogie.preset(("fsrl-microrover", "sojourner")[k % 2])
        pose = SidePose(*rng.uniform(-0.3, 0.3, 3))
        angles = rng.uniform(-0.5, 0.5, 3)
        T = rng.normal(0.0, 5.0, 3)
        wheel = int(rng.integers(3))
        got = stalled_contact_angle(rover, pose, angles, T, wheel)
        want = _reference_search(rover, pose, angles, T, wheel)
        assert (got is None) == (want is None), (k, got, want)
        if got is not None:
            found += 1
            assert got.angle == pytest.approx(want, abs=1e-9)
    assert found > 40  # the sample covers both outcomes


@pytest.mark.parametrize("resolution_deg", [0.5, 0.25])
def test_a_root_across_a_batch_boundary_is_found(resolution_deg: float) -> None:
    """The grid's determinants come in batches of 128 points: a face whose angle lies between
    the last point of one batch and the first of the next is found like any other."""
    res = math.radians(resolution_deg)
    for k in (127, 255):
        angle = (k + 0.5) * res
        if angle > math.radians(80.0):
            continue
        truth = np.array([0.0, 0.0, angle])
        T, N = _static_side(truth, 2.0, 2)
        assert np.all(N > 0)
        got = stalled_contact_angle(ROVER, POSE, np.zeros(3), T, 2, resolution=res)
        assert got is not None, (resolution_deg, k)
        assert got.angle == pytest.approx(angle, abs=1e-6)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"wheel": 3}, "wheel must be 0"),
        ({"contact_angles": np.zeros(2)}, "contact_angles must have shape"),
        ({"contact_angles": np.array([0.0, math.nan, 0.0])}, "contact_angles must be finite"),
        ({"pose": SidePose(math.nan, 0.0, 0.0)}, "pose.body_pitch must be finite"),
        ({"tractions": np.ones(2)}, "tractions must be three finite numbers"),
        ({"tractions": np.array([1.0, math.nan, 1.0])}, "tractions must be three finite"),
        ({"resolution": 0.0}, "resolution must be a number > 0"),
        ({"max_angle": 2.0}, "max_angle must be in"),
    ],
)
def test_malformed_inputs_are_one_clear_error(kwargs: dict[str, object], message: str) -> None:
    args: dict[str, object] = {
        "contact_angles": np.zeros(3),
        "tractions": np.ones(3),
        "wheel": 2,
        "pose": POSE,
    }
    args.update(kwargs)
    pose = args.pop("pose")
    with pytest.raises(ConfigError, match=message):
        stalled_contact_angle(ROVER, pose, **args)  # type: ignore[arg-type]


def _stopped(
    observer: StallObserver, torques: np.ndarray, steps: int, target: float = 0.04
) -> np.ndarray:
    """``steps`` updates with every wheel standing still under ``torques`` [N·m], the
    estimates flat, ``target`` [m/s] asked for."""
    out = np.zeros(6)
    for _ in range(steps):
        out = observer.update((POSE, POSE), np.zeros(6), np.zeros(6), torques, target, 0.0)
    return out


def test_the_observer_waits_for_the_hold_time_and_remembers_the_face() -> None:
    face = math.radians(60.0)
    T, _ = _static_side(np.array([0.0, 0.0, face]), 2.0, 2)
    torques = np.tile(T * ROVER.wheel_radius, 2)
    observer = StallObserver(ROVER, DT, hold_time=0.5)
    # Shorter than the hold time: a start from rest, the estimates are kept.
    np.testing.assert_array_equal(_stopped(observer, torques, 24), np.zeros(6))
    assert observer.active == (False, False)
    out = _stopped(observer, torques, 1)
    assert observer.active == (True, True)
    np.testing.assert_allclose(out, [0, 0, face, 0, 0, face], atol=1e-6)
    front_x = float(ROVER.side_geometry(POSE).axles[2, 0])
    assert observer.faces == ((pytest.approx(front_x),), (pytest.approx(front_x),))

    # Rolling on: the stall lasts until the median wheel has rolled one wheel radius.
    rate = 0.04 / ROVER.wheel_radius
    rolling = np.full(6, rate)
    steps = 0
    while observer.active[0]:
        out = observer.update((POSE, POSE), np.zeros(6), rolling, torques, 0.04, 0.04)
        steps += 1
        if observer.active[0]:
            assert out[2] == pytest.approx(face, abs=1e-6)  # held while the wheels roll
    assert steps == math.ceil(ROVER.wheel_radius / (0.04 * DT) - 1e-9)
    np.testing.assert_array_equal(out, np.zeros(6))

    # Travel on until the middle wheel stands where the front one met the face.
    spacing = front_x - float(ROVER.side_geometry(POSE).axles[1, 0])
    travelled = 0.0
    while travelled + 0.04 * DT < spacing - ROVER.wheel_radius:
        observer.update((POSE, POSE), np.zeros(6), rolling, torques, 0.04, 0.04)
        travelled += 0.04 * DT
    for _ in range(round((spacing - ROVER.wheel_radius - travelled) / (0.04 * DT)) + 20):
        observer.update((POSE, POSE), np.zeros(6), rolling, torques, 0.04, 0.04)
    # Now stalled again: the middle wheel is within the tolerance of the remembered face.
    T_mid, _ = _static_side(np.array([0.0, face, 0.0]), 2.0, 1)
    out = _stopped(observer, np.tile(T_mid * ROVER.wheel_radius, 2), 25)
    assert observer.active == (True, True)
    assert out[1] == pytest.approx(face, abs=1e-6)
    assert out[2] == 0.0
    assert len(observer.faces[0]) == 1  # not a new face


@pytest.mark.parametrize(("odometry_slip", "wheel"), [(0.0, 2), (0.25, 1)])
def test_the_face_tolerance_grows_with_the_distance_since_the_face(
    odometry_slip: float, wheel: int
) -> None:
    """Odometry over-counts where the wheels slip: the middle wheel stalls at the front
    wheel's face with the odometry 1.5 wheel radii past it. Without the tolerance's growth the
    observer takes the front wheel at a new face; with it, the middle wheel at the old one."""
    face = math.radians(60.0)
    T, _ = _static_side(np.array([0.0, 0.0, face]), 2.0, 2)
    observer = StallObserver(ROVER, DT, hold_time=0.1, odometry_slip=odometry_slip)
    _stopped(observer, np.tile(T * ROVER.wheel_radius, 2), 10)
    assert observer.active == (True, True)
    axles = ROVER.side_geometry(POSE).axles
    spacing = float(axles[2, 0] - axles[1, 0])
    rate = 0.04 / ROVER.wheel_radius
    # Roll on (by odometry) past the point where the middle wheel stands at the face.
    for _ in range(round((spacing + 1.5 * ROVER.wheel_radius) / (0.04 * DT))):
        observer.update((POSE, POSE), np.zeros(6), np.full(6, rate), np.zeros(6), 0.04, 0.04)
    assert observer.active == (False, False)
    T_wheel, _ = _static_side(np.where(np.arange(3) == wheel, face, 0.0), 2.0, wheel)
    out = _stopped(observer, np.tile(T_wheel * ROVER.wheel_radius, 2), 10)
    assert observer.active == (True, True)
    assert out[wheel] == pytest.approx(face, abs=1e-6)
    assert len(observer.faces[0]) == (2 if wheel == 2 else 1)


def _stalled_at(face: float, hold: float = 0.1) -> tuple[StallObserver, np.ndarray]:
    """An observer whose sides have just stalled against a front face of ``face`` [rad], and
    the torques [N·m] that hold them there."""
    T, _ = _static_side(np.array([0.0, 0.0, face]), 2.0, 2)
    torques = np.tile(T * ROVER.wheel_radius, 2)
    observer = StallObserver(ROVER, DT, hold_time=hold)
    out = _stopped(observer, torques, round(hold / DT))
    assert observer.active == (True, True)
    assert out[2] == pytest.approx(face, abs=1e-6)
    return observer, torques


def test_the_estimate_wins_where_it_already_sees_the_face() -> None:
    """Standing still: where the estimate is beyond statics' angle (statics finds no root
    above it), the estimate is used, not the last solved angle; where statics finds nothing
    because the push stopped, the solved angle is held until the stall ends (withdrawing it
    made the statics–QP loop oscillate in closed loop)."""
    face = math.radians(60.0)
    observer, torques = _stalled_at(face)
    steeper = np.zeros(6)
    steeper[[2, 5]] = math.radians(70.0)
    out = observer.update((POSE, POSE), steeper, np.zeros(6), torques, 0.04, 0.0)
    np.testing.assert_array_equal(out, steeper)
    out = observer.update((POSE, POSE), np.zeros(6), np.zeros(6), np.zeros(6), 0.04, 0.0)
    np.testing.assert_allclose(out, [0, 0, face, 0, 0, face], atol=1e-6)
    assert observer.active == (True, True)


def test_a_rolling_wheel_keeps_the_solved_angle_unless_the_estimate_is_steeper() -> None:
    face = math.radians(60.0)
    observer, torques = _stalled_at(face)
    rolling = np.full(6, 0.3 / ROVER.wheel_radius * 0.04)  # moving, not yet a wheel radius
    out = observer.update((POSE, POSE), np.zeros(6), rolling, torques, 0.04, 0.01)
    assert out[2] == pytest.approx(face, abs=1e-6)
    steeper = np.zeros(6)
    steeper[[2, 5]] = math.radians(65.0)
    out = observer.update((POSE, POSE), steeper, rolling, torques, 0.04, 0.01)
    np.testing.assert_array_equal(out, steeper)
    # An encoder dropout during the stall: the side cannot be seen standing, the angle held.
    dropped = np.zeros(6)
    dropped[1] = math.nan
    out = observer.update((POSE, POSE), np.zeros(6), dropped, torques, 0.04, math.nan)
    assert out[2] == pytest.approx(face, abs=1e-6)
    assert out[5] == pytest.approx(face, abs=1e-6)  # the right side stands still: re-solved


def test_faces_count_only_in_the_direction_they_were_met() -> None:
    """A face met driving forward is not looked for when reversing: there the leading wheel,
    the rear one, is solved for, whatever stands at the remembered face."""
    observer, torques = _stalled_at(math.radians(60.0))
    observer.update((POSE, POSE), np.zeros(6), np.zeros(6), torques, 0.0, 0.0)  # stop
    assert observer.active == (False, False)
    truth = np.array([math.radians(-50.0), 0.0, 0.0])
    T, _ = _static_side(truth, -2.0, 0)
    out = _stopped(observer, np.tile(T * ROVER.wheel_radius, 2), 6, target=-0.04)
    assert observer.active == (True, True)
    assert out[0] == pytest.approx(truth[0], abs=1e-6)
    assert out[2] == 0.0
    assert len(observer.faces[0]) == 2
    observer.reset()
    assert observer.faces == ((), ()) and observer.active == (False, False)


def test_traction_qp_gives_the_observer_the_torques_it_applied_last(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    seen: list[np.ndarray] = []
    original = StallObserver.update

    def spy(self: StallObserver, *args: object) -> np.ndarray:
        seen.append(np.array(args[3], dtype=float))
        return original(self, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(StallObserver, "update", spy)
    controller = make_controller("traction-qp", ROVER, DT)
    estimate = RoverEstimate(np.zeros(6), np.full(6, 0.01), (EstimateStatus.OK,) * 6)
    applied = []
    for k in range(10):
        m = RoverMeasurement(k * DT, 0.0, 0.0, np.zeros(2), np.zeros(2), np.zeros(6))
        applied.append(controller.step(m, estimate, 0.04).torques)
    np.testing.assert_array_equal(seen[0], np.zeros(6))
    for k in range(1, 10):
        np.testing.assert_array_equal(seen[k], applied[k - 1])


def test_encoder_noise_above_the_threshold_does_not_hide_a_stall() -> None:
    """At a slow target speed each reading's noise exceeds the stall threshold; the mean over
    the hold window does not. Rolling at that speed never counts as standing still."""
    target = 0.004  # [m/s]: threshold 0.1 × target / r = 0.011 rad/s, noise 0.02 rad/s
    rng = np.random.default_rng(5)
    T, _ = _static_side(np.array([0.0, 0.0, math.radians(40.0)]), 1.0, 2)
    torques = np.tile(T * ROVER.wheel_radius, 2)
    rolling, stopped = (
        StallObserver(ROVER, DT, hold_time=0.5),
        StallObserver(ROVER, DT, hold_time=0.5),
    )
    seen_active = False
    for _ in range(200):
        noise = 0.02 * rng.standard_normal(6)
        rolling.update(
            (POSE, POSE), np.zeros(6), target / ROVER.wheel_radius + noise, torques, target, target
        )
        assert rolling.active == (False, False)
        stopped.update((POSE, POSE), np.zeros(6), noise, torques, target, 0.0)
        seen_active = seen_active or all(stopped.active)
    assert seen_active
    assert np.any(np.abs(0.02 * rng.standard_normal(1000)) > 0.1 * target / ROVER.wheel_radius)


def test_the_observer_leaves_a_rolling_or_parked_rover_alone() -> None:
    observer = StallObserver(ROVER, DT)
    torques = np.full(6, 0.05)
    estimates = np.full(6, 0.1)
    for _ in range(100):
        rolling = observer.update((POSE, POSE), estimates, np.full(6, 1.1), torques, 0.04, 0.04)
        parked = observer.update((POSE, POSE), estimates, np.zeros(6), torques, 0.0, 0.0)
        np.testing.assert_array_equal(rolling, estimates)
        np.testing.assert_array_equal(parked, estimates)
    # A wheel encoder dropout is not taken for a stop.
    dropped = np.zeros(6)
    dropped[0] = math.nan
    for _ in range(100):
        out = observer.update((POSE, POSE), estimates, dropped, torques, 0.04, 0.0)
    assert observer.active == (False, True)
    np.testing.assert_array_equal(out[:3], estimates[:3])


@pytest.mark.parametrize(
    ("key", "value", "bound"),
    [
        ("stall_fraction", 0.0, "> 0"),
        ("hold_time", 0.0, "> 0"),
        ("release_distance", 0.0, "> 0"),
        ("face_tolerance", -1.0, ">= 0"),
        ("odometry_slip", -0.1, ">= 0"),
        ("min_change", math.nan, ">= 0"),
    ],
)
def test_observer_settings_are_checked(key: str, value: float, bound: str) -> None:
    """A zero hold would count every rolling side as stalled; a zero stall fraction or release
    distance would make the observer useless."""
    with pytest.raises(ConfigError, match=f"{key} must be a number {bound}"):
        StallObserver(ROVER, DT, **{key: value})
    with pytest.raises(ConfigError, match="dt must be a positive period"):
        StallObserver(ROVER, 0.0)


def test_traction_qp_stall_observer_is_a_boolean_and_idle_while_rolling() -> None:
    with pytest.raises(ConfigError, match="stall_observer must be true or false"):
        make_controller("traction-qp", ROVER, DT, stall_observer="yes")
    for bad in (0.0, -0.1, "0.5", math.nan):
        with pytest.raises(ConfigError, match="stall_hold_time must be a number > 0"):
            make_controller("traction-qp", ROVER, DT, stall_hold_time=bad)
    on = make_controller("traction-qp", ROVER, DT)
    off = make_controller("traction-qp", ROVER, DT, stall_observer=False)
    rng = np.random.default_rng(0)
    estimate = RoverEstimate(np.full(6, 0.1), np.full(6, 0.01), (EstimateStatus.OK,) * 6)
    for k in range(50):
        m = RoverMeasurement(
            k * DT, 0.1, 0.0, np.zeros(2), np.zeros(2), 1.1 + 0.05 * rng.standard_normal(6)
        )
        np.testing.assert_array_equal(
            on.step(m, estimate, 0.04).torques, off.step(m, estimate, 0.04).torques
        )


def test_traction_qp_with_ekf_climbs_the_step_only_with_the_stall_observer(
    tmp_path: Path,
) -> None:
    """The ``step`` preset, seed 0: without the observer the stalled rover's estimates stay
    flat and it sticks at the face (docs/results/closed-loop-analysis.md); with it, it climbs.
    The series records the angles the force model used where they differ from the estimates,
    and the angle plot shows them."""
    sc = load_scenario("step")
    result = run_trial(TrialSpec(sc, "ekf", "traction-qp", 0))
    without = run_trial(
        TrialSpec(sc, "ekf", "traction-qp", 0, controller_params={"stall_observer": False})
    ).summary
    assert result.summary.outcome == "success"
    assert without.outcome == "stuck"
    series = result.series
    assert series is not None
    model, estimated = series.array("model_angles"), series.array("estimated_angles")
    replaced = model != estimated
    # Only while stalled, and on the front wheels first: the face is met by the leading wheel.
    assert 0.0 < replaced.mean() < 0.2
    first = int(np.argmax(replaced.any(axis=1)))
    assert set(np.flatnonzero(replaced[first])) <= {2, 5}
    assert np.all(np.degrees(model[replaced]) > 3.0)  # pushed back by a face, not flat
    series.to_csv(tmp_path / "series.csv")
    header = (tmp_path / "series.csv").read_text().splitlines()[0].split(",")
    assert {f"gamma_model_{w}" for w in ("lr", "lm", "lf", "rr", "rm", "rf")} <= set(header)
    assert plot_trial_angles(series, tmp_path / "angles.png", "step").is_file()


def test_the_sojourner_climbs_its_step_with_ekf() -> None:
    """examples/scenarios/sojourner-step.toml, seed 0: a slow rover (0.01 m/s) on a step of
    0.77 wheel radii. Until session 24 it stuck at the middle wheel's face with ``ekf``: it
    had reached the face at 13 times its target speed, and the speed loop's integral, wound
    up to brake, held the push (and with it what the stall observer reads the face from)
    below 0.08 N·m for the whole 20 s stuck time."""
    root = Path(__file__).resolve().parent.parent
    sc = load_scenario(str(root / "examples" / "scenarios" / "sojourner-step.toml"))
    summary = run_trial(TrialSpec(sc, "ekf", "traction-qp", 0)).summary
    assert summary.outcome == "success", summary


def test_odometry_stands_still_without_wheel_encoders() -> None:
    """With every wheel encoder dropped out the controller's speed is a stand-in (the target),
    not a measurement: the observer's odometry must not count it as travel."""
    controller = make_controller("traction-qp", ROVER, DT)
    estimate = RoverEstimate(np.zeros(6), np.full(6, 0.01), (EstimateStatus.OK,) * 6)
    rolling = RoverMeasurement(0.0, 0.0, 0.0, np.zeros(2), np.zeros(2), np.full(6, 1.0))
    controller.step(rolling, estimate, 0.04)
    observer = controller._stall  # type: ignore[attr-defined]
    travelled = observer._distance
    assert travelled == pytest.approx(1.0 * ROVER.wheel_radius * DT)
    blind = RoverMeasurement(DT, 0.0, 0.0, np.zeros(2), np.zeros(2), np.full(6, math.nan))
    for _ in range(10):
        controller.step(blind, estimate, 0.04)
    assert observer._distance == travelled


@pytest.mark.parametrize("target", [0.04, -0.04])
def test_a_stall_releases_a_braking_speed_integral(target: float) -> None:
    """A rover that ran too fast (its speed loop's integral wound up to brake) and then stalls
    at a face must push at once: without the release the braking integral holds the net force
    below zero long after the stall began (the Sojourner's step, seed 0: the whole 20 s stuck
    time). Reversing is the mirror image."""
    estimate = RoverEstimate(np.zeros(6), np.full(6, 0.01), (EstimateStatus.OK,) * 6)
    hold = round(0.15 / DT)  # the default stall_hold_time in control periods
    forces: dict[bool, list[float]] = {}
    for observer in (True, False):
        controller = make_controller("traction-qp", ROVER, DT, stall_observer=observer)
        k = 0
        fast = np.full(6, 3.0 * target / ROVER.wheel_radius)
        for _ in range(100):  # 2 s at three times the target speed
            m = RoverMeasurement(k * DT, 0.0, 0.0, np.zeros(2), np.zeros(2), fast)
            controller.step(m, estimate, target)
            k += 1
        forces[observer] = []
        for _ in range(hold + 5):  # stalled
            m = RoverMeasurement(k * DT, 0.0, 0.0, np.zeros(2), np.zeros(2), np.zeros(6))
            forces[observer].append(controller.step(m, estimate, target).net_force)
            k += 1
    sign = math.copysign(1.0, target)
    # Both brake on the first stopped steps (the integral is wound up to brake) ...
    assert sign * forces[True][0] < 0.0 and forces[True][0] == forces[False][0]
    # ... the observer's rover pushes from the step the stall is seen (the hold's last one),
    # the other still brakes.
    pushing = [sign * f > 0.0 for f in forces[True]]
    assert not any(pushing[: hold - 1]) and all(pushing[hold - 1 :])
    assert all(sign * f < 0.0 for f in forces[False])


def test_a_stall_keeps_a_pushing_speed_integral() -> None:
    """The release only clears an integral that brakes: one that pushes (a rover that was too
    slow, as at a face) is the push the stall needs, and is kept."""
    estimate = RoverEstimate(np.zeros(6), np.full(6, 0.01), (EstimateStatus.OK,) * 6)
    outputs: dict[bool, list[float]] = {}
    for observer in (True, False):
        controller = make_controller("traction-qp", ROVER, DT, stall_observer=observer)
        outputs[observer] = []
        for k in range(60):
            m = RoverMeasurement(k * DT, 0.0, 0.0, np.zeros(2), np.zeros(2), np.zeros(6))
            outputs[observer].append(controller.step(m, estimate, 0.04).net_force)
    assert outputs[True] == outputs[False]


# --- from a mutation review (session 32): each test kills a mutation the suite missed ---


@pytest.mark.parametrize(("face_deg", "found"), [(60.3, True), (60.8, False)])
def test_the_search_covers_the_partial_last_step_up_to_max_angle_and_no_further(
    face_deg: float, found: bool
) -> None:
    """The grid runs up to max_angle in magnitude: a root in the last, partial step (60°..60.5°)
    is found, and one beyond max_angle is not."""
    face = math.radians(face_deg)
    T, _ = _static_side(np.array([0.0, 0.0, face]), 2.0, 2)
    got = stalled_contact_angle(
        ROVER, POSE, np.zeros(3), T, 2, max_angle=math.radians(60.5), resolution=math.radians(1.0)
    )
    if found:
        assert got is not None and got.angle == pytest.approx(face, abs=1e-6)
    else:
        assert got is None


def _roll(observer: StallObserver, speed: float, distance: float) -> None:
    """Roll at ``speed`` [m/s] (every wheel turning with it, no torques) for ``distance`` [m]."""
    rates = np.full(6, speed / ROVER.wheel_radius)
    for _ in range(round(distance / (abs(speed) * DT))):
        observer.update((POSE, POSE), np.zeros(6), rates, np.zeros(6), speed, speed)


def _face_torques(wheel: int, angle: float, push: float = 2.0) -> np.ndarray:
    truth = np.where(np.arange(3) == wheel, angle, 0.0)
    T, _ = _static_side(truth, push, wheel)
    return T * ROVER.wheel_radius


def test_each_side_is_solved_from_its_own_torques() -> None:
    """The left side stands at a 60° face, the right side on flat ground barely pushing: only
    the left side's angle changes."""
    face = math.radians(60.0)
    torques = np.concatenate([_face_torques(2, face), np.full(3, 1e-4)])
    observer = StallObserver(ROVER, DT, hold_time=0.1)
    for _ in range(5):
        out = observer.update((POSE, POSE), np.zeros(6), np.zeros(6), torques, 0.04, 0.0)
    assert observer.active == (True, True)
    assert out[2] == pytest.approx(face, abs=1e-6)
    np.testing.assert_array_equal(out[3:], np.zeros(3))
    assert observer.faces[1] == ()


def test_a_stall_lasts_until_the_median_wheel_has_rolled() -> None:
    """One wheel spinning in place (slipping at the face) does not end the stall: the median
    wheel has not rolled."""
    face = math.radians(60.0)
    torques = np.tile(_face_torques(2, face), 2)
    observer = StallObserver(ROVER, DT, hold_time=0.1)
    for _ in range(5):
        observer.update((POSE, POSE), np.zeros(6), np.zeros(6), torques, 0.04, 0.0)
    assert observer.active == (True, True)
    spinning = np.array([0.0, 0.0, 5.0, 0.0, 0.0, 5.0])  # [rad/s]: 4 radii in 40 steps
    for _ in range(40):
        out = observer.update((POSE, POSE), np.zeros(6), spinning, torques, 0.04, 0.0)
    assert observer.active == (True, True)
    assert out[2] == pytest.approx(face, abs=1e-6)


def test_a_reversing_stall_ends_after_rolling_back_and_survives_a_dropout() -> None:
    """Reversing: the stall ends once the median wheel has rolled a wheel radius backwards; an
    encoder dropout in between neither ends it nor stops the count."""
    face = math.radians(-50.0)
    torques = np.tile(_face_torques(0, face, push=-2.0), 2)
    observer = StallObserver(ROVER, DT, hold_time=0.1)
    for _ in range(5):
        out = observer.update((POSE, POSE), np.zeros(6), np.zeros(6), torques, -0.04, 0.0)
    assert observer.active == (True, True)
    assert out[0] == pytest.approx(face, abs=1e-6)
    dropped = np.full(6, math.nan)
    observer.update((POSE, POSE), np.zeros(6), dropped, torques, -0.04, math.nan)
    assert observer.active == (True, True)
    rates = np.full(6, -0.04 / ROVER.wheel_radius)
    steps = 0
    while observer.active[0] and steps < 200:
        observer.update((POSE, POSE), np.zeros(6), rates, torques, -0.04, -0.04)
        steps += 1
    assert steps == math.ceil(ROVER.wheel_radius / (0.04 * DT) - 1e-9)


def test_a_face_met_reversing_is_remembered_at_the_rear_wheel_by_signed_odometry() -> None:
    """Odometry integrates the signed speed: 0.04 m backwards, then a reversing stall puts
    the face at the rear wheel, 0.04 m behind where it stood at the start. reset() forgets
    the odometry: the same stall after it is remembered from zero again."""
    rear_x = float(ROVER.side_geometry(POSE).axles[0, 0])
    torques = np.tile(_face_torques(0, math.radians(-50.0), push=-2.0), 2)
    observer = StallObserver(ROVER, DT, hold_time=0.1)
    for expected in (rear_x - 0.04, rear_x):
        _roll(observer, -0.04, 0.04) if expected != rear_x else None
        for _ in range(5):
            observer.update((POSE, POSE), np.zeros(6), np.zeros(6), torques, -0.04, 0.0)
        assert observer.faces[0] == (pytest.approx(expected, abs=1e-9),)
        observer.reset()


def test_the_face_tolerance_grows_with_the_path_travelled_either_way() -> None:
    """The odometry's error grows with the path, not the net distance: after a metre back and
    a metre forth the middle wheel, 5 cm off the front wheel's face by odometry, is put on it
    (tolerance 0.1 × path), though 0.1 × the net distance would not reach it."""
    face = math.radians(60.0)
    observer = StallObserver(ROVER, DT, hold_time=0.1, face_tolerance=0.0, odometry_slip=0.1)
    for _ in range(5):
        observer.update(
            (POSE, POSE), np.zeros(6), np.zeros(6), np.tile(_face_torques(2, face), 2), 0.04, 0.0
        )
    assert len(observer.faces[0]) == 1
    _roll(observer, 0.04, 0.14 + 0.05)  # the middle wheel 5 cm past the face
    _roll(observer, -0.04, 1.0)
    _roll(observer, 0.04, 1.0)
    assert observer.active == (False, False)
    for _ in range(5):
        out = observer.update(
            (POSE, POSE), np.zeros(6), np.zeros(6), np.tile(_face_torques(1, face), 2), 0.04, 0.0
        )
    assert observer.active == (True, True)
    assert out[1] == pytest.approx(face, abs=1e-6)
    assert len(observer.faces[0]) == 1  # the remembered face, not a new one


def test_a_wheel_starting_to_roll_back_ends_the_solving_of_a_reversing_stall() -> None:
    """Reversing: a reading far outside the window's noise (a wheel starting to roll backwards)
    means statics no longer holds; the last solved angle is kept, not re-solved from this
    step's torques."""
    face = math.radians(-50.0)
    observer = StallObserver(ROVER, DT, hold_time=0.5)
    torques = np.tile(_face_torques(0, face, push=-2.0), 2)
    for _ in range(25):
        out = observer.update((POSE, POSE), np.zeros(6), np.zeros(6), torques, -0.04, 0.0)
    assert out[0] == pytest.approx(face, abs=1e-6)
    other = np.tile(_face_torques(0, math.radians(-40.0), push=-2.0), 2)
    starting = np.zeros(6)
    starting[[0, 3]] = -1.0  # [rad/s]
    out = observer.update((POSE, POSE), np.zeros(6), starting, other, -0.04, 0.0)
    assert observer.active == (True, True)
    assert out[0] == pytest.approx(face, abs=1e-6)


def test_the_tolerance_grows_only_with_the_path_since_the_face_was_met() -> None:
    """After a metre of driving, a face met; 0.5 m of path later every wheel stands beyond the
    tolerance r + 0.25 × 0.5 m of it (the rear wheel 0.22 m past it): a new face at the front
    wheel, not the old one (the metre before the face does not count)."""
    face = math.radians(60.0)
    observer = StallObserver(ROVER, DT, hold_time=0.1)
    _roll(observer, 0.04, 1.0)
    for _ in range(5):
        observer.update(
            (POSE, POSE), np.zeros(6), np.zeros(6), np.tile(_face_torques(2, face), 2), 0.04, 0.0
        )
    assert len(observer.faces[0]) == 1
    _roll(observer, 0.04, 0.5)
    assert observer.active == (False, False)
    for _ in range(5):
        out = observer.update(
            (POSE, POSE), np.zeros(6), np.zeros(6), np.tile(_face_torques(2, face), 2), 0.04, 0.0
        )
    assert out[2] == pytest.approx(face, abs=1e-6)
    assert len(observer.faces[0]) == 2
