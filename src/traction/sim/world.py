"""The PyBullet rover world: terrain, rover, differential, sensors and ground truth.

Contact models
    ``"proxy"`` (the default on smooth terrains): each wheel (a sphere of the wheel radius on its
    axle) collides only with its own thin static box, moved once per control period so that its
    top face is the tangent plane of the terrain's exact profile at the wheel's exact contact
    point (Newton's method on the profile, warm-started). Within the period the wheel rolls on
    that plane, whose normal then lags the exact one by κ·d (curvature κ, distance rolled d):
    measured at the trial speed of 0.05 m/s, the contact normal Bullet solves with is within
    0.6° of the reported true contact angle at worst (0.05° on average over an `incline-20`
    climb, 0.16° on bumps); moving the planes every physics step would bring that to 0.15–0.2°
    at six pose resets per physics step. A sphere on a smooth surface whose curvature
    radius exceeds the wheel's touches at one point with the surface's normal, and the tangent
    plane there gives the same point and normal, so this is the exact single-point contact. It
    avoids Bullet's heightfield artefacts (tilted normals at triangle edges, a spurious rolling
    resistance of ~1 % of the weight; see :mod:`traction.sim.terrain`) and is several times
    faster. The ground truth contact angle is then exactly the profile's slope angle at the
    contact point.

    ``"mesh"``: the terrain's own geometry (boxes, heightfields). Always used for :class:`Step`,
    whose vertical face a tangent plane cannot represent; there the contact angle comes from the
    contact normal (0 on the treads, the edge-to-centre direction on the edge).

Every PyBullet call passes ``physicsClientId``: worlds in one process do not interact.
"""

from __future__ import annotations

import contextlib
import math
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..errors import ConfigError, SimulationError
from ..estimation.rover_types import RoverMeasurement, RoverNoise
from ..rover import RockerBogie
from ..sim.planar import PlanarSide
from .backend import Backend
from .bullet import p
from .sensors import FaultSpec, SensorModel, SensorSpec
from .terrain import Step, Terrain, TerrainGrid
from .truth import Truth, slip_ratio
from .urdf import DifferentialSettings, RoverHandle, load_rover

__all__ = ["World", "assumed_noise", "check_proxy_contact", "scenario_x_range"]

FloatArray = NDArray[np.float64]
ContactModel = Literal["auto", "proxy", "mesh"]

#: Proxy box half-extents as multiples of the wheel radius (along the tangent, across, thickness).
_PROXY_HALF = (3.0, 1.5, 0.25)


#: The x range [m] the world's terrain geometry and checks cover unless a scenario needs more.
DEFAULT_X_RANGE = (-1.0, 4.0)

#: Spacing [m] of the regular curvature samples of :func:`check_proxy_contact`.
_CURVATURE_SPACING = 0.00025

#: Most regular samples of :func:`check_proxy_contact` (50 m at 0.25 mm; a longer stretch is
#: sampled more coarsely, then finely around its highest peaks, at most :data:`_MAX_PEAKS`).
_MAX_CURVATURE_SAMPLES = 200_001
_MAX_PEAKS = 2000

#: Largest ``r · κ`` the tangent-plane contact accepts (1 is a dip as tight as the wheel).
_MAX_R_KAPPA = 0.9


def scenario_x_range(rover: RockerBogie, start_x: float, distance: float) -> tuple[float, float]:
    """The x range [m] a trial's terrain must cover: :data:`DEFAULT_X_RANGE`, widened where
    needed to half a metre behind the rear axle at the start (``start_x`` [m]) and half a
    metre past the front wheel at the goal (``distance`` [m] further on)."""
    axles = rover.side_geometry(rover.settled_pose()).axles
    length = float(axles[:, 0].max() - axles[:, 0].min()) + rover.wheel_radius
    low = min(DEFAULT_X_RANGE[0], start_x - 0.5)
    high = max(DEFAULT_X_RANGE[1], start_x + distance + length + 0.5)
    return low, high


def assumed_noise(rover: RockerBogie, model: SensorModel) -> RoverNoise:
    """The noise an estimator of ``rover`` assumes for the sensors of ``model``: theirs, plus a
    slip allowance of 2 % of the rover's top speed on the wheel-centre speeds
    (:meth:`World.sensor_noise`)."""
    return model.noise(slip_speed_std=0.02 * rover.top_speed)


def check_proxy_contact(
    terrain: Terrain, wheel_radius: float, x_range: tuple[float, float] = DEFAULT_X_RANGE
) -> None:
    """Raise :class:`ConfigError` unless the tangent-plane contact fits ``terrain`` over
    ``x_range`` [m]: each wheel of radius ``wheel_radius`` [m] must touch at one point, so the
    concave curvature must stay below ``0.9 / r``, and no corner may be left unrounded.

    The curvature is sampled every 0.25 mm, and densely wherever the profile says it peaks
    over a shorter stretch (:meth:`~traction.sim.profiles.Profile.curvature_probes`, a ramp's
    blend); a sharp dip (:meth:`~traction.sim.profiles.Profile.sharp_dips`) is refused
    outright."""
    x0, x1 = x_range
    n = max(20001, math.ceil((x1 - x0) / _CURVATURE_SPACING) + 1)
    coarse = n > _MAX_CURVATURE_SAMPLES  # a long stretch: coarser, then fine near the peaks
    x = np.linspace(x0, x1, min(n, _MAX_CURVATURE_SAMPLES))
    r = wheel_radius
    for side in (0, 1):
        profile = terrain.profile(side)
        for at in profile.sharp_dips():
            if x0 <= at <= x1:
                raise ConfigError(
                    f"the terrain has a sharp concave corner at x = {at:.3f} m: a {r} m wheel "
                    "would touch it at two points, which the tangent-plane contact cannot "
                    "model; round it (a ramp blend > 0, a few wheel radii long)"
                )
        probes = profile.curvature_probes()
        xs = np.concatenate([x, probes[(probes >= x0) & (probes <= x1)]])
        kappa = np.asarray(profile.curvature(xs))
        if coarse:  # every 0.25 mm around the highest coarse samples past half the limit
            step = float(x[1] - x[0])
            high = np.flatnonzero(kappa[: x.size] * r >= 0.5 * _MAX_R_KAPPA)
            high = high[np.argsort(kappa[high])[::-1][:_MAX_PEAKS]]
            offsets = np.arange(-step, step, _CURVATURE_SPACING)
            fine = (x[high][:, None] + offsets[None, :]).ravel()
            xs = np.concatenate([xs, fine])
            kappa = np.concatenate([kappa, np.asarray(profile.curvature(fine))])
        worst = float(np.max(kappa)) * r
        if worst >= _MAX_R_KAPPA:
            at = float(xs[int(np.argmax(kappa))])
            raise ConfigError(
                f"the terrain is too sharply curved for the {r} m wheels near x = {at:.3f} m "
                f"(r·κ = {worst:.2f} >= {_MAX_R_KAPPA}): a wheel would touch it at two points; "
                "round the corner more (e.g. a longer ramp blend) or make the features longer "
                "(in Python, World(contact='mesh') takes any terrain)"
            )


class World(Backend):
    """A rocker-bogie rover on a terrain, in its own PyBullet client.

    Args:
        rover: The geometry (URDF generated from it).
        terrain: The ground.
        seed: Seed of the sensor noise and faults.
        gui: Open a window instead of DIRECT mode.
        physics_dt: Physics step in [s].
        control_dt: Control period in [s]; a whole multiple of ``physics_dt``.
        sensors: Sensor noise; defaults to :class:`SensorSpec`.
        faults: Injected faults; defaults to none.
        contact: ``"auto"`` (proxy on smooth terrains, mesh for a step), ``"proxy"`` or ``"mesh"``.
        solver_iterations: Bullet's constraint-solver iterations per step. At 10 the
            differential's gear constraint yields ~0.1° under the body's moment on a 20° slope;
            20 holds it to 0.0001°.
        oracle: Whether measurements carry the true contact angles (for the ``truth`` oracle).
        x_range: Extent of built terrain geometry along x in [m] (mesh contact).
        differential: The rocker gear constraint; by default ``erp = 0.8``, which settles the
            rockers' common-mode error within a second of resting on a slope.

    Raises:
        ConfigError: on a physics step longer than the control step, rates that do not divide,
            or an unknown contact model.
    """

    def __init__(
        self,
        rover: RockerBogie,
        terrain: Terrain,
        seed: int = 0,
        gui: bool = False,
        physics_dt: float = 1.0 / 200.0,
        control_dt: float = 1.0 / 50.0,
        sensors: SensorSpec | None = None,
        faults: FaultSpec | None = None,
        contact: ContactModel = "auto",
        solver_iterations: int = 20,
        oracle: bool = True,
        x_range: tuple[float, float] = DEFAULT_X_RANGE,
        differential: DifferentialSettings | None = None,
    ) -> None:
        if not (math.isfinite(physics_dt) and physics_dt > 0):
            raise ConfigError(f"physics_dt must be > 0 s, got {physics_dt!r}")
        if not (math.isfinite(control_dt) and control_dt > 0):
            raise ConfigError(f"control_dt must be > 0 s, got {control_dt!r}")
        if physics_dt > control_dt * (1 + 1e-9):
            raise ConfigError(
                f"physics_dt ({physics_dt} s) is longer than control_dt ({control_dt} s); the "
                "physics must take at least one step per control period"
            )
        ratio = control_dt / physics_dt
        if abs(ratio - round(ratio)) > 1e-6:
            raise ConfigError(
                f"control_dt ({control_dt} s) must be a whole multiple of physics_dt "
                f"({physics_dt} s)"
            )
        if contact not in ("auto", "proxy", "mesh"):
            raise ConfigError(f"contact must be 'auto', 'proxy' or 'mesh', got {contact!r}")
        if not isinstance(terrain, Terrain):
            raise ConfigError(f"terrain must be a traction.sim.terrain.Terrain, got {terrain!r}")
        self.rover = rover
        self.terrain = terrain
        self.differential = differential or DifferentialSettings(erp=0.8)
        self.physics_dt = float(physics_dt)
        self.control_dt = float(control_dt)
        self.substeps = round(ratio)
        self.contact = (
            ("mesh" if isinstance(terrain, Step) else "proxy") if contact == "auto" else contact
        )
        if self.contact == "proxy" and isinstance(terrain, Step):
            raise ConfigError("a Step needs contact='mesh': a tangent plane has no vertical face")
        if self.contact == "proxy":  # before connecting: a refused terrain leaves no server
            check_proxy_contact(terrain, rover.wheel_radius, x_range)
        self.rng = np.random.default_rng(seed)
        self.sensor_model = SensorModel(
            sensors or SensorSpec(), faults or FaultSpec(), self.rng, oracle
        )
        self._client = -1
        self._client = p.connect(p.GUI if gui else p.DIRECT)
        if self._client < 0:
            raise SimulationError("PyBullet could not connect (is another GUI already open?)")
        c = self._client
        self._terrain_bodies: list[int] = []
        self._proxies: list[int] = []
        try:
            p.resetSimulation(physicsClientId=c)
            p.setGravity(0.0, 0.0, -rover.gravity, physicsClientId=c)
            p.setPhysicsEngineParameter(
                fixedTimeStep=self.physics_dt,
                numSolverIterations=solver_iterations,
                physicsClientId=c,
            )
            if self.contact == "mesh":
                grid = TerrainGrid.for_rover(rover, *x_range)
                self._terrain_bodies = terrain.build(c, grid)
        except BaseException:
            self.close()  # no server left behind by a world that was never made
            raise
        self._handle: RoverHandle | None = None
        self._u = np.zeros(6)
        self._mu = np.full(6, math.nan)
        self._t = 0.0
        self._torques = np.zeros(6)
        self._truth: Truth | None = None
        self._previous: tuple[float, FloatArray, FloatArray, FloatArray] | None = None
        self._track_y = np.array([0.5, 0.5, 0.5, -0.5, -0.5, -0.5]) * rover.track_width

    @classmethod
    def from_scenario(cls, rover: RockerBogie, scenario: Any, seed: int) -> World:
        """Build the world of a :class:`~traction.trials.scenario.Scenario` for trial ``seed``."""
        terrain = scenario.build_terrain(rover)
        seq = np.random.SeedSequence([scenario.seed, seed])
        return cls(
            rover,
            terrain,
            seed=int(seq.generate_state(1)[0]),
            physics_dt=1.0 / scenario.rates.physics,
            control_dt=1.0 / scenario.rates.control,
            sensors=scenario.sensors,
            faults=scenario.faults,
            x_range=scenario_x_range(rover, scenario.start_x, scenario.goal.distance),
        )

    # -- helpers -----------------------------------------------------------------------------
    @property
    def client_id(self) -> int:
        """The PyBullet client of this world."""
        return self._client

    @property
    def handle(self) -> RoverHandle:
        """The loaded rover (after :meth:`reset`)."""
        if self._handle is None:
            raise SimulationError("call World.reset() before using the rover")
        return self._handle

    def _contact_points(self, centres: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Exact contact coordinates u, heights and slopes under the six wheel centres.

        The contact is the foot of the normal from the wheel centre to the wheel's track
        profile: Newton on ``(u − cx) + (f(u) − cz) f'(u) = 0``, warm-started from the last
        contact (the wheels move about a millimetre per control step, so one Newton step from
        there is enough: its error is quadratic in that millimetre).
        """
        u = self._u
        cx, cz = centres[:, 0], centres[:, 2]
        groups = ((slice(0, 6), 0),) if self.terrain.is_2d else ((slice(0, 3), 0), (slice(3, 6), 1))
        heights = np.empty(6)
        slopes = np.empty(6)
        for k, side in groups:
            prof = self.terrain.profile(side)
            uk = u[k]
            f, d1, d2 = prof.derivatives(uk)
            uk = uk - ((uk - cx[k]) + (f - cz[k]) * d1) / (1.0 + d1 * d1 + (f - cz[k]) * d2)
            f, d1, _ = prof.derivatives(uk)
            u[k], heights[k], slopes[k] = uk, f, d1
        return u.copy(), heights, slopes

    def _update_proxies(self) -> None:
        c, h = self._client, self.handle
        states = p.getLinkStates(h.body_id, list(h.wheel_joints), physicsClientId=c)
        centres = np.array([s[4] for s in states])
        u, heights, slopes = self._contact_points(centres)
        half = self.rover.wheel_radius * _PROXY_HALF[2]
        theta = np.arctan(slopes)
        fmap = self.terrain.friction_map
        mu = fmap.mu(u) if fmap.regions else np.full(6, fmap.default)
        for k, body in enumerate(self._proxies):
            s, co = math.sin(theta[k]), math.cos(theta[k])
            pos = (u[k] + s * half, float(centres[k, 1]), heights[k] - co * half)
            quat = (0.0, -math.sin(0.5 * theta[k]), 0.0, math.cos(0.5 * theta[k]))
            p.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=c)
            if mu[k] != self._mu[k]:
                p.changeDynamics(body, -1, lateralFriction=float(mu[k]), physicsClientId=c)
                self._mu[k] = mu[k]

    def _make_proxies(self) -> None:
        c, h = self._client, self.handle
        r = self.rover.wheel_radius
        shape = p.createCollisionShape(
            p.GEOM_BOX, halfExtents=[r * e for e in _PROXY_HALF], physicsClientId=c
        )
        self._proxies = []
        for link in h.wheel_joints:
            body = p.createMultiBody(0, shape, basePosition=[0, 0, -10], physicsClientId=c)
            p.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=c)
            p.setCollisionFilterPair(body, h.body_id, -1, link, 1, physicsClientId=c)
            self._proxies.append(body)
        self._mu[:] = math.nan

    # -- Backend API -------------------------------------------------------------------------
    def reset(self, x: float = 0.0, settle_time: float = 0.6) -> None:
        """Place the rover with its rear axles over path position ``x`` [m], settled.

        The pose comes from the exact planar solution on each side's profile (rocker pitch,
        bogie angle), the body pitch is the two rockers' mean (the differential), and the rover
        then settles under gravity with its wheels braked for ``settle_time`` [s]. The clock
        restarts at 0 afterwards.
        """
        c = self._client
        if self._handle is not None:
            p.removeBody(self._handle.body_id, physicsClientId=c)
            for body in self._proxies:
                p.removeBody(body, physicsClientId=c)
            self._handle = None
        rover = self.rover
        sides = []
        contacts = []
        for side in (0, 1):
            planar = PlanarSide(self.terrain.profile(side), rover)
            u_rear = float(x)
            u_mid = planar.middle_contact(u_rear)
            pivot, rho_b, u_front = planar.bogie_state(u_mid)
            contacts += [u_rear, u_mid, u_front]
            c_rear = planar.bogie.centre(u_rear)[0]
            e = pivot - c_rear
            rho_r = math.atan2(e[1], e[0]) - rover.rear_link_offset
            rot = np.array(
                [[math.cos(rho_r), -math.sin(rho_r)], [math.sin(rho_r), math.cos(rho_r)]]
            )
            origin = c_rear - rot @ np.array(rover.rear_axle)
            sides.append((rho_r, rho_b, origin))
        pitch = 0.5 * (sides[0][0] + sides[1][0])
        origin = 0.5 * (sides[0][2] + sides[1][2])
        lift = 2e-3
        quat = p.getQuaternionFromEuler([0.0, -pitch, 0.0], physicsClientId=c)
        self._handle = load_rover(
            c, rover, (origin[0], 0.0, origin[1] + lift), quat, differential=self.differential
        )
        h = self._handle
        for side in (0, 1):
            rho_r, rho_b, _ = sides[side]
            p.resetJointState(h.body_id, h.rocker_joints[side], rho_r - pitch, physicsClientId=c)
            p.resetJointState(h.body_id, h.bogie_joints[side], rho_b - rho_r, physicsClientId=c)
        self._u = np.array(contacts)
        if self.contact == "proxy":
            self._make_proxies()
        brake = 10.0 * rover.motor_torque_limit
        for _ in range(max(1, round(settle_time / self.physics_dt))):
            p.setJointMotorControlArray(
                h.body_id,
                list(h.wheel_joints),
                p.VELOCITY_CONTROL,
                targetVelocities=[0.0] * 6,
                forces=[brake] * 6,
                physicsClientId=c,
            )
            self._physics_step()
        p.setJointMotorControlArray(
            h.body_id,
            list(h.wheel_joints),
            p.VELOCITY_CONTROL,
            targetVelocities=[0.0] * 6,
            forces=[0.0] * 6,
            physicsClientId=c,
        )
        self._t = 0.0
        self._torques = np.zeros(6)
        self._truth = None
        self._previous = None
        self.sensor_model.reset()

    def _physics_step(self) -> None:
        if self.contact == "proxy":
            self._update_proxies()
        p.stepSimulation(physicsClientId=self._client)

    def step(self, torques: NDArray[np.float64]) -> None:
        """Apply the six wheel torques [N·m], saturated at the motor limit, for one control
        period of physics steps.

        Raises:
            ConfigError: if ``torques`` is not six finite numbers.
        """
        tau = np.asarray(torques, dtype=float)
        if tau.shape != (6,):
            raise ConfigError(f"torques must have shape (6,), got {tau.shape}")
        if not np.all(np.isfinite(tau)):
            raise ConfigError(f"torques must be finite, got {tau}")
        limit = self.rover.motor_torque_limit
        tau = np.clip(tau, -limit, limit)
        h, c = self.handle, self._client
        if self.contact == "proxy":
            # Once per control period: the wheels move ~1 mm at trial speeds, and a tangent plane
            # displaced by d along a terrain of curvature κ errs by κ d²/2 (a few µm).
            self._update_proxies()
        wheels, forces = list(h.wheel_joints), tau.tolist()
        for _ in range(self.substeps):
            # PyBullet clears torque commands after every physics step: apply them each time.
            p.setJointMotorControlArray(
                h.body_id, wheels, p.TORQUE_CONTROL, forces=forces, physicsClientId=c
            )
            p.stepSimulation(physicsClientId=c)
        self._t += self.control_dt
        self._torques = tau
        self._truth = None

    def sensors(self) -> RoverMeasurement:
        return self.sensor_model.measure(self.truth())

    def sensor_noise(self) -> RoverNoise:
        """The sensors' noise, plus a slip allowance of 2 % of the rover's top speed on the
        wheel-centre speeds (micro-slip and contact compliance make r·ω differ from the true
        speed even below the friction limit); see :func:`assumed_noise`."""
        return assumed_noise(self.rover, self.sensor_model)

    def truth(self) -> Truth:
        if self._truth is None:
            self._truth = self._compute_truth()
        return self._truth

    def side_points(self) -> FloatArray:
        h, c = self.handle, self._client
        links = []
        for side in (0, 1):
            links += [
                h.rocker_joints[side],
                h.bogie_joints[side],
                *h.wheel_joints[3 * side : 3 * side + 3],
            ]
        states = p.getLinkStates(h.body_id, links, physicsClientId=c)
        xyz = np.array([s[4] for s in states]).reshape(2, 5, 3)
        return xyz[:, :, [0, 2]]

    def close(self) -> None:
        if self._client >= 0:
            with contextlib.suppress(p.error):  # already gone
                p.disconnect(physicsClientId=self._client)
            self._client = -1

    def __del__(self) -> None:  # pragma: no cover - safety net
        with contextlib.suppress(Exception):
            self.close()

    # -- ground truth ------------------------------------------------------------------------
    def _compute_truth(self) -> Truth:
        h, c, rover = self.handle, self._client, self.rover
        pos, quat = p.getBasePositionAndOrientation(h.body_id, physicsClientId=c)
        lin, ang = p.getBaseVelocity(h.body_id, physicsClientId=c)
        R = np.array(p.getMatrixFromQuaternion(quat, physicsClientId=c)).reshape(3, 3)
        pitch = math.asin(max(-1.0, min(1.0, float(R[2, 0]))))
        roll = math.asin(max(-1.0, min(1.0, float(R[2, 1]))))
        w_body = R.T @ np.array(ang)
        pitch_rate, roll_rate = -float(w_body[1]), float(w_body[0])
        joints = [*h.rocker_joints, *h.bogie_joints, *h.wheel_joints]
        js = p.getJointStates(h.body_id, joints, physicsClientId=c)
        q = np.array([s[0] for s in js])
        qd = np.array([s[1] for s in js])
        rockers, bogies = q[0:2], q[2:4]
        rocker_rates, bogie_rates = qd[0:2], qd[2:4]
        wheel_rates = qd[4:10]
        states = p.getLinkStates(
            h.body_id, list(h.wheel_joints), computeLinkVelocity=1, physicsClientId=c
        )
        centres = np.array([s[4] for s in states])
        # Absolute wheel spin angle: the joint angle minus the parent link's pitch (nose-up
        # pitch is a rotation about −y, a forward wheel spin is about +y).
        parent_pitch = np.empty(6)
        parent_rate = np.empty(6)
        for side in (0, 1):
            rocker_pitch = pitch + rockers[side]
            bogie_pitch = rocker_pitch + bogies[side]
            parent_pitch[3 * side : 3 * side + 3] = (rocker_pitch, bogie_pitch, bogie_pitch)
            rocker_pitch_rate = pitch_rate + rocker_rates[side]
            bogie_pitch_rate = rocker_pitch_rate + bogie_rates[side]
            parent_rate[3 * side : 3 * side + 3] = (
                rocker_pitch_rate,
                bogie_pitch_rate,
                bogie_pitch_rate,
            )
        spin_angle = q[4:10] - parent_pitch
        base = np.array(pos)
        # Velocities over the last control period, from displacements: Bullet's reported link
        # velocities include its penetration-recovery push (a steady ~0.4 mm/s "vertical
        # velocity" of a rover standing still), which would bias the slip.
        if self._previous is not None and self._t > self._previous[0]:
            t_prev, centres_prev, spin_prev, base_prev = self._previous
            span = self._t - t_prev
            velocity = (centres - centres_prev) / span
            spin = (spin_angle - spin_prev) / span
            lin = tuple((base - base_prev) / span)
        else:
            velocity = np.array([s[6] for s in states])
            spin = wheel_rates - parent_rate
        self._previous = (self._t, centres, spin_angle, base)

        normal = np.zeros(6)
        traction = np.zeros(6)
        normal_angles = np.full(6, math.nan)
        contact_x = centres[:, 0].copy()
        force = np.zeros((6, 3))
        n_sum = np.zeros((6, 3))
        x_weighted = np.zeros(6)
        fn_total = np.zeros(6)  # Σ of the normal-force magnitudes, to weigh the contact x
        wheel_of = {link: k for k, link in enumerate(h.wheel_joints)}
        ground = set(self._proxies) | set(self._terrain_bodies)
        # Unfiltered query: points come in Bullet's internal (A, B) order, in which the normal
        # points from B to A and the reported friction forces act on A. (With a bodyA filter,
        # PyBullet swaps the bodies and the normal but not the friction directions.)
        for pt in p.getContactPoints(physicsClientId=c):
            if pt[1] == h.body_id and pt[3] in wheel_of and pt[2] in ground:
                k, sign = wheel_of[pt[3]], 1.0  # the wheel is A
            elif pt[2] == h.body_id and pt[4] in wheel_of and pt[1] in ground:
                k, sign = wheel_of[pt[4]], -1.0  # the wheel is B
            else:
                continue
            n_vec = sign * np.array(pt[7])  # from the ground to the wheel
            friction = pt[10] * np.array(pt[11]) + pt[12] * np.array(pt[13])
            n_sum[k] += pt[9] * n_vec
            force[k] += pt[9] * n_vec + sign * friction
            x_weighted[k] += pt[9] * (pt[6][0] if sign > 0 else pt[5][0])
            fn_total[k] += pt[9]
        for k in range(6):
            normal[k] = float(np.linalg.norm(n_sum[k]))
            if normal[k] > 0:
                n_unit = n_sum[k] / normal[k]
                normal_angles[k] = math.atan2(-n_unit[0], n_unit[2])
                contact_x[k] = x_weighted[k] / fn_total[k]
                tangent = np.array([n_unit[2], 0.0, -n_unit[0]])
                traction[k] = float(force[k] @ tangent)
        in_contact = normal > 1e-9
        if self.contact == "proxy":
            _, _, slopes = self._contact_points(centres)
            angles = np.arctan(slopes)
        elif isinstance(self.terrain, Step):
            angles = normal_angles.copy()
        else:
            angles = np.arctan(self.terrain.slope(contact_x, self._track_y))
        angles = np.where(in_contact, angles, math.nan)
        tangent_xz = np.stack(
            [np.cos(np.nan_to_num(angles)), np.sin(np.nan_to_num(angles))], axis=1
        )
        v_t = np.einsum("ij,ij->i", velocity[:, [0, 2]], tangent_xz)
        slip = np.where(in_contact, slip_ratio(v_t, rover.wheel_radius * spin), math.nan)
        slip_speed = np.where(in_contact, np.abs(rover.wheel_radius * spin - v_t), math.nan)
        return Truth(
            t=self._t,
            body_position=np.array(pos),
            body_velocity=np.array(lin),
            body_pitch=pitch,
            body_roll=roll,
            body_pitch_rate=pitch_rate,
            body_roll_rate=roll_rate,
            rocker_angles=rockers,
            bogie_angles=bogies,
            rocker_rates=rocker_rates,
            bogie_rates=bogie_rates,
            wheel_rates=wheel_rates,
            contact_angles=angles,
            normal_angles=normal_angles,
            in_contact=in_contact,
            wheel_velocity=velocity,
            slip=slip,
            slip_speed=slip_speed,
            normal_force=normal,
            traction_force=traction,
            torques=self._torques.copy(),
        )
