"""Physics-only real-time factor of the PyBullet world, per terrain and physics rate.

The rover (``fsrl-microrover``) drives at 0.05 m/s under a simple wheel-rate PI loop computed
outside the timed region; only :meth:`World.step` (the tangent-plane update and the physics
substeps) is timed. The real-time factor is the control period over the median step time. The
slip floor (mean |slip| while driving on benign ground) shows what a physics rate costs in
fidelity: Bullet's velocity-level friction lets a rolling wheel creep a little every step.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from ..rover import RockerBogie
from ..sim.terrain import Bumps, Flat, Ramp, Rough, Step, Terrain, Undulating
from ..sim.world import World
from . import markdown_header

__all__ = ["SimBenchRow", "bench_terrains", "render_markdown", "run_sim_bench"]


def bench_terrains(rover: RockerBogie) -> dict[str, Terrain]:
    """The terrains benchmarked, at the microrover's scale."""
    return {
        "flat": Flat(),
        "ramp 20°": Ramp(math.radians(20.0), start=0.3, blend=0.06),
        "undulating": Undulating(
            (0.0231, 0.0077, 0.00308), (0.84, 0.406, 0.224), (0.0, 1.0, 2.5), start=0.3, fade=0.2
        ),
        "step 30 mm": Step(0.03, start=0.3),
        "bumps": Bumps((0.5, 0.9), (0.02, 0.015), (0.25, 0.3)),
        "rough (two tracks)": Rough.generate(
            np.random.default_rng(7),
            0.18,
            longest=0.8,
            shortest=0.08,
            start=0.3,
            independent_sides=True,
            track_half_width=0.5 * rover.track_width,
        ),
    }


@dataclass(frozen=True)
class SimBenchRow:
    """One terrain at one physics rate.

    Attributes:
        terrain: Terrain label.
        physics_rate: In [Hz].
        contact: Contact model used.
        median_step_us: Median wall time of one control step (all its physics substeps) [µs].
        p90_step_us: 90th percentile [µs].
        rtf: Real-time factor, control period over the median step time.
        slip_floor: Mean |slip| over the run.
        distance: Distance driven in [m].
    """

    terrain: str
    physics_rate: float
    contact: str
    median_step_us: float
    p90_step_us: float
    rtf: float
    slip_floor: float
    distance: float


def run_sim_bench(
    rates: Sequence[float] = (200.0, 100.0),
    seconds: float = 12.0,
    progress: Callable[[int, int], None] | None = None,
) -> list[SimBenchRow]:
    """Measure every terrain at every physics rate (control at 50 Hz)."""
    rover = RockerBogie.preset("fsrl-microrover")
    terrains = bench_terrains(rover)
    control_dt = 0.02
    kp = 0.25 * rover.spin_inertia / control_dt
    rows: list[SimBenchRow] = []
    total, done = len(rates) * len(terrains), 0
    for rate in rates:
        for label, terrain in terrains.items():
            with World(rover, terrain, physics_dt=1.0 / rate, control_dt=control_dt) as world:
                world.reset(0.0)
                x0 = float(world.truth().body_position[0])
                integral = np.zeros(6)
                times: list[float] = []
                slips: list[float] = []
                for _ in range(round(seconds / control_dt)):
                    truth = world.truth()
                    error = 0.05 / rover.wheel_radius - truth.wheel_rates
                    integral += error * control_dt
                    torques = kp * error + 2.0 * kp * integral
                    start = time.perf_counter()
                    world.step(torques)
                    times.append(time.perf_counter() - start)
                    slip = truth.slip[truth.in_contact & np.isfinite(truth.slip)]
                    if slip.size:
                        slips.append(float(np.mean(np.abs(slip))))
                median = statistics.median(times)
                rows.append(
                    SimBenchRow(
                        terrain=label,
                        physics_rate=rate,
                        contact=world.contact,
                        median_step_us=median * 1e6,
                        p90_step_us=float(np.percentile(times, 90)) * 1e6,
                        rtf=control_dt / median,
                        slip_floor=statistics.fmean(slips[50:]) if len(slips) > 50 else math.nan,
                        distance=float(world.truth().body_position[0]) - x0,
                    )
                )
            done += 1
            if progress is not None:
                progress(done, total)
    return rows


def render_markdown(rows: Sequence[SimBenchRow], command: str) -> str:
    """The results as markdown."""
    lines = [
        *markdown_header("Simulation benchmark: physics-only real-time factor", command),
        "`fsrl-microrover` driving at 0.05 m/s, control at 50 Hz; only `World.step` (tangent-plane",
        "contact update + physics substeps) is timed. RTF = control period / median step time, on",
        "one core of a shared 2-core machine. Slip floor: mean |slip ratio| while driving where",
        "traction is far from the friction limit (Bullet's friction creep).",
        "",
        "| terrain | physics [Hz] | contact | median µs / control step | p90 µs | RTF | "
        "slip floor |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.terrain} | {r.physics_rate:g} | {r.contact} | {r.median_step_us:.0f} | "
            f"{r.p90_step_us:.0f} | {r.rtf:.0f}× | {r.slip_floor:.4f} |"
        )
    return "\n".join(lines)
