"""Rover sensor logs: the CSV format, replaying a closed-loop trial offline, and
``traction estimate-rover`` end to end with its bad inputs."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from traction.cli import main
from traction.errors import ConfigError, LogFormatError, UnknownNameError
from traction.estimation import (
    ESTIMATORS,
    RoverLog,
    RoverMeasurement,
    estimate_rover_noise,
    read_rover_log_csv,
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
    """A short closed-loop climb of incline-20 with ekf (a gyro; joint rates not measured)."""
    sc = load_scenario("incline-20").with_params(
        {"goal.distance": 0.15, "goal.timeout": 8.0, "start_x": 0.25}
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
    est = ESTIMATORS.make("ekf", PRESETS["fsrl-microrover"], _world_noise(trial))
    result = run_rover_estimator(est, log)
    np.testing.assert_array_equal(result.contact_angles, trial.series.array("estimated_angles"))
    np.testing.assert_array_equal(result.contact_angle_std, trial.series.array("estimated_std"))
    # Scored on the rows where a wheel touches the ground, as the trial's summary is.
    np.testing.assert_allclose(
        np.degrees(result.rms_error(log)), trial.summary.angle_rms_deg, rtol=1e-12
    )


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


def test_an_empty_optional_group_counts_as_absent(sensors_csv: Path, tmp_path: Path) -> None:
    header, rows = _header_and_rows(sensors_csv)
    k = header.index("pitch_rate")
    blank = [[*r[:k], "", *r[k + 1 :]] for r in rows[:30]]
    log = read_rover_log_csv(_write(tmp_path / "f.csv", header, blank))
    assert log.pitch_rate is None
    assert set(ROVER_REQUIRED_COLUMNS) <= set(header)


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
    assert "noise (given)" in text and "(2 % of the top speed" in text
    line = next(s for s in text.splitlines() if s.startswith("ekf: RMS error"))
    printed = [float(v) for v in line.split("]")[1].split(";")[0].replace(",", " ").split()[1::2]]
    np.testing.assert_allclose(printed, trial.summary.angle_rms_deg, atol=0.006)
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


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("-r", "fsrl"), "unknown rover preset (or a rover .toml file) 'fsrl'; did you mean"),
        (("-r", "fsrl-microrover", "-e", "ekff"), "unknown estimator 'ekff'; did you mean 'ekf'"),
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
        (("-r", "fsrl-microrover", "-e", "truth"), "use it only in simulated trials"),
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


def test_estimate_rover_refuses_a_log_of_another_format(tmp_path: Path) -> None:
    pair = _write(
        tmp_path / "pair.csv", ["t", "pitch", "v_rear", "v_front"], [["0", "0", "0", "0"]]
    )
    code, text = _cli("estimate-rover", str(pair), "-r", "sojourner")
    assert code == 1 and "missing column(s) rocker_l" in text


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
