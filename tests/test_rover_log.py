"""Rover sensor logs: the CSV format, replaying a closed-loop trial offline, and
``traction estimate-rover`` end to end with its bad inputs."""

from __future__ import annotations

import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from traction.cli import main
from traction.cli.estimate_rover import noise_flags
from traction.errors import (
    ConfigError,
    EstimatorError,
    LogFormatError,
    MeasurementError,
    UnknownNameError,
)
from traction.estimation import (
    ESTIMATORS,
    EstimateStatus,
    RoverEstimate,
    RoverEstimates,
    RoverLog,
    RoverMeasurement,
    estimate_rover_noise,
    read_rover_log_csv,
    rts_smooth_rover,
    run_rover_estimator,
)
from traction.estimation.rover_log import ROVER_REQUIRED_COLUMNS, WHEELS
from traction.rover import PRESETS, load_rover
from traction.sim.world import World
from traction.trials.runner import TrialResult, TrialSpec, run_trial
from traction.trials.scenario import load_scenario


def _cli(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception  # a traceback would have reached the user
    return result.exit_code, result.output


@pytest.fixture(scope="module")
def trial() -> TrialResult:
    """A short closed-loop climb of incline-20 with ekf (a gyro; joint rates not measured),
    with 10 % of the samples dropped (all channels NaN) and 1 % spikes."""
    sc = load_scenario("incline-20").with_params(
        {
            "goal.distance": 0.15,
            "goal.timeout": 8.0,
            "start_x": 0.25,
            "faults.dropout_rate": 0.1,
            "faults.spike_rate": 0.01,
        }
    )
    result = run_trial(TrialSpec(sc, "ekf", "traction-qp", seed=3))
    assert result.summary.outcome == "success", result.summary.error
    return result


@pytest.fixture(scope="module")
def sensors_csv(trial: TrialResult, tmp_path_factory: pytest.TempPathFactory) -> Path:
    assert trial.series is not None
    path = tmp_path_factory.mktemp("rover") / "sensors.csv"
    trial.series.sensor_log().to_csv(path)
    return path


def _world_noise(trial: TrialResult) -> object:
    sc = trial.spec.scenario
    world = World.from_scenario(PRESETS[sc.rover], sc, trial.spec.seed)
    try:
        return world.sensor_noise()
    finally:
        world.close()


def test_replaying_a_trials_sensor_log_gives_its_estimates_exactly(
    trial: TrialResult, sensors_csv: Path
) -> None:
    """What the closed loop's estimator saw, written to CSV and read back, gives the very same
    estimates offline: the log format loses nothing the estimator uses."""
    assert trial.series is not None
    log = read_rover_log_csv(sensors_csv)
    assert len(log) == trial.summary.steps
    assert log.pitch_rate is not None and log.rocker_rates is None and log.has_truth
    assert np.count_nonzero(log.dropout) > 5  # the dropouts are replayed too
    est = ESTIMATORS.make("ekf", PRESETS["fsrl-microrover"], _world_noise(trial))
    result = run_rover_estimator(est, log)
    np.testing.assert_array_equal(result.contact_angles, trial.series.array("estimated_angles"))
    np.testing.assert_array_equal(result.contact_angle_std, trial.series.array("estimated_std"))
    # Scored on the rows where a wheel touches the ground, as the trial's summary is.
    np.testing.assert_allclose(result.rms_error(log), trial.summary.angle_rms, rtol=1e-12)


def test_a_rover_log_round_trips_through_csv(tmp_path: Path) -> None:
    rng = np.random.default_rng(1)
    n = 40
    ms = [
        RoverMeasurement(
            t=0.02 * i,
            body_pitch=float(rng.normal(0, 0.1)),
            body_pitch_rate=math.nan,
            rocker_angles=rng.normal(0, 0.1, 2),
            bogie_angles=rng.normal(0, 0.1, 2),
            wheel_rates=rng.normal(3, 0.1, 6),
            bogie_rates=rng.normal(0, 0.1, 2),
        )
        for i in range(n)
    ]
    truth = rng.normal(0, 0.2, (n, 6))
    truth[5, 2] = math.nan  # a wheel off the ground
    log = RoverLog.from_measurements(ms, truth)
    assert log.pitch_rate is None and log.roll is None and log.rocker_rates is None
    path = tmp_path / "log.csv"
    log.to_csv(path)
    back = read_rover_log_csv(path)
    for name in ("t", "pitch", "rocker_angles", "bogie_angles", "wheel_rates", "bogie_rates"):
        np.testing.assert_array_equal(getattr(back, name), getattr(log, name), err_msg=name)
    np.testing.assert_array_equal(back.contact_angles, truth)  # NaN in the same place
    assert back.pitch_rate is None and back.rocker_rates is None and back.roll is None


def test_the_cli_with_the_trials_noise_flags_replays_it_exactly(
    trial: TrialResult, sensors_csv: Path, tmp_path: Path
) -> None:
    """The options a trial's sensors.csv names (its comment line) make the command assume the
    trial's noise to the last bit."""
    assert trial.series is not None and trial.series.sensor_noise is not None
    flags = noise_flags(trial.series.sensor_noise).split()
    assert flags[::2] == [
        "--pitch-noise",
        "--pitch-rate-noise",
        "--joint-noise",
        "--wheel-rate-noise",
        "--slip-noise",
    ]
    out = tmp_path / "replay.csv"
    code, text = _cli(
        "estimate-rover", str(sensors_csv), "-r", "fsrl-microrover", "-o", str(out), *flags
    )
    assert code == 0, text
    assert "noise (given)" in text and "top speed" not in text
    _, rows = _header_and_rows(out)
    angles = np.array([[float(v) for v in r[1:7]] for r in rows])
    std = np.array([[float(v) for v in r[7:13]] for r in rows])
    np.testing.assert_array_equal(angles, trial.series.array("estimated_angles"))
    np.testing.assert_array_equal(std, trial.series.array("estimated_std"))
    assert {r[13] for r in rows} >= {"ok", "dropout"}


def _header_and_rows(path: Path) -> tuple[list[str], list[list[str]]]:
    rows = list(csv.reader(path.read_text().splitlines()))
    return rows[0], rows[1:]


def _write(path: Path, header: list[str], rows: list[list[str]]) -> Path:
    path.write_text("\n".join(",".join(r) for r in [header, *rows]) + "\n")
    return path


def test_the_reader_refuses_bad_logs_in_one_line(sensors_csv: Path, tmp_path: Path) -> None:
    header, rows = _header_and_rows(sensors_csv)
    rows = rows[:30]
    # A required column missing.
    k = header.index("bogie_r")
    bad = _write(
        tmp_path / "a.csv", header[:k] + header[k + 1 :], [r[:k] + r[k + 1 :] for r in rows]
    )
    with pytest.raises(LogFormatError, match=r"missing column.*bogie_r"):
        read_rover_log_csv(bad)
    # Joint angles in degrees.
    deg = [r.copy() for r in rows]
    deg[7][header.index("rocker_l")] = "12.5"
    with pytest.raises(LogFormatError, match=r"row 9: \|rocker_l\| = 12.5 exceeds pi.*degrees"):
        read_rover_log_csv(_write(tmp_path / "b.csv", header, deg))
    # Half of a per-side group.
    part = _write(tmp_path / "c.csv", [*header, "rocker_rate_l"], [[*r, "0.1"] for r in rows])
    with pytest.raises(LogFormatError, match="rocker_rate_l given without rocker_rate_r"):
        read_rover_log_csv(part)
    # Five of the six truth columns.
    k = header.index("gamma_rf")
    five = _write(
        tmp_path / "d.csv", header[:k] + header[k + 1 :], [r[:k] + r[k + 1 :] for r in rows]
    )
    with pytest.raises(LogFormatError, match="give all of gamma_lr"):
        read_rover_log_csv(five)
    # Time running backwards.
    back = [r.copy() for r in rows]
    back[4][0] = "0.0"
    with pytest.raises(LogFormatError, match="not strictly increasing at row 6"):
        read_rover_log_csv(_write(tmp_path / "e.csv", header, back))


def _blank(header: list[str], rows: list[list[str]], *columns: str) -> list[list[str]]:
    """``rows`` with every cell of ``columns`` emptied."""
    ks = {header.index(c) for c in columns}
    return [["" if i in ks else v for i, v in enumerate(r)] for r in rows]


def test_empty_columns_are_absent_sensors_or_errors(sensors_csv: Path, tmp_path: Path) -> None:
    header, rows = _header_and_rows(sensors_csv)
    rows = rows[:30]
    assert set(ROVER_REQUIRED_COLUMNS) <= set(header)
    # An optional sensor logged without a value: absent.
    log = read_rover_log_csv(_write(tmp_path / "f.csv", header, _blank(header, rows, "pitch_rate")))
    assert log.pitch_rate is None
    # All six truth columns empty: no truth; one of them empty: that wheel never touched.
    gammas = [f"gamma_{w}" for w in WHEELS]
    log = read_rover_log_csv(_write(tmp_path / "g.csv", header, _blank(header, rows, *gammas)))
    assert log.contact_angles is None
    log = read_rover_log_csv(_write(tmp_path / "h.csv", header, _blank(header, rows, "gamma_rf")))
    assert log.contact_angles is not None and np.all(np.isnan(log.contact_angles[:, 5]))
    assert np.all(np.isfinite(log.contact_angles[:, :5]))
    # A required sensor without a single value is an error, not 30 dropouts.
    with pytest.raises(LogFormatError, match="column omega_lr has no values; is that sensor"):
        read_rover_log_csv(_write(tmp_path / "i.csv", header, _blank(header, rows, "omega_lr")))
    # Half of a rate group empty, the other half with values.
    rated = [*header, "bogie_rate_l", "bogie_rate_r"]
    half = [[*r, "0.1", ""] for r in rows]
    with pytest.raises(LogFormatError, match="bogie_rate_r has no values while bogie_rate_l"):
        read_rover_log_csv(_write(tmp_path / "j.csv", rated, half))
    # One column of a group, left empty: absent, like the whole group empty.
    lone = _write(tmp_path / "k.csv", [*header, "rocker_rate_l"], [[*r, ""] for r in rows])
    assert read_rover_log_csv(lone).rocker_rates is None
    # Both halves with values: read, and reported to the user.
    both = _write(tmp_path / "l.csv", rated, [[*r, "0.1", "-0.1"] for r in rows])
    log = read_rover_log_csv(both)
    assert log.bogie_rates is not None and log.bogie_rates.shape == (30, 2)
    code, text = _cli("estimate-rover", str(both), "-r", "fsrl-microrover")
    assert code == 0 and "joint rates" in text.splitlines()[0] and "no pitch rate" not in text


def test_a_log_built_in_python_is_checked() -> None:
    six = np.zeros((3, 6))
    two = np.zeros((3, 2))
    with pytest.raises(MeasurementError, match="strictly increasing"):
        RoverLog(np.array([0.0, 0.02, 0.01]), np.zeros(3), two, two, six)
    with pytest.raises(MeasurementError, match="strictly increasing"):
        RoverLog(np.array([0.0, math.nan, 0.04]), np.zeros(3), two, two, six)
    with pytest.raises(MeasurementError, match=r"wheel_rates must have shape \(3, 6\)"):
        RoverLog(np.array([0.0, 0.02, 0.04]), np.zeros(3), two, two, np.zeros((3, 5)))


def test_estimates_are_checked_and_scored_honestly() -> None:
    t = np.array([0.0, 0.02, 0.04])
    ok = RoverEstimate(np.zeros(6), np.ones(6), (EstimateStatus.OK,) * 6)
    short = RoverEstimate(np.zeros(3), np.ones(3), (EstimateStatus.OK,) * 3)
    with pytest.raises(EstimatorError, match="row 2 does not hold six wheels"):
        RoverEstimates.from_steps(t[:2], [ok, short])
    with pytest.raises(EstimatorError, match="2 estimate"):
        RoverEstimates.from_steps(t, [ok, ok])
    truth = np.full((3, 6), 0.1)
    truth[:, 5] = math.nan  # never on the ground
    two = np.zeros((3, 2))
    log = RoverLog(t, np.zeros(3), two, two, np.zeros((3, 6)), contact_angles=truth)
    est = RoverEstimates.from_steps(t, [ok, ok, ok])
    np.testing.assert_allclose(est.rms_error(log)[:5], 0.1)
    assert math.isnan(est.rms_error(log)[5])
    # After the transient only the last row counts.
    late = RoverEstimates(
        t, np.array([[9.0] * 6, [9.0] * 6, [0.1] * 6]), np.ones((3, 6)), est.status
    )
    np.testing.assert_allclose(late.rms_error(log, after=0.03)[:5], 0.0)
    # A non-finite estimate where the truth is known is not skipped.
    holes = RoverEstimates(
        t,
        np.where(np.arange(3)[:, None] < 2, math.nan, 0.1) * np.ones((3, 6)),
        np.ones((3, 6)),
        est.status,
    )
    assert np.all(np.isnan(holes.rms_error(log)))
    other = RoverLog(
        t[:2], np.zeros(2), two[:2], two[:2], np.zeros((2, 6)), contact_angles=truth[:2]
    )
    with pytest.raises(LogFormatError, match="score estimates against the log they were made"):
        est.rms_error(other)


def test_the_noise_is_estimated_from_the_log_itself() -> None:
    rng = np.random.default_rng(7)
    t = np.arange(0.0, 30.0, 0.02)
    n = t.size
    smooth = 0.2 * np.sin(0.7 * t)
    pitch_std, joint_std, wheel_std = math.radians(0.5), math.radians(0.1), 0.02
    log = RoverLog(
        t=t,
        pitch=smooth + rng.normal(0, pitch_std, n),
        rocker_angles=np.column_stack([smooth, -smooth]) + rng.normal(0, joint_std, (n, 2)),
        bogie_angles=np.column_stack([smooth, smooth]) + rng.normal(0, joint_std, (n, 2)),
        wheel_rates=3.0 + np.outer(smooth, np.ones(6)) + rng.normal(0, wheel_std, (n, 6)),
    )
    noise = estimate_rover_noise(log, slip_speed_std=0.003)
    assert noise.pitch_std == pytest.approx(pitch_std, rel=0.1)
    # The largest of several encoders' estimates: slightly above the true value.
    assert noise.joint_std == pytest.approx(joint_std, rel=0.15)
    assert noise.wheel_rate_std == pytest.approx(wheel_std, rel=0.15)
    assert noise.pitch_rate_std is None and noise.slip_speed_std == 0.003


def test_estimate_rover_scores_a_trials_log_and_writes_its_files(
    trial: TrialResult, sensors_csv: Path, tmp_path: Path
) -> None:
    out, png = tmp_path / "est.csv", tmp_path / "est.png"
    noise = _world_noise(trial)
    code, text = _cli(
        "estimate-rover",
        str(sensors_csv),
        "--rover",
        "fsrl-microrover",
        "-o",
        str(out),
        "--plot",
        str(png),
        "--pitch-noise",
        repr(math.degrees(noise.pitch_std)),  # type: ignore[attr-defined]
        "--pitch-rate-noise",
        repr(math.degrees(noise.pitch_rate_std)),  # type: ignore[attr-defined]
        "--joint-noise",
        repr(math.degrees(noise.joint_std)),  # type: ignore[attr-defined]
        "--wheel-rate-noise",
        repr(noise.wheel_rate_std),  # type: ignore[attr-defined]
    )
    assert code == 0, text
    assert "noise (given)" in text and "(2% of the top speed, 0.08 m/s; --slip-noise)" in text
    line = next(s for s in text.splitlines() if s.startswith("ekf: RMS error"))
    printed = [float(v) for v in line.split("]")[1].split(";")[0].replace(",", " ").split()[1::2]]
    np.testing.assert_allclose(printed, np.degrees(trial.summary.angle_rms), atol=0.006)
    header, rows = _header_and_rows(out)
    assert header == [
        "t",
        *(f"gamma_{w}" for w in WHEELS),
        *(f"gamma_std_{w}" for w in WHEELS),
        *(f"status_{w}" for w in WHEELS),
    ]
    assert len(rows) == trial.summary.steps
    assert png.stat().st_size > 10_000
    # The noise from the log itself, and another estimator: still a sane result.
    code, text = _cli("estimate-rover", str(sensors_csv), "-r", "fsrl-microrover", "-e", "ekf-map")
    assert code == 0, text
    assert "from the log" in text
    assert sensors_csv.with_name("sensors.ekf-map.csv").exists()


def test_pair_settings_reach_the_bogie_filter(sensors_csv: Path, tmp_path: Path) -> None:
    outs = {}
    for label, extra in (("default", ()), ("tuned", ("-p", "pair_params.curvature_psd=3"))):
        out = tmp_path / f"{label}.csv"
        code, text = _cli(
            "estimate-rover", str(sensors_csv), "-r", "fsrl-microrover", "-o", str(out), *extra
        )
        assert code == 0, text
        outs[label] = out.read_text()
    assert outs["default"] != outs["tuned"]


def test_estimate_rover_reports_the_bogie_filters_slip_tests(
    sensors_csv: Path, tmp_path: Path
) -> None:
    """``-p pair_params.slip_test=true`` reaches both bogie filters and the summary says what
    their tests found; without it there is no such line."""
    args = ["estimate-rover", str(sensors_csv), "-r", "fsrl-microrover", "-o"]
    code, text = _cli(*args, str(tmp_path / "t.csv"), "-p", "pair_params.slip_test=true")
    assert code == 0, text
    assert "slip test (bogie filters):" in text and "test(s) started" in text
    code, text = _cli(*args, str(tmp_path / "p.csv"))
    assert code == 0 and "slip test" not in text


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("-r", "fsrl"), "unknown rover preset (or a rover .toml file) 'fsrl'; did you mean"),
        (
            ("-r", "fsrl-microrover", "-e", "ekff"),
            "unknown rover estimator (or module:Class) 'ekff'; did you mean 'ekf' or 'ekf-map'? "
            "(known: ekf, ekf-map, ekf-paper, flat, kinematic",  # installed plugins may follow
        ),
        (("-r", "fsrl-microrover", "-p", "rear_filtr=0"), "did you mean 'rear_filter'"),
        (
            ("-r", "fsrl-microrover", "-p", "pair_params.curvature_pds=1"),
            "pair estimator 'ekf' (pair_params.…) has no parameter 'curvature_pds'",
        ),
        (
            ("-r", "fsrl-microrover", "-p", "pair_params.curvature_psd=x"),
            "--param pair_params.curvature_psd must be a number",
        ),
        (("-r", "fsrl-microrover", "-e", "flat", "-p", "pair_params.a=1"), "no pair estimator"),
        (("-r", "fsrl-microrover", "-e", "truth"), "'truth' is the simulator's oracle"),
        (
            ("-r", "fsrl-microrover", "-e", "traction.estimation.ekf:ContactEKF"),
            "is a pair estimator (ContactEKF): run it on a pair log with traction estimate",
        ),
        (
            ("-r", "fsrl-microrover", "-p", "pair_params.=3"),
            "--param must be pair_params.KEY=VALUE with KEY a parameter of the pair estimator",
        ),
        (("-r", "fsrl-microrover", "--joint-noise", "-1"), "--joint-noise must be a positive"),
        ((), "Missing option '--rover'"),
    ],
)
def test_estimate_rover_refuses_bad_input_in_one_line(
    sensors_csv: Path, tmp_path: Path, args: tuple[str, ...], message: str
) -> None:
    code, text = _cli("estimate-rover", str(sensors_csv), "-o", str(tmp_path / "o.csv"), *args)
    assert code != 0
    assert message in text, text
    assert "Traceback" not in text


def _scaled(sensors_csv: Path, path: Path, factors: dict[str, float]) -> Path:
    """The log with some columns multiplied (a unit or sign mistake)."""
    header, rows = _header_and_rows(sensors_csv)
    ks = {header.index(c): f for c, f in factors.items()}
    out = [[repr(float(v) * ks[i]) if i in ks and v else v for i, v in enumerate(r)] for r in rows]
    return _write(path, header, out)


@pytest.mark.parametrize(
    ("factors", "message"),
    [
        ({"pitch_rate": 180 / math.pi}, "pitch_rate looks like deg/s"),
        ({"pitch": -1.0}, "pitch and pitch_rate disagree in sign"),
        ({f"omega_{w}": 60 / (2 * math.pi) for w in WHEELS}, "are they in rpm or deg/s?"),
        # Speeds r·ω in m/s (fsrl-microrover: r = 0.035 m) read as a rover at 3.5 % of its speed.
        ({f"omega_{w}": 0.035 for w in WHEELS}, "are they speeds in m/s (r·omega)?"),
        # Past ±π in degrees is a read error; this is degrees on gentler ground (10×, < π).
        ({"bogie_l": 10.0}, "bogie_l's largest value is"),
        # Mirrored motors: one side's encoders count backwards.
        ({f"omega_{w}": -1.0 for w in WHEELS[3:]}, "is one side's encoder sign flipped"),
        ({"omega_lm": -1.0}, "omega_lm turns against the other two wheels of its side"),
    ],
)
def test_probable_unit_mistakes_are_warned_about(
    sensors_csv: Path, tmp_path: Path, factors: dict[str, float], message: str
) -> None:
    wrong = _scaled(sensors_csv, tmp_path / "wrong.csv", factors)
    code, text = _cli("estimate-rover", str(wrong), "-r", "fsrl-microrover")
    assert message in text, text
    # The log as written has none of them.
    code, text = _cli("estimate-rover", str(sensors_csv), "-r", "fsrl-microrover")
    assert code == 0 and "warning" not in text, text


@pytest.mark.parametrize("wrapped", [False, True])
def test_wheel_angles_logged_as_rates_are_warned_about(
    sensors_csv: Path, tmp_path: Path, wrapped: bool
) -> None:
    header, rows = _header_and_rows(sensors_csv)
    ks = [header.index(f"omega_{w}") for w in WHEELS]
    rates = np.array([[float(r[k]) if r[k] else 0.0 for k in ks] for r in rows])
    angles = np.cumsum(rates * 0.02, axis=0)  # what an encoder's count gives
    if wrapped:
        angles = np.mod(angles, 2 * math.pi)  # an absolute encoder
    out = [r.copy() for r in rows]
    for i, r in enumerate(out):
        for j, k in enumerate(ks):
            r[k] = repr(float(angles[i, j]))
    path = _write(tmp_path / "angles.csv", header, out)
    _code, text = _cli("estimate-rover", str(path), "-r", "fsrl-microrover")
    assert "are the encoders logging positions?" in text, text


def test_a_side_whose_wheels_do_not_turn_is_warned_about(sensors_csv: Path, tmp_path: Path) -> None:
    still = _scaled(sensors_csv, tmp_path / "still.csv", {f"omega_{w}": 0.0 for w in WHEELS[3:]})
    _code, text = _cli("estimate-rover", str(still), "-r", "fsrl-microrover")
    assert "the right wheels barely turn" in text, text


def test_a_diverged_estimate_is_warned_about(sensors_csv: Path, tmp_path: Path) -> None:
    # Joint rates in deg/s, with the noise of a rate in rad/s: no rigid rover moves like that.
    # The rear filters' innovation gate (session 24) keeps this log's estimates within ±90°
    # (17–33° RMS); without it they pass vertical, which the command must say.
    header, rows = _header_and_rows(sensors_csv)
    k = header.index("bogie_l")
    rated = [*header, "bogie_rate_l", "bogie_rate_r"]
    values = [float(r[k]) if r[k] else math.nan for r in rows]
    rate = np.gradient(np.nan_to_num(values), 0.02) * 180 / math.pi
    fast = [[*r, repr(float(w)), repr(float(w))] for r, w in zip(rows, rate, strict=True)]
    path = _write(tmp_path / "fast.csv", rated, fast)
    warning = "past ±90 deg (beyond vertical ground): the estimate has diverged"
    args = ("estimate-rover", str(path), "-r", "fsrl-microrover", "--joint-rate-noise", "0.5")
    code, text = _cli(*args, "-p", "rear_gate=inf")
    assert code == 0, text
    assert warning in text, text
    code, text = _cli(*args, "-o", str(tmp_path / "gated.csv"))
    assert code == 0 and warning not in text, text


def test_joint_rate_noise_is_estimated_or_given(sensors_csv: Path, tmp_path: Path) -> None:
    header, rows = _header_and_rows(sensors_csv)
    rng = np.random.default_rng(0)
    rated = [*header, "rocker_rate_l", "rocker_rate_r", "bogie_rate_l", "bogie_rate_r"]
    noisy = [[*r, *(repr(float(v)) for v in rng.normal(0, 0.05, 4))] for r in rows]
    path = _write(tmp_path / "rates.csv", rated, noisy)
    code, text = _cli(
        "estimate-rover", str(path), "-r", "fsrl-microrover", "-o", str(tmp_path / "a.csv")
    )
    assert code == 0, text
    line = next(s for s in text.splitlines() if s.startswith("noise ("))
    estimated = float(line.split("joint rates ")[1].split()[0])
    # 0.05 rad/s = 2.86°/s; the largest of four encoders' estimates from 195 rows.
    assert estimated == pytest.approx(math.degrees(0.05), rel=0.2), line
    code, text = _cli(
        "estimate-rover",
        str(path),
        "-r",
        "fsrl-microrover",
        "--joint-rate-noise",
        "1.5",
        "-o",
        str(tmp_path / "b.csv"),
    )
    assert code == 0 and "joint rates 1.5 deg/s" in text, text
    assert (tmp_path / "a.csv").read_text() != (tmp_path / "b.csv").read_text()
    code, text = _cli(
        "estimate-rover", str(sensors_csv), "-r", "fsrl-microrover", "--joint-rate-noise", "1"
    )
    assert "note: --joint-rate-noise is not used: the log has no joint-rate values" in text


def test_estimate_rover_refuses_a_log_of_another_format(tmp_path: Path) -> None:
    pair = _write(
        tmp_path / "pair.csv", ["t", "pitch", "v_rear", "v_front"], [["0", "0", "0", "0"]]
    )
    code, text = _cli("estimate-rover", str(pair), "-r", "sojourner")
    assert code == 1 and "missing column(s) rocker_l" in text
    assert "this looks like the log traction estimate reads" in text


def test_a_rover_of_your_own_from_toml(tmp_path: Path) -> None:
    own = tmp_path / "mine.toml"
    own.write_text('preset = "fsrl-microrover"\nwheel_radius = 0.05\n')
    rover = load_rover(str(own))
    assert rover.name == "mine" and rover.wheel_radius == 0.05
    assert rover.front_axle == PRESETS["fsrl-microrover"].front_axle
    assert "on top of the fsrl-microrover preset" in rover.notes
    assert load_rover("sojourner") is PRESETS["sojourner"]
    typo = tmp_path / "typo.toml"
    typo.write_text('preset = "sojourner"\nwheel_raduis = 0.1\n')
    with pytest.raises(ConfigError, match=r"typo\.toml: unknown field wheel_raduis; did you mean"):
        load_rover(str(typo))
    base = tmp_path / "base.toml"
    base.write_text('preset = "sojurner"\n')
    with pytest.raises(ConfigError, match="unknown rover preset 'sojurner'; did you mean"):
        load_rover(str(base))
    bare = tmp_path / "bare.toml"
    bare.write_text("wheel_radius = 0.1\n")
    with pytest.raises(ConfigError, match="missing required field"):
        load_rover(str(bare))
    impossible = tmp_path / "overlap.toml"
    impossible.write_text('preset = "fsrl-microrover"\nwheel_radius = 0.2\n')
    with pytest.raises(ConfigError, match="overlap"):
        load_rover(str(impossible))
    with pytest.raises(UnknownNameError):
        load_rover("no-such-rover")
    mm = tmp_path / "mm.toml"
    mm.write_text('preset = "sojourner"\nwheel_radius = 65.0\nwheel_width = 80.0\n')
    with pytest.raises(ConfigError, match="lengths are in metres"):
        load_rover(str(mm))
    number = tmp_path / "number.toml"
    number.write_text("preset = 3\n")
    with pytest.raises(ConfigError, match="preset must be a preset name, got 3"):
        load_rover(str(number))


def test_smoothing_a_rover_log_beats_filtering_it(trial: TrialResult, sensors_csv: Path) -> None:
    assert trial.series is not None and trial.series.sensor_noise is not None
    log = read_rover_log_csv(sensors_csv)
    est = ESTIMATORS.make("ekf", PRESETS["fsrl-microrover"], trial.series.sensor_noise)
    filtered_calls: list[tuple[int, int]] = []
    smoothed_calls: list[tuple[int, int]] = []
    filtered = run_rover_estimator(est, log, lambda *a: filtered_calls.append(a))
    smoothed = rts_smooth_rover(est, log, lambda *a: smoothed_calls.append(a))
    # Progress is reported as rows go (every thousand and after the last), the smoother's two
    # passes counted as twice the log.
    n = len(log)

    def reports(done: int, total: int) -> list[tuple[int, int]]:
        return [(done + k, total) for k in range(1000, n, 1000)] + [(done + n, total)]

    assert filtered_calls == reports(0, n)
    assert smoothed_calls == reports(0, 2 * n) + reports(n, 2 * n)
    assert np.all(np.isfinite(smoothed.contact_angles))
    assert np.all(np.isfinite(smoothed.contact_angle_std))
    f, s = filtered.rms_error(log), smoothed.rms_error(log)
    bogie = [1, 2, 4, 5]  # the middle and front wheels, which the pair smoother smooths
    assert np.mean(s[bogie]) < np.mean(f[bogie]), (np.degrees(f), np.degrees(s))
    # The front wheels, whose online estimate lags the most, gain the most (here 16 % and 21 %
    # on a 4 s log; a replay of the filtered pair would gain nothing).
    assert np.all(s[[2, 5]] < 0.9 * f[[2, 5]]), (np.degrees(f), np.degrees(s))
    # The smoother's spread is the smaller one too, and the estimator is left as it was.
    assert np.all(
        smoothed.contact_angle_std[:, bogie] <= filtered.contact_angle_std[:, bogie] + 1e-12
    )
    again = run_rover_estimator(est, log)
    np.testing.assert_array_equal(again.contact_angles, filtered.contact_angles)


def test_estimate_rover_smooth(sensors_csv: Path, tmp_path: Path) -> None:
    code, text = _cli("estimate-rover", str(sensors_csv), "-r", "fsrl-microrover", "--smooth")
    assert code == 0, text
    assert "ekf + RTS smoother: RMS error" in text
    assert sensors_csv.with_name("sensors.ekf-smooth.csv").exists()
    for extra in (("-e", "kinematic"), ("-p", "pair=kinematic")):
        code, text = _cli(
            "estimate-rover",
            str(tmp_path / "absent.csv"),
            "-r",
            "fsrl-microrover",
            "--smooth",
            *extra,
        )
        assert code == 1 and "--smooth needs" in text and "no model to smooth with" in text, text


def test_plots_break_their_lines_at_a_gap_in_the_log() -> None:
    from traction.plots import _broken_at_gaps

    t = np.array([0.0, 0.02, 0.04, 8.0, 8.02])
    values = np.arange(30.0).reshape(5, 6)
    t2, ((_, v2, _),), ((low, _high),) = _broken_at_gaps(t, [("x", values, {})], [(values, values)])
    assert t2.tolist() == [0.0, 0.02, 0.04, 4.02, 8.0, 8.02]
    assert np.all(np.isnan(v2[3])) and np.all(np.isnan(low[3]))
    np.testing.assert_array_equal(np.delete(v2, 3, axis=0), values)
    same, _, _ = _broken_at_gaps(t[:3], [("x", values[:3], {})], [])
    assert same.tolist() == t[:3].tolist()


def test_a_rover_speeding_up_is_not_taken_for_wheel_angles(
    sensors_csv: Path, tmp_path: Path
) -> None:
    # Clean rates rising all log long (a rover speeding up, a filtered rate), within what the
    # motors can do: they change one way at every sample but are rates.
    header, rows = _header_and_rows(sensors_csv)
    ramp = np.linspace(0.2, 2.0, len(rows))
    ks = [header.index(f"omega_{w}") for w in WHEELS]
    out = [
        [repr(float(ramp[i])) if j in ks else v for j, v in enumerate(r)]
        for i, r in enumerate(rows)
    ]
    path = _write(tmp_path / "ramp.csv", header, out)
    code, text = _cli("estimate-rover", str(path), "-r", "fsrl-microrover")
    assert code == 0 and "logging positions" not in text, text


def test_only_short_runs_past_vertical_count_as_isolated_spikes() -> None:
    from traction.cli.estimate_rover import _isolated

    past = np.zeros((10, 6), dtype=bool)
    past[3, 1] = past[6:8, 4] = True
    assert _isolated(past)
    past[6:9, 4] = True  # three rows in a row
    assert not _isolated(past)
    end = np.zeros((10, 6), dtype=bool)
    end[-1, 0] = True  # still past vertical at the end: not recovered
    assert not _isolated(end)


def test_the_smoothed_replay_refuses_other_measurements() -> None:
    from traction.estimation import PAIR_ESTIMATORS
    from traction.estimation.log import PairEstimates
    from traction.estimation.rover_smoother import _Replay
    from traction.estimation.types import PairMeasurement, SensorNoise

    pair = PAIR_ESTIMATORS.make("ekf", 0.14, SensorNoise(0.01, 0.001))
    m = PairMeasurement(0.0, 0.1, 0.05, 0.05, math.nan)
    est = PairEstimates(
        np.array([0.0]),
        np.array([0.1]),
        np.array([0.1]),
        np.array([0.2]),
        np.array([0.2]),
        np.array(["ok"]),
    )
    replay = _Replay(pair, est, [m])
    assert replay.step(m).gamma_front == 0.1
    assert replay.gate is pair.gate  # the wrapped filter's attributes show through
    replay.reset()
    with pytest.raises(EstimatorError, match="other measurements in the second pass"):
        replay.step(PairMeasurement(0.0, 0.1, 0.06, 0.05, math.nan))


def test_a_repeated_time_stamp_reads_no_memory() -> None:
    from traction.estimation import PAIR_ESTIMATORS
    from traction.estimation.types import PairMeasurement, SensorNoise

    est = PAIR_ESTIMATORS.make("ekf", 1.0, SensorNoise(0.05, 0.002))
    est.reset()
    for k in range(5):
        est.step(PairMeasurement(0.02 * k, 0.1, 0.2, 0.2, math.nan))
        assert est._memory_weakening == 1.0
    est.step(PairMeasurement(0.08, 0.1, 0.2, 0.2, math.nan))  # the last stamp again
    assert est._memory_weakening is None
    est.step(PairMeasurement(0.085, 0.1, 0.2, 0.2, math.nan))  # a quarter step: 1/4 reading
    assert est._memory_weakening == pytest.approx(4.0)


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        ("std", "negative standard deviation at row 3"),
        ("nan", "non-finite contact_angles at row 3"),
    ],
)
def test_estimate_rover_refuses_an_estimate_breaking_the_contract(
    sensors_csv: Path, tmp_path: Path, fault: str, message: str
) -> None:
    code, text = _cli(
        "estimate-rover",
        str(sensors_csv),
        "-r",
        "fsrl-microrover",
        "-e",
        "tests.plugins:ContractBreakingEstimator",
        "-p",
        f"fault={fault}",
        "-o",
        str(tmp_path / "out.csv"),
    )
    assert code != 0 and message in text, text
    assert not (tmp_path / "out.csv").exists()


def test_estimate_rover_reports_a_plugin_failure_in_one_line(
    sensors_csv: Path, tmp_path: Path
) -> None:
    plugin = "tests.plugins:ExplodingEstimator"
    out = tmp_path / "out.csv"
    code, text = _cli(
        "estimate-rover", str(sensors_csv), "-r", "fsrl-microrover", "-e", plugin, "-o", str(out)
    )
    errors = [line for line in text.splitlines() if line.startswith("Error: ")]
    assert code == 1 and len(errors) == 1, text
    assert f"estimator {plugin!r} failed on " in errors[0]
    assert errors[0].endswith("RuntimeError: plugin bug") and "Traceback" not in text
    assert not out.exists()


def test_a_plugin_writing_into_its_measurement_is_told_to_copy(
    sensors_csv: Path, tmp_path: Path
) -> None:
    plugin = "tests.plugins:InPlaceEstimator"
    out = tmp_path / "out.csv"
    code, text = _cli(
        "estimate-rover", str(sensors_csv), "-r", "fsrl-microrover", "-e", plugin, "-o", str(out)
    )
    assert code == 1 and "read-only" in text and "copy them before changing them" in text, text


def test_a_rover_estimator_given_as_the_pair_is_named_as_such(sensors_csv: Path) -> None:
    code, text = _cli(
        "estimate-rover", str(sensors_csv), "-r", "fsrl-microrover",
        "-p", "pair=truth", "-p", "pair_params.x=1",
    )  # fmt: skip
    assert code == 1 and "pair 'truth' is a rover (six-wheel) estimator" in text, text


def test_an_unknown_estimator_lists_what_runs_on_a_log(sensors_csv: Path) -> None:
    code, text = _cli("estimate-rover", str(sensors_csv), "-r", "fsrl-microrover", "-e", "ekff")
    known = text.partition("(known: ")[2].partition(")")[0].split(", ")
    assert code != 0 and {"ekf", "ekf-map", "ekf-paper", "flat", "kinematic"} <= set(known)
    assert "truth" not in known  # the oracle needs the simulator


def test_estimate_rover_counts_the_bogie_filters_restarts_by_cause(
    sensors_csv: Path, tmp_path: Path
) -> None:
    """A paused log restarts both bogie filters; the summary says why, once, and does not
    blame the units."""
    import dataclasses

    log = read_rover_log_csv(sensors_csv)
    t = log.t.copy()
    t[len(t) // 2 :] += 60.0
    path = tmp_path / "paused.csv"
    dataclasses.replace(log, t=t).to_csv(path)
    code, text = _cli(
        "estimate-rover", str(path), "-r", "fsrl-microrover", "-o", str(tmp_path / "o.csv")
    )
    assert code == 0, text
    assert "the bogie filters started afresh 2 time(s): 2 after a time gap over 5 s" in text
    assert "'restarted': a bogie filter started afresh" not in text  # said once
    assert "unit mistake" not in text


def test_estimate_rover_warns_of_corrupt_wheel_rates_and_reads_them_as_missing(
    sensors_csv: Path, tmp_path: Path
) -> None:
    """Three cells of 1e308 rad/s in the left middle wheel's column (a corrupt log): one
    warning naming the column, no numpy warning on the terminal, and the RMS errors of the
    log read with those cells blank (the chain reads them as missing; left in, the middle
    wheel's odometry was thrown off for the rest of the run)."""
    import warnings

    log = read_rover_log_csv(sensors_csv)
    k = WHEELS.index("lm")
    rows = [60, 61, 62]
    corrupt, blank = log.wheel_rates.copy(), log.wheel_rates.copy()
    corrupt[rows, k] = 1e308
    blank[rows, k] = math.nan
    texts = []
    for name, rates in (("corrupt", corrupt), ("blank", blank)):
        path = tmp_path / f"{name}.csv"
        dataclasses.replace(log, wheel_rates=rates).to_csv(path)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            code, text = _cli("estimate-rover", str(path), "-r", "fsrl-microrover")
        assert code == 0, text
        texts.append(text)
    warned = [s for s in texts[0].splitlines() if "omega_lm cell(s)" in s]
    assert len(warned) == 1 and "3 omega_lm cell(s) give a wheel speed past 100 m/s" in warned[0]
    assert "1e+308" in warned[0] and "read them as missing" in warned[0]
    assert "omega_lm cell(s)" not in texts[1]

    def rms(text: str) -> str:
        return next(s for s in text.splitlines() if s.startswith("ekf: RMS error"))

    assert rms(texts[0]) == rms(texts[1])
