"""The sign mixture of ``ekf``: two hypotheses on the sign of the front relative angle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction.errors import ConfigError
from traction.estimation import ContactEKF, SensorNoise, rts_smooth
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import Sines

from .conftest import NOISE


def _mirror_prone_terrain() -> PairTruth:
    """Terrain 5 of the tuning script's training family (3.5–4.9 m waves, 40 s): with the paper's
    noise model the single filter locks onto the mirror image on most seeds."""
    profile = Sines.of([0.1407, 0.0971, 0.1345], [4.88, 3.484, 3.753], [3.63, 2.62, 0.01])
    return PlanarPair(profile, 1.0, 0.1).trajectory(np.arange(0.0, 40.0, 0.02), 0.2)


def test_sign_hypotheses_fix_mirror_locks() -> None:
    truth = _mirror_prone_terrain()
    true = SensorNoise(math.radians(3.0), 0.1 * float(np.ptp(truth.v_front)))
    single, mixture = [], []
    splits = 0
    for seed in range(3):
        log = measure(truth, true, np.random.default_rng(seed))
        one = ContactEKF(1.0, true.scaled(1.5), sign_hypotheses=False)
        single.append(math.degrees(one.run(log).rms_error(log, 5.0)[1]))
        est = ContactEKF(1.0, true.scaled(1.5))
        mixture.append(math.degrees(est.run(log).rms_error(log, 5.0)[1]))
        splits += est.splits
    assert splits > 0
    assert max(single) > 5.0  # the lock-in this test is about still happens without them
    assert max(mixture) < 2.0
    assert max(mixture) < 0.5 * max(single)


def test_mixture_is_a_proper_distribution_and_records_one_lineage(
    planar_truth: PairTruth,
) -> None:
    log = measure(planar_truth, NOISE, np.random.default_rng(4))
    est = ContactEKF(1.0, NOISE)
    est.record(True)
    seen_two = False
    for m in log.measurements():
        out = est.step(m)
        hs = est._hypotheses
        assert 1 <= len(hs) <= 2
        assert math.isclose(sum(math.exp(h.log_weight) for h in hs), 1.0, rel_tol=1e-9)
        seen_two |= len(hs) == 2
        assert math.isfinite(out.gamma_front) and out.gamma_front_std > 0
    assert seen_two and est.splits > 0
    # The recording is the final best hypothesis' lineage: one step per logged sample.
    assert est.recording is not None and len(est.recording) == len(log)


def test_smoother_over_the_mixture_beats_the_filter(planar_truth: PairTruth) -> None:
    log = measure(planar_truth, NOISE, np.random.default_rng(2))
    filt = ContactEKF(1.0, NOISE).run(log).rms_error(log, 5.0)
    smooth = rts_smooth(ContactEKF(1.0, NOISE), log).rms_error(log, 5.0)
    assert smooth[1] < 0.8 * filt[1]


def test_without_hypotheses_the_sign_gate_defaults_to_one(planar_truth: PairTruth) -> None:
    log = measure(planar_truth, NOISE, np.random.default_rng(1))
    a = ContactEKF(1.0, NOISE, sign_hypotheses=False)
    b = ContactEKF(1.0, NOISE, sign_hypotheses=False, sign_gate=1.0)
    assert a.sign_gate == 1.0 and ContactEKF(1.0, NOISE).sign_gate == 0.0
    np.testing.assert_array_equal(a.run(log).gamma_front, b.run(log).gamma_front)


@pytest.mark.parametrize(
    ("params", "match"),
    [
        ({"sign_gate": 1.0}, "sign_gate must be 0 with sign_hypotheses"),
        ({"split_delta": 1.2}, "split_delta"),
        ({"prune_weight": 0.0}, "prune_weight"),
        ({"split_sigmas": -1.0}, "split_sigmas"),
        ({"sign_hypotheses": False, "sign_gate": -1.0}, "sign_gate"),
    ],
)
def test_bad_mixture_settings_are_rejected(params: dict[str, float], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ContactEKF(1.0, NOISE, **params)  # type: ignore[arg-type]
