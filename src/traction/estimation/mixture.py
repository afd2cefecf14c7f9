"""The sign mixture of :class:`~traction.estimation.ekf.ContactEKF`: a two-component Gaussian
sum of EKFs, split along one wheel's relative angle while its sign is uncertain.

Eq. (1) sees a relative angle ``θ = γ − α`` only through its cosine, so near ``θ = 0`` the
posterior has two modes, ``±|θ|``. The filter then runs one EKF per mode (:func:`split`),
weighs each by its measurement likelihood (:func:`weigh`), drops the improbable one and
merges the two once they agree (:func:`merge`); :func:`moments` gives the mixture's mean and
covariance. The functions here hold the arithmetic; when to split, and on which wheel, is the
filter's decision (see its module docstring).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from ..errors import NumericalError
from .kalman import PropagatedEKF
from .stack import KalmanStep

__all__ = ["Hypothesis", "merge", "moments", "normalise", "relative_angle", "split", "weigh"]

_LOG_2PI = math.log(2.0 * math.pi)


@dataclass
class Hypothesis:
    """One component of the sign mixture.

    Attributes:
        kf: Its filter.
        log_weight: The log of its weight (the weights of a mixture sum to one after
            :func:`normalise`).
        steps: Its recorded steps for the RTS smoother (None when not recording).
    """

    kf: ExtendedKalmanFilter
    log_weight: float
    steps: list[KalmanStep] | None


def relative_angle(kf: ExtendedKalmanFilter, g: int, a: int) -> tuple[float, float]:
    """``θ̂ = γ̂ − α̂`` [rad] of the wheel whose angle is state ``g`` (the pitch is state
    ``a``), and its standard deviation [rad]."""
    x, P = kf.x, kf.P
    var = float(P[g, g] + P[a, a] - 2.0 * P[g, a])
    return float(x[g, 0] - x[a, 0]), math.sqrt(max(var, 1e-18))


def split(h: Hypothesis, g: int, a: int, delta: float) -> list[Hypothesis]:
    """Two moment-preserving halves of ``h`` along the relative angle of state ``g`` (the
    pitch is state ``a``): means ``±δσ``, variance ``(1 − δ²)σ²`` for ``delta`` δ in (0, 1),
    each with half the weight. The first half keeps ``h``'s recorded steps, the second a copy."""
    kf = h.kf
    Ph = kf.P[:, g] - kf.P[:, a]
    var = max(float(Ph[g] - Ph[a]), 1e-18)
    shift = (delta / math.sqrt(var)) * Ph.reshape(-1, 1)
    P = kf.P - (delta * delta / var) * np.outer(Ph, Ph)
    halves = []
    for sign in (1.0, -1.0):
        child = PropagatedEKF(kf.dim_x, kf.dim_z)
        child.x, child.P = kf.x + sign * shift, P.copy()
        steps = None if h.steps is None else (h.steps if sign > 0 else list(h.steps))
        halves.append(Hypothesis(child, h.log_weight - math.log(2.0), steps))
    return halves


def weigh(h: Hypothesis, rows: int, name: str) -> None:
    """Multiply ``h``'s weight by the likelihood of the update its filter just ran with
    ``rows`` measurement rows (from filterpy's innovation ``y`` and its covariance ``S``).

    Raises:
        NumericalError: where ``S`` is not positive definite (the filter ``name`` diverged).
    """
    kf = h.kf
    sign, logdet = np.linalg.slogdet(kf.S)
    if sign <= 0:
        raise NumericalError(
            f"{name}: an innovation covariance is not positive definite; the filter has "
            "diverged (check the noise settings against the log)"
        )
    maha = float((kf.y.T @ kf.SI @ kf.y).item())
    h.log_weight -= 0.5 * (maha + logdet + rows * _LOG_2PI)


def moments(hs: list[Hypothesis]) -> tuple[np.ndarray, np.ndarray]:
    """Mean (flat) and covariance of the mixture (weights summing to one)."""
    w = [math.exp(h.log_weight) for h in hs]
    x = sum(wi * h.kf.x[:, 0] for wi, h in zip(w, hs, strict=True))
    P = sum(
        wi * (h.kf.P + np.outer(h.kf.x[:, 0] - x, h.kf.x[:, 0] - x))
        for wi, h in zip(w, hs, strict=True)
    )
    return np.asarray(x), np.asarray(P)


def normalise(hs: list[Hypothesis]) -> None:
    """Rescale the log weights so that the weights sum to one."""
    top = max(h.log_weight for h in hs)
    total = top + math.log(sum(math.exp(h.log_weight - top) for h in hs))
    for h in hs:
        h.log_weight -= total


def merge(hs: list[Hypothesis], g: int, a: int, sigmas: float) -> list[Hypothesis]:
    """The two components ``hs`` as one where their relative angles of state ``g`` (the pitch
    is state ``a``) have the same sign and lie closer than ``sigmas`` of the larger standard
    deviation: the more probable component takes the mixture's moments (and, recording, has
    its last step's posterior replaced by them); else ``hs`` unchanged."""
    (ta, sa), (tb, sb) = (relative_angle(h.kf, g, a) for h in hs)
    if not (ta * tb > 0 and abs(ta - tb) < sigmas * max(sa, sb)):
        return hs
    normalise(hs)
    x, P = moments(hs)
    keep = max(hs, key=lambda h: h.log_weight)
    keep.kf.x, keep.kf.P, keep.log_weight = x.reshape(-1, 1), P, 0.0
    if keep.steps:
        last = keep.steps[-1]
        keep.steps[-1] = KalmanStep(
            last.transition, last.x_prior, last.P_prior, keep.kf.x.copy(), P.copy()
        )
    return [keep]
