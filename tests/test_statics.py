"""The quasi-static force model of one side: lever arms, free-body sums, frame invariance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from traction.control.statics import contact_points, equilibrium
from traction.errors import ConfigError
from traction.rover import PRESETS, RockerBogie, SidePose

ROVERS = sorted(PRESETS)


def _rot(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _cross(r: np.ndarray, f: np.ndarray) -> float:
    return float(r[0] * f[1] - r[1] * f[0])


def _lever_solution(rover: RockerBogie, pose: SidePose) -> np.ndarray:
    """Rear, middle, front normal forces on flat ground at rest, by the lever rule.

    The rocker with half the body (the differential hands each rocker half the body's weight and
    half its pitch moment) is a beam on two supports: the rear contact and the bogie pivot. The
    bogie is a beam on the middle and front contacts, loaded by the pivot reaction. On flat
    ground the contacts lie straight below the axles.
    """
    g = rover.side_geometry(pose)
    grav = rover.gravity
    x_rear, x_mid, x_front = g.axles[:, 0]
    x_pivot = g.bogie_pivot[0]
    rocker_loads = [
        (0.5 * rover.body_mass * grav, g.body_cg[0]),
        (rover.rocker_mass * grav, g.rocker_cg[0]),
        (rover.wheel_mass * grav, x_rear),
    ]
    total = sum(w for w, _ in rocker_loads)
    at_pivot = sum(w * (x - x_rear) for w, x in rocker_loads) / (x_pivot - x_rear)
    n_rear = total - at_pivot
    bogie_loads = [
        (at_pivot, x_pivot),
        (rover.bogie_mass * grav, g.bogie_cg[0]),
        (rover.wheel_mass * grav, x_mid),
        (rover.wheel_mass * grav, x_front),
    ]
    bogie_total = sum(w for w, _ in bogie_loads)
    n_front = sum(w * (x - x_mid) for w, x in bogie_loads) / (x_front - x_mid)
    return np.array([n_rear, bogie_total - n_front, n_front])


@pytest.mark.parametrize("name", ROVERS)
@pytest.mark.parametrize("body_pitch", [0.0, 0.15, -0.1])
def test_flat_ground_at_rest_matches_the_lever_rule(name: str, body_pitch: float) -> None:
    rover = RockerBogie.preset(name)
    pose = rover.settled_pose(body_pitch)
    A, b = equilibrium(rover, pose, np.zeros(3))
    # With no traction, rows 2-4 fix the three normal forces; row 1 reads 0 = 0.
    normal = np.linalg.solve(A[1:, 3:], b[1:])
    expected = _lever_solution(rover, pose)
    np.testing.assert_allclose(normal, expected, rtol=1e-12)
    assert normal.sum() == pytest.approx(rover.side_weight)
    x = np.concatenate([np.zeros(3), normal])
    np.testing.assert_allclose(A @ x, b, atol=1e-12)


def _free_body_residuals(
    rover: RockerBogie,
    pose: SidePose,
    gamma: np.ndarray,
    net_force: float,
    x: np.ndarray,
    gravity_angle: float = 0.0,
) -> np.ndarray:
    """Force and moment sums of the side (and the bogie), from 2-D vectors: independent of the
    coefficients in :func:`equilibrium`."""
    g = rover.side_geometry(pose)
    down = _rot(gravity_angle) @ np.array([0.0, -1.0])
    forward = _rot(gravity_angle) @ np.array([1.0, 0.0])
    r, grav = rover.wheel_radius, rover.gravity
    forces, points = [], []
    for i in range(3):
        t = np.array([math.cos(gamma[i]), math.sin(gamma[i])])
        n = np.array([-math.sin(gamma[i]), math.cos(gamma[i])])
        forces.append(x[i] * t + x[3 + i] * n)
        points.append(g.axles[i] - r * n)
    weights = [
        (rover.rocker_mass * grav * down, g.rocker_cg),
        (rover.bogie_mass * grav * down, g.bogie_cg),
        *((rover.wheel_mass * grav * down, a) for a in g.axles),
        (0.5 * rover.body_mass * grav * down, g.body_cg),  # the differential's half share
        (-net_force * forward, g.body_cg),  # d'Alembert force of the net force demand
    ]
    loads = [*zip(forces, points, strict=True), *weights]
    total = sum(f for f, _ in loads)
    moment_rocker = sum(_cross(p - g.rocker_pivot, f) for f, p in loads)
    bogie_loads = [
        (forces[1], points[1]),
        (forces[2], points[2]),
        (rover.bogie_mass * grav * down, g.bogie_cg),
        (rover.wheel_mass * grav * down, g.axles[1]),
        (rover.wheel_mass * grav * down, g.axles[2]),
    ]
    moment_bogie = sum(_cross(p - g.bogie_pivot, f) for f, p in bogie_loads)
    return np.array([total[0], total[1], moment_rocker, moment_bogie])


def _random_solution(A: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A particular solution plus a random element of the 2-D null space."""
    x0 = np.linalg.lstsq(A, b, rcond=None)[0]
    null = np.linalg.svd(A)[2][4:]
    return np.asarray(x0 + rng.normal(0.0, 10.0, 2) @ null)


angles = st.floats(-0.8, 0.8)


@settings(max_examples=150, deadline=None)
@given(
    name=st.sampled_from(ROVERS),
    pose=st.tuples(st.floats(-0.6, 0.6), st.floats(-0.4, 0.4), st.floats(-0.5, 0.5)),
    gamma=st.tuples(angles, angles, angles),
    net_force=st.floats(-20.0, 20.0),
    seed=st.integers(0, 2**16),
)
def test_any_solution_balances_every_free_body(
    name: str,
    pose: tuple[float, float, float],
    gamma: tuple[float, float, float],
    net_force: float,
    seed: int,
) -> None:
    rover = RockerBogie.preset(name)
    side = SidePose(*pose)
    A, b = equilibrium(rover, side, gamma, net_force)
    assert np.linalg.matrix_rank(A) == 4  # 2 degrees of freedom remain, never more
    x = _random_solution(A, b, np.random.default_rng(seed))
    np.testing.assert_allclose(A @ x, b, atol=1e-9)
    residuals = _free_body_residuals(rover, side, np.array(gamma), net_force, x)
    np.testing.assert_allclose(residuals, 0.0, atol=1e-8)


def test_the_free_body_sums_detect_a_wrong_distribution() -> None:
    """The check above is not vacuous: a distribution off the solution set fails it."""
    rover = RockerBogie.preset("sojourner")
    pose, gamma = SidePose(0.1, -0.05, 0.2), np.array([0.2, -0.1, 0.3])
    A, b = equilibrium(rover, pose, gamma, 3.0)
    x = _random_solution(A, b, np.random.default_rng(1))
    x[4] += 0.5  # half a newton more on the middle wheel
    residuals = _free_body_residuals(rover, pose, gamma, 3.0, x)
    assert np.max(np.abs(residuals)) > 0.1


@settings(max_examples=100, deadline=None)
@given(
    name=st.sampled_from(ROVERS),
    pose=st.tuples(st.floats(-0.5, 0.5), st.floats(-0.3, 0.3), st.floats(-0.4, 0.4)),
    gamma=st.tuples(angles, angles, angles),
    net_force=st.floats(-20.0, 20.0),
    delta=st.floats(-math.pi, math.pi),
)
def test_rotating_the_whole_scene_changes_nothing(
    name: str,
    pose: tuple[float, float, float],
    gamma: tuple[float, float, float],
    net_force: float,
    delta: float,
) -> None:
    """Rotate the rover (its pitch), the contact angles and gravity together by δ: the same
    physical scene in another frame. Tractions and normal forces are measured in the contact
    frames and moments are frame-free scalars, so the equations, and hence every solution,
    must be identical."""
    rover = RockerBogie.preset(name)
    side = SidePose(*pose)
    A, b = equilibrium(rover, side, gamma, net_force)
    turned = SidePose(pose[0] + delta, pose[1], pose[2])
    A2, b2 = equilibrium(rover, turned, np.array(gamma) + delta, net_force, gravity_angle=delta)
    np.testing.assert_allclose(A2, A, atol=1e-12)
    np.testing.assert_allclose(b2, b, atol=1e-10)
    # And the independent free-body sums of a solution agree in the rotated frame.
    x = _random_solution(A, b, np.random.default_rng(0))
    residuals = _free_body_residuals(
        rover, turned, np.array(gamma) + delta, net_force, x, gravity_angle=delta
    )
    np.testing.assert_allclose(residuals, 0.0, atol=1e-8)


def test_rotating_the_rover_but_not_gravity_is_a_different_problem() -> None:
    """Tilting only the rover puts it on a slope: the equations must change."""
    rover = RockerBogie.preset("fsrl-microrover")
    pose = rover.settled_pose()
    A, b = equilibrium(rover, pose, np.zeros(3))
    tilted = SidePose(pose.body_pitch + 0.3, pose.rocker_angle, pose.bogie_angle)
    A2, b2 = equilibrium(rover, tilted, np.full(3, 0.3))
    assert np.max(np.abs(A2 - A)) > 0.1 or np.max(np.abs(b2 - b)) > 0.1


@pytest.mark.parametrize("name", ROVERS)
@pytest.mark.parametrize("slope", [0.1, 0.3, -0.25])
def test_on_a_uniform_slope_the_totals_are_the_weights_components(name: str, slope: float) -> None:
    rover = RockerBogie.preset(name)
    flat = rover.settled_pose()
    pose = SidePose(flat.body_pitch + slope, flat.rocker_angle, flat.bogie_angle)
    A, b = equilibrium(rover, pose, np.full(3, slope))
    x = _random_solution(A, b, np.random.default_rng(3))
    weight = rover.side_weight
    assert x[:3].sum() == pytest.approx(weight * math.sin(slope), rel=1e-9)
    assert x[3:].sum() == pytest.approx(weight * math.cos(slope), rel=1e-9)


def test_contact_points_lie_on_the_rim_below_the_normal() -> None:
    rover = RockerBogie.preset("sojourner")
    pose, gamma = SidePose(0.1, 0.05, -0.2), np.array([0.3, 0.0, -0.4])
    points = contact_points(rover, pose, gamma)
    axles = rover.side_geometry(pose).axles
    for i in range(3):
        offset = axles[i] - points[i]
        assert np.linalg.norm(offset) == pytest.approx(rover.wheel_radius)
        normal = np.array([-math.sin(gamma[i]), math.cos(gamma[i])])
        np.testing.assert_allclose(offset / rover.wheel_radius, normal, atol=1e-12)


@pytest.mark.parametrize(
    ("angles", "match"),
    [
        ([0.0, 0.0], r"shape \(3,\)"),
        ([[0.0, 0.0, 0.0]], r"shape \(3,\)"),
        ([0.0, math.nan, 0.0], "finite"),
        ([0.0, math.inf, 0.0], "finite"),
        (["a", "b", "c"], "three numbers"),
        ([0.0, 0.0, 1.6], r"within ±π/2 rad .*got \[0\.0, 0\.0, 1\.6\]$"),  # radians: no hint
        ([0.0, 3.0, -1.58], r"got \[0\.0, 3\.0, -1\.58\]$"),
        ([0.0, 0.0, 20.0], "look like degrees"),
        ([0.0, -math.pi, 0.0], r"within ±π/2 rad"),
        ([0.0, 0.0, 120.0], r"the ground is under the wheels\), got \[0\.0, 0\.0, 120\.0\]$"),
    ],
)
def test_malformed_contact_angles_are_rejected(angles: object, match: str) -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    with pytest.raises(ConfigError, match=match):
        equilibrium(rover, SidePose(), angles)  # type: ignore[arg-type]


def test_non_finite_pose_and_force_are_rejected() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    with pytest.raises(ConfigError, match=r"pose\.rocker_angle"):
        equilibrium(rover, SidePose(0.0, math.nan, 0.0), np.zeros(3))
    with pytest.raises(ConfigError, match="net_force"):
        equilibrium(rover, SidePose(), np.zeros(3), math.inf)
    with pytest.raises(ConfigError, match="net_force must be a number"):
        equilibrium(rover, SidePose(), np.zeros(3), "1")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="pose must be a SidePose"):
        equilibrium(rover, (0.0, 0.0, 0.0), np.zeros(3))  # type: ignore[arg-type]


def test_numpy_scalars_and_zero_d_arrays_are_numbers() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    pose = SidePose(np.float32(0.1), np.array(0.05), 0.0)  # type: ignore[arg-type]
    A, b = equilibrium(rover, pose, np.zeros(3), np.array(2.0))  # type: ignore[arg-type]
    A2, b2 = equilibrium(rover, SidePose(float(np.float32(0.1)), 0.05, 0.0), np.zeros(3), 2.0)
    np.testing.assert_array_equal(A, A2)
    np.testing.assert_array_equal(b, b2)
    with pytest.raises(ConfigError, match="net_force must be a number"):
        equilibrium(rover, SidePose(), np.zeros(3), np.array([2.0]))  # type: ignore[arg-type]


def test_a_vertical_face_is_the_contact_angles_limit() -> None:
    """±π/2 (the front wheel against a vertical face) is accepted, and the traction QP finds
    a distribution there (before the check, 20 rad, a slope in degrees, was "optimal" too)."""
    from traction.control.traction_qp import optimize_traction

    rover = RockerBogie.preset("fsrl-microrover")
    pose = rover.settled_pose()
    for limit in (0.5 * math.pi, -0.5 * math.pi):
        A, _ = equilibrium(rover, pose, [0.0, 0.0, limit])
        assert np.all(np.isfinite(A))
    solution = optimize_traction(rover, pose, [0.0, 0.0, 0.5 * math.pi])
    assert solution.found, solution.status
