"""The sign mixture of ``ekf``: two hypotheses on the sign of the front relative angle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction.errors import ConfigError
from traction.estimation import ContactEKF, SensorNoise, rts_smooth
from traction.estimation.stack import MeasurementStack
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import Sines

from .conftest import NOISE


def _mirror_prone_terrain(speed: float = 0.2, start: float = 0.0) -> PairTruth:
    """Terrain 5 of the tuning script's training family (3.5–4.9 m waves, 40 s): with the paper's
    noise model the single filter locks onto the mirror image on most seeds."""
    profile = Sines.of([0.1407, 0.0971, 0.1345], [4.88, 3.484, 3.753], [3.63, 2.62, 0.01])
    return PlanarPair(profile, 1.0, 0.1).trajectory(np.arange(0.0, 40.0, 0.02), speed, start)


def _leading_wheel_errors(truth: PairTruth, wheel: int) -> tuple[list[float], list[float], int]:
    """RMS error [deg] of ``wheel`` (0 rear, 1 front) over 3 seeds with the paper's noise
    model: (one hypothesis, sign mixture, total splits of the mixture). The speeds are taken
    as equally scaled (``speed_scale_std=None``): on these small relative angles learning the
    scale costs the mixture 0.5 deg of leading-wheel RMS forward and 1.2 deg reversing
    (``scripts/speed_scale_cost.py --terrain mirror-prone``), which is not what these tests
    are about."""
    true = SensorNoise(math.radians(3.0), 0.1 * float(np.ptp(truth.v_front)))
    single, mixture = [], []
    splits = 0
    for seed in range(3):
        log = measure(truth, true, np.random.default_rng(seed))
        one = ContactEKF(1.0, true.scaled(1.5), sign_hypotheses=False, speed_scale_std=None)
        single.append(math.degrees(one.run(log).rms_error(log, 5.0)[wheel]))
        est = ContactEKF(1.0, true.scaled(1.5), speed_scale_std=None)
        mixture.append(math.degrees(est.run(log).rms_error(log, 5.0)[wheel]))
        splits += est.splits
    return single, mixture, splits


def test_sign_hypotheses_fix_mirror_locks() -> None:
    single, mixture, splits = _leading_wheel_errors(_mirror_prone_terrain(), wheel=1)
    assert splits > 0
    assert max(single) > 5.0  # the lock-in this test is about still happens without them
    assert max(mixture) < 2.0
    assert max(mixture) < 0.5 * max(single)


def test_reversing_splits_on_the_leading_rear_wheel() -> None:
    # Reversing, the rear wheel meets new ground and its relative angle carries the mirror
    # ambiguity; the mixture must protect it as it protects the front wheel going forward.
    single, mixture, splits = _leading_wheel_errors(_mirror_prone_terrain(-0.2, 8.0), wheel=0)
    assert splits > 0
    assert max(single) > 5.0
    assert max(mixture) < 2.0
    assert max(mixture) < 0.5 * max(single)


def test_both_hypotheses_weigh_the_same_measurements() -> None:
    # The weights compare likelihoods, which is only fair over the same rows: both components
    # must read the terrain memory at the same place even where their pitches differ
    # (reversing, the front wheel's lookup depends on the pitch). Driving back and forth
    # crosses the edge of the remembered ground, where one component could find a reading
    # that the other misses.
    profile = Sines.of([0.165, 0.055, 0.022], [6.0, 2.9, 1.6], [0.0, 1.0, 2.5])
    truth = PlanarPair(profile, 1.0, 0.1).trajectory(
        np.arange(0.0, 40.0, 0.02), lambda t: 0.6 * np.cos(2 * np.pi * t / 20)
    )
    noise = SensorNoise(math.radians(3.0), 0.002)
    log = measure(truth, noise, np.random.default_rng(0))
    est = ContactEKF(1.0, noise)
    rows: list[int] = []
    original = est._stack_rows

    def counting(stack: MeasurementStack, *args: object) -> None:
        original(stack, *args)  # type: ignore[arg-type]
        rows.append(len(stack))

    est._stack_rows = counting  # type: ignore[method-assign]
    est.reset()
    pairs = 0
    for m in log.measurements():
        rows.clear()
        est.step(m)
        if len(rows) == 2:
            pairs += 1
            assert rows[0] == rows[1], f"t={m.t}: {rows}"
    assert pairs > 100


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
        ({"chord_std": -1.0}, "chord_std"),
        ({"curvature_psd": "abc"}, "curvature_psd must be a number"),
        ({"split_delta": "0.5"}, "split_delta"),
    ],
)
def test_bad_mixture_settings_are_rejected(params: dict[str, float], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        ContactEKF(1.0, NOISE, **params)  # type: ignore[arg-type]


def test_a_stop_does_not_flip_the_leading_wheel() -> None:
    # Stopped, the estimated speed dithers about zero; the leading wheel (and the angle the
    # hypotheses were split on) must stay the front one, or the mixture merges halves that sit
    # on opposite sides of the front angle.
    from traction.estimation.ekf import _G2

    profile = Sines.of([0.1407, 0.0971, 0.1345], [4.88, 3.484, 3.753], [3.63, 2.62, 0.01])
    truth = PlanarPair(profile, 1.0, 0.1).trajectory(
        np.arange(0.0, 40.0, 0.02), lambda t: np.where((t > 15) & (t < 25), 0.0, 0.2)
    )
    true = SensorNoise(math.radians(3.0), 0.1 * float(np.ptp(truth.v_front)))
    log = measure(truth, true, np.random.default_rng(1))
    est = ContactEKF(1.0, true.scaled(1.5))
    est.reset()
    leads = []
    for m in log.measurements():
        est.step(m)
        leads.append(est._lead)
    assert set(leads) == {_G2}


def test_numpy_scalars_are_accepted_as_settings() -> None:
    ContactEKF(1.0, NOISE, curvature_psd=np.float32(1.5), split_delta=np.float64(0.6))


# The forced divergence overflows on the way to the check: numpy and scipy warn
# (overflow, ill-conditioned S) before NumericalError is raised. Those warnings
# are the point of the test, not noise from it.
@pytest.mark.filterwarnings("ignore::RuntimeWarning")
@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")
def test_a_diverging_filter_raises_a_numerical_error(planar_truth: PairTruth) -> None:
    from traction.errors import NumericalError

    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    with pytest.raises(NumericalError, match="diverged"):
        ContactEKF(1.0, NOISE, curvature_psd=1e300).run(log)


def test_a_split_preserves_the_moments_and_a_merge_takes_them() -> None:
    from traction.estimation.kalman import PropagatedEKF
    from traction.estimation.mixture import Hypothesis, merge, moments, normalise, split

    rng = np.random.default_rng(3)
    kf = PropagatedEKF(7, 3)
    root = rng.standard_normal((7, 7))
    kf.x, kf.P = rng.standard_normal((7, 1)), root @ root.T + 0.1 * np.eye(7)
    halves = split(Hypothesis(kf, math.log(0.3), None), 4, 0, 0.6)
    assert [math.exp(h.log_weight) for h in halves] == pytest.approx([0.15, 0.15])
    normalise(halves)
    x, P = moments(halves)
    np.testing.assert_allclose(x, kf.x[:, 0], atol=1e-12)
    np.testing.assert_allclose(P, kf.P, atol=1e-12)
    # The halves sit at ±0.6σ of the relative angle θ = γ2 − α, with (1 − 0.36)σ² each.
    sd = math.sqrt(kf.P[4, 4] + kf.P[0, 0] - 2.0 * kf.P[4, 0])
    theta = [float(h.kf.x[4, 0] - h.kf.x[0, 0]) for h in halves]
    base = float(kf.x[4, 0] - kf.x[0, 0])
    assert theta == pytest.approx([base + 0.6 * sd, base - 0.6 * sd])
    h = halves[0].kf.P
    assert h[4, 4] + h[0, 0] - 2.0 * h[4, 0] == pytest.approx(0.64 * sd**2)
    # Opposite signs of θ (or far apart) are not merged; the same side and close, merged into
    # the mixture's moments.
    assert len(merge(list(halves), 4, 0, 100.0)) == (1 if theta[0] * theta[1] > 0 else 2)
    for hh in halves:
        hh.kf.x[4, 0] = hh.kf.x[0, 0] + 0.5 + 1e-3 * hh.kf.x[4, 0]
    x, P = moments(halves)
    (one,) = merge(list(halves), 4, 0, 100.0)
    np.testing.assert_allclose(one.kf.x[:, 0], x)
    np.testing.assert_allclose(one.kf.P, P)
    assert one.log_weight == 0.0
    assert len(merge(list(halves), 4, 0, 1e-9)) == 2
