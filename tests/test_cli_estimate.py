"""``traction estimate`` end to end, and every bad input it must reject in one line."""

from __future__ import annotations

import csv
import dataclasses
import errno
import math
import os
import re
import stat
import subprocess
import sys
import time
import typing
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.linalg import LinAlgWarning

from traction.cli import common, main
from traction.cli.estimate import coerce_value, parse_params
from traction.errors import ConfigError, EstimatorError, LogFormatError, NumericalError
from traction.estimation import PairLog, SensorNoise, read_log_csv
from traction.estimation.log import ESTIMATE_COLUMNS, PairEstimates, estimate_noise, unit_warnings
from traction.estimation.rover_log import ROVER_REQUIRED_COLUMNS
from traction.sim.planar import PairTruth, measure

from .conftest import NOISE


def _run(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # a traceback would have reached the user
    return result.exit_code, result.output


@pytest.fixture
def log_csv(tmp_path: Path, noisy_log: PairLog) -> Path:
    path = tmp_path / "log.csv"
    noisy_log.to_csv(path)
    return path


def test_estimate_writes_one_row_per_input_row_and_scores(log_csv: Path, tmp_path: Path) -> None:
    out, png = tmp_path / "est.csv", tmp_path / "est.png"
    code, text = _run(
        "estimate",
        str(log_csv),
        "-e",
        "ekf",
        "-l",
        "1.0",
        "-o",
        str(out),
        "--plot",
        str(png),
        "--transient",
        "5",
    )
    assert code == 0, text
    assert "RMS error rear" in text
    rows = list(csv.reader(out.open()))
    assert tuple(rows[0]) == ESTIMATE_COLUMNS
    assert len(rows) - 1 == len(read_log_csv(log_csv))
    assert png.stat().st_size > 10_000
    rear = float(text.split("rear ")[1].split(" deg")[0])
    assert rear < 3.0  # scored against the truth columns, in degrees


def test_estimate_smooth_and_default_output(log_csv: Path) -> None:
    code, text = _run("estimate", str(log_csv), "-l", "1.0", "--smooth")
    assert code == 0, text
    assert (log_csv.parent / "log.ekf-smooth.csv").exists()
    assert "RTS smoother" in text


def test_estimate_uses_pitch_rate_when_present(tmp_path: Path, planar_truth: PairTruth) -> None:
    gyro = NOISE.__class__(NOISE.pitch_std, NOISE.speed_std, pitch_rate_std=0.01)
    log = measure(planar_truth, gyro, np.random.default_rng(0))
    path = tmp_path / "gyro.csv"
    log.to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1.0")
    assert code == 0
    assert "pitch rate present" in text


def test_dropouts_are_counted(tmp_path: Path, noisy_log: PairLog) -> None:
    pitch = noisy_log.pitch.copy()
    pitch[[10, 11, 50]] = np.nan
    log = PairLog(noisy_log.t, pitch, noisy_log.v_rear, noisy_log.v_front)
    path = tmp_path / "drop.csv"
    log.to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1.0", "-e", "ekf-paper")
    assert code == 0
    assert "3 dropout row(s)" in text
    out = list(csv.DictReader((tmp_path / "drop.ekf-paper.csv").open()))
    assert [r["status"] for r in out[10:12]] == ["dropout", "dropout"]
    assert all(math.isfinite(float(r["gamma_front"])) for r in out)


def test_noise_is_estimated_from_the_log(noisy_log: PairLog) -> None:
    est = estimate_noise(noisy_log)
    assert est.pitch_std == pytest.approx(NOISE.pitch_std, rel=0.15)
    assert est.speed_std == pytest.approx(NOISE.speed_std, rel=0.15)


HEADER = "t,pitch,v_rear,v_front\n"


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("", "empty"),
        ("t,pitch,v_rear\n0,0,0.1\n", "missing column(s) v_front"),
        (HEADER, "no data rows"),
        (
            HEADER + "0,0,0.1,0.1\n0,0,0.1,0.1\n",
            "not strictly increasing at row 3 (0.0 after 0.0); 1 row(s) repeat the time "
            "stamp before them: merge or drop",
        ),
        (HEADER + "1,0,0.1,0.1\n0.5,0,0.1,0.1\n", "(0.5 after 1.0); sort the log by time"),
        (HEADER + "0,0,0.1,0.1\n1,abc,0.1,0.1\n", "row 3, column 'pitch': 'abc' is not a number"),
        (HEADER + "0,15,0.1,0.1\n", "probably in degrees"),
        (HEADER + "0,0,0.1\n", "row 2 has 3 cells"),
        (HEADER + ",0,0.1,0.1\n", "no time stamp"),
        (HEADER + "0,inf,0.1,0.1\n", "infinite"),
        ("t,t,pitch,v_rear,v_front\n", "duplicate"),
        (HEADER + "0,0,0.1,0.1\n20,0,0.1,0.1\n40,0,0.1,0.1\n", "milliseconds"),
        (HEADER + "".join(f"{k},0,0.1,0.1\n" for k in range(5)), "milliseconds"),
        (HEADER + "0,0,0.1,0.1\n\n1,abc,0.1,0.1\n", "bad.csv: row 4, column 'pitch'"),
        (HEADER.strip() + ",gamma_rear\n0,0,0.1,0.1,0\n", "both truth columns"),
        ("t;pitch;v_rear;v_front\n0;0;0.1;0.1\n", "separated by commas"),
        ("T,Pitch,v_rear,v_front\n0,0,0.1,0.1\n", "column names are lower case"),
        (HEADER.strip() + ",PITCH_RATE\n0,0,0.1,0.1,0\n", "'PITCH_RATE' would be read as"),
        (HEADER.strip() + ",gamma rear,gamma_front\n0,0,0.1,0.1,0,0\n", "'gamma rear' would be"),
        (HEADER + "".join(f"{k * 20000},0,0.1,0.1\n" for k in range(5)), "microseconds"),
        (HEADER + "".join(f"{k * 2e7},0,0.1,0.1\n" for k in range(5)), "nanoseconds"),
        (
            HEADER + "".join(f"{k * 500},0,0.1,0.1\n" for k in range(5)),
            "milliseconds (a 2 Hz log) or microseconds (a 2000 Hz log)",
        ),
        (HEADER + "0,0,0.1,0.1\n0.02,0,0.1\n", "the last line looks cut off"),
        (HEADER + "0,0,0.1,0.1\n0.02,0,0.1\n,,,\n,,,\n", "the last line looks cut off"),
        (HEADER + "0,0,,0.1\n0.02,0,nan,0.1\n", "column v_rear has no values"),
        (
            "# " + HEADER + "0,0,0.1,0.1\n",  # numpy.savetxt's header
            "the header looks commented out on line 1",
        ),
        (HEADER + "0,0,0.1,0.1\n0.02,0,0,1,0,1\n", "decimal commas?"),
        (HEADER.strip() + ",pitchrate\n0,0,0.1,0.1,0\n", "'pitchrate' would be read as"),
        (HEADER + "0,0.1_0,0.1,0.1\n", "'0.1_0' is not a number"),
        (
            ",".join(ROVER_REQUIRED_COLUMNS) + "\n" + ",".join(["0"] * 12) + "\n",
            "this looks like the log traction estimate-rover reads",
        ),
    ],
    ids=[
        "empty",
        "missing",
        "no-rows",
        "non-monotonic",
        "decreasing",
        "non-numeric",
        "degrees",
        "ragged",
        "no-time",
        "inf",
        "duplicate",
        "milliseconds",
        "milliseconds-at-1-kHz",
        "line-numbers",
        "half-truth",
        "semicolons",
        "capitals",
        "optional-capitals",
        "optional-space",
        "microseconds",
        "nanoseconds",
        "2-kHz-in-microseconds",
        "cut-off",
        "cut-off-then-empty-rows",
        "empty-speed",
        "commented-header",
        "decimal-commas",
        "squeezed-name",
        "digit-separator",
        "rover-log",
    ],
)
def test_bad_csv_gets_one_line_error(tmp_path: Path, content: str, message: str) -> None:
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(LogFormatError, match=message.replace("(", r"\(").replace(")", r"\)")):
        read_log_csv(path)
    code, text = _run("estimate", str(path), "-l", "1.0")
    assert code == 1
    lines = text.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: ")
    assert "Traceback" not in text


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-l", "0"], "--wheelbase must be a positive"),
        (["-l", "-1"], "--wheelbase must be a positive"),
        (["-l", "1", "-e", "ekff"], "did you mean 'ekf'"),
        (["-l", "1", "-e", "ekff"], "unknown pair estimator (or module:Class)"),
        (["-l", "1", "-e", "truth"], "is a rover (six-wheel) estimator"),
        (["-l", "1", "-e", "tests.plugins:ExplodingEstimator"], "traction estimate-rover"),
        (["-l", "1", "--pitch-noise", "-2"], "--pitch-noise must be a positive"),
        (["-l", "1", "-e", "flat", "--smooth"], "Kalman"),
        (["-l", "1", "-p", "curvature_pds=2"], "did you mean 'curvature_psd'"),
        (["-l", "1", "-p", "sign_hypotheses=yes"], "must be true or false"),
        (["-l", "1", "-p", "curvature_psd=abc"], "must be a number"),
        (["-l", "1", "-p", "curvature_psd"], "KEY=VALUE"),
        (["-l", "1", "-p", "split_delta=2"], "split_delta must be between 0 and 1"),
        (["-l", "1", "-p", "memory=false", "-p", "memory=true"], "given twice"),
        (["-l", "1", "-p", "curvature_psd=none"], "cannot be none"),
        (["-l", "1", "-p", "memory=none"], "cannot be none"),
        (["-l", "1", "-p", "sign_gate=abc"], "must be a number"),
        (["-l", "1", "-p", "chord_std=-1"], "chord_std must be a number > 0"),
        (["-l", "1", "-e", "ekf-map", "-p", "order=4.5"], "must be a whole number"),
        (["-l", "1", "-e", "ekf-map", "-p", "guard=1"], "must be true or false"),
        (["-l", "1", "-p", "wheelbase=2"], "give it with --wheelbase"),
        (["-l", "1", "-e", "flat", "-p", "x=1"], "takes no parameters"),
        (["-l", "1", "-e", "kinematic", "-p", "tolerances=abc"], "cannot be given on the command"),
    ],
)
def test_bad_options_get_one_line_error(log_csv: Path, args: list[str], message: str) -> None:
    code, text = _run("estimate", str(log_csv), *args)
    assert code == 1
    assert message in text
    assert len(text.strip().splitlines()) == 1


def test_params_reach_the_estimator(log_csv: Path, tmp_path: Path) -> None:
    one, two = tmp_path / "one.csv", tmp_path / "two.csv"
    assert _run("estimate", str(log_csv), "-l", "1", "-o", str(one))[0] == 0
    code, text = _run(
        "estimate", str(log_csv), "-l", "1", "-o", str(two), "-p", "sign_hypotheses=false"
    )
    assert code == 0, text
    assert one.read_text() != two.read_text()


def test_params_are_typed_from_the_annotations(log_csv: Path, tmp_path: Path) -> None:
    # order is an int: 4.0 is accepted as 4; sign_gate is float | None: none is allowed.
    for extra in (["-e", "ekf-map", "-p", "order=4.0"], ["-p", "sign_gate=none"]):
        code, text = _run(
            "estimate", str(log_csv), "-l", "1", "-o", str(tmp_path / "o.csv"), *extra
        )
        assert code == 0, text


def test_coerce_value_follows_the_declared_type() -> None:
    assert coerce_value("k", "4.0", int) == 4 and isinstance(coerce_value("k", "4", int), int)
    assert coerce_value("k", "3", float) == 3.0 and isinstance(coerce_value("k", "3", float), float)
    assert coerce_value("k", "False", bool) is False
    assert coerce_value("k", "none", float | None) is None
    assert coerce_value("k", "2", str) == "2"
    with pytest.raises(ConfigError, match="cannot be none"):
        coerce_value("k", "none", float)


def test_parse_values() -> None:
    assert parse_params(("a=true", "b=False", "c=none", "d=3", "e=2.5", "f=text")) == {
        "a": True,
        "b": False,
        "c": None,
        "d": 3,
        "e": 2.5,
        "f": "text",
    }


def test_missing_file(tmp_path: Path) -> None:
    code, text = _run("estimate", str(tmp_path / "nope.csv"), "-l", "1")
    assert code == 1 and "no such file" in text


def test_a_diverging_filter_is_a_one_line_error(log_csv: Path) -> None:
    code, text = _run("estimate", str(log_csv), "-l", "1", "-p", "curvature_psd=1e300")
    assert code == 1
    # Since session 9 a standard deviation past 90 deg counts as diverged, which this filter
    # reaches (after every fresh start) before its update fails numerically.
    assert "Error: the estimate diverged" in text and "never ran sanely" in text
    assert "Traceback" not in text


def test_estimate_reports_outliers_and_can_turn_the_gate_off(
    tmp_path: Path, planar_truth: PairTruth
) -> None:
    path, out = tmp_path / "spiky.csv", tmp_path / "est.csv"
    measure(planar_truth, NOISE, np.random.default_rng(0), spike_rate=0.02).to_csv(path)
    code, text = _run("estimate", str(path), "-e", "ekf", "-l", "1.0", "-o", str(out))
    assert code == 0, text
    head, tail = text.split(" sensor reading(s) left out as outliers, on ")
    readings, rows = int(head.split()[-1]), int(tail.split()[0])
    statuses = [row[-1] for row in csv.reader(out.open())][1:]
    assert readings >= rows == statuses.count("outlier") > 20
    code, text = _run(
        "estimate", str(path), "-e", "ekf", "-l", "1.0", "-o", str(out), "-p", "outlier_sigmas=none"
    )
    assert code == 0, text
    assert "left out as outliers" not in text
    assert "outlier" not in [row[-1] for row in csv.reader(out.open())]


def test_outputs_that_would_overwrite_the_log_or_each_other_are_refused(
    log_csv: Path, tmp_path: Path
) -> None:
    before = log_csv.read_bytes()
    out = tmp_path / "est.csv"
    for args in (
        ["-o", str(log_csv)],
        ["-o", str(out), "--plot", str(log_csv)],
        ["-o", str(out), "--plot", str(out)],
    ):
        code, text = _run("estimate", str(log_csv), "-l", "1", *args)
        assert code == 1 and "same file" in text and len(text.strip().splitlines()) == 1, text
    assert log_csv.read_bytes() == before and not out.exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-o", "{log}/x.csv"], "is a file, not a folder"),
        (["-o", ""], "give a file name"),
        (["-o", "{tmp}"], "is a directory"),
        (["--plot", "{tmp}/fig.txt"], "must end in .png, .pdf, .svg"),
        (["--transient", "-1"], "--transient must be a time >= 0"),
        (["--transient", "nan"], "--transient must be a time >= 0"),
        (["-o", "/proc/no/such.csv"], "--output /proc/no/such.csv: cannot "),
    ],
)
def test_unusable_outputs_and_transients_fail_before_the_run(
    log_csv: Path, tmp_path: Path, args: list[str], message: str
) -> None:
    args = [a.format(log=log_csv, tmp=tmp_path) for a in args]
    code, text = _run("estimate", str(log_csv), "-l", "1", *args)
    assert code in (1, 2) and message in text, text  # 2: click's own usage error
    assert "rows," not in text  # before the log is even read


def test_an_output_folder_where_no_file_can_be_created_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """What os.access cannot tell (a read-only mount, /proc): a file is created and removed
    in the folder before any work, and the failure named."""

    def read_only(*args: object, **kwargs: object) -> None:
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(common.tempfile, "TemporaryFile", read_only)
    with pytest.raises(ConfigError, match=r"cannot create a file in .*Read-only file system"):
        common.check_output_file("--output", tmp_path / "est.csv")


def test_a_write_failure_is_a_one_line_error(
    log_csv: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A failure while writing (a disk filling up after the checks passed) is one line."""

    def full_disk(self: object, path: object) -> None:
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(PairEstimates, "to_csv", full_disk)
    out = tmp_path / "est.csv"
    code, text = _run("estimate", str(log_csv), "-l", "1", "-o", str(out))
    assert code == 1 and f"Error: cannot write {out}: No space left on device" in text, text


def test_a_transient_longer_than_the_log_still_writes_the_estimates(
    log_csv: Path, tmp_path: Path
) -> None:
    out = tmp_path / "est.csv"
    code, text = _run("estimate", str(log_csv), "-l", "1", "-o", str(out), "--transient", "100")
    assert code == 0 and "not scored" in text and out.exists()


@pytest.mark.parametrize(
    ("plugin", "message"),
    [
        ("tests.plugins:FailingPairEstimator", "failed on .*ZeroDivisionError: plugin bug"),
        ("tests.plugins:NaNPairEstimator", "non-finite gamma_rear at row 1"),
        ("tests.broken_plugin:X", "importing module 'tests.broken_plugin'.*ZeroDivisionError"),
    ],
)
def test_a_broken_plugin_is_a_one_line_error(log_csv: Path, plugin: str, message: str) -> None:
    code, text = _run("estimate", str(log_csv), "-l", "1", "-e", plugin)
    assert code == 1
    error = [line for line in text.splitlines() if line.startswith("Error: ")]
    assert len(error) == 1 and re.search(message, error[0]), text


def test_running_estimator_wraps_only_foreign_exceptions() -> None:
    log = Path("some/log.csv")
    foreign = r"^estimator 'x' failed on some.log.csv: KeyError"
    with pytest.raises(EstimatorError, match=foreign), common.running_estimator("x", log):
        raise KeyError("k")
    # A plugin's StopIteration too (contextlib.contextmanager would re-raise it bare).
    stop = r"^estimator 'x' failed on some.log.csv: StopIteration"
    with pytest.raises(EstimatorError, match=stop), common.running_estimator("x", log):
        next(iter(()))
    # The package's own errors pass through unchanged, for the command to word them.
    for error in (NumericalError("diverged"), EstimatorError("bad"), ConfigError("typo")):
        with pytest.raises(type(error)) as caught, common.running_estimator("x", log):
            raise error
        assert caught.value is error
    with pytest.raises(KeyboardInterrupt), common.running_estimator("x", log):
        raise KeyboardInterrupt
    # filterpy's and scipy's numerical warnings are silenced inside, not after; others show.
    with warnings.catch_warnings(record=True) as shown:
        warnings.simplefilter("always")
        with common.running_estimator("x", log):
            warnings.warn("ill-conditioned", RuntimeWarning, stacklevel=1)
            warnings.warn("ill-conditioned", LinAlgWarning, stacklevel=1)
            warnings.warn("inside", UserWarning, stacklevel=1)
        warnings.warn("after", RuntimeWarning, stacklevel=1)
    assert [(w.category, str(w.message)) for w in shown] == [
        (UserWarning, "inside"),
        (RuntimeWarning, "after"),
    ]


def test_a_missing_pitch_rate_is_not_a_dropout(tmp_path: Path, planar_truth: PairTruth) -> None:
    gyro = dataclasses.replace(NOISE, pitch_rate_std=0.01)
    log = measure(planar_truth, gyro, np.random.default_rng(0))
    rate = log.pitch_rate.copy()  # type: ignore[union-attr]
    rate[::10] = math.nan
    path, out = tmp_path / "rate.csv", tmp_path / "est.csv"
    dataclasses.replace(log, pitch_rate=rate).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(out))
    assert code == 0, text
    assert "0 dropout row(s)" in text and "pitch rate present (100 empty cell(s))" in text
    assert {row["status"] for row in csv.DictReader(out.open())} <= {"ok", "outlier"}
    # A pitch_rate column without a value is no gyro at all.
    dataclasses.replace(log, pitch_rate=np.full(len(log), math.nan)).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(out))
    assert code == 0 and "pitch rate absent" in text and "pitch rate 0" not in text


def test_truth_with_gaps_is_scored_where_it_is(tmp_path: Path, noisy_log: PairLog) -> None:
    truth = noisy_log.gamma_front.copy()  # type: ignore[union-attr]
    truth[100:120] = math.nan
    path = tmp_path / "truth.csv"
    dataclasses.replace(noisy_log, gamma_front=truth).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(tmp_path / "e.csv"))
    assert code == 0 and "RMS error rear" in text and "nan" not in text, text
    assert "truth present" in text
    empty = np.full(len(noisy_log), math.nan)
    dataclasses.replace(noisy_log, gamma_rear=empty, gamma_front=empty).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(tmp_path / "e.csv"))
    assert code == 0 and "truth columns present but empty" in text, text


def test_a_time_gap_restarts_the_filter_and_is_reported(tmp_path: Path, noisy_log: PairLog) -> None:
    t = noisy_log.t.copy()
    t[500:] += 600.0
    path, out = tmp_path / "gap.csv", tmp_path / "est.csv"
    dataclasses.replace(noisy_log, t=t).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(out))
    assert code == 0 and "started afresh 1 time(s)" in text, text
    rows = list(csv.DictReader(out.open()))
    assert rows[500]["status"] == "restarted"
    assert max(abs(float(r["gamma_front"])) for r in rows) < 0.5 * math.pi


def test_rows_of_empty_cells_are_skipped_and_reported(tmp_path: Path, noisy_log: PairLog) -> None:
    """A spreadsheet's trailing ``,,,`` rows (and one mid-log) were dropped without a word."""
    path, out = tmp_path / "log.csv", tmp_path / "est.csv"
    noisy_log.to_csv(path)
    lines = path.read_text().splitlines(keepends=True)
    width = lines[0].count(",")
    empty = "," * width + "\n"
    lines[51:51] = [empty, " ," * width + "\n"]
    path.write_text("".join([*lines, empty, empty]))
    log = read_log_csv(path)
    assert len(log) == len(noisy_log) and log.skipped_lines == (
        52,
        53,
        len(lines) + 1,
        len(lines) + 2,
    )
    np.testing.assert_array_equal(log.t, noisy_log.t)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(out))
    assert code == 0, text
    assert "skipped 4 row(s) with every cell empty (line(s) 52, 53," in text


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda p: p.write_bytes(b"\x1f\x8b\x08\x00\xff\xfe"), "gzip-compressed"),
        (lambda p: None, "no such file"),
    ],
)
def test_unreadable_logs_say_why(tmp_path: Path, make: object, message: str) -> None:
    path = tmp_path / "log.csv.gz"
    make(path)  # type: ignore[operator]
    code, text = _run("estimate", str(path), "-l", "1")
    assert code == 1 and message in text and len(text.strip().splitlines()) == 1
    code, text = _run("estimate", "-", "-l", "1", "-o", str(tmp_path / "o.csv"))
    assert code == 1 and "standard input is read as /dev/stdin" in text


def test_a_huge_gate_width_is_a_one_line_error(log_csv: Path) -> None:
    """Squared, 1e200 overflowed into a traceback."""
    code, text = _run("estimate", str(log_csv), "-l", "1", "-p", "outlier_sigmas=1e200")
    assert code == 1 and "outlier_sigmas must be a number in (0, 1e+06]" in text
    assert len(text.strip().splitlines()) == 1


def test_time_gaps_are_not_blamed_on_units(tmp_path: Path, noisy_log: PairLog) -> None:
    """29 pauses were reported with 'so many suggest a unit mistake'."""
    t = noisy_log.t + 100.0 * (np.arange(len(noisy_log)) // 100)
    path, out = tmp_path / "gaps.csv", tmp_path / "est.csv"
    dataclasses.replace(noisy_log, t=t).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(out))
    restarts = (len(noisy_log) - 1) // 100
    assert code == 0, text
    assert f"started afresh {restarts} time(s): {restarts} after a time gap" in text
    assert "unit mistake" not in text


@pytest.mark.parametrize("estimator", ["ekf", "ekf-map", "ekf-paper"])
def test_a_long_run_of_empty_rows_is_held_not_extrapolated(
    tmp_path: Path, noisy_log: PairLog, estimator: str
) -> None:
    """Predicted through 30 s of rows with no reading, ekf's front angle drifted to 86° (a
    review's log). Past MAX_GAP the estimate is held, its σ at least 30°, and the row after
    starts afresh."""
    gap = slice(200, 700)  # 10 s at 50 Hz
    empty = {name: getattr(noisy_log, name).copy() for name in ("pitch", "v_rear", "v_front")}
    for values in empty.values():
        values[gap] = np.nan
    path, out = tmp_path / "drop.csv", tmp_path / "est.csv"
    dataclasses.replace(noisy_log, **empty).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-e", estimator, "-o", str(out))
    assert code == 0, text
    rows = list(csv.DictReader(out.open()))
    held = rows[200 + 5 * 50 + 1 : 700]  # past 5 s of the run
    first = (float(held[0]["gamma_rear"]), float(held[0]["gamma_front"]))
    for r in held:
        assert (float(r["gamma_rear"]), float(r["gamma_front"])) == first
        assert float(r["gamma_front_std"]) >= math.radians(30.0) - 1e-12
        assert r["status"] == "dropout"
    assert len(held) > 200 and rows[700]["status"] == "restarted"
    assert "1 after a time gap over 5 s or a run of rows with no reading" in text
    assert max(abs(float(r["gamma_front"])) for r in rows[gap]) < math.radians(60.0)


def test_runs_of_empty_rows_shorter_than_the_gap_are_not_divergences(tmp_path: Path) -> None:
    """ekf-map's spread passed 90° about 3 s into a run of rows with no reading: each of a
    log's 4.5 s pauses counted as a divergence, and the summary blamed the units."""
    rng = np.random.default_rng(0)
    t, rows = 0.0, ["t,pitch,v_rear,v_front"]
    for run in range(9):
        for _ in range(300):  # 6 s of readings
            pitch = 0.1 * math.sin(0.5 * t) + rng.normal(0, 0.005)
            v = 0.1 + rng.normal(0, 0.003, 2)
            rows.append(f"{t:.3f},{pitch:.5f},{v[0]:.5f},{v[1]:.5f}")
            t += 0.02
        for _ in range(225 if run < 8 else 0):  # 4.5 s of rows with no reading
            rows.append(f"{t:.3f},,,")
            t += 0.02
    path = tmp_path / "pauses.csv"
    path.write_text("\n".join(rows) + "\n")
    for estimator in ("ekf", "ekf-map", "ekf-paper"):
        out = tmp_path / f"{estimator}.csv"
        code, text = _run("estimate", str(path), "-l", "0.2", "-e", estimator, "-o", str(out))
        assert code == 0, text
        assert "from a diverged estimate" not in text, (estimator, text)
        assert "unit mistake" not in text
        est = list(csv.DictReader(out.open()))
        assert all(abs(float(r["gamma_front"])) < 0.5 * math.pi for r in est)


def test_restarts_are_counted_by_cause(noisy_log: PairLog) -> None:
    """A time gap counted as one; a reset forgets the counts."""
    from traction.estimation import make_pair_estimator
    from traction.estimation.kalman import GAP

    ms = list(noisy_log.measurements())
    later = [dataclasses.replace(m, t=m.t + 600.0) for m in ms[500:]]  # a 10-minute pause
    for name in ("ekf", "ekf-map", "ekf-paper"):
        est = make_pair_estimator(name, 1.0, NOISE)
        for m in [*ms[:500], *later]:
            est.step(m)
        assert est.restart_causes == {GAP: 1}, name  # type: ignore[attr-defined]
        est.reset()
        assert est.restart_causes == {}  # type: ignore[attr-defined]


def test_a_time_stamp_going_back_after_a_held_run_is_refused(noisy_log: PairLog) -> None:
    """After a fresh start the filter's own last stamp was forgotten: a row stamped before the
    held run's rows passed silently."""
    from traction.errors import MeasurementError
    from traction.estimation import make_pair_estimator

    ms = list(noisy_log.measurements())
    for name in ("ekf", "ekf-map", "ekf-paper"):
        est = make_pair_estimator(name, 1.0, NOISE)
        for m in ms[:300]:
            est.step(m)
        for k in range(300, 700):  # 8 s of rows with no reading
            est.step(dataclasses.replace(ms[k], pitch=math.nan, v_rear=math.nan, v_front=math.nan))
        with pytest.raises(MeasurementError, match="non-decreasing"):
            est.step(ms[500])  # 4 s back


def test_outputs_get_ordinary_file_permissions(log_csv: Path, tmp_path: Path) -> None:
    out, fig = tmp_path / "est.csv", tmp_path / "fig.png"
    old = os.umask(0o022)
    try:
        code, _ = _run("estimate", str(log_csv), "-l", "1", "-o", str(out), "--plot", str(fig))
    finally:
        os.umask(old)
    assert code == 0
    assert stat.S_IMODE(out.stat().st_mode) == stat.S_IMODE(fig.stat().st_mode) == 0o644
    out.chmod(0o640)  # a re-run keeps the file's own permissions
    assert _run("estimate", str(log_csv), "-l", "1", "-o", str(out))[0] == 0
    assert stat.S_IMODE(out.stat().st_mode) == 0o640


def test_a_closed_pipe_does_not_cost_the_output_file(log_csv: Path, tmp_path: Path) -> None:
    out = tmp_path / "est.csv"
    command = [sys.executable, "-m", "traction", "estimate", str(log_csv), "-l", "1"]
    proc = subprocess.Popen([*command, "-o", str(out)], stdout=subprocess.PIPE)
    assert proc.stdout is not None
    proc.stdout.readline()
    proc.stdout.close()  # like `| head -1`
    assert proc.wait(timeout=120) == 0
    assert len(out.read_text().splitlines()) == 1001


def test_unit_mistakes_the_format_cannot_show_get_warnings(
    tmp_path: Path, planar_truth: PairTruth
) -> None:
    gyro = dataclasses.replace(NOISE, pitch_rate_std=0.01)
    log = measure(planar_truth, gyro, np.random.default_rng(0))
    assert unit_warnings(log) == []
    in_degrees = dataclasses.replace(log, pitch_rate=np.degrees(log.pitch_rate))
    (warning,) = unit_warnings(in_degrees)
    assert "pitch_rate looks like deg/s" in warning
    flipped = dataclasses.replace(log, pitch_rate=-log.pitch_rate)  # or a pitch nose-down
    (warning,) = unit_warnings(flipped)
    assert "pitch and pitch_rate disagree in sign" in warning
    # t in ms on a log fast enough (2 kHz) for its median step to pass the format check.
    (warning,) = unit_warnings(dataclasses.replace(log, t=1000.0 * log.t))
    assert "t looks like milliseconds" in warning
    # Every column has values, but never all on one row.
    odd = np.arange(len(log)) % 2 == 1
    pitch = np.where(odd, math.nan, log.pitch)
    v_rear, v_front = (np.where(odd, v, math.nan) for v in (log.v_rear, log.v_front))
    path = tmp_path / "apart.csv"
    PairLog(log.t, pitch, v_rear, v_front).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(tmp_path / "e.csv"))
    assert code == 0 and "every row is a dropout and nothing was estimated" in text
    # A column without any value is a missing sensor, not a log of dropouts.
    nothing = np.full(len(log), math.nan)
    PairLog(log.t, nothing, nothing, nothing).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(tmp_path / "e.csv"))
    assert code == 1 and "column pitch has no values" in text


def test_a_pitch_in_degrees_within_pi_gets_a_warning(planar_truth: PairTruth) -> None:
    # A gentle terrain: every pitch logged in degrees stays under 3.14, so the format check
    # (|pitch| > pi) cannot see it; the noise (0.5 deg -> "0.5 rad") and a gyro can.
    gentle = dataclasses.replace(
        planar_truth, pitch=0.1 * planar_truth.pitch, pitch_rate=0.1 * planar_truth.pitch_rate
    )
    noise = SensorNoise(math.radians(0.5), 0.002, 0.01)
    log = measure(gentle, noise, np.random.default_rng(0))
    assert unit_warnings(log) == []
    degrees = dataclasses.replace(log, pitch=np.degrees(log.pitch))
    assert float(np.max(np.abs(degrees.pitch))) < math.pi
    # One warning, giving both reasons (there were two warnings for one mistake).
    (warning,) = unit_warnings(degrees)
    assert "is it in degrees" in warning
    assert "times what pitch_rate integrates to (1 with both in radians, 57.3" in warning
    # The gyro's evidence alone, where neither the noise nor the largest pitch gives it away.
    flatter = dataclasses.replace(
        planar_truth, pitch=0.04 * planar_truth.pitch, pitch_rate=0.04 * planar_truth.pitch_rate
    )
    quiet = measure(flatter, SensorNoise(math.radians(0.05), 0.002, 0.01), np.random.default_rng(0))
    quiet = dataclasses.replace(quiet, pitch=np.degrees(quiet.pitch))
    assert float(np.max(np.abs(quiet.pitch))) < 1.0
    (warning,) = unit_warnings(quiet)
    assert warning.startswith("pitch looks like degrees: it changes")
    # Both in degrees: the gain is 1 again, but the noise still shows.
    both = dataclasses.replace(degrees, pitch_rate=np.degrees(log.pitch_rate))
    assert any("is it in degrees" in w for w in unit_warnings(both))


def test_a_short_log_warns_that_its_noise_estimate_is_unreliable(
    tmp_path: Path, noisy_log: PairLog
) -> None:
    short = dataclasses.replace(
        noisy_log,
        **{
            f.name: getattr(noisy_log, f.name)[:20]
            for f in dataclasses.fields(noisy_log)
            if getattr(noisy_log, f.name) is not None
        },
    )
    path = tmp_path / "short.csv"
    short.to_csv(path)
    out = str(tmp_path / "e.csv")
    code, text = _run("estimate", str(path), "-l", "1", "-o", out)
    assert code == 0 and "estimated from only 20 row(s)" in text and "--pitch-noise" in text
    code, text = _run(
        "estimate", str(path), "-l", "1", "-o", out, "--pitch-noise", "3", "--speed-noise", "0.002"
    )
    assert code == 0 and "estimated from only" not in text


def test_wild_closed_form_rows_are_a_note_not_a_divergence(log_csv: Path, tmp_path: Path) -> None:
    # The closed form on a noisy log gives some angles past 90 deg: expected, not a unit mistake.
    code, text = _run(
        "estimate", str(log_csv), "-l", "1", "-e", "kinematic", "-o", str(tmp_path / "k.csv")
    )
    assert code == 0
    assert "no model to hold it back" in text and "has diverged" not in text


def test_comment_lines_are_skipped(tmp_path: Path) -> None:
    path = tmp_path / "commented.csv"
    rows = "".join(f"{0.02 * k},0.01,0.1,0.1\n" for k in range(30))
    path.write_text("# logged by rover 7\n# units: s, rad, m/s\nt,pitch,v_rear,v_front\n" + rows)
    log = read_log_csv(path)
    assert len(log) == 30 and log.t[1] == pytest.approx(0.02)
    # A quote in a comment opened a quoted cell that ran to the end of the file ("empty").
    quoted = tmp_path / "quoted.csv"
    quoted.write_text('\n# note: "x, y\n\nt,pitch,v_rear,v_front\n' + rows + "0.6,x,0.1,0.1\n")
    with pytest.raises(LogFormatError, match="row 35, column 'pitch'"):
        read_log_csv(quoted)
    quoted.write_text('# note: "x, y\nt,pitch,v_rear,v_front\n' + rows)
    assert len(read_log_csv(quoted)) == 30
    # After the header a '#' cell is a bad cell, not a comment: no row may vanish.
    bad = tmp_path / "na.csv"
    bad.write_text("t,pitch,v_rear,v_front\n0,0.01,0.1,0.1\n#N/A,0.01,0.1,0.1\n")
    with pytest.raises(LogFormatError, match="row 3"):
        read_log_csv(bad)


def test_an_output_through_a_symbolic_link_keeps_the_link(log_csv: Path, tmp_path: Path) -> None:
    # The write through a temporary file and a rename replaced the link by a file.
    target, link = tmp_path / "target.csv", tmp_path / "link.csv"
    target.write_text("old\n")
    link.symlink_to(target)
    code, text = _run("estimate", str(log_csv), "-l", "1", "-e", "flat", "-o", str(link))
    assert code == 0, text
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text().startswith(",".join(ESTIMATE_COLUMNS))


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs named pipes (POSIX)")
def test_an_output_that_is_a_pipe_or_a_device_is_refused(log_csv: Path, tmp_path: Path) -> None:
    # A named pipe given as --output was replaced by a file (its reader then blocked for
    # ever); as root, -o /dev/stdout would have replaced the system's /dev/stdout.
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    for out in (fifo, Path(os.devnull)):
        code, text = _run("estimate", str(log_csv), "-l", "1", "-e", "flat", "-o", str(out))
        assert code == 1 and "is not a regular file" in text, text
        assert "rows," not in text  # refused before the log is read
    assert stat.S_ISFIFO(fifo.stat().st_mode)


def test_a_huge_cell_or_header_gives_a_short_one_line_error(tmp_path: Path) -> None:
    # A cell past the csv module's 131072-character limit was a traceback; a non-CSV file
    # echoed its whole first line into the error.
    huge = tmp_path / "huge.csv"
    huge.write_text('t,pitch,v_rear,v_front,note\n0,0,0,0,"' + "x" * 200_000 + '"\n')
    code, text = _run("estimate", str(huge), "-l", "1")
    assert code == 1 and "line 2 cannot be read as CSV" in text, text
    wide = tmp_path / "wide.csv"
    wide.write_text('{"a": "' + "y" * 5000 + '"}\n')
    code, text = _run("estimate", str(wide), "-l", "1")
    assert code == 1 and "missing column(s)" in text and "…" in text
    assert len(text) < 600


def test_a_comment_after_the_header_is_named(tmp_path: Path) -> None:
    path = tmp_path / "c.csv"
    path.write_text("t,pitch,v_rear,v_front\n0,0,0,0\n# pause\n0.02,0,0,0\n")
    code, text = _run("estimate", str(path), "-l", "1")
    assert code == 1 and "only skipped before the header" in text, text


def test_the_noise_param_points_to_the_noise_options(log_csv: Path) -> None:
    # The value was type-checked first, so the hint never showed.
    code, text = _run("estimate", str(log_csv), "-l", "1", "-p", "noise=1")
    assert code == 1 and "give it with --pitch-noise/--speed-noise" in text, text


def test_kinematic_flags_its_warm_up_rows_as_such(log_csv: Path, tmp_path: Path) -> None:
    # They were flagged 'stationary' while the rover moved at 0.2 m/s.
    out = tmp_path / "k.csv"
    code, text = _run("estimate", str(log_csv), "-l", "1", "-e", "kinematic", "-o", str(out))
    assert code == 0, text
    with out.open() as f:
        statuses = [row["status"] for row in csv.DictReader(f)]
    assert statuses[0] == "warm-up" and "stationary" not in statuses[:5]


def test_a_loop_of_links_as_the_output_is_a_one_line_error(log_csv: Path, tmp_path: Path) -> None:
    a, b = tmp_path / "a", tmp_path / "b"
    a.symlink_to(b)
    b.symlink_to(a)
    code, text = _run("estimate", str(log_csv), "-l", "1", "-e", "flat", "-o", str(a))
    assert code == 1 and "cannot be followed" in text, text


def test_a_pair_plugin_overriding_run_without_progress_still_runs(
    log_csv: Path, tmp_path: Path
) -> None:
    out = tmp_path / "batch.csv"
    code, text = _run(
        "estimate",
        str(log_csv),
        "-e",
        "tests.plugins:BatchPairEstimator",
        "-l",
        "1.0",
        "-o",
        str(out),
    )
    assert code == 0, text
    assert len(out.read_text().splitlines()) == 1 + len(read_log_csv(log_csv).t)


def test_a_pitch_in_degrees_on_gentle_ground_with_little_noise_gets_a_warning(
    planar_truth: PairTruth,
) -> None:
    # Pitch under 3 deg and 0.05 deg of noise: in degrees it stays inside ±pi and its noise
    # under 5 "rad"-degrees, but no wheeled vehicle pitches past 1 rad.
    gentle = dataclasses.replace(
        planar_truth, pitch=0.15 * planar_truth.pitch, pitch_rate=0.15 * planar_truth.pitch_rate
    )
    log = measure(gentle, SensorNoise(math.radians(0.05), 0.002), np.random.default_rng(0))
    assert unit_warnings(log) == []
    degrees = dataclasses.replace(log, pitch=np.degrees(log.pitch))
    assert 1.0 < float(np.max(np.abs(degrees.pitch))) < math.pi
    (warning,) = unit_warnings(degrees)
    assert "steeper than ground a wheeled vehicle drives on: is it in degrees?" in warning


def test_outputs_that_are_the_log_under_another_name_or_stdout_are_refused(
    log_csv: Path, tmp_path: Path
) -> None:
    linked = tmp_path / "linked.csv"
    os.link(log_csv, linked)
    before = log_csv.read_bytes()
    code, text = _run("estimate", str(log_csv), "-l", "1", "-o", str(linked))
    assert code == 1 and "is the same file as the log" in text, text
    code, text = _run("estimate", str(log_csv), "-l", "1", "-o", "-")
    assert code == 1 and "standard output is not supported" in text, text
    assert log_csv.read_bytes() == before and not Path("-").exists()


def test_a_log_read_from_a_pipe_needs_an_output_name(log_csv: Path, tmp_path: Path) -> None:
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    code, text = _run("estimate", str(fifo), "-l", "1")
    assert code == 1 and "not a regular file (a pipe?): give --output" in text, text
    out = tmp_path / "from-pipe.csv"
    cmd = [sys.executable, "-m", "traction", "estimate", str(fifo), "-l", "1", "-o", str(out)]
    with subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True) as run:
        # Open the pipe without blocking (a command that never opens it fails the test, not
        # hangs it), then write it whole.
        deadline = time.monotonic() + 120.0
        fd = -1
        while fd < 0:
            try:
                fd = os.open(fifo, os.O_WRONLY | os.O_NONBLOCK)
            except OSError:  # ENXIO: nobody reads the pipe yet
                time.sleep(0.05)
            if fd < 0 and (run.poll() is not None or time.monotonic() > deadline):
                pytest.fail("the command never opened the pipe")
        os.set_blocking(fd, True)
        with os.fdopen(fd, "wb") as pipe:
            pipe.write(log_csv.read_bytes())
        text, _ = run.communicate(timeout=300)
    assert run.returncode == 0, text
    reference = tmp_path / "from-file.csv"
    code, _ = _run("estimate", str(log_csv), "-l", "1", "-o", str(reference))
    assert code == 0 and out.read_text() == reference.read_text()


def test_partial_truth_is_scored_per_wheel_over_the_rows_it_covers(
    tmp_path: Path, noisy_log: PairLog
) -> None:
    rear = noisy_log.gamma_rear.copy()
    rear[300:400] = math.nan  # rear truth missing for 2 s; front complete
    path = tmp_path / "partial.csv"
    dataclasses.replace(noisy_log, gamma_rear=rear).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(tmp_path / "e.csv"))
    assert code == 0, text
    line = next(x for x in text.splitlines() if "RMS error" in x)
    rows = len(noisy_log)  # no transient unless --transient is given
    assert f"(over {rows - 100} of {rows} rows), front " in line, line
    full = tmp_path / "full.csv"
    noisy_log.to_csv(full)
    code, text = _run("estimate", str(full), "-l", "1", "-o", str(tmp_path / "f.csv"))
    reference = next(x for x in text.splitlines() if "RMS error" in x)
    # The front wheel is scored over every row, as with the whole truth.
    assert line.split(", front ")[1] == reference.split(", front ")[1], (line, reference)
    assert "over" not in reference


def test_the_pair_plot_breaks_its_lines_at_a_gap_in_the_log(
    noisy_log: PairLog, monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    import traction.plots as plots
    from traction.estimation import PAIR_ESTIMATORS

    late = noisy_log.t >= 10.0
    gapped = dataclasses.replace(noisy_log, t=np.where(late, noisy_log.t + 30.0, noisy_log.t))
    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE).run(gapped)
    figures: list[object] = []

    def keep(fig: object, path: object) -> Path:
        figures.append(fig)
        return Path(str(path))

    monkeypatch.setattr(plots, "save_figure", keep)
    plots.plot_pair_estimates(gapped, {"ekf": est}, tmp_path / "p.png")
    (fig,) = figures
    for ax in fig.axes:  # type: ignore[attr-defined]
        lines = ax.get_lines()
        assert len(lines) == 2  # the estimate and the truth
        for line in lines:
            x, y = np.asarray(line.get_xdata()), np.asarray(line.get_ydata())
            assert len(x) == len(gapped) + 1 and np.count_nonzero(np.isnan(y)) == 1
            assert x[np.isnan(y)][0] > 10.0 and x[np.isnan(y)][0] < 40.0
    plots.plt.close(fig)  # type: ignore[arg-type]


def test_speeds_no_rigid_pair_gives_become_dropouts_with_a_warning(
    tmp_path: Path, noisy_log: PairLog
) -> None:
    from traction.estimation.log import implausible_speeds

    assert not np.any(implausible_speeds(noisy_log, NOISE.speed_std))
    v_front = noisy_log.v_front.copy()
    v_front[300:400] = 0.0  # a stuck encoder for 2 s
    v_front[600:610] = 0.0  # and for 0.2 s: left to the outlier gate
    v_rear = noisy_log.v_rear.copy()
    v_rear[800:830] *= -1.0  # a wheel reading backwards for 0.6 s
    stuck = dataclasses.replace(noisy_log, v_rear=v_rear, v_front=v_front)
    bad = implausible_speeds(stuck, NOISE.speed_std)
    assert np.flatnonzero(bad).tolist() == [*range(300, 400), *range(800, 830)]
    path, out = tmp_path / "stuck.csv", tmp_path / "out.csv"
    stuck.to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(out))
    assert code == 0, text
    assert "warning: on 130 row(s) (t 6–7.98 s, t 16–16.58 s) one wheel speed" in text, text
    status = [r["status"] for r in csv.DictReader(out.open())]
    assert {status[k] for k in range(300, 400)} == {"dropout"}
    assert {status[k] for k in range(800, 830)} == {"dropout"}
    assert "dropout" not in status[600:610]


def test_a_speed_logged_with_the_wrong_sign_or_from_stdin_without_output_is_refused(
    tmp_path: Path, noisy_log: PairLog
) -> None:
    path = tmp_path / "flipped.csv"
    dataclasses.replace(noisy_log, v_rear=-noisy_log.v_rear).to_csv(path)
    code, text = _run("estimate", str(path), "-l", "1", "-o", str(tmp_path / "e.csv"))
    assert code == 1 and "opposite signs on 1000 of the 1000 rows" in text, text
    assert "is one encoder's sign flipped?" in text
    code, text = _run("estimate", "/dev/stdin", "-l", "1")
    assert code == 1 and "give --output" in text, text


def test_estimate_reports_the_innovation_check_and_warns_where_the_log_does_not_fit(
    tmp_path: Path, noisy_log: PairLog
) -> None:
    fits, off = tmp_path / "fits.csv", tmp_path / "off.csv"
    noisy_log.to_csv(fits)
    dataclasses.replace(noisy_log, v_front=1.05 * noisy_log.v_front).to_csv(off)
    code, text = _run("estimate", str(fits), "-e", "ekf", "-l", "1.0", "-o", str(tmp_path / "a"))
    assert code == 0, text
    assert re.search(r"innovation check: mean squared normalised innovation pitch 0\.\d\d", text)
    assert "disagree" not in text
    assert "consistent with equal scales" in text and "speed_scale_std=none" in text
    # Taking the speeds as equally scaled, the filter does not fit the 5 % log.
    code, text = _run(
        "estimate", str(off), "-e", "ekf", "-l", "1.0", "-o", str(tmp_path / "b"),
        "-p", "speed_scale_std=none",
    )  # fmt: skip
    assert code == 0, text
    assert "warning: the pitch readings disagree with the filter's predictions" in text
    assert "--wheelbase" in text and "1 % apart" in text and "speed_scale_std" in text
    assert "the front speed reads" not in text
    # By default it learns the front speed's scale, and fits the log again.
    code, text = _run("estimate", str(off), "-e", "ekf", "-l", "1.0", "-o", str(tmp_path / "d"))
    assert code == 0, text
    assert "innovation check" in text and "disagree" not in text
    learned = re.search(r"the front speed reads (\d\.\d+) ± (\d\.\d+) times the rear's", text)
    assert learned is not None, text
    assert abs(float(learned[1]) - 1.05) < 0.005 and float(learned[2]) < 0.005
    assert "consistent with equal scales" not in text
    # It says how to start from the learned scale on the next log, and that works.
    reuse = re.search(r"-p (speed_scale_mean=\S+) -p (speed_scale_std=\S+)", text)
    assert reuse is not None, text
    assert abs(float(reuse[1].split("=")[1]) - 1.05) < 0.005
    code, text = _run(
        "estimate", str(off), "-e", "ekf", "-l", "1.0", "-o", str(tmp_path / "f"),
        "-p", reuse[1], "-p", reuse[2],
    )  # fmt: skip
    assert code == 0 and "disagree" not in text, text
    again = re.search(r"the front speed reads (\d\.\d+) ± (\d\.\d+) times the rear's", text)
    assert again is not None and abs(float(again[1]) - float(learned[1])) < float(learned[2])
    # With the gate off the check stays.
    code, text = _run(
        "estimate", str(off), "-e", "ekf", "-l", "1.0", "-o", str(tmp_path / "e"),
        "-p", "outlier_sigmas=none", "-p", "speed_scale_std=none",
    )  # fmt: skip
    assert code == 0 and "warning: the pitch readings disagree" in text, text
    # No gate, no statistics: ekf-paper says nothing of it.
    code, text = _run(
        "estimate", str(off), "-e", "ekf-paper", "-l", "1.0", "-o", str(tmp_path / "c")
    )
    assert code == 0, text
    assert "innovation" not in text


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-l", "abc"], "Invalid value for '--wheelbase' / '-l': 'abc' is not a valid float."),
        ([], "Missing option '--wheelbase' / '-l'."),
    ],
)
def test_a_command_line_that_does_not_parse_is_one_line(
    log_csv: Path, args: list[str], message: str
) -> None:
    code, text = _run("estimate", str(log_csv), *args)
    assert code == 2
    assert text.strip().splitlines() == [f"Error: {message} (see 'traction estimate --help')"], text


def test_a_rerun_says_it_replaced_the_default_output(log_csv: Path) -> None:
    # The earlier run's estimates at the default name (log.flat.csv) went without a word.
    code, first = _run("estimate", str(log_csv), "-l", "1", "-e", "flat")
    assert code == 0 and f"wrote {log_csv.with_name('log.flat.csv')}\n" in first, first
    code, again = _run("estimate", str(log_csv), "-l", "1", "-e", "flat")
    assert code == 0 and "log.flat.csv (replacing the file that was there)" in again, again


def test_a_random_pair_estimator_is_seeded_by_seed(log_csv: Path, tmp_path: Path) -> None:
    def rear(seed: int) -> list[str]:
        out = tmp_path / f"jitter-{seed}.csv"
        code, text = _run(
            "estimate", str(log_csv), "-l", "1", "-e", "tests.plugins:JitterPairEstimator",
            "--seed", str(seed), "-o", str(out),
        )  # fmt: skip
        assert code == 0, text
        with out.open() as f:
            return [row["gamma_rear"] for row in csv.DictReader(f)]

    assert rear(3) == rear(3) and rear(3) != rear(4)


def test_settings_are_typed_by_defaults_and_literals_too() -> None:
    # An unannotated `gain=1.0` took -p gain=abc as the text 'abc'; a Literal could not be
    # given at all.
    from traction.cli.estimate import declared_types

    def factory(
        wheelbase: float,
        noise: object,
        *,
        gain=1.0,  # (unannotated on purpose)
        mode: typing.Literal["lp", "proximal"] = "lp",
        order: typing.Literal[1, 2] | None = 1,
    ) -> None:
        del wheelbase, noise, gain, mode, order

    types = declared_types(factory)
    assert parse_params(("gain=2", "mode=proximal", "order=2"), types) == {
        "gain": 2.0,
        "mode": "proximal",
        "order": 2,
    }
    assert parse_params(("order=none",), types) == {"order": None}
    with pytest.raises(ConfigError, match="--param gain must be a number, got 'abc'"):
        parse_params(("gain=abc",), types)
    with pytest.raises(ConfigError, match="--param mode must be one of lp, proximal, got 'qp'"):
        parse_params(("mode=qp",), types)

    # An int default takes any number: whole ones (20.0, 1e2) as int, a count's needs.
    def counted(wheelbase: float, noise: object, *, window=5, label="a") -> None:
        del wheelbase, noise, window, label

    types = declared_types(counted)
    assert parse_params(("window=20.0", "label=none"), types) == {"window": 20, "label": "none"}
    assert type(parse_params(("window=1e2",), types)["window"]) is int
    assert parse_params(("window=0.5",), types) == {"window": 0.5}
    with pytest.raises(ConfigError, match="must be a finite number"):
        parse_params(("window=nan",), types)


def test_a_random_estimator_needing_its_rng_takes_settings_too(
    log_csv: Path, tmp_path: Path
) -> None:
    # Its settings were checked by building it without the rng it needs.
    code, text = _run(
        "estimate", str(log_csv), "-l", "1", "-e", "tests.plugins:NeedsRngPairEstimator",
        "-p", "gain=2", "-o", str(tmp_path / "n.csv"),
    )  # fmt: skip
    assert code == 0, text


def test_a_pair_estimator_built_without_its_base_init_is_named(log_csv: Path) -> None:
    code, text = _run(
        "estimate", str(log_csv), "-l", "1", "-e", "tests.plugins:NoSuperPairEstimator"
    )
    assert code == 1 and "was built without its base class's __init__" in text, text
    assert "Traceback" not in text


def test_rng_is_never_a_setting() -> None:
    # Refused only where it was annotated; an unannotated rng=None took -p rng=3 as 3.
    with pytest.raises(ConfigError, match="comes from --seed"):
        parse_params(("rng=3",), {})


@pytest.mark.parametrize("estimator", ["ekf", "ekf-paper", "kinematic"])
def test_corrupt_speed_cells_are_warned_of_quietly(
    tmp_path: Path, noisy_log: PairLog, estimator: str
) -> None:
    """Speeds of 1e20 and 1e308 m/s in a log (corrupt cells): one warning per column naming
    the count and the largest, no numpy warning on the terminal, finite estimates, and the
    noise estimated from the log as without them."""
    v_rear, v_front = noisy_log.v_rear.copy(), noisy_log.v_front.copy()
    v_rear[300:303] = 1e308
    v_front[700] = -1e20
    path, clean_path = tmp_path / "corrupt.csv", tmp_path / "clean.csv"
    dataclasses.replace(noisy_log, v_rear=v_rear, v_front=v_front).to_csv(path)
    noisy_log.to_csv(clean_path)
    out = tmp_path / "out.csv"
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        code, text = _run("estimate", str(path), "-e", estimator, "-l", "1", "-o", str(out))
        clean_code, clean = _run("estimate", str(clean_path), "-e", estimator, "-l", "1")
    assert code == 0, text
    assert clean_code == 0 and "cell(s)" not in clean, clean
    lines = text.splitlines()
    rear = [s for s in lines if "v_rear cell(s)" in s]
    front = [s for s in lines if "v_front cell(s)" in s]
    assert len(rear) == 1 and "3 v_rear cell(s) give a wheel speed past 100 m/s" in rear[0]
    assert "the largest 1e+308" in rear[0]
    assert len(front) == 1 and "1 v_front cell(s)" in front[0] and "-1e+20" in front[0]

    def noise(text: str) -> list[float]:
        line = next(s for s in text.splitlines() if s.startswith("noise (from the log)"))
        return [float(v) for v in re.findall(r"(\d+(?:\.\d+)?(?:e-?\d+)?) (?:deg|m/s)", line)]

    # The differences beside the corrupt cells are left out: a robust estimate moves by a hair.
    assert len(noise(text)) == 2
    np.testing.assert_allclose(noise(text), noise(clean), rtol=0.02)
    estimates = np.loadtxt(out, delimiter=",", skiprows=1, usecols=(1, 2, 3, 4))
    assert np.all(np.isfinite(estimates))


def test_a_corrupt_pitch_rate_is_warned_of_and_does_not_hang(
    tmp_path: Path, noisy_log: PairLog
) -> None:
    """Three pitch-rate cells of 1e308 rad/s: the pitch-rate units check integrated them to
    inf, and least squares on that column never returned (LAPACK looped: `traction estimate`
    hung). Run in a child process with a time limit, so that a hang fails the test."""
    rate = np.gradient(noisy_log.pitch, noisy_log.t)
    rate[300:303] = 1e308
    path = tmp_path / "rate.csv"
    dataclasses.replace(noisy_log, pitch_rate=rate).to_csv(path)
    done = subprocess.run(
        [sys.executable, "-m", "traction", "estimate", str(path), "-e", "ekf", "-l", "1"],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert "3 pitch_rate cell(s) are past 100 rad/s" in done.stdout
    assert "read them as missing" in done.stdout
