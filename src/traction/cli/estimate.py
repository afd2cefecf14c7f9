"""``traction estimate``: run a pair estimator on a user's own log."""

from __future__ import annotations

import inspect
import math
from pathlib import Path

import click

from ..errors import ConfigError
from ..estimation import (
    PAIR_ESTIMATORS,
    KalmanPairEstimator,
    SensorNoise,
    read_log_csv,
    rts_smooth,
)
from ..estimation.log import estimate_noise
from ..registry import check_parameters
from .common import say

__all__ = ["estimate", "parse_params"]


def parse_value(text: str) -> object:
    """A ``--param`` value: true/false, none, an int, a float, else the text itself."""
    low = text.strip().lower()
    if low in ("true", "false"):
        return low == "true"
    if low == "none":
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _check_types(name: str, factory: object, settings: dict[str, object]) -> None:
    """Reject a text or number where the parameter's default is a flag, and text where it is a
    number (``--param`` values carry no declared type)."""
    try:
        signature = inspect.signature(factory)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return
    for key, value in settings.items():
        param = signature.parameters.get(key)
        if param is None or param.default is inspect.Parameter.empty or value is None:
            continue
        default = param.default
        if isinstance(default, bool) and not isinstance(value, bool):
            raise ConfigError(f"--param {key} of {name!r} must be true or false, got {value!r}")
        number = isinstance(default, int | float) and not isinstance(default, bool)
        if number and isinstance(value, str | bool):
            raise ConfigError(f"--param {key} of {name!r} must be a number, got {value!r}")


def parse_params(items: tuple[str, ...]) -> dict[str, object]:
    """``("key=value", …)`` as keyword arguments (a repeated key is an error)."""
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise ConfigError(f"--param must be KEY=VALUE with KEY a parameter name, got {item!r}")
        if key in out:
            raise ConfigError(f"--param {key} is given twice")
        out[key] = parse_value(value)
    return out


@click.command()
@click.argument("log_path", metavar="LOG.csv", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--estimator",
    "-e",
    default="ekf",
    show_default=True,
    help="Pair estimator: ekf, ekf-map, ekf-paper, kinematic, flat, or module:Class.",
)
@click.option("--wheelbase", "-l", type=float, required=True, help="Wheel-centre distance [m].")
@click.option(
    "--output",
    "-o",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Estimates CSV [default: LOG.<estimator>.csv beside the log].",
)
@click.option(
    "--plot",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Also draw actual against estimated angles to this PNG.",
)
@click.option(
    "--smooth",
    is_flag=True,
    help="Offline RTS smoothing (forward-backward) with the estimator's model.",
)
@click.option(
    "--pitch-noise",
    type=float,
    metavar="DEG",
    help="Pitch noise std [deg]; default: estimated from the log.",
)
@click.option(
    "--speed-noise",
    type=float,
    metavar="M/S",
    help="Wheel-speed noise std [m/s]; default: estimated from the log.",
)
@click.option(
    "--pitch-rate-noise",
    type=float,
    metavar="DEG/S",
    help="Gyro noise std [deg/s]; default: estimated from the log.",
)
@click.option(
    "--param",
    "-p",
    "params",
    multiple=True,
    metavar="KEY=VALUE",
    help="Estimator setting, repeatable (e.g. -p sign_hypotheses=false -p curvature_psd=2). "
    "Values: true/false, none, numbers, or text.",
)
@click.option(
    "--transient",
    type=float,
    default=0.0,
    show_default=True,
    metavar="S",
    help="Seconds left out at the start when scoring against truth columns.",
)
def estimate(
    log_path: Path,
    estimator: str,
    wheelbase: float,
    output: Path | None,
    plot: Path | None,
    smooth: bool,
    pitch_noise: float | None,
    speed_noise: float | None,
    pitch_rate_noise: float | None,
    params: tuple[str, ...],
    transient: float,
) -> None:
    """Estimate wheel-ground contact angles from a sensor log (CSV).

    LOG.csv holds columns t [s], pitch [rad], v_rear and v_front [m/s], and optionally
    pitch_rate [rad/s] and the truth columns gamma_rear, gamma_front [rad]. Empty or 'nan'
    cells are dropouts. The output has one row per input row:
    t,gamma_rear,gamma_front,gamma_rear_std,gamma_front_std,status.
    """
    if not (math.isfinite(wheelbase) and wheelbase > 0):
        raise ConfigError(f"--wheelbase must be a positive length in metres, got {wheelbase}")
    factory = PAIR_ESTIMATORS.get(estimator)  # unknown names fail before reading the log
    settings = parse_params(params)
    check_parameters(f"estimator {estimator!r}", factory, settings, positional=2)
    _check_types(estimator, factory, settings)
    if settings:  # a bad value fails here, before the log is read
        factory(wheelbase, SensorNoise(0.01, 0.01), **settings)
    if smooth and not (isinstance(factory, type) and issubclass(factory, KalmanPairEstimator)):
        raise ConfigError(
            f"--smooth needs a Kalman-filter estimator (ekf, ekf-map or ekf-paper); "
            f"{estimator!r} has no model to smooth with"
        )
    log = read_log_csv(log_path)
    guessed = estimate_noise(log)
    for flag, value in (
        ("--pitch-noise", pitch_noise),
        ("--speed-noise", speed_noise),
        ("--pitch-rate-noise", pitch_rate_noise),
    ):
        if value is not None and not (math.isfinite(value) and value > 0):
            raise ConfigError(f"{flag} must be a positive number, got {value}")
    noise = SensorNoise(
        math.radians(pitch_noise) if pitch_noise is not None else guessed.pitch_std,
        speed_noise if speed_noise is not None else guessed.speed_std,
        None
        if log.pitch_rate is None
        else (
            math.radians(pitch_rate_noise)
            if pitch_rate_noise is not None
            else guessed.pitch_rate_std
        ),
    )
    dropouts = int(log.dropout.sum())
    say(
        f"{log_path}: {len(log)} rows, {dropouts} dropout row(s) (NaN) predicted through, "
        f"pitch rate {'present' if log.pitch_rate is not None else 'absent'}, "
        f"truth {'present' if log.has_truth else 'absent'}"
    )
    source = "given" if pitch_noise is not None and speed_noise is not None else "from the log"
    rate_text = (
        ""
        if noise.pitch_rate_std is None
        else f", pitch rate {math.degrees(noise.pitch_rate_std):.3g} deg/s"
    )
    say(
        f"noise ({source}): pitch {math.degrees(noise.pitch_std):.3g} deg, "
        f"speed {noise.speed_std:.3g} m/s{rate_text}"
    )
    est = factory(wheelbase, noise, **settings)
    result = rts_smooth(est, log) if smooth else est.run(log)
    label = f"{estimator}{' + RTS smoother' if smooth else ''}"
    if log.has_truth:
        rear, front = result.rms_error(log, transient)
        say(
            f"{label}: RMS error rear {math.degrees(rear):.2f} deg, "
            f"front {math.degrees(front):.2f} deg"
        )
    out = output or log_path.with_name(
        f"{log_path.stem}.{estimator.replace(':', '_')}{'-smooth' if smooth else ''}.csv"
    )
    result.to_csv(out)
    say(f"wrote {out}")
    if plot is not None:
        from ..plots import plot_pair_estimates

        plot_pair_estimates(log, {label: result}, plot, title=f"{log_path.name}: {label}")
        say(f"wrote {plot}")
