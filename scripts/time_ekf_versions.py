"""Time ``ContactEKF`` (one hypothesis and the default sign mixture) against its version at an
earlier commit, interleaved in one process, with the bare filterpy step as the yardstick.

    python scripts/time_ekf_versions.py                  # against 57a04ac6 (end of session 2)
    python scripts/time_ekf_versions.py --ref HEAD~3 --repeats 5

Needs a git checkout with that commit. The old ``ekf.py`` and ``kalman.py`` are copied into the
package under temporary names (removed afterwards) so that both versions run on the same
numpy, filterpy and log: the benchmark's terrain, paper noise, seed 0, 3001 steps. The
current filter is also timed without its learned speed scale (``speed_scale_std=None``,
seven states) and with its slip test (``slip_test=True``).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PKG = ROOT / "src" / "traction" / "estimation"


def _old_source(ref: str, path: str) -> str:
    return subprocess.run(
        ["git", "-C", str(ROOT), "show", f"{ref}:{path}"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--ref", default="57a04ac6", help="git revision of the old version")
    ap.add_argument("--repeats", type=int, default=9)
    args = ap.parse_args()
    kalman = _old_source(args.ref, "src/traction/estimation/kalman.py")
    ekf = _old_source(args.ref, "src/traction/estimation/ekf.py")
    old_kalman, old_ekf = PKG / "_timing_old_kalman.py", PKG / "_timing_old_ekf.py"
    old_kalman.write_text(kalman)
    old_ekf.write_text(ekf.replace("from .kalman import", "from ._timing_old_kalman import"))
    try:
        from traction.estimation._timing_old_ekf import ContactEKF as Old  # type: ignore

        from traction.bench.estimation import filterpy_floor_us, load_planar_scenario
        from traction.estimation.ekf import ContactEKF as New
        from traction.sim.planar import measure

        sc = load_planar_scenario()
        truth = sc.truth()
        noise = sc.true_noise(truth, "paper")
        assumed = noise.scaled(sc.noise.r_factor)
        steps = list(measure(truth, noise, np.random.default_rng(0)).measurements())
        makers = {
            f"ekf at {args.ref}": lambda: Old(1.0, assumed),
            "ekf, one hypothesis (now)": lambda: New(1.0, assumed, sign_hypotheses=False),
            "ekf, sign mixture (now, default)": lambda: New(1.0, assumed),
            "ekf, default without the speed scale": lambda: New(1.0, assumed, speed_scale_std=None),
            "ekf, default with the slip test": lambda: New(1.0, assumed, slip_test=True),
        }
        times: dict[str, list[float]] = {k: [] for k in [*makers, "bare filterpy 8x6"]}
        for _ in range(args.repeats):
            for label, make in makers.items():
                est = make()
                est.reset()
                start = time.perf_counter()
                for m in steps:
                    est.step(m)
                times[label].append((time.perf_counter() - start) / len(steps) * 1e6)
            times["bare filterpy 8x6"].append(filterpy_floor_us(8, 6, 1000))
    finally:
        old_ekf.unlink(missing_ok=True)
        old_kalman.unlink(missing_ok=True)
    base = statistics.median(times[f"ekf at {args.ref}"])
    print("| version | median µs/step | ratio to the old | per-run µs |")
    print("|---|---|---|---|")
    for label, values in times.items():
        med = statistics.median(values)
        runs = ", ".join(f"{v:.0f}" for v in values)
        print(f"| {label} | {med:.0f} | {med / base:.2f} | {runs} |")


if __name__ == "__main__":
    main()
