"""The slip test of ``ekf`` (``slip_test=True``, traction.estimation.slip): a wheel that reads
high for seconds is found by the pitch and held out; without a slip nothing changes."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from traction.bench.estimation import load_planar_scenario
from traction.cli import main
from traction.errors import ConfigError
from traction.estimation import PAIR_ESTIMATORS, EstimateStatus, PairLog
from traction.estimation.ekf import ContactEKF
from traction.estimation.smoother import rts_smooth
from traction.estimation.stack import Sensor
from traction.sim.planar import PairTruth, measure

from .conftest import NOISE

SLIP_START = 20.0


@pytest.fixture(scope="module")
def bench_truth() -> PairTruth:
    """The benchmark's terrain and pair (60 s, 50 Hz, 0.2 m/s)."""
    return load_planar_scenario().truth()


def _slipped(log: PairLog, column: str, factor: float, duration: float) -> PairLog:
    """``log`` with one wheel's speed reading ``factor`` times high for ``duration`` [s] from
    :data:`SLIP_START`."""
    speeds = getattr(log, column).copy()
    speeds[(log.t >= SLIP_START) & (log.t < SLIP_START + duration)] *= factor
    return dataclasses.replace(log, **{column: speeds})


def _rms_deg(estimate: np.ndarray, truth: np.ndarray, keep: np.ndarray) -> float:
    return math.degrees(math.sqrt(float(np.mean((estimate - truth)[keep] ** 2))))


def _ekf(**params: object) -> ContactEKF:
    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5), **params)
    assert isinstance(est, ContactEKF)
    return est


@pytest.mark.parametrize("column", ["v_front", "v_rear"])
def test_a_wheel_slipping_for_two_seconds_is_held_out(bench_truth: PairTruth, column: str) -> None:
    """One wheel reads 10 % high for 2 s (5 of the difference's σ per row, under the outlier
    gate's test). Without the slip test ``ekf`` takes it in and is thrown off for the next
    20 s (the front over 7–20 s after the slip's start: 9–17° against 2° without the slip);
    with it the twin without that wheel's speed explains the pitch better, the filter takes
    it over, and it is back within 0.5° of the slip-free run."""
    log = measure(bench_truth, NOISE, np.random.default_rng(3))
    slipped = _slipped(log, column, 1.10, 2.0)
    after = (log.t >= SLIP_START + 7.0) & (log.t < SLIP_START + 20.0)
    clean = _ekf().run(log)
    reference = _rms_deg(clean.gamma_front, bench_truth.gamma_front, after)
    plain = _ekf().run(slipped)
    assert _rms_deg(plain.gamma_front, bench_truth.gamma_front, after) > reference + 5.0
    est = _ekf(slip_test=True)
    tested = est.run(slipped)
    assert est.slips == 1 and est.slip_tests >= 1
    front = _rms_deg(tested.gamma_front, bench_truth.gamma_front, after)
    assert front < reference + 0.5, (front, reference)
    # The rows held out are flagged, and the wheel is read again once it reads true.
    held = tested.status == EstimateStatus.OUTLIER.value
    slipping = (log.t >= SLIP_START) & (log.t < SLIP_START + 2.0)
    assert np.count_nonzero(held & slipping) >= 30  # of 100 (the hold starts once proven)
    assert not np.any(held[log.t >= SLIP_START + 3.0])
    assert est.gate.held_out == frozenset()


def test_the_end_of_a_missed_slip_holds_no_good_reading_out(bench_truth: PairTruth) -> None:
    """A front wheel creeping up to 10 % high over 3 s, which no test catches, then reading
    true again: the drop back is no slip, and no good reading is held out after it. (A review
    found the first version started a test at the drop, took the twin without the now-good
    front speed over and held it out for the full 10 s: 407 rows here, 13.4° front RMS over
    27–40 s against 4.1° without the test.)"""
    log = measure(bench_truth, NOISE, np.random.default_rng(0))
    t = log.t
    gain = np.where((t >= SLIP_START) & (t < SLIP_START + 3.0), 1 + 0.1 * (t - SLIP_START) / 3, 1)
    ramped = dataclasses.replace(log, v_front=gain * log.v_front)
    plain = _ekf().run(ramped)
    tested = _ekf(slip_test=True).run(ramped)
    after = t >= SLIP_START + 3.0
    assert not np.any(tested.status[after] == EstimateStatus.OUTLIER.value)
    window = (t >= SLIP_START + 7.0) & (t < SLIP_START + 20.0)
    with_test = _rms_deg(tested.gamma_front, bench_truth.gamma_front, window)
    assert with_test < _rms_deg(plain.gamma_front, bench_truth.gamma_front, window) + 0.5


def test_taking_the_twin_over_keeps_the_gate_counts(bench_truth: PairTruth) -> None:
    """The front wheel reads 1.5× for 2 s: the filter's gate leaves some of it out before the
    twin is taken over, and those readings stay counted (the first version replaced the
    counts with the twin's, which had held the wheel out instead: 26 → 0)."""
    log = _slipped(measure(bench_truth, NOISE, np.random.default_rng(0)), "v_front", 1.5, 2.0)
    est = _ekf(slip_test=True)
    est.run(log)
    assert est.slips >= 1
    assert est.gate.rejected[Sensor.V_FRONT] > 0


def test_a_wheel_spinning_while_the_pair_stands_is_taken_over_from_the_twin() -> None:
    """The pair stands on flat ground (pitch 0.05 rad) while its front wheel spins, reading
    0.05 m/s for 2 s. Eq. (1) can only explain that with the front wheel climbing a wall:
    without the slip test ``ekf`` breaks down, starts afresh on the spinning readings, and is
    still 69° off long after the wheel stops (nothing moves, so nothing corrects it). With
    the test the filter breaks down during the test while its twin without the front speed
    runs on, so it takes the twin over: after the spin both angles are within 1° of the
    ground's."""
    rng = np.random.default_rng(0)
    t = np.arange(0.0, 40.0, 0.02)
    pitch = 0.05 + NOISE.pitch_std * rng.standard_normal(t.size)
    v_rear = NOISE.speed_std * rng.standard_normal(t.size)
    v_front = NOISE.speed_std * rng.standard_normal(t.size)
    v_front = np.where((t >= SLIP_START) & (t < SLIP_START + 2.0), v_front + 0.05, v_front)
    log = PairLog(t=t, pitch=pitch, v_rear=v_rear, v_front=v_front)
    after = t >= SLIP_START + 3.0
    plain = _ekf().run(log)
    assert np.degrees(np.abs(plain.gamma_front - 0.05)[after]).mean() > 20.0
    est = _ekf(slip_test=True)
    tested = est.run(log)
    assert est.slips == 1
    for angles in (tested.gamma_rear, tested.gamma_front):
        assert np.degrees(np.abs(angles - 0.05)[after]).max() < 1.0


def test_without_a_slip_the_test_changes_nothing(bench_truth: PairTruth) -> None:
    """On the benchmark's log (and its paper noise) no wheel is found slipping: the estimates
    are those of ``ekf`` without the test, bit for bit."""
    scenario = load_planar_scenario()
    noise = scenario.true_noise(bench_truth, "paper")
    for seed in (0, 1):
        log = measure(bench_truth, noise, np.random.default_rng(seed))
        plain = PAIR_ESTIMATORS.make("ekf", 1.0, noise.scaled(1.5)).run(log)
        est = PAIR_ESTIMATORS.make("ekf", 1.0, noise.scaled(1.5), slip_test=True)
        tested = est.run(log)
        assert est.slips == 0  # type: ignore[attr-defined]
        for name in ("gamma_rear", "gamma_front", "gamma_rear_std", "gamma_front_std", "status"):
            np.testing.assert_array_equal(getattr(tested, name), getattr(plain, name))


def test_a_fork_runs_on_its_own(bench_truth: PairTruth) -> None:
    """A fork and the filter it came from, stepped on the same readings, give the same
    estimates as a filter never forked: neither shares state with the other."""
    log = measure(bench_truth, NOISE, np.random.default_rng(0))
    rows = list(log.measurements())
    never = _ekf()
    expected = [never.step(m) for m in rows]
    est = _ekf()
    for m in rows[:700]:
        est.step(m)
    twin = est.fork()
    for i, m in enumerate(rows[700:1400], start=700):
        assert twin.step(m) == expected[i]
    for i, m in enumerate(rows[700:1400], start=700):
        assert est.step(m) == expected[i]


def test_smoothing_follows_the_filter_that_was_kept(bench_truth: PairTruth) -> None:
    """``--smooth`` with the slip test: the smoother runs over the twin's steps after a slip
    (one row per input row, finite, and closer to the truth than the plain filter's)."""
    log = measure(bench_truth, NOISE, np.random.default_rng(3))
    slipped = _slipped(log, "v_front", 1.10, 2.0)
    smoothed = rts_smooth(_ekf(slip_test=True), slipped)
    assert smoothed.gamma_front.shape == log.t.shape
    assert np.all(np.isfinite(smoothed.gamma_front))
    after = log.t >= SLIP_START
    filtered = _ekf(slip_test=True).run(slipped)
    assert _rms_deg(smoothed.gamma_front, bench_truth.gamma_front, after) < _rms_deg(
        filtered.gamma_front, bench_truth.gamma_front, after
    )


def test_slip_test_must_be_a_bool() -> None:
    with pytest.raises(ConfigError, match="slip_test"):
        PAIR_ESTIMATORS.make("ekf", 1.0, NOISE, slip_test="yes")


def test_traction_estimate_reports_the_slip_test(bench_truth: PairTruth, tmp_path: Path) -> None:
    """``traction estimate -p slip_test=true`` runs the test and says what it found; the
    slipping rows are flagged in the output."""
    log = _slipped(measure(bench_truth, NOISE, np.random.default_rng(3)), "v_front", 1.10, 2.0)
    path, out = tmp_path / "slip.csv", tmp_path / "est.csv"
    log.to_csv(path)
    args = ["estimate", str(path), "-e", "ekf", "-l", "1", "-o", str(out), "-p", "slip_test=true"]
    result = CliRunner().invoke(main, args)
    assert result.exit_code == 0, result.output
    assert "1 wheel speed(s) found slipping" in result.output
    assert "outlier" in out.read_text()
    plain = CliRunner().invoke(main, args[:-2])
    assert plain.exit_code == 0 and "slip test" not in plain.output
