"""The pair-estimator interface: one small ABC that every two-wheel estimator implements."""

from __future__ import annotations

import abc
import math
from collections.abc import Callable, Iterable, Iterator
from typing import TypeVar

import numpy as np

from ..checks import is_finite_number, is_real_number
from ..errors import ConfigError, MeasurementError
from .log import PairEstimates, PairLog
from .types import PairEstimate, PairMeasurement, SensorNoise

__all__ = [
    "PairEstimator",
    "Progress",
    "check_time_stamp",
    "check_wheelbase",
    "is_real_number",
    "with_progress",
]

Progress = Callable[[int, int], None]
"""A progress callback, called with (rows done, rows in all)."""

PROGRESS_ROWS = 1000
"""Rows between two progress reports of a run over a log."""

_T = TypeVar("_T")


def with_progress(
    rows: Iterable[_T],
    progress: Progress | None,
    total: int,
    done: int = 0,
) -> Iterator[_T]:
    """Yield ``rows``, calling ``progress(done + k, total)`` every :data:`PROGRESS_ROWS` rows
    and after the last (``done``: rows finished before these, for a run of several passes)."""
    if progress is None:
        yield from rows
        return
    k = 0
    for k, row in enumerate(rows, 1):
        yield row
        if k % PROGRESS_ROWS == 0:
            progress(done + k, total)
    if k == 0 or k % PROGRESS_ROWS:
        progress(done + k, total)


def check_time_stamp(previous: float, t: float) -> None:
    """Raise :class:`MeasurementError` unless ``t`` [s] is finite and not before ``previous``
    (NaN before the first step)."""
    if not math.isfinite(t) or t < previous:
        raise MeasurementError(
            f"time stamps must be finite and non-decreasing; got t={t!r} after t={previous!r} "
            "(sort the log by time, drop rows without a time)"
        )


def check_wheelbase(wheelbase: object) -> None:
    """Raise :class:`~traction.errors.ConfigError` unless ``wheelbase`` is a length > 0 in
    [m] (for a subclass that uses it before ``super().__init__``)."""
    if not (is_finite_number(wheelbase) and wheelbase > 0):  # type: ignore[operator]
        raise ConfigError(f"wheelbase must be a positive length in [m], got {wheelbase!r}")


class PairEstimator(abc.ABC):
    """Estimates the contact angles of a planar wheel pair from a stream of measurements.

    Subclasses implement :meth:`reset` and :meth:`step`. ``step`` must accept measurements holding
    NaN (a dropout): it predicts through them, reports ``EstimateStatus.DROPOUT`` and never returns
    NaN. (The built-in estimators read their measurements through
    :func:`~traction.estimation.types.usable_readings`, so that an infinite reading or a pitch
    past ±π is missing too.) Time steps are taken from the measurements' time stamps, so
    irregular logs work; an estimator that uses them raises
    :class:`~traction.errors.MeasurementError` on a stamp that is not finite or goes back (see
    :func:`check_time_stamp`).

    Subclasses that take tuning arguments store them before calling ``super().__init__``, which
    calls :meth:`reset`.

    Args:
        wheelbase: Wheel-centre distance l in [m].
        noise: Sensor noise the estimator should assume (its R).
    """

    #: Registry name of the estimator, set by each subclass.
    name: str = ""

    def __init__(self, wheelbase: float, noise: SensorNoise) -> None:
        check_wheelbase(wheelbase)
        if not isinstance(noise, SensorNoise):
            raise ConfigError(f"noise must be a SensorNoise, got {type(noise).__name__}")
        self.wheelbase = float(wheelbase)
        self.noise = noise
        #: Set here, so that the commands can tell a plugin built without this __init__.
        self.base_initialised = True
        self.reset()

    @abc.abstractmethod
    def reset(self) -> None:
        """Forget everything: the next :meth:`step` starts a new run."""

    @abc.abstractmethod
    def step(self, measurement: PairMeasurement) -> PairEstimate:
        """Consume one measurement and return the current estimate."""

    def run(self, log: PairLog, progress: Progress | None = None) -> PairEstimates:
        """Reset, then run over a whole log (``progress``: called with (rows done, rows))."""
        self.reset()
        steps = [self.step(m) for m in with_progress(log.measurements(), progress, len(log))]
        return PairEstimates.from_steps(np.asarray(log.t, float), steps)
