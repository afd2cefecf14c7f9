"""Benchmark of the traction optimiser in a control loop (``traction bench qp``).

The inputs are what a 50 Hz controller sees while the rover drives over rough ground: both sides
of the rover are placed exactly on their own seeded fractal terrain (:mod:`traction.sim.profiles`)
at every sample, which gives slowly varying poses and contact angles, and the speed loop asks for
a slowly varying net force. Each step solves the left and the right side, three ways side by side:

(a) the warm-started :class:`~traction.control.traction_qp.TractionOptimizer` (one per side);
(b) :func:`~traction.control.traction_qp.optimize_traction_qpsolvers` with OSQP, which builds every
    subproblem through :func:`~traction.control.traction_qp.build_traction_problem` and
    :func:`qpsolvers.solve_problem`, as a control loop without a workspace would;
(c) OSQP's own ``info.run_time`` summed over the solves of each call of (a): the floor that any
    Python wrapper around this OSQP problem can approach.

Placement. For a middle-wheel contact coordinate ``u`` the front contact lies one bogie wheelbase
ahead on the terrain's wheel-centre curve (:meth:`~traction.sim.planar.PlanarPair.front_contact`),
which fixes the bogie pitch and pivot; the rear axle is the point of the centre curve one rear-link
length behind the bogie pivot, which fixes the rocker pitch and pivot. Both sides use the same
``u``; the body pitch is the mean of the two rocker pitches (the differential). Every length comes
from the :class:`~traction.rover.RockerBogie`.
"""

from __future__ import annotations

import math
import statistics
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from ..control.statics import equilibrium
from ..control.traction_qp import TractionOptimizer, optimize_traction_qpsolvers
from ..errors import ConfigError
from ..rover import SIDE_NAMES, RockerBogie, SidePose
from ..sim.planar import PlanarPair
from ..sim.profiles import FractalProfile, Profile

__all__ = [
    "ControlStep",
    "PathTimes",
    "QPBench",
    "SidePlacement",
    "drive_sequence",
    "place_side",
    "render_markdown",
    "run_qp_bench",
    "terrain_pair",
]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class SidePlacement:
    """One side resting on its terrain.

    Attributes:
        rocker_pivot: Rocker pivot position (x, z) in [m].
        rocker_pitch: In [rad].
        bogie_pitch: In [rad].
        contacts: Terrain coordinates of the rear, middle and front contacts in [m].
        contact_angles: Rear, middle and front contact angles in [rad].
    """

    rocker_pivot: FloatArray
    rocker_pitch: float
    bogie_pitch: float
    contacts: FloatArray
    contact_angles: FloatArray


def place_side(rover: RockerBogie, profile: Profile, u_middle: float) -> SidePlacement:
    """Put one side on ``profile`` with its middle wheel touching at ``u_middle`` [m].

    Raises:
        ConfigError: if the terrain is too sharply curved for the wheels.
    """
    r = rover.wheel_radius
    pair = PlanarPair(profile, rover.bogie_wheelbase, r)
    u_front = pair.front_contact(u_middle)
    c_mid, c_front = pair.centre(u_middle)[0], pair.centre(u_front)[0]
    d = c_front - c_mid
    bogie_pitch = math.atan2(d[1], d[0]) - rover.bogie_pair_offset
    cb, sb = math.cos(bogie_pitch), math.sin(bogie_pitch)
    mx, mz = rover.middle_axle
    pivot = c_mid - np.array([cb * mx - sb * mz, sb * mx + cb * mz])
    length = rover.rear_link_length

    def gap(u: float) -> float:
        c = pair.centre(u)[0]
        return float(math.hypot(c[0] - pivot[0], c[1] - pivot[1]) - length)

    # The rear centre's x is within r of its contact coordinate: the root lies in this bracket.
    lo = float(pivot[0]) - length - 2.0 * r
    u_rear = float(brentq(gap, lo, float(pivot[0]), xtol=1e-13))
    c_rear = pair.centre(u_rear)[0]
    e = pivot - c_rear
    rocker_pitch = math.atan2(e[1], e[0]) - rover.rear_link_offset
    cr, sr = math.cos(rocker_pitch), math.sin(rocker_pitch)
    rx, rz = rover.rear_axle
    contacts = np.array([u_rear, u_middle, u_front])
    return SidePlacement(
        rocker_pivot=c_rear - np.array([cr * rx - sr * rz, sr * rx + cr * rz]),
        rocker_pitch=rocker_pitch,
        bogie_pitch=bogie_pitch,
        contacts=contacts,
        contact_angles=np.asarray(profile.angle(contacts), dtype=float),
    )


@dataclass(frozen=True)
class ControlStep:
    """What the controller sees at one sample, for both sides.

    Attributes:
        t: Time in [s].
        poses: Left and right side poses.
        contact_angles: Left and right contact angles, shape (2, 3), in [rad].
        net_force: Net force demand per side in [N].
    """

    t: float
    poses: tuple[SidePose, SidePose]
    contact_angles: FloatArray
    net_force: float


def terrain_pair(rover: RockerBogie, seed: int, slope_rms: float) -> tuple[Profile, Profile]:
    """The left and right fractal terrains of the benchmark, scaled to the rover's wheelbase."""
    span = rover.bogie_wheelbase + rover.rear_link_length
    rng = np.random.default_rng(seed)
    return tuple(  # type: ignore[return-value]
        FractalProfile.generate(
            rng,
            slope_rms=slope_rms,
            longest=8.0 * span,
            shortest=1.5 * span,
            components=12,
            start=0.0,
            fade=span,
            seed=seed,
        )
        for _ in SIDE_NAMES
    )


def drive_sequence(
    rover: RockerBogie,
    duration: float = 20.0,
    rate: float = 50.0,
    seed: int = 0,
    slope_rms: float = 0.25,
    demand: float = 0.05,
) -> list[ControlStep]:
    """A deterministic drive at the rover's top speed over two seeded fractal terrains.

    Args:
        rover: The rover.
        duration: In [s].
        rate: Control rate in [Hz].
        seed: Terrain seed.
        slope_rms: RMS terrain slope (tan of an angle).
        demand: Amplitude of the net force demand as a fraction of the side's weight; it varies
            as a 5 s sine, as a speed loop's correction would.
    """
    if not (duration > 0 and rate > 0 and slope_rms >= 0):
        raise ConfigError("need duration > 0 s, rate > 0 Hz and slope_rms >= 0")
    profiles = terrain_pair(rover, seed, slope_rms)
    span = rover.bogie_wheelbase + rover.rear_link_length
    n = round(duration * rate)
    steps = []
    for k in range(n):
        t = k / rate
        u = 2.0 * span + rover.top_speed * t
        left, right = (place_side(rover, p, u) for p in profiles)
        body = 0.5 * (left.rocker_pitch + right.rocker_pitch)
        poses = tuple(
            SidePose(body, s.rocker_pitch - body, s.bogie_pitch - s.rocker_pitch)
            for s in (left, right)
        )
        force = demand * rover.side_weight * math.sin(2.0 * math.pi * t / 5.0)
        steps.append(
            ControlStep(
                t,
                poses,  # type: ignore[arg-type]
                np.stack([left.contact_angles, right.contact_angles]),
                force,
            )
        )
    return steps


@dataclass(frozen=True)
class PathTimes:
    """Per-call figures of one path.

    Attributes:
        name: Label.
        us: Wall time per call in [µs].
        osqp_us: OSQP's own run time per call in [µs] (empty when not available).
        lps: Subproblems per call (empty when not available).
        found: Calls that found the optimum within every limit.
    """

    name: str
    us: tuple[float, ...]
    osqp_us: tuple[float, ...] = ()
    lps: tuple[int, ...] = ()
    found: int = 0

    @property
    def median(self) -> float:
        """In [µs]."""
        return statistics.median(self.us)

    @property
    def p99(self) -> float:
        """99th percentile in [µs]."""
        return float(np.percentile(self.us, 99))

    @property
    def osqp_median(self) -> float:
        """Median OSQP run time per call in [µs] (NaN when not available)."""
        return statistics.median(self.osqp_us) if self.osqp_us else math.nan

    @property
    def per_call_ratio(self) -> float:
        """Median over calls of wall time / OSQP run time (NaN when not available)."""
        if not self.osqp_us:
            return math.nan
        return statistics.median(w / o for w, o in zip(self.us, self.osqp_us, strict=True) if o)


@dataclass(frozen=True)
class QPBench:
    """All figures of one run.

    Attributes:
        rover: Preset name.
        steps: Control steps (each solves two sides).
        rate: Control rate in [Hz].
        duration: In [s].
        paths: The timed paths, in the order of :func:`run_qp_bench`.
        force_model: Wall time per call of :func:`~traction.control.statics.equilibrium` alone
            (the force model every path starts with) in [µs].
        statuses: Count of status prefixes of the default path.
        max_ratio_gap: Largest |ratio − ratio of the default path| over calls where both found
            the optimum, over the other paths.
    """

    rover: str
    steps: int
    rate: float
    duration: float
    paths: tuple[PathTimes, ...]
    force_model: PathTimes
    statuses: dict[str, int]
    max_ratio_gap: float


def run_qp_bench(
    rover: RockerBogie,
    duration: float = 20.0,
    rate: float = 50.0,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> QPBench:
    """Time every path side by side (interleaved call by call) over :func:`drive_sequence`.

    Paths: (a) the default :class:`TractionOptimizer`; (a′) the same with ``tolerance=1e-4``
    (the accuracy the controller needs: one LP per call); (a″) the default through OSQP's
    public Python API only; (b) :func:`optimize_traction_qpsolvers` with OSQP. Each optimiser
    path holds one workspace per side.
    """
    steps = drive_sequence(rover, duration, rate, seed)
    variants: list[tuple[str, dict[str, Any]]] = [
        ("(a) TractionOptimizer.solve, warm-started OSQP workspace", {}),
        ("(a′) same, tolerance=1e-4", {"tolerance": 1e-4}),
        ("(a″) same, OSQP's public Python API only", {"osqp_interface": "public"}),
    ]
    workspaces = [[TractionOptimizer(rover, **kw) for _ in SIDE_NAMES] for _, kw in variants]
    n = len(variants)
    us: list[list[float]] = [[] for _ in range(n + 1)]
    osqp_us: list[list[float]] = [[] for _ in range(n)]
    lps: list[list[int]] = [[] for _ in range(n)]
    found = [0] * (n + 1)
    model_us: list[float] = []
    statuses: dict[str, int] = {}
    gap = 0.0
    clock = time.perf_counter
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # qpsolvers warns on each OSQP stall of path (b)
        for k, step in enumerate(steps):
            for side in range(len(SIDE_NAMES)):
                args = (step.poses[side], step.contact_angles[side], step.net_force)
                start = clock()
                equilibrium(rover, *args)
                model_us.append((clock() - start) * 1e6)
                sols = []
                for v in range(n):
                    start = clock()
                    sol = workspaces[v][side].solve(*args)
                    us[v].append((clock() - start) * 1e6)
                    osqp_us[v].append(sol.osqp_run_time * 1e6)
                    lps[v].append(sol.iterations)
                    sols.append(sol)
                start = clock()
                sols.append(optimize_traction_qpsolvers(rover, *args))
                us[n].append((clock() - start) * 1e6)
                for v, sol in enumerate(sols):
                    found[v] += bool(sol.found)
                    if v and sol.found and sols[0].found:
                        gap = max(gap, abs(sol.max_ratio - sols[0].max_ratio))
                key = sols[0].reason
                statuses[key] = statuses.get(key, 0) + 1
            if progress is not None:
                progress(k + 1, len(steps))
    paths = [
        PathTimes(name, tuple(us[v]), tuple(osqp_us[v]), tuple(lps[v]), found[v])
        for v, (name, _) in enumerate(variants)
    ]
    paths.append(
        PathTimes(
            "(b) qpsolvers.solve_problem with OSQP, LPs built every call",
            tuple(us[n]),
            found=found[n],
        )
    )
    return QPBench(
        rover=rover.name,
        steps=len(steps),
        rate=rate,
        duration=duration,
        paths=tuple(paths),
        force_model=PathTimes("force model alone", tuple(model_us)),
        statuses=statuses,
        max_ratio_gap=gap,
    )


def render_markdown(bench: QPBench, command: str) -> str:
    """The results as a markdown document."""
    a = bench.paths[0]
    b = bench.paths[-1]
    calls = len(a.us)
    lines = [
        "# Traction optimiser benchmark",
        "",
        "Produced by:",
        "",
        "```",
        command,
        "```",
        "",
        f"Rover `{bench.rover}`, {bench.steps} control steps at {bench.rate:g} Hz "
        f"({bench.duration:g} s at top speed over two seeded fractal terrains), each solving the "
        f"left and the right side: {calls} calls per path, interleaved call by call in one run "
        "(the machine is shared: compare figures within this table, not across runs).",
        "",
        "| path | median [µs] | p99 [µs] | OSQP run time (c), median [µs] | wall / (c), "
        "median per call | LPs per call, mean | optimal calls |",
        "|---|---|---|---|---|---|---|",
    ]
    for p in bench.paths:
        if p.osqp_us:
            extra = (
                f"{p.osqp_median:.0f} | {p.per_call_ratio:.2f} | {np.mean(p.lps):.2f} | "
                f"{p.found}/{calls}"
            )
        else:
            extra = f"– | – | – | {p.found}/{calls}"
        lines.append(f"| {p.name} | {p.median:.0f} | {p.p99:.0f} | {extra} |")
    model = bench.force_model
    lines += [
        f"| force model alone: `statics.equilibrium` (in every path) | {model.median:.0f} | "
        f"{model.p99:.0f} | – | – | – | – |",
        "",
        "(c) is OSQP's own `info.run_time` (setup-free: matrix update and refactorisation, ADMM "
        "iterations, polishing) summed over the LPs of one call.",
        "",
        "Targets (not asserted in tests): median of (a) ≤ 100 µs: "
        f"**{'met' if a.median <= 100 else 'missed'}** ({a.median:.0f} µs); (a) ≤ 2 × (c): "
        f"**{'met' if a.per_call_ratio <= 2 else 'missed'}** ({a.per_call_ratio:.2f}).",
        "",
        f"* (b) / (a), ratio of medians: {b.median / a.median:.0f}.",
        f"* The force model alone takes {model.median / a.median:.0%} of (a)'s median.",
        f"* Largest |ratio − ratio of (a)| where both found the optimum: "
        f"{bench.max_ratio_gap:.1e}.",
        f"* Statuses of (a): {', '.join(f'{k} {v}' for k, v in sorted(bench.statuses.items()))}.",
        "",
    ]
    return "\n".join(lines)
