"""Terrain-map EKF: the ground between the wheels is the state, the contact angles follow from it.

The other filters carry the two contact angles as states and tie them together with
pseudo-measurements. This one estimates the thing that stays put, the wheel-centre path
``y(x)`` under the vehicle, and reads the pitch and both contact angles off it:

* **State.** ``[x1, v1]`` (rear wheel-centre position along the map in [m] and its speed in
  [m/s]) and a window of ``N`` terrain nodes spaced ``h`` apart, each holding the height [m],
  slope [-] and higher derivatives of the wheel-centre path. (Equal wheel radii put both centres
  on the same path, the terrain's offset curve, whose slope at a centre is that wheel's contact
  angle.)
* **Terrain prior.** The ``order``-th derivative of the path is white noise in distance: for
  ``order = 3`` the curvature is a random walk, the continuity prior of
  :class:`~traction.estimation.ekf.ContactEKF`; ``order = 4`` is smoother. Between nodes the
  path is the prior's bridge: its conditional mean given both end nodes, exact for the prior.
  (The bridge's own variance is left out: at the default order 4 its slope σ is 0.03°, but at
  order 3 with node spacing 0.5 it is 0.7°, and the reported σ is then too small.)
* **Sliding window.** Nodes exist from just behind the rear wheel to just ahead of the front
  wheel. When the rear wheel has advanced a node spacing, the rear-most node is dropped
  (marginalised) and its slot becomes a new front-most node predicted from its neighbour by the
  prior; reversing slides the other way. Both are linear Kalman predictions, so the window moves
  without approximation; but reversing re-creates a rear node from the prior alone, so what was
  measured there before it left the window is forgotten. The rear wheel then rolls over ground
  whose estimate holds everything measured while the front wheel and the body passed over it:
  the terrain memory is the state itself, correlations included.
* **Measurements.** The pitch is a function of the map: the front centre sits where the path is
  one wheelbase from the rear centre, ``y(x1 + l cos α) − y(x1) = l sin α`` (solved by Newton's
  method, differentiated implicitly). The rear speed is measured directly, the front speed
  through the body's rigidity (Eq. 1), ``v2 = v1 cos(γ1 − α) / cos(γ2 − α)``, read as
  ``e^b v2`` with ``b`` the log of its scale against the rear's, the state's last entry
  (``speed_scale_std``; none with ``speed_scale_std=None``), and a measured
  pitch rate through Eq. (2). None of these needs the closed form, so there are no degenerate
  cases.
* **Mirror lock.** Eq. (1) sees the relative angles ``γ − α`` only through their cosines, so the
  speeds cannot tell the terrain from its mirror image about the body line; where the relative
  angles stay small for long (long waves, or speeds so precise that Eq. (1) dominates), an EKF
  can settle on the mirrored map. Two defences: the front-speed measurement is weakened while a
  relative angle's sign is uncertain (``sign_gate``), and a pitch-only twin of the filter (no
  front speed, so no mirror) runs alongside as a guard: when one of this filter's angles leaves
  the twin's ``guard_sigmas`` confidence interval on the other side of the pitch (the mirror
  signature: relative angles of opposite signs, the twin's beyond its σ), it restarts from the
  twin's state (``EstimateStatus.RESTARTED``). The twin doubles the cost per step; with a gyro
  it is off by default, since the measured pitch rate (Eq. 2) tells the mirror images apart.

The estimate is ``γ = atan y'`` at each wheel centre, with its standard deviation from the
linearised covariance.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..checks import is_finite_number
from ..errors import ConfigError, NumericalError
from .gate import OutlierGate
from .kalman import (
    SPEED_SCALE_STD,
    KalmanPairEstimator,
    PropagatedEKF,
    check_log_scale,
    step_status,
)
from .stack import MeasurementStack, Sensor
from .stops import StopDetector
from .types import EstimateStatus, PairEstimate, PairMeasurement, SensorNoise

__all__ = ["Geometry", "TerrainMapEKF", "bridge_coefficients"]

_X, _V = 0, 1  # rear position [m], rear speed [m/s]
_NODE0 = 2  # first node slot's index in the state
_MIN_COS = 0.05  # below this |cos(γ2 − α)| the rigidity rows are left out (near-vertical)


def _is_integer(value: object) -> bool:
    return isinstance(value, numbers.Integral) and not isinstance(value, bool)


def _phi(d: float, order: int) -> np.ndarray:
    """Transition of a node (``order`` derivatives) over a signed distance ``d`` [m]."""
    out = np.zeros((order, order))
    for i in range(order):
        for j in range(i, order):
            out[i, j] = d ** (j - i) / math.factorial(j - i)
    return out


def _qbar(d: float, order: int) -> np.ndarray:
    """Prior covariance growth over a distance ``d ≥ 0`` [m] per unit spectral density of the
    ``order``-th derivative (``order``-fold integrated white noise)."""
    out = np.zeros((order, order))
    for i in range(order):
        for j in range(order):
            p = 2 * order - 1 - i - j
            out[i, j] = d**p / (math.factorial(order - 1 - i) * math.factorial(order - 1 - j) * p)
    return out


def bridge_coefficients(tau: float, h: float, order: int) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` with ``E[z(τ) | z(0), z(h)] = A z(0) + B z(h)`` under the terrain prior.

    Args:
        tau: Position inside the segment, ``0 ≤ τ ≤ h``, in [m].
        h: Segment (node spacing) length in [m].
        order: Derivatives per node.
    """
    K = _qbar(tau, order) @ _phi(h - tau, order).T @ np.linalg.inv(_qbar(h, order))
    return _phi(tau, order) - K @ _phi(h, order), K


@dataclass(frozen=True)
class Geometry:
    """Pitch and contact angles of a state, with their gradients with respect to the state.

    Attributes:
        alpha: Pitch α in [rad].
        gamma_rear: Rear contact angle γ1 in [rad].
        gamma_front: Front contact angle γ2 in [rad].
        d_alpha: ∂α/∂x, shape (n,).
        d_gamma_rear: ∂γ1/∂x, shape (n,).
        d_gamma_front: ∂γ2/∂x, shape (n,).
    """

    alpha: float
    gamma_rear: float
    gamma_front: float
    d_alpha: np.ndarray
    d_gamma_rear: np.ndarray
    d_gamma_front: np.ndarray


class TerrainMapEKF(KalmanPairEstimator):
    """Contact-angle EKF over a sliding terrain map (see the module docstring).

    Args:
        wheelbase: Wheel-centre distance l in [m].
        noise: Sensor noise used for R.
        curvature_psd: Spectral density of the prior's driving noise (the ``order``-th path
            derivative) per distance travelled, in wheelbase units: ``curvature_psd / l^(2m−3)``
            for ``order`` m. (Terrain features scale with the vehicle, so one default fits a 1 m
            test vehicle and a 0.14 m bogie.)
        order: Derivatives per terrain node, 3 to 6: 3 (height, slope, second derivative; the
            curvature is a random walk), 4 (one more: a smoother prior; the default), ….
        node_spacing: Distance between terrain nodes as a fraction of the wheelbase, ≤ 0.5.
        speed_psd: Spectral density of the rear-speed random walk, in [(m/s)²/s].
        odometry_psd: Growth of the rear position's variance per distance travelled, in [m].
        initial_slope_std: Prior spread of the terrain slope before the first update, in [rad].
        initial_curvature_std: Prior spread of the second derivative, in units of ``1/l``.
        sign_gate: How strongly the front-speed measurement is weakened while the sign of a
            relative angle is uncertain (dimensionless; 0 never weakens it).
        front_speed: Whether to use the front speed at all (False for the pitch-only twin).
        guard: Whether to run the pitch-only twin that restarts this filter out of a mirror
            lock (see the module docstring). None (the default): only without a gyro. A
            measured pitch rate tells the mirror images apart by itself (Eq. 2 is odd in
            ``γ2 − γ1``), and the twin doubles the cost.
        guard_sigmas: Width of the twin's confidence interval, in its standard deviations.
        pitch_rate_model_std: Model error of the Eq. (2) pitch rate, in [rad/s], added to the
            gyro noise. The map makes the pitch a function of the ground, so pitch motion the
            kinematics do not explain (soft contacts, wheel slip when starting) must otherwise
            be explained by the terrain: on a simulated 0.14 m bogie the unexplained rate at
            start-up pulled the map to −75° without it. 0 for exact kinematics.
        outlier_sigmas: Leave a sensor reading (pitch, a speed, the pitch rate) out of the
            update where its innovation exceeds this many of its standard deviations
            (dimensionless; None never to). See :class:`~traction.estimation.gate.OutlierGate`.
        outlier_hold: Longest run of one sensor's rejections, in [s]; a sensor still
            disagreeing after that is believed again.
        stop_sigmas: The rear wheel counts as stopped while its mean speed reading over the
            last 0.5 s is within this many of the mean's σ of zero: the Jacobians are then
            taken at zero speed, so that the noise in a stopped wheel's speed estimate is not
            read as motion over the map (as in ``ContactEKF``, whose ``_linearisation_speed``
            says why; 0 never to).
        speed_scale_std: Prior spread of the front speed reading's scale against the rear's
            (the log of their ratio, dimensionless), then estimated as the state's last entry
            (as in ``ContactEKF``; without the front speed, as in the pitch-only twin, there is
            none: another value than the default is then an error).
            The default is :data:`~traction.estimation.kalman.SPEED_SCALE_STD` (0.05); None:
            the readings are taken as equally scaled, which costs 14° at the front on the
            training terrains where the front speeds read 1 % high, against 0.13° more
            (1.54° against 1.41°, the paper's noise) where they agree
            (docs/results/estimation-model-fit.md).
        speed_scale_psd: Random walk of that log scale, in [1/s]; None: 1e-8 (only with
            ``speed_scale_std``). A fresh start keeps the scale learned so far.
        speed_scale_mean: Prior mean of that scale (dimensionless; None: 1, only with
            ``speed_scale_std``), as in ``ContactEKF``. This filter learns the scale fast:
            starting from a calibration changed its front RMS by −0.11° to +0.08° going
            forward and cost 0.52° reversing (docs/results/estimation-model-fit.md).

    The defaults were tuned on random training terrains, not on the benchmark terrain
    (``scripts/tune_pair_ekf.py``).
    """

    name = "ekf-map"
    KEPT_COUNTERS = ("fresh_starts", "restarts")
    #: The pitch-only twin (see ``guard``) starts afresh when a wheel speed comes back after a
    #: run without any longer than this [s] (its own ``MAX_SPEED_GAP``), while this filter
    #: goes on where its returning speeds pass the check of ``SPEED_CHECK_GAP``: the fresh
    #: twin then catches a map that ran away onto the mirrored terrain during the run
    #: (docs/results/estimation-speed-gaps.md).
    TWIN_SPEED_GAP = 5.0
    REAR, FRONT = -1, -1  # the angles are not states: see :meth:`geometry`

    def __init__(
        self,
        wheelbase: float,
        noise: SensorNoise,
        *,
        curvature_psd: float = 2.0,
        order: int = 4,
        node_spacing: float = 0.5,
        speed_psd: float = 1e-3,
        odometry_psd: float = 1e-6,
        initial_slope_std: float = math.radians(20.0),
        initial_curvature_std: float = 1.0,
        sign_gate: float = 10.0,
        front_speed: bool = True,
        guard: bool | None = None,
        guard_sigmas: float = 3.0,
        pitch_rate_model_std: float = 0.0,
        outlier_sigmas: float | None = 5.0,
        outlier_hold: float = 0.5,
        stop_sigmas: float = 3.0,
        speed_scale_std: float | None = SPEED_SCALE_STD,
        speed_scale_psd: float | None = None,
        speed_scale_mean: float | None = None,
    ) -> None:
        prior: dict[str, Any] = {  # what the pitch-only twin shares with this filter
            "curvature_psd": curvature_psd,
            "order": order,
            "node_spacing": node_spacing,
            "speed_psd": speed_psd,
            "odometry_psd": odometry_psd,
            "initial_slope_std": initial_slope_std,
            "initial_curvature_std": initial_curvature_std,
            "pitch_rate_model_std": pitch_rate_model_std,
            "outlier_sigmas": outlier_sigmas,
            "outlier_hold": outlier_hold,
            "stop_sigmas": stop_sigmas,
        }
        for key, value in (
            ("curvature_psd", curvature_psd),
            ("node_spacing", node_spacing),
            ("speed_psd", speed_psd),
            ("odometry_psd", odometry_psd),
            ("initial_slope_std", initial_slope_std),
            ("initial_curvature_std", initial_curvature_std),
            *((("speed_scale_std", speed_scale_std),) if speed_scale_std is not None else ()),
        ):
            if not (is_finite_number(value) and value > 0):
                raise ConfigError(f"{key} must be a number > 0, got {value!r}")
        if not (_is_integer(order) and 3 <= order <= 6):
            raise ConfigError(f"order must be 3 to 6 derivatives per node, got {order!r}")
        if node_spacing > 0.5:
            raise ConfigError(
                f"node_spacing must be at most 0.5 wheelbases, got {node_spacing!r}: "
                "coarser nodes cannot follow the terrain features the body feels"
            )
        if not (is_finite_number(wheelbase) and wheelbase > 0):
            raise ConfigError(f"wheelbase must be a positive length in [m], got {wheelbase!r}")
        l = float(wheelbase)
        m = int(order)
        self.order = m
        self.q = curvature_psd / l ** (2 * m - 3)
        self.h = h = node_spacing * l
        self.n_nodes = math.ceil(1.0 / node_spacing - 1e-9) + 4
        if not front_speed:  # no front reading, no scale to learn
            if speed_scale_std not in (None, SPEED_SCALE_STD) or speed_scale_mean is not None:
                raise ConfigError(
                    "speed_scale_std and speed_scale_mean need the front speed "
                    "(front_speed=True): leave them out with front_speed=False"
                )
            speed_scale_std = None
        #: The map's part of the state (head and node slots); with ``speed_scale_std`` the
        #: log scale follows it, at index ``map_dim``.
        self.map_dim = _NODE0 + m * self.n_nodes
        self._learn_speed_scale(speed_scale_std, speed_scale_psd, self.map_dim, speed_scale_mean)
        self.dim = self.map_dim + (0 if speed_scale_std is None else 1)
        self.speed_psd = speed_psd
        if not (is_finite_number(stop_sigmas) and stop_sigmas >= 0):
            raise ConfigError(f"stop_sigmas must be a number >= 0, got {stop_sigmas!r}")
        #: Which wheels stand still (from the raw speed readings).
        self.stops = StopDetector(noise.speed_std, float(stop_sigmas))
        self.odometry_psd = odometry_psd
        self.initial_slope_std = initial_slope_std
        self.initial_curvature_std = initial_curvature_std / l
        if not (is_finite_number(sign_gate) and sign_gate >= 0):
            raise ConfigError(f"sign_gate must be a number >= 0, got {sign_gate!r}")
        self.sign_gate = sign_gate
        self.front_speed = front_speed
        if not (is_finite_number(guard_sigmas) and guard_sigmas > 0):
            raise ConfigError(f"guard_sigmas must be a number > 0, got {guard_sigmas!r}")
        self.guard_sigmas = guard_sigmas
        rate_std = pitch_rate_model_std
        if not (is_finite_number(rate_std) and rate_std >= 0):
            raise ConfigError(f"pitch_rate_model_std must be a number >= 0, got {rate_std!r}")
        gyro = noise.pitch_rate_std
        self._rate_var = math.nan if gyro is None else gyro**2 + pitch_rate_model_std**2
        #: The pitch-only twin that watches for mirror lock (None when not guarded).
        self.guard: TerrainMapEKF | None = None
        if guard is None:
            guard = noise.pitch_rate_std is None
        if guard and front_speed:
            self.guard = TerrainMapEKF(
                wheelbase, noise, **{**prior, "front_speed": False, "guard": False}
            )
            self.guard.MAX_SPEED_GAP = self.TWIN_SPEED_GAP
        self._phi_fwd = _phi(h, m)
        self._phi_back = _phi(-h, m)
        flip = np.diag([(-1.0) ** i for i in range(m)])
        self._q_fwd = self.q * _qbar(h, m)
        self._q_back = flip @ self._q_fwd @ flip
        # The bridge mean is the two-point Hermite interpolant, so the y, y', y'' rows of
        # [A(τ) | B(τ)] are polynomials of degree 2m − 1 in s = τ/h: fit them exactly once.
        s_nodes = 0.5 - 0.5 * np.cos(np.pi * (np.arange(2 * m) + 0.5) / (2 * m))
        M = np.array([np.hstack(bridge_coefficients(float(u) * h, h, m))[:3] for u in s_nodes])
        V = np.vander(s_nodes, 2 * m, increasing=True)
        self._C = np.linalg.solve(V, M.reshape(2 * m, -1))  # (2m, 3·2m)
        self._powers = np.arange(2 * m)
        self._stack = MeasurementStack(self.dim, max_rows=4)
        #: The outlier gate on the sensor readings (its ``rejected`` counts are diagnostics).
        self.gate = OutlierGate(outlier_sigmas, outlier_hold)
        super().__init__(l, noise)

    # -- the map -----------------------------------------------------------------------------
    def _slot(self, j: int) -> int:
        """State index of node ``j`` (at ``x = j h``): node ``j`` lives in slot ``j mod N``."""
        return _NODE0 + self.order * (j % self.n_nodes)

    def _locate(self, pos: float) -> tuple[int, int, np.ndarray, np.ndarray]:
        """Slots of the segment holding ``pos`` [m] and the bridge coefficients ``A, B`` (rows
        y, y', y'') there; positions outside the window are clamped to its ends."""
        u = pos / self.h
        j = min(max(math.floor(u), self._first), self._first + self.n_nodes - 2)
        s = min(max(u - j, 0.0), 1.0)
        m = self.order
        M = ((s**self._powers) @ self._C).reshape(3, 2 * m)
        return self._slot(j), self._slot(j + 1), M[:, :m], M[:, m:]

    def path(self, x: np.ndarray, pos: float) -> np.ndarray:
        """``[y, y', y'']`` of the path at horizontal position ``pos`` [m] (clamped to the map)."""
        a, b, A, B = self._locate(pos)
        m = self.order
        return A @ x[a : a + m, 0] + B @ x[b : b + m, 0]

    def path_rows(self, x: np.ndarray, pos: float) -> tuple[np.ndarray, np.ndarray]:
        """``[y, y', y'']`` at ``pos`` [m] and their gradients at fixed position, shape (3, n)."""
        a, b, A, B = self._locate(pos)
        m = self.order
        rows = np.zeros((3, self.dim))
        rows[:, a : a + m] = A
        rows[:, b : b + m] = B
        return A @ x[a : a + m, 0] + B @ x[b : b + m, 0], rows

    def pitch_of(self, x: np.ndarray, guess: float, y1: float | None = None) -> float:
        """Solve ``y(x1 + l cos α) − y(x1) = l sin α`` for α [rad] by Newton's method
        (``y1``: the height at the rear wheel, when the caller has it already)."""
        l = self.wheelbase
        x1 = float(x[_X, 0])
        if y1 is None:
            y1 = float(self.path(x, x1)[0])
        # From the last pitch, then (should that fail) from the chord to the point one
        # wheelbase ahead along the path, which is within a few degrees on any ground a wheel
        # can climb.
        a = self._newton_pitch(x, x1, y1, guess)
        if a is None:
            a = self._newton_pitch(x, x1, y1, math.atan2(float(self.path(x, x1 + l)[0]) - y1, l))
        if a is not None:
            return a
        raise NumericalError(
            f"ekf-map: no pitch puts the front wheel on the estimated path (from {guess!r} rad); "
            "the map has diverged: check the noise settings against the log, or lower "
            "curvature_psd"
        )

    def _newton_pitch(self, x: np.ndarray, x1: float, y1: float, start: float) -> float | None:
        """Newton's method for :meth:`pitch_of` from ``start`` [rad]: the solution if it
        converges on the front wheel's side (cos α > 0) near ``start``, else None."""
        l = self.wheelbase
        a = start
        for _ in range(10):
            y2, p2, _k2 = self.path(x, x1 + l * math.cos(a)).tolist()
            sa, ca = math.sin(a), math.cos(a)
            step = (y2 - y1 - l * sa) / (-l * (sa * p2 + ca))
            a -= step
            if abs(step) < 1e-10:
                return a if math.cos(a) > 0 and abs(a - start) < 0.5 * math.pi else None
        return None

    def geometry(self, x: np.ndarray) -> Geometry:
        """Pitch and contact angles of state ``x`` [rad], with their gradients."""
        l = self.wheelbase
        x1 = float(x[_X, 0])
        (y1, p1, k1), rear = self.path_rows(x, x1)
        alpha = self.pitch_of(x, self._alpha, float(y1))
        (_y2, p2, k2), front = self.path_rows(x, x1 + l * math.cos(alpha))
        sa, ca = math.sin(alpha), math.cos(alpha)
        # Implicit function: F(α, z, x1) = y(x1 + l cos α) − y(x1) − l sin α = 0, and
        # ∂F/∂α = −l (sin α y'(x2) + cos α).
        d_alpha = front[0] - rear[0]
        d_alpha[_X] += p2 - p1
        d_alpha *= 1.0 / (l * (sa * p2 + ca))
        d_g1 = rear[1]
        d_g1[_X] += k1
        d_g1 *= 1.0 / (1.0 + p1 * p1)
        # x2 = x1 + l cos α moves with x1 and with α.
        d_g2 = front[1] - (k2 * l * sa) * d_alpha
        d_g2[_X] += k2
        d_g2 *= 1.0 / (1.0 + p2 * p2)
        return Geometry(alpha, math.atan(p1), math.atan(p2), d_alpha, d_g1, d_g2)

    # -- filter ------------------------------------------------------------------------------
    def reset(self) -> None:
        super().reset()
        #: How often the guard found this filter on the mirrored terrain and restarted it.
        self.restarts = 0
        self.stops.clear()
        guard = getattr(self, "guard", None)  # the twin resets itself in its own __init__
        if guard is not None:
            guard.reset()
        self._first = -1  # the rear-most node in the window
        self._alpha = 0.0
        self.gate.reset()

    def start_filter(self, m: PairMeasurement) -> ExtendedKalmanFilter:
        kf = PropagatedEKF(self.dim, 3)
        n, order = self.dim, self.order
        x = np.zeros((n, 1))
        P = np.zeros((n, n))
        x[_V, 0] = m.v_rear
        P[_X, _X] = 1e-8
        P[_V, _V] = self.noise.speed_std**2
        # Node 0 at the rear wheel: height 0 (the datum), slope from the pitch; the others
        # follow from it by the terrain prior, backward and forward.
        self._first = -1
        s0 = self._slot(0)
        slope = math.tan(m.pitch)
        x[s0 + 1, 0] = slope
        P0 = np.zeros((order, order))
        P0[0, 0] = 1e-6
        P0[1, 1] = (self.initial_slope_std * (1.0 + slope * slope)) ** 2
        for i in range(2, order):
            P0[i, i] = (self.initial_curvature_std / self.wheelbase ** (i - 2)) ** 2
        P[s0 : s0 + order, s0 : s0 + order] = P0
        self._extend(x, P, 0, -1, self._phi_back, self._q_back)
        for j in range(1, self.n_nodes - 1):
            self._extend(x, P, j - 1, j, self._phi_fwd, self._q_fwd)
        if self.speed_scale_std is not None:  # the same scale, or the one learned before
            b, b_var = self._scale_prior()
            x[self.map_dim, 0], P[self.map_dim, self.map_dim] = b, b_var
        kf.x, kf.P = x, P
        self._alpha = m.pitch
        return kf

    def _extend(
        self, x: np.ndarray, P: np.ndarray, src: int, dst: int, phi: np.ndarray, q: np.ndarray
    ) -> None:
        """Set node ``dst`` from node ``src`` by the prior, in place (initialisation only)."""
        m = self.order
        a, b = self._slot(src), self._slot(dst)
        x[b : b + m] = phi @ x[a : a + m]
        P[b : b + m, :] = phi @ P[a : a + m, :]
        P[:, b : b + m] = P[b : b + m, :].T
        P[b : b + m, b : b + m] = phi @ P[a : a + m, a : a + m] @ phi.T + q

    def predict(self, kf: ExtendedKalmanFilter, dt: float) -> np.ndarray:
        n, m = self.dim, self.order
        x = kf.x
        # Motion: x1' = v1 cos γ1 (horizontal speed of the rear centre); v1 a random walk.
        (_y1, p1, k1), rows = self.path_rows(x, float(x[_X, 0]))
        v1 = float(x[_V, 0])
        sec = math.sqrt(1.0 + p1 * p1)
        F = np.eye(n)
        # ∂(v1 cos γ1)/∂y'(x1) = −v1 y' / sec³, and y'(x1) depends on the nodes and on x1.
        d_p1 = rows[1]
        d_p1[_X] += k1
        vj = self._linearisation_speed(v1)
        F[_X] += (dt * (-vj * p1) / sec**3) * d_p1
        F[_X, _V] += dt / sec
        Q = np.zeros((n, n))
        Q[_V, _V] = self.speed_psd * dt
        Q[_X, _X] = self.odometry_psd * abs(v1) * dt
        if self.dim > self.map_dim:
            Q[self.map_dim, self.map_dim] = self.speed_scale_psd * dt
        x_next = x.copy()
        x_next[_X, 0] += dt * v1 / sec
        # Slide the window with the rear wheel: at most one node behind its segment.
        seg = math.floor(float(x_next[_X, 0]) / self.h)
        if abs(seg - self._first) > self.n_nodes + 2:
            # Sliding node by node would take (seg − first) iterations: with absurd speeds
            # (wrong units, a glitch of 1e8 m/s) effectively forever.
            raise NumericalError(
                f"ekf-map: the rear wheel would move {dt * v1 / sec:.3g} m in one step of "
                f"{dt:.3g} s, past its whole terrain window ({self.n_nodes * self.h:.3g} m): "
                "check that the speeds are in m/s and the times in s"
            )
        while seg - self._first > 1 or seg < self._first:
            if seg - self._first > 1:  # forward: node `first`'s slot takes node `first + N`
                src, dst = self._first + self.n_nodes - 1, self._first + self.n_nodes
                phi, q = self._phi_fwd, self._q_fwd
                self._first += 1
            else:  # backward: node `first + N − 1`'s slot takes node `first − 1`
                src, dst = self._first, self._first - 1
                phi, q = self._phi_back, self._q_back
                self._first -= 1
            a, b = self._slot(src), self._slot(dst)
            S = np.eye(n)
            S[b : b + m, b : b + m] = 0.0
            S[b : b + m, a : a + m] = phi
            F = S @ F
            Q = S @ Q @ S.T
            Q[b : b + m, b : b + m] += q
            x_next = S @ x_next
        kf.F, kf.Q = F, Q
        kf.x_next = x_next
        kf.predict()
        return F

    def filter_step(self, measurement: PairMeasurement) -> PairEstimate:
        self.stops.add(measurement.t, measurement.v_rear, measurement.v_front)
        self._left_out: frozenset[int] = frozenset()  # what this step's gate leaves out
        estimate = super().filter_step(measurement)
        guard = self.guard
        if guard is None:
            return estimate
        # The twin reads a rear speed only where this filter's gate let it through: reading
        # that speed alone, its gate takes a jump of it for the pair's, and believed a corrupt
        # 50 m/s from its third sample; this filter then restarted from it (0.75 / 4.67° on
        # the benchmark became 1.20 / 9.93° for the rest of the run). Its pitch stays its own:
        # held out with this filter's, the twin lost its way after pauses in a log (one
        # breakdown and 500 more readings left out on 4.5 s pauses).
        guard.gate.held_out = self._left_out & {Sensor.V_REAR}
        # Eq. (1) cannot tell a relative angle from its mirror image; the pitch can. The
        # pitch-only twin cannot lock onto the mirrored terrain, so where this filter's angles
        # leave the twin's confidence region it has locked on: it restarts from the twin
        # (state, covariance and window).
        reference = guard.step(measurement)
        if self._kf is None or guard._kf is None:
            return estimate
        if self._mirrored(estimate, reference, guard._alpha):
            self._take_map(guard._kf.x, guard._kf.P)
            self._first, self._alpha = guard._first, guard._alpha
            self.gate.copy_runs(guard.gate)
            self.restarts += 1
            if self.recording:
                last = self.recording[-1]
                self.recording[-1] = dataclasses.replace(
                    last,
                    x_post=self._kf.x.copy(),
                    P_post=self._kf.P.copy(),
                    context=self.context(),
                    restart=True,
                )
            # As for a fresh start, a row with missing inputs stays flagged as a dropout.
            status = EstimateStatus.RESTARTED if measurement.complete else EstimateStatus.DROPOUT
            return dataclasses.replace(reference, status=status)
        return estimate

    def _take_map(self, x: np.ndarray, P: np.ndarray) -> None:
        """Replace this filter's map (head and nodes) by the twin's ``x``, ``P``; a learned
        speed scale, which the twin has not, is kept, uncorrelated with the new map."""
        kf = self._kf
        if kf is None:
            return
        n = self.map_dim
        if self.dim == n:
            kf.x, kf.P = x.copy(), P.copy()
            return
        scale, var = float(kf.x[n, 0]), float(kf.P[n, n])
        kf.x = np.vstack([x, [[scale]]])
        kf.P = np.zeros((self.dim, self.dim))
        kf.P[:n, :n] = P
        kf.P[n, n] = var

    def _mirrored(self, est: PairEstimate, ref: PairEstimate, ref_alpha: float) -> bool:
        """Whether this filter's estimate ``est`` shows the mirror signature against the
        pitch-only twin's ``ref`` (pitch ``ref_alpha`` [rad]) on either wheel: outside the
        twin's ``guard_sigmas`` interval *and* on the other side of the pitch, where the twin
        is sure of the side (its relative angle beyond one of its σ). A disagreement without
        the sign flip is the twin's own, larger, error, not a lock-in."""
        k = self.guard_sigmas
        for gamma, gamma_ref, sd in (
            (est.gamma_front, ref.gamma_front, ref.gamma_front_std),
            (est.gamma_rear, ref.gamma_rear, ref.gamma_rear_std),
        ):
            rel, rel_ref = gamma - self._alpha, gamma_ref - ref_alpha
            if abs(gamma - gamma_ref) > k * sd and rel * rel_ref < 0 and abs(rel_ref) > sd:
                return True
        return False

    def update(self, kf: ExtendedKalmanFilter, m: PairMeasurement) -> EstimateStatus:
        x = kf.x
        geo = self.geometry(x)
        self._alpha = geo.alpha
        self._last, self._x_prior = geo, x.copy()
        stack = self._stack
        stack.clear()
        v1 = float(x[_V, 0])
        vj = self._linearisation_speed(v1)
        b1, b2 = geo.gamma_rear - geo.alpha, geo.gamma_front - geo.alpha
        c1, s1, c2, s2 = math.cos(b1), math.sin(b1), math.cos(b2), math.sin(b2)
        sv2 = self.noise.speed_std**2
        if not math.isnan(m.pitch):
            stack.add(geo.d_alpha, m.pitch, geo.alpha, self.noise.pitch_std**2, Sensor.PITCH)
        if not math.isnan(m.v_rear):
            stack.direct(_V, m.v_rear, v1, sv2, Sensor.V_REAR)
        if abs(c2) > _MIN_COS:
            d_b1 = geo.d_gamma_rear - geo.d_alpha
            d_b2 = geo.d_gamma_front - geo.d_alpha
            if self.front_speed and not math.isnan(m.v_front):
                # Rigidity, Eq. (1): v2 = v1 cos(γ1 − α) / cos(γ2 − α).
                row = (-vj * s1 / c2) * d_b1 + (vj * c1 * s2 / c2**2) * d_b2
                row[_V] += c1 / c2
                front = v1 * c1 / c2
                if self.dim > self.map_dim:  # the reading is the front speed times e^b
                    scale = check_log_scale(float(x[self.map_dim, 0]), self.name)
                    row *= scale
                    row[self.map_dim] = scale * front
                    front *= scale
                var = sv2 * self._sign_inflation(kf.P, geo)
                stack.add(row, m.v_front, front, var, Sensor.V_FRONT, noise=sv2)
            if m.has_pitch_rate and self.noise.pitch_rate_std is not None:
                # Eq. (2) with Eq. (1): α̇ = v1 sin(γ2 − γ1) / (l cos(γ2 − α)).
                l = self.wheelbase
                d = geo.gamma_front - geo.gamma_rear
                sd, cd = math.sin(d), math.cos(d)
                row = (vj * cd / (l * c2)) * (d_b2 - d_b1) + (vj * sd * s2 / (l * c2**2)) * d_b2
                row[_V] += sd / (l * c2)
                rate = v1 * sd / (l * c2)
                gyro_var = self.noise.pitch_rate_std**2
                stack.add(row, m.pitch_rate, rate, self._rate_var, Sensor.PITCH_RATE, gyro_var)
        rejected = self.gate.update(m.t, ((stack, kf),))
        self._left_out = rejected
        return step_status(m, rejected, self.stops.both_stopped)

    def has_speed(self, measurement: PairMeasurement) -> bool:
        """As :meth:`KalmanPairEstimator.has_speed`; the pitch-only twin reads only the rear."""
        if self.front_speed:
            return super().has_speed(measurement)
        return not math.isnan(measurement.v_rear)

    def _linearisation_speed(self, v: float) -> float:
        """The rear speed [m/s] the Jacobians are taken at: ``v``, or 0 where the rear wheel
        stands still (:attr:`stops`; a stopped wheel's estimated speed is noise)."""
        return 0.0 if self.stops.stopped(0) else v

    def _sign_inflation(self, P: np.ndarray, geo: Geometry) -> float:
        """Factor on the front-speed variance while a relative angle's sign is uncertain.

        Eq. (1) sees the relative angles ``γ − α`` only through their cosines, so it cannot tell
        an angle from its mirror image; linearised about an estimate of the wrong sign it pulls
        the map further onto the mirrored terrain. While ``|γ − α|`` is within a few standard
        deviations of zero, the measurement is weakened by ``1 + sign_gate · σ² / (γ − α)²`` per
        wheel, leaving the sign to the pitch.
        """
        inflate = 1.0
        for d_g, g in ((geo.d_gamma_rear, geo.gamma_rear), (geo.d_gamma_front, geo.gamma_front)):
            d = d_g - geo.d_alpha
            rel = g - geo.alpha
            inflate += self.sign_gate * float(d @ P @ d) / (rel * rel + 1e-12)
        return min(inflate, 1e6)

    def report(self, x: np.ndarray, P: np.ndarray, status: EstimateStatus) -> PairEstimate:
        """The estimate after an update, with the angles linearised about the prior as in the
        update itself (``γ⁺ ≈ γ⁻ + ∂γ/∂x (x⁺ − x⁻)``): first order in the correction (its error
        is O(|x⁺ − x⁻|²), at most 0.03° on the benchmark), and one Newton solve per step
        cheaper. Smoothing uses the exact :meth:`angles`."""
        geo = self._last
        dx = (x - self._x_prior)[:, 0]
        g1, g2 = geo.d_gamma_rear, geo.d_gamma_front
        self._alpha = geo.alpha + float(geo.d_alpha @ dx)
        return PairEstimate(
            geo.gamma_rear + float(g1 @ dx),
            geo.gamma_front + float(g2 @ dx),
            math.sqrt(max(float(g1 @ P @ g1), 0.0)),
            math.sqrt(max(float(g2 @ P @ g2), 0.0)),
            status,
        )

    def context(self) -> tuple[int, float]:
        """The window position and the last pitch (Newton's starting point)."""
        return self._first, self._alpha

    def angles(
        self, x: np.ndarray, P: np.ndarray, context: object = None
    ) -> tuple[float, float, float, float]:
        if context is not None:
            self._first, self._alpha = context  # type: ignore[misc]
        geo = self.geometry(x)
        self._alpha = geo.alpha
        self._last = geo
        g1, g2 = geo.d_gamma_rear, geo.d_gamma_front
        return (
            geo.gamma_rear,
            geo.gamma_front,
            math.sqrt(max(float(g1 @ P @ g1), 0.0)),
            math.sqrt(max(float(g2 @ P @ g2), 0.0)),
        )
