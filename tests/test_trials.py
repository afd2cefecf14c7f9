"""Trial runner, stop conditions, parallel backends (local pool and Ray), cache, and the CLI."""

from __future__ import annotations

import dataclasses
import json
import math
import socket
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

import traction.cli.trials as cli_trials
from traction.cli import main
from traction.control import CONTROLLERS
from traction.errors import ConfigError
from traction.estimation import ESTIMATORS, Estimator, RoverMeasurement, RoverNoise
from traction.registry import Registry
from traction.rover import RockerBogie
from traction.sim.backend import Backend
from traction.sim.truth import Truth
from traction.trials.parallel import TrialCache, environment_mismatch, run_many
from traction.trials.runner import TrialSpec, TrialSummary, dependency_fingerprint, run_trial
from traction.trials.scenario import load_scenario

EXAMPLES = Path(__file__).resolve().parent.parent / "examples" / "traction-plugin-example" / "src"


def short(name: str = "incline-20", **changes: object) -> object:
    """A preset cut down to a few seconds of simulated time."""
    base = {"goal.distance": 0.15, "goal.timeout": 8.0, "start_x": 0.25}
    base.update(changes)
    return load_scenario(name).with_params(base)


def test_trial_reaches_the_goal_and_records_everything() -> None:
    result = run_trial(TrialSpec(short(), "ekf", "traction-qp", seed=0))
    s, series = result.summary, result.series
    assert s.outcome == "success", s.error
    assert series is not None and len(series) == s.steps > 10
    assert s.distance >= 0.15
    assert s.energy > 0 and math.isfinite(s.mean_slip_all)
    assert all(math.isfinite(v) for v in s.angle_rms)
    assert s.qp_found_rate > 0.9
    parts = (s.timing.physics, s.timing.sensors, s.timing.estimator, s.timing.controller)
    assert all(v > 0 for v in parts) and s.timing.total == pytest.approx(sum(parts))
    assert series.array("true_angles").shape == (s.steps, 6)
    assert series.array("side_points").shape == (s.steps, 2, 5, 2)


def test_timeout_and_stuck() -> None:
    # far goal, short timeout: time-out
    s = run_trial(
        TrialSpec(short(**{"goal.distance": 5.0, "goal.timeout": 1.0}), "flat", "wheel-pi")
    ).summary
    assert s.outcome == "timeout" and s.time == pytest.approx(1.0, abs=0.03)
    # far too little friction for the incline: the rover slides, makes no progress: stuck
    s = run_trial(
        TrialSpec(
            short(**{"friction.default": 0.05, "goal.stuck_time": 1.0, "start_x": 0.5}),
            "flat",
            "wheel-pi",
        )
    ).summary
    assert s.outcome == "stuck"


def test_a_plugin_that_raises_is_recorded_and_the_rest_finish() -> None:
    specs = [
        TrialSpec(short(), "tests.plugins:ExplodingEstimator", "traction-qp", 0),
        TrialSpec(short(), "flat", "wheel-pi", 0),
    ]
    out = run_many(specs, workers=2)
    assert out[0].outcome == "error" and "plugin bug" in out[0].error
    assert out[1].outcome == "success"


def test_a_plugin_cannot_corrupt_what_the_loop_records_or_hands_on() -> None:
    # An estimator returning one buffer updated in place had every recorded step read its last
    # value; one scaling its measurement's wheel rates in place fed the controller (and
    # sensors.csv) wheel rates 20 times too small, and the trial "succeeded".
    result = run_trial(TrialSpec(short(), "tests.plugins:BufferEstimator", "wheel-pi", 0))
    assert result.summary.outcome == "success", result.summary.error
    assert result.series is not None
    angles = result.series.array("estimated_angles")
    pitch = result.series.array("measured_pitch")
    np.testing.assert_array_equal(angles[1:, 0], pitch[1:])  # each step its own pitch
    assert len(set(angles[:, 0].tolist())) > 10
    in_place = run_trial(TrialSpec(short(), "tests.plugins:InPlaceEstimator", "wheel-pi", 0))
    assert in_place.summary.outcome == "error"
    assert "read-only" in in_place.summary.error, in_place.summary.error
    assert "copy them" in in_place.summary.error, in_place.summary.error


def test_a_random_plugin_is_seeded_by_the_trial() -> None:
    # Plugins were built without any seed: a random one could be either deterministic or
    # seed-dependent, not both. One taking rng gets a generator from the trial's seed.
    def torques(seed: int) -> np.ndarray:
        spec = TrialSpec(short(), "flat", "tests.plugins:DitherController", seed)
        result = run_trial(spec)
        assert result.summary.outcome != "error", result.summary.error
        assert result.series is not None
        return result.series.array("torques")

    a, b, other = torques(0), torques(0), torques(1)
    np.testing.assert_array_equal(a, b)
    assert a.shape != other.shape or not np.array_equal(a, other)


def test_same_seeds_same_results_across_local_backends(tmp_path: Path) -> None:
    specs = [
        TrialSpec(short(), est, ctl, seed)
        for est, ctl in (("ekf", "traction-qp"), ("flat", "wheel-pi"))
        for seed in (0, 1)
    ]
    serial = run_many(specs, workers=1)
    pooled = run_many(specs, workers=2)
    for a, b in zip(serial, pooled, strict=True):
        assert (a.outcome, a.time, a.mean_slip_all, a.energy) == (
            b.outcome,
            b.time,
            b.mean_slip_all,
            b.energy,
        )
    # different seeds do differ (sensor noise)
    assert serial[0].mean_slip_all != serial[1].mean_slip_all


def test_a_ray_address_that_does_not_answer_is_one_clear_error(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Ray itself retries a refused port for minutes, printing warnings; the runner refuses
    it at once, and says how to start a cluster there (also for RAY_ADDRESS)."""
    pytest.importorskip("ray")
    with socket.socket() as probe:  # a port nothing listens on once it is closed
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    specs = [TrialSpec(short(), "ekf", "traction-qp", 0)]
    with pytest.raises(
        ConfigError, match=rf"no Ray cluster answers.*ray start --head --port {port}"
    ):
        run_many(specs, backend="ray", address=f"127.0.0.1:{port}")
    with pytest.raises(ConfigError, match=r"the port must be in 1\.\.65535"):
        run_many(specs, backend="ray", address="localhost:99999")
    monkeypatch.setenv("RAY_ADDRESS", f"127.0.0.1:{port}")
    with pytest.raises(ConfigError, match=r"no Ray cluster answers.*RAY_ADDRESS.*unset RAY_"):
        run_many(specs, backend="ray")


def test_environment_mismatch_names_what_differs() -> None:
    ours = dependency_fingerprint()
    assert environment_mismatch(ours, ours) is None
    numpy = next(i for i in ours.split(";") if i.startswith("numpy="))
    theirs = ours.replace(numpy, "numpy=1.0.0")
    assert environment_mismatch(theirs, ours) == (
        f"numpy 1.0.0 there, {numpy.partition('=')[2]} here"
    )
    assert "osqp - there" in (environment_mismatch(ours.replace("osqp=", "osqp=-;x="), ours) or "")


def test_a_ray_cluster_with_other_library_versions_is_refused_up_front(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """Each live node is asked for its versions before any trial runs (here the node's real
    ones differ from a driver's patched ones)."""
    pytest.importorskip("ray")
    ours = dependency_fingerprint()
    monkeypatch.setattr(
        "traction.trials.parallel.dependency_fingerprint",
        lambda: ours.replace("numpy=", "numpy=0.0.0;was="),
    )
    cache = TrialCache(tmp_path)
    spec = TrialSpec(short(), "ekf", "traction-qp", 0)
    with pytest.raises(ConfigError, match=r"cluster's environment differs.*node .*numpy "):
        run_many([spec], backend="ray", cache=cache)
    assert cache.get(spec) is None


def test_a_ray_worker_with_other_library_versions_gives_an_error_not_a_result(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    """The cache files a trial under the driver's versions: a worker with others (on a node
    that joined after the up-front check, say) would slip figures that differ in their last
    digits into it."""
    pytest.importorskip("ray")
    ours = dependency_fingerprint()
    monkeypatch.setattr(
        "traction.trials.parallel.dependency_fingerprint",
        lambda: ours.replace("python=", "python=0.0.0;was="),
    )
    monkeypatch.setattr("traction.trials.parallel._check_ray_nodes", lambda ray, ours: None)
    cache = TrialCache(tmp_path)
    spec = TrialSpec(short(), "ekf", "traction-qp", 0)
    (summary,) = run_many([spec], backend="ray", cache=cache)
    assert summary.outcome == "error"
    assert "environment differs" in summary.error and "python " in summary.error
    assert cache.get(spec) is None


def test_ray_backend_gives_identical_results() -> None:
    pytest.importorskip("ray")  # ray is in the test extra; this guards a bare dev install only
    specs = [TrialSpec(short(), "ekf", "traction-qp", seed) for seed in (0, 1)]
    local = run_many(specs, workers=1)
    remote = run_many(specs, backend="ray")
    for a, b in zip(local, remote, strict=True):
        assert (a.outcome, a.time, a.mean_slip_all, a.energy, a.angle_rms) == (
            b.outcome,
            b.time,
            b.mean_slip_all,
            b.energy,
            b.angle_rms,
        )


def test_cache_resumes_an_interrupted_sweep(tmp_path: Path) -> None:
    cache = TrialCache(tmp_path / "cache")
    specs = [TrialSpec(short(), "flat", "wheel-pi", seed) for seed in range(3)]
    first = run_many(specs[:2], cache=cache)  # "interrupted" after two trials
    assert len(list((tmp_path / "cache").glob("*.json"))) == 2
    calls: list[tuple[int, int]] = []
    resumed = run_many(specs, cache=cache, progress=lambda d, t: calls.append((d, t)))
    assert calls[0] == (2, 3)  # two came from the cache before anything ran
    assert [s.mean_slip_all for s in resumed[:2]] == [s.mean_slip_all for s in first]
    assert len(list((tmp_path / "cache").glob("*.json"))) == 3
    # a corrupt entry is treated as missing and recomputed
    victim = cache.path(specs[0])
    victim.write_text("{not json")
    again = run_many(specs[:1], cache=cache)
    assert again[0].mean_slip_all == first[0].mean_slip_all


def test_registries_list_builtins_and_load_module_class_plugins() -> None:
    assert {"flat", "ekf", "truth", "kinematic", "ekf-paper"} <= set(ESTIMATORS.names())
    assert {"wheel-pi", "traction-qp"} <= set(CONTROLLERS.names())
    with pytest.raises(Exception, match="did you mean 'wheel-pi'"):
        CONTROLLERS.get("wheel_pi")


def test_example_plugin_package_runs(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.syspath_prepend(str(EXAMPLES))
    s = run_trial(
        TrialSpec(
            short(),
            "traction_example.estimator:PitchLowPass",
            "traction_example.controller:EqualTorque",
            0,
        )
    ).summary
    assert s.outcome in {"success", "timeout", "stuck"}, s.error
    assert s.steps > 10
    sys.modules.pop("traction_example", None)


def _cli(*args: str) -> tuple[int, str]:
    result = CliRunner().invoke(main, list(args))
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        raise result.exception
    return result.exit_code, result.output


@pytest.fixture
def scenario_file(tmp_path: Path) -> Path:
    text = """
description = "short incline for tests"
start_x = 0.25
[terrain]
kind = "ramp"
angle = 20.0
start = 0.35
blend = 0.06
[friction]
default = 0.38
[goal]
distance = 0.12
timeout = 6.0
"""
    path = tmp_path / "short.toml"
    path.write_text(text)
    return path


def test_cli_trial_writes_a_run_folder(tmp_path: Path, scenario_file: Path) -> None:
    out = tmp_path / "run"
    code, text = _cli("trial", str(scenario_file), "-e", "ekf", "-c", "traction-qp", "-o", str(out))
    assert code == 0, text
    for name in (
        "config.json",
        "summary.json",
        "series.csv",
        "sensors.csv",
        "angles.png",
        "slip.png",
        "torques.png",
        "climb.gif",
    ):
        assert (out / name).stat().st_size > 100, name
    summary = json.loads((out / "summary.json").read_text())
    assert summary["outcome"] == "success"
    sensors = (out / "sensors.csv").read_text().splitlines()
    assert sensors[1].startswith("# the estimator assumed: --pitch-noise ")
    assert sensors[2].startswith("t,pitch,rocker_l,rocker_r,bogie_l,bogie_r,omega_lr")
    header = (out / "series.csv").read_text().splitlines()[0].split(",")
    assert {"t", "gamma_true_lf", "gamma_est_lf", "slip_rm", "torque_rr"} <= set(header)
    # A second run into the same folder without the GIF leaves no stale GIF behind.
    code, text = _cli("trial", str(scenario_file), "-e", "flat", "-o", str(out), "--no-gif")
    assert code == 0, text
    assert not (out / "climb.gif").exists() and (out / "series.csv").exists()


def test_cli_compare_writes_the_json(
    tmp_path: Path, scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    code, text = _cli(
        "compare", str(scenario_file), "--seeds", "2", "--json", "out.json", "-j", "2"
    )
    assert code == 0, text
    doc = json.loads(Path("out.json").read_text())
    assert doc["scenario"] == "short"
    rows = {(r["controller"], r["estimator"]) for r in doc["rows"]}
    assert rows == {
        ("wheel-pi", "none"),
        ("traction-qp", "flat"),
        ("traction-qp", "ekf"),
        ("traction-qp", "truth"),
    }
    for r in doc["rows"]:
        assert {
            "controller",
            "estimator",
            "trials",
            "success_rate",
            "mean_slip",
            "energy",
            "time",
            "angle_rms_deg",
        } <= set(r)
        assert r["trials"] == 2
    assert (tmp_path / "runs" / "compare-short" / "compare.png").exists()
    # the second run is served from the cache
    code, text2 = _cli("compare", str(scenario_file), "--seeds", "2")
    assert code == 0 and text2.split("\n\n")[1] == text.split("\n\n")[1]


def test_cli_compare_with_chosen_estimators(
    tmp_path: Path, scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    code, text = _cli("compare", str(scenario_file), "--seeds", "1", "-e", "flat,ekf-map")
    assert code == 0, text
    doc = json.loads(
        (tmp_path / "runs" / "compare-short-flat-ekf-map" / "compare.json").read_text()
    )
    rows = [(r["controller"], r["estimator"]) for r in doc["rows"]]
    assert rows == [("wheel-pi", "none"), ("traction-qp", "flat"), ("traction-qp", "ekf-map")]
    assert not (tmp_path / "runs" / "compare-short").exists()  # the standard folder is untouched
    code, text = _cli("compare", str(scenario_file), "--seeds", "1", "-e", "ekf,ekff")
    assert code != 0 and "ekff" in text and "ekf" in text


def test_cli_plugin_settings_reach_the_trials(
    tmp_path: Path, scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    # A trial's settings are in its config and its default folder is not the defaults' one.
    code, text = _cli(
        "trial",
        str(scenario_file),
        "-E",
        "pair_params.chord_length=0.2",
        "-C",
        "speed_kp=2",
        "--no-gif",
    )
    assert code == 0, text
    (folder,) = (tmp_path / "runs" / "short").iterdir()
    assert folder.name.startswith("traction-qp+ekf-seed0-set"), folder
    config = json.loads((folder / "config.json").read_text())
    assert config["estimator_params"] == {"pair_params": {"chord_length": 0.2}}
    assert config["controller_params"] == {"speed_kp": 2.0}
    assert "-p pair_params.chord_length=0.2" in (folder / "sensors.csv").read_text()
    # compare: each controller with each estimator, the settings on every one of them but the
    # wheel-pi baseline; a setting changes the result.
    args = ["compare", str(scenario_file), "-n", "1", "-e", "ekf"]
    args += ["-c", "traction-qp,tests.plugins:EqualTorques"]
    code, text = _cli(*args, "-C", "speed_kp=2")
    assert code == 0, text
    (folder,) = (tmp_path / "runs").glob("compare-short-traction-qp-tests.plugins_*-set*")
    doc = json.loads((folder / "compare.json").read_text())
    rows = [(r["controller"], r["estimator"]) for r in doc["rows"]]
    assert rows == [
        ("wheel-pi", "none"),
        ("traction-qp", "ekf"),
        ("tests.plugins:EqualTorques", "ekf"),
    ]
    assert doc["controller_params"] == ["speed_kp=2"] and doc["error_messages"] == []
    assert doc["settings_taken_by"] == {
        "-C speed_kp=2": ["traction-qp", "tests.plugins:EqualTorques"]
    }
    assert (
        "Settings: -C speed_kp=2 (traction-qp, tests.plugins:EqualTorques)."
        in (folder / "table.md").read_text()
    )
    code, text = _cli(*args)
    assert code == 0, text
    (plain,) = [
        f
        for f in (tmp_path / "runs").glob("compare-short-traction-qp-tests.plugins_*")
        if "-set" not in f.name
    ]
    assert ":" not in plain.name and len(plain.name) < 80
    default = json.loads((plain / "compare.json").read_text())
    assert default["rows"][0] == doc["rows"][0]  # the baseline keeps its defaults
    assert default["rows"][1]["mean_slip"] != doc["rows"][1]["mean_slip"]
    assert default["rows"][2]["mean_slip"] != doc["rows"][2]["mean_slip"]
    # A setting goes to the estimators of the grid that take it (here ekf, not flat or truth).
    code, text = _cli(
        "compare", str(scenario_file), "-n", "1", "-E", "pair_params.chord_length=0.2"
    )
    assert code == 0, text
    (folder,) = (tmp_path / "runs").glob("compare-short-set*")
    doc = json.loads((folder / "compare.json").read_text())
    assert doc["settings_taken_by"] == {"-E pair_params.chord_length=0.2": ["ekf"]}


def test_cli_sweep(tmp_path: Path, scenario_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    code, text = _cli(
        "sweep", str(scenario_file), "--param", "terrain.angle=10:20:10", "--seeds", "1", "-j", "2"
    )
    assert code == 0, text
    doc = json.loads((tmp_path / "runs" / "sweep-short-terrain_angle" / "sweep.json").read_text())
    assert doc["values"] == [10.0, 20.0]
    assert set(doc["max"]) == {
        "wheel-pi",
        "traction-qp + flat",
        "traction-qp + ekf",
        "traction-qp + truth",
    }


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["trial", "incline20"], "did you mean 'incline-20'"),
        (["trial", "incline-20", "-e", "ekff"], "did you mean 'ekf'"),
        (["compare", "incline-20", "--seeds", "0"], "0 is not in the range x>=1"),
        (["sweep", "incline-20", "-p", "terrain.angle=10:12:1", "-n", "0"], "not in the range"),
        (["trial", "incline-20", "--seed", "-1"], "-1 is not in the range x>=0"),
        (["sweep", "incline-20", "--param", "terrain.angle=0:inf:1"], "finite start:stop:step"),
        (["bench", "sim", "--rates", "0"], "--rates must be comma-separated physics rates"),
        (["bench", "sim", "--seconds", "0"], "not in the range"),
        (["bench", "closed-loop", "--seeds", "0"], "not in the range"),
        (["bench", "closed-loop", "--scenario", "incline20"], "did you mean 'incline-20'"),
        (["sweep", "incline-20", "--param", "terrain.angle=10:5:1"], "start:stop:step"),
        (["sweep", "incline-20", "--param", "terrain.angel=10:12:1"], "does not apply"),
        (["compare", "incline-20", "--workers", "0"], "0 is not in the range x>=1"),
        (["sweep", "incline-20", "-p", "terrain.angle=10:12:2", "--level", "50"], "0<x<=1"),
        (["sweep", "incline-20", "-p", "terrain.angle=10:12:2", "--level", "0"], "0<x<=1"),
        (["compare", "incline-20", "--address", "1.2.3.4:6379"], "needs --backend ray"),
        (["compare", "incline-20", "--json", "/proc/x.json"], "--json /proc/x.json: cannot "),
        (["compare", "incline-20", "-e", "ekf,flat,ekf"], "estimator 'ekf' given more than once"),
        (["compare", "incline-20", "-c", "wheel-pi"], "wheel-pi is the comparison's baseline"),
        (["trial", "incline-20", "-e", "tests.plugins:ExplodingEstimatr"], "'ExplodingEstimator'"),
        (["compare", "incline-20", "-c", "traction-q"], "did you mean 'traction-qp'"),
        (["sweep", "incline-20", "-p", "terrain.angle=10:12:2", "-e", "ekff"], "'ekf'"),
        (["trial", "incline-20", "-E", "initial_angle_sd=0.2"], "did you mean 'initial_angle_std'"),
        (["trial", "incline-20", "-E", "pair_params.chord_lenght=0.2"], "'chord_length'"),
        (["trial", "incline-20", "-C", "speed_kp=fast"], "--controller-param speed_kp"),
        (["trial", "incline-20", "-C", "wheel_gian=1"], "did you mean 'wheel_gain'"),
        (["trial", "incline-20", "-E", "wheel_gain=2"], "'traction-qp' takes it: give it with -C"),
        (["trial", "incline-20", "-C", "rear_filter=false"], "'ekf' takes it: give it with -E"),
        (
            ["compare", "incline-20", "-e", "flat,truth", "-E", "rear_filter=false"],
            "no estimator of flat, truth takes it",
        ),
        (["trial", "incline-20", "-E", "pair_params=x"], "as -E pair_params.KEY=VALUE"),
        # A plugin's own exception while it is built: one line, with what usually causes it.
        (
            ["trial", "incline-20", "-e", "tests.plugins:LateAttributeEstimator"],
            "set the attributes reset() uses before calling super().__init__",
        ),
        (
            ["trial", "incline-20", "-c", "tests.plugins:NoSuperController"],
            "was built without its base class's __init__: call super().__init__(rover, …)",
        ),
        (
            ["trial", "incline-20", "-E", "pair=tests.plugins:NoSuperPairEstimator"],
            "pair estimator 'tests.plugins:NoSuperPairEstimator' was built without its base",
        ),
        (
            ["trial", "incline-20", "-c", "tests.plugins:SelfRoverController"],
            "was built without its base class's __init__: call super().__init__(rover, …)",
        ),
        (
            ["compare", "incline-20", "-c", "tests.plugins:PickyController", "-C", "gain=0"],
            "could not be built: ValueError: gain must be > 0, got 0",
        ),
        (
            [
                *("trial", "incline-20", "-E", "pair=tests.plugins:TunablePairEstimator"),
                *("-E", "pair_params.alpah=0.7"),
            ],
            "(pair_params.…) has no parameter 'alpah'; did you mean 'alpha'",
        ),
        (["compare", "incline-20", "-E", "initial_angle_std=abc"], "must be a number"),
    ],
)
def test_cli_errors_are_one_line(args: list[str], message: str) -> None:
    code, text = _cli(*args)
    assert code != 0
    assert message in text
    assert "Traceback" not in text


def test_cli_trial_warns_of_a_speed_past_the_top_speed(tmp_path: Path) -> None:
    for rover, warns in (("sojourner", True), ("fsrl-microrover", False)):
        path = tmp_path / f"{rover}.toml"
        path.write_text(
            f'rover = "{rover}"\ntarget_speed = 0.05\n[terrain]\nkind = "flat"\n'
            "[goal]\ntimeout = 0.1\n"
        )
        code, text = _cli("trial", str(path), "-o", str(tmp_path / rover), "--no-gif")
        assert code == 0, text  # a 0.1 s trial that times out
        warning = "warning: target_speed 0.05 m/s is 5 times the sojourner rover's top speed"
        assert (warning in text) == warns, text


def test_cli_bench_closed_loop_warns_of_a_speed_past_the_top_speed(tmp_path: Path) -> None:
    path = tmp_path / "sojourner.toml"
    path.write_text(
        'rover = "sojourner"\ntarget_speed = 0.05\n[terrain]\nkind = "flat"\n'
        "[goal]\ntimeout = 0.1\n"
    )
    out = tmp_path / "timing.md"
    code, text = _cli(
        "bench", "closed-loop", "--scenario", str(path), "--seeds", "1", "-o", str(out)
    )
    assert code == 0, text
    assert "warning: target_speed 0.05 m/s is 5 times the sojourner rover's top speed" in text
    assert out.exists()


def test_cli_trial_reports_a_failed_trial(tmp_path: Path, scenario_file: Path) -> None:
    out = tmp_path / "run"
    code, text = _cli(
        "trial", str(scenario_file), "-e", "tests.plugins:ExplodingEstimator", "-o", str(out)
    )
    assert code == 1
    assert "the trial failed" in text and "plugin bug" in text
    assert (out / "summary.json").exists()  # the record is kept


def test_cli_refuses_a_terrain_the_world_cannot_simulate_before_any_trial(
    tmp_path: Path,
) -> None:
    """A corner too sharp for the tangent-plane contact failed in every trial (each writing a
    run folder); it fails when the scenario loads now."""
    bad = tmp_path / "sharp.toml"
    bad.write_text('[terrain]\nkind = "ramp"\nangle = 20.0\nblend = 0.01\n')
    code, text = _cli("trial", str(bad), "-o", str(tmp_path / "run"), "--no-gif")
    assert code == 1
    assert "too sharply curved" in text and "the trial failed" not in text
    assert not (tmp_path / "run").exists()


def test_cli_refuses_a_bad_plugin_value_before_any_trial(
    tmp_path: Path, scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A value a plugin refuses failed in every trial of a grid (each writing its folder)."""
    monkeypatch.chdir(tmp_path)
    code, text = _cli("trial", str(scenario_file), "-C", "stall_hold_time=-1", "-o", "run")
    assert code == 1
    assert "controller 'traction-qp': stall_hold_time must be a number > 0" in text
    assert not (tmp_path / "run").exists()
    code, text = _cli("compare", str(scenario_file), "--seeds", "2", "-C", "stall_hold_time=-1")
    assert code == 1 and "stall_hold_time" in text and "trials failed" not in text
    assert not (tmp_path / "runs").exists()


def test_cli_trial_removes_an_earlier_runs_files_before_writing(
    tmp_path: Path, scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A run stopped while writing (a Ctrl-C during the GIF) left the earlier run's GIF beside
    its own config and summary."""
    out = tmp_path / "run"
    code, text = _cli("trial", str(scenario_file), "-e", "flat", "-o", str(out))
    assert code == 0, text
    assert (out / "climb.gif").exists()

    def interrupted(*args: object, **kwargs: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr("traction.animation.animate_trial", interrupted)
    result = CliRunner().invoke(main, ["trial", str(scenario_file), "--seed", "1", "-o", str(out)])
    assert result.exit_code != 0
    assert json.loads((out / "config.json").read_text())["seed"] == 1
    assert not (out / "climb.gif").exists()


def test_cli_trial_says_when_it_replaces_another_scenario_of_the_same_name(
    tmp_path: Path, scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "b").mkdir()
    other = tmp_path / "b" / scenario_file.name
    other.write_text(scenario_file.read_text().replace("angle = 20.0", "angle = 15.0"))
    code, text = _cli("trial", str(scenario_file), "-e", "flat", "--no-gif")
    assert code == 0 and "another scenario" not in text
    code, text = _cli("trial", str(scenario_file), "-e", "flat", "--no-gif")  # a re-run
    assert code == 0 and "another scenario" not in text
    code, text = _cli("trial", str(other), "-e", "flat", "--no-gif")
    assert code == 0
    assert "holds a report of another scenario of this name" in text


def test_cli_compare_fails_when_a_configuration_errors(
    tmp_path: Path, scenario_file: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    code, text = _cli(
        "compare", str(scenario_file), "--seeds", "1", "-e", "tests.plugins:ExplodingEstimator"
    )
    assert code == 1
    assert "plugin bug" in text and "trials failed" in text
    assert (tmp_path / "runs").exists()  # the table and JSON are still written


def test_integer_fields_can_be_swept() -> None:
    from traction.cli.trials import _parse_range

    name, values = _parse_range("terrain.components=10:12:2")
    assert name == "terrain.components" and values == [10, 12]
    assert all(isinstance(v, int) for v in values)
    sc = load_scenario("rough").with_params({name: values[1]})
    assert sc.terrain.components == 12
    assert _parse_range("terrain.angle=10:11:0.5")[1] == [10.0, 10.5, 11.0]


def _slow_stub(spec: TrialSpec) -> object:
    """Stands in for a trial in the pool: leaves a marker, takes a while."""
    import time

    from traction.trials.parallel import _crashed

    marker = Path(spec.scenario.description)
    marker.mkdir(parents=True, exist_ok=True)
    (marker / f"{spec.seed}").touch()
    time.sleep(0.3)
    summary = _crashed(spec, RuntimeError("stub"))
    return dataclasses.replace(summary, outcome="success", error="")


@pytest.mark.filterwarnings("error::pytest.PytestUnhandledThreadExceptionWarning")
def test_an_interrupted_pool_stops_and_keeps_what_finished(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import multiprocessing
    import threading

    if multiprocessing.get_start_method() != "fork":
        pytest.skip("the stub reaches the workers only with the fork start method")
    import traction.trials.parallel as parallel

    monkeypatch.setattr(parallel, "_summary_only", _slow_stub)
    markers = tmp_path / "ran"
    sc = short().with_params({"description": str(markers)})
    specs = [TrialSpec(sc, "flat", "wheel-pi", seed) for seed in range(30)]
    cache = TrialCache(tmp_path / "cache")

    def interrupt(done: int, total: int) -> None:
        if done >= 1:
            raise KeyboardInterrupt

    thread_errors: list[object] = []
    monkeypatch.setattr(threading, "excepthook", thread_errors.append)
    with pytest.raises(KeyboardInterrupt):
        run_many(specs, workers=2, cache=cache, progress=interrupt)
    for thread in threading.enumerate():  # let a pool thread still running finish
        if thread is not threading.current_thread() and "Manager" in type(thread).__name__:
            thread.join(timeout=5.0)
    assert thread_errors == []  # no traceback from the pool's manager thread
    started = len(list(markers.iterdir()))
    assert started < 10  # the queue was cancelled, not worked through
    assert len(list((tmp_path / "cache").glob("*.json"))) >= 1  # the finished trial is kept


def test_the_cache_key_follows_the_code_and_module_class_plugins(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import traction.trials.runner as runner

    spec = TrialSpec(short(), "flat", "wheel-pi", 0)
    before = spec.config_hash()
    monkeypatch.setattr(runner, "code_fingerprint", lambda: "0123456789abcdef")
    assert spec.config_hash() != before  # an edit to the package gives trials new identities
    monkeypatch.undo()
    assert spec.config_hash() == before
    versions = runner.dependency_fingerprint()
    assert "numpy=" + np.__version__ in versions.split(";")
    assert "pybullet=" in versions and "osqp=" in versions
    monkeypatch.setattr(runner, "dependency_fingerprint", lambda: versions + ";numpy=0")
    assert spec.config_hash() != before  # so does another numpy, OSQP or PyBullet
    monkeypatch.undo()
    plugin = tmp_path / "my_plugin_mod.py"
    plugin.write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    first = runner.plugin_fingerprint("my_plugin_mod:X")
    plugin.write_text("X = 22\n")  # (a new size: file times can be coarser than the writes)
    assert first and runner.plugin_fingerprint("my_plugin_mod:X") != first
    assert runner.plugin_fingerprint("ekf") == ""
    assert runner.plugin_fingerprint("ekf", ESTIMATORS) == ""  # the package's own
    # A class a package re-exports, or an entry point's: any file of its package counts.
    package = tmp_path / "my_plugin_pkg"
    package.mkdir()
    (package / "impl.py").write_text(
        "from traction.estimation import ESTIMATORS\nFlat = ESTIMATORS.get('flat')\n"
        "class Mine(Flat):\n    pass\n"
    )
    (package / "__init__.py").write_text("from .impl import Mine\n")
    via_package = runner.plugin_fingerprint("my_plugin_pkg:Mine")
    registry: Registry[object] = Registry("estimator", "traction.no_such_group", Estimator)
    registry.register("mine", "my_plugin_pkg:Mine")
    via_registry = runner.plugin_fingerprint("mine", registry)
    assert via_package and via_registry
    spec = TrialSpec(short(), "my_plugin_pkg:Mine", "wheel-pi", 0)
    key = spec.config_hash()
    (package / "impl.py").write_text((package / "impl.py").read_text() + "# edited\n")
    assert runner.plugin_fingerprint("my_plugin_pkg:Mine") != via_package
    assert runner.plugin_fingerprint("mine", registry) != via_registry
    assert spec.config_hash() != key
    # A module re-exporting another package's class: the defining package counts too.
    (tmp_path / "reexport_mod.py").write_text("from my_plugin_pkg.impl import Mine\n")
    before = runner.plugin_fingerprint("reexport_mod:Mine")
    (package / "impl.py").write_text((package / "impl.py").read_text() + "# again\n")
    assert runner.plugin_fingerprint("reexport_mod:Mine") != before
    # A virtual environment or hidden folder inside the package is not read.
    hidden = package / ".venv" / "lib"
    hidden.mkdir(parents=True)
    (hidden / "big.py").write_text("Y = 1\n")
    runner._plugin_files.cache_clear()  # the file list is kept per process
    names = {label for _path, label in runner._plugin_files("my_plugin_pkg:Mine", None)}
    assert names == {"my_plugin_pkg/__init__.py", "my_plugin_pkg/impl.py"}


def test_confidence_intervals_use_the_exact_student_quantile() -> None:
    from traction.trials.report import _t975

    assert _t975(19) == pytest.approx(2.0930, abs=1e-4)  # 20 seeds
    assert _t975(11) == pytest.approx(2.2010, abs=1e-4)  # not rounded to 12's 2.179
    assert math.isnan(_t975(0))


def test_ctrl_c_exits_with_status_130(monkeypatch: pytest.MonkeyPatch) -> None:
    import traction.cli.trials as cli_trials

    def interrupted(*_args: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(cli_trials, "_run", interrupted)
    result = CliRunner().invoke(main, ["compare", "incline-20", "-n", "1"])
    assert result.exit_code == 130
    assert "Aborted!" in result.output and "Traceback" not in result.output


@pytest.mark.parametrize("command", ["trial", "compare", "sweep"])
def test_help_names_every_scenario_preset(command: str) -> None:
    from traction.trials.scenario import preset_names

    code, text = _cli(command, "--help")
    assert code == 0 and "TOML" in text
    for name in preset_names():
        assert name in text, name


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["trial", "incline-20", "-o", "{file}/run"], "is a file, not a folder"),
        (["compare", "incline-20", "-n", "1", "-o", "{file}/rep"], "is a file, not a folder"),
        (["compare", "incline-20", "-n", "1", "--json", "{file}/x.json"], "not a folder"),
        (["sweep", "incline-20", "-p", "seed=1,2", "-n", "1", "-o", "{file}/s"], "not a folder"),
        (["bench", "sim", "--seconds", "0.5", "-o", "{file}/x.md"], "is a file, not a folder"),
    ],
)
def test_an_unwritable_output_fails_before_any_simulation(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, args: list[str], message: str
) -> None:
    # Each of these used to simulate everything, then die with a NotADirectoryError traceback
    # (and a trial's run was lost).
    import traction.cli.trials as cli_trials
    import traction.trials.runner as runner

    def no_simulation(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("simulated before checking the output path")

    monkeypatch.setattr(cli_trials, "_run", no_simulation)
    monkeypatch.setattr(runner, "run_trial", no_simulation)
    afile = tmp_path / "afile"
    afile.write_text("mine")
    code, text = _cli(*(a.format(file=afile) for a in args))
    assert code == 1 and message in text, text
    assert "Traceback" not in text and afile.read_text() == "mine"


def test_a_file_system_error_on_a_named_file_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    import traction.cli.trials as cli_trials

    def full_disk(*_args: object) -> None:
        raise OSError(28, "No space left on device", "runs/cache/x.json")

    monkeypatch.setattr(cli_trials, "_run", full_disk)
    result = CliRunner().invoke(main, ["compare", "incline-20", "-n", "1"])
    assert result.exit_code == 1
    assert "Error: runs/cache/x.json: No space left on device" in result.output


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('name = "../../escaped"\n', "name must be a plain word"),
        ('name = ""\n', "name must be a plain word"),
        ("[goal]\ntimeout = 0.001\n", "shorter than one control step"),
        ("[rates]\nphysics = 200.0\ncontrol = 0.01\n", "shorter than one control step"),
    ],
)
def test_scenario_names_and_timeouts_are_checked(tmp_path: Path, extra: str, message: str) -> None:
    from traction.errors import ConfigError
    from traction.trials.scenario import load_scenario

    path = tmp_path / "s.toml"
    terrain = '[terrain]\nkind = "flat"\n'
    # Top-level keys before the first table.
    path.write_text(extra + terrain if not extra.startswith("[") else terrain + extra)
    with pytest.raises(ConfigError, match=message):
        load_scenario(path)


@pytest.mark.parametrize(
    ("terrain", "message"),
    [
        ('kind = "rough"\nhurst = -50.0\n', "hurst"),
        ('kind = "undulating"\namplitudes = [0.1]\nwavelengths = [1.0]\nphases = [0.0, 1.0]\n', ""),
    ],
)
def test_what_only_the_terrain_model_checks_fails_at_load(
    tmp_path: Path, terrain: str, message: str
) -> None:
    # These loaded, then every trial ended as an error.
    from traction.errors import ConfigError
    from traction.trials.scenario import load_scenario

    path = tmp_path / "s.toml"
    path.write_text("[terrain]\n" + terrain)
    with pytest.raises(ConfigError, match=r"\[terrain\] or \[friction\].*" + message):
        load_scenario(path)


def test_overlapping_friction_patches_fail_at_load(tmp_path: Path) -> None:
    from traction.errors import ConfigError
    from traction.trials.scenario import load_scenario

    path = tmp_path / "s.toml"
    path.write_text(
        '[terrain]\nkind = "flat"\n[friction]\npatches = '
        "[{start = 0.1, end = 0.3, mu = 0.3}, {start = 0.2, end = 0.4, mu = 0.9}]\n"
    )
    with pytest.raises(ConfigError, match="overlap"):
        load_scenario(path)


def test_a_start_far_from_the_origin_is_warned_of() -> None:
    from traction.trials.scenario import load_scenario

    sc = load_scenario("incline-20")
    assert not sc.warnings()
    far = sc.with_params({"start_x": 1000.0})
    assert any("far from the origin" in w for w in far.warnings())


def test_sweep_takes_one_param_and_a_bounded_number_of_values() -> None:
    code, text = _cli("sweep", "incline-20", "-p", "seed=1,2", "-p", "target_speed=0.04")
    assert code == 2 and "sweep takes one --param" in text
    code, text = _cli("sweep", "incline-20", "-p", "terrain.angle=1:2:1e-6")
    assert code == 1 and "1000001 values; at most 1000" in text


def test_sweep_marks_trials_that_failed_with_an_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A crashed trial showed as 0 % success, the same as a rover that could not climb.
    import traction.cli.trials as cli_trials
    from traction.trials.runner import TrialSummary

    def half_crashed(specs: list[Any], *_args: object) -> list[TrialSummary]:
        return [
            TrialSummary.empty(
                s.label(), s.seed, "error" if s.scenario.seed == 2 else "timeout", "boom"
            )
            for s in specs
        ]

    monkeypatch.setattr(cli_trials, "_run", half_crashed)
    monkeypatch.chdir(tmp_path)
    code, text = _cli("sweep", "incline-20", "-p", "seed=1,2", "-n", "2", "-o", "out")
    assert code == 1 and "8 of 16 trials failed" in text, text
    table = (tmp_path / "out" / "sweep.md").read_text()
    assert "| 1 | 0% | 0% | 0% | 0% |" in table
    assert "| 2 | 0% (2 errors) |" in table and "trials ended in an error" in table
    doc = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert all(counts == [0, 2] for counts in doc["errors"].values())
    assert len(doc["error_messages"]) == 8
    assert {m["value"] for m in doc["error_messages"]} == {2}
    assert "error at seed = 2 in" in text


def test_a_dangling_link_as_the_output_folder_fails_before_the_trial(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # It passed the check (the path does not "exist"), and the trial ran, then failed on mkdir.
    import traction.trials.runner as runner

    def no_simulation(*_args: object, **_kwargs: object) -> None:
        raise AssertionError("simulated before checking the output path")

    monkeypatch.setattr(runner, "run_trial", no_simulation)
    link = tmp_path / "dl"
    link.symlink_to(tmp_path / "nowhere" / "runs")
    code, text = _cli("trial", "incline-20", "--no-gif", "-o", str(link))
    assert code == 1 and "which does not exist" in text, text


def test_a_sweep_that_warns_at_every_value_prints_a_few_warnings(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from traction.cli.common import warn_scenarios
    from traction.trials.scenario import load_scenario

    sc = load_scenario("incline-20")
    warn_scenarios(*(sc.with_params({"start_x": 200.0 + k}) for k in range(40)))
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 6 and "35 more like these" in lines[-1]


@pytest.mark.parametrize(
    ("fault", "message"),
    [
        ("shape", "returned (4,) angles, (4,) standard deviations and 4 statuses"),
        ("nan", "returned contact angles [nan"),
        ("std", "returned standard deviations [-1."),
        ("status", "returned statuses ('fine'"),
        ("tuple", "returned a tuple"),
        ("degrees", "returned contact angles [12. 12. 12. 12. 12. 12.], past ±π: in degrees?"),
    ],
)
def test_an_estimator_breaking_its_contract_ends_the_trial_with_its_name(
    fault: str, message: str
) -> None:
    name = "tests.plugins:ContractBreakingEstimator"
    for controller in ("traction-qp", "wheel-pi"):  # also where the controller ignores it
        spec = TrialSpec(short(), name, controller, 0, estimator_params={"fault": fault})
        s = run_trial(spec).summary
        assert s.outcome == "error" and f"estimator {name!r} {message}" in s.error, s.error
        assert "EstimatorError" in s.error and s.steps == 2  # the two good steps


def test_a_fault_of_a_chain_s_own_pair_estimator_names_it() -> None:
    pair = "tests.plugins:NaNPairEstimator"
    spec = TrialSpec(short(), "ekf", "wheel-pi", 0, estimator_params={"pair": pair})
    s = run_trial(spec).summary
    assert s.outcome == "error", s.error
    assert f"estimator 'ekf' (its pair estimator {pair!r}) returned" in s.error, s.error


def test_an_estimator_s_plain_string_statuses_are_read_as_statuses() -> None:
    spec = TrialSpec(
        short(),
        "tests.plugins:ContractBreakingEstimator",
        "wheel-pi",
        0,
        estimator_params={"fault": "plain-status"},
    )
    s = run_trial(spec).summary
    assert s.outcome != "error", s.error


def test_a_controller_is_checked_and_its_torques_recorded_as_applied() -> None:
    s = run_trial(TrialSpec(short(), "flat", "tests.plugins:NaNTorques", 0)).summary
    assert s.outcome == "error", s.error
    assert "controller 'tests.plugins:NaNTorques' returned torques [nan" in s.error
    result = run_trial(TrialSpec(short(), "flat", "tests.plugins:HugeTorques", 0))
    assert result.series is not None
    limit = RockerBogie.preset("fsrl-microrover").motor_torque_limit
    torques = result.series.array("torques")
    assert np.all(torques == limit)  # saturated, as the motors apply them
    # The energy is the applied torques' (the asked-for ones would give a thousand times it).
    rates = result.series.array("wheel_rates")
    dt = 1.0 / short().rates.control
    assert result.summary.energy == pytest.approx(float(np.sum(np.abs(limit * rates)) * dt))


def test_run_many_records_a_failing_trial_on_one_worker_too(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from traction.trials import parallel

    original = parallel._summary_only

    def broken(spec: TrialSpec) -> object:
        if spec.seed == 0:
            raise RuntimeError("boom")
        return original(spec)

    monkeypatch.setattr(parallel, "_summary_only", broken)
    specs = [TrialSpec(short(), "flat", "wheel-pi", k) for k in (0, 1)]
    first, second = parallel.run_many(specs, workers=1)
    assert first.outcome == "error" and "worker failed: RuntimeError: boom" in first.error
    assert second.outcome != "error"


def test_a_controller_out_running_the_rover_is_pointed_out(
    tmp_path: Path, scenario_file: Path
) -> None:
    out = tmp_path / "run"
    args = ["trial", str(scenario_file), "-e", "flat", "--no-gif", "-o", str(out)]
    code, text = _cli(*args, "-c", "tests.plugins:HugeTorques")
    assert code == 0, text
    assert "times the fsrl-microrover rover's top speed (0.08 m/s)" in text, text
    code, text = _cli(*args, "-c", "traction-qp")
    assert code == 0 and "top speed" not in text, text


def test_report_folder_names_from_plugin_names_are_safe_and_distinct() -> None:
    from traction.cli.trials import _folder_part, _grid_suffix, _settings_tag

    assert _grid_suffix(("flat", "ekf", "truth"), ("traction-qp",)) == ""
    assert _grid_suffix(("flat", "ekf-map"), ("traction-qp",)) == "-flat-ekf-map"
    assert _grid_suffix(("ekf",), ("my-ctl",)) == "-my-ctl-ekf"
    # Unsafe characters are replaced, and a hash of the exact names keeps folders apart.
    a, b = _folder_part("a:b_c"), _folder_part("a_b:c")
    assert a != b and ":" not in a + b and a.startswith("a_b_c-")
    long = _folder_part(*(f"pkg.module_{k}:Class" for k in range(6)))
    assert len(long) <= 49 and all(c.isalnum() or c in "._+-" for c in long)
    assert _settings_tag((), ()) == ""
    tag = _settings_tag(("x=1",), ())
    assert tag.startswith("-set") and tag != _settings_tag((), ("x=1",))


def test_grids_whose_joined_names_read_two_ways_get_distinct_folders(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    from traction.cli.trials import _grid_suffix
    from traction.control import CONTROLLERS

    names = [*CONTROLLERS.names(), "my", "ctl", "my-ctl"]
    monkeypatch.setattr(CONTROLLERS, "names", lambda: names)
    split, joined = _grid_suffix(("ekf",), ("my", "ctl")), _grid_suffix(("ekf",), ("my-ctl",))
    assert split != joined
    assert split.startswith("-my-ctl-ekf-") and joined.startswith("-my-ctl-ekf-")
    # Names that read one way only keep the plain suffix.
    assert _grid_suffix(("ekf",), ("wheel-pi",)) == "-wheel-pi-ekf"


def test_a_report_folder_holding_a_users_files_is_refused_before_any_work(
    tmp_path: Path, scenario_file: Path
) -> None:
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "series.csv").write_text("my data\n")
    (mine / "table.md").write_text("my table\n")
    (mine / "sweep.md").write_text("my notes\n")
    for command, extra in (("trial", []), ("compare", []), ("sweep", ["-p", "seed=1,2"])):
        code, text = _cli(command, str(scenario_file), *extra, "-o", str(mine))
        assert code != 0 and "which no earlier traction " + command in text, text
        assert "give a new or empty folder" in text, text
    assert (mine / "series.csv").read_text() == "my data\n"
    assert (mine / "table.md").read_text() == "my table\n"
    assert (mine / "sweep.md").read_text() == "my notes\n"
    assert sorted(p.name for p in mine.iterdir()) == ["series.csv", "sweep.md", "table.md"]
    # A trial folder from before reports said who wrote them is still taken as traction's.
    old = tmp_path / "old"
    old.mkdir()
    (old / "config.json").write_text(json.dumps({"scenario": {}, "config_hash": "x"}))
    (old / "climb.gif").write_text("stale")
    code, text = _cli("trial", str(scenario_file), "-e", "flat", "--no-gif", "-o", str(old))
    assert code == 0, text
    assert not (old / "climb.gif").exists()
    assert json.loads((old / "config.json").read_text())["written_by"] == "traction trial"


def test_a_trial_reports_its_progress_towards_the_goal() -> None:
    calls: list[tuple[float, float]] = []
    result = run_trial(
        TrialSpec(short(), "flat", "wheel-pi", 0), progress=lambda *a: calls.append(a)
    )
    assert result.summary.outcome == "success"
    assert len(calls) == (result.summary.steps - 1) // 50 + 1  # every 50 control steps
    done = [c[0] for c in calls]
    assert (
        all(c[1] == 0.15 for c in calls)
        and done == sorted(done)
        and 0.0 <= done[0] < done[-1] <= 0.15
    )


def test_an_edited_copy_of_a_preset_never_overwrites_the_presets_reports(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from importlib import resources

    from traction.cli.trials import _report_name

    monkeypatch.chdir(tmp_path)
    text = (resources.files("traction.trials") / "presets" / "incline-20.toml").read_text()
    same = tmp_path / "same" / "incline-20.toml"
    same.parent.mkdir()
    same.write_text(text)
    assert _report_name(load_scenario(str(same))) == "incline-20"
    edited = tmp_path / "incline-20.toml"
    edited.write_text(text.replace("distance = 0.9 ", "distance = 0.12").replace("40.0", "8.0"))
    sc = load_scenario(str(edited))
    assert sc.goal.distance == 0.12
    name = _report_name(sc)
    assert name.startswith("incline-20-") and name != "incline-20"
    code, out = _cli("trial", str(edited), "-e", "flat", "-c", "wheel-pi", "--no-gif")
    assert code == 0 and "differs from the preset" in out, out
    assert (tmp_path / "runs" / name).is_dir() and not (tmp_path / "runs" / "incline-20").exists()


@pytest.mark.parametrize(
    "path",
    sorted((Path(__file__).resolve().parent.parent / "examples" / "scenarios").glob("*.toml")),
    ids=lambda p: p.stem,
)
def test_the_example_scenarios_load(path: Path) -> None:
    """The scenarios the docs point to under examples/scenarios/ are valid as they stand."""
    scenario = load_scenario(str(path))
    assert scenario.description


def test_a_chain_s_own_pair_estimator_takes_its_settings_in_trials() -> None:
    # -E pair=… -E pair_params.KEY=… was checked against the chain's default pair estimator
    # (ekf): a setting of the user's own pair estimator could never get through.
    from traction.cli.trials import _plugin_settings

    for items in (
        ("pair=tests.plugins:TunablePairEstimator", "pair_params.alpha=0.7"),
        ("pair_params.alpha=0.7", "pair=tests.plugins:TunablePairEstimator"),
    ):
        settings = _plugin_settings(("ekf", "flat"), ("traction-qp",), items, ())
        assert settings.estimators["ekf"]["pair_params"] == {"alpha": 0.7}
        assert settings.estimators["flat"] == {}
        assert settings.takers["-E pair_params.alpha=0.7"] == ("ekf",)


class _RollingBackend(Backend):
    """A rover rolling on flat ground without slip, with no physics engine: the six torques
    push the body against its weight's rolling resistance (a backend of the Backend
    interface alone, as a replayed or hardware backend would be)."""

    def __init__(self, rover: RockerBogie, control_dt: float) -> None:
        self.rover = rover
        self.control_dt = control_dt
        self.reset()

    def reset(self, x: float = 0.0) -> None:
        self.t, self.x, self.v = 0.0, x, 0.0
        self.torques = np.zeros(6)

    def step(self, torques: np.ndarray) -> None:
        r, m = self.rover.wheel_radius, self.rover.total_mass
        force = float(np.sum(torques)) / r - 0.05 * m * self.rover.gravity * np.sign(self.v)
        self.v = max(0.0, self.v + force / m * self.control_dt)
        self.x += self.v * self.control_dt
        self.t += self.control_dt
        self.torques = np.asarray(torques, float)

    def sensors(self) -> RoverMeasurement:
        rates = np.full(6, self.v / self.rover.wheel_radius)
        return RoverMeasurement(self.t, 0.0, 0.0, np.zeros(2), np.zeros(2), rates)

    def truth(self) -> Truth:
        six, two = np.zeros(6), np.zeros(2)
        weight = np.full(6, self.rover.total_mass * self.rover.gravity / 6.0)
        velocity = np.zeros((6, 3))
        velocity[:, 0] = self.v
        return Truth(
            self.t, np.array([self.x, 0.0, 0.1]), np.array([self.v, 0.0, 0.0]), 0.0, 0.0,
            0.0, 0.0, two, two, two, two, np.full(6, self.v / self.rover.wheel_radius), six,
            six, np.ones(6, bool), velocity, six, weight, self.torques / self.rover.wheel_radius,
            self.torques,
        )  # fmt: skip

    def sensor_noise(self) -> RoverNoise:
        return RoverNoise(1e-3, None, 1e-3, 1e-2)

    def side_points(self) -> np.ndarray:
        return np.zeros((2, 5, 2))

    def close(self) -> None:
        pass


def test_the_loop_runs_on_any_backend() -> None:
    # Nothing drove run_trial's world_factory: a backend of the interface alone, no PyBullet.
    sc = short("undulating")
    made: list[_RollingBackend] = []

    def factory(rover: RockerBogie, scenario: object, seed: int) -> Backend:
        made.append(_RollingBackend(rover, 1.0 / sc.rates.control))
        return made[-1]

    for controller in ("wheel-pi", "traction-qp"):
        result = run_trial(TrialSpec(sc, "flat", controller, 0), world_factory=factory)
        s = result.summary
        assert s.outcome == "success", (controller, s.error)
        assert s.distance >= sc.goal.distance and s.mean_slip_all == 0.0
        assert result.series is not None and len(result.series) == s.steps
    assert len(made) == 2


def test_traction_control_with_estimation_slips_less_than_the_baseline() -> None:
    # The project's main claim, in CI (the full comparison is -m slow): on the quick start's
    # incline (5 seeds: wheel-pi 0.0223, traction-qp + ekf 0.0029 mean slip) two seeds each.
    sc = load_scenario("incline-20")
    runs = {
        (est, ctl): [
            run_trial(TrialSpec(sc, est, ctl, seed), record=False).summary for seed in (0, 1)
        ]
        for est, ctl in (("flat", "wheel-pi"), ("ekf", "traction-qp"))
    }
    assert all(s.outcome == "success" for group in runs.values() for s in group)
    baseline = np.mean([s.mean_slip_all for s in runs[("flat", "wheel-pi")]])
    controlled = np.mean([s.mean_slip_all for s in runs[("ekf", "traction-qp")]])
    assert controlled < 0.5 * baseline, (controlled, baseline)


def test_a_trial_whose_figures_fail_keeps_and_says_its_results(
    scenario_file: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    from traction import plots

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("figure backend exploded")

    monkeypatch.setattr(plots, "plot_trial_slip", broken)
    out = tmp_path / "run"
    code, text = _cli("trial", str(scenario_file), "--no-gif", "-o", str(out))
    assert code == 1 and "Traceback" not in text, text
    assert "outcome success" in text and "figures failed (RuntimeError" in text, text
    assert json.loads((out / "summary.json").read_text())["outcome"] == "success"


def test_compare_rows_hold_their_own_configuration_s_seeds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each row of ``traction compare`` aggregates its own configuration's trials (slicing the
    run's summaries the wrong way mixed configurations, and every other test still passed)."""
    (tmp_path / "s.toml").write_text(
        'description = "d"\nstart_x = 0.25\n[terrain]\nkind = "ramp"\nangle = 20.0\n'
        "start = 0.35\nblend = 0.06\n[goal]\ndistance = 0.12\ntimeout = 6.0\n"
    )

    def fake_run(specs: list[TrialSpec], *args: object, **kwargs: object) -> list[TrialSummary]:
        # mean slip = the configuration's position in the grid + seed / 100
        order = list(dict.fromkeys((s.controller, s.estimator) for s in specs))
        base = TrialSummary.empty("x", 0, "success", "")
        return [
            dataclasses.replace(
                base, seed=s.seed, mean_slip_all=order.index((s.controller, s.estimator))
                + s.seed / 100, energy=1.0, time=1.0, distance=0.12, steps=1,
            )
            for s in specs
        ]  # fmt: skip

    monkeypatch.setattr(cli_trials, "_run", fake_run)
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(main, ["compare", "s.toml", "--seeds", "3", "--json", "o.json"])
    assert result.exit_code == 0, result.output
    rows = json.loads(Path("o.json").read_text())["rows"]
    assert [round(r["mean_slip"], 6) for r in rows] == [0.01, 1.01, 2.01, 3.01]
