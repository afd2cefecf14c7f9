"""Full-length closed-loop comparisons (-m slow); CI runs shorter forms in test_trials (two
seeds of incline-20: traction-qp + ekf against the wheel-pi baseline)."""

from __future__ import annotations

import statistics

import pytest

from traction.trials.parallel import run_many
from traction.trials.runner import TrialSpec
from traction.trials.scenario import load_scenario


@pytest.mark.slow
def test_traction_qp_with_truth_slips_less_than_the_wheel_pi_baseline_on_incline_20() -> None:
    sc = load_scenario("incline-20")
    seeds = range(3)
    baseline = run_many([TrialSpec(sc, "flat", "wheel-pi", s) for s in seeds], workers=2)
    oracle = run_many([TrialSpec(sc, "truth", "traction-qp", s) for s in seeds], workers=2)
    assert all(s.success for s in baseline + oracle)
    assert statistics.fmean(s.mean_slip_all for s in oracle) < statistics.fmean(
        s.mean_slip_all for s in baseline
    )
