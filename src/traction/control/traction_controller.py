"""Traction control: a body speed loop whose net force the traction QP distributes over the
wheels, from the estimated contact angles and the measured pose."""

from __future__ import annotations

import math
import time

import numpy as np

from ..checks import is_finite_number
from ..errors import ConfigError
from ..estimation.chain import RateFit
from ..estimation.rover_types import RoverEstimate, RoverMeasurement
from ..rover import RockerBogie, SidePose
from .base import Command, Controller, check_period, check_target_speed
from .stall import StallObserver
from .statics import equilibrium
from .traction_qp import TractionOptimizer

__all__ = ["TractionQPController"]


class TractionQPController(Controller):
    """Slip-minimising torque distribution (Iagnemma & Dubowsky's traction control).

    Each step:

    1. **Speed loop.** The body speed v̂ is the median of the six r·ω (robust to one slipping
       wheel). A PI loop turns the speed error into an acceleration demand, and the net
       horizontal force ``F = m a`` is shared equally by the two sides. While the stall
       observer (below) holds a side stalled, an integral that brakes is set to zero.
    2. **Distribution.** Per side, :class:`~traction.control.traction_qp.TractionOptimizer`
       finds the wheel tractions that hold the quasi-static equilibrium with that net force at
       the smallest largest traction/normal ratio, using the estimated contact angles and the
       measured body pitch and joint angles. Torques are r·T.
    3. **Wheel feedback.** Each wheel adds ``k_w (v*/r − ω_i)``, a proportional pull towards the
       common rolling rate (no integrator: the QP's feedforward carries the load). Without it a
       wheel whose traction the model over-estimates spins up freely; with it, modelling errors
       are corrected while the distribution of the load stays the QP's.
    4. **Fallback.** When the QP reports ``found=False`` its best effort is used if finite,
       else the side's traction demand split equally; either way ``Command.fallback`` is set.
       The controller never raises for numerical reasons.

    Args:
        rover: Geometry, masses and motor limit.
        dt: Control period in [s].
        speed_kp: Speed-loop proportional gain in [1/s] (acceleration per speed error).
        speed_ki: Speed-loop integral gain in [1/s²].
        wheel_gain: k_w in [N·m/(rad/s)]; default ``0.25 I / dt`` (``I`` the wheel's spin
            inertia), the wheel-PI baseline's proportional gain.
        max_accel: Clamp on the demanded acceleration in [m/s²].
        rolling_rates: Take each wheel's spin relative to the ground (its encoder rate less
            its link's pitch rate: the gyro, or a fitted pitch rate, plus fitted rocker and
            bogie rates) for the speed loop and the wheel feedback, instead of the encoder
            rate, which is relative to the wheel's rocker or bogie. Off by default: over 8
            seeds it raised the mean slip by 1–2 % with ekf and 6–11 % with the true angles
            (incline-20, undulating, low-friction-patch; docs/results/controller-corrections.md).
        spin_feedforward: Add each wheel's spin inertia times the demanded angular
            acceleration, ``I a / r`` [N·m], to its torque (the reflected rotor inertia, 6 I / r²,
            outweighs the rover: 10.1 kg against 4.4 kg on the fsrl-microrover). Off by default:
            over 8 seeds it cut the slip with ekf by 4–7 % on undulating and low-friction-patch
            but raised it by 12 % on incline-20, and by 2–3 % with the true angles everywhere
            (the speed loop, tuned without it, then gets the acceleration it asks for).
        kinematic_targets: Pull each wheel to its own encoder rate for rolling without slip
            at the target speed (the side's rigid motion that keeps all three wheels on the
            ground at the force model's contact angles, from the transpose of the equilibrium
            matrix; the median wheel at the target speed) instead of one common rate
            ``v*/r``: on uneven ground the wheels of a rocker-bogie must turn at different
            rates. Off by default (measured in docs/results/controller-corrections.md).
        encoder_noise: Joint and pitch encoder noise in [rad] that the rate fits of
            ``rolling_rates`` assume (their spike test also uses the fit's residuals); only
            used with ``rolling_rates``.
        stall_observer: While a side stands stalled (all its wheels stopped for
            ``stall_hold_time`` with a speed asked for), give the force model the contact angle
            at which the torques it applied balance that side statically, for the wheel at the
            face (:class:`~traction.control.stall.StallObserver`), in place of the estimate: a
            stalled rover's kinematics cannot see the face. A speed-loop integral that brakes
            is released (set to zero) while a side stands stalled, so that the push the face
            needs, and that statics reads the face from, is not held back by a model error
            that has passed.
        stall_hold_time: How long a side's wheels must stand still before the stall observer
            takes over, in [s] (``round(stall_hold_time / dt)`` control periods, at least
            one: eight at the default and 50 Hz). 0.15 s was chosen on training steps that
            are not presets (docs/results/stall-hold-tuning.md): longer holds slipped more
            there, and 0.05 s took a side standing still on smooth ground for a stall. On a
            real rover whose wheels take longer to start, set it longer than the start-up.
    """

    name = "traction-qp"

    def __init__(
        self,
        rover: RockerBogie,
        dt: float,
        *,
        speed_kp: float = 4.0,
        speed_ki: float = 4.0,
        wheel_gain: float | None = None,
        max_accel: float = 2.0,
        rolling_rates: bool = False,
        spin_feedforward: bool = False,
        kinematic_targets: bool = False,
        encoder_noise: float = math.radians(0.1),
        stall_observer: bool = True,
        stall_hold_time: float = 0.15,
    ) -> None:
        dt = check_period(dt)
        self.wheel_gain = wheel_gain if wheel_gain is not None else 0.25 * rover.spin_inertia / dt
        for key, v in (
            ("speed_kp", speed_kp),
            ("speed_ki", speed_ki),
            ("max_accel", max_accel),
            ("wheel_gain", self.wheel_gain),
        ):
            if not (is_finite_number(v) and v >= 0):
                raise ConfigError(f"{key} must be a number >= 0, got {v!r}")
        self.speed_kp = speed_kp
        self.speed_ki = speed_ki
        self.max_accel = max_accel
        if not (is_finite_number(encoder_noise) and encoder_noise > 0):
            raise ConfigError(f"encoder_noise must be > 0 rad, got {encoder_noise!r}")
        if rolling_rates and kinematic_targets:
            raise ConfigError(
                "kinematic_targets compares the encoder rates, relative to each wheel's link, "
                "with their rolling targets: leave rolling_rates off with it"
            )
        self.rolling_rates = rolling_rates
        self.kinematic_targets = kinematic_targets
        self.spin_feedforward = spin_feedforward
        self.encoder_noise = encoder_noise
        if not isinstance(stall_observer, bool):
            raise ConfigError(f"stall_observer must be true or false, got {stall_observer!r}")
        self.stall_observer = stall_observer
        if not (is_finite_number(stall_hold_time) and stall_hold_time > 0):
            raise ConfigError(f"stall_hold_time must be a number > 0 [s], got {stall_hold_time!r}")
        self.stall_hold_time = float(stall_hold_time)
        super().__init__(rover, dt)

    def reset(self) -> None:
        # Fresh OSQP workspaces: a solver keeps its last iterate and its adapted step size, so
        # a reset one would not repeat a new one's output to the last bit.
        self._optimizers = (TractionOptimizer(self.rover), TractionOptimizer(self.rover))
        self._integral = 0.0
        self._body_rate = RateFit(self.encoder_noise)
        self._joint_rates = [
            (RateFit(self.encoder_noise), RateFit(self.encoder_noise)) for _ in range(2)
        ]
        # The last measured pose per side (body pitch, rocker, bogie) [rad], held through
        # dropouts; flat and level before the first measurement.
        self._pose = [SidePose(0.0, 0.0, 0.0), SidePose(0.0, 0.0, 0.0)]
        self._stall = (
            StallObserver(self.rover, self.dt, hold_time=self.stall_hold_time)
            if self.stall_observer
            else None
        )
        self._applied = np.zeros(6)  # the torques of the last command [N·m]
        self._angles = np.full(6, math.nan)  # the last contact angles the model used [rad]

    def step(
        self, measurement: RoverMeasurement, estimate: RoverEstimate, target_speed: float
    ) -> Command:
        m = measurement
        target_speed = check_target_speed(target_speed)
        r = self.rover.wheel_radius
        rates = self._rolling_rates(m) if self.rolling_rates else m.wheel_rates
        finite = np.isfinite(rates)
        omega_ref = float(np.median(rates[finite])) if finite.any() else target_speed / r
        speed = r * omega_ref

        for side in range(2):
            held = self._pose[side]
            rocker = float(m.rocker_angles[side])
            bogie = float(m.bogie_angles[side])
            # A reading that is not an angle (NaN, ±inf, past ±π: corrupt) is held over.
            self._pose[side] = SidePose(
                m.body_pitch if abs(m.body_pitch) <= math.pi else held.body_pitch,
                rocker if abs(rocker) <= math.pi else held.rocker_angle,
                bogie if abs(bogie) <= math.pi else held.bogie_angle,
            )
        # A non-finite estimate (estimators promise none; a caller's own might) is held over,
        # like the pose: the last finite angle, else the side's body pitch (flat ground).
        contact_angles = np.asarray(estimate.contact_angles, dtype=float)
        if not np.all(np.isfinite(contact_angles)):
            pitch = np.repeat([pose.body_pitch for pose in self._pose], 3)
            last = np.where(np.isfinite(self._angles), self._angles, pitch)
            contact_angles = np.where(np.isfinite(contact_angles), contact_angles, last)
        # The force model takes the ground under each wheel, |γ| ≤ π/2 (a vertical face at
        # the limit); an estimate past it is held at the limit.
        contact_angles = np.clip(contact_angles, -0.5 * math.pi, 0.5 * math.pi)
        self._angles = contact_angles.copy()
        if self._stall is not None:
            contact_angles = self._stall.update(
                (self._pose[0], self._pose[1]),
                contact_angles,
                np.asarray(m.wheel_rates, dtype=float),
                self._applied,
                target_speed,
                speed if finite.any() else math.nan,  # no odometry without a wheel encoder
            )
            if any(self._stall.active) and self._integral * target_speed < 0.0:
                # A stalled side with a speed asked for: an integral that brakes was wound up
                # while the rover rolled too fast (a model error that has passed, such as a
                # slope the estimates saw that was not there) and would hold back the push
                # that the face needs, and that the stall observer reads the face from. The
                # Sojourner's step (examples/scenarios/sojourner-step.toml, seed 0) came to
                # the middle wheel's face at 13 times its target speed, and at 0.01 m/s the
                # integral took the whole 20 s stuck time to unwind.
                self._integral = 0.0
        error = target_speed - speed
        accel = self.speed_kp * error + self.speed_ki * self._integral
        if abs(accel) < self.max_accel or math.copysign(1.0, accel) != math.copysign(1.0, error):
            self._integral += error * self.dt
        accel = max(-self.max_accel, min(self.max_accel, accel))
        side_force = 0.5 * self.rover.total_mass * accel

        torques = np.zeros(6)
        found = [True, True]
        status = ["", ""]
        ratios = [math.nan, math.nan]
        fallback = False
        solve_time = 0.0
        for side, optimizer in enumerate(self._optimizers):
            pose = self._pose[side]
            angles = contact_angles[3 * side : 3 * side + 3]
            start = time.perf_counter()
            sol = optimizer.solve(pose, angles, side_force)
            solve_time += time.perf_counter() - start
            found[side], status[side], ratios[side] = sol.found, sol.status, sol.max_ratio
            side_torque = np.asarray(sol.torque, dtype=float)
            if not sol.found:
                fallback = True
                if not np.all(np.isfinite(side_torque)):
                    demand = side_force + self.rover.side_weight * math.sin(float(np.mean(angles)))
                    side_torque = np.full(3, r * demand / 3.0)
            torques[3 * side : 3 * side + 3] = side_torque
        target = (
            self._kinematic_rates(target_speed, contact_angles)
            if self.kinematic_targets
            else np.full(6, target_speed / r)
        )
        lag = np.where(finite, target - rates, 0.0)
        torques += self.wheel_gain * lag
        if self.spin_feedforward:
            torques += self.rover.spin_inertia * accel / r
        self._applied = self.saturate(torques)
        return Command(
            torques=self._applied,
            net_force=2.0 * side_force,
            qp_found=(found[0], found[1]),
            qp_status=(status[0], status[1]),
            max_ratio=(ratios[0], ratios[1]),
            fallback=fallback,
            solve_time=solve_time,
            model_angles=np.array(contact_angles, dtype=float),
        )

    def _rolling_rates(self, m: RoverMeasurement) -> np.ndarray:
        """The wheels' spin relative to the ground [rad/s]: each encoder's rate relative to its
        link, less the link's own pitch rate (zero until a fit is full)."""
        body = self._body_rate.update(m.t, m.body_pitch, m.body_pitch_rate, 0.0)
        body_w = body[0] if self._body_rate.full else 0.0
        parent = np.zeros(6)
        for side, (rocker_fit, bogie_fit) in enumerate(self._joint_rates):
            rock = rocker_fit.update(
                m.t, float(m.rocker_angles[side]), float(m.rocker_rates[side]), 0.0
            )
            bog = bogie_fit.update(
                m.t, float(m.bogie_angles[side]), float(m.bogie_rates[side]), 0.0
            )
            rocker_w = body_w + (rock[0] if rocker_fit.full else 0.0)
            bogie_w = rocker_w + (bog[0] if bogie_fit.full else 0.0)
            parent[3 * side : 3 * side + 3] = (rocker_w, bogie_w, bogie_w)
        return np.asarray(m.wheel_rates, dtype=float) - parent

    def _kinematic_rates(self, target_speed: float, contact_angles: np.ndarray) -> np.ndarray:
        """Each wheel's encoder rate [rad/s] for rolling without slip at ``target_speed``
        [m/s]: the side's rigid motion (velocity of the rocker pivot, rotation of the side
        about it, of the bogie about its pivot) that keeps every wheel on the ground at its
        estimated contact angle, by virtual work the transpose of the equilibrium matrix,
        scaled so that the median wheel speed is ``target_speed``; the common rate where that
        motion cannot be solved for."""
        r = self.rover.wheel_radius
        out = np.full(6, target_speed / r)
        for side in range(2):
            angles = contact_angles[3 * side : 3 * side + 3]
            A, _b = equilibrium(self.rover, self._pose[side], angles, 0.0)
            J = A.T  # (6, 4): contact-point velocity (tangent, normal) per generalised velocity
            try:
                rest = np.linalg.solve(J[3:, 1:], -J[3:, 0])
            except np.linalg.LinAlgError:
                continue
            tangent = J[:3] @ np.concatenate(([1.0], rest))
            middle = float(np.median(tangent))
            if not (np.all(np.isfinite(tangent)) and middle > 1e-6):
                continue
            out[3 * side : 3 * side + 3] = target_speed * tangent / (middle * r)
        return out
