"""Standing still, starting and reversing: how do the filters behave when the wheels stop?

    python scripts/stop_and_go.py     # writes docs/results/estimation-stops.md
    python scripts/stop_and_go.py --seeds 3 -o /tmp/s.md

A rover-scale pair (wheelbase 0.3 m, wheel radius 0.05 m) on an undulating terrain
(amplitudes 0.03 and 0.01 m, wavelengths 1.2 and 0.5 m), 40 s at 50 Hz, 0.1 m/s when moving,
with σα = 0.5°, σv = 0.002 m/s and, in the gyro rows, a 0.01 rad/s gyro (R at 150 % of the
noise, as in the benchmark). The wheels stop and start in one sample. Drives:

* *constant*: 0.1 m/s throughout (the reference);
* *start from rest*: standing for the first 5 s;
* *stop 10–20 s*: a 10 s stop in the middle;
* *reverse at 20 s*: 0.1 m/s, then −0.1 m/s from 20 s (back over the same ground).

Per estimator: RMS error [deg] over the whole log (nothing left out, the standing included),
mean ± std over seeds, rear / front; *|z| > 3*: the share of standing rows where the rear
angle's error exceeds three of its reported σ (a filter that claims to know an angle it cannot
observe); *left out*: sensor readings the outlier gate left out, summed over seeds.
"""

from __future__ import annotations

import math
import multiprocessing as mp
from collections.abc import Callable

import numpy as np

from traction.bench import command_line, markdown_header, mean_std, publish, study_arguments
from traction.estimation import PAIR_ESTIMATORS, SensorNoise
from traction.sim.planar import PlanarPair, measure
from traction.sim.profiles import Sines

ESTIMATORS = ("ekf", "ekf-map")
#: (label, rear speed [m/s] as a function of t [s], standing interval [s] or None)
DRIVES: tuple[tuple[str, Callable[[float], float], tuple[float, float] | None], ...] = (
    ("constant", lambda t: 0.1, None),
    ("start from rest", lambda t: 0.0 if t < 5.0 else 0.1, (0.0, 5.0)),
    ("stop 10–20 s", lambda t: 0.0 if 10.0 <= t < 20.0 else 0.1, (10.0, 20.0)),
    ("reverse at 20 s", lambda t: 0.1 if t < 20.0 else -0.1, None),
)
GYRO = 0.01  # [rad/s]

Job = tuple[int, bool, str, int]


def run_one(job: Job) -> tuple[int, bool, str, float, float, float, int]:
    """(drive, gyro, estimator, rear RMS [deg], front RMS [deg], share |z| > 3, left out)."""
    drive, gyro, name, seed = job
    _, speed, standing = DRIVES[drive]
    pair = PlanarPair(Sines.of([0.03, 0.01], [1.2, 0.5]), wheelbase=0.3, wheel_radius=0.05)
    t = np.arange(0.0, 40.0, 0.02)
    truth = pair.trajectory(t, speed, u0=2.0)
    noise = SensorNoise(math.radians(0.5), 0.002, GYRO if gyro else None)
    log = measure(truth, noise, np.random.default_rng(seed))
    est = PAIR_ESTIMATORS.make(name, 0.3, noise.scaled(1.5))
    result = est.run(log)
    rear, front = result.rms_error(log, 0.0)
    share = math.nan
    if standing is not None:
        still = (t >= standing[0]) & (t < standing[1])
        z = (result.gamma_rear[still] - truth.gamma_rear[still]) / result.gamma_rear_std[still]
        share = float(np.mean(np.abs(z) > 3.0))
    gate = getattr(est, "gate", None)
    left_out = sum(gate.rejected) if gate is not None else 0
    return drive, gyro, name, math.degrees(rear), math.degrees(front), share, left_out


def main() -> None:
    args = study_arguments(__doc__, seeds=10, output="docs/results/estimation-stops.md")
    jobs = [
        (d, g, n, s)
        for d in range(len(DRIVES))
        for g in (False, True)
        for n in ESTIMATORS
        for s in range(args.seeds)
    ]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    cells: dict[tuple[int, bool, str], list[tuple[float, float, float, int]]] = {}
    for drive, gyro, name, rear, front, share, left_out in results:
        cells.setdefault((drive, gyro, name), []).append((rear, front, share, left_out))
    lines = [
        *markdown_header("Standing still, starting and reversing", command_line()),
        "Drives, vehicle and noise as in the script's docstring (a 0.3 m rover-scale pair at "
        f"0.1 m/s, σα = 0.5°, σv = 0.002 m/s, gyro {GYRO} rad/s where marked); {args.seeds} "
        "seeds; estimator defaults. RMS error [deg] over the whole log, mean ± std over seeds. "
        "*|z| > 3*: share of the standing rows whose rear error is beyond 3 reported σ. *Left "
        "out*: readings the outlier gate left out, over all seeds.",
        "",
        "| drive | gyro | "
        + " | ".join(f"{n} rear | {n} front | {n} \\|z\\| > 3 | {n} left out" for n in ESTIMATORS)
        + " |",
        "|---|---|" + "---|" * (4 * len(ESTIMATORS)),
    ]
    for d, (label, *_rest) in enumerate(DRIVES):
        for gyro in (False, True):
            row = [label, "yes" if gyro else "no"]
            for name in ESTIMATORS:
                seeds = cells[(d, gyro, name)]
                rear, front, share, left = (list(v) for v in zip(*seeds, strict=True))
                shown = "–" if math.isnan(share[0]) else f"{100.0 * float(np.mean(share)):.1f} %"
                row += [mean_std(rear), mean_std(front), shown, str(sum(left))]
            lines.append("| " + " | ".join(row) + " |")
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
