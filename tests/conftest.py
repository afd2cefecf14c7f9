"""Shared fixtures: a short planar scenario with exact truth and a noisy log."""

from __future__ import annotations

import math

import numpy as np
import pytest

from traction.estimation import PairLog, SensorNoise
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import Sines

NOISE = SensorNoise(pitch_std=math.radians(3.0), speed_std=0.002)


def without_pitch_rate(log: PairLog) -> PairLog:
    """The same log with its pitch-rate column dropped (as if there were no gyro)."""
    return PairLog(log.t, log.pitch, log.v_rear, log.v_front, None, log.gamma_rear, log.gamma_front)


@pytest.fixture(scope="session")
def planar_truth() -> PairTruth:
    """20 s over an undulating terrain at 50 Hz, l = 1 m, r = 0.1 m."""
    profile = Sines.of([0.165, 0.055, 0.022], [6.0, 2.9, 1.6], [0.0, 1.0, 2.5])
    pair = PlanarPair(profile, wheelbase=1.0, wheel_radius=0.1)
    return pair.trajectory(np.arange(0.0, 20.0, 0.02), 0.2)


@pytest.fixture
def noisy_log(planar_truth: PairTruth) -> PairLog:
    return measure(planar_truth, NOISE, np.random.default_rng(0))
