"""Digests of the estimators' and the closed loop's outputs, to check a refactor changed nothing.

    python scripts/output_digest.py                      # the defaults below
    python scripts/output_digest.py --pair ekf,flat --seeds 2 --scenario rough

Prints one SHA-1 per pair estimator (over the estimation benchmark's variants, seeds 0…N−1:
the angles, their standard deviations and the statuses, bit for bit) and one per closed-loop
scenario (a trial of traction-qp + ekf, seed 0: every per-step record of the series and the
summary). Run it before and after a change on the same machine and compare the lines: the
digests hold only on one platform and one set of library versions (numpy, PyBullet, OSQP).
"""

from __future__ import annotations

import argparse
import hashlib
import sys
import warnings
from dataclasses import asdict, fields

import numpy as np

from traction.bench.estimation import VARIANTS, load_planar_scenario
from traction.estimation import PAIR_ESTIMATORS
from traction.sim.planar import measure
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario


def _feed(h: hashlib._Hash, value: object) -> None:
    """Add ``value`` to the digest, framed by its type and shape so that no two differ alike."""
    if isinstance(value, np.ndarray) or (
        isinstance(value, list) and value and isinstance(value[0], np.ndarray)
    ):
        array = np.ascontiguousarray(np.asarray(value))
        h.update(f"a{array.dtype}{array.shape}".encode())
        h.update(array.tobytes())
    elif isinstance(value, list | tuple):
        h.update(f"l{len(value)}".encode())
        for item in value:
            _feed(h, item)
    else:
        text = repr(value).encode()
        h.update(f"s{len(text)}".encode() + text)


def pair_digest(name: str, seeds: int) -> str:
    """The digest of ``name``'s outputs on the benchmark, every variant, seeds 0…seeds−1."""
    sc = load_planar_scenario()
    truth = sc.truth()
    h = hashlib.sha1()
    for variant in VARIANTS:
        true = sc.true_noise(truth, variant)
        assumed = true.scaled(sc.noise.r_factor)
        for seed in range(seeds):
            log = measure(truth, true, np.random.default_rng(seed))
            out = PAIR_ESTIMATORS.make(name, sc.vehicle.wheelbase, assumed).run(log)
            for f in ("gamma_rear", "gamma_front", "gamma_rear_std", "gamma_front_std"):
                _feed(h, np.asarray(getattr(out, f)))
            _feed(h, [str(s) for s in out.status])
    return h.hexdigest()


def trial_digest(scenario: str, estimator: str, controller: str, seed: int) -> str:
    """The digest of one closed-loop trial's series (measurements aside) and summary."""
    result = run_trial(TrialSpec(load_scenario(scenario), estimator, controller, seed))
    h = hashlib.sha1()
    series = result.series
    if series is not None:
        for f in fields(series):
            if f.name not in ("measurements", "sensor_noise"):
                h.update(f.name.encode())
                _feed(h, getattr(series, f.name))
    summary = asdict(result.summary)
    for timing in ("timing", "mean_solve_us"):  # wall times differ from run to run
        summary.pop(timing)
    _feed(h, sorted(summary.items()))
    return h.hexdigest()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--pair", default="ekf,ekf-map,ekf-paper", help="pair estimators")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per variant [3]")
    parser.add_argument(
        "--scenario", default="incline-20,rough", help="closed-loop presets ('' for none)"
    )
    parser.add_argument("--estimator", default="ekf", help="rover estimator of the trials")
    parser.add_argument("--controller", default="traction-qp", help="controller of the trials")
    args = parser.parse_args()
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")
    warnings.simplefilter("ignore")
    for name in filter(None, args.pair.split(",")):
        print(f"pair {name} seeds {args.seeds}: {pair_digest(name, args.seeds)}", flush=True)
    for scenario in filter(None, args.scenario.split(",")):
        digest = trial_digest(scenario, args.estimator, args.controller, 0)
        print(f"trial {scenario} {args.controller}+{args.estimator} seed 0: {digest}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
