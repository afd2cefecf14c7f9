"""Grid search of the pair EKF's tuning on the *training* terrain (not the benchmark terrain).

    python scripts/tune_pair_ekf.py

The defaults of ``traction.estimation.ekf.ContactEKF`` were chosen from runs like this one (paper
noise and the harder variant, seeds 100+, RMS after a 5 s transient); the benchmark terrain in
``src/traction/bench/scenarios/paper-planar.toml`` was not used for tuning.
"""
import numpy as np, math, sys, itertools, multiprocessing as mp
from traction.sim.profiles import Sines
from traction.sim.planar import PlanarPair, measure
from traction.estimation.types import SensorNoise
from traction.estimation.ekf import ContactEKF
# training terrain: different from the benchmark terrain
prof = Sines.of([0.12, 0.07, 0.03], [5.0, 2.4, 1.9], [0.7, 2.0, 4.1])
t = np.arange(0, 60, 0.02)
tr = PlanarPair(prof, 1.0, 0.1).trajectory(t, 0.2)
print("train pitch p2p", np.degrees(np.ptp(tr.pitch)), file=sys.stderr)
def ev(args):
    hard, kw = args
    sv = 0.02 if hard else 0.1*np.ptp(tr.v_front)
    true = SensorNoise(math.radians(3), sv)
    out=[]
    for s in range(100, 104):
        log = measure(tr, true, np.random.default_rng(s))
        e = ContactEKF(1.0, true.scaled(1.5), **kw).run(log)
        out.append(np.degrees(e.rms_error(log, 5.0)))
    return hard, kw, np.mean(out, 0)
grid=[]
for hard in (False, True):
    for rig, q, inf, ch in itertools.product([3, 5, 10], [1.0, 2.0, 4.0], [10, 30], [0.02, 0.04]):
        grid.append((hard, dict(rigidity_std=None if False else rig, curvature_psd=q, memory_inflation=inf, chord_std=ch)))
grid=[]
for hard in (False, True):
    for rig, q, inf, ch in itertools.product([2.0, 4.0, 8.0], [1.0, 2.0, 4.0], [10, 30], [0.02, 0.04]):
        grid.append((hard, dict(rigidity_scale=rig, curvature_psd=q, memory_inflation=inf, chord_std=ch)))
with mp.Pool(2) as pool:
    for hard, kw, m in pool.imap(ev, grid):
        print(hard, kw, m.round(2), m.mean().round(2), flush=True)
