"""Helpers shared by the CLI commands: progress bars and output."""

from __future__ import annotations

import math
import os
import sys
import tempfile
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

import click
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

from ..errors import ConfigError, EstimatorError, TractionError, read_only_hint

if TYPE_CHECKING:
    from ..trials.scenario import Scenario

__all__ = [
    "WRITTEN_BY",
    "check_log_numbers",
    "check_log_outputs",
    "check_output_file",
    "check_output_folder",
    "check_report_folder",
    "count_option",
    "default_output",
    "log_options",
    "noise_option",
    "positive_option",
    "progress_bar",
    "running_estimator",
    "say",
    "seed_option",
    "warn_overspeed",
    "write_named",
]


class running_estimator:  # noqa: N801 (used as a context manager, like a function)
    """Run estimator ``name`` over the log at ``log_path`` inside this ``with`` block.

    filterpy's and scipy's warnings about ill-conditioned steps are silenced (the estimators'
    own checks report what matters: a failed update raises ``NumericalError``, a diverged
    state restarts). The package's own errors pass through; any other exception, a plugin's
    own failure (or, in a built-in, a bug), becomes one :class:`EstimatorError` line naming
    the estimator and the log. (A class, not a generator: ``contextlib.contextmanager`` would
    re-raise a plugin's ``StopIteration`` instead of the error that wraps it.)

    Args:
        name: The estimator's name, as the user gave it.
        log_path: The log it runs on.
    """

    def __init__(self, name: str, log_path: Path) -> None:
        self.name = name
        self.log_path = log_path
        self._warnings = warnings.catch_warnings()

    def __enter__(self) -> None:
        from scipy.linalg import LinAlgWarning

        self._warnings.__enter__()
        warnings.simplefilter("ignore", RuntimeWarning)
        warnings.simplefilter("ignore", LinAlgWarning)

    def __exit__(
        self,
        kind: type[BaseException] | None,
        exc: BaseException | None,
        traceback: TracebackType | None,
    ) -> None:
        self._warnings.__exit__(kind, exc, traceback)
        if exc is None or isinstance(exc, TractionError) or not isinstance(exc, Exception):
            return  # nothing raised, the package's own error, or KeyboardInterrupt & co
        raise EstimatorError(
            f"estimator {self.name!r} failed on {self.log_path}: {type(exc).__name__}: {exc}"
            f"{read_only_hint(exc)}"
        ) from exc


def count_option(*names: str, default: int, help: str) -> Callable[[Any], Any]:
    """A click option for a count of at least 1 (seeds, workers), its default shown."""
    return click.option(
        *names, type=click.IntRange(min=1), default=default, show_default=True, help=help
    )


def positive_option(*names: str, default: float, help: str) -> Callable[[Any], Any]:
    """A click option for a number > 0 (a duration, a rate), its default shown."""
    return click.option(
        *names,
        type=click.FloatRange(min=0, min_open=True),
        default=default,
        show_default=True,
        help=help,
    )


def log_options(what: str, params_help: str) -> Callable[[Any], Any]:
    """The options every log-estimating command shares: ``--output``, ``--plot``, ``--param``
    and ``--transient`` (``what`` names what the plot draws)."""

    def apply(f: Any) -> Any:
        for option in reversed(
            (
                click.option(
                    "--output",
                    "-o",
                    type=click.Path(dir_okay=False, path_type=Path),
                    help=(
                        "Estimates CSV [default: LOG.<estimator>.csv beside the log, "
                        "LOG.<estimator>-smooth.csv with --smooth]."
                    ),
                ),
                click.option(
                    "--plot",
                    type=click.Path(dir_okay=False, path_type=Path),
                    help=f"Also draw {what} to this file (PNG, PDF or SVG by its suffix).",
                ),
                click.option(
                    "--param",
                    "-p",
                    "params",
                    multiple=True,
                    metavar="KEY=VALUE",
                    help=params_help,
                ),
                click.option(
                    "--transient",
                    type=float,
                    default=0.0,
                    show_default=True,
                    metavar="S",
                    help="Seconds left out at the start when scoring against truth columns.",
                ),
            )
        ):
            f = option(f)
        return f

    return apply


def noise_option(flag: str, metavar: str, help: str) -> Callable[[Any], Any]:
    """A sensor-noise option of a log command: a number in the unit ``metavar`` names, None
    unless given."""
    return click.option(flag, type=float, metavar=metavar, help=help)


def check_log_numbers(transient: float, noise: Mapping[str, float | None]) -> None:
    """Refuse a negative or non-finite ``--transient`` and a noise option (by flag) that is
    given and not a positive number."""
    if not (math.isfinite(transient) and transient >= 0):
        raise ConfigError(f"--transient must be a time >= 0 in seconds, got {transient}")
    for flag, value in noise.items():
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{flag} must be a positive number, got {value}")


def seed_option(help: str) -> Callable[[Any], Any]:
    """``--seed``: a seed of at least 0, by default 0."""
    return click.option(
        "--seed", type=click.IntRange(min=0), default=0, show_default=True, help=help
    )


def say_slip_tests(filters: Iterable[object], label: str = "slip test") -> None:
    """Say what the slip tests of these pair filters found (those with ``slip_test`` on;
    nothing where none has it)."""
    tested = [f for f in filters if getattr(f, "slip_test", False) is True]
    if not tested:
        return
    tests = sum(int(getattr(f, "slip_tests", 0)) for f in tested)
    slips = sum(int(getattr(f, "slips", 0)) for f in tested)
    say(
        f"{label}: {tests} test(s) started, {slips} wheel speed(s) found slipping and held out "
        "(flagged 'outlier')"
    )


def say_restarts(filters: Iterable[object], label: str = "the filter") -> None:
    """Say how often these pair filters started afresh, by cause (nothing where none did).
    Only restarts from divergence or a breakdown suggest a unit mistake; time gaps do not."""
    from ..estimation.kalman import (
        BREAKDOWN,
        DIVERGED_START,
        GAP,
        SPEED_CHECK,
        SPEED_GAP,
        KalmanPairEstimator,
    )

    present = [f for f in filters if f is not None]
    timing = present[0] if present else KalmanPairEstimator  # the gaps' lengths: its own
    causes: dict[str, int] = {}
    for f in present:
        for cause, n in getattr(f, "restart_causes", {}).items():
            causes[cause] = causes.get(cause, 0) + n
    total = sum(causes.values())
    if not total:
        return
    gap = getattr(timing, "MAX_GAP", KalmanPairEstimator.MAX_GAP)
    speed_gap = getattr(timing, "MAX_SPEED_GAP", KalmanPairEstimator.MAX_SPEED_GAP)
    check = getattr(timing, "SPEED_CHECK_GAP", KalmanPairEstimator.SPEED_CHECK_GAP)
    text = {
        GAP: f"after a time gap over {gap:g} s or a run of rows with no reading (held past "
        f"{gap:g} s, or where the prediction through it diverged)",
        SPEED_GAP: f"when the wheel speeds came back after over {speed_gap:g} s without them",
        SPEED_CHECK: f"where the speeds that came back after over {check:g} s disagreed with "
        "the prediction",
        DIVERGED_START: "from a diverged estimate",
        BREAKDOWN: "after a numerical breakdown",
    }
    parts = [f"{n} {text.get(cause, cause)}" for cause, n in causes.items()]
    wild = causes.get(DIVERGED_START, 0) + causes.get(BREAKDOWN, 0)
    hint = (
        "; so many divergences suggest a unit mistake (pitch in rad? speeds in m/s? "
        "--wheelbase in m?) or a sensor gone wrong (rows the filter cannot start from report "
        "the pitch)"
        if wild > 5
        else ""
    )
    say(
        f"{label} started afresh {total} time(s): {'; '.join(parts)} (a fresh start's row is "
        f"flagged 'restarted', or 'dropout' where its readings were incomplete){hint}"
    )


def say_skipped_lines(log_path: Path, lines: Sequence[int]) -> None:
    """Say which of the log's lines were skipped as rows with every cell empty (nothing where
    none was): the output then has that many rows fewer than the file has data lines."""
    if not lines:
        return
    shown = ", ".join(map(str, lines[:5])) + (", …" if len(lines) > 5 else "")
    say(
        f"note: {log_path}: skipped {len(lines)} row(s) with every cell empty (line(s) {shown}; "
        "no time stamp, so no sample; a dropout is a row with its t and empty readings)"
    )


def say(message: str) -> None:
    """Print a line of normal output. When the reader has gone (``traction … | head``), the
    rest of the output is dropped and the command carries on, so its files are still written."""
    try:
        click.echo(message)
    except BrokenPipeError:
        try:
            fd = sys.stdout.fileno()
        except (AttributeError, OSError, ValueError):  # not a real file (io.UnsupportedOperation)
            sys.stdout = open(os.devnull, "w", encoding="utf-8")  # noqa: SIM115
            return
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, fd)  # later writes and the final flush go nowhere
        os.close(devnull)


def warn_scenarios(*scenarios: Scenario, shown: int = 5) -> None:
    """Print each scenario's :meth:`~traction.trials.scenario.Scenario.warnings` once, the
    first ``shown`` of them in full and then how many more there are (a sweep over a field
    that warns at every value would otherwise print a line per value)."""
    seen: list[str] = []
    for sc in scenarios:
        for warning in sc.warnings():
            if warning not in seen:
                seen.append(warning)
    for warning in seen[:shown]:
        say(f"warning: {warning}")
    if len(seen) > shown:
        say(f"warning: … and {len(seen) - shown} more like these, for other values")


#: A trial whose mean speed passes the rover's top speed by this factor is pointed out.
OVERSPEED = 1.1


def warn_overspeed(summaries: Iterable[Any], top_speed: float, rover: str) -> None:
    """Say which configurations drove faster than the rover's top speed [m/s] on average
    (the simulated motors limit torque, not speed: a controller can out-run the real rover)."""
    fastest: dict[str, float] = {}
    for s in summaries:
        if s.outcome != "error" and s.time > 0 and math.isfinite(s.distance):
            speed = s.distance / s.time
            fastest[s.label] = max(speed, fastest.get(s.label, 0.0))
    for label, speed in fastest.items():
        if speed > OVERSPEED * top_speed:
            say(
                f"warning: {label} drove at up to {speed:.3g} m/s on average, "
                f"{speed / top_speed:.3g} times the {rover} rover's top speed ({top_speed:g} m/s): "
                "the simulated motors limit torque, not speed, so its time and slip are not "
                "those of the real rover"
            )


@contextmanager
def progress_bar(description: str, total: int) -> Iterator[Callable[[int, int], None]]:
    """A progress bar on stderr; yields a ``(done, total)`` callback."""
    console = Console(stderr=True)
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeRemainingColumn(),
        console=console,
        transient=True,
        disable=not console.is_terminal,
    ) as progress:
        task = progress.add_task(description, total=total)

        def update(done: int, total_: int) -> None:
            progress.update(task, completed=done, total=total_)

        yield update


def _check_writable_folder(flag: str, path: Path, folder: Path) -> None:
    """``folder`` (an existing ``path`` or its nearest existing parent) must be a folder we may
    write in (the missing ones below it are created when the output is written)."""
    if not folder.is_dir():
        raise ConfigError(f"{flag} {path}: {folder} is a file, not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ConfigError(f"{flag} {path}: cannot write in {folder} (permission denied)")
    try:  # what os.access cannot tell: a read-only or virtual file system (/proc), a full disk
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise ConfigError(
            f"{flag} {path}: cannot create a file in {folder} ({exc.strerror or exc}); give a "
            "path in a folder you can write to"
        ) from None


def _check_writable_parent(flag: str, path: Path) -> None:
    """The nearest existing folder above ``path`` must be one we may write in."""
    for parent in path.absolute().parents:
        if parent.exists():
            _check_writable_folder(flag, path, parent)
            return


def _link_target(flag: str, path: Path) -> Path:
    """Where the symbolic link ``path`` leads (it need not exist).

    Raises:
        ConfigError: for a loop of links.
    """
    try:
        return path.resolve()
    except (RuntimeError, OSError) as exc:  # RuntimeError: Python 3.11's "Symlink loop"
        raise ConfigError(f"{flag} {path}: the symbolic link cannot be followed ({exc})") from None


def check_output_file(flag: str, path: Path) -> None:
    """Refuse, before any work is done, an output file that could not be written: no name, a
    folder, something other than a regular file (a pipe or a device: outputs are written to a
    temporary file and renamed over the target, which would replace it), a parent that is a
    file, or a folder without write permission. A symbolic link to a regular file is written
    through.

    Raises:
        ConfigError: naming ``flag`` and the problem.
    """
    if str(path) in ("", "."):
        raise ConfigError(f"{flag}: give a file name")
    if str(path) == "-":
        raise ConfigError(
            f"{flag} -: writing to standard output is not supported; give a file name"
        )
    if path.is_dir():
        raise ConfigError(f"{flag} {path} is a folder: give a file name")
    if path.exists() and not path.is_file():
        raise ConfigError(
            f"{flag} {path} is not a regular file (a pipe or a device?): give a file name"
        )
    _check_writable_parent(flag, _link_target(flag, path) if path.is_symlink() else path)


def check_output_folder(flag: str, path: Path) -> None:
    """Refuse, before any work is done, an output folder that could not be written: a file, a
    parent that is a file, or no write permission.

    Raises:
        ConfigError: naming ``flag`` and the problem.
    """
    if path.is_symlink() and not path.exists():
        target = _link_target(flag, path)
        raise ConfigError(
            f"{flag} {path} is a symbolic link to {target}, which does not exist: create that "
            "folder or give another"
        )
    if path.exists():
        _check_writable_folder(flag, path, path)
    else:
        _check_writable_parent(flag, path)


#: The key that marks a report file as traction's, with the command that wrote it.
WRITTEN_BY = "written_by"


def _read_marker(marker: Path) -> dict[str, Any] | None:
    """The JSON object in ``marker``, or None (no such file, not JSON, not an object)."""
    import json

    try:
        doc = json.loads(marker.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, ValueError):
        return None
    return doc if isinstance(doc, dict) else None


def _written_by(doc: dict[str, Any] | None, command: str, legacy_keys: frozenset[str]) -> bool:
    """Whether ``doc`` (a report's marker) is one that ``traction <command>`` wrote: it says so
    in ``written_by``, or (a report from before that key) it has every one of
    ``legacy_keys``."""
    if doc is None:
        return False
    if WRITTEN_BY in doc:
        return bool(doc[WRITTEN_BY] == f"traction {command}")
    return legacy_keys <= doc.keys()


#: The key of a report's marker holding its scenario's :meth:`~Scenario.config_hash`.
SCENARIO_HASH = "scenario_hash"


def check_report_folder(
    flag: str,
    path: Path,
    command: str,
    artefacts: Iterable[str],
    marker: str,
    legacy_keys: Iterable[str],
    scenario_hash: str | None = None,
) -> None:
    """:func:`check_output_folder`, and refuse a folder holding files of the report's names that
    an earlier ``traction <command>`` did not write (the run would overwrite or remove them).
    Where the earlier report was of another scenario of the same name (another file, or an
    edited one: its marker's ``scenario_hash`` differs from ``scenario_hash``), say so: this
    run replaces it.

    Args:
        flag: The option named in errors.
        path: The report folder.
        command: The traction command writing the report (``trial``, ``compare``, …).
        artefacts: The names of every file the command may write or remove in the folder.
        marker: The JSON file among them that tells an earlier run's folder.
        legacy_keys: Keys that tell the marker of a run from before ``written_by``.

    Raises:
        ConfigError: naming the files and what to do.
    """
    check_output_folder(flag, path)
    if not path.is_dir():
        return
    present = sorted(name for name in artefacts if (path / name).exists())
    if not present:
        return
    doc = _read_marker(path / marker)
    if _written_by(doc, command, frozenset(legacy_keys)):
        earlier = None if doc is None else doc.get(SCENARIO_HASH)
        if scenario_hash is not None and earlier is not None and earlier != scenario_hash:
            say(
                f"note: {path} holds a report of another scenario of this name (other "
                "settings: another file, or an edited one); this run replaces it (give "
                "--output to keep both)"
            )
        return
    shown = ", ".join(present[:5]) + (", …" if len(present) > 5 else "")
    raise ConfigError(
        f"{flag} {path} holds {shown}, which no earlier traction {command} wrote there (no "
        f"{marker} of one): this run would overwrite or remove them; give a new or empty "
        "folder, or move them"
    )


def default_output(log_path: Path, estimator: str, smooth: bool) -> Path:
    """The estimates' file when ``--output`` is not given: ``<log>.<estimator>[-smooth].csv``
    beside the log.

    Raises:
        ConfigError: for a log read from a pipe (``/dev/stdin``), which has no folder to write
            beside.
    """
    if log_path.exists() and not log_path.is_file():
        raise ConfigError(
            f"the log {log_path} is not a regular file (a pipe?): give --output, the file to "
            "write the estimates to"
        )
    if log_path.absolute().parts[1:2] in (("dev",), ("proc",)):
        raise ConfigError(
            f"the log {log_path} is read through /dev or /proc (standard input?): give "
            "--output, the file to write the estimates to"
        )
    return log_path.with_name(
        f"{log_path.stem}.{estimator.replace(':', '_')}{'-smooth' if smooth else ''}.csv"
    )


def check_log_outputs(log_path: Path, out: Path, plot: Path | None) -> None:
    """Refuse output paths that would overwrite the log or each other, or cannot be files."""
    named = [("the log", log_path), ("--output", out)]
    if plot is not None:
        named.append(("--plot", plot))
    for flag, path in named[1:]:
        check_output_file(flag, path)
    for i, (flag_a, a) in enumerate(named):
        for flag_b, b in named[i + 1 :]:
            same = a.exists() and b.exists() and os.path.samefile(a, b)  # hard links too
            if same or a.resolve() == b.resolve():
                raise ConfigError(
                    f"{flag_b} {b} is the same file as {flag_a}: it would be overwritten; "
                    "give another name"
                )
    if plot is not None:
        from ..plots import figure_format

        try:
            figure_format(plot)
        except ConfigError as exc:
            raise ConfigError(f"--plot {exc}") from None


def write_named(writer: Callable[[Path], object], path: Path) -> bool:
    """Run ``writer(path)``, turning an operating-system failure into a one-line error; return
    whether it replaced a file that was there (for :func:`say_wrote`)."""
    replaced = path.exists()
    try:
        writer(path)
    except OSError as exc:
        raise ConfigError(f"cannot write {path}: {exc.strerror or exc}") from exc
    return replaced


def say_wrote(path: Path, replaced: bool) -> None:
    """Say that ``path`` was written, and where it ``replaced`` an earlier file (an earlier
    run's output, written to the same default name, is gone)."""
    say(f"wrote {path}{' (replacing the file that was there)' if replaced else ''}")
