"""The generated rover URDF, the loader and the differential, checked in PyBullet."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pybullet as p
import pytest

from traction.errors import ConfigError
from traction.rover import PRESETS, RockerBogie, SidePose
from traction.sim.terrain import Flat, TerrainGrid
from traction.sim.urdf import (
    DifferentialSettings,
    RoverHandle,
    joint_names,
    load_rover,
    pivot_height,
    read_side_poses,
    rover_urdf,
    wheel_joint_names,
    write_rover_urdf,
)

MICRO = RockerBogie.preset("fsrl-microrover")


@pytest.fixture
def client() -> Iterator[int]:
    cid = p.connect(p.DIRECT)
    p.setGravity(0.0, 0.0, -9.81, physicsClientId=cid)
    yield cid
    p.disconnect(cid)


def _pitch_quaternion(pitch: float) -> list[float]:
    """Nose-up pitch (rotation about −y) as a quaternion."""
    return [0.0, -math.sin(0.5 * pitch), 0.0, math.cos(0.5 * pitch)]


def _world_pitch(cid: int, handle: RoverHandle, link: int) -> float:
    """Nose-up pitch of a link's x axis in the world x-z plane [rad]."""
    if link < 0:
        quat = p.getBasePositionAndOrientation(handle.body_id, physicsClientId=cid)[1]
    else:
        quat = p.getLinkState(handle.body_id, link, physicsClientId=cid)[5]
    m = np.array(p.getMatrixFromQuaternion(quat, physicsClientId=cid)).reshape(3, 3)
    return math.atan2(m[2, 0], m[0, 0])


def _on_flat(cid: int, rover: RockerBogie, **kwargs: object) -> RoverHandle:
    Flat().build(cid, TerrainGrid.for_rover(rover))
    return load_rover(cid, rover, (0.0, 0.0, pivot_height(rover) + 1e-3), **kwargs)  # type: ignore[arg-type]


def test_urdf_is_well_formed_with_stable_names() -> None:
    robot = ET.fromstring(rover_urdf(MICRO))
    links = [el.get("name") for el in robot.findall("link")]
    joints = {el.get("name"): el.get("type") for el in robot.findall("joint")}
    assert links[0] == "body"
    assert set(links) == {"body", *joint_names()}
    assert set(joints) == set(joint_names())
    for name in joint_names():
        assert joints[name] == ("continuous" if name.startswith("wheel_") else "revolute")
    assert wheel_joint_names() == (
        "wheel_left_rear",
        "wheel_left_middle",
        "wheel_left_front",
        "wheel_right_rear",
        "wheel_right_middle",
        "wheel_right_front",
    )


def test_write_to_given_path(tmp_path: Path) -> None:
    path = write_rover_urdf(MICRO, tmp_path / "rover.urdf")
    assert path.read_text(encoding="utf-8") == rover_urdf(MICRO)


def test_invalid_options_raise() -> None:
    with pytest.raises(ConfigError, match="wheel_collision"):
        rover_urdf(MICRO, wheel_collision="box")  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match="erp"):
        DifferentialSettings(erp=1.5)
    for ratio in (0.0, 2.0, -1.0, math.nan):  # only the symmetric differential of the model
        with pytest.raises(ConfigError, match="gear_ratio"):
            DifferentialSettings(gear_ratio=ratio)
    with pytest.raises(ConfigError, match="max_force"):
        DifferentialSettings(max_force=-1.0)


@pytest.mark.parametrize("name", sorted(PRESETS))
@pytest.mark.parametrize("wheel_collision", ["sphere", "cylinder"])
def test_masses_and_centres_of_mass_read_back(client: int, name: str, wheel_collision: str) -> None:
    rover = RockerBogie.preset(name)
    handle = load_rover(client, rover, wheel_collision=wheel_collision)  # type: ignore[arg-type]
    assert set(handle.joints) == set(joint_names())
    body = handle.body_id

    def info(link: int) -> tuple[float, np.ndarray, np.ndarray]:
        d = p.getDynamicsInfo(body, link, physicsClientId=client)
        return d[0], np.array(d[2]), np.array(d[3])

    mass, inertia, cg = info(-1)
    assert mass == pytest.approx(rover.body_mass)
    np.testing.assert_allclose(cg, [rover.body_cg[0], 0.0, rover.body_cg[1]], atol=1e-12)
    length, width, height = rover.body_size
    box = (
        rover.body_mass
        / 12.0
        * np.array([width**2 + height**2, length**2 + height**2, length**2 + width**2])
    )
    np.testing.assert_allclose(inertia, box, rtol=1e-9)

    total = mass
    for side in ("left", "right"):
        for link, link_mass, local in (
            ("rocker", rover.rocker_mass, rover.rocker_cg_local),
            ("bogie", rover.bogie_mass, rover.bogie_cg_local),
        ):
            m, inertia, cg = info(handle.joints[f"{link}_{side}"])
            assert m == pytest.approx(link_mass)
            np.testing.assert_allclose(cg, [local[0], 0.0, local[1]], atol=1e-12)
            assert np.all(inertia > 0.0)
            total += m
        for wheel in ("rear", "middle", "front"):
            m, inertia, cg = info(handle.joints[f"wheel_{side}_{wheel}"])
            assert m == pytest.approx(rover.wheel_mass)
            np.testing.assert_allclose(cg, 0.0, atol=1e-12)
            r, w = rover.wheel_radius, rover.wheel_width
            # solid cylinder plus the reflected rotor inertia as a thin disc on the axle
            jm = rover.motor_inertia
            transverse = rover.wheel_mass * (3 * r**2 + w**2) / 12 + 0.5 * jm
            axial = 0.5 * rover.wheel_mass * r**2 + jm
            np.testing.assert_allclose(inertia, [transverse, axial, transverse], rtol=1e-9)
            assert axial == pytest.approx(rover.spin_inertia)
            total += m
    assert total == pytest.approx(rover.total_mass)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_joint_positions_and_signs_match_side_geometry(client: int, name: str) -> None:
    rover = RockerBogie.preset(name)
    origin = np.array([0.3, -0.2, 0.5])
    pitch = 0.15
    handle = load_rover(client, rover, origin, _pitch_quaternion(pitch))
    body = handle.body_id
    for index in (*handle.rocker_joints, *handle.bogie_joints):
        axis = p.getJointInfo(body, index, physicsClientId=client)[13]
        np.testing.assert_allclose(axis, [0.0, -1.0, 0.0])
    for index in handle.wheel_joints:
        axis = p.getJointInfo(body, index, physicsClientId=client)[13]
        np.testing.assert_allclose(axis, [0.0, 1.0, 0.0])

    poses = {
        "left": SidePose(body_pitch=pitch, rocker_angle=0.12, bogie_angle=-0.2),
        "right": SidePose(body_pitch=pitch, rocker_angle=-0.12, bogie_angle=0.25),
    }
    for side, pose in poses.items():
        p.resetJointState(
            body, handle.joints[f"rocker_{side}"], pose.rocker_angle, physicsClientId=client
        )
        p.resetJointState(
            body, handle.joints[f"bogie_{side}"], pose.bogie_angle, physicsClientId=client
        )
    left, right = read_side_poses(handle)
    for got, want in ((left, poses["left"]), (right, poses["right"])):
        assert got.body_pitch == pytest.approx(want.body_pitch, abs=1e-9)
        assert got.rocker_angle == pytest.approx(want.rocker_angle, abs=1e-9)
        assert got.bogie_angle == pytest.approx(want.bogie_angle, abs=1e-9)

    def frame(index: int) -> tuple[np.ndarray, np.ndarray]:
        state = p.getLinkState(body, index, computeForwardKinematics=True, physicsClientId=client)
        return np.array(state[4]), np.array(state[0])  # URDF frame origin, centre of mass

    for sign, side in ((1.0, "left"), (-1.0, "right")):
        g = rover.side_geometry(poses[side], origin[[0, 2]])
        rocker_origin, rocker_cg = frame(handle.joints[f"rocker_{side}"])
        bogie_origin, bogie_cg = frame(handle.joints[f"bogie_{side}"])
        np.testing.assert_allclose(rocker_origin[[0, 2]], g.rocker_pivot, atol=1e-9)
        np.testing.assert_allclose(rocker_cg[[0, 2]], g.rocker_cg, atol=1e-9)
        np.testing.assert_allclose(bogie_origin[[0, 2]], g.bogie_pivot, atol=1e-9)
        np.testing.assert_allclose(bogie_cg[[0, 2]], g.bogie_cg, atol=1e-9)
        for k, wheel in enumerate(("rear", "middle", "front")):
            axle, _ = frame(handle.joints[f"wheel_{side}_{wheel}"])
            np.testing.assert_allclose(axle[[0, 2]], g.axles[k], atol=1e-9)
            assert axle[1] - origin[1] == pytest.approx(sign * 0.5 * rover.track_width, abs=1e-6)
        # Rockers (inboard) and bogies lie between the body side and the wheels' inner faces.
        rocker_y, bogie_y = (sign * (y - origin[1]) for y in (rocker_origin[1], bogie_origin[1]))
        assert 0.5 * rover.body_size[1] < rocker_y < bogie_y
        assert bogie_y < 0.5 * (rover.track_width - rover.wheel_width)
        # Link orientations come back through single precision.
        assert _world_pitch(client, handle, handle.joints[f"rocker_{side}"]) == pytest.approx(
            poses[side].rocker_pitch, abs=1e-7
        )
        assert _world_pitch(client, handle, handle.joints[f"bogie_{side}"]) == pytest.approx(
            poses[side].bogie_pitch, abs=1e-7
        )


def test_rest_on_flat_ground_without_creep(client: int) -> None:
    handle = _on_flat(client, MICRO)
    for _ in range(60):
        p.stepSimulation(physicsClientId=client)
    start = np.array(p.getBasePositionAndOrientation(handle.body_id, physicsClientId=client)[0])
    for _ in range(480):
        p.stepSimulation(physicsClientId=client)
    end = np.array(p.getBasePositionAndOrientation(handle.body_id, physicsClientId=client)[0])
    assert np.max(np.abs(end - start)) < 1e-4
    # Resting height: the wheels touch the ground, the rocker pivot sits at pivot_height.
    pivot_z = end[2] - MICRO.body_cg[1]
    assert pivot_z == pytest.approx(pivot_height(MICRO), abs=2e-4)
    contacts = p.getContactPoints(bodyA=handle.body_id, physicsClientId=client)
    touching = {cp[3] for cp in contacts if cp[8] < 1e-4}
    assert touching == set(handle.wheel_joints)
    weight = sum(cp[9] for cp in contacts)
    assert weight == pytest.approx(MICRO.total_mass * MICRO.gravity, rel=1e-3)


def test_positive_wheel_torque_drives_forward(client: int) -> None:
    handle = _on_flat(client, MICRO)
    x0 = p.getBasePositionAndOrientation(handle.body_id, physicsClientId=client)[0][0]
    wheels = list(handle.wheel_joints)
    for _ in range(240):
        p.setJointMotorControlArray(
            handle.body_id, wheels, p.TORQUE_CONTROL, forces=[0.01] * 6, physicsClientId=client
        )
        p.stepSimulation(physicsClientId=client)
    x1 = p.getBasePositionAndOrientation(handle.body_id, physicsClientId=client)[0][0]
    rates = [s[1] for s in p.getJointStates(handle.body_id, wheels, physicsClientId=client)]
    assert x1 - x0 > 0.05
    assert all(rate > 0.0 for rate in rates)
    # Rolling: the body moves at r ω.
    v = p.getBaseVelocity(handle.body_id, physicsClientId=client)[0][0]
    assert np.mean(rates) * MICRO.wheel_radius == pytest.approx(v, rel=0.02)


def test_differential_with_one_bogie_on_a_block(client: int) -> None:
    """Raising the left bogie's wheels turns the left rocker front-up, the right one the other way,
    and the body pitch stays the mean of the two rocker pitches without drifting."""
    rover = MICRO
    Flat().build(client, TerrainGrid.for_rover(rover))
    block_height = 0.02
    half = [0.15, 0.05, 0.5 * block_height]
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client)
    centre_x = 0.5 * (rover.bogie_pivot[0] + rover.middle_axle[0] + rover.front_axle[0]) + 0.04
    block = p.createMultiBody(
        0, shape, basePosition=[centre_x, 0.5 * rover.track_width, half[2]], physicsClientId=client
    )
    p.changeDynamics(block, -1, lateralFriction=0.8, physicsClientId=client)
    handle = load_rover(client, rover, (0.0, 0.0, pivot_height(rover) + block_height + 0.005))
    left_rocker, right_rocker = handle.rocker_joints

    def sample() -> tuple[float, float, float, float, float]:
        left, right = read_side_poses(handle)
        return (
            left.rocker_angle,
            right.rocker_angle,
            _world_pitch(client, handle, -1),
            _world_pitch(client, handle, left_rocker),
            _world_pitch(client, handle, right_rocker),
        )

    history = []
    for step in range(4 * 240):
        p.stepSimulation(physicsClientId=client)
        if step >= 240 and step % 24 == 0:
            history.append(sample())
    samples = np.array(history)
    rocker_l, rocker_r, body, world_l, world_r = samples.T
    tol = math.radians(0.01)
    assert np.all(rocker_l > math.radians(2.0))  # the raised side turns front-up
    assert np.all(rocker_r < -math.radians(2.0))  # the other side turns the opposite way
    np.testing.assert_allclose(rocker_l + rocker_r, 0.0, atol=tol)
    np.testing.assert_allclose(body, 0.5 * (world_l + world_r), atol=tol)
    assert body[-1] > math.radians(1.0)
    # No drift between 1 s and 4 s.
    np.testing.assert_allclose(samples - samples[0], 0.0, atol=tol)


def test_differential_under_a_rocker_torque() -> None:
    """In free fall, a torque on the left rocker turns the right rocker the opposite way."""
    cid = p.connect(p.DIRECT)
    try:
        handle = load_rover(cid, MICRO, (0.0, 0.0, 1.0))
        left, right = handle.rocker_joints
        for _ in range(60):
            p.setJointMotorControl2(
                handle.body_id, left, p.TORQUE_CONTROL, force=0.02, physicsClientId=cid
            )
            p.stepSimulation(physicsClientId=cid)
        q_left, q_right = (
            s[0] for s in p.getJointStates(handle.body_id, [left, right], physicsClientId=cid)
        )
        assert q_left > math.radians(1.0)
        assert q_right == pytest.approx(-q_left, abs=math.radians(0.01))
    finally:
        p.disconnect(cid)


def _solid_bar_samples(
    rng: np.random.Generator, a: np.ndarray, b: np.ndarray, radius: float, n: int
) -> np.ndarray:
    """Points uniformly filling the solid round bar from a to b."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    u = axis / length
    e1 = np.cross(u, [0.0, 1.0, 0.0])
    e1 = e1 / np.linalg.norm(e1) if np.linalg.norm(e1) > 1e-9 else np.array([1.0, 0.0, 0.0])
    e2 = np.cross(u, e1)
    t = rng.uniform(0.0, 1.0, n)
    rad = radius * np.sqrt(rng.uniform(0.0, 1.0, n))
    phi = rng.uniform(0.0, 2.0 * math.pi, n)
    return (
        a
        + t[:, None] * axis
        + (rad * np.cos(phi))[:, None] * e1
        + (rad * np.sin(phi))[:, None] * e2
    )


@pytest.mark.parametrize("link", ["rocker_left", "bogie_right"])
def test_link_inertia_is_that_of_its_bars(client: int, link: str) -> None:
    """Monte-Carlo inertia of the drawn bars (visual cylinders) about the link's centre of mass
    equals the inertia tensor PyBullet holds."""
    handle = load_rover(client, MICRO)
    index = handle.joints[link]
    info = p.getDynamicsInfo(handle.body_id, index, physicsClientId=client)
    mass, principal, cg = info[0], info[2], info[3]
    rotation = np.array(p.getMatrixFromQuaternion(info[4])).reshape(3, 3)
    held = rotation @ np.diag(principal) @ rotation.T

    visuals = p.getVisualShapeData(handle.body_id, physicsClientId=client)
    bars = [v for v in visuals if v[1] == index]
    assert len(bars) == 3
    rng = np.random.default_rng(7)
    samples = []
    for bar in bars:
        length, radius = bar[3][0], bar[3][1]
        centre = np.array(bar[5])
        z_axis = np.array(p.getMatrixFromQuaternion(bar[6])).reshape(3, 3)[:, 2]
        a = centre - 0.5 * length * z_axis
        samples.append(_solid_bar_samples(rng, a, a + length * z_axis, radius, 200_000))
    points = np.concatenate(samples)  # three equal-mass bars
    np.testing.assert_allclose(points.mean(axis=0), cg, atol=2e-4)
    d = points - np.array(cg)
    m = mass / len(points)
    tensor = m * (np.sum(d * d) * np.eye(3) - d.T @ d)
    np.testing.assert_allclose(held, tensor, atol=0.01 * np.max(np.abs(tensor)))
