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
    check_track,
    joint_sign_fits,
    joint_sign_suspicions,
    joint_sign_warnings,
    track_warnings,
    wheel_radius_fit,
    wheel_radius_warnings,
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
    """The other side fits as logged, which rules out the pitch alone. (With still rockers
    the pitch and the other bogie flipped together fit as well: the mirror of the first.)"""
    [left] = _suspects(_negate(undulating, "bogie_angles", (0,)))
    assert left.sides == ("l",) and left.alternatives == (("bogie_l",), ("pitch", "bogie_r"))
    assert left.logged_m[0] > 3.0 * left.flipped_m[0]
    [right] = _suspects(_negate(undulating, "bogie_angles", (1,)))
    assert right.sides == ("r",) and right.alternatives[0] == ("bogie_r",)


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
    [left] = _suspects(_negate(rough, "bogie_angles", (0,)))
    assert left.alternatives == (("bogie_l",),)
    # The mirror of a pitch flip, told apart because the right side clears the pitch.
    [left] = _suspects(_negate(_negate(rough, "rocker_angles", (0,)), "bogie_angles", (0,)))
    assert left.sides == ("l",) and left.alternatives[0] == ("rocker_l", "bogie_l")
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
    assert left.alternatives[0] == ("bogie_l",)


def test_zero_offsets_are_not_sign_errors_and_do_not_hide_one(rough: RoverLog) -> None:
    """An encoder's constant zero offset tilts a bogie for good, which the track's per-axle
    offsets take up; a tilted IMU tilts the whole track."""
    offset = replace(rough, bogie_angles=rough.bogie_angles + np.radians([5.0, -8.0]))
    assert _suspects(offset) == []
    assert _suspects(replace(rough, pitch=rough.pitch + np.radians(10.0))) == []
    [left] = _suspects(_negate(offset, "bogie_angles", (0,)))
    assert left.alternatives[0] == ("bogie_l",)


def test_every_angle_negated_is_the_mirror_and_cannot_be_seen(undulating: RoverLog) -> None:
    """The pitch, both rockers and both bogies negated (a pitch positive nose down, with
    every joint the same way) is the log of the ground upside down: it fits as well, so it
    is not warned about (README)."""
    log = _negate(_negate(undulating, "pitch"), "pitch_rate")
    log = _negate(_negate(log, "rocker_angles", (0, 1)), "bogie_angles", (0, 1))
    assert _suspects(log) == []


def test_a_wheel_rate_glitch_is_left_out(undulating: RoverLog) -> None:
    """One sample of a 32-bit counter wrap: left out, not a 6 GB track."""
    rates = undulating.wheel_rates.copy()
    rates[300, 1] = 4.29e9
    log = replace(undulating, wheel_rates=rates)
    [fit, _] = joint_sign_fits(log, ROVER)
    assert fit.travel_m < 1.0 and fit.logged_fits
    assert _suspects(_negate(log, "bogie_angles", (0,)))[0].alternatives[0] == ("bogie_l",)


def test_too_short_a_drive_gives_no_verdict(undulating: RoverLog) -> None:
    """Less than 1.2 rover lengths of travel: hardly any wheel reaches ground another one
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
    check = check_track(short, ROVER)
    assert check.warnings() == [] and check.radius is None
    assert check.summary().startswith("one-track check (signs, wheel radius): no verdict")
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
    [summary] = [line for line in result.output.splitlines() if "one-track check" in line]
    assert summary.startswith("one-track check: the signs look wrong (RMS as logged: left")


def test_the_wheel_radius_is_found_from_the_log(rough: RoverLog) -> None:
    """Within a few per cent of the simulated wheel's (a little less: the wheels slip a
    little, so they turn more than the ground they cross), whatever radius the geometry
    gives, and only a clearly wrong one is warned about."""
    fit = wheel_radius_fit(rough, ROVER)
    assert fit is not None and not fit.off
    assert 0.93 < fit.best_scale < 1.01
    assert fit.given_m == pytest.approx(fit.best_m, rel=0.1)
    assert list(fit.scales) == sorted(fit.scales)
    assert wheel_radius_warnings(rough, ROVER) == []
    for error in (0.5, 0.7, 1.5):
        given = replace(ROVER, wheel_radius=error * ROVER.wheel_radius)
        fit = wheel_radius_fit(rough, given)
        assert fit is not None and fit.off, error
        found = fit.best_scale * given.wheel_radius
        assert found == pytest.approx(ROVER.wheel_radius, rel=0.07), error
        assert fit.given_m > 2.0 * fit.best_m
    half = replace(ROVER, wheel_radius=0.5 * ROVER.wheel_radius)
    [warning] = wheel_radius_warnings(rough, half)
    assert "wheel radius of 0.034" in warning and "times the 0.0175 m" in warning, warning
    # The log's signs are still judged right with the wrong radius, and the radius is not
    # judged on a side whose signs are in doubt.
    assert joint_sign_suspicions(rough, half) == []
    assert track_warnings(rough, half) == [warning]
    [sign] = track_warnings(_negate(rough, "bogie_angles", (0,)), ROVER)
    assert "bogie_l" in sign


def test_a_log_too_short_for_the_geometrys_radius_is_not_judged(undulating: RoverLog) -> None:
    """0.6 m: at a radius twice the wheel's it would cover enough ground, where so short a
    track fits anything; at the wheel's own it does not, so there is no verdict."""
    fit = wheel_radius_fit(undulating, ROVER)
    assert fit is None or not fit.off
    assert wheel_radius_warnings(undulating, ROVER) == []


def test_a_radius_search_cut_short_by_the_travel_gives_no_verdict(undulating: RoverLog) -> None:
    """On 0.6 m only radii above the wheel's cover the search's 2.4 rover lengths: the
    smallest of them fits best because the smaller ones are not judged, not because the
    residual turns back up there. That is no verdict, for the right radius (where a "best"
    radius 1.3 times the wheel's was once reported) and for one 30 % too small (where a
    warning's figure once came from the edge of what was judged)."""
    for scale in (1.0, 0.7):
        given = replace(ROVER, wheel_radius=scale * ROVER.wheel_radius)
        assert wheel_radius_fit(undulating, given) is None, scale
        assert "wheel radius: no verdict" in check_track(undulating, given).summary()


def test_a_metre_of_driving_pins_the_radius_though_smaller_radii_are_not_judged() -> None:
    """On 1.0 m the radii below about 0.7 of the wheel's travel too little to be judged, but
    the residual has clearly turned back up above that cut-off: the radius is found and a
    wrong one warned about (a rule that wanted the probe at best / 1.4 judged lost these).

    A metre of the rough preset: there the residual at 1.4 times the radius found is 2.2-2.4
    times the best (the verdict needs 1.5). On a metre of `undulating`, which this test drove
    until session 29, it is only 1.49-1.55 times the best for the same seed with `ekf`,
    `flat` or the true angles driving, so a verdict there hangs on the trial's last digits
    (the session-29 bogie filter's change to the closed loop turned two of them into no
    verdict)."""
    log = _trial_log("rough", 1.0, seed=1)
    for scale in (1.0, 0.7, 1.5):
        given = replace(ROVER, wheel_radius=scale * ROVER.wheel_radius)
        fit = wheel_radius_fit(log, given)
        assert fit is not None, scale
        assert fit.best_scale * given.wheel_radius == pytest.approx(ROVER.wheel_radius, rel=0.04)
        assert fit.off == (scale != 1.0), scale
        assert math.isinf(fit.residuals_m[0])  # the smallest radius is not judged


def test_a_short_drive_gives_no_radius_verdict(undulating: RoverLog) -> None:
    standing = replace(undulating, wheel_rates=np.zeros_like(undulating.wheel_rates))
    assert wheel_radius_fit(standing, ROVER) is None
    assert wheel_radius_warnings(standing, ROVER) == []


def test_a_side_logged_too_briefly_does_not_veto_the_other_sides_radius(rough: RoverLog) -> None:
    """The radius fit needs every side it is given judged at a radius; a side whose bogie
    encoder died after 250 rows (too little travel at most radii) left every radius unjudged,
    and a wheel radius 30 % small went unwarned (a review's case)."""
    bogie = rough.bogie_angles.copy()
    bogie[250:, 1] = np.nan  # the right bogie encoder dies
    dead = replace(rough, bogie_angles=bogie)
    for error, off in ((1.0, False), (0.7, True)):
        given = replace(ROVER, wheel_radius=error * ROVER.wheel_radius)
        check = check_track(dead, given)
        assert check.radius is not None, error
        assert check.radius.off == off, error
        found = check.radius.best_scale * given.wheel_radius
        assert found == pytest.approx(ROVER.wheel_radius, rel=0.07), error
