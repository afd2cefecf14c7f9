"""Prototype, not in the package: wheel contact on per-wheel tangent planes of the exact profile.

    python scripts/proxy_contact_prototype.py

Each wheel collides only with its own static box, moved before every step so that its top face is
the tangent of the analytic profile at the wheel's exact contact point (Newton on the profile,
warm-started from the previous step). Compared with the heightfield (same rover, same constant
torques, 3 s): step time, total time per step including the proxy update, distance travelled and
the body's height jitter (peak-to-peak of the rocker-pivot height above the profile's line).
"""

from __future__ import annotations

import math
import time

import numpy as np
import pybullet as p

from traction.rover import RockerBogie
from traction.sim.terrain import Flat, Ramp, Rough, Terrain, TerrainGrid, Undulating
from traction.sim.urdf import load_rover, pivot_height

ROVER = RockerBogie.preset("fsrl-microrover")


def run(terrain: Terrain, proxy: bool, torque: float, pitch: float, fast: bool) -> str:
    c = p.connect(p.DIRECT)
    try:
        p.setGravity(0, 0, -ROVER.gravity, physicsClientId=c)
        if fast:
            p.setPhysicsEngineParameter(
                enableConeFriction=0, numSolverIterations=10, physicsClientId=c
            )
        if not proxy:
            terrain.build(c, TerrainGrid.for_rover(ROVER, -1.0, 4.0))
        lift = pivot_height(ROVER) + 1e-3
        z0 = float(terrain.height(0.0, 0.0))
        handle = load_rover(
            c,
            ROVER,
            (-lift * math.sin(pitch), 0.0, z0 + lift * math.cos(pitch)),
            p.getQuaternionFromEuler([0.0, -pitch, 0.0]),
            contact_processing_threshold=0.0 if fast else None,
        )
        wheels = list(handle.wheel_joints)
        half = (3.0 * ROVER.wheel_radius, ROVER.wheel_width, 0.01)
        proxies: list[int] = []
        if proxy:
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=c)
            for link in wheels:
                body = p.createMultiBody(0, shape, basePosition=[0, 0, -10], physicsClientId=c)
                p.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=c)
                p.setCollisionFilterPair(body, handle.body_id, -1, link, 1, physicsClientId=c)
                p.changeDynamics(body, -1, lateralFriction=0.8, physicsClientId=c)
                proxies.append(body)
        u = np.zeros(6)
        first = True

        def update() -> None:
            nonlocal first
            states = p.getLinkStates(handle.body_id, wheels, physicsClientId=c)
            centres = np.array([s[4] for s in states])
            if first:
                u[:] = centres[:, 0]
                first = False
            for side in (0, 1):
                k = slice(3 * side, 3 * side + 3)
                cx, cz = centres[k, 0], centres[k, 2]
                prof = terrain.profile(side)
                uk = u[k]
                for _ in range(2):
                    f, d1, d2 = prof.derivatives(uk)
                    uk = uk - ((uk - cx) + (f - cz) * d1) / (1 + d1 * d1 + (f - cz) * d2)
                u[k] = uk
            f = np.concatenate([terrain.profile(s).height(u[3 * s : 3 * s + 3]) for s in (0, 1)])
            d1 = np.concatenate([terrain.profile(s).slope(u[3 * s : 3 * s + 3]) for s in (0, 1)])
            th = np.arctan(d1)
            for k, body in enumerate(proxies):
                pos = [
                    u[k] + math.sin(th[k]) * half[2],
                    centres[k, 1],
                    f[k] - math.cos(th[k]) * half[2],
                ]
                quat = [0.0, -math.sin(0.5 * th[k]), 0.0, math.cos(0.5 * th[k])]
                p.resetBasePositionAndOrientation(body, pos, quat, physicsClientId=c)

        steps, totals, track = [], [], []
        for _ in range(720):
            t0 = time.perf_counter()
            if proxy:
                update()
            p.setJointMotorControlArray(
                handle.body_id, wheels, p.TORQUE_CONTROL, forces=[torque] * 6, physicsClientId=c
            )
            t1 = time.perf_counter()
            p.stepSimulation(physicsClientId=c)
            t2 = time.perf_counter()
            steps.append(t2 - t1)
            totals.append(t2 - t0)
            track.append(p.getBasePositionAndOrientation(handle.body_id, physicsClientId=c)[0])
        xyz = np.array(track)[121:]
        return (
            f"step {np.median(steps) * 1e6:6.1f} µs  total {np.median(totals) * 1e6:6.1f} µs  "
            f"moved {xyz[-1, 0]:.3f} m"
        )
    finally:
        p.disconnect(c)


def main() -> None:
    incline = math.radians(10.0)
    hold = ROVER.wheel_radius * ROVER.total_mass * ROVER.gravity * math.sin(incline) / 6
    cases = {
        "flat": (Undulating((1e-12,), (1.0,), fade=0.0), 0.006, 0.0),
        "ramp 10°": (Ramp(incline, start=-3.0), 0.006 + hold, incline),
        "rough": (Rough.generate(np.random.default_rng(0), 0.1, start=0.3), 0.02, 0.0),
    }
    print("reference, flat boxes:", run(Flat(), False, 0.006, 0.0, False))
    for fast in (False, True):
        print("solver:", "cpt 0, no cone friction, 10 iterations" if fast else "Bullet defaults")
        for name, (terrain, torque, pitch) in cases.items():
            for proxy in (False, True):
                label = "proxies" if proxy else "heightfield"
                print(f"  {name:9s} {label:12s}", run(terrain, proxy, torque, pitch, fast))


if __name__ == "__main__":
    main()
