"""The bogie pair's terrain memory at rover scale: what does it give, and how does it depend
on the speed?

    python scripts/memory_speed_study.py      # writes docs/results/estimation-memory-speed.md
    python scripts/memory_speed_study.py --seeds 2 -o /tmp/m.md

In closed loop the six-wheel ``ekf`` slips far more on the Sojourner with its bogie filter's
terrain memory than without it, and less on the fsrl-microrover (docs/results/
closed-loop-stall.md, "The Sojourner"). This study takes PyBullet, the controller and the
rear wheels out: one bogie pair on the exact planar truth (:mod:`traction.sim.planar`), the
filter as the ``ekf`` chain configures it (:class:`~traction.estimation.chain.EKFChain`'s
pair settings, no learned speed scale), the noise the chain gives its pair from the rover
presets' sensors (pitch 0.5°, joints 0.1°, gyro 0.5°/s, wheel rates 0.02 rad/s; slip 2 % of
the rover's top speed), 50 Hz, R at the true noise.

Vehicles: the two presets' bogies (Sojourner: wheelbase 0.23 m, wheel radius 0.065 m;
fsrl-microrover: 0.14 m, 0.035 m), each at its own top speed and at others. Terrains, 1.3 m
of travel from x = 0: *incline*, flat then 20° from x = 0.35 m (corner blended over 0.08 m,
as in ``sojourner-incline.toml``); *undulating*, sines of 0.03 m and 0.01 m over 1.2 m and
0.5 m wavelengths (as in ``scripts/stop_and_go.py``); *rough*, a fractal profile per seed
(slope RMS 0.15, wavelengths 0.3–2 m, from x = 0.2 m).

Configurations: the memory off; counted per second (``memory_rate`` 50 Hz, the pair
filter's default, and the chain's before session 28); counted per distance,
``memory_length`` 0.004 wheelbases (the weight per wheelbase the per-second count gives on
the 1 m planar benchmark, where the memory's weights were tuned) and 0.0071 (what it gives
the fsrl-microrover's bogie at 0.05 m/s); 0.0071 with a bucket of one wheelbase's
readings (``memory_burst`` 1), the chain's default in session 28; and that, with each
remembered angle taken less the offset learned over a wheelbase of travel
(``memory_offset_length`` 1), the chain's default since session 29. The others leave the
offset out.

RMS error [deg] after the first 5 s, rear (middle wheel) / front, mean ± std over seeds.

A second table runs the pair filter itself (``ekf``, its own defaults, the sign mixture) on
the paper benchmark's vehicle and terrain (:func:`~traction.bench.estimation.load_planar_scenario`:
l = 1 m, paper noise and the gyro variant, R at 150 %) at the benchmark's 0.2 m/s and at a
quarter and a tenth of it, over the same 60 s worth of ground (the transient scaled alike):
the memory off, counted per second (``memory_length`` and ``memory_burst`` None), and the
default (one reading per 0.004 wheelbases, a 1-wheelbase bucket).
"""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp

import numpy as np

from traction.bench import command_line, markdown_header, mean_std, publish, study_arguments
from traction.bench.estimation import load_planar_scenario
from traction.estimation import SensorNoise
from traction.estimation.chain import EKFChain
from traction.estimation.ekf import ContactEKF
from traction.rover import RockerBogie
from traction.sim.planar import PlanarPair, measure
from traction.sim.profiles import FractalProfile, Profile, RampProfile, Sines

#: (label, rover preset, speed [m/s])
VEHICLES: tuple[tuple[str, str, float], ...] = (
    ("Sojourner, 0.01 m/s (its top speed)", "sojourner", 0.01),
    ("Sojourner, 0.03 m/s", "sojourner", 0.03),
    ("Sojourner, 0.08 m/s", "sojourner", 0.08),
    ("fsrl-microrover, 0.01 m/s", "fsrl-microrover", 0.01),
    ("fsrl-microrover, 0.05 m/s", "fsrl-microrover", 0.05),
)
TERRAINS = ("incline", "undulating", "rough")
#: (label, ContactEKF settings on top of the chain's)
_NO_OFFSET = {"memory_offset_length": None}
CONFIGS: tuple[tuple[str, dict[str, object]], ...] = (
    ("memory off", {"memory": False}),
    ("per second", {"memory_length": None, "memory_burst": None, **_NO_OFFSET}),
    ("per distance 0.004", {"memory_length": 0.004, "memory_burst": None, **_NO_OFFSET}),
    ("per distance 0.0071", {"memory_length": 0.0071, "memory_burst": None, **_NO_OFFSET}),
    ("0.0071 with a 1-wheelbase bucket (the chain's in session 28)", _NO_OFFSET),
    ("the same, less a 1-wheelbase offset (the chain's)", {}),
)
DISTANCE = 1.3  # [m]
DT = 0.02  # [s]
TRANSIENT = 5.0  # [s]

Job = tuple[int, str, int, int]

#: The paper benchmark's rear speeds [m/s] for the second table, and its configurations.
BENCH_SPEEDS = (0.2, 0.05, 0.02)
BENCH_VARIANTS = ("paper", "gyro")
BENCH_CONFIGS: tuple[tuple[str, dict[str, object]], ...] = (
    ("memory off", {"memory": False}),
    ("per second", {"memory_length": None, "memory_burst": None}),
    ("default (0.004, 1-wheelbase bucket)", {}),
)


def _profile(terrain: str, seed: int) -> Profile:
    if terrain == "incline":
        return RampProfile(incline=math.radians(20.0), start=0.35, blend=0.08)
    if terrain == "rough":
        return FractalProfile.generate(
            np.random.default_rng(1000 + seed),
            slope_rms=0.15,
            longest=2.0,
            shortest=0.3,
            start=0.2,
            seed=1000 + seed,
        )
    return Sines.of([0.03, 0.01], [1.2, 0.5])


def pair_noise(rover: RockerBogie) -> SensorNoise:
    """What :class:`~traction.estimation.chain.SideChain` gives its pair filter for the
    presets' sensor noise (pitch 0.5°, joints 0.1°, gyro 0.5°/s, wheel rates 0.02 rad/s; the
    joint rates fitted over 0.2 s), with slip at 2 % of the rover's top speed."""
    deg = math.pi / 180.0
    joint = 0.1 * deg
    return SensorNoise(
        pitch_std=math.sqrt((0.5 * deg) ** 2 + 2.0 * joint**2),
        speed_std=math.hypot(rover.wheel_radius * 0.02, 0.02 * rover.top_speed),
        pitch_rate_std=math.hypot(0.5 * deg, 2.0 * joint / 0.2),
    )


def run_one(job: Job) -> tuple[int, str, int, float, float]:
    """(vehicle, terrain, config, rear RMS [deg], front RMS [deg])."""
    vehicle, terrain, config, seed = job
    _, preset, speed = VEHICLES[vehicle]
    rover = RockerBogie.preset(preset)
    pair = PlanarPair(_profile(terrain, seed), rover.bogie_wheelbase, rover.wheel_radius)
    t = np.arange(0.0, DISTANCE / speed, DT)
    truth = pair.trajectory(t, speed, u0=0.0)
    noise = pair_noise(rover)
    log = measure(truth, noise, np.random.default_rng(seed))
    settings: dict[str, object] = {
        **EKFChain.default_pair_params,
        "initial_angle_std": EKFChain.default_initial_angle_std,
        "speed_scale_std": None,
        **CONFIGS[config][1],
    }
    est = ContactEKF(rover.bogie_wheelbase, noise, **settings)  # type: ignore[arg-type]
    rear, front = est.run(log).rms_error(log, TRANSIENT)
    return vehicle, terrain, config, math.degrees(rear), math.degrees(front)


def run_bench(job: Job) -> tuple[int, str, int, float, float]:
    """(speed, noise variant, config, rear RMS [deg], front RMS [deg]) on the benchmark."""
    speed_index, variant, config, seed = job
    base = load_planar_scenario()
    slower = base.vehicle.rear_speed / BENCH_SPEEDS[speed_index]
    sc = dataclasses.replace(
        base,
        vehicle=dataclasses.replace(base.vehicle, rear_speed=BENCH_SPEEDS[speed_index]),
        sampling=dataclasses.replace(base.sampling, duration=base.sampling.duration * slower),
    )
    truth = sc.truth()
    noise = sc.true_noise(truth, variant)
    log = measure(truth, noise, np.random.default_rng(seed))
    est = ContactEKF(
        sc.vehicle.wheelbase,
        noise.scaled(sc.noise.r_factor),
        **BENCH_CONFIGS[config][1],  # type: ignore[arg-type]
    )
    rear, front = est.run(log).rms_error(log, sc.sampling.transient * slower)
    return speed_index, variant, config, math.degrees(rear), math.degrees(front)


def _rear_front(seeds: list[tuple[float, float]]) -> str:
    """A table cell: ``rear / front`` [deg], each mean ± std over the seeds' pairs."""
    rear, front = (list(x) for x in zip(*seeds, strict=True))
    return f"{mean_std(rear)} / {mean_std(front)}"


def _grid(rows: int, columns: tuple[str, ...], configs: int, seeds: int) -> list[Job]:
    """Every (row, column, config, seed) job."""
    return [
        (r, column, c, s)
        for r in range(rows)
        for column in columns
        for c in range(configs)
        for s in range(seeds)
    ]


def main() -> None:
    args = study_arguments(__doc__, seeds=6, output="docs/results/estimation-memory-speed.md")
    jobs = _grid(len(VEHICLES), TERRAINS, len(CONFIGS), args.seeds)
    bench_jobs = _grid(len(BENCH_SPEEDS), BENCH_VARIANTS, len(BENCH_CONFIGS), args.seeds)
    with mp.Pool(args.workers) as pool:
        bench = pool.map(run_bench, bench_jobs)
        results = pool.map(run_one, jobs)
    cells: dict[tuple[int, str, int], list[tuple[float, float]]] = {}
    for v, terrain, c, rear, front in results:
        cells.setdefault((v, terrain, c), []).append((rear, front))
    lines = [
        *markdown_header("The bogie pair's terrain memory against speed", command_line()),
        "One bogie pair on the exact planar truth, configured as the `ekf` chain configures "
        "it, with the noise the chain gives it (see the script's docstring); "
        f"{args.seeds} seeds, {DISTANCE} m of travel, 50 Hz. RMS error [deg] after "
        f"{TRANSIENT:g} s, rear / front, mean ± std over seeds. *Wheelbases / s*: how far the "
        "pair goes per second, in its own wheelbases (the default counts the memory per "
        "second, so the slower this is, the more the memory weighs per wheelbase).",
        "",
    ]
    for terrain in TERRAINS:
        lines += [
            f"## {terrain}",
            "",
            "| vehicle | wheelbases / s | " + " | ".join(c for c, _ in CONFIGS) + " |",
            "|---|---|" + "---|" * len(CONFIGS),
        ]
        for v, (label, preset, speed) in enumerate(VEHICLES):
            per_s = speed / RockerBogie.preset(preset).bogie_wheelbase
            row = [label, f"{per_s:.3f}"]
            row += [_rear_front(cells[(v, terrain, c)]) for c in range(len(CONFIGS))]
            lines.append("| " + " | ".join(row) + " |")
        lines.append("")
    on_bench: dict[tuple[int, str, int], list[tuple[float, float]]] = {}
    for v, variant, c, rear, front in bench:
        on_bench.setdefault((v, variant, c), []).append((rear, front))
    lines += [
        "## The pair filter on the paper benchmark's vehicle, slower",
        "",
        "`ekf` with its own defaults on the benchmark's terrain and noise (l = 1 m; see the "
        "script's docstring), the same ground at each speed; rear / front [deg].",
        "",
        "| rear speed [m/s] | noise | " + " | ".join(c for c, _ in BENCH_CONFIGS) + " |",
        "|---|---|" + "---|" * len(BENCH_CONFIGS),
    ]
    for v, speed in enumerate(BENCH_SPEEDS):
        for variant in BENCH_VARIANTS:
            row = [f"{speed:g}", variant]
            row += [_rear_front(on_bench[(v, variant, c)]) for c in range(len(BENCH_CONFIGS))]
            lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
