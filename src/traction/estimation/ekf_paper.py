"""The paper's extended Kalman filter (§3), with filterpy.

State ``x = [α, α̇, v1, v2, γ1, γ2]``: pitch [rad], pitch rate [rad/s], rear and front centre
speeds [m/s], rear and front contact angles [rad]. Process model: constant pitch rate driven by
white angular acceleration; the speeds and the angles are random walks.

Measurements ``z = [α, v1, v2]``, plus the closed-form contact angles as pseudo-measurements
(paper §3.2). Choices the paper leaves open, made here:

* The closed form needs α̇, which is not measured; as the paper puts it, it is "computed from α":
  here it is the filter's own predicted pitch rate (a derivative of the pitch history), with its
  predicted variance.
* The pseudo-measurements' variances come from linearising the closed form about the sample and
  summing the sensor contributions (diagonal R, as in the paper). They are skipped whenever the
  closed form is degenerate (:class:`~traction.estimation.kinematics.KinematicStatus`), or when
  their linearised standard deviation exceeds ``max_pseudo_std``.
* A measured pitch rate, when the log has one, is used as one more direct measurement and in the
  closed form.
"""

from __future__ import annotations

import math

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..errors import ConfigError
from .kalman import KalmanPairEstimator
from .kinematics import KinematicStatus, KinematicTolerances, closed_form_jacobian, solve_pair
from .stack import MeasurementStack
from .types import EstimateStatus, PairMeasurement, SensorNoise

__all__ = ["PaperEKF"]

_KSTATUS = {
    KinematicStatus.STATIONARY: EstimateStatus.STATIONARY,
    KinematicStatus.PIVOT: EstimateStatus.PIVOT,
    KinematicStatus.EQUAL_ANGLES: EstimateStatus.EQUAL_ANGLES,
    KinematicStatus.INCONSISTENT: EstimateStatus.INCONSISTENT,
}
_ALPHA, _RATE, _V1, _V2, _G1, _G2 = range(6)


def _positive(**values: float) -> None:
    for key, value in values.items():
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ConfigError(f"{key} must be a positive number, got {value!r}")


class PaperEKF(KalmanPairEstimator):
    """Faithful implementation of the paper's EKF.

    Args:
        wheelbase: Wheel-centre distance l in [m].
        noise: Sensor noise used for R.
        pitch_accel_psd: Spectral density of the pitch acceleration, in [rad²/s³].
        speed_psd: Spectral density of the speed random walk, in [(m/s)²/s].
        angle_psd: Spectral density of the contact-angle random walk, in [rad²/s].
        max_pseudo_std: Pseudo-measurements whose linearised standard deviation exceeds this are
            skipped as uninformative, in [rad].
    """

    name = "ekf-paper"
    REAR, FRONT = _G1, _G2

    def __init__(
        self,
        wheelbase: float,
        noise: SensorNoise,
        *,
        pitch_accel_psd: float = 3e-3,
        speed_psd: float = 1e-3,
        angle_psd: float = 3e-2,
        max_pseudo_std: float = math.radians(45.0),
    ) -> None:
        _positive(
            pitch_accel_psd=pitch_accel_psd,
            speed_psd=speed_psd,
            angle_psd=angle_psd,
            max_pseudo_std=max_pseudo_std,
        )
        self.pitch_accel_psd = pitch_accel_psd
        self.speed_psd = speed_psd
        self.angle_psd = angle_psd
        self.max_pseudo_std = max_pseudo_std
        self.tolerances = KinematicTolerances(
            speed=3.0 * noise.speed_std, rate_ratio=1e-3, speed_ratio=1e-3, sine=0.05
        )
        self._stack = MeasurementStack(6)
        super().__init__(wheelbase, noise)

    def transition(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Linear state transition ``F`` and process noise ``Q`` over ``dt`` [s]."""
        F = np.eye(6)
        F[_ALPHA, _RATE] = dt
        Q = np.zeros((6, 6))
        q = self.pitch_accel_psd
        Q[_ALPHA, _ALPHA] = q * dt**3 / 3.0
        Q[_ALPHA, _RATE] = Q[_RATE, _ALPHA] = q * dt**2 / 2.0
        Q[_RATE, _RATE] = q * dt
        Q[_V1, _V1] = Q[_V2, _V2] = self.speed_psd * dt
        Q[_G1, _G1] = Q[_G2, _G2] = self.angle_psd * dt
        return F, Q

    def start_filter(self, m: PairMeasurement) -> ExtendedKalmanFilter:
        kf = ExtendedKalmanFilter(dim_x=6, dim_z=3)
        rate = m.pitch_rate if m.has_pitch_rate else 0.0
        kf.x = np.array([[m.pitch, rate, m.v_rear, m.v_front, m.pitch, m.pitch]]).T
        sv = self.noise.speed_std
        spread = math.radians(20.0)
        kf.P = np.diag([self.noise.pitch_std**2, 0.1**2, sv**2, sv**2, spread**2, spread**2])
        return kf

    def predict(self, kf: ExtendedKalmanFilter, dt: float) -> np.ndarray:
        kf.F, kf.Q = self.transition(dt)
        kf.predict()
        return kf.F

    def update(self, kf: ExtendedKalmanFilter, m: PairMeasurement) -> EstimateStatus:
        x = kf.x
        xs = x[:, 0].tolist()
        stack = self._stack
        stack.clear()
        sv2 = self.noise.speed_std**2
        if not math.isnan(m.pitch):
            stack.direct(_ALPHA, m.pitch, xs[_ALPHA], self.noise.pitch_std**2)
        if not math.isnan(m.v_rear):
            stack.direct(_V1, m.v_rear, xs[_V1], sv2)
        if not math.isnan(m.v_front):
            stack.direct(_V2, m.v_front, xs[_V2], sv2)
        gyro = m.has_pitch_rate and self.noise.pitch_rate_std is not None
        if gyro:
            stack.direct(_RATE, m.pitch_rate, xs[_RATE], self.noise.pitch_rate_std**2)  # type: ignore[operator]

        status = EstimateStatus.OK if m.complete else EstimateStatus.DROPOUT
        if m.complete:
            if gyro:
                rate, rate_var = m.pitch_rate, self.noise.pitch_rate_std**2  # type: ignore[operator]
            else:
                rate, rate_var = xs[_RATE], float(kf.P[_RATE, _RATE])
            g_rear, g_front, kstatus = solve_pair(
                m.pitch, rate, m.v_rear, m.v_front, self.wheelbase, self.tolerances
            )
            if kstatus == KinematicStatus.SOLVED:
                jac = closed_form_jacobian(m.pitch, rate, m.v_rear, m.v_front, self.wheelbase)
                var_in = np.array([self.noise.pitch_std**2, rate_var, sv2, sv2])
                pseudo_var = (jac**2) @ var_in
                for idx, value, var in (
                    (_G1, g_rear, float(pseudo_var[0])),
                    (_G2, g_front, float(pseudo_var[1])),
                ):
                    if math.isfinite(var) and var <= self.max_pseudo_std**2:
                        stack.direct(idx, value, xs[idx], var)
            else:
                status = _KSTATUS[kstatus]
        stack.apply(kf)
        return status
