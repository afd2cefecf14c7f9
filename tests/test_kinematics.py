"""The closed-form contact-angle kinematics: exactness, special cases, sign, reversing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from traction.errors import ConfigError
from traction.estimation.kinematic import LineFit, _line, _sum
from traction.estimation.kinematics import (
    KinematicStatus,
    KinematicTolerances,
    closed_form_jacobian,
    contact_angles,
    contact_angles_acos,
    solve_pair,
)
from traction.sim.planar import PlanarPair
from traction.sim.profiles import Sines


def _pair_velocities(
    gamma_rear: float, gamma_front: float, pitch: float, v_rear: float, l: float
) -> tuple[float, float]:
    """Exact front speed and pitch rate for given angles (Eqs. 1-2)."""
    v_front = v_rear * math.cos(gamma_rear - pitch) / math.cos(gamma_front - pitch)
    rate = (v_front * math.sin(gamma_front - pitch) - v_rear * math.sin(gamma_rear - pitch)) / l
    return v_front, rate


angles = st.floats(-1.2, 1.2)


@given(
    pitch=st.floats(-0.6, 0.6),
    theta=st.floats(-1.2, 1.2).filter(lambda v: abs(v) > 1e-3),
    beta=st.floats(-1.2, 1.2).filter(lambda v: abs(v) > 1e-3),
    v_rear=st.floats(0.01, 2.0) | st.floats(-2.0, -0.01),
    l=st.floats(0.05, 3.0),
)
def test_closed_form_inverts_the_kinematics(
    pitch: float, theta: float, beta: float, v_rear: float, l: float
) -> None:
    gamma_front, gamma_rear = pitch + theta, pitch - beta
    if abs(theta + beta) < 1e-3:  # equal angles: α̇ = 0 and b = 1, not solvable
        return
    v_front, rate = _pair_velocities(gamma_rear, gamma_front, pitch, v_rear, l)
    sol = contact_angles(pitch, rate, v_rear, v_front, l)
    assert sol.status == KinematicStatus.SOLVED
    assert sol.gamma_rear == pytest.approx(gamma_rear, abs=1e-7)
    assert sol.gamma_front == pytest.approx(gamma_front, abs=1e-7)


def _random_terrain(data: st.DataObject) -> Sines:
    n = data.draw(st.integers(1, 3))
    amps = [data.draw(st.floats(0.005, 0.08)) for _ in range(n)]
    lams = [data.draw(st.floats(1.0, 8.0)) for _ in range(n)]
    phases = [data.draw(st.floats(0.0, 2 * math.pi)) for _ in range(n)]
    return Sines.of(amps, lams, phases)


@settings(max_examples=20, deadline=None)
@given(
    data=st.data(),
    radius=st.sampled_from([0.0, 0.05, 0.15]),
    speed=st.sampled_from([0.2, -0.2, 0.05]),
)
def test_recovers_planar_truth_wherever_solved(
    data: st.DataObject, radius: float, speed: float
) -> None:
    """Property: on random smooth terrains, forward or reversing, r >= 0, exact data are inverted
    to 1e-6 rad wherever the closed form says it solved."""
    profile = _random_terrain(data)
    l = data.draw(st.floats(0.3, 1.5))
    # A terrain whose every wavelength fits the wheelbase a whole number of times puts both
    # wheels on the same slope at every instant: the equal-angles case throughout (the
    # paper's Fig. 3c), which the test below covers; near it most samples are. (Hypothesis
    # drew l = λ = 1.0 in session 32.)
    assume(
        not all(
            abs(l / lam - round(l / lam)) < 0.05 and round(l / lam) >= 1
            for lam in (c.wavelength for c in profile.components)
        )
    )
    pair = PlanarPair(profile, wheelbase=l, wheel_radius=radius)
    t = np.linspace(0.0, 8.0, 81)
    truth = pair.trajectory(t, speed, u0=3.0)
    sol = contact_angles(truth.pitch, truth.pitch_rate, truth.v_rear, truth.v_front, l)
    ok = sol.solved
    # Exact data are never inconsistent; what is not solved is the equal-angles case (for
    # instance a terrain periodic with the wheelbase, the paper's Fig. 3c).
    assert set(sol.status[~ok].tolist()) <= {KinematicStatus.EQUAL_ANGLES}
    assert ok.mean() > 0.9  # (and the check below is not vacuous)
    np.testing.assert_allclose(sol.gamma_rear[ok], truth.gamma_rear[ok], atol=1e-6)
    np.testing.assert_allclose(sol.gamma_front[ok], truth.gamma_front[ok], atol=1e-6)


def test_typical_terrain_is_almost_always_solved() -> None:
    pair = PlanarPair(Sines.of([0.1, 0.03], [5.0, 1.7]), wheelbase=0.8, wheel_radius=0.1)
    truth = pair.trajectory(np.linspace(0.0, 30.0, 301), 0.2)
    sol = contact_angles(truth.pitch, truth.pitch_rate, truth.v_rear, truth.v_front, 0.8)
    assert sol.solved.mean() > 0.99


def test_acos_form_loses_the_sign_on_a_crest() -> None:
    """Over a crest the front contact lies below the body axis (θ < 0): the printed acos form
    returns |θ| instead, the signed form the true angle."""
    pitch, l, v_rear = 0.1, 1.0, 0.2
    gamma_rear, gamma_front = 0.35, -0.15  # rear still climbing, front already descending
    v_front, rate = _pair_velocities(gamma_rear, gamma_front, pitch, v_rear, l)
    assert gamma_front - pitch < 0 and pitch - gamma_rear < 0
    sol = contact_angles(pitch, rate, v_rear, v_front, l)
    assert sol.gamma_front == pytest.approx(gamma_front, abs=1e-9)
    assert sol.gamma_rear == pytest.approx(gamma_rear, abs=1e-9)
    acos_rear, acos_front = contact_angles_acos(pitch, rate, v_rear, v_front, l)
    # acos ∈ [0, π]: the printed form can only return θ >= 0 and β >= 0, the truth has both < 0.
    assert acos_front - pitch >= 0 and pitch - acos_rear >= 0
    assert abs(acos_front - gamma_front) > math.radians(10)
    assert abs(acos_rear - gamma_rear) > math.radians(10)


def test_acos_form_loses_the_sign_in_a_dip_on_real_terrain() -> None:
    profile = Sines.of([0.15], [4.0])
    pair = PlanarPair(profile, wheelbase=1.0, wheel_radius=0.1)
    truth = pair.trajectory(np.linspace(0, 20, 401), 0.2)
    _, acos_front = contact_angles_acos(
        truth.pitch, truth.pitch_rate, truth.v_rear, truth.v_front, 1.0
    )
    signed = contact_angles(truth.pitch, truth.pitch_rate, truth.v_rear, truth.v_front, 1.0)
    ok = signed.solved
    assert np.max(np.abs(signed.gamma_front[ok] - truth.gamma_front[ok])) < 1e-8
    err = np.nanmax(np.abs(acos_front - truth.gamma_front))
    assert err > math.radians(10)


def test_reversing_gives_the_same_angles() -> None:
    pitch, l = -0.05, 0.7
    gamma_rear, gamma_front = 0.1, -0.2
    v_front, rate = _pair_velocities(gamma_rear, gamma_front, pitch, 0.3, l)
    fwd = contact_angles(pitch, rate, 0.3, v_front, l)
    rev = contact_angles(pitch, -rate, -0.3, -v_front, l)
    assert rev.status == KinematicStatus.SOLVED
    assert rev.gamma_rear == pytest.approx(fwd.gamma_rear, abs=1e-12)
    assert rev.gamma_front == pytest.approx(fwd.gamma_front, abs=1e-12)


def test_stationary() -> None:
    sol = contact_angles(0.1, 0.0, 0.0, 0.0, 1.0)
    assert sol.status == KinematicStatus.STATIONARY
    assert np.isnan(sol.gamma_rear) and np.isnan(sol.gamma_front)


@pytest.mark.parametrize("direction", [1.0, -1.0])
def test_pivot_about_the_rear_wheel_matches_eq_10(direction: float) -> None:
    """Front wheel against a vertical face, rear stopped: γ2 = α + (π/2) sgn(α̇)."""
    l, pitch, rate = 0.5, 0.2, 0.3 * direction
    v_front = l * abs(rate)  # climbing the face at the rate the pitch allows
    sol = contact_angles(pitch, rate, 0.0, v_front, l)
    assert sol.status == KinematicStatus.PIVOT
    assert sol.gamma_front == pytest.approx(pitch + 0.5 * math.pi * np.sign(rate))
    assert np.isnan(sol.gamma_rear)


def test_pivot_about_the_front_wheel() -> None:
    l, pitch, rate = 0.5, 0.2, -0.4
    sol = contact_angles(pitch, rate, l * abs(rate), 0.0, l)
    assert sol.status == KinematicStatus.PIVOT
    assert sol.gamma_rear == pytest.approx(pitch + 0.5 * math.pi)  # sin β = l α̇ / v1 = −1
    assert np.isnan(sol.gamma_front)


def test_pivot_with_inconsistent_speed_is_flagged() -> None:
    sol = contact_angles(0.2, 0.3, 0.0, 0.5, 0.5)  # |v2| != l |α̇|
    assert sol.status == KinematicStatus.INCONSISTENT


@pytest.mark.parametrize("pitch", [0.0, 0.3])
def test_equal_angles(pitch: float) -> None:
    """Flat ground or a straight incline: α̇ = 0 and v2 = v1, only γ1 = γ2 is known."""
    sol = contact_angles(pitch, 0.0, 0.2, 0.2, 1.0)
    assert sol.status == KinematicStatus.EQUAL_ANGLES
    assert np.isnan(sol.gamma_rear) and np.isnan(sol.gamma_front)


def test_inconsistent_measurements() -> None:
    # α̇ = 0 but v2 ≠ v1: no rigid motion has these readings.
    assert contact_angles(0.0, 0.0, 0.2, 0.3, 1.0).status == KinematicStatus.INCONSISTENT
    # |sin θ| > 1: the pitch rate is far too large for the speeds.
    assert contact_angles(0.0, 5.0, 0.2, 0.2, 1.0).status == KinematicStatus.INCONSISTENT
    # Wheels moving in opposite directions.
    assert contact_angles(0.0, 0.1, 0.2, -0.2, 1.0).status == KinematicStatus.INCONSISTENT
    # NaN input.
    assert contact_angles(math.nan, 0.1, 0.2, 0.2, 1.0).status == KinematicStatus.INCONSISTENT


def test_vectorised_statuses_and_shapes() -> None:
    pitch = np.array([0.0, 0.0, 0.0, 0.2])
    rate = np.array([0.0, 0.0, 0.0, 0.3])
    v1 = np.array([0.0, 0.2, 0.2, 0.0])
    v2 = np.array([0.0, 0.2, 0.3, 0.15])
    sol = contact_angles(pitch, rate, v1, v2, 0.5)
    assert sol.gamma_rear.shape == (4,)
    assert [KinematicStatus(s) for s in sol.status] == [
        KinematicStatus.STATIONARY,
        KinematicStatus.EQUAL_ANGLES,
        KinematicStatus.INCONSISTENT,
        KinematicStatus.PIVOT,
    ]


def test_scalar_twin_agrees_with_the_vectorised_form() -> None:
    rng = np.random.default_rng(7)
    n = 3000
    pitch = rng.normal(0, 0.3, n)
    rate = rng.normal(0, 0.2, n) * (rng.random(n) > 0.1)
    v1 = rng.normal(0.1, 0.2, n) * (rng.random(n) > 0.05)
    v2 = v1 * rng.normal(1, 0.1, n) * (rng.random(n) > 0.05)
    # add exact pivots and equal angles
    v1[:20], v2[:20], rate[:20] = 0.0, 0.5 * np.abs(rate[:20]) + 0.1, 0.0
    rate[:20] = v2[:20] / 0.5
    rate[20:40], v2[20:40] = 0.0, v1[20:40]
    tol = KinematicTolerances()
    sol = contact_angles(pitch, rate, v1, v2, 0.5, tol)
    for i in range(n):
        g1, g2, status = solve_pair(pitch[i], rate[i], v1[i], v2[i], 0.5, tol)
        assert status == sol.status[i], i
        np.testing.assert_allclose([g1, g2], [sol.gamma_rear[i], sol.gamma_front[i]], atol=1e-12)
    assert {int(s) for s in sol.status} >= {0, 2, 3, 4}


def test_jacobian_matches_finite_differences() -> None:
    rng = np.random.default_rng(3)
    for _ in range(50):
        pitch = rng.uniform(-0.4, 0.4)
        g1, g2 = pitch + rng.uniform(-0.5, 0.5), pitch + rng.uniform(-0.5, 0.5)
        v1 = rng.choice([-1, 1]) * rng.uniform(0.05, 1.0)
        l = rng.uniform(0.2, 2.0)
        v2, rate = _pair_velocities(g1, g2, pitch, v1, l)
        if abs(g1 - g2) < 0.05:
            continue
        x0 = np.array([pitch, rate, v1, v2])
        jac = closed_form_jacobian(*x0, l)
        num = np.empty((2, 4))
        for j in range(4):
            h = 1e-7 * max(1.0, abs(x0[j]))
            xp, xm = x0.copy(), x0.copy()
            xp[j] += h
            xm[j] -= h
            sp = contact_angles(*xp, l)
            sm = contact_angles(*xm, l)
            num[0, j] = (sp.gamma_rear - sm.gamma_rear) / (2 * h)
            num[1, j] = (sp.gamma_front - sm.gamma_front) / (2 * h)
        np.testing.assert_allclose(jac, num, rtol=1e-5, atol=1e-5)


def test_bad_wheelbase_and_tolerances() -> None:
    with pytest.raises(ConfigError, match="wheelbase"):
        contact_angles(0.0, 0.1, 0.2, 0.2, 0.0)
    with pytest.raises(ConfigError, match="tolerance speed"):
        KinematicTolerances(speed=-1.0)


def test_line_fit_recovers_a_line_and_reports_its_span() -> None:
    fit = LineFit(window=0.2, pitch_std=0.01)
    assert fit.fit() is None and fit.span() == 0.0
    for k in range(20):  # 50 Hz for 0.38 s: the window keeps the last 0.2 s (11 samples)
        fit.add(0.02 * k, 0.3 + 0.5 * 0.02 * k)
    value, rate, value_std, rate_std = fit.fit()  # type: ignore[misc]
    assert value == pytest.approx(0.3 + 0.5 * 0.38) and rate == pytest.approx(0.5)
    assert fit.span() == pytest.approx(0.2)
    # Least squares over 11 samples 0.02 s apart: σ_rate = σ / sqrt(Σ (t − t̄)²).
    t = 0.02 * np.arange(11)
    assert rate_std == pytest.approx(0.01 / math.sqrt(np.sum((t - t.mean()) ** 2)))
    assert value_std > 0.01 / math.sqrt(11)  # extrapolated to the newest sample
    fit.clear()
    assert fit.span() == 0.0


def test_line_fit_predicts_a_sample_and_removes_the_one_outlier() -> None:
    fit = LineFit(window=1.0, pitch_std=0.01)
    for k in range(6):
        fit.add(0.1 * k, 0.5 * 0.1 * k + (0.3 if k == 2 else 0.0))
    assert not fit.remove_outlier(100.0)  # 30 sigma off: not past 100
    assert fit.remove_outlier(5.0) and len(fit) == 5
    assert not fit.remove_outlier(5.0)  # the rest lie on the line
    value, spread = fit.predict(0.6)  # type: ignore[misc]
    assert value == pytest.approx(0.3)
    # Exact samples: the spread is the noise, widened by the line's own error at t = 0.6 s.
    t = 0.1 * np.array([0, 1, 3, 4, 5])
    expected = 0.01 * math.sqrt(1 + 1 / 5 + (0.6 - t.mean()) ** 2 / np.sum((t - t.mean()) ** 2))
    assert spread == pytest.approx(expected)


@settings(max_examples=300, deadline=None)
@given(
    st.lists(
        st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_subnormal=False),
        min_size=1,
        max_size=300,
    )
)
def test_the_scalar_sum_adds_in_numpys_order(values: list[float]) -> None:
    # The line fit runs in scalars for speed; it must give numpy's numbers exactly, so that
    # its results do not depend on which of the two computed them.
    assert _sum(values) == float(np.sum(np.array(values)))


def test_the_line_fit_agrees_with_numpy_least_squares() -> None:
    rng = np.random.default_rng(3)
    for n in (3, 7, 8, 11, 40, 200):
        t = np.sort(rng.uniform(0.0, 2.0, n))
        y = rng.normal(size=n)
        value, slope, tm, sxx = _line(list(t - t[-1]), list(y))  # type: ignore[misc]
        want_slope, want_value = np.polyfit(t - t[-1], y, 1)
        assert slope == pytest.approx(want_slope, rel=1e-9)
        assert value == pytest.approx(want_value, rel=1e-9, abs=1e-12)
        assert tm == pytest.approx(float(np.mean(t - t[-1])))
        assert sxx == pytest.approx(float(np.sum((t - t.mean()) ** 2)))
    assert _line([1.0, 1.0, 1.0], [0.0, 1.0, 2.0]) is None  # the times do not spread


@pytest.mark.parametrize(
    ("rate", "v_rear", "v_front", "rear", "front"),
    [
        # Front wheel stopped, rear driving: sin(γ1 − α) = −l α̇ / v1.
        (-0.4, 0.2, 0.0, 0.2 + 0.5 * math.pi, math.nan),
        (0.4, 0.2, 0.0, 0.2 - 0.5 * math.pi, math.nan),
        # Reversing: rear stopped, front backing down: sin(γ2 − α) = l α̇ / v2.
        (0.3, 0.0, -0.15, math.nan, 0.2 - 0.5 * math.pi),
        (-0.3, 0.0, -0.15, math.nan, 0.2 + 0.5 * math.pi),
        # Rear wheel reversing into a face, front stopped.
        (0.4, -0.2, 0.0, 0.2 + 0.5 * math.pi, math.nan),
    ],
)
def test_pivots_both_ways_in_both_forms(
    rate: float, v_rear: float, v_front: float, rear: float, front: float
) -> None:
    # The scalar twin was only checked on rear-stopped pivots driving forward.
    l, pitch = 0.5, 0.2
    sol = contact_angles(pitch, rate, v_rear, v_front, l)
    g1, g2, status = solve_pair(pitch, rate, v_rear, v_front, l, KinematicTolerances())
    assert sol.status == status == KinematicStatus.PIVOT
    np.testing.assert_allclose([sol.gamma_rear, sol.gamma_front], [rear, front], atol=1e-12)
    np.testing.assert_allclose([g1, g2], [rear, front], atol=1e-12)
    # Eq. (2) holds with the pivot angle: l α̇ = v2 sin(γ2 − α) − v1 sin(γ1 − α).
    moving = (0.0 if math.isnan(front) else v_front * math.sin(front - pitch)) - (
        0.0 if math.isnan(rear) else v_rear * math.sin(rear - pitch)
    )
    assert moving == pytest.approx(l * rate)


def test_a_sine_just_past_its_tolerance_is_inconsistent_in_both_forms() -> None:
    # |sin θ| = 1 + δ: clipped up to the tolerance, inconsistent past it (both forms).
    tol = KinematicTolerances(sine=1e-6)
    l, v1, v2 = 1.0, 0.2, 0.25
    for overshoot, expected in (
        (5e-7, KinematicStatus.SOLVED),
        (5e-6, KinematicStatus.INCONSISTENT),
    ):
        # s = (p² + v2² − v1²) / (2 p v2) = 1 + δ: p² − 2 v2 (1 + δ) p + (v2² − v1²) = 0.
        k = 1.0 + overshoot
        p = v2 * k - math.sqrt((v2 * k) ** 2 - (v2**2 - v1**2))
        sol = contact_angles(0.1, p / l, v1, v2, l, tol)
        _, _, status = solve_pair(0.1, p / l, v1, v2, l, tol)
        assert sol.status == status == expected, overshoot


def test_the_printed_acos_form_agrees_where_both_relative_angles_are_positive() -> None:
    # Its fault is only the sign: with θ = γ2 − α > 0 and β = α − γ1 > 0 it is right.
    l, v1, pitch = 1.0, 0.2, 0.05
    theta, beta = 0.3, 0.2
    g1, g2 = pitch - beta, pitch + theta
    v2 = v1 * math.cos(g1 - pitch) / math.cos(g2 - pitch)  # Eq. (1)
    rate = (v2 * math.sin(g2 - pitch) - v1 * math.sin(g1 - pitch)) / l  # Eq. (2)
    rear, front = contact_angles_acos(pitch, rate, v1, v2, l)
    np.testing.assert_allclose([rear, front], [g1, g2], atol=1e-9)
    signed = contact_angles(pitch, rate, v1, v2, l)
    np.testing.assert_allclose([signed.gamma_rear, signed.gamma_front], [g1, g2], atol=1e-9)
