"""The outlier gate: its arithmetic, its rules, and what it saves on spiky logs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from traction.errors import ConfigError
from traction.estimation import PAIR_ESTIMATORS, EstimateStatus, OutlierGate, PairLog
from traction.estimation.stack import MeasurementStack, Sensor
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import Sines

from .conftest import NOISE


def test_innovation_ratios_follow_the_kalman_formula() -> None:
    rng = np.random.default_rng(3)
    A = rng.standard_normal((4, 4))
    P = A @ A.T + np.eye(4)
    stack = MeasurementStack(4)
    stack.direct(1, 2.0, 1.5, 0.3, Sensor.V_REAR)
    row = np.array([0.2, -1.0, 0.5, 3.0])
    stack.add(row, 0.7, -0.1, 0.2, Sensor.PITCH)
    stack.direct(2, 9.0, 0.0, 1.0)  # a pseudo-measurement: never gated
    ratios = stack.innovation_ratios(P)
    assert set(ratios) == {Sensor.V_REAR, Sensor.PITCH}
    assert ratios[Sensor.V_REAR] == pytest.approx(0.5**2 / (P[1, 1] + 0.3), rel=1e-12)
    assert ratios[Sensor.PITCH] == pytest.approx(0.8**2 / (row @ P @ row + 0.2), rel=1e-12)


def test_drop_removes_exactly_the_named_rows() -> None:
    stack = MeasurementStack(3, max_rows=4)
    stack.direct(0, 1.0, 0.0, 0.1, Sensor.PITCH)
    stack.direct(1, 2.0, 0.0, 0.2, Sensor.V_REAR)
    stack.add(np.array([0.0, 0.5, 0.5]), 3.0, 0.0, 0.3)
    stack.direct(2, 4.0, 0.0, 0.4, Sensor.V_FRONT)
    stack.drop({Sensor.V_REAR, Sensor.V_FRONT})
    assert len(stack) == 2
    assert stack.z == [1.0, 3.0] and stack.var == [0.1, 0.3]
    assert stack.sensor == [int(Sensor.PITCH), -1]
    np.testing.assert_array_equal(stack._H[:2], [[1, 0, 0], [0, 0.5, 0.5]])
    # Every freed row is zero again, so the stack can be refilled after clear().
    np.testing.assert_array_equal(stack._H[2:], 0.0)
    stack.clear()
    stack.direct(2, 1.0, 0.0, 1.0)
    np.testing.assert_array_equal(stack._H[:1], [[0, 0, 1]])
    np.testing.assert_array_equal(stack._H[1:], 0.0)


def test_drop_zeroes_a_row_handed_out_but_not_pushed() -> None:
    stack = MeasurementStack(2, max_rows=3)
    stack.direct(0, 1.0, 0.0, 0.1, Sensor.PITCH)
    stack.direct(1, 2.0, 0.0, 0.2, Sensor.V_REAR)
    stack.next_row()[:] = 7.0  # filled, never pushed
    stack.drop({Sensor.PITCH})
    assert len(stack) == 1
    np.testing.assert_array_equal(stack._H, [[0, 1], [0, 0], [0, 0]])


def test_gate_rejects_only_what_every_component_rejects() -> None:
    gate = OutlierGate(5.0, hold=0.5)
    gate.start(-1.0)
    far, near = 26.0, 24.0  # squared ratios either side of 5²
    assert gate.select(0.0, [{0: far, 1: near}]) == {0}
    assert gate.select(0.1, [{0: far}, {0: near}]) == frozenset()  # one component explains it
    assert gate.select(0.2, [{2: far}, {2: far}]) == {2}
    assert gate.rejected == [1, 0, 1, 0]
    assert OutlierGate(None, 0.5).select(0.0, [{0: 1e12}]) == frozenset()


def test_innovation_means_average_the_kept_readings_of_the_best_component() -> None:
    gate = OutlierGate(5.0, hold=0.5)
    gate.start(-1.0)
    gate.select(0.0, [{Sensor.PITCH: 2.0}, {Sensor.PITCH: 0.5}])  # the best component: 0.5
    gate.select(0.1, [{Sensor.PITCH: 1.5, Sensor.V_REAR: 100.0}])  # the speed is left out
    gate.select(0.2, [{Sensor.PITCH: math.inf}])  # not finite: left out, not averaged
    assert gate.innovation_means() == {Sensor.PITCH: (1.0, 2)}
    counts = gate.counts()
    gate.reset()
    assert gate.innovation_means() == {}
    gate.restore_counts(counts)
    assert gate.innovation_means() == {Sensor.PITCH: (1.0, 2)}
    assert gate.rejected[Sensor.V_REAR] == 1
    # Nothing is averaged while the filter settles (the start's own readings fit by design).
    settling = OutlierGate(5.0, hold=0.5)
    settling.select(0.0, [{Sensor.PITCH: 3.0}])
    assert settling.innovation_means() == {}
    # A reading believed again after the hold enters the update, so it is averaged too.
    held = OutlierGate(3.0, hold=0.25)
    held.start(-1.0)
    out = [held.select(k * 0.1, [{Sensor.V_FRONT: 100.0}]) for k in range(5)]
    assert [bool(o) for o in out] == [True, True, True, False, False]
    assert held.innovation_means() == {Sensor.V_FRONT: (100.0, 2)}
    # Without a gate (sigmas None) nothing is left out, and the means are still kept.
    open_gate = OutlierGate(None, hold=0.5)
    for k in range(10):
        assert open_gate.select(k * 0.1, [{Sensor.PITCH: 100.0}]) == frozenset()
    assert open_gate.innovation_means() == {Sensor.PITCH: (100.0, 5)}  # t = 0.5 to 0.9 s


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
def test_innovations_fit_a_fitting_log_and_show_mis_scaled_speeds(
    name: str, planar_truth: PairTruth
) -> None:
    """Where the model and R fit, the pitch's mean y²/S is about 1. Front speeds read 2 %
    high (another wheel radius; ekf 22.6 deg front RMS, ekf-map 14.6 on this log) raise it
    where the speeds are taken as equally scaled (ekf to 2.8, over the CLI's warning level;
    ekf-map only to 1.9, under it: docs/results/estimation-model-fit.md)."""
    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    means = []
    for scale, params in ((1.0, {}), (1.02, {"speed_scale_std": None}), (1.02, {})):
        est = PAIR_ESTIMATORS.make(name, 1.0, NOISE, **params)
        est.run(dataclasses.replace(log, v_front=scale * log.v_front))
        mean, n = est.gate.innovation_means()[Sensor.PITCH]  # type: ignore[attr-defined]
        assert n > 0.9 * len(log)
        means.append(mean)
    assert 0.7 < means[0] < 1.3, means
    assert means[1] > 1.5 * means[0], means
    # Learning the front speed's scale (the default), the filter explains the mis-scale.
    assert 0.7 < means[2] < 1.3, means


def test_innovation_counts_survive_a_fresh_start(planar_truth: PairTruth) -> None:
    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    late = log.t >= 10.0
    gapped = dataclasses.replace(log, t=np.where(late, log.t + 6.0, log.t))  # a 6 s pause
    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE)
    est.run(gapped)
    assert est.fresh_starts == 1  # type: ignore[attr-defined]
    _, n = est.gate.innovation_means()[Sensor.PITCH]  # type: ignore[attr-defined]
    assert n > np.count_nonzero(late) + 400  # both stretches, less each one's settling
    # So do they when the speeds come back against the prediction (the speed-gap check).
    out = (log.t >= 5.0) & (log.t < 13.0)
    later = log.t >= 13.0
    gap = dataclasses.replace(
        log,
        v_rear=np.where(out, np.nan, np.where(later, 3.0 * log.v_rear, log.v_rear)),
        v_front=np.where(out, np.nan, np.where(later, 3.0 * log.v_front, log.v_front)),
    )
    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE)
    est.run(gap)
    assert est.fresh_starts == 1  # type: ignore[attr-defined]
    _, n = est.gate.innovation_means()[Sensor.PITCH]  # type: ignore[attr-defined]
    assert n > np.count_nonzero(later) + 200


def test_gate_believes_a_persistent_disagreement_after_its_hold() -> None:
    gate = OutlierGate(3.0, hold=0.25)
    gate.start(-1.0)
    out = [gate.select(k * 0.1, [{Sensor.V_FRONT: 100.0}]) for k in range(6)]
    assert [bool(o) for o in out] == [True, True, True, False, False, False]
    # Once the reading agrees again, a new run of rejections may start.
    assert gate.select(0.6, [{Sensor.V_FRONT: 1.0}]) == frozenset()
    assert gate.select(0.7, [{Sensor.V_FRONT: 100.0}]) == {Sensor.V_FRONT}
    gate.reset()
    assert gate.rejected == [0, 0, 0, 0]


def test_gate_waits_one_hold_after_the_start_on_the_readings_the_start_uses() -> None:
    gate = OutlierGate(3.0, hold=0.25)
    out = [
        gate.select(k * 0.1, [{Sensor.PITCH: 100.0, Sensor.PITCH_RATE: 100.0}]) for k in range(5)
    ]
    assert [Sensor.PITCH in o for o in out] == [False, False, False, True, True]
    # The start does not use the pitch rate: it is gated from the first step (for its hold).
    assert [Sensor.PITCH_RATE in o for o in out] == [True, True, True, False, False]


def test_a_missing_reading_ends_a_run() -> None:
    gate = OutlierGate(3.0, hold=0.25)
    gate.start(-1.0)
    gate.select(-0.1, [{Sensor.PITCH: 0.0}])
    assert gate.select(0.0, [{Sensor.PITCH: 100.0}]) == {Sensor.PITCH}
    assert gate.select(0.1, [{Sensor.V_REAR: 1.0}]) == frozenset()  # no pitch this step
    # A fresh spike after the missing reading starts a new run instead of being believed
    # (0.3 s after the first spike, past the 0.25 s hold, it would have been).
    assert gate.select(0.2, [{Sensor.PITCH: 100.0}]) == {Sensor.PITCH}
    assert gate.select(0.3, [{Sensor.PITCH: 100.0}]) == {Sensor.PITCH}


def test_a_gap_in_the_log_settles_the_gate_afresh() -> None:
    # After a gap longer than the hold the filter has predicted blind: its first readings are
    # not tested against it (the pitch only against its own median, as at a start).
    gate = OutlierGate(5.0, hold=0.5)
    gate.start(0.0)
    for k in range(60):
        gate.select(0.02 * k, [{Sensor.PITCH: 0.0}], {Sensor.PITCH: (0.0, 1.0)})
    assert gate.select(1.22, [{Sensor.PITCH: 900.0}], {Sensor.PITCH: (30.0, 1.0)}) == {Sensor.PITCH}
    assert not gate.settling(4.3)
    assert gate.select(4.3, [{Sensor.PITCH: 900.0}], {Sensor.PITCH: (30.0, 1.0)}) == frozenset()
    assert gate.settling(4.32)  # for the next hold


def test_a_reading_that_is_not_finite_is_always_left_out() -> None:
    gate = OutlierGate(3.0, hold=0.25)
    for k in range(10):  # also while warming up and past the hold
        assert gate.select(0.1 * k, [{Sensor.V_FRONT: math.inf}]) == {Sensor.V_FRONT}
    assert OutlierGate(3.0, 0.25).select(0.0, [{0: 1.0}, {0: math.nan}]) == {0}


def test_copy_runs_takes_over_the_start_and_the_runs() -> None:
    a, b = OutlierGate(3.0, hold=0.25), OutlierGate(3.0, hold=0.25)
    a.start(0.0)
    b.start(-5.0)
    b.select(-1.0, [{Sensor.PITCH: 100.0}])
    a.copy_runs(b)
    assert a.select(0.1, [{Sensor.PITCH: 100.0}]) == frozenset()  # b's run is past its hold
    assert a.rejected == [0, 0, 0, 0]  # counts stay a's own


@pytest.mark.parametrize(
    ("sigmas", "hold"), [(0.0, 0.5), (-1.0, 0.5), (math.nan, 0.5), ("5", 0.5), (5.0, -1.0)]
)
def test_gate_settings_are_checked(sigmas: object, hold: object) -> None:
    with pytest.raises(ConfigError, match="outlier_"):
        OutlierGate(sigmas, hold)  # type: ignore[arg-type]


def _rms(name: str, log: PairLog, **params: object) -> tuple[float, float, int]:
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5), **params)
    result = est.run(log)
    rear, front = result.rms_error(log, 5.0)
    outliers = int(np.count_nonzero(result.status == EstimateStatus.OUTLIER.value))
    return math.degrees(rear), math.degrees(front), outliers


@pytest.mark.parametrize(
    ("name", "params"),
    [("ekf", {}), ("ekf", {"sign_hypotheses": False}), ("ekf-map", {})],
    ids=["ekf", "ekf-one-hypothesis", "ekf-map"],
)
def test_gate_keeps_spikes_from_wrecking_the_estimate(
    name: str, params: dict[str, object], planar_truth: PairTruth
) -> None:
    clean, gated, ungated = [], [], []
    for seed in range(3):
        clean_log = measure(planar_truth, NOISE, np.random.default_rng(seed))
        spiky = measure(planar_truth, NOISE, np.random.default_rng(seed), spike_rate=0.02)
        clean.append(_rms(name, clean_log, **params))
        gated.append(_rms(name, spiky, **params))
        ungated.append(_rms(name, spiky, **params, outlier_sigmas=None))
    assert all(c[2] == 0 for c in clean), "the gate must not fire on Gaussian noise"
    assert all(u[2] == 0 for u in ungated)
    assert all(g[2] > 20 for g in gated)

    def worst(runs: list[tuple[float, float, int]]) -> float:
        return max(float(np.mean([r[0] for r in runs])), float(np.mean([r[1] for r in runs])))

    assert worst(gated) < 1.3 * worst(clean), (clean, gated)
    assert worst(ungated) > 1.5 * worst(clean), (clean, ungated)


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
@pytest.mark.parametrize("channel", ["pitch", "v_rear"])
def test_a_spike_on_the_first_sample_does_not_lock_the_gate(
    name: str, channel: str, planar_truth: PairTruth
) -> None:
    # The filter starts from the first sample; were it tested against the filter at once, a
    # spike there would make every good reading after it look like an outlier. While the filter
    # settles only the median test runs, which leaves out the second reading (it disagrees with
    # the spiked first) and nothing after it.
    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    values = getattr(log, channel).copy()
    values[0] += 20.0 * (NOISE.pitch_std if channel == "pitch" else NOISE.speed_std)
    spiked = dataclasses.replace(log, **{channel: values})
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
    gated = est.run(spiked)
    assert sum(est.gate.rejected) <= 1  # type: ignore[attr-defined]
    ungated = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5), outlier_sigmas=None).run(spiked)
    assert max(gated.rms_error(spiked, 5.0)) < 1.05 * max(ungated.rms_error(spiked, 5.0))


@pytest.mark.parametrize("name", ["ekf", "ekf-map"])
@pytest.mark.parametrize("channel", ["pitch", "v_rear", "v_front"])
@pytest.mark.parametrize("sample", [1, 3, 8, 15])
def test_a_spike_while_the_filter_settles_is_left_out(
    name: str, channel: str, sample: int, planar_truth: PairTruth
) -> None:
    # Before the median test, the pitch and the speeds were not gated at all in the filter's
    # first 0.5 s, and one 20-sigma pitch spike there cost 9-13 deg of extra error in the
    # first 5 s on the benchmark terrain (the speeds were left untested until session 9, when
    # one wheel speed of 10x its neighbours there sent ekf to 78 deg for a second and its
    # smoother to 128 deg). Now the estimate is that of the log with the spiked reading
    # missing.
    sensor = {"pitch": Sensor.PITCH, "v_rear": Sensor.V_REAR, "v_front": Sensor.V_FRONT}[channel]
    for seed in range(3):
        log = measure(planar_truth, NOISE, np.random.default_rng(seed))
        values = getattr(log, channel).copy()
        missing = values.copy()
        values[sample] += 20.0 * (NOISE.pitch_std if channel == "pitch" else NOISE.speed_std)
        missing[sample] = math.nan
        angles = []
        for run in (
            dataclasses.replace(log, **{channel: values}),
            log.__class__(
                **{
                    **{f.name: getattr(log, f.name) for f in dataclasses.fields(log)},
                    channel: missing,
                }
            ),
        ):
            est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
            result = est.run(run)
            angles.append(np.array([result.gamma_rear, result.gamma_front]))
            if len(angles) == 1:
                assert est.gate.rejected[sensor] == 1, seed  # type: ignore[attr-defined]
        assert np.max(np.abs(angles[0] - angles[1])) < math.radians(0.5), seed


def test_the_median_test_needs_readings_and_compares_the_second_with_the_first() -> None:
    gate = OutlierGate(5.0, hold=0.5)
    var = 1.0
    z = [0.0, 0.5, 100.0, 0.2, 0.1]
    out = [
        gate.select(0.02 * k, [{Sensor.PITCH: 0.0}], {Sensor.PITCH: (zk, var)})
        for k, zk in enumerate(z)
    ]
    assert [Sensor.PITCH in o for o in out] == [False, False, True, False, False]
    # The second reading is compared with the first, at 5 sigma of their difference.
    gate = OutlierGate(5.0, hold=0.5)
    gate.select(0.0, [{Sensor.PITCH: 0.0}], {Sensor.PITCH: (0.0, var)})
    assert gate.select(0.02, [{Sensor.PITCH: 0.0}], {Sensor.PITCH: (7.2, var)}) == {Sensor.PITCH}
    gate = OutlierGate(5.0, hold=0.5)
    gate.select(0.0, [{Sensor.PITCH: 0.0}], {Sensor.PITCH: (0.0, var)})
    assert gate.select(0.02, [{Sensor.PITCH: 0.0}], {Sensor.PITCH: (7.0, var)}) == frozenset()
    # Past the hold a wheel speed off the filter is left out, unless both speeds changed level
    # (a change of the pair's motion): then each is believed once back in line with its own
    # recent readings, from the third reading of the new level.
    gate = OutlierGate(5.0, hold=0.5)
    v1, v2 = Sensor.V_REAR, Sensor.V_FRONT

    def both(t: float, ratio: float, z: float) -> frozenset[int]:
        return gate.select(t, [{v1: ratio, v2: ratio}], {v1: (z, var), v2: (z, var)})

    for k in range(40):
        assert both(0.02 * k, 0.0, 0.0) == frozenset()
    assert both(0.8, 900.0, 50.0) == {v1, v2}  # a spike on both
    for t in (0.82, 0.84):
        assert both(t, 0.0, 0.0) == frozenset()
    assert both(0.86, 900.0, 20.0) == {v1, v2}  # a new level
    assert both(0.88, 900.0, 20.0) == {v1, v2}
    assert both(0.9, 900.0, 20.1) == frozenset()  # it stays: believed
    # One wheel alone changing level (spinning) stays left out, up to the hold.
    for t in (0.92, 0.94, 0.96, 0.98, 1.0, 1.02):
        assert both(t, 0.0, 20.0) == frozenset()
    gate._level_at = [math.nan] * len(Sensor)  # forget the change above
    for k, t in enumerate((1.6, 1.62, 1.64, 1.66, 1.68)):
        out = gate.select(t, [{v1: 900.0, v2: 0.0}], {v1: (60.0, var), v2: (20.0, var)})
        assert out == {v1}, k
    # Without raw readings the filter's test alone decides.
    assert gate.select(1.7, [{v1: 900.0}], None) == {v1}
    # The pitch (a rigid body's) does not change level: the filter's test alone decides.
    p = Sensor.PITCH
    for t in (1.72, 1.74, 1.76):
        assert gate.select(t, [{p: 900.0}], {p: (20.0, var)}) == {p}


def test_both_hypotheses_apply_the_same_rows_when_spikes_are_left_out(
    planar_truth: PairTruth,
) -> None:
    log = measure(planar_truth, NOISE, np.random.default_rng(0), spike_rate=0.02)
    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5))
    applied: list[tuple[int, ...]] = []
    for stack in est._stacks:  # type: ignore[attr-defined]
        original = stack.apply

        def recording(kf: object, stack: MeasurementStack = stack, original=original) -> None:
            applied.append(tuple(stack.sensor))
            original(kf)

        stack.apply = recording  # type: ignore[method-assign]
    before = list(est.gate.rejected)  # type: ignore[attr-defined]
    shared = 0
    for m in log.measurements():
        applied.clear()
        before = list(est.gate.rejected)  # type: ignore[attr-defined]
        est.step(m)
        if len(applied) == 2:
            assert applied[0] == applied[1], f"t={m.t}: {applied}"
            shared += est.gate.rejected != before  # type: ignore[attr-defined]
    assert shared > 0, "no rejection happened while two hypotheses ran"


def test_a_dropout_row_reports_dropout_even_with_an_outlier(planar_truth: PairTruth) -> None:
    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    pitch, v_front = log.pitch.copy(), log.v_front.copy()
    pitch[300] += 20.0 * NOISE.pitch_std
    v_front[300] = math.nan
    faulty = dataclasses.replace(log, pitch=pitch, v_front=v_front)
    for name in ("ekf", "ekf-map"):
        est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
        result = est.run(faulty)
        assert result.status[300] == EstimateStatus.DROPOUT.value
        assert est.gate.rejected[Sensor.PITCH] == 1  # type: ignore[attr-defined]


def test_gate_does_not_change_a_spike_free_run(planar_truth: PairTruth) -> None:
    log = measure(planar_truth, NOISE, np.random.default_rng(1))
    a = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5)).run(log)
    b = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5), outlier_sigmas=None).run(log)
    np.testing.assert_array_equal(a.gamma_front, b.gamma_front)
    np.testing.assert_array_equal(a.gamma_rear_std, b.gamma_rear_std)


def test_a_stuck_speed_is_believed_again_after_the_hold(planar_truth: PairTruth) -> None:
    # The front encoder reads 3x too fast from t = 10 s on: a fault the gate cannot reject
    # for ever. It is left out for the hold (0.5 s = 25 samples), then believed again. (The
    # pitch is then left out for a while too, the filter having followed the bad speed: a
    # gate cannot tell which sensor is wrong. The rejections must end, though.)
    log = measure(planar_truth, NOISE, np.random.default_rng(2))
    v_front = np.where(log.t >= 10.0, 3.0 * log.v_front, log.v_front)
    faulty = dataclasses.replace(log, v_front=v_front)
    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5))
    result = est.run(faulty)
    flagged = result.t[result.status == EstimateStatus.OUTLIER.value]
    assert flagged.size > 0 and flagged.min() >= 10.0 and flagged.max() < 12.5
    assert est.gate.rejected[Sensor.V_FRONT] <= 26
    assert np.all(np.isfinite(result.gamma_front))
    # No rigid pair has one wheel three times as fast as the other: once the fault is believed
    # the filter cannot run, and (since session 9) the rows say so, reporting the pitch with
    # the unknown-angle spread, flagged 'restarted', where they had reported standard
    # deviations of 100-260 deg flagged 'ok'.
    assert np.all(result.gamma_front_std < 0.5 * math.pi)
    late = result.t >= 11.0
    assert np.all(result.status[late] == EstimateStatus.RESTARTED.value)


def test_a_wheel_slipping_alone_stays_left_out_for_the_hold(planar_truth: PairTruth) -> None:
    """The front wheel slips, reading 20 % high for 0.4 s (20 of its noise's σ) while the rear
    reads true: not a change of the pair's motion, so ``ekf`` leaves every slipping reading out.
    Until session 16 it took some in (its front speed state's random walk widens the gate
    while the reading is left out): 2 of the 20 here, and its front estimate was then up to
    21° off the slip-free run's from 11 s on, 17.0° front RMS over the rest of the run against
    2.5°.
    (``ekf-map`` has no front speed state; on this terrain near 10 s its sign gate has widened
    the front speed's R so much that the slip lies within 5σ from the start.)"""
    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    slipping = (log.t >= 10.0) & (log.t < 10.4)
    v_front = np.where(slipping, 1.2 * log.v_front, log.v_front)
    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5))
    result = est.run(dataclasses.replace(log, v_front=v_front))
    assert est.gate.rejected[Sensor.V_FRONT] == np.count_nonzero(slipping)  # type: ignore[attr-defined]
    assert np.all(result.status[slipping] == EstimateStatus.OUTLIER.value)
    clean = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5)).run(log)
    later = log.t >= 11.0
    gap = np.degrees(np.abs(result.gamma_front - clean.gamma_front)[later])
    assert gap.max() < 1.0, gap.max()
    # A spike on the rear wheel during the slip does not let the slip in (a review found it
    # did in the first version of the fix: 7 of 20 left out, 27 deg off).
    v_rear = np.where(log.t == log.t[505], log.v_rear + 0.5, log.v_rear)
    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5))
    est.run(dataclasses.replace(log, v_rear=v_rear, v_front=v_front))
    assert est.gate.rejected[Sensor.V_FRONT] == np.count_nonzero(slipping)  # type: ignore[attr-defined]
    # Both wheels changing level together (the pair speeding up by 20 %) is still believed
    # from its third reading on.
    faster = np.where(log.t >= 10.0, 1.2, 1.0)
    both = dataclasses.replace(log, v_rear=faster * log.v_rear, v_front=faster * log.v_front)
    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5))
    est.run(both)
    assert est.gate.rejected[Sensor.V_FRONT] <= 2  # type: ignore[attr-defined]


def test_one_spike_costs_one_reading_while_the_pair_changes_speed() -> None:
    """A single front-speed spike while the pair speeds up and slows down (0.6 + 0.4 sin
    m/s): the gate leaves out that reading only. (A first version of the slipping-wheel rule
    compared later readings with the wheel's level before the spike and left up to 26 good
    ones out.)"""
    pair = PlanarPair(Sines.of([0.165, 0.055], [6.0, 2.9], [0.0, 1.0]), 1.0, 0.1)
    t = np.arange(0.0, 12.0, 0.02)
    truth = pair.trajectory(t, lambda s: 0.6 + 0.4 * np.sin(2.0 * np.pi * np.asarray(s) / 8.0))
    log = measure(truth, NOISE, np.random.default_rng(0))
    base = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE)
    base.run(log)
    for spike_at in (3.0, 5.0, 7.0, 9.0):
        v_front = log.v_front.copy()
        v_front[round(spike_at / 0.02)] += 0.5
        est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE)
        est.run(dataclasses.replace(log, v_front=v_front))
        extra = est.gate.rejected[Sensor.V_FRONT] - base.gate.rejected[Sensor.V_FRONT]  # type: ignore[attr-defined]
        assert extra == 1, (spike_at, extra)


def test_spike_arguments_are_checked(planar_truth: PairTruth) -> None:
    rng = np.random.default_rng(0)
    with pytest.raises(ConfigError, match="spike_rate"):
        measure(planar_truth, NOISE, rng, spike_rate=1.0)
    with pytest.raises(ConfigError, match="spike_size"):
        measure(planar_truth, NOISE, rng, spike_rate=0.1, spike_size=-1.0)
    # Spikes are drawn after the noise: the rest of the log is the seed's usual noise.
    clean = measure(planar_truth, NOISE, np.random.default_rng(5))
    spiky = measure(planar_truth, NOISE, np.random.default_rng(5), spike_rate=0.05)
    hit = spiky.pitch != clean.pitch
    assert 0.02 < hit.mean() < 0.08
    np.testing.assert_allclose(
        np.abs(spiky.pitch - clean.pitch)[hit], 20.0 * NOISE.pitch_std, rtol=1e-9
    )


def test_the_median_test_lets_a_moving_pitch_through() -> None:
    # A log that starts while the pitch moves: with a smooth IMU pitch (small noise) the change
    # per sample is many noise deviations, and the median lags it one sample. Before the motion
    # allowance this left out up to 24 of the first 25 readings at 0.02 deg noise.
    rng = np.random.default_rng(0)
    std = math.radians(0.02)
    gate = OutlierGate(5.0, hold=0.5)
    pitch = math.radians(10.0) * np.sin(2.0 * 0.02 * np.arange(25)) + std * rng.standard_normal(25)
    out = [
        gate.select(0.02 * k, [{Sensor.PITCH: 0.0}], {Sensor.PITCH: (float(z), std**2)})
        for k, z in enumerate(pitch)
    ]
    # Only the second reading, compared with the first alone (no motion to allow for yet), may
    # be left out.
    assert [k for k, o in enumerate(out) if o] in ([], [1])
    # ... while a spike on the moving pitch is still left out.
    gate = OutlierGate(5.0, hold=0.5)
    spiked = pitch.copy()
    spiked[12] += math.radians(2.0)
    out = [
        gate.select(0.02 * k, [{Sensor.PITCH: 0.0}], {Sensor.PITCH: (float(z), std**2)})
        for k, z in enumerate(spiked)
    ]
    assert [k for k, o in enumerate(out) if o] in ([12], [1, 12])


@pytest.mark.parametrize("name", ["ekf", "ekf-map", "ekf-paper"])
@pytest.mark.parametrize(("channel", "sample"), [("v_rear", 0), ("v_front", 1), ("v_rear", 11)])
@pytest.mark.parametrize("smooth", [False, True], ids=["filter", "smoother"])
def test_a_wild_speed_at_the_start_never_gives_a_wild_estimate(
    name: str, channel: str, sample: int, smooth: bool, planar_truth: PairTruth
) -> None:
    # A wheel speed of 2 m/s among readings of 0.2 m/s in the first 0.5 s: the filter had
    # started from it (sample 0), or restarted from it after diverging, and reported angles
    # of up to 23 rad, or a standard deviation of 1600 deg flagged 'ok' (a review scanned
    # such spikes over the first 25 rows: 84 of 192 logs gave rows past +-90 deg).
    from traction.estimation.smoother import rts_smooth

    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    values = getattr(log, channel).copy()
    values[sample] = 2.0
    spiked = dataclasses.replace(log, **{channel: values})
    est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
    result = rts_smooth(est, spiked) if smooth else est.run(spiked)
    for column in (result.gamma_rear, result.gamma_front):
        assert np.all(np.abs(column) < 0.5 * math.pi)
    for column in (result.gamma_rear_std, result.gamma_front_std):
        assert np.all(column < 0.5 * math.pi)
    if name != "ekf-paper":  # the gated filters lose nothing after the start
        clean = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
        reference = rts_smooth(clean, log) if smooth else clean.run(log)
        assert max(result.rms_error(spiked, 5.0)) < 1.05 * max(reference.rms_error(log, 5.0))
        # Nor does the wild row teach the filter a speed scale (a fresh start keeps the scale
        # learned before it: with the wild row's, ekf ended at 1.0023 against 1.00001).
        learned, reference_scale = est.speed_scale(), clean.speed_scale()  # type: ignore[attr-defined]
        assert learned is not None and reference_scale is not None
        assert abs(learned[0] - reference_scale[0]) < 5e-4, (learned, reference_scale)


def test_a_fresh_start_from_a_wild_row_waits_for_the_next_row() -> None:
    # The filter restarts from the row on which it diverged; where that start is no better
    # (the row itself is wild), the row reports its pitch with the unknown-angle spread and the
    # filter starts from the next complete row.
    from traction.estimation.kalman import UNKNOWN_ANGLE_STD
    from traction.estimation.types import PairMeasurement

    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5), outlier_sigmas=None)
    est.reset()
    for k in range(5):
        est.step(PairMeasurement(0.02 * k, 0.05, 0.2, 0.2))
    wild = est.step(PairMeasurement(0.1, 0.05, 20.0, -20.0))
    assert wild.status == EstimateStatus.RESTARTED
    assert (wild.gamma_rear, wild.gamma_front) == (0.05, 0.05)
    assert wild.gamma_rear_std == wild.gamma_front_std == UNKNOWN_ANGLE_STD
    assert est.fresh_starts == 1  # type: ignore[attr-defined]
    after = est.step(PairMeasurement(0.12, 0.05, 0.2, 0.2))
    assert after.status == EstimateStatus.OK
    assert abs(after.gamma_rear - 0.05) < 0.1 and abs(after.gamma_front - 0.05) < 0.1


@pytest.mark.parametrize("name", ["ekf", "ekf-map", "ekf-paper"])
@pytest.mark.parametrize(
    "fault",
    ["rear reads 0 for 3 samples", "front reads 0 for 5 samples", "rear slips 50 % for 1 s"],
)
def test_wheels_disagreeing_at_the_start_cost_those_rows_only(
    name: str, fault: str, planar_truth: PairTruth
) -> None:
    # A review found the first version of the session-9 safeguards aborting the whole run
    # here (three quick divergences in a row raised NumericalError); the rows the filter
    # cannot start from must report the pitch instead, and the rest of the log be estimated.
    from traction.estimation.smoother import rts_smooth

    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    v_rear, v_front = log.v_rear.copy(), log.v_front.copy()
    if fault.startswith("rear reads"):
        v_rear[:3] = 0.0
    elif fault.startswith("front"):
        v_front[:5] = 0.0
    else:
        v_rear[:50] *= 2.0
    faulty = dataclasses.replace(log, v_rear=v_rear, v_front=v_front)
    late = log.t >= 5.0

    def front_error(run: PairLog, smooth: bool) -> float:
        est = PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5))
        result = rts_smooth(est, run) if smooth else est.run(run)
        for column in (result.gamma_rear, result.gamma_front):
            assert np.all(np.abs(column) < 0.5 * math.pi)
        diff = result.gamma_front[late] - planar_truth.gamma_front[late]
        return float(np.sqrt(np.mean(diff**2)))

    for smooth in (False, True):
        faulty_error, clean_error = front_error(faulty, smooth), front_error(log, smooth)
        assert faulty_error < 1.1 * clean_error + math.radians(0.5), (
            smooth,
            math.degrees(faulty_error),
            math.degrees(clean_error),
        )


def test_the_smoother_never_runs_off_past_vertical_ground(planar_truth: PairTruth) -> None:
    # A front speed of 1.5x the rear's throughout (no rigid pair can do that): the filtered
    # rows stayed within 90 deg, the smoothed ones reached 152 deg (a review, session 9).
    from traction.estimation.smoother import rts_smooth

    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    faulty = dataclasses.replace(log, v_front=1.5 * log.v_front)
    for name in ("ekf", "ekf-map"):
        result = rts_smooth(PAIR_ESTIMATORS.make(name, 1.0, NOISE.scaled(1.5)), faulty)
        for column in (
            result.gamma_rear,
            result.gamma_front,
            result.gamma_rear_std,
            result.gamma_front_std,
        ):
            assert np.all(np.abs(column) < 0.5 * math.pi), name


def test_a_rear_wheel_slipping_alone_stays_left_out_too(planar_truth: PairTruth) -> None:
    # The slipping-wheel rule was tested on the front wheel only: the rear's signed gap (its
    # reading less the front's) went unchecked.
    log = measure(planar_truth, NOISE, np.random.default_rng(0))
    slipping = (log.t >= 10.0) & (log.t < 10.4)
    v_rear = np.where(slipping, 1.2 * log.v_rear, log.v_rear)
    est = PAIR_ESTIMATORS.make("ekf", 1.0, NOISE.scaled(1.5))
    result = est.run(dataclasses.replace(log, v_rear=v_rear))
    assert est.gate.rejected[Sensor.V_REAR] == np.count_nonzero(slipping)  # type: ignore[attr-defined]
    assert np.all(result.status[slipping] == EstimateStatus.OUTLIER.value)


def test_the_gate_s_median_tests_and_their_motion_allowances() -> None:
    gate = OutlierGate(5.0, 0.5)
    tiny = 1e-10  # a reading's variance: the allowance is the motion's alone
    speed = Sensor.V_FRONT

    def readings(*values: float) -> None:
        gate._recent[speed].clear()
        gate._recent[speed].extend(values)

    # While settling: off the median of itself and the two before by more than twice the
    # smaller recent step (a lone large step, a spike or a start, does not widen it).
    readings(0.0, 0.02, 0.5)
    assert gate._off_median(speed, (0.7, tiny))  # 0.2 off, allowance 0.04
    readings(0.0, 0.1, 0.2)
    assert not gate._off_median(speed, (0.3, tiny))  # a ramp goes on
    # Once settled (wheel speeds): off the median of the last three by more than three times
    # their smallest difference, the first and last included (a spike in the middle).
    readings(0.0, 0.5, 0.0)
    assert gate._off_recent(speed, (0.5, tiny))  # a second spike like the one before
    readings(0.0, 0.1, 0.2)
    assert not gate._off_recent(speed, (0.35, tiny))  # a ramp: 0.25 off, allowance 0.3
    assert gate._off_recent(speed, (0.45, tiny))  # 0.35 off
