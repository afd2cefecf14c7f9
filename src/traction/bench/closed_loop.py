"""Closed-loop real-time factor and the per-step time split (physics, sensors, estimator, QP).

Runs whole trials (the trial runner times each part of its loop) and reports, per
configuration, the real-time factor of the closed loop and of its physics alone, measured in the
same runs, side by side.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass

from ..trials.runner import TrialSpec, run_trial
from ..trials.scenario import load_scenario

__all__ = ["LoopRow", "render_markdown", "run_closed_loop_bench"]


@dataclass(frozen=True)
class LoopRow:
    """Timing of one configuration over its trials (medians over trials).

    Attributes:
        label: ``controller + estimator``.
        trials: Number of trials.
        rtf: Closed-loop real-time factor (simulated / wall time of the whole loop).
        physics_rtf: Simulated time over the time spent in ``World.step`` alone.
        per_step_us: Median µs per control step of each part (physics, sensors, estimator,
            controller, total).
    """

    label: str
    trials: int
    rtf: float
    physics_rtf: float
    per_step_us: dict[str, float]


def run_closed_loop_bench(
    scenario: str = "incline-20",
    configs: Sequence[tuple[str, str]] = (("traction-qp", "ekf"), ("wheel-pi", "flat")),
    seeds: int = 3,
    progress: Callable[[int, int], None] | None = None,
) -> list[LoopRow]:
    """Time ``seeds`` trials of each (controller, estimator) configuration, one at a time."""
    sc = load_scenario(scenario)
    rows = []
    total, done = len(configs) * seeds, 0
    for controller, estimator in configs:
        rtf, physics_rtf = [], []
        parts: dict[str, list[float]] = {}
        for seed in range(seeds):
            start = time.perf_counter()
            result = run_trial(TrialSpec(sc, estimator, controller, seed), record=False)
            wall = time.perf_counter() - start
            s = result.summary
            if s.outcome == "error":
                raise RuntimeError(f"benchmark trial failed: {s.error}")
            rtf.append(s.time / wall)
            physics_rtf.append(s.time / s.timing.physics)
            for key, value in (*asdict(s.timing).items(), ("total", s.timing.total)):
                parts.setdefault(key, []).append(value / s.steps * 1e6)
            done += 1
            if progress is not None:
                progress(done, total)
        rows.append(
            LoopRow(
                label=f"{controller} + {estimator}",
                trials=seeds,
                rtf=statistics.median(rtf),
                physics_rtf=statistics.median(physics_rtf),
                per_step_us={k: statistics.median(v) for k, v in parts.items()},
            )
        )
    return rows


def render_markdown(rows: Sequence[LoopRow], scenario: str, command: str) -> str:
    """The closed-loop timing as a markdown section."""
    lines = [
        "## Closed-loop real-time factor and time split",
        "",
        "```",
        command,
        "```",
        "",
        f"Scenario `{scenario}`; medians over trials, all measured in the same run on one core of "
        "a shared 2-core machine. *Sensors* includes computing the ground truth (contact points, "
        "slip) that the sensor model reads.",
        "",
        "| configuration | trials | closed-loop RTF | physics-only RTF | ratio | physics µs | "
        "sensors+truth µs | estimator µs | controller µs | total µs / step |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        u = r.per_step_us
        lines.append(
            f"| {r.label} | {r.trials} | {r.rtf:.1f}× | {r.physics_rtf:.1f}× | "
            f"{r.rtf / r.physics_rtf:.2f} | {u['physics']:.0f} | {u['sensors']:.0f} | "
            f"{u['estimator']:.0f} | {u['controller']:.0f} | {u['total']:.0f} |"
        )
    return "\n".join(lines)
