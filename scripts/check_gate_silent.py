"""Does the outlier gate (or ``ekf``'s slip test) ever fire on the estimation benchmark's logs
(no spikes, no slip)?

    python scripts/check_gate_silent.py             # 20 seeds, every variant
    python scripts/check_gate_silent.py --seeds 3
    python scripts/check_gate_silent.py --slip-test # ekf with slip_test=True against without

Runs ``ekf`` and ``ekf-map`` over the benchmark scenario (``paper-planar``; R at 150 % of the
noise, as ``traction bench estimation`` does) for every variant (paper, hard, gyro) and seed,
with the outlier gate (the default) and without it (``outlier_sigmas=None``), and prints, per
estimator and variant, how many seeds' outputs (angles, standard deviations, statuses) differ.
With ``--slip-test`` it compares ``ekf`` with its slip test (``slip_test=True``) and without
instead, and also prints how many tests started. Exits 1 if any output differs.
docs/results/estimation-outliers.md and docs/results/estimation-slip.md cite it.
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
    parser.add_argument(
        "--slip-test", action="store_true", help="compare ekf with and without its slip test"
    )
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
        names = ("ekf",) if args.slip_test else ("ekf", "ekf-map")
        other: dict[str, object] = (
            {"slip_test": True} if args.slip_test else {"outlier_sigmas": None}
        )
        for name in names:
            changed = tests = 0
            for seed in range(args.seeds):
                log = measure(truth, true, np.random.default_rng(seed))
                ests = [
                    PAIR_ESTIMATORS.make(name, sc.vehicle.wheelbase, assumed, **kw)
                    for kw in ({}, other)
                ]
                runs = [est.run(log) for est in ests]
                tests += getattr(ests[1], "slip_tests", 0)
                same = all(
                    np.array_equal(getattr(runs[0], f), getattr(runs[1], f))
                    for f in ("gamma_rear", "gamma_front", "gamma_rear_std", "gamma_front_std")
                ) and np.array_equal(np.asarray(runs[0].status), np.asarray(runs[1].status))
                changed += not same
            differing += changed
            if args.slip_test:
                print(
                    f"{variant} {name}: {changed} of {args.seeds} seeds differ with the slip "
                    f"test on ({tests} tests started)"
                )
            else:
                print(f"{variant} {name}: {changed} of {args.seeds} seeds differ with the gate off")
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main())
