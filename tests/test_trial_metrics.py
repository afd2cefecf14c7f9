"""Exact figures of a trial's summary, of the stop conditions and of the comparison's
aggregation, on hand-made series and summaries (no physics engine)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from traction.estimation import RoverMeasurement, RoverNoise
from traction.rover import RockerBogie
from traction.sim.backend import Backend
from traction.sim.truth import Truth
from traction.trials.parallel import TrialCache
from traction.trials.report import _t975, aggregate, compare_json, max_climbable
from traction.trials.runner import (
    LoopTiming,
    TrialSeries,
    TrialSpec,
    TrialSummary,
    _summarise,
    run_trial,
)
from traction.trials.scenario import load_scenario

nan = math.nan
T, F = True, False


def _series() -> TrialSeries:
    """Three steps; wheel 1 leaves the ground at the last (with a finite slip and angle there,
    as a backend of the interface may report), wheel 5 never touches it."""
    contact = [[T, T, T, T, T, F], [T, T, T, T, T, F], [T, F, T, T, T, F]]
    slip = [
        [-0.1, 0.1, nan, 0.3, 0.0, 0.05],
        [0.2, -0.3, nan, -0.1, 0.0, 0.05],
        [0.9, 0.9, 0.5, 0.2, 0.0, 0.05],
    ]
    true = [[0.0] * 5 + [nan]] * 3
    est = [
        [0.03, 0.0, 0.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [-0.04, 1.0, 0.0, 0.0, 0.0, 0.0],
    ]
    return TrialSeries(
        t=[0.0, 0.1, 0.2],
        x=[1.0, 1.5, 2.25],
        in_contact=[np.array(c) for c in contact],
        slip=[np.array(s) for s in slip],
        torques=[np.array([1.0, -2.0, 0.0, 0.0, 0.0, 0.0])] * 3,
        wheel_rates=[np.full(6, 0.5)] * 3,
        slip_speed=[np.full(6, 0.01)] * 3,
        true_angles=[np.array(a) for a in true],
        estimated_angles=[np.array(a) for a in est],
        qp_found=[(T, T), (T, F), (F, F)],
        fallback=[False, True, True],
    )


def test_the_summary_s_figures_are_the_documented_ones() -> None:
    spec = TrialSpec(load_scenario("incline-20"), "ekf", "traction-qp", seed=3)
    timing = LoopTiming(1.0, 2.0, 3.0, 4.0)
    s = _summarise(spec, _series(), "success", "", 0.1, timing, 0.003)
    # |slip| per wheel over the steps in contact: wheel 0 |−0.1|, 0.2, 0.9 (mean, not median)
    np.testing.assert_allclose(s.mean_slip[:5], [0.4, 0.2, 0.5, 0.2, 0.0], atol=1e-12)
    assert math.isnan(s.mean_slip[5])
    np.testing.assert_allclose(s.max_slip, [0.9, 0.3, 0.5, 0.3, 0.0, 0.0], atol=1e-12)
    # pooled over wheels and steps in contact: 2.7 / 12 (not the mean of the wheels' means)
    assert s.mean_slip_all == pytest.approx(2.7 / 12, abs=1e-12)
    assert s.energy == pytest.approx(3 * (0.5 + 1.0) * 0.1, abs=1e-12)  # ∫Σ|τω|dt
    # over the 14 wheel-steps on the ground (the backend's finite values off it left out)
    assert s.slip_distance == pytest.approx(14 * 0.01 * 0.1, abs=1e-12)
    # RMS (not mean absolute) error in radians, over the steps in contact
    assert s.angle_rms[0] == pytest.approx(math.sqrt(0.0025 / 3), rel=1e-12)
    np.testing.assert_allclose(s.angle_rms[1:5], 0.0, atol=1e-12)
    assert math.isnan(s.angle_rms[5])
    assert s.distance == pytest.approx(1.25, abs=1e-12)  # progress, not the final x
    assert s.time == pytest.approx(0.2, abs=1e-12)
    assert s.qp_found_rate == pytest.approx(0.5, abs=1e-12)  # both sides' solves
    assert s.fallback_steps == 2
    assert s.mean_solve_us == pytest.approx(1000.0, rel=1e-12)
    assert s.steps == 3
    assert s.timing == timing and s.timing.total == 10.0


class _Scripted(Backend):
    """A backend replaying a given body motion: ``x(t)`` [m] and the body pitch and roll
    ``tilt(t)`` [rad], the wheels rolling without slip."""

    def __init__(self, rover: RockerBogie, dt: float, x, pitch, roll) -> None:
        self.rover, self.dt, self.path = rover, dt, (x, pitch, roll)
        self.reset()

    def reset(self, x: float = 0.0) -> None:
        self.k, self.torques = 0, np.zeros(6)

    def step(self, torques: np.ndarray) -> None:
        self.k += 1
        self.torques = np.asarray(torques, float)

    def _t(self) -> float:
        return self.k * self.dt

    def sensors(self) -> RoverMeasurement:
        return RoverMeasurement(self._t(), 0.0, 0.0, np.zeros(2), np.zeros(2), np.zeros(6))

    def truth(self) -> Truth:
        t = self._t()
        x, pitch, roll = (f(t) for f in self.path)
        six, two = np.zeros(6), np.zeros(2)
        return Truth(
            t, np.array([x, 0.0, 0.1]), np.zeros(3), pitch, roll, 0.0, 0.0, two, two, two, two,
            six, six, six, np.ones(6, bool), np.zeros((6, 3)), six, six, six, self.torques,
        )  # fmt: skip

    def sensor_noise(self) -> RoverNoise:
        return RoverNoise(1e-3, None, 1e-3, 1e-2)

    def side_points(self) -> np.ndarray:
        return np.zeros((2, 5, 2))

    def close(self) -> None:
        pass


def _scripted_trial(x, pitch=lambda t: 0.0, roll=lambda t: 0.0, **goal: float) -> TrialSummary:
    params = {"goal.distance": 1.0, "goal.timeout": 10.0, "goal.stuck_time": 1.0}
    params.update({f"goal.{k}": v for k, v in goal.items()})
    sc = load_scenario("incline-20").with_params(params)
    dt = 1.0 / sc.rates.control

    def factory(rover: RockerBogie, scenario: object, seed: int) -> Backend:
        return _Scripted(rover, dt, x, pitch, roll)

    return run_trial(TrialSpec(sc, "flat", "wheel-pi", 0), world_factory=factory).summary


def test_stuck_is_less_than_stuck_distance_over_exactly_stuck_time() -> None:
    # 4 cm/s until t = 2 s, then standing: the progress over the last 1.0 s falls below 1 cm
    # first at t = 2.76 s (0.04 · (2 − 1.76) = 9.6 mm; at 2.74 s 10.4 mm).
    s = _scripted_trial(lambda t: 0.04 * min(t, 2.0))
    assert s.outcome == "stuck"
    assert math.isnan(s.slip_distance)  # this backend gives no slip speed: unknown, not 0
    assert s.time == pytest.approx(2.76, abs=1e-9)
    # Sliding back is no progress either: stuck once a full window has passed.
    s = _scripted_trial(lambda t: -0.05 * t)
    assert s.outcome == "stuck" and s.time == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("axis", ["pitch", "roll"])
def test_tip_over_is_a_pitch_or_roll_past_the_limit_in_degrees(axis: str) -> None:
    tilt = {axis: lambda t: math.radians(30.0) * t}  # 60° at t = 2 s
    s = _scripted_trial(lambda t: 0.04 * t, **tilt)  # type: ignore[arg-type]
    assert s.outcome == "tip-over"
    assert s.time == pytest.approx(2.02, abs=1e-9)  # the first step past 60°


def _summary(outcome: str, slip: float, energy: float, time: float, distance: float, rms: float):
    empty = TrialSummary.empty("c+e", 0, "error", "")
    if outcome == "error":
        return empty
    return dataclasses.replace(
        empty, outcome=outcome, error="", mean_slip_all=slip, energy=energy, time=time,
        distance=distance, angle_rms=(rms,) * 6, steps=10,
    )  # fmt: skip


def test_aggregate_over_seeds() -> None:
    summaries = [
        _summary("success", 0.1, 10.0, 20.0, 1.0, 1.0),
        _summary("success", 0.3, 14.0, 30.0, 1.0, 3.0),
        _summary("stuck", 0.5, 6.0, 40.0, 0.4, nan),  # no wheel ever scored: its RMS is NaN
        _summary("error", nan, 0.0, 0.0, 0.0, nan),
    ]
    row = aggregate("traction-qp", "ekf", summaries)
    assert (row.trials, row.errors) == (4, 1)
    assert row.success_rate == pytest.approx(0.5)  # errors count as failures
    assert row.mean_slip == pytest.approx(0.3)  # every trial that ran, failed ones included
    assert row.slip_ci == pytest.approx(_t975(2) * 0.2 / math.sqrt(3), rel=1e-12)
    assert row.slip_ci == pytest.approx(0.4968275, rel=1e-6)
    assert row.energy == pytest.approx(10.0)  # the errors' 0 J left out
    assert row.time == pytest.approx(25.0)  # successful trials only
    assert row.distance == pytest.approx(0.8)
    assert row.angle_rms == pytest.approx(2.0)
    doc = compare_json("s", [row])["rows"][0]
    assert doc["mean_slip"] == pytest.approx(0.3) and doc["mean_slip_ci95"] == row.slip_ci
    assert doc["angle_rms_deg"] == pytest.approx(math.degrees(row.angle_rms))  # the display edge


def test_max_climbable_is_the_largest_value_at_the_level() -> None:
    assert max_climbable([10, 20, 30, 40], [1.0, 0.6, 0.5, 0.2]) == 30
    assert math.isnan(max_climbable([10, 20], [0.4, 0.0]))


def test_the_cache_keeps_nan_figures_and_never_serves_an_error(tmp_path) -> None:
    spec = TrialSpec(load_scenario("incline-20"), "flat", "wheel-pi", 0)
    cache = TrialCache(tmp_path)
    ran = _summary("success", 0.1, 10.0, 20.0, 1.0, nan)
    ran = dataclasses.replace(ran, mean_slip=(0.1,) * 5 + (nan,))
    cache.put(spec, ran)
    hit = cache.get(spec)
    assert hit is not None and math.isnan(hit.mean_slip[5]) and math.isnan(hit.angle_rms[0])
    other = TrialSpec(load_scenario("incline-20"), "flat", "wheel-pi", 1)
    cache.put(other, _summary("error", nan, 0.0, 0.0, 0.0, nan))
    assert cache.get(other) is None
