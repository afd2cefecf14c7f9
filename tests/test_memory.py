"""The terrain memory's check on the chord rule (``TerrainMemory.chord_error``, ``chord_gate``)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction.errors import ConfigError
from traction.estimation import ContactEKF, SensorNoise
from traction.estimation.memory import TerrainMemory
from traction.sim.planar import PlanarPair, measure
from traction.sim.profiles import RampProfile, Sines

CELL = 0.005


def _drive(
    memory: TerrainMemory, profile: Sines | None, x_end: float, step_at: float = 0.0
) -> None:
    """Write wheel 1's pass over ``[0, x_end]``: a sine profile's exact angle, curvature and
    height, or (``profile`` None) level ground with a 30 mm step at ``step_at`` (a face two
    cells wide)."""
    for k in range(round(x_end / CELL) + 1):
        x = k * CELL
        if profile is None:
            rise = 0.03 * min(max((x - step_at) / (2 * CELL), 0.0), 1.0)
            on_face = step_at < x <= step_at + 2 * CELL
            gamma = math.atan(0.03 / (2 * CELL)) if on_face else 0.0
            memory.write(1, x, gamma, 1e-4, 0.0, 1e-4, rise)
            continue
        y, d1, d2 = (float(v) for v in profile.derivatives(x))
        kappa = d2 / (1 + d1 * d1) ** 1.5
        memory.write(1, x, math.atan(d1), 1e-4, kappa, 1e-4, y)


def test_the_memory_predicts_the_chord_rules_error_on_smooth_ground_and_across_a_step() -> None:
    memory = TerrainMemory(CELL)
    profile = Sines.of([0.06], [1.5], [0.3])  # slopes to ±14°, curvature to 1.1 /m
    _drive(memory, profile, 2.0)

    def angle_and_curvature(x: float) -> tuple[float, float, float]:
        y, d1, d2 = (float(v) for v in profile.derivatives(x))
        return y, math.atan(d1), d2 / (1 + d1 * d1) ** 1.5

    for start in np.arange(0.0, 1.45, 0.1):
        x0, x1 = float(start), float(start) + 0.5
        (y0, g0, k0), (y1, g1, k1) = angle_and_curvature(x0), angle_and_curvature(x1)
        length = math.hypot(x1 - x0, y1 - y0)
        rule = 0.5 * (g0 + g1) + length * (k0 - k1) / 12.0
        expected = math.atan2(y1 - y0, x1 - x0) - rule
        assert memory.chord_error(1, x0, x1) == pytest.approx(expected, abs=1e-9)
        assert abs(expected) < math.radians(0.5)  # the rule is good on smooth ground ...
    # ... thanks to its curvature term, which is not small here (a wrong sign would show).
    assert max(
        abs(0.5 * (angle_and_curvature(x)[2] - angle_and_curvature(x + 0.5)[2]) / 12.0)
        for x in np.arange(0.0, 1.45, 0.1)
    ) > math.radians(1.0)
    step = TerrainMemory(CELL)
    _drive(step, None, 0.6, step_at=0.3)
    # Both ends on level ground, the face between: the rule says level, the chord climbs.
    error = step.chord_error(1, 0.2, 0.34)
    assert error == pytest.approx(math.atan2(0.03, 0.14), abs=1e-9)
    assert step.chord_error(1, 0.0, 0.14) == pytest.approx(0.0, abs=1e-12)  # before the step


def test_the_chord_check_needs_the_wheel_at_both_ends() -> None:
    memory = TerrainMemory(CELL)
    _drive(memory, None, 0.5, step_at=0.3)
    assert memory.chord_error(1, 0.45, 0.6) is None  # not yet at the far end
    assert memory.chord_error(0, 0.1, 0.3) is None  # the other wheel wrote nothing
    # The leading end is read from the one written cell next to it.
    assert memory.chord_error(1, 0.2, 0.5 + 0.4 * CELL) is not None
    assert memory.read(0, 0.5 + 0.4 * CELL) is None  # where a memory reading needs both


def test_a_chord_gate_keeps_a_step_between_the_wheels_from_tilting_both_angles() -> None:
    """A steep 40 mm face on a 0.14 m wheelbase, both wheels on level ground either side of it:
    the chord rule alone says both stand on an 18° slope; with the gate the memory under
    the rear wheel decides, and the error there is far smaller."""
    noise = SensorNoise(pitch_std=math.radians(0.5), speed_std=0.002)
    profile = RampProfile(math.radians(60), start=0.5, blend=0.01, length=0.015)
    truth = PlanarPair(profile, wheelbase=0.14).trajectory(np.arange(0.0, 16.0, 0.01), 0.05)
    straddle = (truth.u_rear < 0.49) & (truth.u_front > 0.54)
    errors = {}
    for gate in (None, 2.0):
        worst = []
        for seed in range(3):
            log = measure(truth, noise, np.random.default_rng(seed))
            est = ContactEKF(0.14, noise, chord_gate=gate).run(log)
            both = np.hstack(
                [
                    (est.gamma_rear - truth.gamma_rear)[straddle],
                    (est.gamma_front - truth.gamma_front)[straddle],
                ]
            )
            worst.append(math.sqrt(float(np.mean(both**2))))
        errors[gate] = max(worst)
    assert errors[None] > math.radians(20.0)  # the failure the gate is for
    assert errors[2.0] < 0.5 * errors[None]


def test_chord_gate_is_checked() -> None:
    noise = SensorNoise(pitch_std=0.01, speed_std=0.002)
    with pytest.raises(ConfigError, match="chord_gate"):
        ContactEKF(0.5, noise, chord_gate=0.0)
    assert ContactEKF(0.5, noise, chord_gate=2.0, memory=False).chord_gate is None


def test_reading_budgets_count_per_distance_and_from_a_bucket() -> None:
    from traction.estimation.budget import DistanceCount, ReadingBucket, reading_weakening

    count = DistanceCount(0.05)
    # No reading until 1/100 of the length, then as much of a reading as travelled.
    assert [count.weakening(1e-4) for _ in range(4)] == [None] * 4
    assert count.weakening(1e-4) == pytest.approx(0.05 / 5e-4)
    assert count.travel == 0.0
    assert count.weakening(0.2) == 1.0  # a step longer than the length: one reading
    bucket = ReadingBucket(0.004, 250.0)
    assert bucket.tokens == 250.0  # full at the start
    # Steps paying for their own readings spend them, and the bucket stays full (less the
    # one reading in hand: what it gains past its capacity is lost).
    assert [bucket.spend(0.004, 1.0) for _ in range(3)] == [1.0] * 3
    assert bucket.tokens == pytest.approx(249.0)
    # Standing still (no travel) it lives on its savings, then stops reading.
    spent = [bucket.spend(0.0, 1.0) for _ in range(250)]
    assert spent[:249] == [1.0] * 249 and spent[249] is None
    assert bucket.tokens == pytest.approx(0.0, abs=1e-9)
    # Half a reading's travel: read at half weight (twice the variance).
    assert bucket.spend(0.002, 1.0) == pytest.approx(2.0)
    assert reading_weakening(0.005, 50.0) == pytest.approx(4.0)  # 200 Hz counted as 50 Hz
    assert reading_weakening(0.02, 50.0) == 1.0 and reading_weakening(0.02, None) == 1.0


def test_the_memory_offset_learns_the_mean_disagreement_over_its_length() -> None:
    from traction.estimation.memory import MemoryOffset

    offset = MemoryOffset(0.25, gap=0.02)
    taken = []
    for _ in range(500):  # 1 m in 2 mm steps, the memory reading 0.1 rad off every step
        offset.advance(0.002)
        taken.append(offset.learn(0, 0.1))
    assert taken[0] == 0.0 and taken[-1] == pytest.approx(0.1 * (1 - math.exp(-4.0)), rel=0.02)
    assert offset.offset[1] == 0.0  # per wheel
    # After a stretch without readings the offset has faded, and only the step counts.
    for _ in range(100):
        offset.advance(0.002)  # 0.2 m unread
    offset.advance(0.002)
    faded = offset.learn(0, 0.1)
    assert faded == pytest.approx(offset.offset[0] - (1 - math.exp(-0.002 / 0.25)) * (0.1 - faded))
    assert faded < taken[-1] * math.exp(-0.19 / 0.25)


def test_a_memory_reading_carries_its_inflated_and_odometry_widened_variance() -> None:
    # var γ read = weakening · (inflation · var γ written + (κ · odometry_std · l)²): the
    # odometry's lag moves the place read along a curved path (nothing checked it).
    noise = SensorNoise(math.radians(1.0), 0.01)
    est = ContactEKF(0.8, noise, memory_inflation=20.0, odometry_std=0.05, memory_rate=None)
    est.reset()
    gamma, var, kappa, kvar = 0.1, 1e-4, 0.7, 2e-3
    for k in range(200):  # the front wheel's record of 0.4 m
        est.memory.write(1, 0.002 * k, gamma, var, kappa, kvar, 0.0)
    est._x_rear = 0.2
    readings = est._memory_readings(0.0, 0.1, 0.1)
    rear = [r for r in readings if r[0] == 3]  # (the rear angle's state index)
    assert len(rear) == 1
    _, _, value, gvar, kvalue, kvar_read = rear[0]
    assert (value, kvalue) == pytest.approx((gamma, kappa))
    assert gvar == pytest.approx(20.0 * var + (kappa * 0.05 * 0.8) ** 2)
    assert kvar_read == pytest.approx(20.0 * kvar)


def test_a_horizon_keeps_every_cell_within_it_and_bounds_the_memory() -> None:
    """Driving 100 m with cells of 1 cm and a 2 m horizon: every cell within 2 m of the last
    write is still there (read back exactly), none further than 4 m, and the memory never
    holds more than 4 horizons of cells (without one it grew by a cell per write for ever)."""
    import copy

    memory = TerrainMemory(0.01, horizon=2.0)
    sizes = []
    for k in range(10_000):
        x = 0.01 * k
        memory.write(1, x, 1e-3 * k, 1e-6, 0.0, 0.0)
        sizes.append(len(memory._cells[1]))
    assert max(sizes) <= 4 * 200 + 1
    x_last = 0.01 * 9_999
    for k in range(9_999 - 200, 9_999):  # within the horizon: read back exactly
        seen = memory.read(0, 0.01 * k + 0.004)  # the rear wheel reads what the front wrote
        assert seen is not None and seen[0] == pytest.approx(1e-3 * (k + 0.4), abs=1e-12)
    assert all(abs(i * 0.01 - x_last) <= 4.0 + 1e-9 for i in memory._cells[1])
    assert memory.read(0, 10.0) is None  # 90 m back: forgotten
    twin = copy.deepcopy(memory)  # a fork keeps the horizon
    assert twin.horizon == 2.0 and twin._cells[1] == memory._cells[1]
    everything = TerrainMemory(0.01)
    for k in range(5_000):
        everything.write(1, 0.01 * k, 0.0, 1e-6, 0.0, 0.0)
    assert len(everything._cells[1]) == 5_000


def test_the_pair_filter_memory_has_a_horizon_of_50_wheelbases() -> None:
    est = ContactEKF(0.5, SensorNoise(0.01, 0.01))
    assert est.memory.horizon == pytest.approx(25.0)


@pytest.mark.parametrize(
    ("cell", "horizon"), [(0.0, None), (math.nan, None), (0.01, math.nan), (0.01, -1.0)]
)
def test_the_memory_refuses_a_cell_or_horizon_that_is_no_length(
    cell: float, horizon: float | None
) -> None:
    with pytest.raises(ConfigError, match="must be a length > 0"):
        TerrainMemory(cell, horizon)
