"""The rocker-bogie geometry: the one source of truth for estimation, statics and simulation.

Side view, one side of the rover: ``x`` forward, ``z`` up, angles counter-clockwise positive (a
positive pitch raises the front). The **rocker** turns about the *rocker pivot* on the body; its
rear end carries the rear axle and its front end the *bogie pivot*. The **bogie** turns about the
bogie pivot and carries the middle and front axles (the paper's rover, and the Rocky/Sojourner
layout). Wheel order everywhere is rear, middle, front; for the whole rover, left side then right.

Positions are given at zero joint angles: the rear axle and the bogie pivot in the rocker frame
(origin at the rocker pivot), the middle and front axles in the bogie frame (origin at the bogie
pivot), and the body's centre of mass in the body frame (origin at the rocker pivot). The rocker's
centre of mass is taken at the centroid of its three attachment points, the bogie's at the
centroid of its three, each wheel's at its axle.

Nothing else in the package holds a length or a mass: the estimators, the force model and the
URDF generator all read them from a :class:`RockerBogie`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .checks import is_finite_number, is_real_number
from .errors import ConfigError, UnknownNameError

__all__ = ["PRESETS", "RockerBogie", "SideGeometry", "SidePose", "SideRates", "load_rover"]

FloatArray = NDArray[np.float64]
Point = tuple[float, float]

REAR, MIDDLE, FRONT = 0, 1, 2
WHEEL_NAMES = ("rear", "middle", "front")
SIDE_NAMES = ("left", "right")


def _rot(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def _perp(v: FloatArray) -> FloatArray:
    """Rotate a planar vector by +90°: ω × r for a unit rate."""
    return np.array([-v[1], v[0]])


@dataclass(frozen=True)
class SidePose:
    """Configuration of one side.

    Attributes:
        body_pitch: Body pitch from horizontal in [rad].
        rocker_angle: Rocker angle relative to the body in [rad].
        bogie_angle: Bogie angle relative to the rocker in [rad].
    """

    body_pitch: float = 0.0
    rocker_angle: float = 0.0
    bogie_angle: float = 0.0

    @property
    def rocker_pitch(self) -> float:
        """Rocker pitch from horizontal in [rad]."""
        return self.body_pitch + self.rocker_angle

    @property
    def bogie_pitch(self) -> float:
        """Bogie pitch from horizontal in [rad]."""
        return self.body_pitch + self.rocker_angle + self.bogie_angle


@dataclass(frozen=True)
class SideRates:
    """Rates of a side's configuration.

    Attributes:
        body_pitch_rate: In [rad/s].
        rocker_rate: Rocker angle rate relative to the body in [rad/s].
        bogie_rate: Bogie angle rate relative to the rocker in [rad/s].
    """

    body_pitch_rate: float = 0.0
    rocker_rate: float = 0.0
    bogie_rate: float = 0.0

    @property
    def rocker_pitch_rate(self) -> float:
        """In [rad/s]."""
        return self.body_pitch_rate + self.rocker_rate

    @property
    def bogie_pitch_rate(self) -> float:
        """In [rad/s]."""
        return self.body_pitch_rate + self.rocker_rate + self.bogie_rate


@dataclass(frozen=True)
class SideGeometry:
    """World-oriented side-view points of one side, relative to an origin.

    Attributes:
        rocker_pivot: Rocker pivot (x, z) in [m].
        bogie_pivot: Bogie pivot in [m].
        axles: Rear, middle and front axle centres, shape (3, 2), in [m].
        body_cg: Body centre of mass in [m].
        rocker_cg: Rocker centre of mass in [m].
        bogie_cg: Bogie centre of mass in [m].
        rocker_pitch: In [rad].
        bogie_pitch: In [rad].
    """

    rocker_pivot: FloatArray
    bogie_pivot: FloatArray
    axles: FloatArray
    body_cg: FloatArray
    rocker_cg: FloatArray
    bogie_cg: FloatArray
    rocker_pitch: float
    bogie_pitch: float


@dataclass(frozen=True)
class RockerBogie:
    """Geometry and mass properties of a rocker-bogie rover.

    Attributes:
        name: Preset or user name.
        wheel_radius: In [m].
        wheel_width: In [m].
        track_width: Lateral distance between the left and right wheel mid-planes in [m].
        rear_axle: Rear axle in the rocker frame, (x, z) in [m].
        bogie_pivot: Bogie pivot in the rocker frame, in [m].
        middle_axle: Middle axle in the bogie frame, in [m].
        front_axle: Front axle in the bogie frame, in [m].
        body_cg: Body centre of mass in the body frame (origin at the rocker pivot), in [m].
        body_size: Body box (length, width, height) in [m], centred on ``body_cg``.
        body_mass: In [kg].
        rocker_mass: Each rocker, in [kg].
        bogie_mass: Each bogie, in [kg].
        wheel_mass: Each wheel, in [kg].
        motor_torque_limit: Largest wheel torque magnitude in [N·m].
        motor_inertia: Motor rotor inertia reflected at the wheel (rotor inertia times the gear
            ratio squared) in [kg·m²]; it spins with the wheel.
        min_normal_force: Smallest normal force the traction optimiser allows per wheel, in [N].
        top_speed: Largest forward speed in [m/s].
        gravity: Gravitational acceleration in [m/s²].
        notes: Sources and assumptions behind the numbers.
    """

    name: str
    wheel_radius: float
    wheel_width: float
    track_width: float
    rear_axle: Point
    bogie_pivot: Point
    middle_axle: Point
    front_axle: Point
    body_cg: Point
    body_size: tuple[float, float, float]
    body_mass: float
    rocker_mass: float
    bogie_mass: float
    wheel_mass: float
    motor_torque_limit: float
    motor_inertia: float
    min_normal_force: float
    top_speed: float
    gravity: float = 9.81
    notes: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        positive = {
            "wheel_radius": self.wheel_radius,
            "wheel_width": self.wheel_width,
            "track_width": self.track_width,
            "body_mass": self.body_mass,
            "rocker_mass": self.rocker_mass,
            "bogie_mass": self.bogie_mass,
            "wheel_mass": self.wheel_mass,
            "motor_torque_limit": self.motor_torque_limit,
            "motor_inertia": self.motor_inertia,
            "top_speed": self.top_speed,
            "gravity": self.gravity,
        }
        for key, value in positive.items():
            if not is_real_number(value):
                raise ConfigError(
                    f"rover {self.name!r}: {key} must be a number > 0, got {value!r} "
                    f"({type(value).__name__})"
                )
            if not (math.isfinite(value) and value > 0):
                raise ConfigError(f"rover {self.name!r}: {key} must be > 0, got {value!r}")
            object.__setattr__(self, key, float(value))  # numpy scalars become plain floats
        for key, size, what in (
            ("rear_axle", 2, "two finite numbers [m]"),
            ("bogie_pivot", 2, "two finite numbers [m]"),
            ("middle_axle", 2, "two finite numbers [m]"),
            ("front_axle", 2, "two finite numbers [m]"),
            ("body_cg", 2, "two finite numbers [m]"),
            ("body_size", 3, "three finite lengths > 0 [m]"),
        ):
            point = getattr(self, key)
            try:
                values = tuple(point)
            except TypeError:
                values = ()
            if len(values) != size or not all(is_finite_number(v) for v in values):
                raise ConfigError(f"rover {self.name!r}: {key} must be {what}, got {point!r}")
            # A tuple of plain floats: a list would leave the frozen rover unhashable.
            object.__setattr__(self, key, tuple(float(v) for v in values))
        if not all(v > 0 for v in self.body_size):
            raise ConfigError(
                f"rover {self.name!r}: body_size must be three finite lengths > 0 [m], got "
                f"{self.body_size!r}"
            )
        if not (is_finite_number(self.min_normal_force) and self.min_normal_force >= 0):
            raise ConfigError(
                f"rover {self.name!r}: min_normal_force must be a number >= 0 [N], got "
                f"{self.min_normal_force!r}"
            )
        object.__setattr__(self, "min_normal_force", float(self.min_normal_force))
        if self.min_normal_force >= self.side_weight / 3.0:
            raise ConfigError(
                f"rover {self.name!r}: min_normal_force {self.min_normal_force} N is not below a "
                f"third of a side's weight ({self.side_weight / 3:.3g} N); no load could satisfy it"
            )
        if self.track_width <= self.wheel_width:
            raise ConfigError(f"rover {self.name!r}: track_width must exceed wheel_width")
        if self.rear_axle[0] >= 0.0 or self.bogie_pivot[0] <= 0.0:
            raise ConfigError(
                f"rover {self.name!r}: the rear axle must be behind (x < 0) and the bogie pivot "
                "ahead of (x > 0) the rocker pivot"
            )
        if self.middle_axle[0] >= 0.0 or self.front_axle[0] <= 0.0:
            raise ConfigError(
                f"rover {self.name!r}: the middle axle must be behind (x < 0) and the front axle "
                "ahead of (x > 0) the bogie pivot"
            )
        axles = self.side_geometry(SidePose()).axles
        for (a, b), label in (((0, 1), "rear and middle"), ((1, 2), "middle and front")):
            gap = float(np.linalg.norm(axles[b] - axles[a]))
            if gap <= 2.0 * self.wheel_radius:
                raise ConfigError(
                    f"rover {self.name!r}: the {label} wheels overlap (axles {gap:.3f} m apart, "
                    f"wheel diameter {2 * self.wheel_radius:.3f} m)"
                )
        cg_x = self.centre_of_mass(SidePose())[0]
        if not axles[REAR, 0] < cg_x < axles[FRONT, 0]:
            raise ConfigError(
                f"rover {self.name!r}: the centre of mass (x = {cg_x:.3f} m) lies outside the "
                f"wheel support [{axles[REAR, 0]:.3f}, {axles[FRONT, 0]:.3f}] m on flat ground"
            )

    # -- presets -------------------------------------------------------------------------------
    @classmethod
    def preset(cls, name: str, **overrides: Any) -> RockerBogie:
        """A named preset (see :data:`PRESETS`), optionally with fields replaced.

        Raises:
            UnknownNameError: for an unknown preset, with close matches, or an unknown field.
        """
        if name not in PRESETS:
            raise UnknownNameError("rover preset", name, PRESETS)
        rover = PRESETS[name]
        names = {f.name for f in fields(cls)}
        for key in overrides:
            if key not in names:
                raise UnknownNameError("RockerBogie field", key, names)
        return replace(rover, **overrides) if overrides else rover

    # -- derived quantities --------------------------------------------------------------------
    @property
    def side_mass(self) -> float:
        """Mass carried by one side: half the body plus one rocker, one bogie, three wheels [kg]."""
        return 0.5 * self.body_mass + self.rocker_mass + self.bogie_mass + 3.0 * self.wheel_mass

    @property
    def total_mass(self) -> float:
        """Whole rover in [kg]."""
        return 2.0 * self.side_mass

    @property
    def side_weight(self) -> float:
        """Weight carried by one side in [N]."""
        return self.side_mass * self.gravity

    @property
    def spin_inertia(self) -> float:
        """Inertia about a wheel's axle, rotor included, in [kg·m²]: what a wheel torque
        accelerates when the wheel spins free."""
        return 0.5 * self.wheel_mass * self.wheel_radius**2 + self.motor_inertia

    @property
    def bogie_wheelbase(self) -> float:
        """Middle-to-front axle distance in [m]."""
        return math.dist(self.middle_axle, self.front_axle)

    @property
    def bogie_pair_offset(self) -> float:
        """Angle of the middle-to-front axle line in the bogie frame in [rad]; the pair's pitch is
        the bogie pitch plus this."""
        dx = self.front_axle[0] - self.middle_axle[0]
        dz = self.front_axle[1] - self.middle_axle[1]
        return math.atan2(dz, dx)

    @property
    def rear_link_length(self) -> float:
        """Rear-axle-to-bogie-pivot distance in [m]."""
        return math.dist(self.rear_axle, self.bogie_pivot)

    @property
    def rear_link_offset(self) -> float:
        """Angle of the rear-axle-to-bogie-pivot line in the rocker frame in [rad]."""
        dx = self.bogie_pivot[0] - self.rear_axle[0]
        dz = self.bogie_pivot[1] - self.rear_axle[1]
        return math.atan2(dz, dx)

    @property
    def _rocker_cg(self) -> tuple[float, float]:
        return (
            (self.rear_axle[0] + self.bogie_pivot[0]) / 3.0,
            (self.rear_axle[1] + self.bogie_pivot[1]) / 3.0,
        )

    @property
    def _bogie_cg(self) -> tuple[float, float]:
        return (
            (self.middle_axle[0] + self.front_axle[0]) / 3.0,
            (self.middle_axle[1] + self.front_axle[1]) / 3.0,
        )

    @property
    def rocker_cg_local(self) -> FloatArray:
        """Rocker centre of mass in the rocker frame [m]."""
        return (np.zeros(2) + np.array(self.rear_axle) + np.array(self.bogie_pivot)) / 3.0

    @property
    def bogie_cg_local(self) -> FloatArray:
        """Bogie centre of mass in the bogie frame [m]."""
        return (np.zeros(2) + np.array(self.middle_axle) + np.array(self.front_axle)) / 3.0

    # -- side kinematics -----------------------------------------------------------------------
    def side_geometry(self, pose: SidePose, origin: Any = (0.0, 0.0)) -> SideGeometry:
        """World-oriented points of one side with the rocker pivot at ``origin`` [m].

        Computed with scalar math (it runs in every control step's force model); the points are
        the rover frame's points rotated by the body, rocker and bogie pitches.
        """
        ox, oz = float(origin[0]), float(origin[1])
        cb, sb = math.cos(pose.body_pitch), math.sin(pose.body_pitch)
        cr, sr = math.cos(pose.rocker_pitch), math.sin(pose.rocker_pitch)
        cg, sg = math.cos(pose.bogie_pitch), math.sin(pose.bogie_pitch)

        def rocker(p: Any) -> tuple[float, float]:
            return ox + cr * p[0] - sr * p[1], oz + sr * p[0] + cr * p[1]

        bpx, bpz = rocker(self.bogie_pivot)

        def bogie(p: Any) -> tuple[float, float]:
            return bpx + cg * p[0] - sg * p[1], bpz + sg * p[0] + cg * p[1]

        bx, bz = self.body_cg
        return SideGeometry(
            rocker_pivot=np.array([ox, oz]),
            bogie_pivot=np.array([bpx, bpz]),
            axles=np.array(
                [rocker(self.rear_axle), bogie(self.middle_axle), bogie(self.front_axle)]
            ),
            body_cg=np.array([ox + cb * bx - sb * bz, oz + sb * bx + cb * bz]),
            rocker_cg=np.array(rocker(self._rocker_cg)),
            bogie_cg=np.array(bogie(self._bogie_cg)),
            rocker_pitch=pose.rocker_pitch,
            bogie_pitch=pose.bogie_pitch,
        )

    def axle_velocities(
        self, pose: SidePose, rates: SideRates, pivot_velocity: Any = (0.0, 0.0)
    ) -> FloatArray:
        """Rear, middle and front axle velocities, shape (3, 2) in [m/s], for a rocker pivot
        moving at ``pivot_velocity`` [m/s]."""
        v0 = np.asarray(pivot_velocity, dtype=float)
        g = self.side_geometry(pose)
        w_r, w_b = rates.rocker_pitch_rate, rates.bogie_pitch_rate
        v_bp = v0 + w_r * _perp(g.bogie_pivot - g.rocker_pivot)
        return np.stack(
            [
                v0 + w_r * _perp(g.axles[REAR] - g.rocker_pivot),
                v_bp + w_b * _perp(g.axles[MIDDLE] - g.bogie_pivot),
                v_bp + w_b * _perp(g.axles[FRONT] - g.bogie_pivot),
            ]
        )

    def centre_of_mass(self, pose: SidePose) -> FloatArray:
        """Centre of mass of the side's share (half body, rocker, bogie, wheels) [m], relative to
        the rocker pivot."""
        g = self.side_geometry(pose)
        weighted = (
            0.5 * self.body_mass * g.body_cg
            + self.rocker_mass * g.rocker_cg
            + self.bogie_mass * g.bogie_cg
            + self.wheel_mass * g.axles.sum(axis=0)
        )
        return weighted / self.side_mass

    def settled_pose(self, body_pitch: float = 0.0) -> SidePose:
        """The pose on flat ground: all three wheels touching a level line.

        With the body at ``body_pitch``, the rocker and bogie angles are those that put the three
        axle centres on one horizontal line (flat ground).
        """
        # Bogie pitch levels the middle and front axles; rocker pitch then levels the rear axle
        # with the middle one.
        bogie_pitch = -self.bogie_pair_offset
        mid_in_rocker = lambda rocker_pitch: (  # noqa: E731
            _rot(rocker_pitch) @ np.array(self.bogie_pivot)
            + _rot(bogie_pitch) @ np.array(self.middle_axle)
        )
        rear = np.array(self.rear_axle)

        def height_gap(rocker_pitch: float) -> float:
            return float((_rot(rocker_pitch) @ rear)[1] - mid_in_rocker(rocker_pitch)[1])

        lo, hi = -1.0, 1.0
        if (height_gap(lo) > 0) == (height_gap(hi) > 0):
            raise ConfigError(
                f"rover {self.name!r}: no rocker pitch within ±1 rad puts the rear axle level with "
                "the middle one; check rear_axle, bogie_pivot and middle_axle"
            )
        for _ in range(100):
            mid = 0.5 * (lo + hi)
            if (height_gap(lo) > 0) == (height_gap(mid) > 0):
                lo = mid
            else:
                hi = mid
        rocker_pitch = 0.5 * (lo + hi)
        return SidePose(
            body_pitch=body_pitch,
            rocker_angle=rocker_pitch - body_pitch,
            bogie_angle=bogie_pitch - rocker_pitch,
        )


def _fsrl_microrover() -> RockerBogie:
    return RockerBogie(
        name="fsrl-microrover",
        wheel_radius=0.035,
        wheel_width=0.03,
        track_width=0.26,
        rear_axle=(-0.14, -0.085),
        bogie_pivot=(0.07, -0.06),
        middle_axle=(-0.07, -0.025),
        front_axle=(0.07, -0.025),
        body_cg=(0.0, 0.02),
        body_size=(0.30, 0.16, 0.08),
        body_mass=3.0,
        rocker_mass=0.25,
        bogie_mass=0.15,
        wheel_mass=0.10,
        motor_torque_limit=0.35,
        motor_inertia=2e-3,
        min_normal_force=0.5,
        top_speed=0.08,
        notes=(
            "Iagnemma & Dubowsky's FSRL microrover (Iagnemma et al., ISER 1999): the paper gives "
            "the front-middle wheelbase (0.14 m) and the top speed (0.08 m/s). Assumed here: "
            "equal axle spacing (rear-middle 0.14 m), wheel radius 35 mm, width 30 mm, track "
            "0.26 m, axles 85 mm below the rocker pivot, total mass 4.4 kg (body 3.0 kg), geared "
            "DC motors limited to 0.35 N·m at the wheel, with 2e-3 kg·m² of reflected rotor "
            "inertia (a 0.5 g·cm² rotor through a 200:1 gearbox)."
        ),
    )


def _sojourner() -> RockerBogie:
    return RockerBogie(
        name="sojourner",
        wheel_radius=0.065,
        wheel_width=0.07,
        track_width=0.41,
        rear_axle=(-0.255, -0.13),
        bogie_pivot=(0.13, -0.07),
        middle_axle=(-0.115, -0.06),
        front_axle=(0.115, -0.06),
        body_cg=(0.0, 0.02),
        body_size=(0.48, 0.30, 0.14),
        body_mass=8.2,
        rocker_mass=0.55,
        bogie_mass=0.35,
        wheel_mass=0.25,
        motor_torque_limit=1.6,
        motor_inertia=6e-3,
        min_normal_force=1.0,
        top_speed=0.01,
        notes=(
            "Mars Pathfinder's Sojourner (Matijevic 1997; NASA/JPL fact sheets): 11.5 kg, "
            "0.63 m long x 0.48 m wide x 0.28 m high, wheels 0.13 m in diameter, top speed "
            "about 1 cm/s. Assumed here: the bogie carries the front and middle wheels (the "
            "Rocky layout this package models), axle spacing 0.27 m rear-middle and 0.23 m "
            "middle-front, 0.41 m track, mass split body 8.2 kg, rockers 0.55 kg, bogies "
            "0.35 kg, wheels 0.25 kg, and 1.6 N·m per wheel motor with 6e-3 kg·m² of reflected "
            "rotor inertia. Earth gravity by default; "
            "pass gravity=3.71 for Mars."
        ),
    )


#: Built-in rover presets by name (read-only).
PRESETS: Mapping[str, RockerBogie] = MappingProxyType(
    {r.name: r for r in (_fsrl_microrover(), _sojourner())}
)


#: A wheel radius past this, in [m], in a rover file is taken for a unit mistake (millimetres).
_MAX_WHEEL_RADIUS = 2.0


def load_rover(spec: str) -> RockerBogie:
    """A rover by preset name, or from a TOML file describing your own.

    The file holds :class:`RockerBogie`'s fields (lengths in [m], masses in [kg]; points as
    ``[x, z]``), optionally on top of a preset named by ``preset``, whose fields it then
    replaces: for example ``preset = "fsrl-microrover"``, ``wheel_radius = 0.06``,
    ``front_axle = [0.09, -0.06]``. ``name`` defaults to the file's stem. Without a preset
    every field must be given, the masses and motor figures too (the simulation and the force
    model use them; the estimators use the lengths, and ``traction estimate-rover`` takes its
    default slip noise from ``top_speed``).

    Raises:
        UnknownNameError: for a name that is neither a preset nor a file ending in ``.toml``.
        ConfigError: for an unreadable file, an unknown field (with close matches), a missing
            one, a wrong type, an impossible geometry or a wheel radius over 2 m (probably
            millimetres).
    """
    if spec in PRESETS:
        return PRESETS[spec]
    path = Path(spec)
    if path.suffix.lower() != ".toml":
        raise UnknownNameError("rover preset (or a rover .toml file)", spec, PRESETS)
    from .config import from_mapping, load_toml, to_mapping

    data = load_toml(path)
    base = data.pop("preset", None)
    merged: dict[str, Any] = {"name": path.stem}
    if base is not None:
        if not isinstance(base, str):
            raise ConfigError(f"{path}: preset must be a preset name, got {base!r}")
        if base not in PRESETS:
            raise ConfigError(f"{path}: {UnknownNameError('rover preset', base, PRESETS)}")
        merged.update(to_mapping(PRESETS[base]))
        merged["name"] = path.stem
        merged["notes"] = f"{path}, on top of the {base} preset"  # not the preset's sources
    merged.update(data)
    radius = merged.get("wheel_radius")
    if isinstance(radius, int | float) and radius > _MAX_WHEEL_RADIUS:  # before the geometry
        raise ConfigError(
            f"{path}: wheel_radius is {radius:g} m; lengths are in metres (is the file in "
            "millimetres?)"
        )
    try:
        return from_mapping(RockerBogie, merged)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
