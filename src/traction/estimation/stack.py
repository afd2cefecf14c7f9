"""The rows of one stacked EKF update, and what the filters record of each step.

A :class:`MeasurementStack` holds the measurement rows one filterpy update takes (raw sensor
readings, tagged by :class:`Sensor`, and pseudo-measurements); :class:`KalmanStep` is what a
recording filter keeps of a step for the RTS smoother, its transition matrix kept as a
:class:`SparseMatrix`.
"""

from __future__ import annotations

import math
from collections.abc import Collection
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..errors import ConfigError, NumericalError
from .budget import reading_weakening

__all__ = [
    "KalmanStep",
    "MeasurementStack",
    "Sensor",
    "SparseMatrix",
    "reading_weakening",
]
# reading_weakening lives in budget.py since session 31; it stays importable from here.


class Sensor(IntEnum):
    """The raw sensor readings of a pair measurement: the rows an :class:`OutlierGate` may
    leave out (pseudo-measurements are never gated)."""

    PITCH = 0
    V_REAR = 1
    V_FRONT = 2
    PITCH_RATE = 3


@dataclass(frozen=True)
class SparseMatrix:
    """A square matrix kept as its nonzero entries: a recorded transition matrix, which is
    mostly zeros (ekf-map's 26 × 26 F has about 35 nonzeros), costs a tenth of its dense size.
    :meth:`dense` gives back exactly the matrix it was made from.

    Attributes:
        size: Number of rows (and columns).
        index: Flat (row-major) indices of the nonzero entries.
        values: The nonzero entries.
    """

    size: int
    index: np.ndarray
    values: np.ndarray

    @classmethod
    def of(cls, matrix: np.ndarray) -> SparseMatrix:
        """The nonzero entries of a square ``matrix``."""
        flat = np.asarray(matrix, dtype=float).ravel()
        index = np.flatnonzero(flat)
        return cls(matrix.shape[0], index, flat[index])

    def dense(self) -> np.ndarray:
        """The matrix, as a new array."""
        out = np.zeros(self.size * self.size)
        out[self.index] = self.values
        return out.reshape(self.size, self.size)


@dataclass(frozen=True)
class KalmanStep:
    """What the filter did at one step (for smoothing).

    Attributes:
        transition: Transition matrix from the previous step (identity when no time passed),
            kept sparse; :attr:`F` is the matrix itself.
        x_prior: State after the prediction, shape (n, 1).
        P_prior: Covariance after the prediction.
        x_post: State after the update.
        P_post: Covariance after the update.
        context: What else the estimator needs to read angles off this step's state (see
            :meth:`KalmanPairEstimator.angles`); None for most estimators.
        restart: Whether the filter was restarted at this step (its posterior does not follow
            from the previous step by ``F``): smoothing does not cross it.
    """

    transition: SparseMatrix
    x_prior: np.ndarray
    P_prior: np.ndarray
    x_post: np.ndarray
    P_post: np.ndarray
    context: object = None
    restart: bool = False

    @classmethod
    def of(
        cls,
        F: np.ndarray,
        x_prior: np.ndarray,
        P_prior: np.ndarray,
        x_post: np.ndarray,
        P_post: np.ndarray,
        context: object = None,
    ) -> KalmanStep:
        """A step with the dense transition matrix ``F`` (stored sparse)."""
        return cls(SparseMatrix.of(F), x_prior, P_prior, x_post, P_post, context)

    @property
    def F(self) -> np.ndarray:  # noqa: N802 (the usual symbol)
        """Transition matrix from the previous step (a new dense array)."""
        return self.transition.dense()


class MeasurementStack:
    """Rows of one stacked EKF update: ``z ≈ h(x) + v`` linearised as ``H``, with variances ``R``.

    Reused from step to step (call :meth:`clear` first) so that the per-step cost stays small.

    Args:
        dim_x: State dimension.
        max_rows: Most rows one update may hold.
    """

    def __init__(self, dim_x: int, max_rows: int = 16) -> None:
        self.dim_x = dim_x
        self._H = np.zeros((max_rows, dim_x))
        self._n = 0
        self._pending = False  # next_row() handed out row n, not pushed yet
        self.z: list[float] = []
        self.hx: list[float] = []
        self.var: list[float] = []
        #: Per row: the :class:`Sensor` it reads, or -1 for a pseudo-measurement.
        self.sensor: list[int] = []
        #: Per row: the variance of the sensor's own noise (``var`` unless the row's R is
        #: inflated beyond it), for the outlier gate's tests against the sensor's own readings.
        self.noise: list[float] = []
        self._index: list[int] = []  # per row: the state index of a direct row, else -1

    def __len__(self) -> int:
        return self._n

    def clear(self) -> None:
        """Remove every row."""
        self._H[: self._n + self._pending] = 0.0
        self._n = 0
        self._pending = False
        self.z.clear()
        self.hx.clear()
        self.var.clear()
        self.sensor.clear()
        self.noise.clear()
        self._index.clear()

    def _fresh_row(self) -> np.ndarray:
        """Row ``n``, all zeros (rows past ``n`` are kept zero, but one that :meth:`next_row`
        handed out and nobody pushed is zeroed again here)."""
        if self._n >= self._H.shape[0]:
            raise ConfigError(
                f"a measurement stack of {self._H.shape[0]} rows is full: create it with a "
                "larger max_rows"
            )
        row = self._H[self._n]
        if self._pending:
            row[:] = 0.0
            self._pending = False
        return row

    def _append(
        self,
        z: float,
        hx: float,
        var: float,
        sensor: Sensor | None,
        noise: float | None,
        index: int = -1,
    ) -> None:
        self._n += 1
        self.z.append(z)
        self.hx.append(hx)
        self.var.append(var)
        self.sensor.append(-1 if sensor is None else int(sensor))
        self._index.append(index)
        self.noise.append(var if noise is None else noise)

    def add(
        self,
        row: np.ndarray,
        z: float,
        hx: float,
        var: float,
        sensor: Sensor | None = None,
        noise: float | None = None,
    ) -> None:
        """Add one scalar measurement with Jacobian ``row``, value ``z``, prediction ``hx`` and
        variance ``var``; ``sensor`` names the raw reading it is (None for a
        pseudo-measurement), ``noise`` the variance of that sensor's own noise where ``var``
        is inflated beyond it (None: ``var``)."""
        self._fresh_row()[:] = row
        self._append(z, hx, var, sensor, noise)

    def next_row(self) -> np.ndarray:
        """The (zeroed) Jacobian row the next :meth:`push` will add, to fill in place."""
        row = self._fresh_row()
        self._pending = True
        return row

    def push(
        self,
        z: float,
        hx: float,
        var: float,
        sensor: Sensor | None = None,
        noise: float | None = None,
    ) -> None:
        """Add the row filled through :meth:`next_row`, with value ``z`` and prediction ``hx``
        (``var``, ``sensor`` and ``noise`` as for :meth:`add`)."""
        self._pending = False
        self._append(z, hx, var, sensor, noise)

    def direct(
        self,
        index: int,
        z: float,
        hx: float,
        var: float,
        sensor: Sensor | None = None,
        noise: float | None = None,
    ) -> None:
        """Add a direct measurement of state component ``index`` (currently ``hx``; ``var``,
        ``sensor`` and ``noise`` as for :meth:`add`)."""
        self._fresh_row()[index] = 1.0
        self._append(z, hx, var, sensor, noise, index)

    def innovation_ratios(self, P: np.ndarray) -> dict[int, float]:
        """Squared normalised innovation ``y² / S`` of every sensor row, by :class:`Sensor`,
        for a prior covariance ``P`` (each row on its own: ``S = h P hᵀ + R``; the largest
        where one sensor has several rows)."""
        out: dict[int, float] = {}
        for i, sensor in enumerate(self.sensor):
            if sensor < 0:
                continue
            j = self._index[i]
            if j >= 0:
                spread = P.item(j, j)
            else:
                h = self._H[i]
                spread = float(h @ P @ h)
            y = self.z[i] - self.hx[i]
            # A reading past 1e150 (a corrupt 1e308 wheel rate) is off the scale: inf, without
            # numpy's overflow warning on the terminal (NaN stays NaN).
            ratio = math.inf if abs(y) >= 1e150 else y * y / (spread + self.var[i])
            out[sensor] = max(ratio, out.get(sensor, ratio))
        return out

    def readings(self) -> dict[int, tuple[float, float]]:
        """The raw reading and the variance of the sensor's own noise of every sensor row, by
        :class:`Sensor` (the first row where one sensor has several). Not the row's ``R``: a
        filter may inflate that (``ekf-map`` does for the front speed while a sign is
        uncertain), and a reading's test against the sensor's own recent readings must not
        widen with it."""
        out: dict[int, tuple[float, float]] = {}
        for i, sensor in enumerate(self.sensor):
            if sensor >= 0 and sensor not in out:
                out[sensor] = (self.z[i], self.noise[i])
        return out

    def drop(self, sensors: Collection[int]) -> None:
        """Remove the rows of these :class:`Sensor` readings."""
        if not sensors:
            return
        keep = [i for i, sensor in enumerate(self.sensor) if sensor not in sensors]
        if len(keep) == self._n:
            return
        n = len(keep)
        self._H[:n] = self._H[keep]
        self._H[n : self._n + self._pending] = 0.0
        self._pending = False
        self.z[:] = [self.z[i] for i in keep]
        self.hx[:] = [self.hx[i] for i in keep]
        self.var[:] = [self.var[i] for i in keep]
        self.sensor[:] = [self.sensor[i] for i in keep]
        self.noise[:] = [self.noise[i] for i in keep]
        self._index[:] = [self._index[i] for i in keep]
        self._n = n

    def apply(self, kf: ExtendedKalmanFilter) -> None:
        """Run one filterpy update with the stacked rows (no-op when empty)."""
        if not self._n:
            return
        H = self._H[: self._n].copy()
        hx = np.array(self.hx).reshape(-1, 1)
        try:
            kf.update(
                np.array(self.z).reshape(-1, 1), lambda _x: H, lambda _x: hx, R=np.diag(self.var)
            )
        except (ValueError, np.linalg.LinAlgError) as exc:  # inf/NaN or a singular S
            raise NumericalError(
                f"the Kalman update failed ({exc}): the filter has diverged; check the noise "
                "settings against the log and the estimator's tuning"
            ) from exc
