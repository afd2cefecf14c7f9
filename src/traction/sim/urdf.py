"""The rover in PyBullet: a URDF generated from a :class:`~traction.rover.RockerBogie`; a loader.

Nothing here holds a length or a mass: every number in the URDF is read from the rover (or derived
from its lengths, such as the bar thickness of the visuals).

Frames and links
----------------
World and body frames: ``x`` forward, ``y`` left, ``z`` up. The body frame's origin is the rocker
pivot (as in :mod:`traction.rover`). Links and the joints that carry them (joint name = child link
name):

=======================  ==========  ==========  ==================================================
link / joint             type        parent      joint origin in the parent link's frame
=======================  ==========  ==========  ==================================================
``body``                 base        –           –
``rocker_{side}``        revolute    ``body``    ``(0, ±y_rocker, 0)``: on the rocker pivot axis
``bogie_{side}``         revolute    rocker      ``rover.bogie_pivot`` (x, z)
``wheel_{side}_rear``    continuous  rocker      ``rover.rear_axle``, at world ``y = ±track/2``
``wheel_{side}_middle``  continuous  bogie       ``rover.middle_axle``
``wheel_{side}_front``   continuous  bogie       ``rover.front_axle``
=======================  ==========  ==========  ==================================================

``{side}`` is ``left`` (+y) or ``right`` (−y). The rocker and bogie bars lie in planes between the
body's side and the wheels' inner faces (``y_rocker`` inboard of ``y_bogie``).

Sign conventions (the same on both sides):

* rocker and bogie joints turn about ``−y``, so that a **positive angle raises the link's front**
  (counter-clockwise in the side view, x forward and z up), exactly as
  :class:`~traction.rover.SidePose`'s ``rocker_angle`` (rocker relative to the body) and
  ``bogie_angle`` (bogie relative to the rocker);
* wheel joints turn about ``+y``, so that a **positive wheel angle, rate or torque drives the rover
  forward** (+x).

The differential is a ``JOINT_GEAR`` constraint between the two rocker joints. Bullet's gear row is
``q_a + gearRatio · q_b = 0`` (velocity level, with ``erp`` pulling the position error back), so
``gearRatio = +1`` gives ``rocker_left = −rocker_right``: the rockers turn in opposite directions
relative to the body and the body pitch is the mean of the two rocker pitches.

Mass model
----------
* body: a uniform box ``rover.body_size`` centred on ``rover.body_cg``;
* rocker and bogie: a "Y" frame of three equal uniform round bars running from the centroid of the
  link's three attachment points (pivot, and the two points it carries) to each of them. Its centre
  of mass is exactly that centroid (``rover.rocker_cg_local``, ``rover.bogie_cg_local``), as
  :mod:`traction.rover` defines it, and the inertia is that of the three bars;
* wheel: a solid cylinder, centre of mass on the axle.

Collisions
----------
The wheels and the body box collide with the terrain; rockers and bogies carry no collision
geometry, so they can never touch the ground. Self-collision is off. Wheels get
``lateralFriction = 1`` (Bullet multiplies the two bodies' coefficients, so the terrain's value is
the friction coefficient of the contact). :func:`load_rover` can also set the wheels'
``contactProcessingThreshold`` to 0, so that only touching contact points reach the solver: that
halves the step time or better, but makes the artefacts at edges between triangles and between
bodies (see :mod:`traction.sim.terrain`) about four times larger, so it is off by default.

The wheel collision shape is by default a **sphere** of the wheel radius centred on the axle. In
the side view it is the wheel's disc, and on ground that is level across the wheel it touches at a
single point in the wheel mid-plane, which is the contact the planar models assume (the sphere
reaches ``r`` sideways, past the wheel's width, which matters only on ground that slopes steeply
across the wheel, and the terrains here are level across each track). Bullet's
implicit cylinder (``wheel_collision="cylinder"``) is the true shape, but a resting cylinder on a
box or a heightfield starts rolling by itself (measured: the unpowered rover creeps ~0.15 m
backwards in 4 s on flat ground, the sphere version stays put), and cylinder-versus-heightfield
contact costs three to four times more.
"""

from __future__ import annotations

import math
import tempfile
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, SimulationError
from ..rover import SIDE_NAMES, WHEEL_NAMES, RockerBogie, SidePose
from .bullet import p

__all__ = [
    "DifferentialSettings",
    "RoverHandle",
    "joint_names",
    "load_rover",
    "pivot_height",
    "read_side_poses",
    "rover_urdf",
    "wheel_joint_names",
    "write_rover_urdf",
]

FloatArray = NDArray[np.float64]
WheelCollision = Literal["cylinder", "sphere"]

#: Rocker and bogie joint travel either way from zero, in [rad].
JOINT_LIMIT = math.radians(60.0)


def wheel_joint_names() -> tuple[str, ...]:
    """The six wheel joints in the package order: left rear, middle, front, then right."""
    return tuple(f"wheel_{side}_{wheel}" for side in SIDE_NAMES for wheel in WHEEL_NAMES)


def joint_names() -> tuple[str, ...]:
    """All ten joint names: rockers, bogies (left, right), then the wheels in package order."""
    passive = tuple(f"{link}_{side}" for link in ("rocker", "bogie") for side in SIDE_NAMES)
    return passive + wheel_joint_names()


# -- geometry derived from the rover ---------------------------------------------------------------


def _lateral_gap(rover: RockerBogie) -> tuple[float, float]:
    """The body's half-width and the wheels' inner-face offset |y| [m]."""
    return 0.5 * rover.body_size[1], 0.5 * (rover.track_width - rover.wheel_width)


def _bar_radius(rover: RockerBogie) -> float:
    """Radius of the rocker and bogie bars [m] (visual and inertia only): 15 % of the wheel width,
    thinner if needed for both bars to fit between the body side and the wheels."""
    body_side, inner = _lateral_gap(rover)
    rho = 0.15 * rover.wheel_width
    gap = inner - body_side
    return min(rho, gap / 6.0) if gap > 0.0 else rho


def _bar_planes(rover: RockerBogie) -> tuple[float, float]:
    """Lateral offsets |y| of the rocker and bogie planes from the body mid-plane [m].

    They sit between the body side and the wheels' inner faces (rocker inboard of the bogie);
    if the body is as wide as that or wider, just inboard of the wheels.
    """
    body_side, inner = _lateral_gap(rover)
    rho = _bar_radius(rover)
    gap = inner - body_side
    if gap > 0.0:
        return body_side + gap / 3.0, body_side + 2.0 * gap / 3.0
    return inner - 5.0 * rho, inner - 2.0 * rho


def _rod_inertia(mass: float, radius: float, a: FloatArray, b: FloatArray) -> FloatArray:
    """Inertia [kg·m²] of a solid round bar from a to b about its own centre of mass."""
    d = b - a
    length = float(np.linalg.norm(d))
    u = d / length if length > 0 else np.array([1.0, 0.0, 0.0])
    transverse = mass * (3.0 * radius**2 + length**2) / 12.0
    axial = 0.5 * mass * radius**2
    uu = np.outer(u, u)
    result: FloatArray = transverse * (np.eye(3) - uu) + axial * uu
    return result


def _y_frame(
    mass: float, radius: float, points: Sequence[FloatArray]
) -> tuple[FloatArray, FloatArray]:
    """Centre of mass and inertia about it of three equal bars from the centroid to ``points``.

    Returns:
        ``(cg, inertia)``: (3,) in [m] and (3, 3) in [kg·m²].
    """
    cg = np.mean(np.stack(points), axis=0)
    m = mass / len(points)
    inertia = np.zeros((3, 3))
    for point in points:
        centre = 0.5 * (cg + point)
        d = centre - cg
        inertia += _rod_inertia(m, radius, cg, point) + m * (
            float(d @ d) * np.eye(3) - np.outer(d, d)
        )
    return cg, inertia


def _xz(point: Sequence[float] | FloatArray, y: float = 0.0) -> FloatArray:
    return np.array([float(point[0]), y, float(point[1])])


def pivot_height(rover: RockerBogie) -> float:
    """Height of the rocker pivot above flat ground with all wheels touching, at the rover's settled
    pose with zero body pitch [m]."""
    axles = rover.side_geometry(rover.settled_pose()).axles
    return float(rover.wheel_radius - np.mean(axles[:, 1]))


# -- URDF text -------------------------------------------------------------------------------------


def _fmt(value: float) -> str:
    return repr(float(value))


def _vec(values: Sequence[float] | FloatArray) -> str:
    return " ".join(_fmt(v) for v in values)


def _origin(
    parent: ET.Element, xyz: Sequence[float] | FloatArray, rpy: Sequence[float] = ()
) -> None:
    attrs = {"xyz": _vec(xyz)}
    if rpy:
        attrs["rpy"] = _vec(rpy)
    ET.SubElement(parent, "origin", attrs)


def _inertial(link: ET.Element, mass: float, cg: FloatArray, inertia: FloatArray) -> None:
    el = ET.SubElement(link, "inertial")
    _origin(el, cg)
    ET.SubElement(el, "mass", {"value": _fmt(mass)})
    keys = {
        "ixx": (0, 0),
        "ixy": (0, 1),
        "ixz": (0, 2),
        "iyy": (1, 1),
        "iyz": (1, 2),
        "izz": (2, 2),
    }
    ET.SubElement(el, "inertia", {k: _fmt(inertia[i, j]) for k, (i, j) in keys.items()})


def _geometry(parent: ET.Element, kind: str, **attrs: str) -> None:
    geometry = ET.SubElement(parent, "geometry")
    ET.SubElement(geometry, kind, attrs)


def _material(visual: ET.Element, name: str, rgba: str) -> None:
    material = ET.SubElement(visual, "material", {"name": name})
    ET.SubElement(material, "color", {"rgba": rgba})


def _bar_visuals(
    link: ET.Element, radius: float, cg: FloatArray, points: Sequence[FloatArray]
) -> None:
    for point in points:
        d = point - cg
        length = float(np.linalg.norm(d))
        if length <= 0.0:
            continue
        # A URDF cylinder lies along its local z; tilt it into the x-z plane onto d.
        pitch = math.atan2(float(d[0]), float(d[2]))
        visual = ET.SubElement(link, "visual")
        _origin(visual, 0.5 * (cg + point), (0.0, pitch, 0.0))
        _geometry(visual, "cylinder", radius=_fmt(radius), length=_fmt(length))
        _material(visual, "frame", "0.55 0.55 0.6 1")


def _joint(
    robot: ET.Element,
    name: str,
    kind: str,
    parent: str,
    xyz: FloatArray,
    axis: Sequence[float],
    limit: float | None,
) -> None:
    joint = ET.SubElement(robot, "joint", {"name": name, "type": kind})
    ET.SubElement(joint, "parent", {"link": parent})
    ET.SubElement(joint, "child", {"link": name})
    _origin(joint, xyz)
    ET.SubElement(joint, "axis", {"xyz": _vec(axis)})
    limits = {"effort": "0", "velocity": "0"}
    if limit is not None:
        limits |= {"lower": _fmt(-limit), "upper": _fmt(limit)}
    ET.SubElement(joint, "limit", limits)
    ET.SubElement(joint, "dynamics", {"damping": "0", "friction": "0"})


def rover_urdf(rover: RockerBogie, wheel_collision: WheelCollision = "sphere") -> str:
    """The URDF text of ``rover`` (links, joints and sign conventions in the module docstring).

    Args:
        rover: The geometry.
        wheel_collision: ``"sphere"`` (default) of the wheel radius centred on the axle, or
            ``"cylinder"`` (Bullet's implicit cylinder, the true shape). See the module docstring
            for why the sphere is the default; the inertia is a solid cylinder's either way.

    Raises:
        ConfigError: for an unknown ``wheel_collision``.
    """
    if wheel_collision not in ("cylinder", "sphere"):
        raise ConfigError(
            f"wheel_collision must be 'cylinder' or 'sphere', got {wheel_collision!r}"
        )
    robot = ET.Element("robot", {"name": rover.name})
    rho = _bar_radius(rover)
    y_rocker, y_bogie = _bar_planes(rover)
    half_track = 0.5 * rover.track_width

    body = ET.SubElement(robot, "link", {"name": "body"})
    length, width, height = rover.body_size
    m = rover.body_mass
    box_inertia = (
        np.diag(
            [m * (width**2 + height**2), m * (length**2 + height**2), m * (length**2 + width**2)]
        )
        / 12.0
    )
    body_cg = _xz(rover.body_cg)
    _inertial(body, m, body_cg, box_inertia)
    for tag in ("visual", "collision"):
        el = ET.SubElement(body, tag)
        _origin(el, body_cg)
        _geometry(el, "box", size=_vec(rover.body_size))
        if tag == "visual":
            _material(el, "body", "0.85 0.75 0.3 1")

    r, w, mw = rover.wheel_radius, rover.wheel_width, rover.wheel_mass
    # The solid cylinder plus the motor rotor's inertia reflected through the gearbox (rotor
    # inertia times the gear ratio squared), modelled as a thin disc on the axle (transverse
    # inertia half the axial one) so that the tensor stays physical (triangle inequality).
    jm = rover.motor_inertia
    wheel_inertia = np.diag(
        [
            mw * (3 * r**2 + w**2) / 12 + 0.5 * jm,
            0.5 * mw * r**2 + jm,
            mw * (3 * r**2 + w**2) / 12 + 0.5 * jm,
        ]
    )

    for sign, side in zip((1.0, -1.0), SIDE_NAMES, strict=True):
        rocker, bogie = f"rocker_{side}", f"bogie_{side}"
        rocker_points = [_xz((0.0, 0.0)), _xz(rover.rear_axle), _xz(rover.bogie_pivot)]
        bogie_points = [_xz((0.0, 0.0)), _xz(rover.middle_axle), _xz(rover.front_axle)]
        for name, mass, points in (
            (rocker, rover.rocker_mass, rocker_points),
            (bogie, rover.bogie_mass, bogie_points),
        ):
            link = ET.SubElement(robot, "link", {"name": name})
            cg, inertia = _y_frame(mass, rho, points)
            _inertial(link, mass, cg, inertia)
            _bar_visuals(link, rho, cg, points)

        axis_up = (0.0, -1.0, 0.0)
        _joint(
            robot, rocker, "revolute", "body", _xz((0, 0), sign * y_rocker), axis_up, JOINT_LIMIT
        )
        bogie_xyz = _xz(rover.bogie_pivot, sign * (y_bogie - y_rocker))
        _joint(robot, bogie, "revolute", rocker, bogie_xyz, axis_up, JOINT_LIMIT)

        mounts = (
            (rocker, rover.rear_axle, y_rocker),
            (bogie, rover.middle_axle, y_bogie),
            (bogie, rover.front_axle, y_bogie),
        )
        for wheel, (parent, axle, y_parent) in zip(WHEEL_NAMES, mounts, strict=True):
            name = f"wheel_{side}_{wheel}"
            link = ET.SubElement(robot, "link", {"name": name})
            _inertial(link, mw, np.zeros(3), wheel_inertia)
            visual = ET.SubElement(link, "visual")
            _origin(visual, (0.0, 0.0, 0.0), (0.5 * math.pi, 0.0, 0.0))
            _geometry(visual, "cylinder", radius=_fmt(r), length=_fmt(w))
            _material(visual, "wheel", "0.15 0.15 0.15 1")
            collision = ET.SubElement(link, "collision")
            if wheel_collision == "cylinder":
                _origin(collision, (0.0, 0.0, 0.0), (0.5 * math.pi, 0.0, 0.0))
                _geometry(collision, "cylinder", radius=_fmt(r), length=_fmt(w))
            else:
                _origin(collision, (0.0, 0.0, 0.0))
                _geometry(collision, "sphere", radius=_fmt(r))
            xyz = _xz(axle, sign * (half_track - y_parent))
            _joint(robot, name, "continuous", parent, xyz, (0.0, 1.0, 0.0), None)

    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_rover_urdf(
    rover: RockerBogie,
    path: str | Path | None = None,
    wheel_collision: WheelCollision = "sphere",
) -> Path:
    """Write :func:`rover_urdf` to ``path`` (a new temporary file if None) and return the path.

    A temporary file is not removed automatically; :func:`load_rover` cleans up after itself.
    """
    text = rover_urdf(rover, wheel_collision)
    if path is None:
        with tempfile.NamedTemporaryFile(
            "w", suffix=".urdf", prefix=f"{rover.name}-", delete=False, encoding="utf-8"
        ) as handle:
            handle.write(text)
            return Path(handle.name)
    target = Path(path)
    target.write_text(text, encoding="utf-8")
    return target


# -- loading ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class DifferentialSettings:
    """Parameters of the ``JOINT_GEAR`` constraint that couples the rockers.

    Attributes:
        gear_ratio: Bullet gear ratio; +1 makes ``rocker_left = −rocker_right``. Only +1 is
            accepted: the force model (:mod:`traction.control.statics`) gives each rocker half
            the body's moment, the symmetric differential's share; with a ratio ``k`` the
            share is ``1 / (1 + k)`` and the simulated rover and the model would disagree.
        erp: Error-reduction parameter pulling ``rocker_left + rocker_right`` back to zero each
            step, in (0, 1]; 0 leaves the velocity-level constraint to drift.
        max_force: Largest constraint torque [N·m]; None picks 50 times the rover's weight times
            its wheelbase, far above anything the ground can exert.
    """

    gear_ratio: float = 1.0
    erp: float = 0.2
    max_force: float | None = None

    def __post_init__(self) -> None:
        if self.gear_ratio != 1.0:
            raise ConfigError(
                f"differential gear_ratio must be 1 (the symmetric differential the force model "
                f"assumes: each rocker carries half the body's moment), got {self.gear_ratio!r}"
            )
        if not (math.isfinite(self.erp) and 0.0 <= self.erp <= 1.0):
            raise ConfigError(f"differential erp must be in [0, 1], got {self.erp!r}")
        if self.max_force is not None and not (
            math.isfinite(self.max_force) and self.max_force > 0.0
        ):
            raise ConfigError(f"differential max_force must be > 0 N·m, got {self.max_force!r}")


@dataclass(frozen=True)
class RoverHandle:
    """A rover loaded into one PyBullet world.

    Attributes:
        client_id: The PyBullet physics client.
        body_id: The rover's multibody id.
        joints: Joint (= link) index by joint name, see :func:`joint_names`.
        wheel_joints: The six wheel joint indices in package order (left rear, middle, front,
            right rear, middle, front).
        rocker_joints: (left, right) rocker joint indices.
        bogie_joints: (left, right) bogie joint indices.
        differential: The ``JOINT_GEAR`` constraint id.
    """

    client_id: int
    body_id: int
    joints: Mapping[str, int]
    wheel_joints: tuple[int, ...]
    rocker_joints: tuple[int, int]
    bogie_joints: tuple[int, int]
    differential: int


def load_rover(
    client_id: int,
    rover: RockerBogie,
    base_position: Sequence[float] = (0.0, 0.0, 0.0),
    base_orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    differential: DifferentialSettings | None = None,
    wheel_collision: WheelCollision = "sphere",
    contact_processing_threshold: float | None = None,
) -> RoverHandle:
    """Load ``rover`` into the world ``client_id``, ready for wheel torque control.

    Creates the differential, disables the default velocity motors of every joint (wheels are
    torque-driven, rockers and bogies free), zeroes PyBullet's default link damping and sets the
    wheels' lateral friction to 1.

    Args:
        client_id: PyBullet physics client.
        rover: The geometry.
        base_position: World position of the body frame origin, the rocker pivot [m]. For flat
            ground at height z0, use ``z0 + pivot_height(rover)`` (plus a millimetre).
        base_orientation: World orientation of the body frame, quaternion (x, y, z, w).
        differential: Gear constraint parameters; defaults to :class:`DifferentialSettings`.
        wheel_collision: Wheel collision shape, see :func:`rover_urdf`.
        contact_processing_threshold: The wheels' ``contactProcessingThreshold`` [m]: contact
            points farther apart than this are not solved. None keeps Bullet's default (every
            point of the manifold, up to the contact breaking threshold); 0 is faster but rougher
            (module docstring).

    Raises:
        SimulationError: if PyBullet cannot load the generated URDF.
    """
    settings = differential or DifferentialSettings()
    if contact_processing_threshold is not None and not (
        math.isfinite(contact_processing_threshold) and contact_processing_threshold >= 0.0
    ):
        raise ConfigError(
            "contact_processing_threshold must be >= 0 m or None, got "
            f"{contact_processing_threshold!r}"
        )
    with tempfile.TemporaryDirectory(prefix="traction-urdf-") as tmp:
        path = write_rover_urdf(rover, Path(tmp) / f"{rover.name}.urdf", wheel_collision)
        try:
            body = p.loadURDF(
                str(path),
                basePosition=list(base_position),
                baseOrientation=list(base_orientation),
                flags=p.URDF_USE_INERTIA_FROM_FILE | p.URDF_USE_IMPLICIT_CYLINDER,
                physicsClientId=client_id,
            )
        except p.error as exc:
            raise SimulationError(
                f"PyBullet could not load the URDF of rover {rover.name!r} ({exc}); check that "
                f"client {client_id} is connected"
            ) from exc

    joints: dict[str, int] = {}
    for index in range(p.getNumJoints(body, physicsClientId=client_id)):
        info = p.getJointInfo(body, index, physicsClientId=client_id)
        joints[info[1].decode()] = index
    missing = set(joint_names()) - set(joints)
    if missing:  # pragma: no cover - the generator always writes all ten
        raise SimulationError(f"generated URDF lacks joints {sorted(missing)}")

    for link in (-1, *joints.values()):
        p.changeDynamics(
            body, link, linearDamping=0.0, angularDamping=0.0, physicsClientId=client_id
        )
    wheels = tuple(joints[name] for name in wheel_joint_names())
    for link in wheels:
        p.changeDynamics(
            body,
            link,
            lateralFriction=1.0,
            rollingFriction=0.0,
            spinningFriction=0.0,
            physicsClientId=client_id,
        )
        if contact_processing_threshold is not None:
            p.changeDynamics(
                body,
                link,
                contactProcessingThreshold=contact_processing_threshold,
                physicsClientId=client_id,
            )
    indices = list(joints.values())
    p.setJointMotorControlArray(
        body,
        indices,
        p.VELOCITY_CONTROL,
        targetVelocities=[0.0] * len(indices),
        forces=[0.0] * len(indices),
        physicsClientId=client_id,
    )

    rockers = (joints["rocker_left"], joints["rocker_right"])
    gear = p.createConstraint(
        body,
        rockers[0],
        body,
        rockers[1],
        jointType=p.JOINT_GEAR,
        jointAxis=[0, 1, 0],
        parentFramePosition=[0, 0, 0],
        childFramePosition=[0, 0, 0],
        physicsClientId=client_id,
    )
    max_force = settings.max_force
    if max_force is None:
        wheelbase = rover.front_axle[0] + rover.bogie_pivot[0] - rover.rear_axle[0]
        max_force = 50.0 * rover.total_mass * rover.gravity * wheelbase
    p.changeConstraint(
        gear,
        gearRatio=settings.gear_ratio,
        maxForce=max_force,
        erp=settings.erp,
        physicsClientId=client_id,
    )
    return RoverHandle(
        client_id=client_id,
        body_id=body,
        joints=MappingProxyType(joints),
        wheel_joints=wheels,
        rocker_joints=rockers,
        bogie_joints=(joints["bogie_left"], joints["bogie_right"]),
        differential=gear,
    )


def read_side_poses(handle: RoverHandle) -> tuple[SidePose, SidePose]:
    """The (left, right) side poses from the simulator's true state.

    The body pitch is the elevation of the body's x axis above the horizontal [rad] (nose-up
    positive); rocker and bogie angles are the joint positions, whose signs match
    :class:`~traction.rover.SidePose`.
    """
    c, body = handle.client_id, handle.body_id
    _, quat = p.getBasePositionAndOrientation(body, physicsClientId=c)
    matrix = np.array(p.getMatrixFromQuaternion(quat, physicsClientId=c)).reshape(3, 3)
    pitch = math.asin(max(-1.0, min(1.0, float(matrix[2, 0]))))
    states = p.getJointStates(
        body, [*handle.rocker_joints, *handle.bogie_joints], physicsClientId=c
    )
    q = [s[0] for s in states]
    return (
        SidePose(body_pitch=pitch, rocker_angle=q[0], bogie_angle=q[2]),
        SidePose(body_pitch=pitch, rocker_angle=q[1], bogie_angle=q[3]),
    )
