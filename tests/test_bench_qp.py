"""The control-loop benchmark: exact placement on the terrain, determinism, the CLI."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from traction.bench.qp import (
    drive_sequence,
    place_side,
    render_markdown,
    run_qp_bench,
    terrain_pair,
)
from traction.cli import main
from traction.rover import PRESETS, RockerBogie, SidePose
from traction.sim.planar import PlanarPair


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_every_wheel_rests_on_the_terrain(name: str) -> None:
    rover = RockerBogie.preset(name)
    profile = terrain_pair(rover, seed=3, slope_rms=0.25)[0]
    pair = PlanarPair(profile, rover.bogie_wheelbase, rover.wheel_radius)
    for u in np.linspace(0.5, 2.0, 7):
        placed = place_side(rover, profile, float(u))
        pose = SidePose(0.0, placed.rocker_pitch, placed.bogie_pitch - placed.rocker_pitch)
        axles = rover.side_geometry(pose, origin=placed.rocker_pivot).axles
        # Each axle is on the wheel-centre curve, at its own contact, with the terrain's slope.
        np.testing.assert_allclose(axles, pair.centre(placed.contacts)[0], atol=1e-9)
        np.testing.assert_allclose(placed.contact_angles, profile.angle(placed.contacts))
        assert placed.contacts[0] < placed.contacts[1] < placed.contacts[2]


def test_the_drive_is_deterministic_smooth_and_uses_the_differential() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    steps = drive_sequence(rover, duration=1.0)
    again = drive_sequence(rover, duration=1.0)
    assert len(steps) == 50
    for a, b in zip(steps, again, strict=True):
        assert a.poses == b.poses
        np.testing.assert_array_equal(a.contact_angles, b.contact_angles)
    gamma = np.array([s.contact_angles for s in steps])
    assert np.max(np.abs(np.diff(gamma, axis=0))) < 0.02  # slowly varying at 50 Hz
    for step in steps:  # opposite rocker angles: the body pitch is their mean
        left, right = step.poses
        assert left.body_pitch == right.body_pitch
        assert left.rocker_angle == pytest.approx(-right.rocker_angle, abs=1e-12)


def test_the_benchmark_reports_every_path() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    bench = run_qp_bench(rover, duration=0.2)
    calls = 2 * bench.steps
    assert [len(p.us) for p in bench.paths] == [calls] * 4
    assert all(p.found == calls for p in bench.paths)
    assert bench.max_ratio_gap < 1e-5  # every path reaches the same optimum
    assert bench.paths[0].per_call_ratio >= 1.0  # wall time includes OSQP's own
    text = render_markdown(bench, "traction bench qp --duration 0.2")
    assert "traction bench qp --duration 0.2" in text
    assert text.count("\n| (") == 4


def test_bench_qp_command_writes_the_results(tmp_path: Path) -> None:
    out = tmp_path / "qp.md"
    result = CliRunner().invoke(main, ["bench", "qp", "--duration", "0.1", "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert "median" in out.read_text()
    bad = CliRunner().invoke(main, ["bench", "qp", "--rover", "sojurner", "-o", str(out)])
    assert bad.exit_code == 1
    assert "did you mean 'sojourner'" in bad.output
