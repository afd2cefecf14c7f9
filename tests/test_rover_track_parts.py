"""The one-track check's parts, each on its documented behaviour: the helpers (filling,
medians, the fit's cells and degrees of freedom), the noise floor, the mirror fits, the radius
search's logic and the sentences, on small synthetic logs (flat ground, constant wheel rates,
white noise on the angles) or hand-made fits. (From a mutation review, session 32: each test
kills a mutation the rest of the suite missed.)"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from tests.test_rover_track import ROVER
from traction.estimation import (
    JointSignFit,
    RoverLog,
    SignSuspicion,
    check_track,
    joint_sign_fits,
    joint_sign_suspicions,
    rover_track,
    wheel_radius_fit,
)
from traction.estimation.rover_track import (
    FLOOR_LENGTHS,
    RADIUS_SCALES,
    SIGN_CLASSES,
    RadiusFit,
    TrackCheck,
    _fill,
    _fit_track,
    _length,
    _median3,
    _radius_probe,
    _radius_residual,
    track_residual,
)

SPEED = 0.04  # [m/s], half the rover's top speed


@pytest.fixture(autouse=True)
def _one_blas_thread() -> Iterator[None]:
    """The module's own solves run on one BLAS thread; so do these tests' direct calls (on a
    busy machine a multithreaded solve takes up to 200 ms)."""
    with rover_track._one_blas_thread():
        yield


def _flat_log(
    n: int = 1000,
    dt: float = 0.02,
    pitch_noise: float = 0.0,
    rocker_noise: float = 0.0,
    bogie_noise: tuple[float, float] = (0.0, 0.0),
    seed: int = 0,
) -> RoverLog:
    """A rover driving at :data:`SPEED` over flat ground, white noise on the angles."""
    rng = np.random.default_rng(seed)
    return RoverLog(
        t=dt * np.arange(n),
        pitch=pitch_noise * rng.normal(size=n),
        rocker_angles=rocker_noise * rng.normal(size=(n, 2)),
        bogie_angles=np.asarray(bogie_noise) * rng.normal(size=(n, 2)),
        wheel_rates=np.full((n, 6), SPEED / ROVER.wheel_radius),
    )


def test_fill_carries_forward_and_the_first_value_back() -> None:
    nan = math.nan
    values = np.array([[nan, nan], [1.0, nan], [nan, nan], [2.0, nan]])
    np.testing.assert_array_equal(_fill(values), [[1, 0], [1, 0], [1, 0], [2, 0]])


def test_a_log_starting_with_a_dropout_is_still_fitted() -> None:
    """The first row's angles missing: the axles are back-filled, not NaN throughout."""
    log = _flat_log(bogie_noise=(0.01, 0.01))
    log.pitch[0] = math.nan
    residual, rows, travel = track_residual(log, ROVER, 0)
    assert math.isfinite(residual) and rows == len(log) - 1 and travel > 0.7


def test_median3_is_nanmedian() -> None:
    rng = np.random.default_rng(1)
    values = rng.normal(size=(200, 3))
    values[rng.random((200, 3)) < 0.4] = math.nan
    expected = np.nanmedian(np.where(np.all(np.isnan(values), axis=1)[:, None], 0.0, values), 1)
    expected[np.all(np.isnan(values), axis=1)] = math.nan
    np.testing.assert_allclose(_median3(values), expected, equal_nan=True)
    np.testing.assert_array_equal(_median3(np.array([[1.0, math.nan, 3.0]])), [2.0])


def _axle_rows(n: int, distance: float, sigma: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Three axles 0.14 m apart along ``distance`` of a sine track, noise ``sigma`` [m]."""
    rng = np.random.default_rng(seed)
    x = np.linspace(0.0, distance, n)[:, None] + np.array([-0.14, 0.0, 0.14])
    z = 0.01 * np.sin(2.0 * np.pi * x / 0.5) + rng.normal(0.0, sigma, (n, 3))
    return x, z


def test_the_track_has_at_least_two_rows_per_cell() -> None:
    x, z = _axle_rows(100, 2.0, 1e-3, seed=0)
    cell = _fit_track(x, z, 1e-3, 0.01, 0.035)[3]
    assert cell >= 2.0 * float(np.ptp(x)) / 100


def test_the_residual_is_per_degree_of_freedom() -> None:
    """With the cells visited and the offsets counted off, the RMS of white height noise
    about the true track comes out at the noise's standard deviation."""
    sigma = 1e-3
    x, z = _axle_rows(1000, 2.0, sigma, seed=0)
    rms = _fit_track(x, z, _length(ROVER) / 75.0, 0.01, 0.035)[0]
    assert rms == pytest.approx(sigma, rel=0.05)


def test_the_travel_is_the_speed_times_the_time_elapsed() -> None:
    """Constant speed on flat ground: the rear axle's track spans speed times the time from
    the first row fitted to the last (no slope to correct for)."""
    log = _flat_log(n=500)
    _, rows, travel = track_residual(log, ROVER, 0)
    assert rows == 500
    assert travel == pytest.approx(SPEED * float(log.t[-1] - log.t[0]), rel=1e-6)


def test_the_noise_floor_counts_the_bogie_noise() -> None:
    sigma = 0.01
    [left, right] = joint_sign_fits(_flat_log(bogie_noise=(sigma, sigma)), ROVER)
    for fit in (left, right):
        assert fit.floor_m == pytest.approx(FLOOR_LENGTHS * _length(ROVER) * sigma, rel=0.2)


def test_a_class_is_the_better_of_its_two_mirror_fits() -> None:
    """Every angle negated is the mirror: each class's residual comes out the same."""
    log = _flat_log(pitch_noise=0.01, rocker_noise=0.02, bogie_noise=(0.03, 0.02), seed=3)
    mirrored = RoverLog(
        t=log.t,
        pitch=-log.pitch,
        rocker_angles=-log.rocker_angles,
        bogie_angles=-log.bogie_angles,
        wheel_rates=log.wheel_rates,
    )
    for fit, mirror in zip(
        joint_sign_fits(log, ROVER), joint_sign_fits(mirrored, ROVER), strict=True
    ):
        assert fit.residuals_m == mirror.residuals_m
    here = track_residual(log, ROVER, 0, (1.0, 1.0, -1.0, 1.0))[0]
    there = track_residual(log, ROVER, 0, (-1.0, -1.0, 1.0, 1.0))[0]
    bogie = SIGN_CLASSES.index(("bogie",))
    assert joint_sign_fits(log, ROVER)[0].residuals_m[bogie] == pytest.approx(min(here, there))


def _fit(residuals: dict[int, float], floor: float = 0.0, side: str = "l") -> JointSignFit:
    """A side's fit: 10 mm in every class but those given."""
    values = tuple(residuals.get(k, 1e-2) for k in range(len(SIGN_CLASSES)))
    return JointSignFit(side, values, 500, 1.0, floor)


def test_below_the_noise_floor_the_logged_signs_fit() -> None:
    bogie = SIGN_CLASSES.index(("bogie",))
    quiet = _fit({0: 1e-3, bogie: 1e-4}, floor=1e-3)
    assert quiet.logged_fits and quiet.fits_with(frozenset())
    assert not _fit({0: 1e-3, bogie: 1e-4}).logged_fits
    assert not _fit({0: 1e-3, bogie: 1e-4}).fits_with(frozenset())


def test_the_radius_residual_is_the_rms_over_the_sides() -> None:
    log = _flat_log(bogie_noise=(0.01, 0.04), seed=2)
    left, right = (track_residual(log, ROVER, k)[0] for k in (0, 1))
    assert right > 2.0 * left
    both = _radius_residual(log, ROVER, [0, 1], 1.0)
    assert both == pytest.approx(math.sqrt((left**2 + right**2) / 2.0), rel=1e-12)


Residual = Callable[..., float]


def _fake_residual(shape: Callable[[float], float]) -> Residual:
    """A radius residual ``shape(scale)`` times 1 mm on the left and 2 mm on the right,
    combined as an RMS."""

    def residual(
        log: RoverLog, rover: object, sides: list[int], scale: float, lengths: float = 2.4
    ) -> float:
        values = [(1e-3, 2e-3)[k] * shape(scale) for k in sides]
        return float(np.sqrt(np.mean(np.square(values))))

    return residual


def _v_shape(lower: float, upper: float) -> Callable[[float], float]:
    """Least at a scale of 0.7, rising with these weights on the squared log below and above."""
    return lambda s: 1.0 + (lower if s < 0.7 else upper) * math.log(s / 0.7) ** 2


def test_the_radius_search_refines_between_the_grid_points(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    shape = _v_shape(10.0, 10.0)
    monkeypatch.setattr(rover_track, "_radius_residual", _fake_residual(shape))
    fit = wheel_radius_fit(_flat_log(), ROVER)
    assert fit is not None and fit.off
    assert fit.best_scale == pytest.approx(0.7, rel=0.03)
    rms = math.sqrt((1e-3**2 + 2e-3**2) / 2.0)
    np.testing.assert_allclose(fit.residuals_m, [rms * shape(s) for s in RADIUS_SCALES])


def test_a_residual_falling_to_the_longest_radius_is_no_verdict(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(rover_track, "_radius_residual", _fake_residual(lambda s: 1.0 / s))
    assert wheel_radius_fit(_flat_log(), ROVER) is None


def test_a_radius_minimum_flat_on_one_side_is_no_verdict(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(rover_track, "_radius_residual", _fake_residual(_v_shape(10.0, 0.1)))
    assert wheel_radius_fit(_flat_log(), ROVER) is None


def test_the_probe_bisects_to_the_smallest_judged_radius(monkeypatch: pytest.MonkeyPatch) -> None:
    """Radii below 0.6 not judged: the lower probe of 0.7 lands within 4 % above 0.6."""

    def residual(
        log: RoverLog, rover: object, sides: list[int], scale: float, lengths: float = 2.4
    ) -> float:
        return scale if scale >= 0.6 else math.inf

    monkeypatch.setattr(rover_track, "_radius_residual", residual)
    log = _flat_log(n=10)
    assert 0.6 <= _radius_probe(log, ROVER, [0], 0.7, 1.0 / 1.4) <= 0.6 * 1.04
    assert _radius_probe(log, ROVER, [0], 0.7, 1.4) == pytest.approx(0.98)
    monkeypatch.setattr(rover_track, "_radius_residual", lambda *a, **k: math.inf)
    assert math.isinf(_radius_probe(log, ROVER, [0], 0.7, 1.0 / 1.4))


def test_only_a_judged_radius_is_off() -> None:
    assert RadiusFit((1.0,), (1e-3,), 2.0, 1e-3, 3e-3).off
    assert not RadiusFit((1.0,), (1e-3,), 2.0, 1e-3, math.inf).off


def test_a_radius_of_half_the_wheels_asks_about_the_diameter() -> None:
    def warnings(scale: float) -> list[str]:
        fit = RadiusFit((1.0,), (1e-3,), scale, 1e-3, 3e-3)
        return TrackCheck((), (), fit, ROVER).warnings()

    [half] = warnings(0.5)
    assert "wheel radius of 0.0175 m" in half and "(is it the diameter?)" in half, half
    [double] = warnings(2.0)
    assert "wheel radius of 0.07 m" in double and "diameter" not in double, double


def test_up_to_four_columns_are_flipped_at_once() -> None:
    """Left wheel rates and bogie, right wheel rates and rocker: four columns."""
    left = _fit({SIGN_CLASSES.index(("omega", "bogie")): 1e-3}, side="l")
    right = _fit({SIGN_CLASSES.index(("omega", "rocker")): 1e-3}, side="r")
    [suspicion] = joint_sign_suspicions(_flat_log(n=10), ROVER, [left, right])
    assert suspicion.alternatives == (("bogie_l", "omega_l", "rocker_r", "omega_r"),)


def test_a_warning_for_both_sides_gives_each_sides_figures() -> None:
    suspicion = SignSuspicion(("l", "r"), (("pitch",),), (3e-3, 4e-3), (1e-3, 2e-3))
    [warning] = TrackCheck((), (suspicion,), None, ROVER).warnings()
    assert "left 3 mm RMS against 1 mm, right 4 mm RMS against 2 mm" in warning, warning


def test_the_summary_gives_the_residual_as_logged() -> None:
    bogie = SIGN_CLASSES.index(("bogie",))
    check = TrackCheck((_fit({0: 3e-3, bogie: 1e-3}),), (), None, ROVER)
    assert "(RMS as logged: left 3 mm)" in check.summary(), check.summary()


def test_the_radius_is_fitted_on_the_sides_whose_signs_are_not_in_doubt(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    bogie = SIGN_CLASSES.index(("bogie",))
    fits = [_fit({bogie: 1e-3}, side="l"), _fit({0: 1e-3}, side="r")]
    given: list[list[int]] = []
    monkeypatch.setattr(rover_track, "joint_sign_fits", lambda log, rover: fits)
    monkeypatch.setattr(
        rover_track, "wheel_radius_fit", lambda log, rover, sides: given.append(sides)
    )
    check_track(_flat_log(n=10), ROVER)
    assert given == [[1]]


def test_a_side_is_fitted_on_its_own_wheel_rates() -> None:
    """The left wheels stand, the right ones drive: only the right side is judged."""
    log = _flat_log(bogie_noise=(0.01, 0.01))
    log.wheel_rates[:, :3] = 0.0
    assert [f.side for f in joint_sign_fits(log, ROVER)] == ["r"]


def test_the_geometrys_radius_is_judged_on_the_sign_checks_travel(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A log travelling two rover lengths at the geometry's radius: too little for the
    radius search (2.4), enough for the geometry's own radius (1.2, as the sign check)."""
    shape = _v_shape(10.0, 10.0)
    fake = _fake_residual(lambda s: shape(s * 0.7 / 1.7))  # least at 1.7

    def residual(
        log: RoverLog, rover: object, sides: list[int], scale: float, lengths: float = 2.4
    ) -> float:
        return fake(log, rover, sides, scale) if 2.0 * scale >= lengths else math.inf

    monkeypatch.setattr(rover_track, "_radius_residual", residual)
    fit = wheel_radius_fit(_flat_log(), ROVER)
    assert fit is not None and math.isinf(fit.residuals_m[RADIUS_SCALES.index(1.0)])
    assert fit.best_scale == pytest.approx(1.7, rel=0.03)
    assert fit.given_m == pytest.approx(fake(_flat_log(n=10), ROVER, [0, 1], 1.0))
