"""Exact planar ground truth: rigidity, derivatives, offset curve, noise, profiles."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction.errors import ConfigError
from traction.estimation import SensorNoise
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import (
    Bumps,
    FlatProfile,
    FractalProfile,
    RampProfile,
    Sines,
    StepProfile,
)


def test_wheel_centres_stay_one_wheelbase_apart(planar_truth: PairTruth) -> None:
    d = planar_truth.front_centre - planar_truth.rear_centre
    np.testing.assert_allclose(np.hypot(d[:, 0], d[:, 1]), 1.0, atol=1e-10)


def test_equations_1_and_2_hold(planar_truth: PairTruth) -> None:
    tr = planar_truth
    eq1 = tr.v_rear * np.cos(tr.gamma_rear - tr.pitch) - tr.v_front * np.cos(
        tr.gamma_front - tr.pitch
    )
    eq2 = (
        tr.v_front * np.sin(tr.gamma_front - tr.pitch)
        - tr.v_rear * np.sin(tr.gamma_rear - tr.pitch)
        - 1.0 * tr.pitch_rate
    )
    assert np.max(np.abs(eq1)) < 1e-10
    assert np.max(np.abs(eq2)) < 1e-10


def test_rates_match_finite_differences(planar_truth: PairTruth) -> None:
    tr = planar_truth
    dt = tr.t[1] - tr.t[0]
    num_rate = np.gradient(tr.pitch, dt)
    np.testing.assert_allclose(tr.pitch_rate[2:-2], num_rate[2:-2], atol=2e-4)
    # centre speeds: |dc/dt| along the path
    for c, v in ((tr.rear_centre, tr.v_rear), (tr.front_centre, tr.v_front)):
        vel = np.gradient(c, dt, axis=0)
        np.testing.assert_allclose(np.hypot(*vel.T)[2:-2], v[2:-2], rtol=1e-3)


def test_centres_sit_one_radius_off_the_ground(planar_truth: PairTruth) -> None:
    profile = Sines.of([0.165, 0.055, 0.022], [6.0, 2.9, 1.6], [0.0, 1.0, 2.5])
    u = planar_truth.u_rear
    ground = np.stack([u, profile.height(u)], axis=1)
    np.testing.assert_allclose(
        np.linalg.norm(planar_truth.rear_centre - ground, axis=1), 0.1, atol=1e-12
    )
    # and the contact angle is the path's tangent angle
    dt = planar_truth.t[1] - planar_truth.t[0]
    vel = np.gradient(planar_truth.rear_centre, dt, axis=0)
    tangent = np.arctan2(vel[:, 1], vel[:, 0])
    np.testing.assert_allclose(tangent[2:-2], planar_truth.gamma_rear[2:-2], atol=1e-4)


def test_reversing_retraces_the_path() -> None:
    pair = PlanarPair(Sines.of([0.1], [3.0]), 0.8, 0.05)
    t = np.linspace(0, 10, 201)
    fwd = pair.trajectory(t, 0.2, u0=0.0)
    back = pair.trajectory(t, -0.2, u0=float(fwd.u_rear[-1]))
    np.testing.assert_allclose(back.u_rear[::-1], fwd.u_rear, atol=1e-8)
    np.testing.assert_allclose(back.pitch_rate[::-1], -fwd.pitch_rate, atol=1e-8)
    assert np.all(back.v_front < 0)


def test_too_sharp_terrain_for_the_wheel_is_rejected() -> None:
    pair = PlanarPair(Sines.of([0.2], [0.5]), 1.0, 0.3)
    with pytest.raises(ConfigError, match="too sharply curved"):
        pair.trajectory(np.linspace(0, 2, 11), 0.2)


def test_measure_is_seeded_and_adds_the_requested_noise(planar_truth: PairTruth) -> None:
    noise = SensorNoise(0.05, 0.01, pitch_rate_std=0.02)
    a = measure(planar_truth, noise, np.random.default_rng(1))
    b = measure(planar_truth, noise, np.random.default_rng(1))
    np.testing.assert_array_equal(a.pitch, b.pitch)
    assert np.std(a.pitch - planar_truth.pitch) == pytest.approx(0.05, rel=0.1)
    assert np.std(a.v_rear - planar_truth.v_rear) == pytest.approx(0.01, rel=0.1)
    assert a.pitch_rate is not None
    slipped = measure(planar_truth, noise, np.random.default_rng(1), slip_rear=0.2)
    ratio = np.mean(slipped.v_rear) / np.mean(planar_truth.v_rear)
    assert ratio == pytest.approx(1 / 0.8, rel=0.02)
    no_rate = measure(planar_truth, SensorNoise(0.05, 0.01), np.random.default_rng(1))
    assert no_rate.pitch_rate is None


@pytest.mark.parametrize(
    "profile",
    [
        FlatProfile(0.3),
        RampProfile(math.radians(20), start=1.0, blend=0.2),
        RampProfile(math.radians(15), start=0.5, blend=0.3, length=1.0),
        Sines.of([0.1, 0.02], [3.0, 1.1], [0.3, 1.0], start=0.5, fade=1.0),
        Bumps((1.0, 2.5), (0.1, -0.05), (0.6, 0.8)),
        FractalProfile.generate(np.random.default_rng(3), slope_rms=0.15),
    ],
    ids=["flat", "ramp", "ramp-plateau", "sines-fade", "bumps", "fractal"],
)
def test_profile_derivatives_are_exact(profile: object) -> None:
    x = np.linspace(-1.0, 4.0, 2001) + 1.234e-4  # off the pieces' boundaries (y'' may jump)
    _, d1, d2 = profile.derivatives(x)  # type: ignore[attr-defined]
    h = 1e-6
    yp, d1p, _ = profile.derivatives(x + h)  # type: ignore[attr-defined]
    ym, d1m, _ = profile.derivatives(x - h)  # type: ignore[attr-defined]
    np.testing.assert_allclose((yp - ym) / (2 * h), d1, atol=1e-6)
    np.testing.assert_allclose((d1p - d1m) / (2 * h), d2, atol=1e-4)


def test_ramp_reaches_its_incline_and_fractal_its_slope() -> None:
    ramp = RampProfile(math.radians(20), start=1.0, blend=0.2)
    assert ramp.angle(5.0) == pytest.approx(math.radians(20))
    assert ramp.angle(0.5) == 0.0
    fractal = FractalProfile.generate(np.random.default_rng(0), slope_rms=0.2, fade=0.0)
    x = np.linspace(0, 200, 200001)
    assert np.sqrt(np.mean(fractal.slope(x) ** 2)) == pytest.approx(0.2, rel=0.1)


@pytest.mark.parametrize(
    ("build", "match"),
    [
        (lambda: RampProfile(2.0), "incline"),
        (lambda: RampProfile(0.2, blend=-1.0), "blend"),
        (lambda: Sines.of([0.1], [0.0]), "wavelength"),
        (lambda: Sines.of([math.nan], [1.0]), "finite"),
        (lambda: Bumps((1.0,), (0.1,), (-0.5,)), "widths"),
        (lambda: PlanarPair(FlatProfile(), wheelbase=0.0), "wheelbase"),
        (lambda: PlanarPair(FlatProfile(), wheelbase=1.0, wheel_radius=-0.1), "wheel_radius"),
    ],
)
def test_bad_parameters(build: object, match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        build()  # type: ignore[operator]


@pytest.mark.parametrize(
    ("profile", "radius", "match"),
    [
        # Accepted before, as a ground truth whose rear centre jumped 33 mm in one sample
        # while the wheel cut 6 mm into the ground (a review's case).
        (RampProfile(math.radians(20), start=2.0, blend=0.0), 0.1, "corner with no rounding"),
        (
            RampProfile(math.radians(20), start=2.0, blend=0.0, length=0.5),
            0.1,
            "corner with no rounding",
        ),
        (StepProfile(0.05, at=2.0), 0.0, "vertical face"),  # a raw brentq ValueError before
        (StepProfile(0.05, at=2.0), 0.1, "vertical face"),
        # Too tight a blend: the ODE used to fail first, with the solver's message.
        (RampProfile(math.radians(20), start=2.0, blend=0.02), 0.1, "too sharply curved"),
    ],
)
def test_a_terrain_the_wheels_cannot_follow_is_refused_before_integrating(
    profile: object, radius: float, match: str
) -> None:
    pair = PlanarPair(profile, wheelbase=1.0, wheel_radius=radius)  # type: ignore[arg-type]
    with pytest.raises(ConfigError, match=match):
        pair.trajectory(np.linspace(0.0, 20.0, 2001), 0.25)


def test_a_point_wheel_follows_a_sharp_ramp_corner() -> None:
    ramp = RampProfile(math.radians(20), start=2.0, blend=0.0)
    truth = PlanarPair(ramp, wheelbase=1.0, wheel_radius=0.0).trajectory(
        np.linspace(0.0, 20.0, 2001), 0.25
    )
    steps = np.hypot(*np.diff(truth.rear_centre, axis=0).T)
    assert float(steps.max()) < 0.25 * 0.01 * 1.01  # no jump: at most v·dt
