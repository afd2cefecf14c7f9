"""Cost of the stall observer: the statics search alone, and one control step idle and stalled.

    python scripts/time_stall_observer.py [--repeats 400]

Prints the median wall time per call, in µs, of

* ``stalled_contact_angle`` on three static sides of the fsrl-microrover (the front wheel at a
  75° and at a 40° face, the middle wheel at a 60° face; the other wheels pushing 2 N each);
* ``StallObserver.update`` while the rover rolls (the observer idle: only its hold windows'
  means), and while both sides stand stalled against a 75° front face and solve every step.

To compare two versions of the code, run it under each in turn, e.g. with
``PYTHONPATH=/path/to/other/checkout/src``; the machine is shared, so alternate the runs and
compare medians.
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import numpy as np

from traction.control.stall import StallObserver, stalled_contact_angle
from traction.control.statics import equilibrium
from traction.rover import RockerBogie, SidePose

ROVER = RockerBogie.preset("fsrl-microrover")
POSE = SidePose(0.0, 0.0, 0.0)
DT = 0.02


def static_tractions(wheel: int, angle_deg: float, pushers: float = 2.0) -> np.ndarray:
    """Tractions [N] of a side at rest with ``wheel`` at a face of ``angle_deg``, the other two
    wheels pushing ``pushers`` each."""
    angles = np.zeros(3)
    angles[wheel] = math.radians(angle_deg)
    A, b = equilibrium(ROVER, POSE, angles, 0.0)
    known = [i for i in range(3) if i != wheel]
    T = np.zeros(3)
    T[known] = pushers
    x = np.linalg.solve(A[:, [wheel, 3, 4, 5]], b - A[:, known] @ T[known])
    T[wheel] = x[0]
    return T


def median_us(call: Callable[[], object], repeats: int) -> float:
    """Median wall time of ``call()`` in µs over ``repeats`` calls."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return float(np.median(times)) * 1e6


def observer_step(stalled: bool) -> Callable[[], object]:
    """One observer update, its hold windows already full: stalled or rolling."""
    observer = StallObserver(ROVER, DT)
    target = 0.05
    rate = 0.0 if stalled else target / ROVER.wheel_radius
    rates = np.full(6, rate)
    torques = np.tile(static_tractions(2, 75.0), 2) * ROVER.wheel_radius
    poses = (POSE, POSE)
    angles = np.zeros(6)
    speed = 0.0 if stalled else target

    def step() -> object:
        return observer.update(poses, angles, rates, torques, target, speed)

    for _ in range(20):  # fill the windows; a stalled side starts solving
        step()
    if stalled and not all(observer.active):
        raise RuntimeError("the stalled case did not stall both sides")
    return step


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=400, help="calls per figure")
    args = parser.parse_args()
    rows: list[tuple[str, float]] = []
    for wheel, angle in ((2, 75.0), (2, 40.0), (1, 60.0)):
        T = static_tractions(wheel, angle)
        name = ("rear", "middle", "front")[wheel]

        def call(T: np.ndarray = T, wheel: int = wheel) -> object:
            return stalled_contact_angle(ROVER, POSE, np.zeros(3), T, wheel)

        solution = call()
        if solution is None or abs(math.degrees(solution.angle) - angle) > 1e-6:  # type: ignore[attr-defined]
            raise RuntimeError(f"the search did not recover the {name} wheel's {angle}° face")
        rows.append(
            (
                f"stalled_contact_angle, {name} wheel at a {angle:.0f}° face",
                median_us(call, args.repeats),
            )
        )
    rows.append(
        ("StallObserver.update, rolling (idle)", median_us(observer_step(False), args.repeats))
    )
    rows.append(
        ("StallObserver.update, both sides stalled", median_us(observer_step(True), args.repeats))
    )
    print(f"| call | median µs ({args.repeats} calls) |")
    print("|---|---|")
    for name, us in rows:
        print(f"| {name} | {us:.0f} |")


if __name__ == "__main__":
    main()
