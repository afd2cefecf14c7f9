"""RockerBogie presets, validation and side kinematics."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from traction.errors import ConfigError, UnknownNameError
from traction.rover import PRESETS, RockerBogie, SidePose, SideRates


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_are_valid_and_documented(name: str) -> None:
    rover = RockerBogie.preset(name)
    assert rover.notes
    assert rover.total_mass == pytest.approx(2 * rover.side_mass)
    axles = rover.side_geometry(rover.settled_pose()).axles
    np.testing.assert_allclose(axles[:, 1], axles[0, 1], atol=1e-9)  # level on flat ground


def test_paper_rover_numbers() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    assert rover.bogie_wheelbase == pytest.approx(0.14)
    assert rover.top_speed == pytest.approx(0.08)


def test_sojourner_numbers() -> None:
    rover = RockerBogie.preset("sojourner")
    assert rover.total_mass == pytest.approx(11.5)
    assert 2 * rover.wheel_radius == pytest.approx(0.13)
    axles = rover.side_geometry(SidePose()).axles
    length = axles[2, 0] - axles[0, 0] + 2 * rover.wheel_radius
    assert length == pytest.approx(0.63, abs=0.01)


def test_unknown_preset_suggests() -> None:
    with pytest.raises(UnknownNameError, match="did you mean 'sojourner'"):
        RockerBogie.preset("sojurner")


def test_overrides() -> None:
    rover = RockerBogie.preset("sojourner", gravity=3.71)
    assert rover.side_weight == pytest.approx(rover.side_mass * 3.71)
    # A misspelt field was Python's bare TypeError from dataclasses.replace.
    with pytest.raises(UnknownNameError, match="did you mean 'wheel_radius'"):
        RockerBogie.preset("sojourner", wheel_radus=0.1)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"wheel_radius": 0.0}, "wheel_radius must be > 0"),
        ({"body_mass": -1.0}, "body_mass must be > 0"),
        ({"wheel_radius": 0.08}, "overlap"),
        ({"body_cg": (0.5, 0.0)}, "outside the wheel support"),
        ({"rear_axle": (0.1, -0.08)}, "rear axle must be behind"),
        ({"front_axle": (-0.01, -0.02)}, "front axle ahead"),
        ({"min_normal_force": 100.0}, "min_normal_force"),
        ({"track_width": 0.01}, "track_width"),
        ({"middle_axle": (math.nan, 0.0)}, "finite"),
        ({"gravity": True}, "gravity must be a number > 0"),
        ({"body_mass": "4"}, "body_mass must be a number > 0"),
    ],
)
def test_validation(changes: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        replace(RockerBogie.preset("fsrl-microrover"), **changes)


def test_numpy_scalars_are_taken_as_plain_floats() -> None:
    rover = replace(RockerBogie.preset("fsrl-microrover"), wheel_radius=np.float32(0.035))
    assert type(rover.wheel_radius) is float
    assert rover.wheel_radius == pytest.approx(0.035)


def test_link_pitches_and_points() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    pose = SidePose(0.1, 0.2, -0.3)
    g = rover.side_geometry(pose, origin=(1.0, 2.0))
    assert g.rocker_pitch == pytest.approx(0.3)
    assert g.bogie_pitch == pytest.approx(0.0)
    # distances are preserved by any pose
    assert np.linalg.norm(g.axles[0] - g.bogie_pivot) == pytest.approx(rover.rear_link_length)
    assert np.linalg.norm(g.axles[2] - g.axles[1]) == pytest.approx(rover.bogie_wheelbase)
    np.testing.assert_allclose(g.rocker_pivot, [1.0, 2.0])


def _points(
    rover: RockerBogie, pose: SidePose, rates: SideRates, v0: np.ndarray, s: float
) -> np.ndarray:
    """Axles after moving for a time ``s`` at the given rates."""
    p = SidePose(
        pose.body_pitch + s * rates.body_pitch_rate,
        pose.rocker_angle + s * rates.rocker_rate,
        pose.bogie_angle + s * rates.bogie_rate,
    )
    return rover.side_geometry(p, origin=s * v0).axles


def test_axle_velocities_match_finite_differences() -> None:
    rover = RockerBogie.preset("sojourner")
    rng = np.random.default_rng(0)
    for _ in range(20):
        pose = SidePose(*rng.uniform(-0.4, 0.4, 3))
        rates = SideRates(*rng.uniform(-1.0, 1.0, 3))
        v0 = rng.uniform(-0.2, 0.2, 2)
        h = 1e-6
        numeric = (_points(rover, pose, rates, v0, h) - _points(rover, pose, rates, v0, -h)) / (
            2 * h
        )
        np.testing.assert_allclose(rover.axle_velocities(pose, rates, v0), numeric, atol=1e-7)
