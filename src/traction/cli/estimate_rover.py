"""``traction estimate-rover``: run a six-wheel rover estimator on a rover's own sensor log."""

from __future__ import annotations

import math
import warnings
from collections import Counter
from pathlib import Path

import click
import numpy as np
from scipy.linalg import LinAlgWarning

from ..errors import ConfigError, EstimatorError, TractionError
from ..estimation import (
    ESTIMATORS,
    PAIR_ESTIMATORS,
    ChainEstimator,
    EstimateStatus,
    RoverEstimates,
    RoverNoise,
    estimate_rover_noise,
    read_rover_log_csv,
    run_rover_estimator,
)
from ..estimation.log import MIN_ROWS_FOR_NOISE, white_noise_std
from ..estimation.rover_log import WHEELS, RoverLog
from ..registry import check_parameters
from ..rover import RockerBogie, load_rover
from .common import check_log_numbers, check_log_outputs, log_options, say, write_named
from .estimate import declared_types, parse_params, probe_settings

__all__ = ["estimate_rover"]

#: The share of the rover's top speed taken as the wheel-centre speed error from slip, by
#: default: what the simulated trials give their estimators (``World.sensor_noise``).
SLIP_SHARE_OF_TOP_SPEED = 0.02
#: An angle channel whose sample-to-sample noise is above this, in [rad], is probably in degrees.
_MAX_ANGLE_NOISE = math.radians(5.0)
_PAIR_PREFIX = "pair_params."


def _settings(estimator: str, factory: object, items: tuple[str, ...]) -> dict[str, object]:
    """``-p`` items as keyword arguments of ``factory``; ``pair_params.KEY=VALUE`` items are
    collected into ``pair_params`` and typed by the chain's pair estimator."""
    own = tuple(i for i in items if not i.strip().startswith(_PAIR_PREFIX))
    nested = tuple(i.strip()[len(_PAIR_PREFIX) :] for i in items if i not in own)
    settings = parse_params(own, declared_types(factory))
    if "pair_params" in settings:
        raise ConfigError(
            "--param pair_params: give the pair estimator's settings one by one, as "
            "-p pair_params.KEY=VALUE"
        )
    check_parameters(f"estimator {estimator!r}", factory, settings, positional=2)  # type: ignore[arg-type]
    if nested:
        if not (isinstance(factory, type) and issubclass(factory, ChainEstimator)):
            raise ConfigError(
                f"--param pair_params.…: estimator {estimator!r} has no pair estimator to tune"
            )
        pair = settings.get("pair", factory.pair_name)
        if not isinstance(pair, str):
            raise ConfigError(f"--param pair must be a pair estimator name, got {pair!r}")
        pair_factory = PAIR_ESTIMATORS.get(pair)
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
    log: RoverLog,
    rover: RockerBogie,
    pitch_noise: float | None,
    pitch_rate_noise: float | None,
    joint_noise: float | None,
    wheel_rate_noise: float | None,
    slip_noise: float | None,
) -> tuple[RoverNoise, list[str]]:
    """The noise to assume: given values ([deg], [deg/s], [rad/s], [m/s]) or the log's own;
    and the options left to the log."""
    guessed = estimate_rover_noise(log)
    guessing = [
        flag
        for flag, value in (
            ("--pitch-noise", pitch_noise),
            *((("--pitch-rate-noise", pitch_rate_noise),) if log.pitch_rate is not None else ()),
            ("--joint-noise", joint_noise),
            ("--wheel-rate-noise", wheel_rate_noise),
        )
        if value is None
    ]
    noise = RoverNoise(
        pitch_std=math.radians(pitch_noise) if pitch_noise is not None else guessed.pitch_std,
        pitch_rate_std=None
        if log.pitch_rate is None
        else (
            math.radians(pitch_rate_noise)
            if pitch_rate_noise is not None
            else guessed.pitch_rate_std
        ),
        joint_std=math.radians(joint_noise) if joint_noise is not None else guessed.joint_std,
        wheel_rate_std=wheel_rate_noise if wheel_rate_noise is not None else guessed.wheel_rate_std,
        slip_speed_std=slip_noise
        if slip_noise is not None
        else SLIP_SHARE_OF_TOP_SPEED * rover.top_speed,
    )
    return noise, guessing


def _unit_warnings(log: RoverLog) -> list[str]:
    """Angle channels whose sample-to-sample noise says degrees, as sentences."""
    channels = {"pitch": log.pitch}
    for k, side in enumerate(("l", "r")):
        channels[f"rocker_{side}"] = log.rocker_angles[:, k]
        channels[f"bogie_{side}"] = log.bogie_angles[:, k]
    out = []
    for name, values in channels.items():
        spread = white_noise_std(values, 0.0)
        if spread > _MAX_ANGLE_NOISE:
            out.append(
                f"{name}'s sample-to-sample noise is {math.degrees(spread):.3g} deg: is it in "
                "degrees? it must be in radians"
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
    "--pitch-noise",
    type=float,
    metavar="DEG",
    help="IMU pitch noise std [deg] [default: from the log].",
)
@click.option(
    "--pitch-rate-noise",
    type=float,
    metavar="DEG/S",
    help="Gyro noise std [deg/s] [default: from the log].",
)
@click.option(
    "--joint-noise",
    type=float,
    metavar="DEG",
    help="Rocker/bogie encoder noise std [deg] [default: from the log].",
)
@click.option(
    "--wheel-rate-noise",
    type=float,
    metavar="RAD/S",
    help="Wheel encoder rate noise std [rad/s] [default: from the log].",
)
@click.option(
    "--slip-noise",
    type=float,
    metavar="M/S",
    help="Wheel-centre speed error from slip [m/s]; default: 2 % of the rover's top speed.",
)
@log_options(
    "the six wheels' estimated (and actual) angles",
    "Estimator setting, repeatable (e.g. -p rear_filter=false); the bogie pair's filter as "
    "-p pair_params.KEY=VALUE (e.g. -p pair_params.curvature_psd=0.3).",
)
def estimate_rover(
    log_path: Path,
    rover_spec: str,
    estimator: str,
    output: Path | None,
    plot: Path | None,
    pitch_noise: float | None,
    pitch_rate_noise: float | None,
    joint_noise: float | None,
    wheel_rate_noise: float | None,
    slip_noise: float | None,
    params: tuple[str, ...],
    transient: float,
) -> None:
    """Estimate all six wheels' contact angles from a rocker-bogie rover's sensor log (CSV).

    LOG.csv holds t [s], pitch, rocker_l, rocker_r, bogie_l, bogie_r [rad] and the wheel
    encoder rates omega_lr, omega_lm, omega_lf, omega_rr, omega_rm, omega_rf [rad/s]; optionally
    pitch_rate, roll, roll_rate, rocker_rate_l/_r, bogie_rate_l/_r, and the truth columns
    gamma_lr … gamma_rf [rad]. A traction trial's run folder holds one: sensors.csv. The output
    has one row per input row: t, gamma_<wheel>, gamma_std_<wheel>, status_<wheel>.
    """
    check_log_numbers(
        transient,
        {
            "--pitch-noise": pitch_noise,
            "--pitch-rate-noise": pitch_rate_noise,
            "--joint-noise": joint_noise,
            "--wheel-rate-noise": wheel_rate_noise,
        },
    )
    if slip_noise is not None and not (math.isfinite(slip_noise) and slip_noise >= 0):
        raise ConfigError(f"--slip-noise must be a number >= 0, got {slip_noise}")
    rover = load_rover(rover_spec)
    factory = ESTIMATORS.get(estimator)  # unknown names fail before reading the log
    settings = _settings(estimator, factory, params)
    probe_settings(estimator, factory, settings, rover, RoverNoise(0.01, None, 0.01, 0.01))
    out = output or log_path.with_name(f"{log_path.stem}.{estimator.replace(':', '_')}.csv")
    check_log_outputs(log_path, out, plot)
    log = read_rover_log_csv(log_path)
    noise, guessing = _noise(
        log, rover, pitch_noise, pitch_rate_noise, joint_noise, wheel_rate_noise, slip_noise
    )
    present = [
        name
        for name, value in (
            ("pitch rate", log.pitch_rate),
            ("joint rates", log.rocker_rates),
            ("truth", log.contact_angles),
        )
        if value is not None
    ]
    dropouts = int(np.count_nonzero(log.dropout))
    say(
        f"{log_path}: {len(log)} rows, {dropouts} dropout row(s) (a NaN pitch, joint or wheel "
        f"reading) predicted through; rover {rover.name}; "
        f"{', '.join(present) + ' present' if present else 'no pitch rate, joint rates or truth'}"
    )
    for warning in _unit_warnings(log):
        say(f"warning: {warning}")
    usable = int(np.count_nonzero(~np.isnan(log.pitch)))
    if guessing and usable < MIN_ROWS_FOR_NOISE:
        say(
            f"warning: the sensor noise is estimated from only {usable} row(s) with a pitch, "
            f"too few to trust; pass {', '.join(guessing)}"
        )
    if log.pitch_rate is None and pitch_rate_noise is not None:
        say("note: --pitch-rate-noise is not used: the log has no pitch_rate values")
    rate_text = (
        ""
        if noise.pitch_rate_std is None
        else f", pitch rate {math.degrees(noise.pitch_rate_std):.3g} deg/s"
    )
    from_log = [flag[2:].removesuffix("-noise").replace("-", " ") for flag in guessing]
    source = (
        "given"
        if not guessing
        else f"{', '.join(from_log)} from the log"
        + ("" if len(guessing) == 3 + (log.pitch_rate is not None) else ", the rest given")
    )
    say(
        f"noise ({source}): pitch {math.degrees(noise.pitch_std):.3g} deg{rate_text}, joints "
        f"{math.degrees(noise.joint_std):.3g} deg, wheel rates {noise.wheel_rate_std:.3g} "
        f"rad/s, slip {noise.slip_speed_std:.3g} m/s"
        f"{' (2 % of the top speed; --slip-noise)' if slip_noise is None else ''}"
    )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            warnings.simplefilter("ignore", LinAlgWarning)
            est = factory(rover, noise, **settings)
            result = run_rover_estimator(est, log)
    except TractionError:
        raise
    except Exception as exc:  # a plugin's own failure (or, in a built-in, a bug)
        raise EstimatorError(
            f"estimator {estimator!r} failed on {log_path}: {type(exc).__name__}: {exc}"
        ) from exc
    _check_result(estimator, result, len(log))
    write_named(result.to_csv, out)
    if plot is not None:
        from ..plots import plot_rover_estimates

        write_named(
            lambda path: plot_rover_estimates(
                log, result, path, title=f"{log_path.name}: {estimator} on {rover.name}"
            ),
            plot,
        )
    counts = Counter(result.status.ravel().tolist())
    unusual = {k: v for k, v in counts.items() if k != EstimateStatus.OK.value}
    if unusual:
        say(
            "wheel-steps not 'ok': "
            + ", ".join(f"{v} {k}" for k, v in sorted(unusual.items(), key=lambda kv: -kv[1]))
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
    say(f"wrote {out}")
    if plot is not None:
        say(f"wrote {plot}")


def _check_result(estimator: str, result: RoverEstimates, rows: int) -> None:
    """An estimator's output must have one finite row of six per input row."""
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
