"""Sensor logs of a wheel pair and the estimates made from them, with strict CSV I/O.

The CSV format read by ``traction estimate``:

* required columns ``t`` [s], ``pitch`` [rad], ``v_rear`` and ``v_front`` [m/s];
* optional ``pitch_rate`` [rad/s];
* optional truth columns ``gamma_rear`` and ``gamma_front`` [rad], used for scoring only.

Empty cells and ``nan`` mark a dropout. Any other problem raises
:class:`~traction.errors.LogFormatError` with a one-line message naming the row and column.
"""

from __future__ import annotations

import csv
import dataclasses
import itertools
import math
import os
from array import array
from collections.abc import Generator, Iterator, Mapping, Sequence
from contextlib import closing
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import LogFormatError
from ..io import atomic_write_lines, atomic_write_text
from ..io import give_file_mode as give_file_mode
from ..io import replaceable_target as replaceable_target
from .types import MAX_RATE, MAX_WHEEL_SPEED, PairEstimate, PairMeasurement, SensorNoise

__all__ = [
    "ESTIMATE_COLUMNS",
    "MAX_ANGLE_NOISE",
    "REQUIRED_COLUMNS",
    "CsvTable",
    "PairEstimates",
    "PairLog",
    "atomic_write_lines",
    "atomic_write_text",
    "check_radians",
    "corrupt_cells_warning",
    "corrupt_rate_warning",
    "corrupt_speed_warning",
    "estimate_noise",
    "implausible_speeds",
    "moving_rows",
    "opposite_speeds",
    "pitch_unit_warnings",
    "read_csv_table",
    "read_log_csv",
    "table_rows",
    "true_runs",
    "unit_warnings",
    "white_noise_std",
]

# atomic_write_lines, atomic_write_text, give_file_mode and replaceable_target live in
# traction/io.py since session 31; they stay importable from here.

FloatArray = NDArray[np.float64]

REQUIRED_COLUMNS = ("t", "pitch", "v_rear", "v_front")
OPTIONAL_COLUMNS = ("pitch_rate", "gamma_rear", "gamma_front")
ESTIMATE_COLUMNS = ("t", "gamma_rear", "gamma_front", "gamma_rear_std", "gamma_front_std", "status")
_NAN_TOKENS = {"", "nan", "NaN", "NAN", "na", "NA", "null", "NULL"}
#: A median time step of this or more, in [s], is taken for a unit mistake (milliseconds: a
#: 1 kHz log in ms has steps of exactly 1).
MAX_MEDIAN_STEP = 1.0
#: Fewer rows than this make the noise estimated from the log itself unreliable.
MIN_ROWS_FOR_NOISE = 50
#: An angle (pitch, joint) whose sample-to-sample noise is above this, in [rad], is probably in
#: degrees: no inclinometer or joint encoder is that poor.
MAX_ANGLE_NOISE = math.radians(5.0)
#: A pitch past this [rad] (57°) is steeper than any ground a wheeled vehicle drives on.
MAX_PITCH = 1.0
#: A wheel speed under this share of the other's cannot come from a rigid pair rolling on the
#: ground (``v_rear cos θ_rear = v_front cos θ_front`` would need a contact 84° off the chassis).
MIN_SPEED_SHARE = 0.1
#: ... when it lasts this long [s] and this many rows: shorter runs are left to the gate.
MIN_IMPLAUSIBLE_TIME = 0.25
MIN_IMPLAUSIBLE_ROWS = 5
#: The faster wheel must pass this speed [m/s], and five times the speed noise.
MIN_MOVING_SPEED = 0.005


@dataclass(frozen=True)
class PairLog:
    """A sensor log of one wheel pair, one entry per sample.

    Attributes:
        t: Time stamps in [s], strictly increasing.
        pitch: Pitch in [rad], NaN on dropout.
        v_rear: Rear wheel-centre speed in [m/s], NaN on dropout.
        v_front: Front wheel-centre speed in [m/s], NaN on dropout.
        pitch_rate: Pitch rate in [rad/s], or None when not measured.
        gamma_rear: True rear contact angle in [rad], or None when unknown.
        gamma_front: True front contact angle in [rad], or None when unknown.
        skipped_lines: The file's lines read as rows with every cell empty (``,,,,``: no time
            stamp, so no sample of the log), skipped; empty for a log not read from a file.
    """

    t: FloatArray
    pitch: FloatArray
    v_rear: FloatArray
    v_front: FloatArray
    pitch_rate: FloatArray | None = None
    gamma_rear: FloatArray | None = None
    gamma_front: FloatArray | None = None
    skipped_lines: tuple[int, ...] = ()

    def __len__(self) -> int:
        return int(self.t.size)

    @property
    def has_truth(self) -> bool:
        """Whether both true contact angles are present."""
        return self.gamma_rear is not None and self.gamma_front is not None

    @property
    def dropout(self) -> NDArray[np.bool_]:
        """Mask of the dropout rows: the pitch or a speed is NaN (the rows the estimators flag
        ``dropout``; a missing pitch rate alone is not one, as the gyro is optional)."""
        return np.isnan(self.pitch) | np.isnan(self.v_rear) | np.isnan(self.v_front)

    def without_speeds(self, rows: NDArray[np.bool_]) -> PairLog:
        """The log with both wheel speeds emptied (dropouts) on ``rows`` (a mask)."""
        return dataclasses.replace(
            self,
            v_rear=np.where(rows, np.nan, self.v_rear),
            v_front=np.where(rows, np.nan, self.v_front),
        )

    def measurements(self) -> Iterator[PairMeasurement]:
        """The log as a sequence of per-step measurements."""
        rate = self.pitch_rate if self.pitch_rate is not None else np.full(len(self), math.nan)
        for row in zip(
            self.t.tolist(),
            self.pitch.tolist(),
            self.v_rear.tolist(),
            self.v_front.tolist(),
            rate.tolist(),
            strict=True,
        ):
            yield PairMeasurement(*row)

    def columns(self) -> dict[str, FloatArray]:
        """The non-empty columns by name, in the CSV order."""
        out = {"t": self.t, "pitch": self.pitch, "v_rear": self.v_rear, "v_front": self.v_front}
        for name in OPTIONAL_COLUMNS:
            value = getattr(self, name)
            if value is not None:
                out[name] = value
        return out

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write the log as CSV (atomically)."""
        cols = self.columns()
        rows = (",".join(map(repr, row)) for row in table_rows(*cols.values()))
        atomic_write_lines(path, itertools.chain((",".join(cols),), rows))


@dataclass(frozen=True)
class PairEstimates:
    """Estimates over a whole log.

    Attributes:
        t: Time stamps in [s].
        gamma_rear: Rear contact angle in [rad].
        gamma_front: Front contact angle in [rad].
        gamma_rear_std: Its standard deviation in [rad].
        gamma_front_std: Its standard deviation in [rad].
        status: One :class:`EstimateStatus` value (string) per step.
    """

    t: FloatArray
    gamma_rear: FloatArray
    gamma_front: FloatArray
    gamma_rear_std: FloatArray
    gamma_front_std: FloatArray
    status: NDArray[np.str_]

    @classmethod
    def from_steps(cls, t: FloatArray, steps: list[PairEstimate]) -> PairEstimates:
        """Stack per-step estimates, with their time stamps ``t`` in [s]."""
        arr = np.array(
            [(e.gamma_rear, e.gamma_front, e.gamma_rear_std, e.gamma_front_std) for e in steps],
            dtype=float,
        ).reshape(-1, 4)
        status = np.array([e.status.value for e in steps], dtype=np.str_)
        return cls(np.asarray(t, float), arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], status)

    def scored_rows(self, log: PairLog, after: float = 0.0) -> tuple[int, int, int]:
        """How many rows :meth:`rms_error` scores: (rear, front, all rows with t ≥ after)."""
        late = self.t >= self.t[0] + after
        if log.gamma_rear is None or log.gamma_front is None:
            return 0, 0, int(np.count_nonzero(late))
        return (
            int(np.count_nonzero(late & np.isfinite(log.gamma_rear))),
            int(np.count_nonzero(late & np.isfinite(log.gamma_front))),
            int(np.count_nonzero(late)),
        )

    def rms_error(self, log: PairLog, after: float = 0.0) -> tuple[float, float]:
        """RMS error (rear, front) in [rad] against the log's truth, over samples with t ≥ after.

        Each wheel is scored over the rows where its own truth is given (NaN for a wheel with
        none).

        Raises:
            LogFormatError: without truth columns, or with no truth after the transient.
        """
        if log.gamma_rear is None or log.gamma_front is None:
            raise LogFormatError("the log has no gamma_rear/gamma_front truth columns to score")
        late = self.t >= self.t[0] + after
        errors = []
        for estimate, truth in (
            (self.gamma_rear, log.gamma_rear),
            (self.gamma_front, log.gamma_front),
        ):
            keep = late & np.isfinite(truth)
            err = estimate[keep] - truth[keep]
            errors.append(float(np.sqrt(np.mean(err**2))) if err.size else math.nan)
        if all(math.isnan(e) for e in errors):
            raise LogFormatError(
                f"no rows with a truth angle after the {after} s transient to score"
            )
        return errors[0], errors[1]

    def to_csv(self, path: str | os.PathLike[str]) -> None:
        """Write ``t,gamma_rear,gamma_front,gamma_rear_std,gamma_front_std,status`` (atomically)."""
        rows = (
            f"{t!r},{gr!r},{gf!r},{sr!r},{sf!r},{st}"
            for t, gr, gf, sr, sf, st in table_rows(
                self.t,
                self.gamma_rear,
                self.gamma_front,
                self.gamma_rear_std,
                self.gamma_front_std,
                self.status,
            )
        )
        atomic_write_lines(path, itertools.chain((",".join(ESTIMATE_COLUMNS),), rows))


def table_rows(*columns: np.ndarray, block: int = 4096) -> Iterator[tuple[Any, ...]]:
    """The rows of equally long ``columns`` (first axis: rows), as tuples of Python values,
    converted ``block`` rows at a time (so that a long log's writer never holds it all as
    Python objects)."""
    n = len(columns[0]) if columns else 0
    for start in range(0, n, block):
        yield from zip(*(c[start : start + block].tolist() for c in columns), strict=True)


def _parse_cell(cell: str, row: int, column: str, path: Path) -> float:
    text = cell.strip()
    if text in _NAN_TOKENS:
        return math.nan
    try:
        if "_" in text:  # float() takes '0.1_0' as 0.10: a digit separator no log writes
            raise ValueError(text)
        return float(text)
    except ValueError:
        raise LogFormatError(
            f"{path}: row {row}, column {column!r}: {_shorten(cell, 60)!r} is not a number "
            "(use an empty cell or 'nan' for a dropout)"
        ) from None


def _shorten(text: str, limit: int = 200) -> str:
    """``text``, cut to ``limit`` characters with an ellipsis (for error messages)."""
    return text if len(text) <= limit else text[: limit - 1] + "…"


@dataclass(frozen=True)
class CsvTable:
    """The numeric columns of a log CSV that passed the format checks shared by every log.

    Attributes:
        columns: The wanted columns found in the header, by name, as floats (NaN for empty or
            ``nan`` cells); ``t`` is always there, finite and strictly increasing.
        lines: The file's line number of each data row (for messages).
        skipped: The file's line numbers of rows with every cell empty (``,,,,``), skipped.
    """

    columns: Mapping[str, FloatArray]
    lines: Sequence[int]
    skipped: tuple[int, ...] = ()


def _records(p: Path) -> Generator[tuple[int, list[str]], None, None]:
    """The file's CSV records but blank lines, with their line numbers, read as a stream (a
    log of millions of rows is never held whole in memory). A record of empty cells
    (``,,,,``) is not a blank line: it is yielded.

    Raises:
        LogFormatError: for a file that cannot be read, is not UTF-8 or is not CSV.
    """
    try:
        with p.open(encoding="utf-8-sig", newline="") as f:
            # The comment lines before the header are yielded whole, as one cell, not parsed:
            # a quote in a comment (# note: "x) would open a quoted cell that runs on to the
            # end of the file.
            before = 0
            head: list[str] = []
            for line in f:
                before += 1
                if line.lstrip().startswith("#"):
                    yield before, [line.rstrip("\r\n")]
                elif line.strip():
                    head = [line]
                    break
            reader = csv.reader(itertools.chain(head, f))
            first = before - 1 if head else before
            try:
                for number, r in enumerate(reader, start=first + 1):
                    if len(r) > 1 or (r and r[0].strip()):
                        yield number, r
            except csv.Error as exc:  # a cell past the csv module's size limit, a NUL byte
                raise LogFormatError(
                    f"{p}: line {first + reader.line_num} cannot be read as CSV ({exc}); is it "
                    "a log of numbers?"
                ) from None
    except UnicodeDecodeError:
        raise LogFormatError(f"{p}: not a UTF-8 text file{_binary_hint(p)}") from None
    except OSError as exc:
        raise LogFormatError(f"{p}: cannot be read ({exc.strerror or exc})") from None


def _binary_hint(p: Path) -> str:
    """A hint for a file that is not text: compressed, by its magic bytes."""
    try:
        with p.open("rb") as f:
            head = f.read(4)
    except OSError:
        return ""
    for magic, kind in ((b"\x1f\x8b", "gzip"), (b"PK\x03\x04", "zip"), (b"BZh", "bzip2")):
        if head.startswith(magic):
            return f" (it looks {kind}-compressed: decompress it first)"
    return ""


def _empty(row: Sequence[str]) -> bool:
    """Whether every cell of ``row`` is empty (``,,,,``)."""
    return not any(c.strip() for c in row)


def read_csv_table(
    path: str | os.PathLike[str],
    required: tuple[str, ...],
    optional: tuple[str, ...],
    other_log: tuple[tuple[str, ...], str] | None = None,
) -> CsvTable:
    """Read a log CSV: the ``required`` and ``optional`` columns, as numbers. ``other_log``,
    the required columns of another kind of log and the command that reads it, turns a
    missing column into a pointer to that command where the header holds those.

    ``required`` must start with ``t``. Checks what every log must satisfy: a readable UTF-8
    file, a header holding the required names once each (and no other column spelt like one
    of the names, ``Pitch_Rate``), rows as wide as the header, numeric or empty cells, no
    infinities, time stamps that are present and strictly increasing and a median time step
    below 1 s. The file is read as a stream, a row at a time (a pipe such as ``/dev/stdin``
    works too).

    Raises:
        LogFormatError: naming the file, and the row and column where there is one. Row
            numbers are the file's line numbers (the header is line 1 when it is the first).
    """
    if not required or required[0] != "t":
        raise ValueError(f"required columns must start with 't', got {required!r}")
    p = Path(path)
    if p.is_dir():
        raise LogFormatError(f"{p}: a folder, not a log file")
    if not p.exists():
        stdin = " (standard input is read as /dev/stdin)" if str(path) == "-" else ""
        raise LogFormatError(f"{p}: no such file{stdin}")
    comments: list[tuple[int, str]] = []  # the comment lines before the header
    with closing(_records(p)) as records:
        first = None
        for n, r in records:
            if r[0].lstrip().startswith("#"):
                # Comments before the header are skipped (after it, '#N/A' is a bad cell).
                comments.append((n, ",".join(r)))
            elif not _empty(r):
                first = (n, r)
                break
        if first is None:
            raise LogFormatError(f"{p}: the file is empty; expected a header {','.join(required)}")
        header = [h.strip() for h in first[1]]
        known = (*required, *optional)
        dupes = sorted({h for h in header if h in known and header.count(h) > 1})
        if dupes:
            raise LogFormatError(f"{p}: duplicate column(s) {', '.join(dupes)}")
        missing = [c for c in required if c not in header]
        if missing:
            hint = ""
            if len(header) == 1 and any(sep in header[0] for sep in ";\t|"):
                hint = "; the cells must be separated by commas"
            elif any(h.lower() in known and h not in known for h in header):
                hint = "; column names are lower case"
            if other_log is not None and set(other_log[0]) <= set(header):
                hint = f"; this looks like the log {other_log[1]} reads"
            for n, text in reversed(comments):
                names = {c.strip() for c in text.lstrip().lstrip("#").split(",")}
                if set(required) <= names:
                    hint = (
                        f"; the header looks commented out on line {n} ({_shorten(text, 60)!r}, "
                        "as numpy.savetxt writes it): remove its '#'"
                    )
                    break
            raise LogFormatError(
                f"{p}: missing column(s) {', '.join(missing)}; the header is "
                f"{_shorten(','.join(header))!r} and "
                f"must hold {', '.join(required)}{hint}"
            )
        squeezed = {c.replace("_", ""): c for c in known}
        for h in header:
            spelt = h.lower().replace(" ", "_").replace("-", "_")
            if h not in known and spelt not in known:
                spelt = squeezed.get(spelt.replace("_", ""), spelt)  # 'pitchrate'
            if h not in known and spelt in known and spelt not in header:
                raise LogFormatError(
                    f"{p}: column {h!r} would be read as {spelt!r} only when spelt so (column "
                    "names are lower case, with _); rename it, or the log's column is ignored"
                )
        wanted = [c for c in known if c in header]
        index = [(c, header.index(c)) for c in wanted]
        columns = {c: array("d") for c in wanted}
        lines = array("q")  # the file line of each data row
        skipped: list[int] = []
        width = len(header)
        for number, row in records:
            # No time stamp, nor anything else: not a sample (a spreadsheet's trailing ,,,,).
            if not row[0].strip() and _empty(row):
                skipped.append(number)
                continue
            if len(row) != width:
                comment = (
                    " (a comment: lines starting with # are only skipped before the header)"
                    if row[0].lstrip().startswith("#")
                    else ""
                )
                if not comment and len(row) < width and all(_empty(r) for _, r in records):
                    comment = (
                        " (the last line looks cut off, as when a logger stops mid-write: "
                        "delete it)"
                    )
                if not comment and len(row) > width:
                    comment = (
                        " (decimal commas? in a comma-separated file a decimal separator must "
                        "be a point)"
                        if any(c.strip().isdigit() for c in row[1:])
                        else ""
                    )
                raise LogFormatError(
                    f"{p}: row {number} has {len(row)} cells but the header has {width}{comment}"
                )
            for c, k in index:
                columns[c].append(_parse_cell(row[k], number, c, p))
            lines.append(number)
        if not lines:
            raise LogFormatError(f"{p}: the file has a header but no data rows")
    data = {c: np.frombuffer(values, dtype=float).copy() for c, values in columns.items()}
    del columns
    for c, values in data.items():
        bad = np.isinf(values)
        if np.any(bad):
            raise LogFormatError(f"{p}: row {lines[int(np.argmax(bad))]}, column {c!r} is infinite")
    t = data["t"]
    if np.any(np.isnan(t)):
        raise LogFormatError(f"{p}: row {lines[int(np.argmax(np.isnan(t)))]} has no time stamp t")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.argmax(steps <= 0))
        repeats = int(np.count_nonzero(steps == 0))
        why = (
            f"; {repeats} row(s) repeat the time stamp before them: merge or drop rows logged "
            "at the same time (one row per sample)"
            if steps[k] == 0
            else "; sort the log by time"
        )
        raise LogFormatError(
            f"{p}: t is not strictly increasing at row {lines[k + 1]} "
            f"({float(t[k + 1])!r} after {float(t[k])!r}){why}"
        )
    if steps.size and float(np.median(steps)) >= MAX_MEDIAN_STEP:
        step = float(np.median(steps))
        # The units that make the median step a rate a logger runs at (1 Hz to 100 kHz).
        units = [
            f"{unit} (a {scale / step:.4g} Hz log)"
            for unit, scale in (("milliseconds", 1e3), ("microseconds", 1e6), ("nanoseconds", 1e9))
            if 1.0 <= scale / step <= 1e5
        ]
        guess = " or ".join(units) if units else "milliseconds"
        raise LogFormatError(
            f"{p}: the median time step is {step:.4g} s; t must be in seconds (is it in "
            f"{guess}? a log at 1 Hz or slower is too coarse anyway)"
        )
    return CsvTable(data, lines, tuple(skipped))


def check_radians(table: CsvTable, column: str, path: str | os.PathLike[str]) -> None:
    """Refuse an angle column of ``table`` (if present) with a value beyond ±π.

    Raises:
        LogFormatError: naming the first such row: the log is probably in degrees.
    """
    values = table.columns.get(column)
    if values is None:
        return
    beyond = np.abs(np.nan_to_num(values)) > math.pi
    if np.any(beyond):
        k = int(np.argmax(beyond))
        raise LogFormatError(
            f"{Path(path)}: row {table.lines[k]}: |{column}| = {abs(values[k]):.3g} exceeds pi; "
            f"{column} must be in radians (the log is probably in degrees)"
        )


def read_log_csv(path: str | os.PathLike[str]) -> PairLog:
    """Read and validate a pair log from CSV.

    Raises:
        LogFormatError: on a missing file or column, an empty file, a required column without
            a value, a column named like a known one but spelt otherwise (``Pitch_Rate``), a
            non-numeric cell, a missing or non-increasing time stamp, a median time step of 1 s
            or more (probably milliseconds), an infinite value, or a pitch beyond ±π (probably
            degrees). Row numbers are the file's line numbers (the header is line 1 when it is
            the first).

    A ``pitch_rate`` column without a single value counts as absent. Blank lines, and lines
    starting with ``#`` before the header (comments), are skipped.
    """
    p = Path(path)
    from .rover_log import ROVER_REQUIRED_COLUMNS  # here: rover_log imports this module

    table = read_csv_table(
        p, REQUIRED_COLUMNS, OPTIONAL_COLUMNS, (ROVER_REQUIRED_COLUMNS, "traction estimate-rover")
    )
    data = dict(table.columns)
    check_radians(table, "pitch", p)
    for c in REQUIRED_COLUMNS[1:]:
        if np.all(np.isnan(data[c])):
            raise LogFormatError(
                f"{p}: column {c} has no values; is that sensor logged? (an empty cell is a "
                "dropout, an empty column a missing sensor)"
            )
    if "pitch_rate" in data and np.all(np.isnan(data["pitch_rate"])):
        del data["pitch_rate"]  # an empty column: no gyro
    for c in ("gamma_rear", "gamma_front"):
        if c in data and np.any(np.abs(data[c][~np.isnan(data[c])]) > math.pi):
            raise LogFormatError(f"{p}: column {c!r} exceeds pi; angles must be in radians")
    if ("gamma_rear" in data) != ("gamma_front" in data):
        raise LogFormatError(f"{p}: give both truth columns gamma_rear and gamma_front, or neither")
    return PairLog(
        t=data["t"],
        pitch=data["pitch"],
        v_rear=data["v_rear"],
        v_front=data["v_front"],
        pitch_rate=data.get("pitch_rate"),
        gamma_rear=data.get("gamma_rear"),
        gamma_front=data.get("gamma_front"),
        skipped_lines=table.skipped,
    )


def white_noise_std(values: FloatArray, floor: float) -> float:
    """Robust standard deviation of the white noise on a smooth signal, from second differences.

    For white noise of variance σ², the second difference has variance 6σ² while a smooth signal
    contributes almost nothing; the median absolute deviation keeps outliers out.
    """
    v = values[~np.isnan(values)]
    if v.size < 5:
        return floor
    # Around a corrupt 1e308 cell the differences overflow: left out (a NaN median made the
    # estimate the floor), without numpy's warning.
    with np.errstate(over="ignore", invalid="ignore"):
        d2 = v[2:] - 2.0 * v[1:-1] + v[:-2]
    d2 = d2[np.isfinite(d2)]
    if d2.size < 3:
        return floor
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return max(floor, 1.4826 * mad / math.sqrt(6.0))


def estimate_noise(log: PairLog) -> SensorNoise:
    """Estimate the white sensor noise of a log from its own samples.

    Uses second differences (see :func:`white_noise_std`), which assumes the signals are smooth
    at the sample rate. Floors of 0.01° and 1e-4 m/s keep exact or quantised logs usable.
    """
    pitch = white_noise_std(log.pitch, math.radians(0.01))
    speed = max(white_noise_std(log.v_rear, 1e-4), white_noise_std(log.v_front, 1e-4))
    rate = None
    if log.pitch_rate is not None:
        rate = white_noise_std(log.pitch_rate, math.radians(0.01))
    return SensorNoise(pitch, speed, rate)


def implausible_speeds(log: PairLog, speed_std: float) -> NDArray[np.bool_]:
    """Rows whose two wheel speeds no rigid pair rolling on the ground gives: one under a tenth
    of the other (:data:`MIN_SPEED_SHARE`), or of the opposite sign, while the other passes
    ``max(0.005 m/s, 5 speed_std)``, in runs lasting at least 0.25 s and 5 rows. A stuck or
    unlogged encoder reading 0, or a wheel spinning in place, looks like this.

    Args:
        log: The pair log.
        speed_std: The speed noise standard deviation in [m/s].
    """
    slow = np.fmin(np.abs(log.v_rear), np.abs(log.v_front))
    fast = np.fmax(np.abs(log.v_rear), np.abs(log.v_front))
    moving = moving_rows(log, speed_std)
    bad = moving & ((np.nan_to_num(slow) < MIN_SPEED_SHARE * fast) | opposite_speeds(log))
    bad &= np.isfinite(log.v_rear) & np.isfinite(log.v_front)
    keep = np.zeros_like(bad)
    for start, stop in true_runs(bad):
        lasting = log.t[stop - 1] - log.t[start] >= MIN_IMPLAUSIBLE_TIME
        if stop - start >= MIN_IMPLAUSIBLE_ROWS and lasting:
            keep[start:stop] = True
    return keep


def moving_rows(log: PairLog, speed_std: float) -> NDArray[np.bool_]:
    """Rows where the faster wheel passes ``max(0.005 m/s, 5 speed_std)`` [m/s]."""
    fast = np.fmax(np.abs(log.v_rear), np.abs(log.v_front))
    return np.asarray(np.nan_to_num(fast) > max(MIN_MOVING_SPEED, 5.0 * speed_std))


def opposite_speeds(log: PairLog) -> NDArray[np.bool_]:
    """Rows where the two wheel speeds have opposite signs (False where one is missing)."""
    return np.asarray(np.nan_to_num(log.v_rear * log.v_front) < 0.0)


def true_runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """The ``(start, stop)`` index ranges of the runs of True in ``mask``."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def unit_warnings(log: PairLog) -> list[str]:
    """Signs of a unit mistake the format checks cannot catch, as sentences (empty if none):
    those of :func:`pitch_unit_warnings`, speed cells past :data:`MAX_WHEEL_SPEED` and pitch
    rates past :data:`MAX_RATE` (:func:`corrupt_cells_warning`), and a log without a single
    complete row."""
    out = pitch_unit_warnings(log.t, log.pitch, log.pitch_rate)
    corrupt = [
        corrupt_speed_warning(log.t, log.v_rear, "v_rear", 1.0),
        corrupt_speed_warning(log.t, log.v_front, "v_front", 1.0),
    ]
    if log.pitch_rate is not None:
        corrupt.append(corrupt_rate_warning(log.t, log.pitch_rate, "pitch_rate"))
    out += [warning for warning in corrupt if warning is not None]
    if np.all(log.dropout):
        out.append(
            "no row has a pitch and both speeds: every row is a dropout and nothing was estimated"
        )
    return out


def corrupt_cells_warning(
    t: FloatArray, values: FloatArray, column: str, limit: float, what: str
) -> str | None:
    """A sentence about the cells of ``column`` past ``limit`` in magnitude (none: None):
    ``"<n> <column> cell(s) <what> (the largest … at t = … s): corrupt cells? …"``.

    Args:
        t: Time stamps in [s].
        values: The column.
        column: Its name.
        limit: The largest magnitude a reading can have, in the column's unit.
        what: What such cells are, for the sentence.
    """
    past = np.abs(values) > limit  # (NaN: not past)
    if not np.any(past):
        return None
    rows = np.flatnonzero(past)
    top = int(rows[np.argmax(np.abs(values[rows]))])
    return (
        f"{rows.size} {column} cell(s) {what} (the largest {values[top]:.3g} at t = {t[top]:g} s)"
        ": corrupt cells? The estimators read them as missing"
    )


def corrupt_speed_warning(
    t: FloatArray, values: FloatArray, column: str, radius: float
) -> str | None:
    """:func:`corrupt_cells_warning` for speeds [m/s] (``radius`` 1) or wheel rates [rad/s]
    whose wheel speed ``radius · |value|`` passes :data:`MAX_WHEEL_SPEED`.

    Args:
        t: Time stamps in [s].
        values: The column.
        column: Its name.
        radius: Wheel radius in [m] that makes a speed of a value.
    """
    what = f"give a wheel speed past {MAX_WHEEL_SPEED:g} m/s, faster than any wheeled rover"
    return corrupt_cells_warning(t, values, column, MAX_WHEEL_SPEED / radius, what)


def corrupt_rate_warning(t: FloatArray, values: FloatArray, column: str) -> str | None:
    """:func:`corrupt_cells_warning` for angular rates [rad/s] past :data:`MAX_RATE`."""
    what = f"are past {MAX_RATE:g} rad/s, faster than any gyro reads"
    return corrupt_cells_warning(t, values, column, MAX_RATE, what)


def pitch_unit_warnings(
    t: FloatArray, pitch: FloatArray, pitch_rate: FloatArray | None
) -> list[str]:
    """Signs of a unit or sign mistake in a log's pitch [rad] and pitch rate [rad/s] over time
    stamps ``t`` [s], as sentences (empty if none).

    * A pitch in degrees that stays within ±π (a gentle terrain), which the format check
      cannot catch: a sample-to-sample noise above 5° (no inclinometer is that poor), or a
      pitch past 1 rad (57°), steeper than any ground a wheeled vehicle drives on.
    * A ``pitch_rate`` in deg/s: the pitch rate integrated over the log should follow the pitch;
      a least-squares gain near 1/57.3 between them says degrees, a gain near 57.3 says the
      pitch is in degrees, a gain near 1/1000 says ``t`` is in milliseconds (a log fast
      enough for its median step to pass as seconds), and a gain near −1 says that one of
      them has the wrong sign. Judged only where the pitch moves by more than five of its
      noise standard deviations.
    """
    out: list[str] = []
    pitch_noise = white_noise_std(pitch, 0.0)
    top = float(np.nanmax(np.abs(pitch))) if np.any(np.isfinite(pitch)) else 0.0
    if pitch_noise > MAX_ANGLE_NOISE:
        out.append(
            f"the pitch's sample-to-sample noise is {math.degrees(pitch_noise):.3g} deg, more "
            "than an inclinometer's: is it in degrees? it must be in radians (if the IMU is "
            "that noisy, this is not the cause)"
        )
    elif top > MAX_PITCH:
        out.append(
            f"the largest |pitch| is {top:.3g}, which as radians ({math.degrees(top):.0f} deg) "
            "is steeper than ground a wheeled vehicle drives on: is it in degrees? it must be in "
            "radians"
        )
    said_degrees = bool(out)
    if pitch_rate is None:
        return out
    # Rates that are no readings (past MAX_RATE) are left out: the integral overflowed, and
    # least squares on an infinite column did not return (LAPACK ran for ever).
    ok = ~np.isnan(pitch) & (np.abs(pitch_rate) <= MAX_RATE)
    if np.count_nonzero(ok) < 10:
        return out
    tt, pp, rate = t[ok], pitch[ok], pitch_rate[ok]
    turned = np.concatenate(([0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(tt))))
    moved = pp - pp[0]
    spread = white_noise_std(pitch, math.radians(0.01))
    if np.ptp(moved) <= 5.0 * spread:
        return out
    # The integral drifts with any gyro bias: fit the change of pitch over a line.
    A = np.column_stack([turned, np.ones_like(turned), tt - tt[0]])
    gain = float(np.linalg.lstsq(A, moved, rcond=None)[0][0])
    if 0.005 < gain < 0.05:
        out.append(
            f"pitch_rate looks like deg/s: the pitch changes {gain:.3g} times what "
            "pitch_rate integrates to (1 in rad/s, 1/57.3 in deg/s); it must be in rad/s"
        )
    elif 20.0 < gain < 200.0:
        evidence = (
            f"it changes {gain:.3g} times what pitch_rate integrates to (1 with both in "
            "radians, 57.3 with the pitch in degrees)"
        )
        if said_degrees:  # one warning, with both reasons
            out[0] = f"{out[0]}; {evidence}"
        else:
            out.append(f"pitch looks like degrees: {evidence}; it must be in radians")
    elif 0.0005 < gain < 0.002:
        out.append(
            f"t looks like milliseconds: the pitch changes {gain:.3g} times what pitch_rate "
            "integrates to over t (1 with t in seconds, 1/1000 in milliseconds); t must be in "
            "seconds"
        )
    elif -1.5 < gain < -0.5:
        out.append(
            f"pitch and pitch_rate disagree in sign: the pitch changes {gain:.3g} times what "
            "pitch_rate integrates to (1 when they agree); the pitch must be positive nose up "
            "(the front higher) and pitch_rate its rate of change"
        )
    return out
