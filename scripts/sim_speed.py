"""Physics-only real-time factor of the rover on each terrain (DIRECT mode, constant torques).

    python scripts/sim_speed.py [--preset fsrl-microrover] [--dt 0.0041667] [--iterations 50]
                                [--seconds 3] [--max-cell-x 0.00875]

Times each ``stepSimulation`` call alone (the torque command is outside the timer) and prints the
median, the 90th percentile and the real-time factor dt / median, best of ``--repeat`` runs (the
machine's timing noise is large). Each rover drives with one constant torque on all six wheels,
chosen per terrain so that it keeps moving and stays on the ground for the run.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
import pybullet as p

from traction.rover import RockerBogie
from traction.sim.terrain import (
    Bumps,
    Flat,
    FrictionMap,
    Ramp,
    Rough,
    Step,
    Terrain,
    TerrainGrid,
    Undulating,
)
from traction.sim.urdf import load_rover, pivot_height


def terrains(track_half_width: float) -> dict[str, tuple[Terrain, float, float, float]]:
    """name -> (terrain, spawn x [m], spawn pitch [rad], wheel torque [N·m])."""
    incline = math.radians(20.0)
    return {
        "flat": (Flat(), 0.0, 0.0, 0.01),
        "flat+friction tiles": (
            Flat(friction_map=FrictionMap.of((0.2, 0.4, 0.3), (0.6, 0.8, 0.5))),
            0.0,
            0.0,
            0.01,
        ),
        "ramp 20°": (Ramp(incline, start=-1.0, blend=0.1), 0.5, incline, 0.09),
        "undulating": (
            Undulating((0.02, 0.008), (0.8, 0.3), (0.0, 1.0), start=0.3),
            0.0,
            0.0,
            0.02,
        ),
        "step 20 mm": (Step(0.02, start=0.2), 0.0, 0.0, 0.06),
        "bumps": (Bumps((0.4, 0.9), (0.02, 0.03), (0.2, 0.3)), 0.0, 0.0, 0.02),
        "rough": (Rough.generate(np.random.default_rng(0), 0.1, start=0.3), 0.0, 0.0, 0.02),
        "rough, two tracks": (
            Rough.generate(
                np.random.default_rng(1),
                0.1,
                start=0.3,
                independent_sides=True,
                track_half_width=track_half_width,
            ),
            0.0,
            0.0,
            0.02,
        ),
    }


def measure(
    rover: RockerBogie,
    terrain: Terrain,
    spawn: tuple[float, float],
    torque: float,
    args: argparse.Namespace,
) -> tuple[float, float, float, float]:
    """Return (median step [s], p90 step [s], distance travelled [m], build time [s])."""
    client = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -rover.gravity, physicsClientId=client)
        p.setTimeStep(args.dt, physicsClientId=client)
        p.setPhysicsEngineParameter(
            numSolverIterations=args.iterations,
            contactBreakingThreshold=args.breaking,
            enableConeFriction=args.cone,
            physicsClientId=client,
        )
        base = TerrainGrid.for_rover(rover, x_start=-1.0, x_end=8.0)
        grid = TerrainGrid(
            x_start=base.x_start,
            x_end=base.x_end,
            width=base.width,
            wheel_radius=base.wheel_radius,
            max_cell_x=args.max_cell_x,
            slope_tolerance=math.radians(args.tolerance),
        )
        t0 = time.perf_counter()
        terrain.build(client, grid)
        build = time.perf_counter() - t0
        x, pitch = spawn
        z = float(terrain.height(x, 0.0))
        normal = np.array([-math.sin(pitch), math.cos(pitch)])
        lift = pivot_height(rover) + 0.001
        position = (x + lift * normal[0], 0.0, z + lift * normal[1])
        orientation = p.getQuaternionFromEuler([0.0, -pitch, 0.0])
        handle = load_rover(
            client,
            rover,
            position,
            orientation,
            wheel_collision=args.wheel,
            contact_processing_threshold=None if args.cpt < 0 else args.cpt,
        )
        steps = round(args.seconds / args.dt)
        times = np.empty(steps)
        wheels = list(handle.wheel_joints)
        for i in range(steps):
            p.setJointMotorControlArray(
                handle.body_id,
                wheels,
                p.TORQUE_CONTROL,
                forces=[torque] * len(wheels),
                physicsClientId=client,
            )
            t0 = time.perf_counter()
            p.stepSimulation(physicsClientId=client)
            times[i] = time.perf_counter() - t0
        end = p.getBasePositionAndOrientation(handle.body_id, physicsClientId=client)[0]
        return (
            float(np.median(times)),
            float(np.percentile(times, 90)),
            end[0] - position[0],
            build,
        )
    finally:
        p.disconnect(client)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="fsrl-microrover")
    parser.add_argument("--dt", type=float, default=1.0 / 240.0)
    parser.add_argument("--iterations", type=int, default=50)
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument(
        "--max-cell-x", type=float, default=None, help="coarsest heightfield cell along x [m]"
    )
    parser.add_argument(
        "--tolerance", type=float, default=0.5, help="facet slope tolerance [deg] (default 0.5)"
    )
    parser.add_argument("--repeat", type=int, default=3, help="runs per terrain; best median")
    parser.add_argument(
        "--breaking", type=float, default=0.02, help="contactBreakingThreshold [m] (default 0.02)"
    )
    parser.add_argument("--wheel", choices=("sphere", "cylinder"), default="sphere")
    parser.add_argument(
        "--cpt", type=float, default=-1.0, help="wheel contactProcessingThreshold [m]; <0: Bullet's"
    )
    parser.add_argument("--cone", type=int, default=1, help="enableConeFriction (Bullet default 1)")
    parser.add_argument("--only", default=None, help="run only terrains whose name contains this")
    args = parser.parse_args()
    rover = RockerBogie.preset(args.preset)
    print(
        f"{rover.name}: dt = {args.dt:.5f} s, {args.iterations} solver iterations, "
        f"contactBreakingThreshold {args.breaking} m, cone friction {args.cone}, "
        f"{args.wheel} wheels, wheel contactProcessingThreshold "
        f"{'default' if args.cpt < 0 else args.cpt}, slope tolerance {args.tolerance}°"
    )
    header = ("terrain", "median µs", "p90 µs", "RTF", "moved m", "build s")
    print(f"{header[0]:20s} " + " ".join(f"{h:>9s}" for h in header[1:]))
    for name, (terrain, x, pitch, torque) in terrains(0.5 * rover.track_width).items():
        if args.only and args.only not in name:
            continue
        runs = [measure(rover, terrain, (x, pitch), torque, args) for _ in range(args.repeat)]
        median, p90, dist, build = min(runs)
        print(
            f"{name:20s} {median * 1e6:9.1f} {p90 * 1e6:9.1f} {args.dt / median:9.0f} "
            f"{dist:9.2f} {build:9.2f}"
        )


if __name__ == "__main__":
    main()
