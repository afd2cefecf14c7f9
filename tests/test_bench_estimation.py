"""The paper benchmark: a short form runs in CI, the full 20 seeds under -m slow."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from traction.bench.estimation import (
    MAP_SMOOTHER,
    SINGLE,
    SMOOTHER,
    VARIANTS,
    load_planar_scenario,
    render_markdown,
    run_estimation_bench,
)
from traction.errors import ConfigError
from traction.estimation import PAIR_ESTIMATORS
from traction.sim.planar import measure


def test_scenario_is_the_papers() -> None:
    sc = load_planar_scenario()
    truth = sc.truth()
    assert sc.vehicle.wheelbase == 1.0 and sc.vehicle.rear_speed == 0.2
    assert sc.sampling.rate == 50.0
    assert math.degrees(float(truth.pitch.max() - truth.pitch.min())) == pytest.approx(30, abs=1)


def test_short_benchmark_ranks_the_estimators() -> None:
    bench = run_estimation_bench(load_planar_scenario(), seeds=2, variants=("paper",))
    ekf, paper, flat = (bench.row("paper", n) for n in ("ekf", "ekf-paper", "flat"))
    for wheel in ("rear", "front"):
        assert getattr(ekf, wheel)[0] < getattr(paper, wheel)[0] < getattr(flat, wheel)[0]
    smoother = bench.row("paper", SMOOTHER)
    assert smoother.front[0] < ekf.front[0]
    assert ekf.front[0] < bench.row("paper", SINGLE).front[0]  # the sign hypotheses help
    mapped, map_smoother = bench.row("paper", "ekf-map"), bench.row("paper", MAP_SMOOTHER)
    assert mapped.rear[0] < ekf.rear[0]  # the map carries the front's ground to the rear
    assert mapped.front[0] < paper.front[0]
    assert map_smoother.front[0] < mapped.front[0]
    text = render_markdown(bench, "traction bench estimation --seeds 2")
    assert "| ekf |" in text and "| ekf-map |" in text and "1.60" in text


def test_a_gyro_improves_the_online_front_wheel() -> None:
    """The gyro variant (not the paper's setup) measures the pitch rate the front wheel's angle
    otherwise has to be inferred from by differentiating a 3° noisy pitch."""
    bench = run_estimation_bench(
        load_planar_scenario(), seeds=2, estimators=("ekf",), variants=("paper", "gyro")
    )
    without, with_gyro = bench.row("paper", "ekf"), bench.row("gyro", "ekf")
    assert with_gyro.front[0] < 0.6 * without.front[0]
    text = render_markdown(bench, "traction bench estimation --seeds 2")
    assert "Paper noise plus a gyro" in text


@pytest.mark.parametrize(("name", "limit", "within"), [("ekf", 1.0, 0.95), ("ekf-map", 1.5, 0.85)])
def test_the_filters_standard_deviations_are_not_overconfident(
    name: str, limit: float, within: float
) -> None:
    """The σ an estimate carries means something: on the benchmark (paper noise, R at 150 %)
    the RMS of error/σ is 0.56–0.61 for ``ekf`` and 0.97–1.03 for ``ekf-map`` over 10 seeds
    (docs/results/estimation-std-calibration.md; seed 0: 0.61 / 0.59 and 1.17 / 1.05, with
    100 % and 91 % / 95 % of samples within 2σ). Half the σ would push either over its limit.
    """
    sc = load_planar_scenario()
    truth = sc.truth()
    true = sc.true_noise(truth, "paper")
    log = measure(truth, true, np.random.default_rng(0))
    est = PAIR_ESTIMATORS.make(name, sc.vehicle.wheelbase, true.scaled(sc.noise.r_factor))
    result = est.run(log)
    late = result.t >= result.t[0] + sc.sampling.transient
    for gamma, std, actual in (
        (result.gamma_rear, result.gamma_rear_std, truth.gamma_rear),
        (result.gamma_front, result.gamma_front_std, truth.gamma_front),
    ):
        z = ((gamma - actual) / std)[late]
        assert math.sqrt(float(np.mean(z**2))) < limit
        assert float(np.mean(np.abs(z) < 2.0)) > within


def test_targets_follow_the_scenario_and_survive_a_partial_run() -> None:
    sc = load_planar_scenario()
    sc = dataclasses.replace(
        sc,
        reference=dataclasses.replace(sc.reference, paper_rms_rear_deg=9.5, paper_rms_front_deg=9),
        noise=dataclasses.replace(sc.noise, speed_std_fraction=0.07),
    )
    bench = run_estimation_bench(
        sc, seeds=1, estimators=("ekf",), variants=("paper",), smoother=False
    )
    text = render_markdown(bench, "test")
    assert "≤ 1.0° RMS on both wheels" in text  # no smoother row: the other verdicts remain
    assert "within 1.5× of the smoother" not in text
    assert "reported 9.50° rear / 9.00° front: rear met, front met" in text
    assert "1.65" not in text and "σv = 7 % of the front-speed range" in text


def test_unknown_variant_is_rejected_with_the_choices() -> None:
    with pytest.raises(ConfigError, match="paper, hard, gyro"):
        run_estimation_bench(load_planar_scenario(), seeds=1, variants=("papr",))


@pytest.mark.slow
def test_full_benchmark_over_twenty_seeds() -> None:
    bench = run_estimation_bench(load_planar_scenario(), seeds=20)
    for variant in VARIANTS:
        ekf, paper = bench.row(variant, "ekf"), bench.row(variant, "ekf-paper")
        assert ekf.rear[0] < paper.rear[0] and ekf.front[0] < paper.front[0]


def test_a_trial_scenario_given_to_the_benchmark_says_which_format_it_needs() -> None:
    from importlib import resources

    from traction.errors import ConfigError

    ref = resources.files("traction.trials") / "presets" / "incline-20.toml"
    with resources.as_file(ref) as path, pytest.raises(ConfigError, match="not a valid planar"):
        load_planar_scenario(path)
