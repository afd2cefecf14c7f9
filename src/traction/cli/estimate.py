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

from ..errors import (
    ConfigError,
    EstimatorError,
    LogFormatError,
    NumericalError,
    TractionError,
    UnknownNameError,
)
from ..estimation import (
    ESTIMATORS,
    PAIR_ESTIMATORS,
    ContactEKF,
    EstimateStatus,
    KalmanPairEstimator,
    KinematicEstimator,
    OutlierGate,
    PairEstimator,
    PairLog,
    SensorNoise,
    TerrainMapEKF,
    read_log_csv,
    rts_smooth,
)
from ..estimation.kalman import DIVERGED
from ..estimation.log import (
    MIN_ROWS_FOR_NOISE,
    PairEstimates,
    estimate_noise,
    implausible_speeds,
    moving_rows,
    opposite_speeds,
    true_runs,
    unit_warnings,
)
from ..estimation.stack import Sensor
from ..registry import check_built, check_parameters, seeded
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

__all__ = ["coerce_value", "declared_types", "estimate", "parse_params", "probe_settings"]


def _takes_progress(method: typing.Callable[..., object]) -> bool:
    """Whether ``method`` accepts a ``progress`` keyword."""
    try:
        params = inspect.signature(method).parameters
    except (TypeError, ValueError):
        return False
    return "progress" in params or any(p.kind is p.VAR_KEYWORD for p in params.values())


def _pair_estimator(name: str) -> typing.Callable[..., PairEstimator]:
    """The pair estimator ``name``; a rover (six-wheel) estimator's name or class gets a pointer
    to ``traction estimate-rover``."""
    try:
        return PAIR_ESTIMATORS.get(name)
    except ConfigError as exc:
        try:
            rover = ESTIMATORS.get(name)
        except ConfigError:
            if isinstance(exc, UnknownNameError):
                raise UnknownNameError(
                    "pair estimator (or module:Class)", name, PAIR_ESTIMATORS.names()
                ) from None
            raise exc from None
        raise ConfigError(
            f"{name!r} is a rover (six-wheel) estimator "
            f"({getattr(rover, '__qualname__', rover)}): run it on a rover log with traction "
            "estimate-rover; traction estimate takes pair estimators (PairEstimator)"
        ) from None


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


def declared_types(factory: object) -> dict[str, object]:
    """The factory's parameter types: its resolved annotations and, for a parameter without
    one (or where they cannot be resolved), the type of its bool, int, float or str default
    (an unannotated ``gain=1.0`` takes numbers, not text)."""
    target = factory.__init__ if isinstance(factory, type) else factory  # type: ignore[misc]
    try:
        hints: dict[str, object] = dict(typing.get_type_hints(target))
    except Exception:  # unresolvable annotations: the defaults' types alone
        hints = {}
    try:
        params = inspect.signature(target).parameters.values()  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return hints
    # From a default alone, what it could plausibly take: an int default any number (an
    # unannotated ``scale=1`` takes 0.5, whole numbers as int), a number none too (as the
    # untyped reading did); a text default text only ('none' may be a value of its own).
    inferred: dict[type, object] = {
        bool: bool,
        int: int | float | None,
        float: float | None,
        str: str,
    }
    defaults = {p.name: inferred[type(p.default)] for p in params if type(p.default) in inferred}
    return {**defaults, **hints}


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
    if len(kinds) == 1 and typing.get_origin(kinds[0]) is typing.Literal:
        choices = typing.get_args(kinds[0])
        for choice in choices:  # a Literal of names (or numbers): one of them, as written
            if isinstance(choice, str) and text.strip() == choice:
                return choice
            if not isinstance(choice, str | bool) and text.strip() == str(choice):
                return choice
        if allow_none and text.strip().lower() == "none":
            return None
        shown = ", ".join(str(c) for c in choices)
        raise ConfigError(f"--param {key} must be one of {shown}, got {text!r}")
    if set(kinds) == {int, float}:  # any number, a whole one as int (none: below)
        if text.strip().lower() != "none":
            try:
                number = float(text)
            except ValueError:
                raise ConfigError(f"--param {key} must be a number, got {text!r}") from None
            if not math.isfinite(number):
                raise ConfigError(f"--param {key} must be a finite number, got {text!r}")
            return int(number) if number.is_integer() else number
        kinds = [float]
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
        if kind is str:  # text that may say 'none' itself (a mode of that name)
            return text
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


def probe_settings(
    estimator: str,
    factory: typing.Callable[..., object],
    settings: dict[str, object],
    *args: object,
) -> None:
    """Build ``factory(*args, **settings)`` once, so that a bad ``--param`` value fails before
    the log is read (with the estimator's own message).

    Raises:
        ConfigError: where the factory rejects a value.
    """
    if not settings:
        return
    try:
        factory(*args, **settings, **seeded(factory, 0))
    except TractionError:
        raise
    except (TypeError, ValueError, ArithmeticError) as exc:  # overflow: a value far too large
        raise ConfigError(f"--param: estimator {estimator!r} rejects {settings}: {exc}") from exc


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
        if key == "rng":  # whatever its annotation, or none
            raise ConfigError(
                f"--param {key}: a random plugin's generator comes from --seed (in trials, "
                "from the trial's seed), not from a setting"
            )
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
    "--smooth",
    is_flag=True,
    help="Offline RTS smoothing (forward-backward) with the estimator's model.",
)
@noise_option("--pitch-noise", "DEG", "Pitch noise std [deg]; default: estimated from the log.")
@noise_option(
    "--speed-noise",
    "M/S",
    "Wheel-speed noise std [m/s]; default: estimated from the log.",
)
@noise_option(
    "--pitch-rate-noise",
    "DEG/S",
    "Gyro noise std [deg/s]; default: estimated from the log.",
)
@log_options(
    "actual against estimated angles",
    "Estimator setting, repeatable (e.g. -p sign_hypotheses=false -p curvature_psd=2). "
    "Values: true/false, none, numbers, or text.",
)
@seed_option("Seed of a random estimator's generator (one taking an rng argument).")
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
    seed: int,
) -> None:
    """Estimate wheel-ground contact angles from a sensor log (CSV).

    LOG.csv holds columns t [s], pitch [rad], v_rear and v_front [m/s], and optionally
    pitch_rate [rad/s] and the truth columns gamma_rear, gamma_front [rad]. Empty or 'nan'
    cells are dropouts. The output has one row per input row:
    t,gamma_rear,gamma_front,gamma_rear_std,gamma_front_std,status. ekf and ekf-map also
    print how well they fit the log (the pitch's mean squared normalised innovation, about 1
    where it fits) and warn where it is over 2. They learn the front speed reading's scale
    against the rear's (wheels of other radii or wear) and print it, with the -p settings
    that start another log's filter from it; -p speed_scale_std=none takes the two as equally
    scaled.
    """
    if not (math.isfinite(wheelbase) and wheelbase > 0):
        raise ConfigError(f"--wheelbase must be a positive length in metres, got {wheelbase}")
    check_log_numbers(
        transient,
        {
            "--pitch-noise": pitch_noise,
            "--speed-noise": speed_noise,
            "--pitch-rate-noise": pitch_rate_noise,
        },
    )
    factory = _pair_estimator(estimator)  # unknown names fail before reading the log
    keys = {text.partition("=")[0].strip() for text in params}
    for key, flag in (("wheelbase", "--wheelbase"), ("noise", "--pitch-noise/--speed-noise")):
        if key in keys:  # before the value is parsed: its type is not the point
            raise ConfigError(f"--param {key}: give it with {flag}")
    settings = parse_params(params, declared_types(factory))
    check_parameters(f"estimator {estimator!r}", factory, settings, positional=2)
    probe_settings(estimator, factory, settings, wheelbase, SensorNoise(0.01, 0.01))
    if smooth and not (isinstance(factory, type) and issubclass(factory, KalmanPairEstimator)):
        raise ConfigError(
            f"--smooth needs a Kalman-filter estimator (ekf, ekf-map or ekf-paper); "
            f"{estimator!r} has no model to smooth with"
        )
    out = output or default_output(log_path, estimator, smooth)
    check_log_outputs(log_path, out, plot)
    log = read_log_csv(log_path)
    guessed = estimate_noise(log)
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
    unit_notes = unit_warnings(log)  # on the log as read
    log = _drop_implausible_speeds(log, noise.speed_std, log_path)
    dropouts = int(np.count_nonzero(log.dropout))
    rate_text = "absent"
    if log.pitch_rate is not None:
        gaps = int(np.count_nonzero(np.isnan(log.pitch_rate)))
        rate_text = f"present ({gaps} empty cell(s))" if gaps else "present"
    truth_text = "absent"
    if log.has_truth:
        scored = np.isfinite(log.gamma_rear) | np.isfinite(log.gamma_front)  # type: ignore[arg-type]
        truth_text = "present" if np.any(scored) else "columns present but empty"
    say(
        f"{log_path}: {len(log)} rows, {dropouts} dropout row(s) (a NaN pitch or speed) "
        f"predicted through, pitch rate {rate_text}, truth {truth_text}"
    )
    say_skipped_lines(log_path, log.skipped_lines)
    for warning in unit_notes:
        say(f"warning: {warning}")
    guessing = [
        option
        for option, value in (
            ("--pitch-noise", pitch_noise),
            ("--speed-noise", speed_noise),
            *((("--pitch-rate-noise", pitch_rate_noise),) if log.pitch_rate is not None else ()),
        )
        if value is None
    ]
    usable = int(np.count_nonzero(~np.isnan(log.pitch)))
    if guessing and usable < MIN_ROWS_FOR_NOISE:
        say(
            f"warning: the sensor noise is estimated from only {usable} row(s) with a pitch, "
            f"too few to trust (the filter may be far too sure of itself); pass "
            f"{', '.join(guessing)}"
        )
    if log.pitch_rate is None and pitch_rate_noise is not None:
        say("note: --pitch-rate-noise is not used: the log has no pitch_rate values")
    given = [
        name
        for name, value in (("pitch", pitch_noise), ("speed", speed_noise))
        if value is not None
    ]
    source = (
        "given"
        if len(given) == 2
        else f"{' and '.join(given)} given, the rest from the log"
        if given
        else "from the log"
    )
    rate_text = (
        ""
        if noise.pitch_rate_std is None
        else f", pitch rate {math.degrees(noise.pitch_rate_std):.3g} deg/s"
    )
    say(
        f"noise ({source}): pitch {math.degrees(noise.pitch_std):.3g} deg, "
        f"speed {noise.speed_std:.3g} m/s{rate_text}"
    )
    try:
        with running_estimator(estimator, log_path):
            est = factory(wheelbase, noise, **settings, **seeded(factory, seed))
            check_built(est, f"estimator {estimator!r}", "super().__init__(wheelbase, noise)")
            with progress_bar("estimating", len(log)) as update:
                if smooth:
                    result = rts_smooth(est, log, update)
                elif _takes_progress(est.run):
                    result = est.run(log, progress=update)
                else:  # a plugin overriding run(log) as the interface had it before
                    result = est.run(log)
    except NumericalError as exc:
        if "units" in str(exc):
            raise
        raise NumericalError(
            f"{exc} (if the log's units may be off: t in s, pitch in rad, speeds in m/s, "
            "--wheelbase in m)"
        ) from exc
    _check_result(estimator, result, len(log))
    label = f"{estimator}{' + RTS smoother' if smooth else ''}"
    # The files first: a summary line that cannot be printed must not cost the results.
    replaced = write_named(result.to_csv, out)
    if plot is not None:
        from ..plots import plot_pair_estimates

        plot_replaced = write_named(
            lambda path: plot_pair_estimates(
                log, {label: result}, path, title=f"{log_path.name}: {label}"
            ),
            plot,
        )
    say_slip_tests([est])
    say_restarts([est])
    wild = int(
        np.count_nonzero(
            (np.abs(result.gamma_rear) >= DIVERGED) | (np.abs(result.gamma_front) >= DIVERGED)
        )
    )
    if wild and isinstance(est, KinematicEstimator):
        say(
            f"note: {wild} row(s) have a contact angle past ±90 deg (beyond vertical ground): "
            f"{estimator} has no model to hold it back, and on a noisy log such rows are "
            "expected (a filter such as ekf does far better); if there are many, check the "
            "units (t in s, pitch in rad, speeds in m/s, --wheelbase in m)"
        )
    elif wild:
        say(
            f"warning: {wild} row(s) have a contact angle past ±90 deg (beyond vertical ground): "
            "the estimate has diverged; check the units (t in s, pitch in rad, speeds in m/s, "
            "--wheelbase in m) and the noise settings"
        )
    gate = getattr(est, "gate", None)
    left_out = sum(gate.rejected) if isinstance(gate, OutlierGate) else 0
    if left_out:
        rows = int(np.count_nonzero(result.status == EstimateStatus.OUTLIER.value))
        say(
            f"{left_out} sensor reading(s) left out as outliers, on {rows} row(s) "
            "flagged 'outlier' and on dropout rows; -p outlier_sigmas=... widens the gate, "
            "-p outlier_sigmas=none turns it off"
        )
    scale_learned = (
        est.speed_scale_std is not None if isinstance(est, (ContactEKF, TerrainMapEKF)) else None
    )  # None: no such setting
    fit = (
        innovation_report(gate.innovation_means(), scale_learned)
        if isinstance(gate, OutlierGate)
        else None
    )
    if fit is not None:
        say(fit)
    learned = est.speed_scale() if isinstance(est, KalmanPairEstimator) else None
    if learned is not None:
        say(
            f"the front speed reads {learned[0]:.4f} ± {learned[1]:.4f} times the rear's scale "
            "by the end of the log (speed_scale_std: learned as a state)"
        )
        calibration = est.calibration() if isinstance(est, KalmanPairEstimator) else None
        if calibration is not None:
            say(
                "  to start another log's filter from it (worth it for ekf where the wheels "
                "differ, driving the same way; docs/results/estimation-model-fit.md): "
                f"-p speed_scale_mean={math.exp(calibration[0]):.6f} "
                f"-p speed_scale_std={math.sqrt(calibration[1]):.2g}"
            )
            say(
                "  (the filter's model errors move the scale too: on speeds that agreed it "
                "came out up to 0.3 % off on smooth ground and 1.1 % off where the wheelbase "
                "spanned the ground's waves, docs/results/estimation-regimes.md; carry it over "
                "from a long log of smooth ground)"
            )
        if abs(learned[0] - 1.0) <= SCALE_AGREES_SIGMAS * learned[1]:
            say(
                "  that is consistent with equal scales: where the wheels are known to be "
                "scaled alike, -p speed_scale_std=none is more accurate (without a gyro by "
                "0.3-0.5 deg at the front, more when reversing: "
                "docs/results/estimation-model-fit.md)"
            )
    still = int(np.count_nonzero(result.status == EstimateStatus.STATIONARY.value))
    if still:
        say(
            f"{still} row(s) flagged 'stationary': the pair stood still, where the speeds "
            "cannot see the angles; there they rest on the rows "
            f"{'around' if smooth else 'before'} the stop (their σ says how well they are "
            "known)"
        )
    if log.has_truth:
        try:
            rear, front = result.rms_error(log, transient)
        except LogFormatError as exc:
            say(f"note: not scored: {exc}")
        else:
            n_rear, n_front, rows = result.scored_rows(log, transient)
            say(
                f"{label}: RMS error rear {_score(rear, n_rear, rows)}, "
                f"front {_score(front, n_front, rows)}"
            )
    say_wrote(out, replaced)
    if plot is not None:
        say_wrote(plot, plot_replaced)


#: Mean squared normalised innovation of the pitch or the pitch rate above which ``estimate``
#: warns that the filter does not fit the log (about 1 where it does; measured in
#: docs/results/estimation-model-fit.md with ``scripts/model_fit_study.py``).
MISFIT_RATIO = 2.0
#: Fewest kept readings of a sensor for its mean to be judged.
MISFIT_MIN_READINGS = 100
#: A learned front speed scale within this many of its σ of 1 is reported as consistent with
#: equal scales.
SCALE_AGREES_SIGMAS = 2.0


def innovation_report(
    means: dict[Sensor, tuple[float, int]], scale_learned: bool | None = None
) -> str | None:
    """The line on how well the filter fits the log, from the gate's
    :meth:`~traction.estimation.gate.OutlierGate.innovation_means`: the pitch's and the
    pitch rate's (the wheel speeds' mean little, see there); a warning naming the usual
    causes where one passes :data:`MISFIT_RATIO`. ``scale_learned``: whether the estimator
    learns the speeds' scale (None: it cannot), for the hint. None without enough readings."""
    shown = {
        name: means[sensor][0]
        for sensor, name in ((Sensor.PITCH, "pitch"), (Sensor.PITCH_RATE, "pitch rate"))
        if sensor in means and means[sensor][1] >= MISFIT_MIN_READINGS
    }
    if not shown:
        return None
    text = ", ".join(f"{name} {mean:.2f}" for name, mean in shown.items())
    high = [name for name, mean in shown.items() if mean > MISFIT_RATIO]
    hint = {
        None: "",
        False: "; drop -p speed_scale_std=none to learn their ratio",
        True: "; their ratio is learned here, and given below",
    }[scale_learned]
    if not high:
        return (
            f"innovation check: mean squared normalised innovation {text} (about 1 where the "
            "model and the noise settings fit the log)"
        )
    return (
        f"warning: the {' and the '.join(high)} readings disagree with the filter's "
        f"predictions far more than the noise it assumes (mean squared normalised innovation "
        f"{text}; about 1 where the model fits the log, over {MISFIT_RATIO:g} here), so the "
        "angles may be far off. The usual causes: noise settings below the log's noise, a "
        "wrong --wheelbase, v_rear and v_front swapped, wheel speeds scaled unlike each other "
        f"(speeds 1 % apart, from the wheel radii or tyre wear, gave errors of 2-22 deg on the "
        f"training terrains{hint}), or ground rougher than the filter's smooth-terrain model "
        "(docs/results/estimation-model-fit.md)"
    )


def _drop_implausible_speeds(log: PairLog, speed_std: float, path: Path) -> PairLog:
    """The log with both speeds emptied (dropouts) on the rows of
    :func:`~traction.estimation.log.implausible_speeds`, saying where.

    Raises:
        LogFormatError: where the speeds have opposite signs on most rows where the pair moves
            (an encoder's sign flipped), or where no row's speeds are plausible.
    """
    moving = moving_rows(log, speed_std)
    against = int(np.count_nonzero(moving & opposite_speeds(log)))
    total = int(np.count_nonzero(moving))
    if total >= 10 and against > 0.5 * total:
        raise LogFormatError(
            f"{path}: v_rear and v_front have opposite signs on {against} of the {total} rows "
            "where the pair moves: is one encoder's sign flipped? both must be positive "
            "driving forwards"
        )
    bad = implausible_speeds(log, speed_std)
    if not np.any(bad):
        return log
    if np.all(bad | ~(np.isfinite(log.v_rear) & np.isfinite(log.v_front))):
        raise LogFormatError(
            f"{path}: on every row with both speeds, one is under a tenth of the other's: no "
            "rigid pair rolling on the ground gives that; is one encoder stuck, unlogged, or "
            "in other units than the other?"
        )
    runs = true_runs(bad)
    where = ", ".join(f"t {log.t[a]:.6g}–{log.t[b - 1]:.6g} s" for a, b in runs[:3])
    say(
        f"warning: on {int(np.count_nonzero(bad))} row(s) ({where}"
        f"{', …' if len(runs) > 3 else ''}) one wheel speed is under a tenth of the other's, "
        "or of the other sign, which no rigid pair rolling on the ground gives (a stuck or "
        "unlogged encoder, a wheel spinning in place): both speeds there are treated as "
        "dropouts, and those rows flagged 'dropout'"
    )
    return log.without_speeds(bad)


def _score(rms: float, scored: int, rows: int) -> str:
    """An RMS error [rad] for the summary, with the rows it covers where truth was partial."""
    if math.isnan(rms):
        return "not scored (no truth)"
    return f"{math.degrees(rms):.2f} deg" + (
        f" (over {scored} of {rows} rows)" if scored < rows else ""
    )


def _check_result(estimator: str, result: PairEstimates, rows: int) -> None:
    """An estimator's output must have one finite row per input row."""
    for name in ("gamma_rear", "gamma_front", "gamma_rear_std", "gamma_front_std", "status"):
        column = np.asarray(getattr(result, name))
        if column.shape != (rows,):
            raise EstimatorError(
                f"estimator {estimator!r} returned {column.shape[0] if column.ndim else 0} "
                f"{name} value(s) for {rows} rows"
            )
        if name != "status" and not np.all(np.isfinite(column.astype(float))):
            k = int(np.argmax(~np.isfinite(column.astype(float))))
            raise EstimatorError(
                f"estimator {estimator!r} returned a non-finite {name} at row {k + 1} of the "
                "log's data; estimators must predict through dropouts and never output NaN"
            )
