"""Scenario presets and their validation: every bad field gets an error naming it."""

from __future__ import annotations

from pathlib import Path

import pytest

from traction.errors import ConfigError, UnknownNameError
from traction.trials.scenario import PRESET_SCENARIOS, load_scenario, preset_names


def test_all_presets_ship_and_load() -> None:
    assert set(PRESET_SCENARIOS) <= set(preset_names())
    for name in preset_names():
        sc = load_scenario(name)
        assert sc.name == name and sc.description


def test_unknown_preset_suggests() -> None:
    with pytest.raises(UnknownNameError, match="did you mean 'incline-20'"):
        load_scenario("incline20")


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "s.toml"
    p.write_text(text)
    return p


BASE = '[terrain]\nkind = "ramp"\nangle = 20.0\n'


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (BASE + "[goal]\ndistanse = 1.0\n", "unknown field goal.distanse; did you mean 'distance'"),
        ("target_sped = 0.1\n" + BASE, "did you mean 'target_speed'"),
        ('[terrain]\nkind = "rmap"\n', "terrain.kind 'rmap' is not accepted"),
        ('[terrain]\nkind = "ramp"\nheight = 0.1\n', "terrain.height does not apply to kind"),
        ('[terrain]\nkind = "ramp"\nangle = 75.0\n', "terrain.angle must be in"),
        ('rover = "sojurner"\n' + BASE, "did you mean 'sojourner'"),
        ("target_speed = -1.0\n" + BASE, "target_speed must be > 0"),
        (BASE + "[rates]\nphysics = 20.0\ncontrol = 50.0\n", "cannot be longer than a control"),
        (BASE + "[rates]\nphysics = 240.0\ncontrol = 50.0\n", "whole multiple"),
        (
            BASE + "[friction]\ndefault = 0.5\npatches = [{start = 1.0, end = 0.5, mu = 0.3}]\n",
            "start < end",
        ),
        (BASE + "[friction]\ndefault = 'high'\n", "friction.default: expected a number"),
        (BASE + "[friction]\ndefault = 38\n", "must be in (0, 10], got 38.0 (a percentage?"),
        (BASE + "[estimator]\nname = 'ekf'\n", "does not choose the estimator: give the plug"),
        (BASE + "[faults]\ndropout_rate = 1.5\n", "faults.dropout_rate"),
        (BASE + "[sensors]\npitch_noise = -1.0\n", "sensors.pitch_noise must be >= 0"),
        ("seed = 1\n", "missing [terrain]"),
        (BASE + "[goal\n", "invalid TOML"),
        ("seed = -1\n" + BASE, "seed must be >= 0"),
        (BASE + "[rates]\nphysics = inf\ncontrol = 50.0\n", "must be finite and > 0 Hz"),
        (
            '[terrain]\nkind = "undulating"\namplitudes = [0.1]\nwavelengths = [0.0]\n',
            "terrain.wavelengths must hold finite lengths > 0 m",
        ),
        ('[terrain]\nkind = "rough"\ncomponents = 0\n', "terrain.components must be >= 1"),
        # Each used to end the process: out of memory, or a traceback.
        ('[terrain]\nkind = "rough"\ncomponents = 100000000\n', "at most 1000"),
        ("target_speed = 1" + "0" * 400 + "\n" + BASE, "target_speed: an integer of about"),
        ('[terrain]\nkind = "ramp"\nangle = 1' + "0" * 400 + "\n", "terrain.angle: an integer"),
        # Accepted before, then ran for ever (1e9) or blew up (1 Hz).
        (BASE + "[rates]\nphysics = 1e9\ncontrol = 50.0\n", "rates.physics must be in [100"),
        (BASE + "[rates]\nphysics = 1.0\ncontrol = 1.0\n", "rates.physics must be in [100"),
        # What the simulated world refuses fails at load, not in every trial.
        ('[terrain]\nkind = "ramp"\nangle = 20.0\nblend = 0.0\n', "sharp concave corner"),
        (
            '[terrain]\nkind = "undulating"\namplitudes = [0.01]\nwavelengths = [0.001]\n',
            "too sharply curved",
        ),
        # A typo of a table gets a suggestion; a message names its field once.
        ('[terain]\nkind = "ramp"\n', "is [terain] meant to be [terrain]?"),
        (BASE + "[goal]\ntimeout = -1.0\n", "goal.timeout must be > 0"),
        ('[terrain]\nkind = "rough"\nterrain_seed = -1\n', "terrain_seed must be >= 0"),
        ('[terrain]\nkind = "rough"\nshortest = 2.0\n', "below terrain.longest"),
        (BASE + "[faults]\nstuck_after = nan\n", "faults.stuck_after must be a finite time"),
        (BASE + "[faults]\nspike_size = nan\n", "faults.spike_size must be a finite"),
        (BASE + "[faults]\nstuck_encoder = 2.5\n", "expected an integer"),
        (BASE + "[sensors]\npitch_bias = nan\n", "sensors.pitch_bias must be a finite"),
    ],
)
def test_bad_fields_are_named(tmp_path: Path, text: str, message: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario(_write(tmp_path, text))
    assert message in str(info.value)


def test_a_message_names_its_field_once(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        load_scenario(_write(tmp_path, BASE + "[goal]\ntimeout = -1.0\n"))
    assert "goal: goal." not in str(info.value)


def test_an_override_of_a_misspelt_table_suggests_the_field(tmp_path: Path) -> None:
    sc = load_scenario(_write(tmp_path, BASE))
    with pytest.raises(ConfigError, match=r"did you mean 'terrain\.angle'"):
        sc.with_params({"terain.angle": 10.0})


def test_user_file_and_overrides(tmp_path: Path) -> None:
    sc = load_scenario(_write(tmp_path, "seed = 4\n" + BASE))
    assert sc.name == "s" and sc.seed == 4
    steeper = sc.with_params({"terrain.angle": 26.0})
    assert steeper.terrain.angle == 26.0
    assert steeper.config_hash() != sc.config_hash()
    assert sc.with_params({}).config_hash() == sc.config_hash()
    with pytest.raises(ConfigError, match="unknown scenario field"):
        sc.with_params({"terrian.angle": 3.0})
    with pytest.raises(ConfigError, match="does not apply"):
        sc.with_params({"terrain.height": 3.0})


def test_a_non_utf8_file_is_a_config_error(tmp_path: Path) -> None:
    path = tmp_path / "latin1.toml"
    path.write_bytes(b'description = "pente \xe0 20\xb0"\n' + BASE.encode())
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_scenario(path)


def test_a_folder_is_not_a_scenario_and_presets_win_over_local_names(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "step").mkdir()  # a folder named like a preset does not hide the preset
    assert load_scenario("step").name == "step"
    (tmp_path / "sub").mkdir()
    with pytest.raises(ConfigError, match="is a folder"):
        load_scenario("sub/")


def test_presets_have_no_warnings_and_a_speed_past_the_top_speed_warns() -> None:
    for name in preset_names():
        assert load_scenario(name).warnings() == [], name
    fast = load_scenario("incline-20").with_params({"rover": "sojourner"})
    (warning,) = fast.warnings()
    assert "target_speed 0.05 m/s is 5 times the sojourner rover's top speed (0.01 m/s)" in warning
    assert (
        load_scenario("incline-20")
        .with_params({"rover": "sojourner", "target_speed": 0.01})
        .warnings()
        == []
    )
