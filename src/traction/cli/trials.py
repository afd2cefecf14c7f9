"""``traction trial``, ``traction compare`` and ``traction sweep``."""

from __future__ import annotations

import copy
import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import click

from ..errors import ConfigError, TractionError, UnknownParameterError
from ..io import atomic_write_text
from ..trials.report import COMPARE_ESTIMATORS
from .common import (
    SCENARIO_HASH,
    WRITTEN_BY,
    check_output_file,
    check_report_folder,
    count_option,
    progress_bar,
    say,
    seed_option,
    warn_overspeed,
    warn_scenarios,
)

__all__ = ["compare", "sweep", "trial"]

_RUNS = Path("runs")
#: Everything ``traction trial`` writes into its run folder.
_TRIAL_ARTEFACTS = frozenset(
    {
        "config.json",
        "summary.json",
        "series.csv",
        "sensors.csv",
        "angles.png",
        "slip.png",
        "torques.png",
        "climb.gif",
    }
)
#: Everything ``traction compare`` writes into its report folder.
_COMPARE_ARTEFACTS = frozenset({"compare.json", "table.md", "compare.png"})
#: Everything ``traction sweep`` writes into its report folder.
_SWEEP_ARTEFACTS = frozenset({"sweep.json", "sweep.md", "sweep.png"})


def _backend_options(f: Any) -> Any:
    f = click.option("--address", default=None, help="Ray cluster address (with --backend ray).")(f)
    f = click.option(
        "--backend",
        type=click.Choice(["local", "ray"]),
        default="local",
        show_default=True,
        help="Where trials run.",
    )(f)
    f = count_option("--workers", "-j", default=1, help="Local worker processes.")(f)
    f = click.option("--no-cache", is_flag=True, help="Ignore and do not write the trial cache.")(f)
    return f


def _seeds(n: int) -> str:
    """``"1 seed"``, ``"5 seeds"``."""
    return f"{n} seed" if n == 1 else f"{n} seeds"


def _json_dump(path: Path, data: Any) -> None:
    def clean(v: Any) -> Any:
        if isinstance(v, float) and not math.isfinite(v):
            return None
        if isinstance(v, dict):
            return {k: clean(x) for k, x in v.items()}
        if isinstance(v, list | tuple):
            return [clean(x) for x in v]
        return v

    atomic_write_text(path, json.dumps(clean(data), indent=2) + "\n")


def _param_options(f: Any) -> Any:
    f = click.option(
        "--controller-param",
        "-C",
        "controller_items",
        multiple=True,
        metavar="KEY=VALUE",
        help="A setting of the controller(s) (repeatable): in compare and sweep, given to each "
        "controller that takes it (the wheel-pi baseline keeps its defaults).",
    )(f)
    f = click.option(
        "--estimator-param",
        "-E",
        "estimator_items",
        multiple=True,
        metavar="KEY=VALUE",
        help="A setting of the estimator(s) (repeatable; pair_params.KEY=VALUE tunes a chain's "
        "bogie filter): in compare and sweep, given to each estimator that takes it.",
    )(f)
    return f


@dataclass(frozen=True)
class PluginSettings:
    """The ``-E``/``-C`` settings of a run, per plugin.

    Attributes:
        estimators: Each estimator's keyword arguments.
        controllers: Each controller's keyword arguments.
        takers: Each ``-E``/``-C`` item (as given, ``-E ``/``-C `` prefixed) and the plugins
            that take it.
    """

    estimators: dict[str, dict[str, Any]]
    controllers: dict[str, dict[str, Any]]
    takers: dict[str, tuple[str, ...]]

    def text(self) -> str:
        """The settings as one line, each with the plugins that take it ('' without any)."""
        return "; ".join(f"{item} ({', '.join(names)})" for item, names in self.takers.items())


def _distribute(
    flag: str,
    kind: str,
    names: tuple[str, ...],
    items: tuple[str, ...],
    parse: Callable[[str, tuple[str, ...]], dict[str, Any]],
    elsewhere: Callable[[str], str] = lambda item: "",
) -> tuple[dict[str, dict[str, Any]], dict[str, tuple[str, ...]]]:
    """Give each item to the plugins of ``names`` that take it (``parse`` raises
    :class:`ConfigError` for one that does not); an item no plugin takes is an error. A
    ``pair_params.KEY=VALUE`` item is checked with the ``pair=NAME`` items of the run, for
    the plugins that take them: its key is one of that pair estimator's."""
    takers: dict[str, tuple[str, ...]] = {}
    context = tuple(i for i in items if i.partition("=")[0].strip() == "pair")
    for item in items:
        taking: list[str] = []
        errors: list[ConfigError] = []
        for name in names:
            with_pair: tuple[str, ...] = ()
            if context and item.strip().startswith("pair_params."):
                try:
                    parse(name, context)
                    with_pair = context
                except ConfigError:
                    pass  # a plugin without a pair estimator: the item alone says so
            try:
                parse(name, (*with_pair, item))
                taking.append(name)
            except ConfigError as exc:
                errors.append(exc)
        if not taking:
            # A plugin that has the parameter but refuses the value says the most.
            named = [e for e in errors if not isinstance(e, UnknownParameterError)]
            # Else the one that suggests a close match (a typo), not the first plugin's
            # "takes no parameters" (flat's, first in the default grid).
            suggesting = [
                e for e in errors if isinstance(e, UnknownParameterError) and e.suggestions
            ]
            which = f" (no {kind} of {', '.join(names)} takes it)" if len(names) > 1 else ""
            message = str((named or suggesting or errors)[0])
            hint = elsewhere(item) if not named else ""
            raise ConfigError(message.replace("--param", flag, 1) + which + hint)
        takers[f"{_SHORT[flag]} {item}"] = tuple(taking)
    out = {}
    for name in names:  # (``elsewhere``: a hint where the other flag's plugins take an item)
        own = tuple(i for i in items if name in takers[f"{_SHORT[flag]} {i}"])
        try:
            out[name] = parse(name, own)
        except ConfigError as exc:  # e.g. a key given twice
            raise ConfigError(str(exc).replace("--param", flag, 1)) from None
    return out, takers


_SHORT = {"--estimator-param": "-E", "--controller-param": "-C"}


def _plugin_settings(
    estimators: tuple[str, ...],
    controllers: tuple[str, ...],
    estimator_items: tuple[str, ...],
    controller_items: tuple[str, ...],
) -> PluginSettings:
    """``-E``/``-C`` items as the named plugins' keyword arguments, typed by their signatures.
    Each item goes to the plugins of the run that take it; one that none takes fails here,
    before any trial, with close matches."""
    from ..control import CONTROLLERS
    from ..estimation import ESTIMATORS
    from ..registry import check_parameters
    from .estimate import declared_types, parse_params
    from .estimate_rover import rover_settings

    def estimator(name: str, items: tuple[str, ...]) -> dict[str, Any]:
        return rover_settings(name, ESTIMATORS.get(name), items, flag="-E")

    def controller(name: str, items: tuple[str, ...]) -> dict[str, Any]:
        factory = CONTROLLERS.get(name)
        settings = parse_params(items, declared_types(factory))
        check_parameters(f"controller {name!r}", factory, settings, positional=2)
        return settings

    def taken_by(
        kind: str, flag: str, names: tuple[str, ...], parse: Callable[..., object]
    ) -> Callable[[str], str]:
        def hint(item: str) -> str:
            for name in names:
                try:
                    parse(name, (item,))
                except ConfigError:
                    continue
                return f"; {kind} {name!r} takes it: give it with {flag}"
            return ""

        return hint

    est, est_takers = _distribute(
        "--estimator-param",
        "estimator",
        estimators,
        estimator_items,
        estimator,
        taken_by("controller", "-C", controllers, controller),
    )
    ctrl, ctrl_takers = _distribute(
        "--controller-param",
        "controller",
        controllers,
        controller_items,
        controller,
        taken_by("estimator", "-E", estimators, estimator),
    )
    return PluginSettings(est, ctrl, {**est_takers, **ctrl_takers})


#: Characters kept in folder names made from plugin names (the others become ``_``).
_FOLDER_SAFE = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789._+-")
_FOLDER_PART_MAX = 60


def _outcome_line(s: Any) -> str:
    """A trial summary's line: outcome, time, distance, slip, energy, angle error."""
    return (
        f"outcome {s.outcome}{': ' + s.error if s.error else ''}; time {s.time:.1f} s, "
        f"distance {s.distance:.2f} m, mean slip {s.mean_slip_all:.3f}, energy {s.energy:.2f} J, "
        f"angle RMS {math.degrees(s.mean_angle_rms):.2f} deg"
    )


def _folder_part(*names: str) -> str:
    """Names joined by ``-`` for a folder name. Characters other than letters, digits and
    ``._+-`` become ``_``; where that changed anything, or the result is longer than 60
    characters, it is cut to 40 and a hash of the exact names appended, so that two different
    sets of names never share a folder."""
    text = "-".join(names)
    safe = "".join(c if c in _FOLDER_SAFE else "_" for c in text)
    if safe == text and len(safe) <= _FOLDER_PART_MAX:
        return safe
    digest = hashlib.sha1(json.dumps(list(names)).encode()).hexdigest()[:8]
    return f"{safe[:40]}-{digest}"


def _settings_tag(estimator_items: tuple[str, ...], controller_items: tuple[str, ...]) -> str:
    """``-set<hash>`` for a run with settings (so it never overwrites the defaults' folder),
    else ''."""
    if not (estimator_items or controller_items):
        return ""
    digest = hashlib.sha1(
        json.dumps([sorted(estimator_items), sorted(controller_items)]).encode()
    ).hexdigest()
    return f"-set{digest[:8]}"


@click.command()
@click.argument("scenario")
@click.option("--estimator", "-e", default="ekf", show_default=True, help="Rover estimator.")
@click.option("--controller", "-c", default="traction-qp", show_default=True, help="Controller.")
@seed_option("Trial seed.")
@click.option(
    "--output",
    "-o",
    type=click.Path(file_okay=False, path_type=Path),
    help="Run folder [default: runs/<scenario>/<controller>+<estimator>-seed<k>]. A folder "
    "holding files of the run's names that no earlier trial wrote is refused.",
)
@click.option("--no-gif", is_flag=True, help="Skip the side-view animation.")
@_param_options
def trial(
    scenario: str,
    estimator: str,
    controller: str,
    seed: int,
    output: Path | None,
    no_gif: bool,
    estimator_items: tuple[str, ...],
    controller_items: tuple[str, ...],
) -> None:
    """Run one closed-loop trial and write a run folder: the resolved config, the time series
    (CSV), the sensor log the estimator was given (sensors.csv, with the true contact angles;
    traction estimate-rover reads it), the summary (JSON), plots (angles, slip, torques) and a
    side-view GIF.

    SCENARIO is a preset (incline-20, low-friction-patch, rough, step, undulating) or the
    path of a scenario TOML file (see src/traction/trials/presets/ for the format).
    """
    from ..animation import animate_trial
    from ..control import CONTROLLERS
    from ..estimation import ESTIMATORS
    from ..plots import plot_trial_angles, plot_trial_slip, plot_trial_torques
    from ..rover import RockerBogie
    from ..trials.runner import TrialSpec, run_trial
    from ..trials.scenario import load_scenario
    from .estimate_rover import noise_flags

    sc = load_scenario(scenario)
    ESTIMATORS.get(estimator)
    CONTROLLERS.get(controller)
    chosen = _plugin_settings((estimator,), (controller,), estimator_items, controller_items)
    warn_scenarios(sc)
    spec = TrialSpec(
        sc,
        estimator,
        controller,
        seed,
        chosen.estimators[estimator],
        chosen.controllers[controller],
    )
    _check_plugins([spec])
    tag = _settings_tag(estimator_items, controller_items)
    folder = output or _RUNS / _report_name(sc) / _folder_part(
        f"{controller}+{estimator}-seed{seed}{tag}"
    )
    # Before the simulation, not after it.
    check_report_folder(
        "--output",
        folder,
        "trial",
        _TRIAL_ARTEFACTS,
        "config.json",
        ("scenario", "config_hash"),
        sc.config_hash(),
    )
    settings = chosen.text()
    say(
        f"trial {sc.name}: {controller} + {estimator}, seed {seed}"
        + (f" ({settings})" if settings else "")
    )
    goal_mm = max(1, round(1000 * sc.goal.distance))
    with progress_bar("simulating [mm to the goal]", goal_mm) as update:
        result = run_trial(spec, progress=lambda done, _goal: update(round(1000 * done), goal_mm))
        update(goal_mm, goal_mm)
    s = result.summary
    series = result.series
    folder.mkdir(parents=True, exist_ok=True)
    # An earlier run's artefacts go first: a run stopped while writing (a Ctrl-C during the
    # GIF) must not leave them beside this one's as if they were its own.
    for name in _TRIAL_ARTEFACTS:
        (folder / name).unlink(missing_ok=True)
    _json_dump(
        folder / "config.json",
        {
            WRITTEN_BY: "traction trial",
            SCENARIO_HASH: sc.config_hash(),
            "scenario": sc.to_dict(),
            "estimator": estimator,
            "controller": controller,
            "seed": seed,
            "estimator_params": spec.estimator_params,
            "controller_params": spec.controller_params,
            "config_hash": spec.config_hash(),
        },
    )
    label = f"{sc.name}: {controller} + {estimator}, seed {seed}" + (
        f" ({settings})" if settings else ""
    )
    try:
        if series is not None and len(series):
            series.to_csv(folder / "series.csv")
            comments = [
                f"traction trial {sc.name}, {controller} + {estimator}, seed {seed}, rover "
                f"{sc.rover} (estimate-rover --rover {sc.rover})"
            ]
            if estimator_items:
                comments.append(
                    "the estimator's settings: "
                    + " ".join(f"-p {item}" for item in estimator_items)
                )
            if series.sensor_noise is not None:
                comments.append("the estimator assumed: " + noise_flags(series.sensor_noise))
            series.sensor_log().to_csv(folder / "sensors.csv", comments)
            plot_trial_angles(series, folder / "angles.png", f"{label} — contact angles")
            plot_trial_slip(series, folder / "slip.png", f"{label} — slip")
            plot_trial_torques(series, folder / "torques.png", f"{label} — torques")
            if not no_gif:
                rover = RockerBogie.preset(sc.rover)
                terrain = sc.build_terrain(rover)
                animate_trial(series, rover, terrain.profile(0), folder / "climb.gif", label)
    except Exception as exc:  # a figure failed: the results are kept and said
        _json_dump(folder / "summary.json", asdict(s))
        say(_outcome_line(s))
        raise TractionError(
            f"the trial's figures failed ({type(exc).__name__}: {exc}); its summary.json and "
            f"CSVs are in {folder}/"
        ) from exc
    # Written last: a folder without it holds a run stopped while writing (a Ctrl-C).
    _json_dump(folder / "summary.json", asdict(s))
    say(_outcome_line(s))
    warn_overspeed([s], _top_speed(sc), sc.rover)
    say(f"wrote {folder}/")
    if s.outcome == "error":
        raise click.ClickException(f"the trial failed: {s.error}")


def _run(
    specs: list[Any],
    label: str,
    workers: int,
    backend: str,
    address: str | None,
    no_cache: bool,
) -> list[Any]:
    """Run trials with a progress bar, through the shared cache unless ``no_cache``."""
    from ..trials.parallel import TrialCache, run_many

    if address is not None and backend != "ray":
        raise click.UsageError("--address is the Ray cluster's: it needs --backend ray")
    cache = None if no_cache else TrialCache(_RUNS / "cache")
    with progress_bar(label, len(specs)) as update:
        return run_many(
            specs,
            workers=workers,
            backend=backend,  # type: ignore[arg-type]
            address=address,
            cache=cache,
            progress=update,
        )


def _grid_specs(
    sc: Any,
    seeds: int,
    grid: Any,
    settings: PluginSettings | None = None,
) -> list[Any]:
    """Trial specs of each (controller, estimator) of ``grid``, seeds times; the baseline
    (estimator ``none``, which runs with ``flat``) keeps its defaults, the others take their
    ``settings`` (each spec its own copy)."""
    from ..trials.runner import TrialSpec

    est_settings = settings.estimators if settings else {}
    ctrl_settings = settings.controllers if settings else {}
    specs = []
    for controller, estimator in grid:
        baseline = estimator == "none"
        est = "flat" if baseline else estimator
        est_params = {} if baseline else est_settings.get(estimator, {})
        ctrl_params = {} if baseline else ctrl_settings.get(controller, {})
        for seed in range(seeds):
            specs.append(
                TrialSpec(
                    sc, est, controller, seed, copy.deepcopy(est_params), copy.deepcopy(ctrl_params)
                )
            )
    return specs


def _check_plugins(specs: list[Any]) -> None:
    """Build each distinct configuration's plugins once before any trial (a value a plugin
    refuses fails here, not in every trial)."""
    from ..trials.runner import check_plugins

    seen: set[tuple[str, ...]] = set()
    for spec in specs:
        key = (
            spec.scenario.config_hash(),
            spec.estimator,
            spec.controller,
            repr(spec.estimator_params),
            repr(spec.controller_params),
        )
        if key not in seen:
            seen.add(key)
            check_plugins(spec)


def _report_name(sc: Any) -> str:
    """The scenario's name in report folder names: its name, or for a scenario of a preset's
    name that differs from the preset (a user's edited copy), the name and a hash of its
    settings, so that its reports never overwrite the preset's."""
    from ..trials.scenario import load_scenario, preset_names

    if sc.name not in preset_names() or sc.to_dict() == load_scenario(sc.name).to_dict():
        return str(sc.name)
    tag = f"{sc.name}-{sc.config_hash()[:8]}"
    say(f"note: {sc.name} differs from the preset of that name; its reports go to {tag} folders")
    return tag


def _top_speed(sc: Any) -> float:
    """The scenario's rover's top speed [m/s]."""
    from ..rover import PRESETS

    return float(PRESETS[sc.rover].top_speed)


def _names(flag: str, text: str) -> tuple[str, ...]:
    """A comma-separated list of plugin names."""
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    if not names:
        raise click.UsageError(f"{flag} needs at least one name")
    return names


def _readings(tokens: list[str], known: frozenset[str]) -> int:
    """In how many ways ``tokens`` joined by ``-`` split into a sequence of ``known`` names
    (stops counting at 2)."""
    ways = [1] + [0] * len(tokens)  # ways[i]: splits of the first i tokens
    for end in range(1, len(tokens) + 1):
        for start in range(end):
            if ways[start] and "-".join(tokens[start:end]) in known:
                ways[end] = min(2, ways[end] + ways[start])
    return ways[-1]


def _grid_suffix(estimators: tuple[str, ...], controllers: tuple[str, ...]) -> str:
    """The report folder's suffix for a non-default grid: ``-<controllers>`` unless just
    traction-qp, then ``-<estimators>`` unless the default three; '' for the default.

    Where the names joined by ``-`` read in more than one way as plugin names (``-c my,ctl``
    and ``-c my-ctl`` with plugins ``my``, ``ctl`` and ``my-ctl``), a hash of the grid is
    appended, so that two grids never share a report folder."""
    from ..control import CONTROLLERS
    from ..estimation import ESTIMATORS

    parts = [] if controllers == ("traction-qp",) else list(controllers)
    if estimators != COMPARE_ESTIMATORS:
        parts += estimators
    if not parts:
        return ""
    text = _folder_part(*parts)
    known = frozenset([*CONTROLLERS.names(), *ESTIMATORS.names()])
    if _readings("-".join(parts).split("-"), known) > 1:
        grid = json.dumps([list(controllers), list(estimators)])
        text += "-" + hashlib.sha1(grid.encode()).hexdigest()[:8]
    return "-" + text


@click.command()
@click.argument("scenario")
@count_option("--seeds", "-n", default=5, help="Trials per configuration.")
@click.option(
    "--json",
    "json_path",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Also write the results as JSON here.",
)
@click.option(
    "--output",
    "-o",
    type=click.Path(file_okay=False, path_type=Path),
    help="Report folder [default: runs/compare-<scenario>, with -<controller>…-<estimator>… "
    "appended for a non-default -c or -e, and -set<hash> with -E or -C]. A folder holding "
    "files of the report's names that no earlier compare wrote is refused.",
)
@click.option(
    "--estimators",
    "-e",
    default=",".join(COMPARE_ESTIMATORS),
    show_default=True,
    help="Rover estimators to run each controller with, comma-separated (registry names or "
    "module:Class).",
)
@click.option(
    "--controllers",
    "-c",
    default="traction-qp",
    show_default=True,
    help="Controllers to run with each estimator, comma-separated (registry names or "
    "module:Class); the wheel-pi baseline always runs.",
)
@_param_options
@_backend_options
def compare(
    scenario: str,
    seeds: int,
    json_path: Path | None,
    output: Path | None,
    estimators: str,
    controllers: str,
    estimator_items: tuple[str, ...],
    controller_items: tuple[str, ...],
    workers: int,
    backend: str,
    address: str | None,
    no_cache: bool,
) -> None:
    """Compare wheel-pi and traction-qp with flat, ekf and truth contact angles (or other
    controllers and estimators: -c, -e; with settings: -C, -E).

    Prints the table (success rate, mean slip with a 95 % CI, energy, time, estimator RMS) and
    writes a report folder with the table, the JSON and a comparison plot.

    SCENARIO is a preset (incline-20, low-friction-patch, rough, step, undulating) or the
    path of a scenario TOML file (see src/traction/trials/presets/ for the format).
    """
    from ..plots import plot_compare
    from ..trials.report import aggregate, compare_grid, compare_json, markdown_table
    from ..trials.scenario import load_scenario

    names, ctrls = _names("-e", estimators), _names("-c", controllers)
    grid = compare_grid(names, ctrls)
    settings = _plugin_settings(names, ctrls, estimator_items, controller_items)
    sc = load_scenario(scenario)
    warn_scenarios(sc)
    # A non-default grid gets its own folder, so it never overwrites the standard comparison.
    tag = _settings_tag(estimator_items, controller_items)
    folder = output or _RUNS / f"compare-{_report_name(sc)}{_grid_suffix(names, ctrls)}{tag}"
    # Before the trials, not after them.
    check_report_folder(
        "--output",
        folder,
        "compare",
        _COMPARE_ARTEFACTS,
        "compare.json",
        ("scenario", "rows"),
        sc.config_hash(),
    )
    if json_path is not None:
        check_output_file("--json", json_path)
    specs = _grid_specs(sc, seeds, grid, settings)
    _check_plugins(specs)
    summaries = _run(specs, f"compare {sc.name}", workers, backend, address, no_cache)
    rows = []
    for k, (controller, estimator) in enumerate(grid):
        rows.append(aggregate(controller, estimator, summaries[k * seeds : (k + 1) * seeds]))
    table = markdown_table(rows)
    errors = [s for s in summaries if s.outcome == "error"]
    folder.mkdir(parents=True, exist_ok=True)
    doc = {
        WRITTEN_BY: "traction compare",
        SCENARIO_HASH: sc.config_hash(),
        **compare_json(sc.name, rows),
    }
    doc["estimator_params"] = list(estimator_items)
    doc["controller_params"] = list(controller_items)
    doc["settings_taken_by"] = {item: list(names) for item, names in settings.takers.items()}
    doc["error_messages"] = [{"label": e.label, "seed": e.seed, "error": e.error} for e in errors]
    _json_dump(folder / "compare.json", doc)
    text = settings.text()
    heading = f"# {sc.name}, {_seeds(seeds)}" + (f"\n\nSettings: {text}." if text else "")
    atomic_write_text(folder / "table.md", f"{heading}\n\n{table}\n")
    plot_compare(rows, folder / "compare.png", f"{sc.name}: {_seeds(seeds)} per configuration")
    if json_path is not None:  # the copy last: the report folder is complete whatever happens
        _json_dump(json_path, doc)
    say(
        f"{sc.name} ({sc.description}), {_seeds(seeds)} per configuration"
        + (f"; settings: {text}" if text else "")
        + "\n"
    )
    say(table)
    warn_overspeed(summaries, _top_speed(sc), sc.rover)
    for e in errors[:5]:
        say(f"error in {e.label} seed {e.seed}: {e.error}")
    say(f"\nwrote {folder}/" + (f" and {json_path}" if json_path else ""))
    if errors:
        raise click.ClickException(
            f"{len(errors)} of {len(summaries)} trials failed (see the errors above and "
            f"{folder}/compare.json)"
        )


#: Most values one sweep takes (each runs every configuration of the grid, seeds times).
MAX_SWEEP_VALUES = 1000


def _parse_range(text: str) -> tuple[str, list[float]]:
    name, sep, spec = text.partition("=")
    if not sep or not name:
        raise ConfigError(f"--param must look like field=start:stop:step, got {text!r}")
    parts = spec.split(":")

    def number(token: str) -> int | float:
        # Whole numbers stay integers, so that integer fields (seeds, counts) can be swept.
        try:
            return int(token)
        except ValueError:
            return float(token)

    try:
        if len(parts) == 3:
            start, stop, step = (number(p) for p in parts)
            finite = all(math.isfinite(v) for v in (start, stop, step))
            if not finite or step <= 0 or stop < start:
                raise ValueError
            count = math.floor((stop - start) / step + 1e-9) + 1
            if count > MAX_SWEEP_VALUES:
                raise ConfigError(
                    f"--param {text!r} gives {count} values; at most {MAX_SWEEP_VALUES} (each "
                    "runs every configuration): take a larger step"
                )
            if all(isinstance(v, int) for v in (start, stop, step)):
                return name, [start + i * step for i in range(count)]
            return name, [round(start + i * step, 10) for i in range(count)]
        values = [number(v) for v in spec.split(",")]
        if len(values) > MAX_SWEEP_VALUES:
            raise ConfigError(
                f"--param {text!r} gives {len(values)} values; at most {MAX_SWEEP_VALUES}"
            )
        if not all(math.isfinite(v) for v in values):
            raise ValueError
        return name, values
    except ConfigError:
        raise
    except ValueError:
        raise ConfigError(
            f"--param {text!r}: give finite start:stop:step with step > 0 and stop >= start, "
            "or a comma-separated list of finite values"
        ) from None


@click.command()
@click.argument("scenario")
@click.option(
    "--param",
    "-p",
    "params",
    required=True,
    multiple=True,
    help="Swept field and values, e.g. terrain.angle=10:34:2 or goal.distance=1,2 (one field).",
)
@count_option("--seeds", "-n", default=3, help="Trials per value and config.")
@click.option(
    "--output",
    "-o",
    type=click.Path(file_okay=False, path_type=Path),
    help="Report folder [default: runs/sweep-<scenario>-<field>, with the suffixes compare "
    "adds for -c, -e, -E and -C]. A folder holding files of the report's names that no "
    "earlier sweep wrote is refused.",
)
@click.option(
    "--level",
    type=click.FloatRange(0.0, 1.0, min_open=True),
    default=0.5,
    show_default=True,
    help="Success rate that counts as 'climbable', a fraction in (0, 1].",
)
@click.option(
    "--estimators",
    "-e",
    default=",".join(COMPARE_ESTIMATORS),
    show_default=True,
    help="Rover estimators to run each controller with, comma-separated.",
)
@click.option(
    "--controllers",
    "-c",
    default="traction-qp",
    show_default=True,
    help="Controllers to run with each estimator, comma-separated; the wheel-pi baseline "
    "always runs.",
)
@_param_options
@_backend_options
def sweep(
    scenario: str,
    params: tuple[str, ...],
    seeds: int,
    output: Path | None,
    level: float,
    estimators: str,
    controllers: str,
    estimator_items: tuple[str, ...],
    controller_items: tuple[str, ...],
    workers: int,
    backend: str,
    address: str | None,
    no_cache: bool,
) -> None:
    """Sweep one scenario field for every configuration of the comparison grid (as compare's:
    -e, -c, -E, -C): success rate against the value, with its plot, and the largest value each
    configuration handles.

    SCENARIO is a preset (incline-20, low-friction-patch, rough, step, undulating) or the
    path of a scenario TOML file (see src/traction/trials/presets/ for the format).
    """
    from ..plots import plot_sweep
    from ..trials.report import aggregate, compare_grid, error_note, max_climbable
    from ..trials.scenario import load_scenario

    if len(params) != 1:
        raise click.UsageError(
            f"sweep takes one --param (one field), got {len(params)}: {', '.join(params)}; "
            "run one sweep per field"
        )
    names, ctrls = _names("-e", estimators), _names("-c", controllers)
    grid = compare_grid(names, ctrls)
    settings = _plugin_settings(names, ctrls, estimator_items, controller_items)
    sc = load_scenario(scenario)
    field, values = _parse_range(params[0])
    scenarios = [sc.with_params({field: v}) for v in values]
    warn_scenarios(*scenarios)
    folder = output or _RUNS / (
        f"sweep-{_report_name(sc)}-{field.replace('.', '_')}{_grid_suffix(names, ctrls)}"
        + _settings_tag(estimator_items, controller_items)
    )
    # Before the trials, not after them.
    check_report_folder(
        "--output",
        folder,
        "sweep",
        _SWEEP_ARTEFACTS,
        "sweep.json",
        ("param", "success_rate"),
        sc.config_hash(),
    )
    specs = [s for variant in scenarios for s in _grid_specs(variant, seeds, grid, settings)]
    _check_plugins(specs)
    summaries = _run(specs, f"sweep {sc.name} {field}", workers, backend, address, no_cache)
    per_value = len(grid) * seeds
    curves: dict[str, list[float]] = {}
    table: dict[str, list[Any]] = {}
    for v_index in range(len(values)):
        block = summaries[v_index * per_value : (v_index + 1) * per_value]
        for k, (controller, estimator) in enumerate(grid):
            row = aggregate(controller, estimator, block[k * seeds : (k + 1) * seeds])
            curves.setdefault(row.label, []).append(row.success_rate)
            table.setdefault(row.label, []).append(row)
    best = {label: max_climbable(values, rates, level) for label, rates in curves.items()}
    folder.mkdir(parents=True, exist_ok=True)
    plot_sweep(
        values,
        curves,
        field,
        folder / "sweep.png",
        f"{sc.name}: success against {field} ({_seeds(seeds)})",
    )
    lines = [f"| {field} | " + " | ".join(curves) + " |", "|---" * (len(curves) + 1) + "|"]
    for i, v in enumerate(values):
        cells = (
            f"{r.success_rate:.0%}{error_note(r.errors)}" for r in (table[c][i] for c in curves)
        )
        lines.append(f"| {v:g} | " + " | ".join(cells) + " |")
    lines.append(
        f"| **max with ≥ {level:.0%} success** | "
        + " | ".join("–" if math.isnan(best[c]) else f"**{best[c]:g}**" for c in curves)
        + " |"
    )
    # Each errored trial with its swept value.
    failed = [(values[i // per_value], s) for i, s in enumerate(summaries) if s.outcome == "error"]
    if failed:
        lines.append(
            f"\n{len(failed)} of {len(summaries)} trials ended in an error (marked above): "
            "they count as failures in the success rates and the max; see sweep.json"
        )
    text = "\n".join(lines)
    chosen = settings.text()
    heading = f"# {sc.name}: sweep of {field}, {_seeds(seeds)}" + (
        f"\n\nSettings: {chosen}." if chosen else ""
    )
    atomic_write_text(folder / "sweep.md", f"{heading}\n\n{text}\n")
    _json_dump(
        folder / "sweep.json",
        {
            WRITTEN_BY: "traction sweep",
            SCENARIO_HASH: sc.config_hash(),
            "scenario": sc.name,
            "param": field,
            "values": values,
            "seeds": seeds,
            "estimator_params": list(estimator_items),
            "controller_params": list(controller_items),
            "settings_taken_by": {item: list(n) for item, n in settings.takers.items()},
            "success_rate": curves,
            "max": best,
            "mean_slip": {c: [r.mean_slip for r in rows] for c, rows in table.items()},
            "errors": {c: [r.errors for r in rows] for c, rows in table.items()},
            "error_messages": [
                {"value": value, "label": e.label, "seed": e.seed, "error": e.error}
                for value, e in failed
            ],
        },
    )
    say(text)
    warn_overspeed(summaries, _top_speed(sc), sc.rover)
    say(f"\nwrote {folder}/")
    for value, e in failed[:5]:
        say(f"error at {field} = {value:g} in {e.label} seed {e.seed}: {e.error}")
    if failed:
        raise click.ClickException(f"{len(failed)} of {len(summaries)} trials failed")
