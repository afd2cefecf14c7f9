"""The joint-sign check of rover logs (``traction.estimation.rover_track``): the wheels of a
side must ride one track, which a flipped bogie, rocker or pitch sign breaks."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from traction.cli import main
from traction.estimation import (
    JointSignFit,
    RoverLog,
    SignSuspicion,
    joint_sign_fits,
    joint_sign_suspicions,
    joint_sign_warnings,
)
from traction.estimation.rover_track import SIGN_CLASSES, track_residual
from traction.rover import PRESETS
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario

ROVER = PRESETS["fsrl-microrover"]


def _trial_log(scenario: str, distance: float, seed: int) -> RoverLog:
    sc = load_scenario(scenario).with_params({"goal.distance": distance})
    result = run_trial(TrialSpec(sc, "ekf", "traction-qp", seed=seed))
    assert result.summary.outcome == "success", result.summary.error
    assert result.series is not None
    return result.series.sensor_log()


@pytest.fixture(scope="module")
def undulating() -> RoverLog:
    """0.6 m of the undulating preset, where both sides see the same ground (the rockers
    barely move)."""
    return _trial_log("undulating", 0.6, seed=1)


@pytest.fixture(scope="module")
def rough() -> RoverLog:
    """The rough preset's whole run, where the two sides' ground differs and the rockers
    move."""
    return _trial_log("rough", 1.5, seed=0)


def _negate(log: RoverLog, field: str, columns: tuple[int, ...] = ()) -> RoverLog:
    values = getattr(log, field).copy()
    if values.ndim == 1:
        values = -values
    else:
        values[:, list(columns)] *= -1.0
    return replace(log, **{field: values})


def _suspects(log: RoverLog) -> list[SignSuspicion]:
    return joint_sign_suspicions(log, ROVER)


def test_the_logs_own_signs_fit_best_and_give_no_warning(undulating: RoverLog) -> None:
    fits = joint_sign_fits(undulating, ROVER)
    assert [f.side for f in fits] == ["l", "r"]
    for fit in fits:
        assert isinstance(fit, JointSignFit) and fit.logged_fits
        assert fit.rows > 300 and fit.travel_m > 0.3
        # About the sensors' noise (0.5° of pitch over the axles' lever arms), and a flipped
        # bogie at least three times worse.
        assert fit.residuals_m[0] < 2e-3
        assert fit.residuals_m[1] > 3.0 * fit.residuals_m[0]
    assert _suspects(undulating) == []
    assert joint_sign_warnings(undulating, ROVER) == []


def test_a_flipped_bogie_is_named_on_its_side_only(undulating: RoverLog) -> None:
    """The other side fits as logged, which clears the pitch."""
    [left] = _suspects(_negate(undulating, "bogie_angles", (0,)))
    assert left.sides == ("l",) and left.alternatives == (("bogie_l",),)
    assert left.logged_m[0] > 3.0 * left.flipped_m[0]
    [right] = _suspects(_negate(undulating, "bogie_angles", (1,)))
    assert right.sides == ("r",) and right.alternatives == (("bogie_r",),)


def test_a_flipped_pitch_is_named_with_the_bogies_it_cannot_be_told_from(
    undulating: RoverLog,
) -> None:
    """With still rockers a flipped pitch tilts each bogie as a flipped bogie would (the
    whole side mirrored), so both are named, as one suspicion for both sides."""
    flipped = _negate(_negate(undulating, "pitch"), "pitch_rate")
    for log in (flipped, _negate(undulating, "bogie_angles", (0, 1))):
        [both] = _suspects(log)
        assert both.sides == ("l", "r")
        assert set(both.alternatives) == {("pitch",), ("bogie_l", "bogie_r")}


def test_a_still_rocker_cannot_be_judged_and_is_not_warned_about(undulating: RoverLog) -> None:
    log = _negate(undulating, "rocker_angles", (0,))
    rocker = SIGN_CLASSES.index(("rocker",))
    for fit in joint_sign_fits(log, ROVER):
        assert fit.residuals_m[rocker] == pytest.approx(fit.residuals_m[0], rel=0.1)
    assert _suspects(log) == []


def test_where_the_rockers_move_a_flipped_rocker_or_pitch_is_told_apart(rough: RoverLog) -> None:
    assert _suspects(rough) == []
    [left] = _suspects(_negate(rough, "rocker_angles", (0,)))
    assert left.sides == ("l",) and left.alternatives == (("rocker_l",),)
    [both] = _suspects(_negate(_negate(rough, "pitch"), "pitch_rate"))
    assert both.sides == ("l", "r") and both.alternatives == (("pitch",),)


def test_wheel_rates_logged_backwards_are_named(undulating: RoverLog, rough: RoverLog) -> None:
    """Wheel rates of the wrong sign lay the axles out along the track in reverse, so no
    joint flip makes them fit: one side's, or all six."""
    for log in (undulating, rough):
        [left] = _suspects(_negate(log, "wheel_rates", (0, 1, 2)))
        assert left.sides == ("l",) and left.alternatives == (("omega_l",),)
        [both] = _suspects(_negate(log, "wheel_rates", tuple(range(6))))
        assert both.sides == ("l", "r") and both.alternatives == (("omega_l", "omega_r"),)
    [warning] = joint_sign_warnings(_negate(undulating, "wheel_rates", tuple(range(6))), ROVER)
    assert "the sign of all six wheel rates looks wrong" in warning


def test_dropouts_and_spikes_do_not_hide_a_flip_or_raise_a_false_alarm(
    undulating: RoverLog,
) -> None:
    rng = np.random.default_rng(4)
    n = len(undulating)
    gone = rng.random(n) < 0.1
    spiked = rng.random((n, 2)) < 0.01
    bogie = undulating.bogie_angles + np.where(spiked, rng.normal(0.0, 0.3, (n, 2)), 0.0)
    log = replace(
        undulating,
        pitch=np.where(gone, math.nan, undulating.pitch),
        bogie_angles=np.where(gone[:, None], math.nan, bogie),
        wheel_rates=np.where(gone[:, None], math.nan, undulating.wheel_rates),
    )
    assert _suspects(log) == []
    [left] = _suspects(_negate(log, "bogie_angles", (0,)))
    assert left.alternatives == (("bogie_l",),)


def test_too_short_a_drive_gives_no_verdict(undulating: RoverLog) -> None:
    """Less than one and a half rover lengths of travel: no wheel reaches ground another one
    crossed, so nothing is judged, whatever the signs."""
    short = replace(
        undulating,
        **{
            name: getattr(undulating, name)[:150]
            for name in ("t", "pitch", "rocker_angles", "bogie_angles", "wheel_rates")
        },
        pitch_rate=None,
        roll=None,
        roll_rate=None,
        contact_angles=None,
    )
    assert joint_sign_fits(_negate(short, "bogie_angles", (0, 1)), ROVER) == []
    standing = replace(undulating, wheel_rates=np.zeros_like(undulating.wheel_rates))
    residual, rows, travel = track_residual(standing, ROVER, 0)
    assert math.isnan(residual) and rows == 0 and travel == 0.0
    assert joint_sign_warnings(standing, ROVER) == []


def test_estimate_rover_warns_about_a_flipped_bogie(undulating: RoverLog, tmp_path: Path) -> None:
    path = tmp_path / "flipped.csv"
    _negate(undulating, "bogie_angles", (1,)).to_csv(path)
    result = CliRunner().invoke(
        main, ["estimate-rover", str(path), "-r", "fsrl-microrover", "-o", str(tmp_path / "o.csv")]
    )
    assert result.exit_code == 0, result.output
    lines = [line for line in result.output.splitlines() if line.startswith("warning:")]
    assert len(lines) == 1 and "right wheels" in lines[0]
    assert re.search(r"the sign of bogie_r looks wrong", lines[0]), lines[0]
    assert "pitch must be positive nose up" in lines[0]  # the conventions, to fix it by
