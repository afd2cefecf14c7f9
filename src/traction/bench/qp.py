"""Benchmark of the traction optimiser in a control loop (``traction bench qp``).

The inputs are what a 50 Hz controller sees while the rover drives over rough ground: both sides
of the rover are placed exactly on their own seeded fractal terrain (:mod:`traction.sim.profiles`)
at every sample, which gives slowly varying poses and contact angles, and the speed loop asks for
a slowly varying net force. Each step solves the left and the right side along every path, in a
fresh random order per call (what ran just before a path changes its time):

(a) the warm-started :class:`~traction.control.traction_qp.TractionOptimizer` (one per side);
    (a′) the same with ``tolerance=1e-4``; (a″) the same through OSQP's public Python API only;
(b) :func:`~traction.control.traction_qp.optimize_traction_qpsolvers` with OSQP, which builds every
    subproblem through :func:`~traction.control.traction_qp.build_traction_problem` and
    :func:`qpsolvers.solve_problem`, as a control loop without a workspace would;
(c) OSQP's own ``info.run_time`` summed over the solves of each call of (a): the floor that any
    Python wrapper around this OSQP problem can approach;

and, for the attribution of (a)'s time, the force model alone
(:func:`~traction.control.statics.equilibrium`) and the geometry inside it
(:meth:`~traction.rover.RockerBogie.side_geometry`).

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
from ..control.traction_qp import (
    TractionOptimizer,
    TractionSolution,
    optimize_traction_qpsolvers,
)
from ..errors import ConfigError
from ..rover import SIDE_NAMES, RockerBogie, SidePose
from ..sim.planar import PlanarPair
from ..sim.profiles import FractalProfile, Profile
from . import markdown_header

__all__ = [
    "ControlStep",
    "PathTimes",
    "QPBench",
    "SidePlacement",
    "Timing",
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
        ratio_gap: Largest |ratio − ratio of path (a)| over calls where both found the optimum.
    """

    name: str
    us: tuple[float, ...]
    osqp_us: tuple[float, ...] = ()
    lps: tuple[int, ...] = ()
    found: int = 0
    ratio_gap: float = 0.0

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
class Timing:
    """The figures of every path under one way of scheduling them.

    Attributes:
        schedule: ``"interleaved"`` (every path at every call, in a fresh random order) or
            ``"blocked"`` (each path over the whole drive, one after the other).
        paths: (a), (a′), (a″) and (b), in that order.
        force_model: :func:`~traction.control.statics.equilibrium` alone, the force model every
            path starts with.
        geometry: :meth:`~traction.rover.RockerBogie.side_geometry` alone, inside the force
            model.
        statuses: Count of the status prefixes of (a).
    """

    schedule: str
    paths: tuple[PathTimes, ...]
    force_model: PathTimes
    geometry: PathTimes
    statuses: dict[str, int]


@dataclass(frozen=True)
class QPBench:
    """All figures of one run.

    Attributes:
        rover: Preset name.
        steps: Control steps (each solves two sides).
        rate: Control rate in [Hz].
        duration: In [s].
        timings: The interleaved and the blocked schedules.
    """

    rover: str
    steps: int
    rate: float
    duration: float
    timings: tuple[Timing, ...]


#: The optimiser paths: label and :class:`TractionOptimizer` options.
_VARIANTS: tuple[tuple[str, tuple[tuple[str, Any], ...]], ...] = (
    ("(a) TractionOptimizer.solve, warm-started OSQP workspace", ()),
    ("(a′) same, tolerance=1e-4", (("tolerance", 1e-4),)),
    ("(a″) same, OSQP's public Python API only", (("osqp_interface", "public"),)),
)
_QPSOLVERS = "(b) qpsolvers.solve_problem with OSQP, LPs built every call"


def _time_paths(
    rover: RockerBogie,
    steps: list[ControlStep],
    schedule: str,
    rng: np.random.Generator,
    tick: Callable[[], None],
) -> Timing:
    n = len(_VARIANTS)  # path n is (b), n + 1 the force model alone, n + 2 the geometry alone
    workspaces = [[TractionOptimizer(rover, **dict(kw)) for _ in SIDE_NAMES] for _, kw in _VARIANTS]
    calls = [
        (step.poses[side], step.contact_angles[side], float(step.net_force), side)
        for step in steps
        for side in range(len(SIDE_NAMES))
    ]
    us: list[list[float]] = [[] for _ in range(n + 3)]
    sols: list[list[TractionSolution]] = [[] for _ in range(n + 1)]
    clock = time.perf_counter

    def run(v: int, pose: SidePose, gamma: FloatArray, force: float, side: int) -> None:
        sol: TractionSolution | None = None
        start = clock()
        if v < n:
            sol = workspaces[v][side].solve(pose, gamma, force)
        elif v == n:
            sol = optimize_traction_qpsolvers(rover, pose, gamma, force)
        elif v == n + 1:
            equilibrium(rover, pose, gamma, force)
        else:
            rover.side_geometry(pose)
        us[v].append((clock() - start) * 1e6)
        if sol is not None:
            sols[v].append(sol)

    if schedule == "interleaved":
        for k, call in enumerate(calls):
            # A fresh order every call: a path's time depends on what ran just before it
            # (caches, branch predictors), so no path may always follow the same one.
            for v in rng.permutation(n + 3).tolist():
                run(v, *call)
            if k % len(SIDE_NAMES):
                tick()
    else:
        for v in range(n + 3):
            for k, call in enumerate(calls):
                run(v, *call)
                if v == n and k % len(SIDE_NAMES):
                    tick()
    reference = sols[0]
    paths = []
    for v in range(n + 1):
        gap = max(
            (
                abs(s.max_ratio - r.max_ratio)
                for s, r in zip(sols[v], reference, strict=True)
                if s.found and r.found
            ),
            default=0.0,
        )
        name = _VARIANTS[v][0] if v < n else _QPSOLVERS
        osqp_us = tuple(s.osqp_run_time * 1e6 for s in sols[v]) if v < n else ()
        lps = tuple(s.iterations for s in sols[v]) if v < n else ()
        found = sum(s.found for s in sols[v])
        paths.append(PathTimes(name, tuple(us[v]), osqp_us, lps, found, gap))
    statuses: dict[str, int] = {}
    for s in reference:
        statuses[s.reason] = statuses.get(s.reason, 0) + 1
    return Timing(
        schedule,
        tuple(paths),
        PathTimes("force model alone", tuple(us[n + 1])),
        PathTimes("geometry alone", tuple(us[n + 2])),
        statuses,
    )


def run_qp_bench(
    rover: RockerBogie,
    duration: float = 20.0,
    rate: float = 50.0,
    seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> QPBench:
    """Time every path over :func:`drive_sequence`, interleaved call by call, then blocked.

    Paths: (a) the default :class:`TractionOptimizer`; (a′) the same with ``tolerance=1e-4``
    (the accuracy the controller needs: one LP per call); (a″) the default through OSQP's
    public Python API only; (b) :func:`optimize_traction_qpsolvers` with OSQP. Each optimiser
    path holds one fresh workspace per side and schedule.
    """
    steps = drive_sequence(rover, duration, rate, seed)
    rng = np.random.default_rng(seed)
    done = [0]
    total = 2 * len(steps)

    def tick() -> None:
        done[0] += 1
        if progress is not None:
            progress(done[0], total)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # qpsolvers warns on each OSQP stall of path (b)
        timings = tuple(
            _time_paths(rover, steps, schedule, rng, tick)
            for schedule in ("interleaved", "blocked")
        )
    return QPBench(rover.name, len(steps), rate, duration, timings)


def _table(timing: Timing, calls: int) -> list[str]:
    a = timing.paths[0]
    lines = [
        "| path | median [µs] | p99 [µs] | OSQP run time (c), median [µs] | wall / (c), "
        "median per call | LPs per call, mean | optimal calls | max \\|ρ − ρ(a)\\| |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for p in timing.paths:
        if p.osqp_us:
            extra = f"{p.osqp_median:.0f} | {p.per_call_ratio:.2f} | {np.mean(p.lps):.2f}"
        else:
            extra = "– | – | –"
        gap = f"{p.ratio_gap:.1e}" if p is not a else "–"
        lines.append(
            f"| {p.name} | {p.median:.0f} | {p.p99:.0f} | {extra} | {p.found}/{calls} | {gap} |"
        )
    model, geometry = timing.force_model, timing.geometry
    lines += [
        f"| force model alone: `statics.equilibrium` (in every path) | {model.median:.0f} | "
        f"{model.p99:.0f} | – | – | – | – | – |",
        f"| of which `RockerBogie.side_geometry` | {geometry.median:.0f} | {geometry.p99:.0f} | "
        "– | – | – | – | – |",
        "",
        "Targets (not asserted in tests): median of (a) ≤ 100 µs: "
        f"**{'met' if a.median <= 100 else 'missed'}** ({a.median:.0f} µs); (a) ≤ 2 × (c): "
        f"**{'met' if a.per_call_ratio <= 2 else 'missed'}** ({a.per_call_ratio:.2f}).",
        "",
        f"* (b) / (a), ratio of medians: {timing.paths[-1].median / a.median:.0f}.",
        f"* The force model alone takes {model.median / a.median:.0%} of (a)'s median, "
        f"`RockerBogie.side_geometry` {geometry.median / a.median:.0%}. Without the force model, "
        f"(a) would take {a.median - model.median:.0f} µs, "
        f"{(a.median - model.median) / a.osqp_median:.2f} × (c) (ratio of medians).",
        f"* Statuses of (a): {', '.join(f'{k} {v}' for k, v in sorted(timing.statuses.items()))}.",
        "",
    ]
    return lines


def render_markdown(bench: QPBench, command: str) -> str:
    """The results as a markdown document."""
    calls = 2 * bench.steps
    lines = [
        *markdown_header("Traction optimiser benchmark", command),
        f"Rover `{bench.rover}`, {bench.steps} control steps at {bench.rate:g} Hz "
        f"({bench.duration:g} s at top speed over two seeded fractal terrains), each solving the "
        f"left and the right side: {calls} calls per path. Both tables come from this one run; "
        "the machine is shared, so compare figures within a table rather than across runs.",
        "",
        "(c) is OSQP's own `info.run_time` (matrix update and refactorisation, ADMM iterations, "
        "polishing; no setup) summed over the LPs of one call. (a′) stops at tolerance 1e-4, "
        "the accuracy the controller needs; (a″) calls OSQP through its public Python API only.",
        "",
    ]
    titles = {
        "interleaved": "Interleaved: every path at every call, in a fresh random order (the "
        "heavy path (b) runs between the others and leaves their caches cold)",
        "blocked": "Blocked: each path over the whole drive, one after the other (warm caches, "
        "as in a loop that does little else)",
    }
    for timing in bench.timings:
        lines += [f"## {titles[timing.schedule]}", "", *_table(timing, calls)]
    return "\n".join(lines)
