"""The stuck-encoder case behind the speed-gap check (docs/results/estimation-speed-gaps.md).

    python scripts/stuck_encoder_case.py              # noise seeds 0, 1, 2

The README's synthetic terrain at 0.2 m/s, σα = 1°, σv = 0.002 m/s, a 0.01 rad/s gyro, and the
front encoder reading 0 from t = 20 s to 30 s. As ``traction estimate`` does, the rows where
one speed is implausible become dropouts of both speeds. Prints each estimator's RMS error per
wheel over the 6 s after the encoder recovers, with the shipped policy and with the old
thresholds (``MAX_SPEED_GAP`` 12 s, 7 s for ``ekf-map``, and no check of the returning speeds;
a restart then still starts from the row after the returning one, as now, so ``ekf-map``'s
"old" is not quite session 12's).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import warnings

import numpy as np

from traction.estimation import PAIR_ESTIMATORS, SensorNoise
from traction.estimation.kalman import KalmanPairEstimator
from traction.estimation.log import implausible_speeds
from traction.sim.planar import PlanarPair, measure
from traction.sim.profiles import Sines

NOISE = SensorNoise(math.radians(1.0), 0.002, 0.01)
STUCK = (20.0, 30.0)  # [s] the front encoder reads 0
AFTER = 6.0  # [s] scored after it recovers
OLD_GAP = {"ekf": 12.0, "ekf-map": 7.0}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=3, help="noise seeds [3]")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    pair = PlanarPair(Sines.of([0.1, 0.03], [4.0, 1.7]), wheelbase=1.0, wheel_radius=0.1)
    truth = pair.trajectory(np.arange(0.0, 60.0, 0.02), v_rear=0.2)
    after = (truth.t >= STUCK[1]) & (truth.t < STUCK[1] + AFTER)
    print("| seed | estimator | policy | rear [deg] | front [deg] | fresh starts |")
    print("|---|---|---|---|---|---|")
    for seed in range(args.seeds):
        log = measure(truth, NOISE, np.random.default_rng(seed))
        stuck = (log.t >= STUCK[0]) & (log.t < STUCK[1])
        log = dataclasses.replace(log, v_front=np.where(stuck, 0.0, log.v_front))
        log = log.without_speeds(implausible_speeds(log, NOISE.speed_std))
        for name, old_gap in OLD_GAP.items():
            for policy in ("shipped", "old"):
                est = PAIR_ESTIMATORS.make(name, 1.0, NOISE)
                if not isinstance(est, KalmanPairEstimator):
                    raise SystemExit(f"{name} is not a Kalman pair estimator")
                if policy == "old":
                    for f in (est, getattr(est, "guard", None)):
                        if isinstance(f, KalmanPairEstimator):
                            f.MAX_SPEED_GAP, f.SPEED_CHECK_GAP = old_gap, math.inf
                out = est.run(log)
                rms = [
                    math.degrees(float(np.sqrt(np.mean((e[after] - g[after]) ** 2))))
                    for e, g in (
                        (out.gamma_rear, truth.gamma_rear),
                        (out.gamma_front, truth.gamma_front),
                    )
                ]
                print(
                    f"| {seed} | {name} | {policy} | {rms[0]:.2f} | {rms[1]:.2f} | "
                    f"{est.fresh_starts} |"
                )


if __name__ == "__main__":
    main()
