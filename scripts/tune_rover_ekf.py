"""Tune the chain's pair-EKF curvature noise at rover scale on training terrains that are not
presets (estimation RMS only, wheel-pi driving)."""
import numpy as np, math, sys
from traction.rover import RockerBogie
from traction.sim.world import World
from traction.sim.terrain import Rough, Bumps, Ramp
from traction.control import make_controller
from traction.estimation import make_estimator
rover = RockerBogie.preset("fsrl-microrover")
cands = [0.0015, 0.015, 0.05, 0.15, 0.5, 1.5]
terrains = {
  "train-rough": Rough.generate(np.random.default_rng(101), 0.14, longest=1.2, shortest=0.1, start=0.3, independent_sides=False),
  "train-bumps": Bumps((0.5, 0.8, 1.1), (0.015, -0.01, 0.02), (0.2, 0.25, 0.3)),
  "train-ramp": Ramp(math.radians(12), start=0.4, blend=0.08),
}
for tname, terr in terrains.items():
    w = World(rover, terr, seed=11); w.reset(0.0)
    ctl = make_controller("wheel-pi", rover, 0.02)
    ests = {q: make_estimator("ekf", rover, w.sensor_noise(), pair_params={"curvature_psd": q}) for q in cands}
    errs = {q: [] for q in cands}
    for k in range(1000):
        tr = w.truth(); m = w.sensors()
        for q, e in ests.items(): errs[q].append(e.step(m).contact_angles - tr.contact_angles)
        w.step(ctl.step(m, None, 0.05).torques)
    for q in cands:
        e = np.degrees(np.array(errs[q])[100:]); print(tname, q, "mean RMS", np.sqrt(np.nanmean(e**2)).round(3), np.sqrt(np.nanmean(e**2, 0)).round(2)[:3], flush=True)
    w.close()
