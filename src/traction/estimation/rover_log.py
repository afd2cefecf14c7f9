"""Sensor logs of a whole rocker-bogie rover and the six-wheel estimates made from them.

The CSV format read by ``traction estimate-rover`` (angles in radians, rates in rad/s;
per-side columns end in ``_l`` / ``_r``, per-wheel ones in ``_lr`` left rear, ``_lm``, ``_lf``,
``_rr``, ``_rm``, ``_rf`` right front):

* required: ``t`` [s]; ``pitch`` (the body's, positive nose up); ``rocker_l``, ``rocker_r``
  (each rocker relative to the body, positive with its bogie end up); ``bogie_l``, ``bogie_r``
  (each bogie relative to its rocker, positive with its front wheel up); ``omega_lr`` …
  ``omega_rf`` (wheel encoder rates, positive driving forwards);
* optional: ``pitch_rate``, ``roll``, ``roll_rate``, ``rocker_rate_l``/``_r``,
  ``bogie_rate_l``/``_r`` (joint encoder rates, where the encoders give them);
* optional truth ``gamma_lr`` … ``gamma_rf``, the contact angles, for scoring only (an empty cell
  where a wheel is off the ground).

Empty cells and ``nan`` mark a dropout. A run folder of ``traction trial`` holds such a log,
``sensors.csv``, with its truth.
"""

from __future__ import annotations

import itertools
import math
import os
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray

from ..errors import EstimatorError, LogFormatError, MeasurementError
from .base import Progress, with_progress
from .estimator import Estimator
from .log import (
    REQUIRED_COLUMNS,
    atomic_write_lines,
    check_radians,
    read_csv_table,
    table_rows,
    white_noise_std,
)
from .rover_types import RoverEstimate, RoverMeasurement, RoverNoise

__all__ = [
    "ROVER_REQUIRED_COLUMNS",
    "SIDES",
    "WHEELS",
    "RoverEstimates",
    "RoverLog",
    "estimate_rover_noise",
    "read_rover_log_csv",
    "run_rover_estimator",
]

FloatArray = NDArray[np.float64]

#: Column suffixes of the six wheels, in the package's wheel order.
WHEELS = ("lr", "lm", "lf", "rr", "rm", "rf")
#: Column suffixes of the two sides.
SIDES = ("l", "r")


def _per(prefix: str, suffixes: tuple[str, ...]) -> tuple[str, ...]:
    return tuple(f"{prefix}_{s}" for s in suffixes)


#: (attribute of :class:`RoverLog`, its CSV columns); a single column is a 1-D array.
_LAYOUT: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "t": ("t",),
        "pitch": ("pitch",),
        "rocker_angles": _per("rocker", SIDES),
        "bogie_angles": _per("bogie", SIDES),
        "wheel_rates": _per("omega", WHEELS),
        "pitch_rate": ("pitch_rate",),
        "roll": ("roll",),
        "roll_rate": ("roll_rate",),
        "rocker_rates": _per("rocker_rate", SIDES),
        "bogie_rates": _per("bogie_rate", SIDES),
        "contact_angles": _per("gamma", WHEELS),
    }
)
_REQUIRED_FIELDS = ("t", "pitch", "rocker_angles", "bogie_angles", "wheel_rates")
ROVER_REQUIRED_COLUMNS = tuple(c for f in _REQUIRED_FIELDS for c in _LAYOUT[f])
_OPTIONAL_COLUMNS = tuple(
    c for f, cols in _LAYOUT.items() if f not in _REQUIRED_FIELDS for c in cols
)
_ANGLE_COLUMNS = (
    "pitch",
    "roll",
    *_LAYOUT["rocker_angles"],
    *_LAYOUT["bogie_angles"],
    *_LAYOUT["contact_angles"],
)
#: Wheel-rate noise floor of the estimate from a log, in [rad/s] (exact or quantised logs).
_WHEEL_RATE_FLOOR = 1e-4
_ANGLE_FLOOR = math.radians(0.01)


@dataclass(frozen=True)
class RoverLog:
    """A sensor log of a rocker-bogie rover, one entry per sample (NaN marks a dropout).

    Attributes:
        t: Time stamps in [s], strictly increasing, shape (n,).
        pitch: Body pitch in [rad], (n,).
        rocker_angles: Rocker encoders (left, right) relative to the body in [rad], (n, 2).
        bogie_angles: Bogie encoders (left, right) relative to the rockers in [rad], (n, 2).
        wheel_rates: Wheel encoder rates in [rad/s], (n, 6), in the package's wheel order.
        pitch_rate: Gyro pitch rate in [rad/s], (n,), or None without a gyro.
        roll: Body roll in [rad], (n,), or None.
        roll_rate: Gyro roll rate in [rad/s], (n,), or None.
        rocker_rates: Rocker encoder rates in [rad/s], (n, 2), or None.
        bogie_rates: Bogie encoder rates in [rad/s], (n, 2), or None.
        contact_angles: True contact angles in [rad], (n, 6), for scoring only, or None; NaN
            where a wheel is off the ground.
        skipped_lines: The file's lines read as rows with every cell empty (``,,,,``: no
            time stamp, so no sample of the log), skipped; empty for a log not from a file.
    """

    t: FloatArray
    pitch: FloatArray
    rocker_angles: FloatArray
    bogie_angles: FloatArray
    wheel_rates: FloatArray
    pitch_rate: FloatArray | None = None
    roll: FloatArray | None = None
    roll_rate: FloatArray | None = None
    rocker_rates: FloatArray | None = None
    bogie_rates: FloatArray | None = None
    contact_angles: FloatArray | None = None
    skipped_lines: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        t = np.asarray(self.t, dtype=float)
        if t.ndim != 1 or t.size == 0:
            raise MeasurementError(f"RoverLog.t must be a 1-D array of time stamps, got {t.shape}")
        if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
            raise MeasurementError(
                "RoverLog.t must be finite and strictly increasing [s]; sort the samples and "
                "drop those without a time stamp"
            )
        n = t.size
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None or f.name not in _LAYOUT:  # skipped_lines: not a column
                continue
            width = len(_LAYOUT[f.name])
            arr = np.asarray(value, dtype=float)
            shape = (n,) if width == 1 else (n, width)
            if arr.shape != shape:
                raise MeasurementError(
                    f"RoverLog.{f.name} must have shape {shape} (one row per time stamp), "
                    f"got {arr.shape}"
                )
            object.__setattr__(self, f.name, arr)

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def has_truth(self) -> bool:
        """Whether the true contact angles are present."""
        return self.contact_angles is not None

    @property
    def dropout(self) -> NDArray[np.bool_]:
        """Rows where the pitch, a joint encoder or a wheel encoder is NaN (the optional gyro
        and roll do not count)."""
        return (
            np.isnan(self.pitch)
            | np.any(np.isnan(self.rocker_angles), axis=1)
            | np.any(np.isnan(self.bogie_angles), axis=1)
            | np.any(np.isnan(self.wheel_rates), axis=1)
        )

    def measurements(self) -> Iterator[RoverMeasurement]:
        """The log as per-step measurements (without truth: an estimator must not see it)."""
        n = len(self)
        nan1, nan2 = np.full(n, math.nan), np.full((n, 2), math.nan)
        rate = self.pitch_rate if self.pitch_rate is not None else nan1
        roll = self.roll if self.roll is not None else nan1
        roll_rate = self.roll_rate if self.roll_rate is not None else nan1
        rocker_rates = self.rocker_rates if self.rocker_rates is not None else nan2
        bogie_rates = self.bogie_rates if self.bogie_rates is not None else nan2
        for i in range(n):
            yield RoverMeasurement(
                t=float(self.t[i]),
                body_pitch=float(self.pitch[i]),
                body_pitch_rate=float(rate[i]),
                rocker_angles=self.rocker_angles[i],
                bogie_angles=self.bogie_angles[i],
                wheel_rates=self.wheel_rates[i],
                rocker_rates=rocker_rates[i],
                bogie_rates=bogie_rates[i],
                body_roll=float(roll[i]),
                body_roll_rate=float(roll_rate[i]),
            )

    @classmethod
    def from_measurements(
        cls,
        measurements: Sequence[RoverMeasurement],
        contact_angles: FloatArray | None = None,
    ) -> RoverLog:
        """A log of these measurements; optional channels none of them holds are left out.

        Args:
            measurements: One per step, in time order.
            contact_angles: True contact angles in [rad], shape (n, 6), or None.
        """
        ms = list(measurements)

        def column(get: Callable[[RoverMeasurement], object]) -> FloatArray:
            return np.asarray([get(m) for m in ms], dtype=np.float64)

        def optional(values: FloatArray) -> FloatArray | None:
            return None if np.all(np.isnan(values)) else values

        return cls(
            t=column(lambda m: m.t),
            pitch=column(lambda m: m.body_pitch),
            rocker_angles=column(lambda m: m.rocker_angles).reshape(-1, 2),
            bogie_angles=column(lambda m: m.bogie_angles).reshape(-1, 2),
            wheel_rates=column(lambda m: m.wheel_rates).reshape(-1, 6),
            pitch_rate=optional(column(lambda m: m.body_pitch_rate)),
            roll=optional(column(lambda m: m.body_roll)),
            roll_rate=optional(column(lambda m: m.body_roll_rate)),
            rocker_rates=optional(column(lambda m: m.rocker_rates).reshape(-1, 2)),
            bogie_rates=optional(column(lambda m: m.bogie_rates).reshape(-1, 2)),
            contact_angles=None if contact_angles is None else np.asarray(contact_angles, float),
        )

    def columns(self) -> dict[str, FloatArray]:
        """The present columns by CSV name, in the CSV order."""
        out: dict[str, FloatArray] = {}
        for name, cols in _LAYOUT.items():
            value = getattr(self, name)
            if value is None:
                continue
            if len(cols) == 1:
                out[cols[0]] = value
            else:
                out.update({c: value[:, k] for k, c in enumerate(cols)})
        return out

    def to_csv(self, path: str | os.PathLike[str], comments: Sequence[str] = ()) -> None:
        """Write the log as CSV (atomically), every value exactly (``repr``), NaN as empty.

        Args:
            path: The file.
            comments: Lines written before the header, each after ``# `` (the reader skips
                them).
        """
        cols = self.columns()
        head = [*(f"# {c}" for c in comments), ",".join(cols)]
        rows = (
            ",".join("" if math.isnan(v) else repr(v) for v in row)
            for row in table_rows(*cols.values())
        )
        atomic_write_lines(path, itertools.chain(head, rows))


@dataclass(frozen=True)
class RoverEstimates:
    """Six-wheel estimates over a whole log.

    Attributes:
        t: Time stamps in [s], (n,).
        contact_angles: In [rad], (n, 6), in the package's wheel order.
        contact_angle_std: Their standard deviations in [rad], (n, 6).
        status: One :class:`~traction.estimation.EstimateStatus` value (string) per wheel and
            step, (n, 6).
    """

    t: FloatArray
    contact_angles: FloatArray
    contact_angle_std: FloatArray
    status: NDArray[np.str_]

    @classmethod
    def from_steps(cls, t: FloatArray, steps: Sequence[RoverEstimate]) -> RoverEstimates:
        """Stack per-step estimates, one per time stamp of ``t`` [s].

        Raises:
            EstimatorError: where there is not one estimate per time stamp, or an estimate
                does not hold six angles, six standard deviations and six statuses.
        """
        times = np.asarray(t, dtype=float)
        if len(steps) != times.size:
            raise EstimatorError(f"{len(steps)} estimate(s) for {times.size} time stamp(s)")
        for k, e in enumerate(steps):
            shapes = (np.shape(e.contact_angles), np.shape(e.contact_angle_std), len(e.status))
            if shapes != ((6,), (6,), 6):
                raise EstimatorError(
                    f"the estimate at row {k + 1} does not hold six wheels (angles "
                    f"{shapes[0]}, standard deviations {shapes[1]}, {shapes[2]} statuses); a "
                    "rover estimator must return six of each"
                )
        angles = np.array([e.contact_angles for e in steps], dtype=float).reshape(-1, 6)
        std = np.array([e.contact_angle_std for e in steps], dtype=float).reshape(-1, 6)
        status = np.array(
            [[getattr(s, "value", s) for s in e.status] for e in steps], dtype=np.str_
        ).reshape(-1, 6)
        return cls(times, angles, std, status)

    def rms_error(self, log: RoverLog, after: float = 0.0) -> FloatArray:
        """RMS error per wheel in [rad] against the log's truth, over the rows with t ≥ ``t[0]``
        + ``after`` [s] where that wheel's truth is known: NaN for a wheel with no such row,
        and for one whose estimate is not finite on any of them.

        Raises:
            LogFormatError: where the log has no truth columns, or is not the log these
                estimates were made from (another length).
        """
        truth = log.contact_angles
        if truth is None:
            raise LogFormatError("the log has no gamma_lr … gamma_rf truth columns to score")
        if truth.shape != self.contact_angles.shape:
            raise LogFormatError(
                f"the log has {truth.shape[0]} rows but the estimates {self.t.size}: score "
                "estimates against the log they were made from"
            )
        scored = (self.t >= self.t[0] + after)[:, None] & np.isfinite(truth)
        sq = np.where(scored, self.contact_angles - np.where(scored, truth, 0.0), 0.0) ** 2
        counts = np.count_nonzero(scored, axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            rms = np.sqrt(sq.sum(axis=0) / counts)  # NaN: no rows, or a non-finite estimate
        return np.where(counts > 0, rms, np.nan)

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write ``t``, ``gamma_<w>``, ``gamma_std_<w>``, ``status_<w>`` per wheel (atomically)."""
        header = ["t", *_per("gamma", WHEELS), *_per("gamma_std", WHEELS), *_per("status", WHEELS)]
        rows = (
            ",".join([repr(t), *map(repr, a), *map(repr, s), *st])
            for t, a, s, st in table_rows(
                self.t, self.contact_angles, self.contact_angle_std, self.status
            )
        )
        atomic_write_lines(path, itertools.chain((",".join(header),), rows))


def read_rover_log_csv(path: str | os.PathLike[str]) -> RoverLog:
    """Read and validate a rover log from CSV (the format in the module docstring).

    Raises:
        LogFormatError: on everything :func:`~traction.estimation.log.read_csv_table` checks,
            an angle beyond ±π (probably degrees), a required column without a single value,
            or a per-side or per-wheel group of optional columns given in part
            (``rocker_rate_l`` without ``rocker_rate_r``, five of the six truth columns, a
            ``rocker_rate_r`` column left empty beside a ``rocker_rate_l`` with values).

    An optional group without a single value counts as absent. A truth column may be empty
    while the others are not: that wheel never touched the ground.
    """
    p = Path(path)
    table = read_csv_table(
        p, ROVER_REQUIRED_COLUMNS, _OPTIONAL_COLUMNS, (REQUIRED_COLUMNS, "traction estimate")
    )
    for column in _ANGLE_COLUMNS:
        check_radians(table, column, p)
    data = table.columns
    values: dict[str, FloatArray | None] = {}
    for name, cols in _LAYOUT.items():
        present = [c for c in cols if c in data]
        empty = [c for c in present if np.all(np.isnan(data[c]))]
        if name in _REQUIRED_FIELDS and empty:
            raise LogFormatError(
                f"{p}: column {empty[0]} has no values; is that sensor logged? (an empty cell "
                "is a dropout, an empty column a missing sensor)"
            )
        if len(empty) == len(present):
            values[name] = None  # absent, or present without a single value
            continue
        if len(present) != len(cols):
            absent = [c for c in cols if c not in data]
            raise LogFormatError(
                f"{p}: column(s) {', '.join(present)} given without {', '.join(absent)}; "
                f"give all of {', '.join(cols)} or none"
            )
        if empty and name != "contact_angles":
            full = [c for c in present if c not in empty]
            raise LogFormatError(
                f"{p}: column {empty[0]} has no values while {full[0]} has; give all of "
                f"{', '.join(cols)} or none"
            )
        block = np.column_stack([data[c] for c in cols]) if len(cols) > 1 else data[cols[0]]
        values[name] = block
    return RoverLog(**values, skipped_lines=table.skipped)  # type: ignore[arg-type]


def estimate_rover_noise(log: RoverLog, slip_speed_std: float = 0.0) -> RoverNoise:
    """Estimate the white sensor noise of a rover log from its own samples.

    Second differences of each channel (see :func:`~traction.estimation.log.white_noise_std`),
    which assumes the signals are smooth at the sample rate; the joint and wheel-rate figures
    are the largest over their encoders; the joint-rate figure (None without rate columns)
    the largest over the logged joint rates. Floors of 0.01° (angles, rates) and 1e-4 rad/s
    (wheel rates) keep exact or quantised logs usable.

    Args:
        log: The log.
        slip_speed_std: Wheel-centre speed error from slip in [m/s], which the log cannot show.
    """
    pitch = white_noise_std(log.pitch, _ANGLE_FLOOR)
    joints = np.column_stack([log.rocker_angles, log.bogie_angles])
    joint = max(white_noise_std(joints[:, k], _ANGLE_FLOOR) for k in range(4))
    wheel = max(white_noise_std(log.wheel_rates[:, k], _WHEEL_RATE_FLOOR) for k in range(6))
    rate = None if log.pitch_rate is None else white_noise_std(log.pitch_rate, _ANGLE_FLOOR)
    rates = [r for r in (log.rocker_rates, log.bogie_rates) if r is not None]
    joint_rate = (
        max(white_noise_std(r[:, k], _ANGLE_FLOOR) for r in rates for k in range(2))
        if rates
        else None
    )
    return RoverNoise(pitch, rate, joint, wheel, slip_speed_std, joint_rate)


def run_rover_estimator(
    estimator: Estimator,
    log: RoverLog,
    progress: Progress | None = None,
    done: int = 0,
    total: int | None = None,
) -> RoverEstimates:
    """Reset ``estimator`` and run it over every row of ``log``.

    Args:
        progress: Called with (rows done, rows in all) every thousand rows and at the end.
        done: Rows counted as done before this run (a pass of several).
        total: Rows in all [default: ``done + len(log)``].
    """
    estimator.reset()
    total = done + len(log) if total is None else total
    rows = with_progress(log.measurements(), progress, total, done)
    steps = [estimator.step(m) for m in rows]
    return RoverEstimates.from_steps(log.t, steps)
