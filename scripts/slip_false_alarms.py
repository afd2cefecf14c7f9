"""Does ``ekf``'s slip test hold good readings out where nothing slips?

    python scripts/slip_false_alarms.py     # writes docs/results/estimation-slip-false-alarms.md
    python scripts/slip_false_alarms.py --seeds 2 -o /tmp/f.md

A wheel rolling onto a bump speeds up alone, as a slipping one does; the slip test
(``slip_test=True``, :mod:`traction.estimation.slip`) is meant to tell the two apart by the
pitch that follows. This drives a pair (l = 1 m, r = 0.05 m, 0.2 m/s, 50 Hz, 60 s) over
terrains harder than the benchmark's, where nothing slips, and runs ``ekf`` with and without
the test on the same log:

* *bumps*: flat ground with eight raised-cosine bumps and dips (heights −0.04 to 0.10 m,
  widths 0.6–1.2 m, one every 1.3 m or so);
* *rough*: a fractal profile (``FractalProfile.generate``, RMS slope 0.15, wavelengths
  0.25–4 m);
* *rougher*: the same with RMS slope 0.3.

Each seed draws its own terrain and noise; the noise is σα = 3°, σv = 0.002 m/s, without a
gyro and with one (σα̇ = 0.01 rad/s), R at 150 %. Per cell: the front and rear RMS error [deg]
after the first 5 s (mean ± std over seeds), and the tests started and wheels found slipping
(summed over seeds). Any slip found here is a false alarm.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import warnings

import numpy as np

from traction.bench import command_line, markdown_header, publish, study_arguments
from traction.estimation import PAIR_ESTIMATORS, SensorNoise
from traction.sim.planar import PlanarPair, measure
from traction.sim.profiles import Bumps, FractalProfile, Profile

TERRAINS = ("bumps", "rough", "rougher")
NOISES = ("no gyro", "gyro")


def _terrain(kind: str, seed: int) -> Profile:
    rng = np.random.default_rng(100 + seed)
    if kind == "bumps":
        centres = tuple(float(c) for c in np.arange(2.0, 12.0, 1.3) + rng.uniform(-0.2, 0.2, 8))
        heights = tuple(float(h) for h in rng.uniform(-0.04, 0.1, 8))
        widths = tuple(float(w) for w in rng.uniform(0.6, 1.2, 8))
        return Bumps(centres, heights, widths)
    slope = 0.15 if kind == "rough" else 0.3
    return FractalProfile.generate(rng, slope_rms=slope, seed=seed)


def _run(job: tuple[str, str, int, bool]) -> list[float]:
    """Rear and front RMS [deg], tests started, slips found."""
    kind, noise_label, seed, slip_test = job
    warnings.simplefilter("ignore")
    truth = PlanarPair(_terrain(kind, seed), 1.0, 0.05).trajectory(np.arange(3001) / 50.0, 0.2)
    noise = SensorNoise(math.radians(3.0), 0.002, 0.01 if noise_label == "gyro" else None)
    log = measure(truth, noise, np.random.default_rng(seed))
    est = PAIR_ESTIMATORS.make("ekf", 1.0, noise.scaled(1.5), slip_test=slip_test)
    out = est.run(log)
    keep = log.t >= 5.0
    scores = [
        math.degrees(math.sqrt(float(np.mean((estimate - true)[keep] ** 2))))
        for estimate, true in (
            (out.gamma_rear, truth.gamma_rear),
            (out.gamma_front, truth.gamma_front),
        )
    ]
    return [*scores, float(getattr(est, "slip_tests", 0)), float(getattr(est, "slips", 0))]


def main() -> None:
    args = study_arguments(__doc__, 6, "docs/results/estimation-slip-false-alarms.md")
    cells = [(k, n, test) for n in NOISES for k in TERRAINS for test in (False, True)]
    jobs = [(k, n, seed, test) for k, n, test in cells for seed in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        scores = pool.map(_run, jobs, chunksize=1)
    lines = markdown_header("The slip test where nothing slips", command_line())
    lines += [
        f"A pair (l = 1 m, r = 0.05 m, 0.2 m/s, 50 Hz, 60 s) on terrains harder than the "
        f"benchmark's, nothing slipping (see the script's docstring); σα = 3°, σv = 0.002 m/s, "
        f"R at 150 %; {args.seeds} seeds, each its own terrain and noise. RMS error [deg] "
        "after 5 s, mean ± std over seeds; tests started and wheels found slipping, summed.",
        "",
        "| noise | terrain | ekf rear | ekf front | with the slip test: rear | front | tests "
        "| slips found |",
        "|---|---|---|---|---|---|---|---|",
    ]
    n = args.seeds
    for i in range(0, len(cells), 2):
        kind, noise_label, _ = cells[i]
        off = np.array(scores[i * n : (i + 1) * n])
        on = np.array(scores[(i + 1) * n : (i + 2) * n])

        def cell(a: np.ndarray, col: int) -> str:
            return f"{a[:, col].mean():.2f} ± {a[:, col].std(ddof=1):.2f}"

        lines.append(
            f"| {noise_label} | {kind} | {cell(off, 0)} | {cell(off, 1)} | {cell(on, 0)} | "
            f"{cell(on, 1)} | {on[:, 2].sum():.0f} | {on[:, 3].sum():.0f} |"
        )
    publish(lines, args.output)


if __name__ == "__main__":
    main()
