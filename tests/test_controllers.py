"""Contract test over every registered controller, and the traction-qp fallback."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction.control import CONTROLLERS, make_controller
from traction.errors import ConfigError
from traction.estimation import EstimateStatus, RoverEstimate, RoverMeasurement
from traction.rover import RockerBogie

ROVER = RockerBogie.preset("fsrl-microrover")


def _measurement(t: float, rng: np.random.Generator, nan: bool = False) -> RoverMeasurement:
    m = RoverMeasurement(
        t=t,
        body_pitch=0.1 + 0.01 * rng.standard_normal(),
        body_pitch_rate=0.01 * rng.standard_normal(),
        rocker_angles=np.array([0.02, -0.02]),
        bogie_angles=np.array([0.01, 0.01]),
        wheel_rates=1.2 + 0.05 * rng.standard_normal(6),
    )
    if nan:
        m = RoverMeasurement(
            t, math.nan, math.nan, np.full(2, math.nan), np.full(2, math.nan), np.full(6, math.nan)
        )
    return m


def _estimate(angles: np.ndarray) -> RoverEstimate:
    return RoverEstimate(angles, np.full(6, 0.01), (EstimateStatus.OK,) * 6)


@pytest.mark.parametrize("name", CONTROLLERS.names())
def test_contract(name: str) -> None:
    """Same inputs → identical torques; NaN inputs → finite torques; shape (6,), saturated."""
    runs = []
    for _ in range(2):
        controller = make_controller(name, ROVER, 0.02)
        rng = np.random.default_rng(0)
        out = []
        for k in range(30):
            m = _measurement(0.02 * k, rng, nan=(k == 10))
            angles = np.full(6, 0.1) + 0.02 * rng.standard_normal(6)
            out.append(controller.step(m, _estimate(angles), 0.05).torques)
        runs.append(np.array(out))
    np.testing.assert_array_equal(runs[0], runs[1])
    assert runs[0].shape == (30, 6)
    assert np.all(np.isfinite(runs[0]))
    assert np.all(np.abs(runs[0]) <= ROVER.motor_torque_limit + 1e-12)


def test_traction_qp_uses_a_flagged_fallback_when_no_distribution_holds() -> None:
    controller = make_controller("traction-qp", ROVER, 0.02)
    rng = np.random.default_rng(1)
    # All wheels on an 80° slope: holding on needs more torque than the motors have.
    angles = np.full(6, 1.4)
    cmd = controller.step(_measurement(0.0, rng), _estimate(angles), 0.05)
    assert not all(cmd.qp_found)
    assert cmd.fallback
    assert all(s for s in cmd.qp_status)
    assert np.all(np.isfinite(cmd.torques))


def test_traction_qp_distributes_by_normal_force_on_a_slope() -> None:
    """On a uniform 20° slope at constant speed the optimal tractions are proportional to the
    normal forces, so the wheels carrying more load get more torque."""
    controller = make_controller("traction-qp", ROVER, 0.02)
    pitch = math.radians(20)
    m = RoverMeasurement(0.0, pitch, 0.0, np.zeros(2), np.zeros(2), np.full(6, 0.05 / 0.035))
    cmd = controller.step(m, _estimate(np.full(6, pitch)), 0.05)
    assert all(cmd.qp_found)
    assert cmd.max_ratio[0] == pytest.approx(math.tan(pitch), rel=0.05)
    left = cmd.torques[:3]
    assert left[0] > left[2]  # the rear wheel carries the most load on a climb


def test_traction_qp_holds_the_last_pose_through_a_joint_dropout() -> None:
    # A pose dropout must give the force model the last measured pose, not flat and level.
    rng = np.random.default_rng(3)
    first = _measurement(0.0, rng)
    later = _measurement(0.02, rng)
    dropped = RoverMeasurement(
        later.t,
        math.nan,
        later.body_pitch_rate,
        np.full(2, math.nan),
        np.full(2, math.nan),
        later.wheel_rates,
    )
    held = RoverMeasurement(
        later.t,
        first.body_pitch,
        later.body_pitch_rate,
        first.rocker_angles,
        first.bogie_angles,
        later.wheel_rates,
    )
    estimate = _estimate(np.array([0.1, 0.15, 0.2, 0.1, 0.15, 0.2]))
    out = []
    for second in (dropped, held):
        controller = make_controller("traction-qp", ROVER, 0.02)
        controller.step(first, estimate, 0.05)
        out.append(controller.step(second, estimate, 0.05).torques)
    np.testing.assert_allclose(out[0], out[1], rtol=1e-9, atol=1e-12)


def test_the_control_period_may_be_a_numpy_scalar() -> None:
    from traction.control.base import check_period

    assert check_period(np.float32(0.02)) == pytest.approx(0.02)
    with pytest.raises(ConfigError, match="positive period"):
        check_period(True)
