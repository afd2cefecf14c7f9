"""Tune the chain's pair filters at rover scale on training terrains that are not presets.

    python scripts/tune_rover_ekf.py

Drives the fsrl-microrover with wheel-pi for 1000 control steps (20 s) over three training
terrains and prints each candidate's contact-angle RMS (all six wheels, after the first 100
steps). ``ekf``'s chain uses curvature_psd 0.15 from an earlier run
of this script (0.05–0.5 within 5 %) and chord_length 0.1 (the chord rule's error correlated
over a tenth of the bogie wheelbase of travel; the "c" candidates, against "white");
``ekf-map``'s chain uses curvature_psd 20 (the best mean
of 0.5, 2, 5, 10, 20 in an earlier run) and pitch_rate_model_std 0.05 rad/s (see EKFMapChain).
"""

import math
import time

import numpy as np

from traction.control import make_controller
from traction.estimation import make_estimator
from traction.rover import RockerBogie
from traction.sim.terrain import Bumps, Ramp, Rough
from traction.sim.world import World

rover = RockerBogie.preset("fsrl-microrover")
candidates = {
    "ekf q0.15 white": (
        "ekf",
        {"curvature_psd": 0.15, "sign_hypotheses": False, "chord_length": None},
    ),
    **{
        f"ekf q0.15 c{c:g}": (
            "ekf",
            {"curvature_psd": 0.15, "sign_hypotheses": False, "chord_length": c},
        )
        for c in (0.03, 0.1, 0.3, 1.0)
    },
    "ekf q0.15 c0.1 mix": (
        "ekf",
        {"curvature_psd": 0.15, "sign_hypotheses": True, "chord_length": 0.1},
    ),
    **{
        f"ekf-map q{q:g} r{r:g}": ("ekf-map", {"curvature_psd": q, "pitch_rate_model_std": r})
        for q, r in ((20.0, 0.0), (20.0, 0.05), (20.0, 0.1), (10.0, 0.05))
    },
}
terrains = {
    "train-rough": Rough.generate(
        np.random.default_rng(101),
        0.14,
        longest=1.2,
        shortest=0.1,
        start=0.3,
        independent_sides=False,
    ),
    "train-bumps": Bumps((0.5, 0.8, 1.1), (0.015, -0.01, 0.02), (0.2, 0.25, 0.3)),
    "train-ramp": Ramp(math.radians(12), start=0.4, blend=0.08),
}
for tname, terrain in terrains.items():
    world = World(rover, terrain, seed=11)
    world.reset(0.0)
    controller = make_controller("wheel-pi", rover, 0.02)
    estimators = {
        key: make_estimator("ekf", rover, world.sensor_noise(), pair=pair, pair_params=params)
        for key, (pair, params) in candidates.items()
    }
    errors: dict[str, list[np.ndarray]] = {key: [] for key in candidates}
    seconds = dict.fromkeys(candidates, 0.0)
    for _ in range(1000):
        truth, m = world.truth(), world.sensors()
        for key, est in estimators.items():
            start = time.perf_counter()
            out = est.step(m)
            seconds[key] += time.perf_counter() - start
            errors[key].append(out.contact_angles - truth.contact_angles)
        world.step(controller.step(m, None, 0.05).torques)
    for key in candidates:
        e = np.degrees(np.array(errors[key])[100:])
        print(
            f"{tname:12s} {key:20s} RMS {np.sqrt(np.nanmean(e**2)):.3f}°  "
            f"{seconds[key]:.1f} s per 1000 steps",
            flush=True,
        )
    world.close()
