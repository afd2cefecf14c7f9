"""Exact planar ground truth for a two-wheel vehicle on a terrain profile.

The wheel centres ride the terrain's offset curve ``c(u) = p(u) + r n(u)``, where
``p(u) = (u, y(u))`` is the contact point at terrain coordinate ``u`` and ``n`` the upward unit
normal. Its tangent is parallel to the terrain's, ``c'(u) = (1, y')(1 − r κ_y)`` with
``κ_y = y''/(1+y'²)^{3/2}``, so the contact angle γ = atan(y'(u)) is also the centre path's
tangent angle. The front centre sits one chord ``l`` ahead of the rear centre on the same curve.

Everything is computed analytically (the rear wheel's progress by a tight ODE solve): pitch, pitch
rate, both signed centre speeds and both contact angles satisfy the paper's Eqs. (1)–(2) to
round-off, which is what the estimator tests rely on.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from ..checks import is_finite_number
from ..errors import ConfigError
from ..estimation.base import is_real_number
from ..estimation.log import PairLog
from ..estimation.rover_types import RoverMeasurement
from ..estimation.types import SensorNoise
from ..rover import RockerBogie, SidePose
from .profiles import Profile, StepProfile

__all__ = [
    "PairTruth",
    "PlanarPair",
    "PlanarSide",
    "SideTruth",
    "measure",
    "side_measurements",
]

FloatArray = NDArray[np.float64]
SpeedProfile = float | Callable[[float], float]


@dataclass(frozen=True)
class PairTruth:
    """Exact trajectory of a planar wheel pair, one entry per sample.

    Attributes:
        t: Time in [s].
        u_rear: Terrain coordinate of the rear contact point in [m].
        u_front: Terrain coordinate of the front contact point in [m].
        rear_centre: Rear wheel-centre position, shape (n, 2), (x, z) in [m].
        front_centre: Front wheel-centre position, shape (n, 2), in [m].
        pitch: Body pitch α in [rad].
        pitch_rate: Body pitch rate α̇ in [rad/s].
        v_rear: Signed rear centre speed in [m/s].
        v_front: Signed front centre speed in [m/s].
        gamma_rear: Rear contact angle in [rad].
        gamma_front: Front contact angle in [rad].
    """

    t: FloatArray
    u_rear: FloatArray
    u_front: FloatArray
    rear_centre: FloatArray
    front_centre: FloatArray
    pitch: FloatArray
    pitch_rate: FloatArray
    v_rear: FloatArray
    v_front: FloatArray
    gamma_rear: FloatArray
    gamma_front: FloatArray


@dataclass(frozen=True)
class PlanarPair:
    """A rigid two-wheel vehicle on a terrain profile.

    Attributes:
        profile: The terrain y(x).
        wheelbase: Wheel-centre distance l in [m].
        wheel_radius: Wheel radius r in [m], ``>= 0`` (0 is a point contact).
    """

    profile: Profile
    wheelbase: float
    wheel_radius: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.wheelbase) and self.wheelbase > 0.0):
            raise ConfigError(f"wheelbase must be > 0 m, got {self.wheelbase!r}")
        if not (math.isfinite(self.wheel_radius) and self.wheel_radius >= 0.0):
            raise ConfigError(f"wheel_radius must be >= 0 m, got {self.wheel_radius!r}")

    def centre(self, u: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Wheel-centre position and its derivative w.r.t. the contact coordinate u.

        Returns:
            ``(c, dc/du)``, each of shape ``(*u.shape, 2)``, in [m] and [m/m].
        """
        y, d1, d2 = self.profile.derivatives(u)
        w = np.sqrt(1.0 + d1 * d1)
        r = self.wheel_radius
        c = np.stack([np.asarray(u, dtype=float) - r * d1 / w, y + r / w], axis=-1)
        factor = 1.0 - r * d2 / w**3
        dc = np.stack([factor, d1 * factor], axis=-1)
        return c, dc

    def check_radius(self, u_min: float, u_max: float, samples: int = 4001) -> None:
        """Raise if the wheel cannot follow the terrain on ``[u_min, u_max]``.

        A wheel of radius r touches a dip at one point only if the terrain's curvature there is
        below 1/r; beyond that the offset curve folds over and the wheel would touch twice. A
        corner with no rounding (:meth:`~traction.sim.profiles.Profile.sharp_corners`) is
        refused for r > 0 whether concave (two contacts) or convex (the centre would have to
        swing round the edge, which the offset curve does not hold), and a vertical face
        (:class:`~traction.sim.profiles.StepProfile`) for any r. The curvature is sampled at
        ``samples`` points and wherever the profile says it peaks over a shorter stretch
        (:meth:`~traction.sim.profiles.Profile.curvature_probes`, a ramp's blend).
        """
        if isinstance(self.profile, StepProfile) and self.profile.rise != 0.0:
            raise ConfigError(
                "a step's vertical face cannot be followed by the planar truth's wheels (the "
                "centres ride the offset curve of a smooth profile); simulate it in the PyBullet "
                "world, or use a ramp with a rounded corner"
            )
        if self.wheel_radius == 0.0:
            return
        for at in self.profile.sharp_corners():
            if u_min <= at <= u_max:
                raise ConfigError(
                    f"the terrain has a corner with no rounding at x = {at:.3f} m, which a wheel "
                    f"of radius {self.wheel_radius} m cannot follow on the offset curve; round "
                    "it (a ramp blend > 0) or use wheel_radius = 0"
                )
        probes = self.profile.curvature_probes()
        u = np.concatenate(
            [np.linspace(u_min, u_max, samples), probes[(probes >= u_min) & (probes <= u_max)]]
        )
        kappa = self.profile.curvature(u)
        worst = float(np.max(kappa * self.wheel_radius))
        if worst >= 0.95:
            at = float(u[int(np.argmax(kappa))])
            raise ConfigError(
                f"the terrain is too sharply curved for wheel radius {self.wheel_radius} m near "
                f"x = {at:.3f} m (r·κ = {worst:.2f}); use a smaller radius or a smoother terrain"
            )

    def front_contact(self, u_rear: float) -> float:
        """Terrain coordinate of the front contact, the point one chord l ahead on the curve."""
        l, r = self.wheelbase, self.wheel_radius
        c1 = self.centre(u_rear)[0]

        def gap(u: float) -> float:
            c2 = self.centre(u)[0]
            return float(math.hypot(c2[0] - c1[0], c2[1] - c1[1]) - l)

        # The centre's x lies within r of the contact's u, so the root is inside this bracket.
        hi = u_rear + l + 2.0 * r + 1e-9
        return float(brentq(gap, u_rear + 1e-12, hi, xtol=1e-14, rtol=4 * np.finfo(float).eps))

    def progress(
        self, t: ArrayLike, v_rear: SpeedProfile, u0: float = 0.0
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Integrate the rear wheel along the terrain (a tight ODE solve of u̇ = v/|c'(u)|).

        Returns:
            ``(t, u_rear, v_rear)``: times [s], rear contact coordinates [m], speeds [m/s].
        """
        t = np.asarray(t, dtype=float)
        if t.ndim != 1 or t.size < 2 or np.any(np.diff(t) <= 0):
            raise ConfigError("t must be a 1-D array of at least 2 increasing times")
        speed: Callable[[float], float]
        if callable(v_rear):
            speed = v_rear
        else:
            constant = float(v_rear)
            speed = lambda _t: constant  # noqa: E731

        def rhs(tt: float, u: FloatArray) -> list[float]:
            _, dc = self.centre(u[0])
            return [speed(tt) / float(np.hypot(dc[0], dc[1]))]

        sol = solve_ivp(rhs, (t[0], t[-1]), [u0], t_eval=t, method="DOP853", rtol=1e-12, atol=1e-13)
        if not sol.success:  # pragma: no cover - DOP853 on a smooth scalar ODE
            raise ConfigError(f"rear-wheel integration failed: {sol.message}")
        u1 = sol.y[0]
        return t, u1, np.array([speed(float(tt)) for tt in t])

    def trajectory(
        self,
        t: ArrayLike,
        v_rear: SpeedProfile,
        u0: float = 0.0,
    ) -> PairTruth:
        """Drive the rear wheel along the terrain and return the exact trajectory.

        Args:
            t: Increasing sample times in [s], starting at the initial time.
            v_rear: Signed rear wheel-centre speed in [m/s]: a constant or a function of t.
            u0: Initial rear contact coordinate in [m].
        """
        # Checked before the integration, over all the rear wheel can reach (a corner the wheel
        # cannot follow made the ODE fail first, with a solver's message).
        times = np.asarray(t, dtype=float)
        if times.ndim == 1 and times.size >= 2:
            top = max(abs(v_rear(float(x))) for x in times) if callable(v_rear) else abs(v_rear)
            reach = float(top) * float(times[-1] - times[0]) + 2 * self.wheel_radius
            ahead = self.wheelbase + 2 * self.wheel_radius
            low, high = u0 - reach, u0 + reach + ahead
            self.check_radius(low, high, max(4001, math.ceil((high - low) / 1e-3) + 1))
        t, u1, v1 = self.progress(t, v_rear, u0)
        u2 = np.array([self.front_contact(float(u)) for u in u1])

        c1, dc1 = self.centre(u1)
        c2, dc2 = self.centre(u2)
        du1 = v1 / np.hypot(dc1[:, 0], dc1[:, 1])
        d = c2 - c1
        # Rigidity: d/dt |c2 − c1|² = 0  →  u̇2 = (d·c1') u̇1 / (d·c2').
        du2 = np.einsum("ij,ij->i", d, dc1) * du1 / np.einsum("ij,ij->i", d, dc2)
        v2 = du2 * np.hypot(dc2[:, 0], dc2[:, 1])
        dd = dc2 * du2[:, None] - dc1 * du1[:, None]
        l2 = np.einsum("ij,ij->i", d, d)
        pitch = np.arctan2(d[:, 1], d[:, 0])
        pitch_rate = (d[:, 0] * dd[:, 1] - d[:, 1] * dd[:, 0]) / l2
        return PairTruth(
            t=t,
            u_rear=u1,
            u_front=u2,
            rear_centre=c1,
            front_centre=c2,
            pitch=pitch,
            pitch_rate=pitch_rate,
            v_rear=v1,
            v_front=v2,
            gamma_rear=np.asarray(self.profile.angle(u1)),
            gamma_front=np.asarray(self.profile.angle(u2)),
        )


def measure(
    truth: PairTruth,
    noise: SensorNoise,
    rng: np.random.Generator,
    *,
    slip_rear: float = 0.0,
    slip_front: float = 0.0,
    include_truth: bool = True,
    spike_rate: float = 0.0,
    spike_size: float = 20.0,
) -> PairLog:
    """Corrupt a true trajectory into a sensor log.

    Args:
        truth: The exact trajectory.
        noise: White-noise standard deviations. Pitch rate is logged only when
            ``noise.pitch_rate_std`` is not None.
        rng: Source of all randomness.
        slip_rear: Rear slip ratio s in [0, 1): the encoder reports ``v / (1 − s)``.
        slip_front: Front slip ratio, likewise.
        include_truth: Whether to carry the true contact angles in the log (for scoring).
        spike_rate: Probability per sample and channel of a spike (an encoder glitch, a wheel
            spinning for a sample, an impact on the inclinometer), in [0, 1).
        spike_size: Spike magnitude in units of the channel's noise standard deviation, with a
            random sign (like ``faults.spike_size`` in the rover scenarios).

    With ``spike_rate`` 0 no extra random numbers are drawn, so the log is the same as without
    the argument.
    """
    for name, s in (("slip_rear", slip_rear), ("slip_front", slip_front)):
        if not 0.0 <= s < 1.0:
            raise ConfigError(f"{name} must be in [0, 1), got {s!r}")
    if not (is_real_number(spike_rate) and 0.0 <= spike_rate < 1.0):
        raise ConfigError(f"spike_rate must be in [0, 1), got {spike_rate!r}")
    if not (is_finite_number(spike_size) and spike_size >= 0.0):
        raise ConfigError(f"spike_size must be a finite number >= 0, got {spike_size!r}")
    n = truth.t.size
    pitch = truth.pitch + noise.pitch_std * rng.standard_normal(n)
    v_rear = truth.v_rear / (1.0 - slip_rear) + noise.speed_std * rng.standard_normal(n)
    v_front = truth.v_front / (1.0 - slip_front) + noise.speed_std * rng.standard_normal(n)
    pitch_rate = None
    if noise.pitch_rate_std is not None:
        pitch_rate = truth.pitch_rate + noise.pitch_rate_std * rng.standard_normal(n)
    if spike_rate > 0.0:
        channels = [(pitch, noise.pitch_std), (v_rear, noise.speed_std), (v_front, noise.speed_std)]
        if pitch_rate is not None and noise.pitch_rate_std is not None:
            channels.append((pitch_rate, noise.pitch_rate_std))
        for values, std in channels:
            hit = rng.random(n) < spike_rate
            sign = np.where(rng.random(n) < 0.5, -1.0, 1.0)
            values += np.where(hit, sign * spike_size * std, 0.0)
    return PairLog(
        t=truth.t.copy(),
        pitch=pitch,
        v_rear=v_rear,
        v_front=v_front,
        pitch_rate=pitch_rate,
        gamma_rear=truth.gamma_rear.copy() if include_truth else None,
        gamma_front=truth.gamma_front.copy() if include_truth else None,
    )


@dataclass(frozen=True)
class SideTruth:
    """Exact trajectory of one rocker-bogie side on a profile, one entry per sample.

    The rocker angle relative to the body is zero (both sides on the same profile: the
    differential holds the body at the rockers' mean), so the body pitch is the rocker pitch.

    Attributes:
        t: Time in [s].
        u: Contact coordinates of the rear, middle and front wheels, shape (n, 3), in [m].
        axles: Axle centres, shape (n, 3, 2), in [m].
        rocker_pivot: Rocker pivot, shape (n, 2), in [m].
        body_pitch: In [rad].
        body_pitch_rate: In [rad/s].
        bogie_angle: Relative to the rocker, in [rad].
        bogie_rate: In [rad/s].
        wheel_speeds: Signed wheel-centre speeds, shape (n, 3), in [m/s].
        contact_angles: Shape (n, 3), in [rad].
    """

    t: FloatArray
    u: FloatArray
    axles: FloatArray
    rocker_pivot: FloatArray
    body_pitch: FloatArray
    body_pitch_rate: FloatArray
    bogie_angle: FloatArray
    bogie_rate: FloatArray
    wheel_speeds: FloatArray
    contact_angles: FloatArray


@dataclass(frozen=True)
class PlanarSide:
    """One side of a rocker-bogie on a terrain profile, all wheels on the ground.

    Attributes:
        profile: The terrain.
        rover: The geometry (wheel radius, axle positions).
    """

    profile: Profile
    rover: RockerBogie

    @property
    def bogie(self) -> PlanarPair:
        """The middle-front wheel pair."""
        return PlanarPair(self.profile, self.rover.bogie_wheelbase, self.rover.wheel_radius)

    def bogie_state(self, u_mid: float) -> tuple[FloatArray, float, float]:
        """Bogie pivot position [m], bogie pitch [rad] and the front contact coordinate [m] for
        a middle contact coordinate ``u_mid`` [m]."""
        pair = self.bogie
        u_front = pair.front_contact(u_mid)
        c_m, c_f = pair.centre(u_mid)[0], pair.centre(u_front)[0]
        d = c_f - c_m
        bogie_pitch = math.atan2(d[1], d[0]) - self.rover.bogie_pair_offset
        pivot = c_m - _rotate(bogie_pitch) @ np.array(self.rover.middle_axle)
        return pivot, bogie_pitch, u_front

    def middle_contact(self, u_rear: float, hint: float | None = None) -> float:
        """Middle contact coordinate for a rear contact: the bogie pivot one rocker link away.

        Args:
            u_rear: Rear contact coordinate [m].
            hint: A nearby previous solution [m], to bracket the root quickly.
        """
        c_r = self.bogie.centre(u_rear)[0]
        length = self.rover.rear_link_length

        def gap(u: float) -> float:
            pivot = self.bogie_state(u)[0]
            return float(math.hypot(*(pivot - c_r)) - length)

        if hint is not None:
            width = 0.02 * length
            a, b = hint - width, hint + width
            if a > u_rear and gap(a) < 0.0 < gap(b):
                return float(brentq(gap, a, b, xtol=1e-14, rtol=4 * np.finfo(float).eps))
        lo = u_rear + 1e-9
        hi = u_rear + length + self.rover.bogie_wheelbase + 4.0 * self.rover.wheel_radius
        step = (hi - lo) / 64.0
        a = lo
        while gap(a) > 0.0 and a < hi:  # start below the link length
            a += step
        b = a + step
        while gap(b) < 0.0:
            b += step
            if b > hi + length:
                raise ConfigError("cannot place the rover on this terrain (no middle contact)")
        return float(brentq(gap, a, b, xtol=1e-14, rtol=4 * np.finfo(float).eps))

    def trajectory(self, t: ArrayLike, v_rear: SpeedProfile, u0: float = 0.0) -> SideTruth:
        """Drive the rear wheel along the terrain; exact poses, rates, speeds and angles."""
        rover = self.rover
        pair = self.bogie
        times, u_rear, v_rear_k = pair.progress(t, v_rear, u0)
        span = (
            float(u_rear.min()),
            float(u_rear.max()) + 2.0 * float(np.ptp(rover.side_geometry(SidePose()).axles[:, 0])),
        )
        pair.check_radius(*span)
        n = times.size
        u = np.empty((n, 3))
        axles = np.empty((n, 3, 2))
        pivot = np.empty((n, 2))
        body_pitch = np.empty(n)
        body_rate = np.empty(n)
        bogie_angle = np.empty(n)
        bogie_rate = np.empty(n)
        speeds = np.empty((n, 3))
        J = np.array([[0.0, -1.0], [1.0, 0.0]])
        p_mid = np.array(rover.middle_axle)
        u_m: float | None = None
        for k in range(n):
            u_r = float(u_rear[k])
            u_m = self.middle_contact(u_r, hint=u_m)
            bp, rho_b, u_f = self.bogie_state(u_m)
            c_r, dc_r = pair.centre(u_r)
            c_m, dc_m = pair.centre(u_m)
            c_f, dc_f = pair.centre(u_f)
            du_r = v_rear_k[k] / float(np.hypot(*dc_r))
            # Bogie pair: front follows the middle along the chord.
            d = c_f - c_m
            duf_dum = float(d @ dc_m) / float(d @ dc_f)
            dd = dc_f * duf_dum - dc_m
            drho_b = float(d[0] * dd[1] - d[1] * dd[0]) / float(d @ d)
            dB = dc_m - drho_b * (J @ (_rotate(rho_b) @ p_mid))  # dB/du_m
            e = bp - c_r
            du_m = float(e @ dc_r) * du_r / float(e @ dB)
            de = dB * du_m - dc_r * du_r
            rho_r = math.atan2(e[1], e[0]) - rover.rear_link_offset
            u[k] = (u_r, u_m, u_f)
            axles[k] = (c_r, c_m, c_f)
            pivot[k] = c_r - _rotate(rho_r) @ np.array(rover.rear_axle)
            body_pitch[k] = rho_r
            body_rate[k] = float(e[0] * de[1] - e[1] * de[0]) / float(e @ e)
            bogie_angle[k] = rho_b - rho_r
            bogie_rate[k] = drho_b * du_m - body_rate[k]
            speeds[k] = (
                v_rear_k[k],
                float(np.hypot(*dc_m)) * du_m,
                float(np.hypot(*dc_f)) * du_m * duf_dum,
            )
        return SideTruth(
            t=times,
            u=u,
            axles=axles,
            rocker_pivot=pivot,
            body_pitch=body_pitch,
            body_pitch_rate=body_rate,
            bogie_angle=bogie_angle,
            bogie_rate=bogie_rate,
            wheel_speeds=speeds,
            contact_angles=np.asarray(self.profile.angle(u)),
        )


def _rotate(angle: float) -> FloatArray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def side_measurements(truth: SideTruth, rover: RockerBogie) -> list[RoverMeasurement]:
    """Noise-free rover measurements of a symmetric drive (both sides on the same profile),
    with gyro and encoder rates, and the truth for the oracle. Wheel rates are what encoders
    read: the spin relative to the wheel's link."""
    out = []
    r = rover.wheel_radius
    for k in range(truth.t.size):
        # Encoders read the spin relative to the link: rolling spin plus the link's pitch rate.
        bogie_pitch_rate = truth.body_pitch_rate[k] + truth.bogie_rate[k]
        parent = np.array([truth.body_pitch_rate[k], bogie_pitch_rate, bogie_pitch_rate])
        rates = truth.wheel_speeds[k] / r + parent
        out.append(
            RoverMeasurement(
                t=float(truth.t[k]),
                body_pitch=float(truth.body_pitch[k]),
                body_pitch_rate=float(truth.body_pitch_rate[k]),
                rocker_angles=np.zeros(2),
                bogie_angles=np.full(2, truth.bogie_angle[k]),
                wheel_rates=np.concatenate([rates, rates]),
                rocker_rates=np.zeros(2),
                bogie_rates=np.full(2, truth.bogie_rate[k]),
                truth_contact_angles=np.concatenate([truth.contact_angles[k]] * 2),
            )
        )
    return out
