"""Six-wheel contact-angle estimation for a rocker-bogie (paper §5, DESIGN.md §3).

Per side, from the IMU pitch and pitch rate, the rocker and bogie encoders and the wheel rates:

* **Front and middle wheels** form a planar pair on the bogie: wheelbase ``l`` = the bogie's
  axle distance, pitch = body pitch + rocker angle + bogie angle + the axle line's offset, speeds
  r·ω. Any pair estimator (``ekf``, ``kinematic``, …) gives γ_middle and γ_front.
* **Rear wheel**: the rear axle and the bogie pivot are both on the rocker. The bogie pivot's
  velocity follows from the middle axle's (speed along its contact tangent γ_middle) and the
  bogie's rotation; the rear axle's velocity from the pivot's and the rocker's rotation. Its
  direction is the rear contact tangent:
  ``v_R = v_P + α̇_r × (p_R − p_P)``, ``γ_rear = atan2(v_R,z, v_R,x)``.
  The filtered variant runs a scalar Kalman filter on γ_rear (a random walk per metre travelled)
  that fuses this direction with the terrain memory: the rear wheel rolls over the ground the
  middle wheel crossed one axle spacing earlier.

Rates the sensors do not give (joint rates from angle-only encoders, the pitch rate without a
gyro) come from short causal line fits.
"""

from __future__ import annotations

import inspect
import math
from collections.abc import Callable, Mapping
from types import MappingProxyType

import numpy as np

from ..errors import ConfigError, UnknownNameError
from ..registry import check_built, check_parameters, takes_keyword
from ..rover import FRONT, MIDDLE, REAR, RockerBogie, SidePose
from .base import PairEstimator, is_real_number
from .estimator import Estimator
from .kinematic import LineFit
from .memory import MEMORY_HORIZON, TerrainMemory
from .rover_types import RoverEstimate, RoverMeasurement, RoverNoise
from .stops import StopDetector
from .types import (
    MAX_RATE,
    MAX_WHEEL_SPEED,
    EstimateStatus,
    PairMeasurement,
    SensorNoise,
    reading,
)

__all__ = [
    "ChainEstimator",
    "EKFChain",
    "EKFMapChain",
    "KinematicChain",
    "PaperEKFChain",
    "RateFit",
    "SideChain",
]

PairFactory = Callable[[float, SensorNoise], PairEstimator]
_RATE_WINDOW = 0.2  # [s] line-fit window for rates the sensors do not give
_SPIKE_SIGMAS = 5.0  # an angle this many spreads off the fitted line is a spike
_SPIKE_MIN_SAMPLES = 4  # fewer earlier samples in the window cannot tell a spike (so the test
# runs at 20 Hz and above, where a 0.2 s window holds at least 4 samples before the newest)
_SPIKE_RUN = 2  # longest run of samples left out of a fit as spikes
_STOP_SIGMAS = 3.0  # the rear and middle wheels' stop test, as the pair filters' default
_STOP_RELEASE_SIGMAS = 6.0  # ... and where a stopped wheel counts as moving again
_REAR_MAX_GAP = 5.0  # [s] a gap after which the rear filter starts again (the pair's, if any)


class RateFit:
    """A measured rate, or a line-fit derivative of the angle when the rate is missing.

    An angle sample more than ``_SPIKE_SIGMAS`` spreads off the line fitted to the window
    before it (see :meth:`LineFit.predict`) is a spike (an encoder glitch) and is left out of
    the fit: one 2° bogie-encoder spike would otherwise tilt every fitted rate for a whole
    window, by several degrees per second. A run of more than ``_SPIKE_RUN`` such samples is a
    real change of level (a wheel dropping off a step): the window restarts from them.
    """

    def __init__(self, angle_std: float) -> None:
        self._fit = LineFit(_RATE_WINDOW, angle_std)
        self._initial_std = angle_std / _RATE_WINDOW  # [rad/s], before any rate is known
        self._held: list[tuple[float, float]] = []  # the current run of spikes
        self._screened = False
        #: Angle samples left out of the fit as spikes since the last :meth:`clear`.
        self.spikes = 0
        self._last = 0.0
        self._last_std = self._initial_std
        #: Whether the last value was measured or fitted over a full window: a fit over the
        #: first few samples is far noisier than the chain's pair noise assumes, and a spike in
        #: them makes a rate of tens of degrees per second. The window is full once its samples
        #: stand for more than its length (``n · mean spacing``: at any steady rate, once the
        #: window has filled; at 50 Hz from the 11th sample) and stays full while they stand
        #: for at least half of it (timestamp jitter); a window too thin to fit is not full.
        self.full = False

    def clear(self) -> None:
        self._fit.clear()
        self._held.clear()
        self._screened = False  # whether the window's first samples were tested
        self.spikes = 0
        self._last = 0.0
        self._last_std = self._initial_std  # (a measured rate's std was kept before)
        self.full = False

    def _add(self, t: float, angle: float) -> None:
        """Add an angle sample to the fit unless it is a spike."""
        fit = self._fit
        fit.expire(t)  # judge against the window ending at t only
        line = fit.predict(t) if len(fit) >= _SPIKE_MIN_SAMPLES else None
        if line is not None and abs(angle - line[0]) > _SPIKE_SIGMAS * line[1]:
            self._held.append((t, angle))
            self.spikes += 1
            if len(self._held) <= _SPIKE_RUN:
                return
            fit.clear()  # a change of level: start again from the run
            self.spikes -= len(self._held)
            for sample in self._held:
                fit.add(*sample)
        else:
            fit.add(t, angle)
            n = len(fit)
            if n <= _SPIKE_MIN_SAMPLES:
                self._screened = False
            elif n == _SPIKE_MIN_SAMPLES + 1 and not self._screened:
                # The first samples of a window (at the start, after a dropout) could not be
                # tested as they came: test each against the others once, since a spike among
                # them would set the line that every later test uses.
                self._screened = True
                self.spikes += fit.remove_outlier(_SPIKE_SIGMAS)
        self._held.clear()

    def update(
        self, t: float, angle: float, rate: float, rate_std: float | None
    ) -> tuple[float, float]:
        """``(rate, std)`` in [rad/s]; holds the last value when nothing is usable."""
        if not math.isnan(angle):
            self._add(t, angle)
        if not math.isnan(rate) and rate_std is not None:
            self._last, self._last_std = rate, rate_std
            self.full = True
            return rate, rate_std
        fit = self._fit.fit()
        if fit is None:
            self.full = False  # e.g. just after a dropout: the held rate is stale
        else:
            self._last, self._last_std = fit[1], fit[3]
            n = len(self._fit)
            covered = self._fit.span() * n / (n - 1)
            if self.full:
                self.full = covered >= 0.5 * _RATE_WINDOW
            else:
                self.full = covered > _RATE_WINDOW * (1.0 + 1e-6)
        return self._last, self._last_std


class SideChain:
    """Contact angles of the three wheels of one side.

    Args:
        rover: The geometry.
        noise: Sensor noise.
        pair: Builds the bogie pair's estimator from (wheelbase [m], pair noise).
        rear_filter: Whether to filter the rear wheel's angle (else: raw kinematic direction).
        angle_psd: Rear filter: growth of the angle variance per metre travelled [rad²/m].
        memory_cell: Rear filter: terrain-memory cell length [m].
        memory_inflation: Rear filter: factor on remembered variances.
        initial_rear_std: Rear filter: prior standard deviation of the rear angle about the
            flat-ground guess, in [rad].
        rear_gate: Rear filter: leave out a velocity direction more than this many standard
            deviations of the innovation from the estimate (dimensionless); infinite (the
            default here; the chains default to 3, see :class:`ChainEstimator`) not to test
            them.
        rear_gate_hold: Rear filter: once directions have been left out for this long in [s]
            on end (since the first of them, stops and dropouts in between included), the
            next one is taken whatever it says, and the hold starts again: the ground may
            really have changed, and directions that agree on it are followed at one per hold
            (the terrain memory carries such a change faster).
    """

    def __init__(
        self,
        rover: RockerBogie,
        noise: RoverNoise,
        pair: PairFactory,
        rear_filter: bool = True,
        angle_psd: float = 0.05,
        memory_cell: float = 0.005,
        memory_inflation: float = 20.0,
        initial_rear_std: float = math.radians(20.0),
        rear_gate: float = math.inf,
        rear_gate_hold: float = 0.5,
    ) -> None:
        if not (is_real_number(rear_gate) and rear_gate > 0):
            raise ConfigError(f"rear_gate must be a number > 0 (inf: off), got {rear_gate!r}")
        if not (is_real_number(rear_gate_hold) and rear_gate_hold >= 0):
            raise ConfigError(f"rear_gate_hold must be a number >= 0 [s], got {rear_gate_hold!r}")
        self.rear_gate = float(rear_gate)
        self.rear_gate_hold = float(rear_gate_hold)
        if not (is_real_number(initial_rear_std) and 0 < initial_rear_std <= 0.5 * math.pi):
            raise ConfigError(
                f"the initial angle spread must be in (0, π/2] rad, got {initial_rear_std!r}"
            )
        self.initial_rear_std = float(initial_rear_std)
        self.rover = rover
        self.noise = noise
        joint = noise.joint_std
        #: The std [rad/s] of a measured joint rate.
        self._joint_rate_std = (
            joint / _RATE_WINDOW if noise.joint_rate_std is None else noise.joint_rate_std
        )
        rate_std = (
            None
            if noise.pitch_rate_std is None
            else math.hypot(noise.pitch_rate_std, 2.0 * self._joint_rate_std)
        )
        self.pair_noise = SensorNoise(
            pitch_std=math.sqrt(noise.pitch_std**2 + 2.0 * joint**2),
            speed_std=math.hypot(rover.wheel_radius * noise.wheel_rate_std, noise.slip_speed_std),
            pitch_rate_std=rate_std,
        )
        self.pair = pair(rover.bogie_wheelbase, self.pair_noise)
        #: The gap [s] after which the rear filter starts again: the pair filter's, if it has one.
        self._rear_max_gap = float(getattr(self.pair, "MAX_GAP", _REAR_MAX_GAP))
        self.rear_filter = rear_filter
        self.angle_psd = angle_psd
        self.memory_inflation = memory_inflation
        axles = rover.side_geometry(SidePose()).axles  # rear, middle, front (x, z) [m]
        self.memory = TerrainMemory(
            memory_cell, MEMORY_HORIZON * float(math.dist(axles[REAR], axles[FRONT]))
        )
        # Whether the rear and middle wheels stand still, on their mean speeds over 0.5 s: the
        # rear filter reads neither the memory nor the velocity's direction while they do.
        self._stops = StopDetector(
            self.pair_noise.speed_std, _STOP_SIGMAS, release_sigmas=_STOP_RELEASE_SIGMAS
        )
        # Rear axle relative to the bogie pivot (rocker frame); middle axle relative to the
        # bogie pivot (bogie frame).
        self._rear_link = (
            rover.rear_axle[0] - rover.bogie_pivot[0],
            rover.rear_axle[1] - rover.bogie_pivot[1],
        )
        self._mid_link = rover.middle_axle
        self._body_rate = RateFit(noise.pitch_std)
        self._rocker_rate = RateFit(joint)
        self._bogie_rate = RateFit(joint)
        self.reset()

    def reset(self) -> None:
        """Forget everything."""
        self.pair.reset()
        self.memory.clear()
        self._stops.clear()
        for r in (self._body_rate, self._rocker_rate, self._bogie_rate):
            r.clear()
        self._gamma_rear = math.nan
        self._var_rear = self.initial_rear_std**2
        self._t = math.nan
        self._x_mid = 0.0
        # When the middle wheel's distance and the rear angle's variance growth were last
        # integrated: a step without the speed they need leaves a gap the next one covers.
        self._t_odometry = math.nan
        self._t_growth = math.nan
        #: When the directions left out on end began [s] (inf while directions are taken).
        self._gated_since = math.inf
        #: Velocity directions the rear gate left out since the reset (diagnostics).
        self.gated = 0
        self._t_usable = math.nan  # time of the last row with the pose and both speeds
        #: Rear-filter restarts after a gap (diagnostics).
        self.rear_restarts = 0

    def rear_direction(
        self,
        rocker_pitch: float,
        bogie_pitch: float,
        rocker_pitch_rate: float,
        bogie_pitch_rate: float,
        v_mid: float,
        gamma_mid: float,
        v_rear: float,
        stds: tuple[float, float, float, float, float] | None = None,
    ) -> tuple[float, float, float]:
        """Rear contact angle from the direction of the rear axle's velocity.

        ``v_R = v_M + α̇_r (p_R − p_P)⊥ − α̇_b (p_M − p_P)⊥`` with ``v_M`` along γ_middle and
        ``p_P`` the bogie pivot.

        Args:
            rocker_pitch: In [rad].
            bogie_pitch: In [rad].
            rocker_pitch_rate: In [rad/s].
            bogie_pitch_rate: In [rad/s].
            v_mid: Middle wheel-centre speed in [m/s].
            gamma_mid: Middle contact angle in [rad].
            v_rear: Rear wheel-centre speed in [m/s] (only its sign is used: reversing).
            stds: Standard deviations of (γ_mid [rad], v_mid [m/s], body, rocker and bogie
                rates [rad/s]) for the linearised variance; None to skip it.

        Returns:
            ``(gamma_rear [rad], variance [rad²], x_rear − x_mid [m])``.
        """
        cr, sr = math.cos(rocker_pitch), math.sin(rocker_pitch)
        cb, sb = math.cos(bogie_pitch), math.sin(bogie_pitch)
        ax, az = self._rear_link
        bx, bz = self._mid_link
        A = (cr * ax - sr * az, sr * ax + cr * az)  # p_R − p_P, world
        B = (cb * bx - sb * bz, sb * bx + cb * bz)  # p_M − p_P, world
        pa = (-A[1], A[0])
        pb = (-B[1], B[0])
        cg, sg = math.cos(gamma_mid), math.sin(gamma_mid)
        vx = v_mid * cg + rocker_pitch_rate * pa[0] - bogie_pitch_rate * pb[0]
        vz = v_mid * sg + rocker_pitch_rate * pa[1] - bogie_pitch_rate * pb[1]
        sign = 1.0 if v_rear >= 0.0 else -1.0
        gamma = math.atan2(sign * vz, sign * vx)
        var = math.nan
        norm2 = vx * vx + vz * vz
        if stds is not None and norm2 == 0.0:
            var = math.inf  # no direction at all (both speeds zero): a reading worth nothing
        elif stds is not None:
            grads = (
                (-v_mid * sg, v_mid * cg),  # γ_mid
                (cg, sg),  # v_mid
                (pa[0] - pb[0], pa[1] - pb[1]),  # body rate: turns rocker and bogie
                (pa[0] - pb[0], pa[1] - pb[1]),  # rocker rate: turns rocker and bogie
                (-pb[0], -pb[1]),  # bogie rate
            )
            var = 0.0
            for (dx, dz), sd in zip(grads, stds, strict=True):
                var += ((vx * dz - vz * dx) / norm2 * sd) ** 2
        return gamma, var, A[0] - B[0]

    def step(
        self,
        t: float,
        body_pitch: float,
        body_pitch_rate: float,
        rocker_angle: float,
        bogie_angle: float,
        rocker_rate: float,
        bogie_rate: float,
        wheel_rates: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, tuple[EstimateStatus, EstimateStatus, EstimateStatus]]:
        """One step; returns (angles (3,), std (3,), statuses) in the wheel order.

        A reading that cannot be one is missing, as in a dropout: an angle past ±π, a rate
        past :data:`~.types.MAX_RATE`, a wheel past :data:`~.types.MAX_WHEEL_SPEED`. (A 1e6
        rad pitch threw ``ekf-paper``'s rear wheels off for good, an infinite one raised.)
        """
        body_pitch, rocker_angle, bogie_angle = (
            reading(body_pitch, math.pi),
            reading(rocker_angle, math.pi),
            reading(bogie_angle, math.pi),
        )
        body_pitch_rate, rocker_rate, bogie_rate = (
            reading(body_pitch_rate, MAX_RATE),
            reading(rocker_rate, MAX_RATE),
            reading(bogie_rate, MAX_RATE),
        )
        r = self.rover.wheel_radius
        noise = self.noise
        body_w, body_w_std = self._body_rate.update(
            t, body_pitch, body_pitch_rate, noise.pitch_rate_std
        )
        rock_w, rock_w_std = self._rocker_rate.update(
            t, rocker_angle, rocker_rate, self._joint_rate_std
        )
        bog_w, bog_w_std = self._bogie_rate.update(t, bogie_angle, bogie_rate, self._joint_rate_std)
        pair_pitch = body_pitch + rocker_angle + bogie_angle + self.rover.bogie_pair_offset
        # The pair's pitch rate waits for joint-rate fits over a full window (see RateFit.full),
        # the rear direction for the body rate's too (a fit when there is no gyro).
        rates_full = self._rocker_rate.full and self._bogie_rate.full
        pair_rate = (
            body_pitch_rate + rock_w + bog_w
            if rates_full and not math.isnan(body_pitch_rate)
            else math.nan
        )
        # Encoders measure the wheel's spin relative to its link; the rolling speed needs the
        # spin relative to the ground, which adds the link's own rotation (a nose-up pitch is a
        # rotation about −y, a forward wheel spin about +y).
        rocker_pitch_rate = body_w + rock_w
        bogie_pitch_rate = rocker_pitch_rate + bog_w
        parent = np.array([rocker_pitch_rate, bogie_pitch_rate, bogie_pitch_rate])
        # A wheel past MAX_WHEEL_SPEED is a corrupt reading: missing, as in a dropout. Left
        # in, a 1e308 rad/s cell threw the middle wheel's odometry, and so the rear wheel's
        # terrain memory, off for the rest of the run.
        v = [
            reading(float(u), MAX_WHEEL_SPEED)
            for u in r * (np.asarray(wheel_rates, dtype=float) - parent)
        ]
        pair_est = self.pair.step(PairMeasurement(t, pair_pitch, v[MIDDLE], v[FRONT], pair_rate))

        dt = 0.0 if math.isnan(self._t) else t - self._t
        self._t = t
        self._stops.add(t, v[REAR], v[MIDDLE])
        usable = not (
            math.isnan(body_pitch)
            or math.isnan(rocker_angle)
            or math.isnan(bogie_angle)
            or math.isnan(v[MIDDLE])
            or math.isnan(v[REAR])
        )
        rear_status = EstimateStatus.OK if usable else EstimateStatus.DROPOUT
        if usable and t - self._t_usable > self._rear_max_gap and math.isfinite(self._gamma_rear):
            # After a gap longer than the pair filter's (rows missing, or none usable), the
            # rear angle is as unknown as at a start: start its filter again from the next
            # direction. Carried on instead, its spread had frozen at 0.9° over a 7 s gap,
            # and the 3σ gate left the right directions out for 0.5 s (29° off).
            self._gamma_rear = math.nan
            self._var_rear = self.initial_rear_std**2
            self._gated_since = math.inf
            self._t_growth = math.nan
            self.rear_restarts += 1
            if rear_status == EstimateStatus.OK:
                rear_status = EstimateStatus.RESTARTED
        if usable:
            self._t_usable = t
        stopped = abs(v[REAR]) < 3.0 * self.pair_noise.speed_std and abs(v[MIDDLE]) < (
            3.0 * self.pair_noise.speed_std
        )
        if usable and stopped:
            rear_status = EstimateStatus.STATIONARY
        elif rear_status == EstimateStatus.OK and pair_est.status not in (
            EstimateStatus.OK,
            EstimateStatus.STATIONARY,  # this wheel's own test, above, says it moves
        ):
            rear_status = pair_est.status  # the rear angle is built on the middle wheel's
        measured = math.nan
        measured_var = math.inf
        x_offset = math.nan
        if usable:
            rocker_pitch = body_pitch + rocker_angle
            bogie_pitch = rocker_pitch + bogie_angle
            stds = (
                pair_est.gamma_rear_std,
                self.pair_noise.speed_std,
                body_w_std,
                rock_w_std,
                bog_w_std,
            )
            gamma, var, x_offset = self.rear_direction(
                rocker_pitch,
                bogie_pitch,
                rocker_pitch_rate,
                bogie_pitch_rate,
                v[MIDDLE],
                pair_est.gamma_rear,
                v[REAR],
                stds,
            )
            if not (stopped or self._stops.both_stopped) and rates_full and self._body_rate.full:
                measured, measured_var = gamma, var
        if not self.rear_filter:
            if math.isfinite(measured):
                self._gamma_rear, self._var_rear = measured, measured_var
        else:
            self._filter_rear(
                t,
                dt,
                v,
                x_offset,
                pair_est.gamma_rear,
                pair_est.gamma_rear_std,
                measured,
                measured_var,
            )
        if math.isnan(self._gamma_rear):
            self._gamma_rear = 0.0 if math.isnan(body_pitch) else body_pitch
        angles = np.array([self._gamma_rear, pair_est.gamma_rear, pair_est.gamma_front])
        std = np.array(
            [
                math.sqrt(min(self._var_rear, (0.5 * math.pi) ** 2)),
                pair_est.gamma_rear_std,
                pair_est.gamma_front_std,
            ]
        )
        return angles, std, (rear_status, pair_est.status, pair_est.status)

    def _filter_rear(
        self,
        t: float,
        dt: float,
        v: list[float],
        x_offset: float,
        gamma_mid: float,
        gamma_mid_std: float,
        measured: float,
        measured_var: float,
    ) -> None:
        """Scalar Kalman filter on γ_rear: direction measurement plus terrain memory.

        ``t`` is the step's time [s] and ``dt`` the time since the previous step; ``x_offset``
        is the rear axle's horizontal position relative to the middle axle [m] (NaN when the
        pose is unknown this step).
        """
        if math.isnan(self._gamma_rear):
            if not math.isfinite(measured):
                return
            self._gamma_rear, self._var_rear = measured, measured_var
            return
        if not math.isnan(v[REAR]):
            since = dt if math.isnan(self._t_growth) else t - self._t_growth
            self._var_rear += self.angle_psd * abs(v[REAR]) * since
            self._t_growth = t
        # Standing still, the memory holds nothing new for the rear wheel: read each step
        # regardless, the same remembered cell would count as fresh evidence step after step
        # and pull the estimate to it (a Sojourner stalled 20 s at a step: the rear estimate
        # went from 9° to 18° on flat ground). The odometry runs on: standing, its integral
        # of the speeds' noise wanders by only σ_v √(T dt) (under a millimetre in 20 s), and a
        # crawl too slow for the stop test to release must still be counted.
        still = self._stops.both_stopped
        # Odometry of the middle wheel, over every step since the last one with its speed (a
        # dropout of the pose alone loses no distance); the rear axle's horizontal position
        # follows from the pose.
        if not math.isnan(v[MIDDLE]):
            since = dt if math.isnan(self._t_odometry) else t - self._t_odometry
            self._x_mid += v[MIDDLE] * math.cos(gamma_mid) * since
            self._t_odometry = t
            if math.isfinite(x_offset):
                self.memory.write(1, self._x_mid, gamma_mid, gamma_mid_std**2, 0.0, 0.0)
                seen = None if still else self.memory.read(0, self._x_mid + x_offset)
                if seen is not None:
                    self._kalman(seen[0], self.memory_inflation * seen[1])
        if math.isfinite(measured):
            # The hold is counted in time since the first direction left out, stops and
            # dropouts included. Counting only the steps whose direction was left out (so
            # that one outlier before a long stop does not let the first direction after it
            # in) cost `rough` with faults a climb both with and without the stall observer
            # (10 seeds: 10/10 → 9/10 and 9/10 → 8/10; session 24), and was not kept.
            innovation = measured - self._gamma_rear
            if (
                innovation**2 <= self.rear_gate**2 * (self._var_rear + measured_var)
                or t - self._gated_since >= self.rear_gate_hold
            ):
                self._kalman(measured, measured_var)
                self._gated_since = math.inf
            else:
                self.gated += 1
                self._gated_since = min(self._gated_since, t)

    def _kalman(self, z: float, var: float) -> None:
        gain = self._var_rear / (self._var_rear + var)
        self._gamma_rear += gain * (z - self._gamma_rear)
        self._var_rear *= 1.0 - gain


def pair_estimator(name: str) -> Callable[..., PairEstimator]:
    """The pair estimator ``name`` for a chain's bogie pair (``pair=…``).

    Raises:
        UnknownNameError: for an unknown name, with close matches.
        ConfigError: for a rover (six-wheel) estimator's name, saying so.
    """
    from . import ESTIMATORS, PAIR_ESTIMATORS

    try:
        return PAIR_ESTIMATORS.get(name)
    except UnknownNameError:
        if name not in ESTIMATORS:
            raise
        raise ConfigError(
            f"pair {name!r} is a rover (six-wheel) estimator; a chain's pair is a pair "
            f"(two-wheel) estimator: {', '.join(PAIR_ESTIMATORS.names())}, or a "
            "module:Class of a traction.estimation.PairEstimator"
        ) from None


class ChainEstimator(Estimator):
    """Six wheels from two :class:`SideChain` s, one per side.

    Class attributes of the named subclasses choose the bogie-pair estimator and whether the rear
    wheel is filtered; ``pair_params`` are passed to the pair estimator.

    Args:
        rover: The geometry.
        noise: Sensor noise.
        pair: Pair-estimator name (default: the class's).
        rear_filter: Whether to filter the rear wheel (default: the class's).
        pair_params: Tuning passed to the pair estimator.
        initial_angle_std: Prior standard deviation of the contact angles about the flat-ground
            guess at the start, in [rad] (default: the class's), for the rear filter and for
            a pair estimator that takes ``initial_angle_std``.
        rear_gate: The rear filter's innovation gate in standard deviations (see
            :class:`SideChain`; default: the class's; ``inf`` for none).
        rear_gate_hold: How long [s] of directions the gate leaves out on end before it lets
            one in (and shuts again).
        rng: For a random pair estimator (one taking ``rng``): each side's bogie pair gets a
            stream of its own spawned from it (trials and the commands pass one from their
            seed); ignored by the others.
    """

    pair_name = "ekf"
    filter_rear = True
    #: Tuning passed to the pair estimator unless ``pair_params`` overrides it.
    default_pair_params: Mapping[str, object] = MappingProxyType({})
    #: The initial contact-angle spread [rad] unless ``initial_angle_std`` overrides it.
    default_initial_angle_std: float = math.radians(20.0)
    #: The rear filter's innovation gate unless ``rear_gate`` overrides it: 3 standard
    #: deviations. The rear velocity's direction assumes that the wheels roll on the
    #: ground; a rover rocking at a face breaks that, and its directions swing by tens of
    #: degrees (the Sojourner's step, seed 3: forwards +20° to +43°, backwards −12° to −30°,
    #: on flat ground, each at a stated spread of 3–10°), which took the rear estimate to
    #: −17°. Over 20 seeds of each preset (session 24, against the stall's integral release
    #: alone) the gate cut the mean slip on ``rough`` from 0.0107 to 0.0098 with ``ekf``
    #: and from 0.0064 to 0.0056 with ``ekf-map``, but raised it on ``step`` from 0.0210 to
    #: 0.0213 with ``ekf`` (within its spread) and from 0.0191 to 0.0204 with ``ekf-map``
    #: (beyond it: the rear wheel's climb of the face is a real change the gate holds back);
    #: the other presets did not move in four digits. On noisy smooth ground it leaves out
    #: 0–1 of 400 directions.
    default_rear_gate: float = 3.0

    def __init__(
        self,
        rover: RockerBogie,
        noise: RoverNoise,
        *,
        pair: str | None = None,
        rear_filter: bool | None = None,
        pair_params: dict[str, object] | None = None,
        initial_angle_std: float | None = None,
        rear_gate: float | None = None,
        rear_gate_hold: float = 0.5,
        rng: np.random.Generator | None = None,
    ) -> None:
        name = pair or self.pair_name
        factory = pair_estimator(name)
        check_parameters(f"pair estimator {name!r} (pair_params)", factory, pair_params or {}, 2)
        # The class's tuning is for its own pair estimator only.
        defaults = self.default_pair_params if name == self.pair_name else {}
        params = {**defaults, **(pair_params or {})}
        spread = self.default_initial_angle_std if initial_angle_std is None else initial_angle_std
        try:
            accepted = set(inspect.signature(factory).parameters)
        except (TypeError, ValueError):
            accepted = set()
        if "initial_angle_std" in accepted:
            params.setdefault("initial_angle_std", spread)
        if "speed_scale_std" in accepted:  # whichever pair estimator: not learned (EKFChain)
            params.setdefault("speed_scale_std", None)

        # A random pair estimator (one taking rng): each side's its own stream of the chain's.
        streams = (
            list(rng.spawn(2))
            if rng is not None and "rng" not in params and takes_keyword(factory, "rng")
            else None
        )

        def build(wheelbase: float, pair_noise: SensorNoise) -> PairEstimator:
            extra = {} if streams is None else {"rng": streams.pop(0)}
            built = factory(wheelbase, pair_noise, **params, **extra)
            check_built(built, f"pair estimator {name!r}", "super().__init__(wheelbase, noise)")
            return built

        use_filter = self.filter_rear if rear_filter is None else rear_filter
        self.sides = tuple(
            SideChain(
                rover,
                noise,
                build,
                use_filter,
                initial_rear_std=spread,
                rear_gate=self.default_rear_gate if rear_gate is None else rear_gate,
                rear_gate_hold=rear_gate_hold,
            )
            for _ in range(2)
        )
        super().__init__(rover, noise)

    def reset(self) -> None:
        for side in self.sides:
            side.reset()

    def step(self, measurement: RoverMeasurement) -> RoverEstimate:
        m = measurement
        angles = np.empty(6)
        std = np.empty(6)
        status: list[EstimateStatus] = []
        for i, side in enumerate(self.sides):
            a, s, st = side.step(
                m.t,
                m.body_pitch,
                m.body_pitch_rate,
                float(m.rocker_angles[i]),
                float(m.bogie_angles[i]),
                float(m.rocker_rates[i]),
                float(m.bogie_rates[i]),
                m.wheel_rates[3 * i : 3 * i + 3],
            )
            angles[3 * i : 3 * i + 3] = a
            std[3 * i : 3 * i + 3] = s
            status.extend(st)
        return RoverEstimate(angles, std, tuple(status))


class EKFChain(ChainEstimator):
    """The project's estimator on both sides: ``ekf`` on the bogie pairs, filtered rear wheels.

    The bogie pair's curvature noise defaults to 0.15 (in wheelbase units, see
    :class:`~traction.estimation.ekf.ContactEKF`), tuned at rover scale with a gyro on training
    terrains that are not scenario presets (``scripts/tune_rover_ekf.py``): 0.05–0.5 were
    within 5 % of each other there, the pair filter's 1.5 (tuned on the 1 m paper benchmark
    without a gyro) was 10–30 % worse. The pair filter's sign hypotheses are off: with the
    rover's gyro they changed the RMS by −1 % to +0.3 % in the same script, for 10–40 % more
    time, and the closed-loop results in docs/results/ were made without them.

    The filters start from the flat-ground guess with a spread of 10° rather than the pair
    filter's 20°. It was chosen in closed loop on training terrains
    (``scripts/tune_rover_start.py``, docs/results/rover-start-tuning.md), where a 20° prior
    had let start-up noise throw the angles 20–45° off on some seeds. Most of that came from
    the start-up joint-rate fits, which the pair filter no longer gets as its pitch rate (see
    :meth:`SideChain.step`; the wheel-speed correction for the links' rotation still uses
    them). Since that fix, 20°, 10° and 5° give the same mean slip there.

    The chord rule's error is counted as correlated over a tenth of the bogie wheelbase of
    travel (``chord_length`` 0.1, see :class:`~traction.estimation.ekf.ContactEKF`), chosen in
    the same script: RMS 3.55°, 2.51° and 0.93° on its rough, bumps and ramp terrains against
    4.24°, 2.56° and 0.95° with the white rule (0.03: 3.81°, 2.42°, 0.92°; 0.3: 3.70°, 3.04°,
    1.00°; 1.0 worse than 0.1 on all three). One run per terrain: 0.03 was slightly better on
    bumps and ramp, so the choice rests mostly on the rough track. With the white rule every
    step repeated the rule's error at the ground in between as if it were new information.

    The pair filter's check of the chord rule against its terrain memory (``chord_gate``) is
    off, as in the pair filter: in closed loop, 6 seeds per preset, a gate of 2 left ``step``
    as it was and lowered the slip on ``rough`` but raised it on ``incline-20`` and
    ``undulating`` (docs/results/chord-check.md).

    The pair filter does not learn the front speed's scale (``speed_scale_std`` None, where
    the pair estimator learns it by default; so for any ``pair`` of every chain, unless
    ``pair_params`` asks for it). The closed-loop results were made without it, and at rover
    scale the gyro and the joint encoders carry the angles more than the speed ratio does
    (rover wheel rates 5 % off moved the six-wheel mean on a simulated ``undulating`` trial
    from 1.26° to 1.29° only, docs/results/estimation-model-fit.md).
    The bogie filter's terrain memory is paid for by distance, with a bucket
    (``memory_length`` 0.0071 wheelbases per reading, ``memory_burst`` 1 wheelbase, see
    :class:`~traction.estimation.ekf.ContactEKF`; the pair filter's own default is 0.004):
    counted per second, as before session 28, the memory weighs more per wheelbase the
    slower the rover, and at the Sojourner's 0.04 wheelbases a second the loop it closes
    (the front wheel writes, the middle wheel reads it a wheelbase later, the pair hands it
    back) ran away. 0.0071 is what the per-second count gives the fsrl-microrover's bogie at
    0.05 m/s, and the bucket (a wheelbase's worth of readings, 141, about 2.8 s of
    full-weight readings at 50 Hz) lets brief slow moments read as per second: on the
    fsrl-microrover's presets the
    closed-loop results are unchanged (on ``rough`` per distance alone cost 55 % of slip),
    while the Sojourner climbs its incline on every seed (docs/results/closed-loop-stall.md,
    docs/results/estimation-memory-speed.md).

    The bogie filter takes each remembered angle less the offset it learns over a wheelbase
    of travel (``memory_offset_length`` 1.0, see :class:`~traction.estimation.ekf.ContactEKF`;
    off in the pair filter), so the memory hands the middle wheel the ground's shape and
    not the level of the front wheel's errors, which the loop passed on. Mean slip, before
    and after (docs/results/closed-loop-stall.md, session 29): the Sojourner's incline
    0.0399 → 0.0346 (24 seeds; paired, −0.0053 ± 0.0050, lower on 18 of 24), its rough
    ground and step level (0.0118 → 0.0114, 0.0904 → 0.0889, 12 seeds); the
    fsrl-microrover's ``rough`` 0.0098 → 0.0101 (40 seeds; paired, +0.0003 ± 0.0006),
    ``step`` 0.0213 → 0.0201, the other three presets level (20 seeds); ``rough-faults``
    0.0210 → 0.0139 (10 seeds: seed 9, which had slipped much, 0.0898 → 0.0113; the other
    nine 0.0134 → 0.0141). Shorter lengths helped the Sojourner more and cost ``rough``
    (a first version, 20 seeds of ``rough`` and 12 of the incline: 0.25 gave 0.0111 and
    0.0305, 0.1 gave 0.0122 and 0.0285).
    """

    name = "ekf"
    pair_name = "ekf"
    filter_rear = True
    default_pair_params: Mapping[str, object] = MappingProxyType(
        {
            "curvature_psd": 0.15,
            "sign_hypotheses": False,
            "chord_length": 0.1,
            "memory_length": 0.0071,
            "memory_burst": 1.0,
            "memory_offset_length": 1.0,
        }
    )
    default_initial_angle_std = math.radians(10.0)


class EKFMapChain(ChainEstimator):
    """The terrain-map filter (``ekf-map``) on the bogie pairs, filtered rear wheels.

    In closed loop (docs/results/closed-loop.md, "terrain-map estimator") its pooled angle
    errors are lower than ``ekf``'s on ``undulating`` and ``rough``, about equal on
    ``incline-20`` and higher on ``step`` and ``low-friction-patch``; its slip is lower on
    ``rough`` but higher on three of the four other presets, so ``ekf`` stays the default.

    The bogie pair's curvature noise defaults to 20 (wheelbase units, see
    :class:`~traction.estimation.ekf_map.TerrainMapEKF`), chosen at rover scale with a gyro on
    the training terrains of ``scripts/tune_rover_ekf.py`` (not scenario presets): mean angle
    RMS 1.89° over the three, against 2.02° at 10, 2.16° at 5, 2.6° at 0.5 and 2.58° for
    ``ekf``'s chain. A pitch-rate model error of 0.05 rad/s keeps the map from following the
    unexplained bogie pitching of a standing start (without it one closed-loop trial's map
    went to −75° in 0.1 s); it costs accuracy on the training terrains (mean 2.11°). As in
    :class:`EKFChain`, the pair filter does not learn the front speed's scale.
    """

    name = "ekf-map"
    pair_name = "ekf-map"
    filter_rear = True
    default_pair_params: Mapping[str, object] = MappingProxyType(
        {"curvature_psd": 20.0, "pitch_rate_model_std": 0.05}
    )


class PaperEKFChain(ChainEstimator):
    """The paper's EKF on the bogie pairs, filtered rear wheels."""

    name = "ekf-paper"
    pair_name = "ekf-paper"
    filter_rear = True


class KinematicChain(ChainEstimator):
    """The closed form on the bogie pairs and the raw rear-axle direction (no filtering)."""

    name = "kinematic"
    pair_name = "kinematic"
    filter_rear = False
