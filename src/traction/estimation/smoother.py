"""Offline Rauch–Tung–Striebel smoothing of a Kalman pair estimator's run.

The forward pass is the estimator itself (with recording on); the backward pass combines each
step's posterior with the smoothed next step:

    C_k = P_k Fᵀ_{k+1} (P⁻_{k+1})⁻¹
    x̂ˢ_k = x̂_k + C_k (x̂ˢ_{k+1} − x̂⁻_{k+1}),   Pˢ_k = P_k + C_k (Pˢ_{k+1} − P⁻_{k+1}) C_kᵀ

Using the whole log, future included, it bounds what an online filter with the same model can
reach. For the terrain-memory EKF the remembered angles enter as measurements, so the smoother
treats them as such (an approximation: they are not independent of the state).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..errors import ConfigError, NumericalError
from .base import PairEstimator, Progress, with_progress
from .kalman import KalmanPairEstimator, plausible
from .log import PairEstimates, PairLog
from .stack import KalmanStep

__all__ = ["rts_smooth", "smooth_steps"]


def smooth_steps(steps: list[KalmanStep]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Backward RTS pass over recorded steps; returns smoothed states and covariances."""
    n = len(steps)
    xs: list[np.ndarray] = [np.empty(0)] * n
    Ps: list[np.ndarray] = [np.empty(0)] * n
    for k, x, P in _backward(steps, consume=False):
        xs[k], Ps[k] = x, P
    return xs, Ps


def _backward(
    steps: list[KalmanStep], *, consume: bool
) -> Iterator[tuple[int, np.ndarray, np.ndarray]]:
    """The RTS backward pass: ``(k, x̂ˢ_k, Pˢ_k)`` for k from the last step down to 0, keeping
    only the latest smoothed step. With ``consume``, each step is removed from ``steps`` once
    the pass no longer needs it (a long log's recording is then freed as the pass goes)."""
    n = len(steps)
    if n == 0:
        return
    x_next, P_next = steps[-1].x_post, steps[-1].P_post
    yield n - 1, x_next, P_next
    for k in range(n - 2, -1, -1):
        nxt = steps[k + 1]
        cur = steps[k]
        if nxt.restart:  # the filter restarted at k + 1: step k ends a segment
            x, P = cur.x_post, cur.P_post
        else:
            # Solve instead of inverting: C = P Fᵀ (P⁻)⁻¹  ⇔  P⁻ Cᵀ = F P.
            try:
                C = np.linalg.solve(nxt.P_prior, nxt.F @ cur.P_post).T
            except np.linalg.LinAlgError as exc:
                raise NumericalError(
                    f"RTS smoother: the prior covariance of step {k + 1} is singular ({exc}); "
                    "the filter's process noise must keep it positive definite"
                ) from exc
            x = cur.x_post + C @ (x_next - nxt.x_prior)
            P = cur.P_post + C @ (P_next - nxt.P_prior) @ C.T
        if consume:
            del steps[k + 1 :]
        x_next, P_next = x, P
        yield k, x, P


def rts_smooth(
    estimator: PairEstimator, log: PairLog, progress: Progress | None = None
) -> PairEstimates:
    """Run ``estimator`` forward over ``log`` and smooth it backward (``progress``: called
    with (rows done, rows) during the forward pass, which takes most of the time).

    A row whose smoothed contact angle or standard deviation would pass ±90° keeps the
    forward estimate (the backward pass linearises about the forward states, which on a log
    no rigid pair can produce may be far off).

    Raises:
        ConfigError: if the estimator is not a Kalman filter (``kinematic`` and ``flat`` have no
            model to smooth with).
        NumericalError: where the forward run never got going
            (:meth:`~traction.estimation.kalman.KalmanPairEstimator.check_run`).
    """
    if not isinstance(estimator, KalmanPairEstimator):
        raise ConfigError(
            f"--smooth needs a Kalman-filter estimator (ekf, ekf-map or ekf-paper); "
            f"{estimator.name or type(estimator).__name__!r} has no model to smooth with"
        )
    was_recording = estimator.recording is not None
    estimator.record(True)
    # Map every recorded step to its row. A fresh start (a time gap, a diverged state, see
    # KalmanPairEstimator.step) replaces the recording, so each stretch between fresh starts
    # is a segment of its own, smoothed on its own; rows without a step (before the filter
    # starts) keep the forward estimate.
    segments: list[tuple[list[KalmanStep], list[tuple[int, int]]]] = []
    rows: list[tuple[int, int]] = []  # (row, step index) of the current segment
    estimates = []
    try:
        estimator.reset()
        for k, m in enumerate(with_progress(log.measurements(), progress, len(log))):
            before = estimator.recording
            fresh = estimator.fresh_starts
            estimates.append(estimator.step(m))
            if estimator.fresh_starts != fresh and before is not None:
                if rows:
                    segments.append((before[: rows[-1][1] + 1], rows))
                rows = []
            current = estimator.recording or []
            if current and (not rows or len(current) > rows[-1][1] + 1):
                rows.append((k, len(current) - 1))
        if rows:
            segments.append((list(estimator.recording or []), rows))
    finally:
        estimator.record(was_recording)
    estimator.check_run()
    forward = PairEstimates.from_steps(np.asarray(log.t, float), estimates)
    gr, gf = forward.gamma_rear.copy(), forward.gamma_front.copy()
    sr, sf = forward.gamma_rear_std.copy(), forward.gamma_front_std.copy()
    # Smooth the segments last first, each freed as the pass goes (a long log's recording is
    # the bulk of the memory used).
    while segments:
        steps, mapping = segments.pop()
        row_of = {i: row for row, i in mapping}
        for i, x, P in _backward(steps, consume=True):
            row = row_of.get(i)
            if row is not None:
                angles = estimator.angles(x, P, steps[i].context)
                # Where the backward pass runs off past ±90° (its linearisation about the
                # forward states fails, on logs no rigid pair can produce, e.g. a front speed
                # of 1.5x the rear's throughout), the row keeps the forward estimate.
                if plausible(*angles):
                    gr[row], gf[row], sr[row], sf[row] = angles
    return PairEstimates(forward.t, gr, gf, sr, sf, forward.status)
