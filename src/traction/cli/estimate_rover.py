"""``traction estimate-rover``: run a six-wheel rover estimator on a rover's own sensor log."""

from __future__ import annotations

import math
import warnings
from collections import Counter
from collections.abc import Callable
from pathlib import Path

import click
import numpy as np

from ..errors import ConfigError, EstimatorError, UnknownNameError, UnknownParameterError
from ..estimation import (
    ESTIMATORS,
    PAIR_ESTIMATORS,
    ChainEstimator,
    EstimateStatus,
    Estimator,
    RoverEstimates,
    RoverNoise,
    estimate_rover_noise,
    read_rover_log_csv,
    rts_smooth_rover,
    run_rover_estimator,
)
from ..estimation.chain import pair_estimator
from ..estimation.kalman import DIVERGED, KalmanPairEstimator
from ..estimation.log import (
    MAX_ANGLE_NOISE,
    MIN_ROWS_FOR_NOISE,
    FloatArray,
    corrupt_rate_warning,
    corrupt_speed_warning,
    pitch_unit_warnings,
    white_noise_std,
)
from ..estimation.rover_log import SIDES, WHEELS, RoverLog
from ..estimation.rover_smoother import check_smoothable
from ..estimation.rover_track import TrackCheck, check_track
from ..estimation.truth import TruthEstimator
from ..registry import check_parameters, seeded
from ..rover import SIDE_NAMES, RockerBogie, load_rover
from .common import (
    check_log_numbers,
    check_log_outputs,
    default_output,
    log_options,
    noise_option,
    progress_bar,
    running_estimator,
    say,
    say_restarts,
    say_skipped_lines,
    say_slip_tests,
    say_wrote,
    seed_option,
    write_named,
)
from .estimate import declared_types, parse_params, probe_settings

__all__ = ["estimate_rover", "noise_flags", "rover_settings"]

#: The share of the rover's top speed taken as the wheel-centre speed error from slip, by
#: default: what the simulated trials give their estimators (``World.sensor_noise``).
SLIP_SHARE_OF_TOP_SPEED = 0.02
#: A joint angle past this, in [rad], is probably in degrees.
_MAX_JOINT_ANGLE = 1.0
#: A median wheel speed past this many times the rover's top speed says a unit mistake.
_MAX_SPEED_RATIO = 3.0
#: Wheel rates logged as speeds in m/s (``r·ω``) read as a rover at ``r`` [m] of its true
#: speed; a rover whose fastest wheels' 95th-percentile speed stays under this many times
#: ``r`` [1/m] of its top speed is warned about, if that share is at most _MAX_SLOW_SHARE
#: (larger wheels cannot be told from a rover driving slowly).
_SLOW_PER_RADIUS = 2.0
_MAX_SLOW_SHARE = 0.25
#: Four or more wheel columns changing one way at this share of the samples look like angles.
_ONE_WAY_SHARE = 0.95
_MIN_ONE_WAY_WHEELS = 4
#: A one-way wheel column whose range passes this many times the top wheel rate is an angle.
_ANGLE_RANGE = 1.5
#: A step within this of ±2π [rad] is an absolute wheel encoder wrapping.
_WRAP_TOLERANCE = 0.5
#: A side is still if its median wheel rate is under this share of the other side's, and the
#: other side moves at more than this wheel speed [m/s].
_STILL_SHARE = 0.05
_MOVING = 0.005
#: A wheel or side turning against the others on more than this share of the rows where
#: both move is logged with the wrong sign.
_AGAINST_SHARE = 0.5
#: Runs of at most this many rows past ±90° on a wheel, none of them on the last row, are
#: isolated spikes the estimate recovered from, not a diverged run.
_SPIKE_ROWS = 2
_PAIR_PREFIX = "pair_params."


def noise_flags(noise: RoverNoise) -> str:
    """The ``traction estimate-rover`` options that make it assume ``noise`` (in their units,
    to 12 significant digits: a value set in whole degrees comes back exactly)."""
    flags = [f"--pitch-noise {math.degrees(noise.pitch_std):.12g}"]
    if noise.pitch_rate_std is not None:
        flags.append(f"--pitch-rate-noise {math.degrees(noise.pitch_rate_std):.12g}")
    flags += [
        f"--joint-noise {math.degrees(noise.joint_std):.12g}",
        f"--wheel-rate-noise {noise.wheel_rate_std:.12g}",
        f"--slip-noise {noise.slip_speed_std:.12g}",
    ]
    if noise.joint_rate_std is not None:
        flags.append(f"--joint-rate-noise {math.degrees(noise.joint_rate_std):.12g}")
    return " ".join(flags)


def rover_settings(
    estimator: str, factory: object, items: tuple[str, ...], flag: str = "-p"
) -> dict[str, object]:
    """``-p`` items (``flag`` names the option in messages) as keyword arguments of
    ``factory``; ``pair_params.KEY=VALUE`` items are collected into ``pair_params`` and typed
    by the chain's pair estimator."""
    own = tuple(i for i in items if not i.strip().startswith(_PAIR_PREFIX))
    nested = tuple(i.strip()[len(_PAIR_PREFIX) :] for i in items if i not in own)
    for item in nested:
        if not item.partition("=")[0].strip().isidentifier() or "=" not in item:
            raise ConfigError(
                f"--param must be {_PAIR_PREFIX}KEY=VALUE with KEY a parameter of the pair "
                f"estimator, got {_PAIR_PREFIX + item!r}"
            )
    if any(i.partition("=")[0].strip() == "pair_params" for i in own):
        raise ConfigError(
            "--param pair_params: give the pair estimator's settings one by one, as "
            f"{flag} pair_params.KEY=VALUE"
        )
    settings = parse_params(own, declared_types(factory))
    check_parameters(f"estimator {estimator!r}", factory, settings, positional=2)  # type: ignore[arg-type]
    if nested:
        if not (isinstance(factory, type) and issubclass(factory, ChainEstimator)):
            raise UnknownParameterError(
                f"estimator {estimator!r}",
                "pair_params",
                (),
                f"--param pair_params.…: estimator {estimator!r} has no pair estimator to tune",
            )
        pair = settings.get("pair", factory.pair_name)
        if not isinstance(pair, str):
            raise ConfigError(f"--param pair must be a pair estimator name, got {pair!r}")
        pair_factory = pair_estimator(pair)
        try:
            pair_settings = parse_params(nested, declared_types(pair_factory))
        except ConfigError as exc:  # name the key as the user wrote it
            raise ConfigError(str(exc).replace("--param ", f"--param {_PAIR_PREFIX}", 1)) from None
        check_parameters(
            f"pair estimator {pair!r} (pair_params.…)", pair_factory, pair_settings, positional=2
        )
        settings["pair_params"] = pair_settings
    return settings


def _noise(
    log: RoverLog, rover: RockerBogie, given: dict[str, float | None], slip_noise: float | None
) -> tuple[RoverNoise, str, list[str]]:
    """The noise to assume, and a note of where it comes from: the options ``given`` (by
    flag, in their units: deg, deg/s, rad/s) or else the log's own, the slip ``slip_noise``
    [m/s] or else a share of the rover's top speed."""
    guessed = estimate_rover_noise(log)
    usable = {
        "--pitch-noise": True,
        "--pitch-rate-noise": log.pitch_rate is not None,
        "--joint-noise": True,
        "--joint-rate-noise": guessed.joint_rate_std is not None,
        "--wheel-rate-noise": True,
    }
    from_log = [flag for flag, used in usable.items() if used and given[flag] is None]

    def pick(flag: str, guess: float | None, to_si: float = 1.0) -> float | None:
        value = given[flag]
        if not usable[flag]:
            return None
        return guess if value is None else value * to_si

    deg = math.pi / 180.0
    noise = RoverNoise(
        pitch_std=pick("--pitch-noise", guessed.pitch_std, deg),  # type: ignore[arg-type]
        pitch_rate_std=pick("--pitch-rate-noise", guessed.pitch_rate_std, deg),
        joint_std=pick("--joint-noise", guessed.joint_std, deg),  # type: ignore[arg-type]
        wheel_rate_std=pick("--wheel-rate-noise", guessed.wheel_rate_std),  # type: ignore[arg-type]
        slip_speed_std=slip_noise
        if slip_noise is not None
        else SLIP_SHARE_OF_TOP_SPEED * rover.top_speed,
        joint_rate_std=pick("--joint-rate-noise", guessed.joint_rate_std, deg),
    )
    names = [flag[2:].removesuffix("-noise").replace("-", " ") for flag in from_log]
    if not from_log:
        source = "given"
    elif len(from_log) == sum(usable.values()):
        source = "from the log"
    else:
        source = f"{', '.join(names)} from the log, the rest given"
    return noise, source, from_log


def _looks_like_angles(values: np.ndarray, top_rate: float) -> bool:
    """Whether a wheel column [rad/s] looks like the wheel's angle [rad] instead of its rate:
    it changes in one direction from almost every sample to the next (over 20 steps or more;
    steps back by about 2π, an absolute encoder wrapping, left out), *and* either runs over a
    range past 1.5 times ``top_rate`` [rad/s] (the fastest the wheels turn) or wraps by 2π
    twice or more. A rate can change one way for a while (a rover speeding up, a filtered or
    quantised rate), but not past what the motors can do, and does not wrap."""
    finite = values[np.isfinite(values)]
    steps = np.diff(finite)
    wraps = int(np.count_nonzero(np.abs(np.abs(steps) - 2.0 * math.pi) < _WRAP_TOLERANCE))
    steps = steps[(np.abs(steps) < math.pi) & (steps != 0.0)]
    if steps.size < 20:
        return False
    up = float(np.mean(steps > 0))
    if max(up, 1.0 - up) <= _ONE_WAY_SHARE:
        return False
    return float(np.ptp(finite)) > _ANGLE_RANGE * top_rate or wraps >= 2


def _unit_warnings(log: RoverLog, rover: RockerBogie, track: TrackCheck) -> list[str]:
    """Signs of a unit or sign mistake the format checks cannot catch, as sentences.

    * The pitch's (see :func:`~traction.estimation.log.pitch_unit_warnings`).
    * A joint angle in degrees: a sample-to-sample noise above 5°, or an angle past
      ±1 rad (57°), which a rocker-bogie's joints do not reach on terrain it can cross.
    * Wheel *angles* logged instead of rates: four or more wheel columns that
      :func:`_looks_like_angles`.
    * Otherwise, wheel rates in rpm or deg/s: a median wheel speed ``r·|ω|`` (the fastest
      wheel of each row with a wheel rate) above three times the rover's top speed; or wheel
      speeds in m/s: the fastest wheel's 95th-percentile speed under ``2r`` (r in metres) of
      the top speed, for wheels small enough (r ≤ 0.125 m) to tell that from a slow drive.
    * One side's wheels standing still (a median speed under 5 % of the other side's) while
      the other side drives: a side's encoders reading zero or not logged.
    * Encoder signs (:func:`_sign_warnings`): a wheel turning against the other two of its
      side, or the two sides against each other, on most of the rows where they move.
    * The one-track check ``track`` (:func:`~traction.estimation.rover_track.check_track`): a
      side's axle heights that fit one track far better with a column's sign flipped, or
      with a wheel radius more than 25 % off the geometry's.
    * No complete row at all.
    """
    out = pitch_unit_warnings(log.t, log.pitch, log.pitch_rate)
    corrupt = [
        corrupt_speed_warning(log.t, log.wheel_rates[:, k], f"omega_{w}", rover.wheel_radius)
        for k, w in enumerate(WHEELS)
    ]
    if log.pitch_rate is not None:
        corrupt.append(corrupt_rate_warning(log.t, log.pitch_rate, "pitch_rate"))
    out += [warning for warning in corrupt if warning is not None]
    for k, side in enumerate(SIDES):
        for name, values in (
            (f"rocker_{side}", log.rocker_angles[:, k]),
            (f"bogie_{side}", log.bogie_angles[:, k]),
        ):
            spread = white_noise_std(values, 0.0)
            top = float(np.nanmax(np.abs(values))) if np.any(np.isfinite(values)) else 0.0
            if spread > MAX_ANGLE_NOISE or top > _MAX_JOINT_ANGLE:
                why = (
                    f"sample-to-sample noise is {math.degrees(spread):.3g} deg"
                    if spread > MAX_ANGLE_NOISE
                    else f"largest value is {top:.3g} rad ({math.degrees(top):.0f} deg)"
                )
                out.append(f"{name}'s {why}: is it in degrees? it must be in radians")
    top_rate = rover.top_speed / rover.wheel_radius  # [rad/s]
    positions = [
        w for k, w in enumerate(WHEELS) if _looks_like_angles(log.wheel_rates[:, k], top_rate)
    ]
    if len(positions) >= _MIN_ONE_WAY_WHEELS:
        out.append(
            f"omega_{', omega_'.join(positions)} change in one direction at almost every "
            "sample and run past any rate the rover can turn its wheels at, as wheel angles "
            "do: are the encoders logging positions? they must be rates in rad/s "
            "(differentiate the angles over time)"
        )
    else:
        logged = np.any(np.isfinite(log.wheel_rates), axis=1)
        if np.any(logged):
            fastest = np.nanmax(np.abs(log.wheel_rates[logged]), axis=1)
            speed = rover.wheel_radius * float(np.median(fastest))
            if speed > _MAX_SPEED_RATIO * rover.top_speed:
                out.append(
                    f"the wheel rates give a median wheel speed of {speed:.3g} m/s, "
                    f"{speed / rover.top_speed:.0f} times the {rover.name} rover's top speed "
                    f"({rover.top_speed:g} m/s): are they in rpm or deg/s? they must be in "
                    "rad/s (or is --rover's wheel_radius, in metres, wrong?)"
                )
            share = _SLOW_PER_RADIUS * rover.wheel_radius
            high = rover.wheel_radius * float(np.percentile(fastest, 95))
            if share <= _MAX_SLOW_SHARE and high < share * rover.top_speed:
                out.append(
                    f"the wheel rates give wheel speeds of at most {high:.3g} m/s (95th "
                    f"percentile), {high / rover.top_speed:.1%} of the {rover.name} rover's top "
                    f"speed ({rover.top_speed:g} m/s): are they speeds in m/s (r·omega)? they "
                    f"must be in rad/s (divide by the wheel radius, {rover.wheel_radius:g} m); "
                    "ignore this if the rover crawled or stood still most of the log"
                )
    sides = [
        float(np.nanmedian(np.abs(log.wheel_rates[:, 3 * k : 3 * k + 3])))
        if np.any(np.isfinite(log.wheel_rates[:, 3 * k : 3 * k + 3]))
        else 0.0
        for k in range(2)
    ]
    for k, side in enumerate(SIDE_NAMES):
        other = sides[1 - k]
        if other * rover.wheel_radius > _MOVING and sides[k] < _STILL_SHARE * other:
            out.append(
                f"the {side} wheels barely turn (median |omega| {sides[k]:.3g} rad/s) while the "
                f"other side's turn at {other:.3g} rad/s: are the {side} encoders logged, and "
                "in the right columns (_l… left, _r… right)?"
            )
    out += _sign_warnings(log, rover)
    out += track.warnings()
    if np.all(log.dropout):
        out.append(
            "no row has a pitch, all four joint angles and all six wheel rates: every row is a "
            "dropout and nothing was estimated"
        )
    return out


def _against(a: FloatArray, b: FloatArray, moving: float) -> tuple[float, int]:
    """The share of the rows where rates ``a`` and ``b`` [rad/s] both pass ``moving`` on which
    they have opposite signs, and how many such rows there are."""
    both = (np.abs(np.nan_to_num(a)) > moving) & (np.abs(np.nan_to_num(b)) > moving)
    count = int(np.count_nonzero(both))
    if count == 0:
        return 0.0, 0
    return float(np.count_nonzero(np.sign(a[both]) != np.sign(b[both]))) / count, count


def _sign_warnings(log: RoverLog, rover: RockerBogie) -> list[str]:
    """Wheel encoders logged with the wrong sign (a mirrored motor, a side wired backwards).

    A wheel is suspect when it turns against the mean of the other two of its side on most of
    the rows where both move; the sides are suspect when their mean rates have opposite signs
    on most of such rows, which a rover only shows when it turns on the spot. At least 50 such
    rows are needed.
    """
    moving = _MOVING / rover.wheel_radius  # [rad/s]
    rates = log.wheel_rates
    out: list[str] = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the mean of an all-NaN row
        for k in range(2):
            side = rates[:, 3 * k : 3 * k + 3]
            for j in range(3):
                others = np.nanmean(np.delete(side, j, axis=1), axis=1)
                share, count = _against(side[:, j], others, moving)
                if count >= 50 and share > _AGAINST_SHARE:
                    out.append(
                        f"omega_{WHEELS[3 * k + j]} turns against the other two wheels of its "
                        f"side on {share:.0%} of the rows where they move: is its encoder's "
                        "sign flipped? wheel rates must be positive driving forwards"
                    )
        left, right = (np.nanmean(rates[:, 3 * k : 3 * k + 3], axis=1) for k in range(2))
    share, count = _against(left, right, moving)
    if count >= 50 and share > _AGAINST_SHARE:
        out.append(
            f"the left and right wheels turn in opposite directions on {share:.0%} of the rows "
            "where both sides move: is one side's encoder sign flipped (motors mounted "
            "mirrored)? wheel rates must be positive driving forwards on both sides; ignore "
            "this if the rover turned on the spot for most of the log"
        )
    return out


@click.command("estimate-rover")
@click.argument("log_path", metavar="LOG.csv", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--rover",
    "-r",
    "rover_spec",
    required=True,
    metavar="NAME|FILE.toml",
    help="The rover's geometry: a preset (fsrl-microrover, sojourner) or a TOML file of "
    'RockerBogie fields, optionally on top of a preset (preset = "...").',
)
@click.option(
    "--estimator",
    "-e",
    default="ekf",
    show_default=True,
    help="Rover estimator: ekf, ekf-map, ekf-paper, kinematic, flat, or module:Class.",
)
@click.option(
    "--smooth",
    is_flag=True,
    help="Offline: RTS-smooth the bogie pairs (middle and front wheels) and build the rear "
    "wheels on the smoothed middle ones.",
)
@noise_option("--pitch-noise", "DEG", "IMU pitch noise std [deg] [default: from the log].")
@noise_option("--pitch-rate-noise", "DEG/S", "Gyro noise std [deg/s] [default: from the log].")
@noise_option(
    "--joint-noise",
    "DEG",
    "Rocker/bogie encoder noise std [deg] [default: from the log].",
)
@noise_option(
    "--joint-rate-noise",
    "DEG/S",
    "Joint encoder rate noise std [deg/s], for logs with rocker_rate/bogie_rate columns "
    "[default: from the log].",
)
@noise_option(
    "--wheel-rate-noise",
    "RAD/S",
    "Wheel encoder rate noise std [rad/s] [default: from the log].",
)
@noise_option(
    "--slip-noise",
    "M/S",
    "Wheel-centre speed error from slip [m/s]; default: 2 % of the rover's top speed.",
)
@log_options(
    "the six wheels' estimated (and actual) angles",
    "Estimator setting, repeatable (e.g. -p rear_filter=false); the bogie pair's filter as "
    "-p pair_params.KEY=VALUE (e.g. -p pair_params.curvature_psd=0.3).",
)
@seed_option("Seed of a random estimator's generator (one taking an rng argument).")
def estimate_rover(
    log_path: Path,
    rover_spec: str,
    estimator: str,
    output: Path | None,
    plot: Path | None,
    smooth: bool,
    pitch_noise: float | None,
    pitch_rate_noise: float | None,
    joint_noise: float | None,
    joint_rate_noise: float | None,
    wheel_rate_noise: float | None,
    slip_noise: float | None,
    params: tuple[str, ...],
    transient: float,
    seed: int,
) -> None:
    """Estimate all six wheels' contact angles from a rocker-bogie rover's sensor log (CSV).

    LOG.csv holds t [s], pitch, rocker_l, rocker_r, bogie_l, bogie_r [rad] and the wheel
    encoder rates omega_lr, omega_lm, omega_lf, omega_rr, omega_rm, omega_rf [rad/s]; optionally
    pitch_rate, roll, roll_rate, rocker_rate_l/_r, bogie_rate_l/_r, and the truth columns
    gamma_lr … gamma_rf [rad]. A traction trial's run folder holds one: sensors.csv. The output
    has one row per input row: t, gamma_<wheel>, gamma_std_<wheel>, status_<wheel>.
    """
    given = {
        "--pitch-noise": pitch_noise,
        "--pitch-rate-noise": pitch_rate_noise,
        "--joint-noise": joint_noise,
        "--joint-rate-noise": joint_rate_noise,
        "--wheel-rate-noise": wheel_rate_noise,
    }
    check_log_numbers(transient, given)
    if slip_noise is not None and not (math.isfinite(slip_noise) and slip_noise >= 0):
        raise ConfigError(f"--slip-noise must be a number >= 0, got {slip_noise}")
    rover = load_rover(rover_spec)
    factory = _rover_estimator(estimator)  # unknown names fail before reading the log
    settings = rover_settings(estimator, factory, params)
    probe = RoverNoise(0.01, None, 0.01, 0.01)
    probe_settings(estimator, factory, settings, rover, probe)
    if smooth:
        check_smoothable(factory(rover, probe, **settings, **seeded(factory, seed)), estimator)
    out = output or default_output(log_path, estimator, smooth)
    check_log_outputs(log_path, out, plot)
    log = read_rover_log_csv(log_path)
    noise, source, from_log = _noise(log, rover, given, slip_noise)
    dropouts = int(np.count_nonzero(log.dropout))
    say(
        f"{log_path}: {len(log)} rows, {dropouts} dropout row(s) (a NaN pitch, joint or wheel "
        f"reading) predicted through; rover {rover.name}; {_channels(log)}"
    )
    say_skipped_lines(log_path, log.skipped_lines)
    track = check_track(log, rover)
    for warning in _unit_warnings(log, rover, track):
        say(f"warning: {warning}")
    say(track.summary())
    usable = int(np.count_nonzero(~np.isnan(log.pitch)))
    if from_log and usable < MIN_ROWS_FOR_NOISE:
        say(
            f"warning: the sensor noise is estimated from only {usable} row(s) with a pitch, "
            f"too few to trust; pass {', '.join(from_log)}"
        )
    for flag, present in (
        ("--pitch-rate-noise", log.pitch_rate is not None),
        ("--joint-rate-noise", noise.joint_rate_std is not None),
    ):
        if given[flag] is not None and not present:
            column = "pitch_rate" if flag == "--pitch-rate-noise" else "joint-rate"
            say(f"note: {flag} is not used: the log has no {column} values")
    rates = [
        f"pitch rate {math.degrees(noise.pitch_rate_std):.3g} deg/s"
        if noise.pitch_rate_std is not None
        else "",
        f"joint rates {math.degrees(noise.joint_rate_std):.3g} deg/s"
        if noise.joint_rate_std is not None
        else "",
    ]
    slip_source = (
        f" ({SLIP_SHARE_OF_TOP_SPEED:.0%} of the top speed, {rover.top_speed:g} m/s; --slip-noise)"
        if slip_noise is None
        else ""
    )
    say(
        f"noise ({source}): pitch {math.degrees(noise.pitch_std):.3g} deg, "
        + "".join(f"{r}, " for r in rates if r)
        + f"joints {math.degrees(noise.joint_std):.3g} deg, wheel rates "
        f"{noise.wheel_rate_std:.3g} rad/s, slip {noise.slip_speed_std:.3g} m/s{slip_source}"
    )
    with running_estimator(estimator, log_path):
        try:
            est = factory(rover, noise, **settings, **seeded(factory, seed))
            with progress_bar("estimating", len(log)) as update:
                if smooth:
                    result = rts_smooth_rover(est, log, update)
                else:
                    result = run_rover_estimator(est, log, update)
        except EstimatorError as exc:  # the estimator's own (not a wrapped plugin failure)
            raise EstimatorError(f"estimator {estimator!r}: {exc}") from exc
    _check_result(estimator, result, len(log))
    label = f"{estimator}{' + RTS smoother' if smooth else ''}"
    replaced = write_named(result.to_csv, out)
    if plot is not None:
        from ..plots import plot_rover_estimates

        plot_replaced = write_named(
            lambda path: plot_rover_estimates(
                log,
                result,
                path,
                title=f"{log_path.name}: {label} on {rover.name}",
            ),
            plot,
        )
    sides = getattr(est, "sides", ())
    # The built-in chains count their bogie filters' restarts by cause (say_restarts below).
    counted = any(hasattr(getattr(side, "pair", None), "restart_causes") for side in sides)
    _report(label, log, result, transient, smooth, counted)
    say_slip_tests((getattr(side, "pair", None) for side in sides), "slip test (bogie filters)")
    say_restarts((getattr(side, "pair", None) for side in sides), "the bogie filters")
    say_wrote(out, replaced)
    if plot is not None:
        say_wrote(plot, plot_replaced)


def _rover_estimator(name: str) -> Callable[..., Estimator]:
    """The rover estimator ``name``, refusing oracles and pair estimators with a pointer."""
    try:
        factory = ESTIMATORS.get(name)
    except ConfigError as exc:
        try:
            pair = PAIR_ESTIMATORS.get(name)
        except ConfigError:
            if isinstance(exc, UnknownNameError):  # offer what runs on a log
                usable = [n for n in ESTIMATORS.names() if n != TruthEstimator.name]
                raise UnknownNameError("rover estimator (or module:Class)", name, usable) from None
            raise exc from None
        raise ConfigError(
            f"{name!r} is a pair estimator ({getattr(pair, '__qualname__', pair)}): run it on "
            "a pair log with traction estimate, or as the bogie pair's filter here with "
            f"-p pair={name}"
        ) from None
    oracle = isinstance(factory, type) and issubclass(factory, TruthEstimator)
    if oracle:
        raise ConfigError(
            f"estimator {name!r} is the simulator's oracle: it reads the true contact angles, "
            "which a log does not give it; use it in traction trial and compare"
        )
    return factory


def _channels(log: RoverLog) -> str:
    """Which optional channels the log holds, for the summary line."""
    parts = []
    if log.pitch_rate is not None:
        gaps = int(np.count_nonzero(np.isnan(log.pitch_rate)))
        parts.append(f"pitch rate ({gaps} empty cell(s))" if gaps else "pitch rate")
    if log.rocker_rates is not None or log.bogie_rates is not None:
        parts.append("joint rates")
    if log.contact_angles is not None:
        parts.append("truth")
    return f"{', '.join(parts)} present" if parts else "no pitch rate, joint rates or truth"


def _isolated(past: np.ndarray) -> bool:
    """Whether the wheel-steps flagged in ``past`` (rows × wheels) are isolated spikes: runs
    of at most ``_SPIKE_ROWS`` rows on each wheel, and none on the last row."""
    if np.any(past[-1]):
        return False
    for column in past.T:
        run = 0
        for flagged in column.tolist():
            run = run + 1 if flagged else 0
            if run > _SPIKE_ROWS:
                return False
    return True


def _report(
    estimator: str,
    log: RoverLog,
    result: RoverEstimates,
    transient: float,
    smooth: bool,
    counted_restarts: bool = False,
) -> None:
    """Print what the statuses say, a divergence warning and the scores against truth
    (``counted_restarts``: the fresh starts are said by cause elsewhere)."""
    counts = Counter(result.status.ravel().tolist())
    unusual = {k: v for k, v in counts.items() if k != EstimateStatus.OK.value}
    if unusual:
        say(
            "wheel-steps not 'ok': "
            + ", ".join(f"{v} {k}" for k, v in sorted(unusual.items(), key=lambda kv: -kv[1]))
        )
    if unusual.get(EstimateStatus.RESTARTED.value) and not counted_restarts:
        say(
            "'restarted': a bogie filter started afresh, after a time gap over "
            f"{KalmanPairEstimator.MAX_GAP:g} s, when the wheel rates came back after a long "
            f"run without them (over {KalmanPairEstimator.MAX_SPEED_GAP:g} s, or over "
            f"{KalmanPairEstimator.SPEED_CHECK_GAP:g} s against the prediction), from a "
            "diverged state or after a numerical breakdown"
        )
    if unusual.get(EstimateStatus.STATIONARY.value):
        say(
            "'stationary': the wheels stood still, where the rates cannot see the angles; "
            f"there they rest on the rows {'around' if smooth else 'before'} the stop (their σ "
            "says how well they are known)"
        )
    if unusual.get(EstimateStatus.OUTLIER.value):
        say(
            "'outlier': a reading was left out of that step's update, more than 5 sigma off "
            "the prediction; -p pair_params.outlier_sigmas=... widens the gate"
        )
    past = np.abs(result.contact_angles) >= DIVERGED
    wild = int(np.count_nonzero(past))
    if wild and not _isolated(past):
        say(
            f"warning: {wild} wheel-step(s) have a contact angle past ±90 deg (beyond vertical "
            "ground): the estimate has diverged; check the units (t in s, angles in rad, "
            "rates in rad/s), the signs, --rover's geometry and the noise settings"
        )
    elif wild:
        say(
            f"note: {wild} isolated wheel-step(s) of {result.contact_angles.size} have a "
            "contact angle past ±90 deg (beyond vertical ground): a spike the estimate "
            "recovered from"
        )
    if log.has_truth:
        rms = np.degrees(result.rms_error(log, transient))
        if np.all(np.isnan(rms)):
            say(f"note: not scored: no truth after the {transient:g} s transient")
        else:
            cells = ", ".join(
                f"{w} {v:.2f}" if math.isfinite(v) else f"{w} –"
                for w, v in zip(WHEELS, rms.tolist(), strict=True)
            )
            say(
                f"{estimator}: RMS error [deg] {cells}; mean {float(np.nanmean(rms)):.2f} "
                "(rows where the wheel touches the ground)"
            )


def _check_result(estimator: str, result: RoverEstimates, rows: int) -> None:
    """An estimator's output must have one finite row of six per input row, with standard
    deviations >= 0."""
    for name in ("contact_angles", "contact_angle_std"):
        values = getattr(result, name)
        if values.shape != (rows, 6):
            raise EstimatorError(
                f"estimator {estimator!r} returned {name} of shape {values.shape} for {rows} rows"
            )
        bad = ~np.isfinite(values)
        if np.any(bad):
            k = int(np.argmax(np.any(bad, axis=1)))
            raise EstimatorError(
                f"estimator {estimator!r} returned a non-finite {name} at row {k + 1} of the "
                "log's data; estimators must predict through dropouts and never output NaN"
            )
    negative = result.contact_angle_std < 0.0
    if np.any(negative):
        k = int(np.argmax(np.any(negative, axis=1)))
        raise EstimatorError(
            f"estimator {estimator!r} returned a negative standard deviation at row {k + 1} of "
            "the log's data; standard deviations must be >= 0"
        )
