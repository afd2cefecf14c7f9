"""``traction bench …``: benchmarks that measure and print figures."""

from __future__ import annotations

import math
import shlex
import sys
from pathlib import Path

import click

from ..io import atomic_write_text
from .common import (
    check_output_file,
    count_option,
    positive_option,
    progress_bar,
    say,
    seed_option,
    warn_scenarios,
)

__all__ = ["bench"]


def _command_line() -> str:
    return "traction " + " ".join(shlex.quote(a) for a in sys.argv[1:])


@click.group()
def bench() -> None:
    """Benchmarks: figures measured on this machine, written to docs/results/."""


@bench.command("estimation")
@count_option("--seeds", default=20, help="Noise seeds per variant.")
@click.option(
    "--scenario",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Scenario TOML [default: the shipped paper-planar scenario].",
)
@click.option(
    "--output",
    "-o",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("docs/results/estimation.md"),
    show_default=True,
    help="Markdown results file; the Fig. 5 plot is written beside it.",
)
def estimation(seeds: int, scenario: Path | None, output: Path) -> None:
    """Paper §4 benchmark: RMS contact-angle error of every estimator over many seeds."""
    check_output_file("--output", output)  # before the run, not after it
    from ..bench.estimation import load_planar_scenario, render_markdown, run_estimation_bench
    from ..plots import plot_pair_estimates

    sc = load_planar_scenario(scenario)
    with progress_bar("estimation benchmark", 1) as update:
        result = run_estimation_bench(sc, seeds=seeds, progress=update)
    figure = output.with_name(output.stem + "-fig5.png")
    variant = "paper"
    plot_pair_estimates(
        result.example_log[variant],
        {name: result.example[(variant, name)] for name in ("ekf", "ekf-map", "ekf-paper")},
        figure,
        title=f"{sc.name}, seed 0, paper noise: actual (black) and estimated",
        bands=True,
    )
    text = render_markdown(result, _command_line(), figure.name)
    atomic_write_text(output, text + "\n")
    say(text)
    say(f"\nwrote {output} and {figure}")


@bench.command("sim")
@click.option(
    "--rates",
    default="200,100",
    show_default=True,
    help="Physics rates to measure [Hz], comma-separated.",
)
@click.option(
    "--seconds",
    type=click.FloatRange(min=0, min_open=True, max=3600),
    default=12.0,
    show_default=True,
    help="Simulated seconds per run.",
)
@click.option(
    "--output",
    "-o",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("docs/results/sim.md"),
    show_default=True,
    help="Markdown results file (relative to where you run it).",
)
def sim(rates: str, seconds: float, output: Path) -> None:
    """Physics-only real-time factor per terrain (and the slip floor per physics rate)."""
    check_output_file("--output", output)  # before the run, not after it
    from ..bench.sim import render_markdown, run_sim_bench
    from ..errors import ConfigError

    try:
        values = [float(v) for v in rates.split(",")]
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise ValueError
    except ValueError:
        raise ConfigError(
            f"--rates must be comma-separated physics rates > 0 Hz, got {rates!r}"
        ) from None
    with progress_bar("sim benchmark", 1) as update:
        rows = run_sim_bench(values, seconds, progress=update)
    text = render_markdown(rows, _command_line())
    atomic_write_text(output, text + "\n")
    say(text)
    say(f"\nwrote {output}")


@bench.command("qp")
@click.option(
    "--rover", "rover_name", default="fsrl-microrover", show_default=True, help="Rover preset."
)
@positive_option("--duration", default=20.0, help="Drive duration [s].")
@positive_option("--rate", default=50.0, help="Control rate [Hz].")
@seed_option("Terrain seed.")
@click.option(
    "--output",
    "-o",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("docs/results/qp.md"),
    show_default=True,
    help="Markdown results file.",
)
def qp(rover_name: str, duration: float, rate: float, seed: int, output: Path) -> None:
    """Traction optimiser timing in a 50 Hz control loop: warm-started OSQP workspace against
    qpsolvers, and OSQP's own run time."""
    check_output_file("--output", output)  # before the run, not after it
    from ..bench.qp import render_markdown, run_qp_bench
    from ..rover import RockerBogie

    rover = RockerBogie.preset(rover_name)
    steps = max(1, round(duration * rate))
    with progress_bar("traction QP benchmark", steps) as update:
        result = run_qp_bench(rover, duration=duration, rate=rate, seed=seed, progress=update)
    text = render_markdown(result, _command_line())
    atomic_write_text(output, text + "\n")
    say(text)
    say(f"\nwrote {output}")


@bench.command("closed-loop")
@click.option("--scenario", default="incline-20", show_default=True, help="Scenario preset.")
@count_option("--seeds", default=3, help="Trials per configuration.")
@click.option(
    "--output",
    "-o",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("docs/results/closed-loop-timing.md"),
    show_default=True,
    help="Markdown results file (relative to where you run it).",
)
def closed_loop(scenario: str, seeds: int, output: Path) -> None:
    """Closed-loop real-time factor against physics-only, and the per-step time split."""
    check_output_file("--output", output)  # before the run, not after it
    from ..bench.closed_loop import render_markdown, run_closed_loop_bench
    from ..trials.scenario import load_scenario

    warn_scenarios(load_scenario(scenario))  # an unknown name fails here, before any trial
    with progress_bar("closed-loop benchmark", 1) as update:
        rows = run_closed_loop_bench(scenario, seeds=seeds, progress=update)
    text = render_markdown(rows, scenario, _command_line())
    atomic_write_text(output, text + "\n")
    say(text)
    say(f"\nwrote {output}")
