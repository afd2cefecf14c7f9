"""The simulated sensors on a fixed truth (no physics engine): noise levels in the scenario's
degrees turned into radians, the noise an estimator is told, spikes, dropouts, the stuck
encoder."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction.sim.sensors import FaultSpec, SensorModel, SensorSpec
from traction.sim.truth import Truth

"""SensorModel on its own: no PyBullet, a fixed truth, seeded noise."""


N = 4000


def _truth(t: float = 1.0) -> Truth:
    z3, z6 = np.zeros(3), np.zeros(6)
    return Truth(
        t=t,
        body_position=z3,
        body_velocity=z3,
        body_pitch=0.1,
        body_roll=-0.05,
        body_pitch_rate=0.2,
        body_roll_rate=-0.1,
        rocker_angles=np.array([0.01, -0.02]),
        bogie_angles=np.array([0.03, -0.04]),
        rocker_rates=np.zeros(2),
        bogie_rates=np.zeros(2),
        wheel_rates=np.full(6, 1.5),
        contact_angles=np.full(6, 0.2),
        normal_angles=z6,
        in_contact=np.ones(6, bool),
        wheel_velocity=np.zeros((6, 3)),
        slip=z6,
        normal_force=z6,
        traction_force=z6,
        torques=z6,
    )


def _errors(
    spec: SensorSpec, faults: FaultSpec | None = None, seed: int = 0
) -> dict[str, np.ndarray]:
    model = SensorModel(spec, faults or FaultSpec(), np.random.default_rng(seed))
    truth = _truth()
    ms = [model.measure(truth) for _ in range(N)]
    return {
        "pitch": np.array([m.body_pitch for m in ms]) - truth.body_pitch,
        "roll": np.array([m.body_roll for m in ms]) - truth.body_roll,
        "pitch_rate": np.array([m.body_pitch_rate for m in ms]) - truth.body_pitch_rate,
        "roll_rate": np.array([m.body_roll_rate for m in ms]) - truth.body_roll_rate,
        "rocker": np.array([m.rocker_angles for m in ms]) - truth.rocker_angles,
        "bogie": np.array([m.bogie_angles for m in ms]) - truth.bogie_angles,
        "wheel": np.array([m.wheel_rates for m in ms]) - truth.wheel_rates,
    }


def test_noise_levels_are_degrees_turned_into_radians_and_noise_reports_them() -> None:
    """SensorSpec's angle noise is in degrees (rate noise in deg/s), the wheel's in rad/s; the
    measurements carry that spread, each channel its own independent draw, and noise() tells
    an estimator the same standard deviations in radians."""
    spec = SensorSpec(pitch_noise=2.0, rate_noise=3.0, joint_noise=1.0, wheel_rate_noise=0.05)
    e = _errors(spec)
    for key, expected in (
        ("pitch", math.radians(2.0)),
        ("roll", math.radians(2.0)),
        ("pitch_rate", math.radians(3.0)),
        ("roll_rate", math.radians(3.0)),
        ("rocker", math.radians(1.0)),
        ("bogie", math.radians(1.0)),
        ("wheel", 0.05),
    ):
        assert np.std(e[key]) == pytest.approx(expected, rel=0.05), key
    # Independent draws per channel: no two channels share their noise.
    assert abs(np.corrcoef(e["pitch"], e["roll"])[0, 1]) < 0.1
    assert abs(np.corrcoef(e["rocker"][:, 0], e["bogie"][:, 0])[0, 1]) < 0.1
    noise = SensorModel(spec, FaultSpec(), np.random.default_rng(0)).noise(0.003)
    assert noise.pitch_std == pytest.approx(math.radians(2.0))
    assert noise.pitch_rate_std == pytest.approx(math.radians(3.0))
    assert noise.joint_std == pytest.approx(math.radians(1.0))
    assert noise.wheel_rate_std == pytest.approx(0.05)
    assert noise.slip_speed_std == 0.003


def test_noise_floors_and_no_gyro() -> None:
    """Noise-free sensors get the documented floors (0.01°, 0.01°/s, 1e-4 rad/s); without a
    gyro the estimator is told there is no rate, and the rates read NaN."""
    zero = SensorSpec(
        pitch_noise=0.0, rate_noise=0.0, joint_noise=0.0, wheel_rate_noise=0.0, gyro=False
    )
    model = SensorModel(zero, FaultSpec(), np.random.default_rng(0))
    noise = model.noise()
    assert noise.pitch_std == pytest.approx(math.radians(0.01))
    assert noise.joint_std == pytest.approx(math.radians(0.01))
    assert noise.wheel_rate_std == pytest.approx(1e-4)
    assert noise.pitch_rate_std is None
    m = model.measure(_truth())
    assert math.isnan(m.body_pitch_rate) and math.isnan(m.body_roll_rate)


def test_spikes_hit_at_their_rate_with_their_size_and_both_signs() -> None:
    """A spike is spike_size times the channel's own noise, either sign, with probability
    spike_rate per step and channel (pitch, pitch rate, one of the six wheels, one bogie)."""
    spec = SensorSpec(pitch_noise=0.1, rate_noise=0.2, joint_noise=0.05, wheel_rate_noise=0.01)
    rate, size = 0.1, 30.0
    e = _errors(spec, FaultSpec(spike_rate=rate, spike_size=size), seed=1)
    for key, std in (("pitch", math.radians(0.1)), ("pitch_rate", math.radians(0.2))):
        hit = np.abs(e[key]) > 0.5 * size * std
        assert hit.mean() == pytest.approx(rate, abs=0.02), key
        assert np.median(np.abs(e[key][hit])) == pytest.approx(size * std, rel=0.1), key
        assert 0.3 < (e[key][hit] > 0).mean() < 0.7, key  # both signs
    wheel_hits = np.abs(e["wheel"]) > 0.5 * size * 0.01
    assert wheel_hits.sum(axis=1).max() == 1  # one wheel at a time
    assert wheel_hits.any(axis=1).mean() == pytest.approx(rate, abs=0.02)
    assert np.all(wheel_hits.sum(axis=0) > 0.1 * rate * N)  # every wheel, the sixth too
    bogie_hits = np.abs(e["bogie"]) > 0.5 * size * math.radians(0.05)
    assert bogie_hits.any(axis=1).mean() == pytest.approx(rate, abs=0.02)
    assert np.all(bogie_hits.sum(axis=0) > 0)
    assert not np.any(np.abs(e["rocker"]) > 0.5 * size * math.radians(0.05))  # never rockers


def test_a_dropout_blanks_every_channel_and_the_oracle_is_optional() -> None:
    model = SensorModel(
        SensorSpec(), FaultSpec(dropout_rate=0.5), np.random.default_rng(2), oracle=False
    )
    ms = [model.measure(_truth()) for _ in range(200)]
    dropped = [m for m in ms if math.isnan(m.body_pitch)]
    assert 60 < len(dropped) < 140
    for m in dropped:
        for v in (m.body_pitch_rate, m.body_roll, m.body_roll_rate):
            assert math.isnan(v)
        for a in (m.rocker_angles, m.bogie_angles, m.wheel_rates):
            assert np.all(np.isnan(a))
    assert all(m.truth_contact_angles is None for m in ms)
    kept = [m for m in ms if not math.isnan(m.body_pitch)]
    assert all(np.all(np.isfinite(m.rocker_angles)) for m in kept)


def test_the_stuck_encoder_freezes_from_stuck_after_and_reset_forgets_it() -> None:
    faults = FaultSpec(stuck_encoder=4, stuck_after=0.5)
    model = SensorModel(SensorSpec(), faults, np.random.default_rng(3))
    before = [model.measure(_truth(0.4)).wheel_rates for _ in range(3)]
    assert len({float(w[4]) for w in before}) == 3  # still live
    at = model.measure(_truth(0.5)).wheel_rates
    later = [model.measure(_truth(0.6)).wheel_rates for _ in range(5)]
    assert {float(w[4]) for w in later} == {float(at[4])}  # frozen from stuck_after on
    assert len({float(w[3]) for w in later}) == 5  # its neighbours live
    assert len({float(w[5]) for w in later}) == 5
    model.reset()
    again = model.measure(_truth(0.6)).wheel_rates
    assert float(again[4]) != float(at[4])  # frozen anew, at a fresh reading


@pytest.mark.parametrize(
    "fields",
    [
        {"dropout_rate": "0.1"},
        {"spike_rate": 1.0},
        {"spike_size": "20"},
        {"stuck_after": "1"},
        {"stuck_after": math.inf},
    ],
)
def test_a_fault_that_is_no_number_is_a_config_error(fields: dict[str, object]) -> None:
    """Called directly (a scenario file's loader checks types first), a string raised
    TypeError from a comparison."""
    from traction.errors import ConfigError

    with pytest.raises(ConfigError, match="faults\\."):
        FaultSpec(**fields)  # type: ignore[arg-type]
