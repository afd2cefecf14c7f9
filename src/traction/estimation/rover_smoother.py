"""Offline smoothing of a six-wheel chain estimator's run over a rover log.

Each side's bogie pair is smoothed with the RTS smoother of its pair filter
(:func:`~traction.estimation.smoother.rts_smooth`): the pair's inputs (its pitch, the two
wheel-centre speeds and its pitch rate) come from the sensors and the chain's rate fits only,
never from the pair's own output, so a first forward pass records them (answering the chain
with the flat-ground guess: that pass's estimates are thrown away, so the pair filter need not
run in it) and the smoother runs on them afterwards. A second forward pass then runs the
chain again with the smoothed middle and front angles in place of the filtered ones, so that
the rear wheel's direction and its terrain memory (the ground the middle wheel crossed) are
built on them. The rear wheel's own
filter stays causal: it is a scalar filter on top of the pair, with no model to smooth.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError, EstimatorError
from .base import PairEstimator, Progress
from .chain import ChainEstimator
from .estimator import Estimator
from .kalman import UNKNOWN_ANGLE_STD, KalmanPairEstimator
from .log import PairEstimates, PairLog
from .rover_log import RoverEstimates, RoverLog, run_rover_estimator
from .smoother import rts_smooth
from .types import EstimateStatus, PairEstimate, PairMeasurement

__all__ = ["check_smoothable", "rts_smooth_rover"]


class _Recorder(PairEstimator):
    """A pair estimator that keeps every measurement it is given and answers with the
    flat-ground guess (γ = the pair's pitch, σ unknown): it stands in for ``inner`` in a pass
    whose estimates are not used."""

    def __init__(self, inner: PairEstimator) -> None:
        self.inner = inner
        self.seen: list[PairMeasurement] = []
        super().__init__(inner.wheelbase, inner.noise)

    def reset(self) -> None:
        self.inner.reset()
        self.seen = []

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        self.seen.append(measurement)
        p = 0.0 if math.isnan(measurement.pitch) else measurement.pitch
        return PairEstimate(p, p, UNKNOWN_ANGLE_STD, UNKNOWN_ANGLE_STD, EstimateStatus.OK)

    def __getattr__(self, name: str) -> object:
        """Everything else is the wrapped filter's (its gate, counters, recording)."""
        if name == "inner":  # not set yet: no recursion
            raise AttributeError(name)
        return getattr(self.inner, name)

    def pair_log(self) -> PairLog:
        """The recorded measurements as a pair log."""
        rate = np.array([m.pitch_rate for m in self.seen], dtype=float)
        return PairLog(
            t=np.array([m.t for m in self.seen], dtype=float),
            pitch=np.array([m.pitch for m in self.seen], dtype=float),
            v_rear=np.array([m.v_rear for m in self.seen], dtype=float),
            v_front=np.array([m.v_front for m in self.seen], dtype=float),
            pitch_rate=None if np.all(np.isnan(rate)) else rate,
        )


class _Replay(PairEstimator):
    """A pair estimator that returns precomputed estimates, one per step, in order, for the
    very measurements they were made from (``expected``)."""

    def __init__(
        self, inner: PairEstimator, estimates: PairEstimates, expected: list[PairMeasurement]
    ) -> None:
        self.inner = inner
        self.estimates = estimates
        self.expected = expected
        super().__init__(inner.wheelbase, inner.noise)

    def __getattr__(self, name: str) -> object:
        """Everything else is the smoothed filter's."""
        if name == "inner":
            raise AttributeError(name)
        return getattr(self.inner, name)

    def reset(self) -> None:
        self._k = 0

    def step(self, measurement: PairMeasurement) -> PairEstimate:
        e, k = self.estimates, self._k
        if k >= e.t.size or not _same(self.expected[k], measurement):
            raise EstimatorError(
                "the smoothed bogie pair is out of step with the log: the chain fed its pair "
                "other measurements in the second pass than in the first (a chain whose pair "
                "inputs depend on the pair's own estimates cannot be smoothed this way)"
            )
        self._k += 1
        return PairEstimate(
            float(e.gamma_rear[k]),
            float(e.gamma_front[k]),
            float(e.gamma_rear_std[k]),
            float(e.gamma_front_std[k]),
            EstimateStatus(str(e.status[k])),
        )


def _same(a: PairMeasurement, b: PairMeasurement) -> bool:
    """Whether two measurements are equal, NaN equal to NaN."""
    return all(
        x == y or (math.isnan(x) and math.isnan(y))
        for x, y in (
            (a.t, b.t),
            (a.pitch, b.pitch),
            (a.v_rear, b.v_rear),
            (a.v_front, b.v_front),
            (a.pitch_rate, b.pitch_rate),
        )
    )


def check_smoothable(estimator: object, name: str = "") -> ChainEstimator:
    """``estimator``, checked to be what :func:`rts_smooth_rover` can smooth (``name``: what
    the user called it, for the message).

    Raises:
        ConfigError: if the estimator is not a six-wheel chain of Kalman pair filters
            (``ekf``, ``ekf-map``, ``ekf-paper``; ``kinematic`` and ``flat`` have no model to
            smooth with).
    """
    if not isinstance(estimator, ChainEstimator):
        raise ConfigError(
            f"--smooth needs a six-wheel chain estimator (ekf, ekf-map or ekf-paper); "
            f"{name or type(estimator).__name__!r} has no model to smooth with"
        )
    others = [s.pair for s in estimator.sides if not isinstance(s.pair, KalmanPairEstimator)]
    if others or not estimator.sides:
        what = (
            repr(getattr(others[0], "name", "") or type(others[0]).__name__)
            if others
            else "a chain without sides"
        )
        raise ConfigError(
            f"--smooth needs Kalman-filter bogie pairs (ekf, ekf-map or ekf-paper); {what} has "
            "no model to smooth with"
        )
    return estimator


def rts_smooth_rover(
    estimator: Estimator, log: RoverLog, progress: Progress | None = None
) -> RoverEstimates:
    """Run ``estimator`` over ``log`` with its bogie pairs RTS-smoothed (see the module
    docstring): the middle and front wheels smoothed, the rear wheels filtered forward on the
    smoothed middle wheels. ``estimator`` is reset afterwards (its pairs' recording off).
    ``progress`` is called with (rows done, rows in all), the log counted twice (two passes).

    Raises:
        ConfigError: if the estimator is not a six-wheel chain of Kalman pair filters
            (``ekf``, ``ekf-map``, ``ekf-paper``; ``kinematic`` and ``flat`` have no model to
            smooth with).
    """
    chain = check_smoothable(estimator)
    pairs = [side.pair for side in chain.sides]
    try:
        recorders = [_Recorder(p) for p in pairs]
        for side, recorder in zip(chain.sides, recorders, strict=True):
            side.pair = recorder
        total = 2 * len(log)
        run_rover_estimator(chain, log, progress, 0, total)
        for side, pair, recorder in zip(chain.sides, pairs, recorders, strict=True):
            side.pair = _Replay(pair, rts_smooth(pair, recorder.pair_log()), recorder.seen)
        return run_rover_estimator(chain, log, progress, len(log), total)
    finally:
        for side, pair in zip(chain.sides, pairs, strict=True):
            side.pair = pair
        chain.reset()
