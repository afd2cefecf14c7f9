"""``traction estimate``: run a pair estimator on a user's own log."""

from __future__ import annotations

import inspect
import math
import types
import typing
from pathlib import Path
from typing import Union

import click
import numpy as np

from ..errors import ConfigError, TractionError
from ..estimation import (
    PAIR_ESTIMATORS,
    EstimateStatus,
    KalmanPairEstimator,
    OutlierGate,
    SensorNoise,
    read_log_csv,
    rts_smooth,
)
from ..estimation.log import estimate_noise
from ..registry import check_parameters
from .common import say

__all__ = ["coerce_value", "estimate", "parse_params"]


def parse_value(text: str) -> object:
    """A ``--param`` value whose parameter declares no type: true/false, none, an int, a float,
    else the text itself."""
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


def _declared_types(factory: object) -> dict[str, object]:
    """The factory's parameter types: its resolved annotations or, where they cannot be
    resolved, the type of a parameter's bool, int, float or str default."""
    target = factory.__init__ if isinstance(factory, type) else factory  # type: ignore[misc]
    try:
        return dict(typing.get_type_hints(target))
    except Exception:  # unresolvable annotations: fall back to the defaults' types
        pass
    try:
        params = inspect.signature(target).parameters.values()  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return {}
    return {p.name: type(p.default) for p in params if type(p.default) in (bool, int, float, str)}


def coerce_value(key: str, text: str, hint: object) -> object:
    """Convert ``--param key=text`` to the type ``hint`` declares (``bool``, ``int``, ``float``,
    ``str``, or one of them or None); ``Any`` is parsed by :func:`parse_value`, and any other
    type (an object, a tuple) cannot come from the command line.

    Raises:
        ConfigError: if the text is not a value of the declared type.
    """
    options = typing.get_args(hint) if typing.get_origin(hint) in (Union, types.UnionType) else ()
    allow_none = type(None) in options
    kinds = [k for k in options if k is not type(None)] if options else [hint]
    if len(kinds) == 1 and kinds[0] in (typing.Any, object):
        return parse_value(text)
    if len(kinds) != 1 or kinds[0] not in (bool, int, float, str):
        raise ConfigError(
            f"--param {key} cannot be given on the command line (it takes a "
            f"{getattr(hint, '__name__', None) or str(hint)}); set it from Python instead"
        )
    kind = kinds[0]
    low = text.strip().lower()
    if low == "none":
        if allow_none:
            return None
        raise ConfigError(f"--param {key} cannot be none: give a {kind.__name__}")
    if kind is bool:
        if low in ("true", "false"):
            return low == "true"
        raise ConfigError(f"--param {key} must be true or false, got {text!r}")
    if kind is str:
        return text
    try:
        number = float(text)
    except ValueError:
        raise ConfigError(f"--param {key} must be a number, got {text!r}") from None
    if kind is int:
        if not number.is_integer():
            raise ConfigError(f"--param {key} must be a whole number, got {text!r}")
        return int(number)
    return number


def parse_params(
    items: tuple[str, ...], declared: typing.Mapping[str, object] | None = None
) -> dict[str, object]:
    """``("key=value", …)`` as keyword arguments, each value converted to the type ``declared``
    gives its key (see :func:`coerce_value`); a repeated key is an error."""
    out: dict[str, object] = {}
    for item in items:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise ConfigError(f"--param must be KEY=VALUE with KEY a parameter name, got {item!r}")
        if key in out:
            raise ConfigError(f"--param {key} is given twice")
        hint = (declared or {}).get(key)
        out[key] = parse_value(value) if hint is None else coerce_value(key, value, hint)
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
    settings = parse_params(params, _declared_types(factory))
    for key, flag in (("wheelbase", "--wheelbase"), ("noise", "--pitch-noise/--speed-noise")):
        if key in settings:
            raise ConfigError(f"--param {key}: give it with {flag}")
    check_parameters(f"estimator {estimator!r}", factory, settings, positional=2)
    if settings:  # a bad value fails here, before the log is read
        try:
            factory(wheelbase, SensorNoise(0.01, 0.01), **settings)
        except TractionError:
            raise
        except (TypeError, ValueError) as exc:
            raise ConfigError(
                f"--param: estimator {estimator!r} rejects {settings}: {exc}"
            ) from exc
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
    gate = getattr(est, "gate", None)
    left_out = sum(gate.rejected) if isinstance(gate, OutlierGate) else 0
    if left_out:
        rows = int(np.count_nonzero(result.status == EstimateStatus.OUTLIER.value))
        say(
            f"{left_out} sensor reading(s) left out as outliers, on {rows} row(s) "
            "flagged 'outlier' and on dropout rows; -p outlier_sigmas=... widens the gate, "
            "-p outlier_sigmas=none turns it off"
        )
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
