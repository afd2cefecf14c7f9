"""Does the outlier gate ever fire on the estimation benchmark's logs (no spikes)?

    python scripts/check_gate_silent.py             # 20 seeds, every variant
    python scripts/check_gate_silent.py --seeds 3

Runs ``ekf`` and ``ekf-map`` over the benchmark scenario (``paper-planar``; R at 150 % of the
noise, as ``traction bench estimation`` does) for every variant (paper, hard, gyro) and seed,
with the outlier gate (the default) and without it (``outlier_sigmas=None``), and prints, per
estimator and variant, how many seeds' outputs (angles, standard deviations, statuses) differ.
Exits 1 if any does. docs/results/estimation-outliers.md cites it.
"""

from __future__ import annotations

import argparse
import sys
import warnings

import numpy as np

from traction.bench.estimation import VARIANTS, load_planar_scenario
from traction.estimation import PAIR_ESTIMATORS
from traction.sim.planar import measure


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=20, help="seeds per variant [20]")
    args = parser.parse_args()
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")
    warnings.simplefilter("ignore")
    sc = load_planar_scenario()
    truth = sc.truth()
    differing = 0
    for variant in VARIANTS:
        true = sc.true_noise(truth, variant)
        assumed = true.scaled(sc.noise.r_factor)
        for name in ("ekf", "ekf-map"):
            changed = 0
            for seed in range(args.seeds):
                log = measure(truth, true, np.random.default_rng(seed))
                runs = [
                    PAIR_ESTIMATORS.make(name, sc.vehicle.wheelbase, assumed, **kw).run(log)
                    for kw in ({}, {"outlier_sigmas": None})
                ]
                same = all(
                    np.array_equal(getattr(runs[0], f), getattr(runs[1], f))
                    for f in ("gamma_rear", "gamma_front", "gamma_rear_std", "gamma_front_std")
                ) and np.array_equal(np.asarray(runs[0].status), np.asarray(runs[1].status))
                changed += not same
            differing += changed
            print(f"{variant} {name}: {changed} of {args.seeds} seeds differ with the gate off")
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main())
