"""Terrains: validation, exact queries, and the PyBullet geometry against the analytic surface."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator

import numpy as np
import pybullet as p
import pytest

from traction.errors import ConfigError
from traction.rover import RockerBogie
from traction.sim.profiles import StepProfile
from traction.sim.terrain import (
    Bumps,
    Flat,
    FrictionMap,
    FrictionRegion,
    Ramp,
    Rough,
    Step,
    Terrain,
    TerrainGrid,
    Undulating,
)
from traction.sim.urdf import load_rover, pivot_height

MICRO = RockerBogie.preset("fsrl-microrover")
HALF_TRACK = 0.5 * MICRO.track_width
GRID = TerrainGrid(x_start=-0.5, x_end=2.5, width=0.8, wheel_radius=MICRO.wheel_radius)


@pytest.fixture
def client() -> Iterator[int]:
    cid = p.connect(p.DIRECT)
    yield cid
    p.disconnect(cid)


def smooth_terrains() -> dict[str, Terrain]:
    return {
        "flat": Flat(level=0.02),
        "ramp": Ramp(math.radians(20.0), start=0.5),
        "undulating": Undulating((0.02, 0.008), (0.8, 0.3), (0.0, 1.0), start=0.2),
        "bumps": Bumps((0.6, 1.5), (0.03, -0.02), (0.2, 0.4)),
        "rough": Rough.generate(np.random.default_rng(3), 0.12),
        "rough-two-tracks": Rough.generate(
            np.random.default_rng(4), 0.12, independent_sides=True, track_half_width=HALF_TRACK
        ),
        "rough-friction": Rough.generate(
            np.random.default_rng(5),
            0.12,
            friction_map=FrictionMap.of((0.8, 1.1, 0.3), (1.1, 1.6, 0.5)),
        ),
    }


def _rays_down(cid: int, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hit heights [m] and slope angles from the hit normals [rad] of vertical rays."""
    starts = [(float(a), float(b), 5.0) for a, b in zip(x, y, strict=True)]
    ends = [(float(a), float(b), -5.0) for a, b in zip(x, y, strict=True)]
    hits = p.rayTestBatch(starts, ends, physicsClientId=cid)
    assert all(h[0] >= 0 for h in hits), "a ray missed the terrain"
    z = np.array([h[3][2] for h in hits])
    normals = np.array([h[4] for h in hits])
    return z, np.arctan2(-normals[:, 0], normals[:, 2])


# -- validation ------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("build", "name"),
    [
        (lambda: Flat(level=math.nan), "level"),
        (lambda: Ramp(math.nan), "angle"),
        (lambda: Ramp(math.radians(95.0)), "angle"),
        (lambda: Ramp(0.3, start=math.inf), "start"),
        (lambda: Ramp(0.3, blend=-0.1), "blend"),
        (lambda: Ramp(0.3, length=0.0), "length"),
        (lambda: Undulating((0.01,), (0.0,)), "wavelengths"),
        (lambda: Undulating((0.01,), (-1.0,)), "wavelengths"),
        (lambda: Undulating((math.nan,), (1.0,)), "amplitudes"),
        (lambda: Undulating((0.01,), (1.0,), fade=-1.0), "fade"),
        (lambda: Undulating((0.01, 0.02), (1.0,)), "same length"),
        (lambda: Step(math.nan), "step_height"),
        (lambda: Step(0.0), "step_height"),
        (lambda: Step(0.02, start=math.nan), "start"),
        (lambda: Bumps((1.0,), (0.02,), (0.0,)), "widths"),
        (lambda: Bumps((1.0,), (math.nan,), (0.1,)), "heights"),
        (lambda: Bumps((1.0, 2.0), (0.02,), (0.1,)), "same length"),
        (lambda: FrictionRegion(2.0, 1.0, 0.5), "x_start"),
        (lambda: FrictionRegion(0.0, math.nan, 0.5), "x_end"),
        (lambda: FrictionRegion(0.0, 1.0, -0.1), "mu"),
        (lambda: FrictionRegion(0.0, 1.0, math.nan), "mu"),
        (lambda: FrictionMap(default=-1.0), "default"),
        (lambda: FrictionMap.of((0.0, 1.0, 0.5), (0.5, 2.0, 0.3)), "overlap"),
        (lambda: TerrainGrid(MICRO.wheel_radius, x_start=3.0, x_end=1.0), "x_start"),
        (lambda: TerrainGrid(MICRO.wheel_radius, width=0.0), "width"),
        (lambda: TerrainGrid(MICRO.wheel_radius, max_cell_x=-0.01), "max_cell_x"),
        (lambda: TerrainGrid(MICRO.wheel_radius, slope_tolerance=math.nan), "slope_tolerance"),
        (lambda: Rough.generate(np.random.default_rng(0), -0.1), "slope_rms"),
        (lambda: Rough.generate(np.random.default_rng(0), 0.1, shortest=3.0), "shortest"),
        (lambda: Rough.generate(np.random.default_rng(0), 0.1, hurst=1.5), "hurst"),
        (
            lambda: Rough.generate(np.random.default_rng(0), 0.1, independent_sides=True),
            "track_half_width",
        ),
        (lambda: Flat(track_half_width=-0.1), "track_half_width"),
    ],
)
def test_invalid_parameters_raise_naming_them(build: object, name: str) -> None:
    with pytest.raises(ConfigError, match=name):
        build()  # type: ignore[operator]


def test_side_must_be_left_or_right() -> None:
    with pytest.raises(ConfigError, match="side"):
        Flat().profile(2)


# -- exact queries ---------------------------------------------------------------------------------


def test_profiles_are_shared_on_2d_terrains() -> None:
    for terrain in smooth_terrains().values():
        left, right = terrain.profile(0), terrain.profile(1)
        assert (left is right) == terrain.is_2d
    two = smooth_terrains()["rough-two-tracks"]
    assert not two.is_2d
    x = np.linspace(0.0, 2.0, 50)
    assert np.max(np.abs(two.profile(0).height(x) - two.profile(1).height(x))) > 1e-3


def test_rough_is_reproducible_from_the_generator() -> None:
    a = Rough.generate(np.random.default_rng(11), 0.1)
    b = Rough.generate(np.random.default_rng(11), 0.1)
    c = Rough.generate(np.random.default_rng(12), 0.1)
    x = np.linspace(0.0, 3.0, 200)
    np.testing.assert_array_equal(a.height(x, 0.0), b.height(x, 0.0))
    assert np.max(np.abs(a.height(x, 0.0) - c.height(x, 0.0))) > 1e-3


def test_queries_are_the_profiles_on_2d_terrains() -> None:
    x = np.linspace(-0.5, 2.5, 301)
    for terrain in smooth_terrains().values():
        if not terrain.is_2d:
            continue
        profile = terrain.profile(0)
        for y in (-0.3, 0.0, 0.2):
            np.testing.assert_array_equal(terrain.height(x, y), profile.height(x))
            np.testing.assert_array_equal(terrain.slope(x, y), profile.slope(x))


def test_two_track_blend() -> None:
    terrain = smooth_terrains()["rough-two-tracks"]
    h = HALF_TRACK
    x = np.linspace(0.0, 2.5, 101)
    left, right = terrain.profile(0), terrain.profile(1)
    for y in (0.5 * h, h, 3.0 * h):  # the left profile from the middle half outwards
        np.testing.assert_array_equal(terrain.height(x, y), left.height(x))
        np.testing.assert_array_equal(terrain.slope(x, y), left.slope(x))
        np.testing.assert_array_equal(terrain.height(x, -y), right.height(x))
    # Smooth across y: a monotone blend between the two, continuous at the ends.
    ys = np.linspace(-h, h, 401)
    z = terrain.height(x[40], ys)
    lo, hi = sorted((float(left.height(x[40])), float(right.height(x[40]))))
    assert np.all((z >= lo - 1e-15) & (z <= hi + 1e-15))
    assert np.max(np.abs(np.diff(z))) < 2.0 * abs(hi - lo) / 400 * 1.875 + 1e-12
    # slope is the exact x derivative of height, everywhere.
    xx, yy = np.meshgrid(np.linspace(0.5, 2.0, 31), np.linspace(-2 * h, 2 * h, 17))
    step = 1e-6
    numeric = (terrain.height(xx + step, yy) - terrain.height(xx - step, yy)) / (2 * step)
    np.testing.assert_allclose(terrain.slope(xx, yy), numeric, atol=1e-6)


def test_friction_queries() -> None:
    terrain = Flat(friction_map=FrictionMap.of((1.0, 1.5, 0.3), (2.0, 2.5, 0.5), default=0.9))
    x = np.array([0.0, 1.0, 1.2, 1.5, 1.99, 2.0, 2.49, 2.5, 3.0])
    np.testing.assert_array_equal(
        terrain.friction(x, 0.1), [0.9, 0.3, 0.3, 0.9, 0.9, 0.5, 0.5, 0.9, 0.9]
    )


def test_step_profile_meaning_at_the_face() -> None:
    step = Step(0.03, start=1.0)
    x = np.array([0.5, 1.0 - 1e-9, 1.0, 1.0 + 1e-9, 1.5])
    np.testing.assert_array_equal(step.height(x, 0.0), [0.0, 0.0, 0.03, 0.03, 0.03])
    np.testing.assert_array_equal(step.slope(x, 0.0), [0.0, 0.0, math.inf, 0.0, 0.0])
    assert float(step.profile(0).angle(1.0)) == pytest.approx(0.5 * math.pi)
    assert float(StepProfile(-0.02, 1.0).slope(1.0)) == -math.inf
    assert step.edge == (1.0, 0.03)


# -- PyBullet geometry -----------------------------------------------------------------------------


def test_heightfield_conventions(client: int) -> None:
    """PyBullet heightfield layout, on which the terrain builder relies: datum i + j·rows, rows
    along x, centred on the body origin in x, y and at (max + min)/2 in z."""
    rows, cols, sx, sy = 5, 3, 0.5, 0.25
    data = [1.0 + 0.1 * i + 0.01 * j for j in range(cols) for i in range(rows)]
    shape = p.createCollisionShape(
        p.GEOM_HEIGHTFIELD,
        meshScale=[sx, sy, 1.0],
        heightfieldData=data,
        numHeightfieldRows=rows,
        numHeightfieldColumns=cols,
        physicsClientId=client,
    )
    p.createMultiBody(0, shape, basePosition=[0.0, 0.0, 0.0], physicsClientId=client)
    mid = 0.5 * (max(data) + min(data))
    i, j = np.meshgrid(np.arange(rows - 1) + 0.25, np.arange(cols - 1) + 0.5)
    x = (i.ravel() - 0.5 * (rows - 1)) * sx
    y = (j.ravel() - 0.5 * (cols - 1)) * sy
    z, _ = _rays_down(client, x, y)
    expected = 1.0 + 0.1 * i.ravel() + 0.01 * j.ravel() - mid
    np.testing.assert_allclose(z, expected, atol=1e-6)


@pytest.mark.parametrize("name", list(smooth_terrains()))
def test_simulated_surface_matches_the_exact_one(client: int, name: str) -> None:
    terrain = smooth_terrains()[name]
    bodies = terrain.build(client, GRID)
    rng = np.random.default_rng(0)
    for y0 in (HALF_TRACK, -HALF_TRACK):
        x = rng.uniform(GRID.x_start + 0.01, GRID.x_end - 0.01, 400)
        y = y0 + rng.uniform(-0.02, 0.02, x.size)
        z, angle = _rays_down(client, x, y)
        np.testing.assert_allclose(z, terrain.height(x, y), atol=1e-3)  # within 1 mm
        error = np.degrees(np.abs(angle - np.arctan(terrain.slope(x, y))))
        assert error.max() < 1.0, f"ray-normal slope off by {error.max():.3f}° at y={y0}"

    # A sphere placed where it would touch the exact surface: Bullet's contact normal and
    # distance for it agree with the analytic slope and height.
    radius = MICRO.wheel_radius
    sphere = p.createCollisionShape(p.GEOM_SPHERE, radius=radius, physicsClientId=client)
    for x0 in rng.uniform(GRID.x_start + 0.1, GRID.x_end - 0.1, 40):
        z0, d1, _ = terrain.surface(x0, HALF_TRACK)
        normal = np.array([-float(d1), 1.0]) / math.hypot(1.0, float(d1))
        centre = [x0 + radius * normal[0], HALF_TRACK, float(z0) + radius * normal[1]]
        probe = p.createMultiBody(0, sphere, basePosition=centre, physicsClientId=client)
        points = [
            cp for b in bodies for cp in p.getClosestPoints(probe, b, 0.01, physicsClientId=client)
        ]
        closest = min(points, key=lambda cp: cp[8])
        assert abs(closest[8]) < 1e-3
        n = closest[7]  # normal on the terrain, towards the sphere
        error = math.degrees(abs(math.atan2(-n[0], n[2]) - math.atan(float(d1))))
        assert error < 1.0, f"contact normal off by {error:.3f}° at x={x0:.3f}"
        p.removeBody(probe, physicsClientId=client)


def test_cells_follow_the_curvature() -> None:
    ramp = Ramp(math.radians(20.0), start=1.0, blend=0.1)
    tiles = ramp.heightfield_tiles(GRID)
    assert tiles[0].x_start == GRID.x_start
    assert tiles[-1].x_end == GRID.x_end
    for a, b in itertools.pairwise(tiles):
        assert a.x_end == b.x_start
    coarse = [t for t in tiles if t.cell_x == GRID.cell_x_max]
    fine = [t for t in tiles if t.cell_x < GRID.cell_x_max]
    assert coarse
    assert fine
    assert all(t.x_start <= 1.0 and t.x_end >= 1.1 for t in fine)  # the rounded corner only
    # The facet slope error bound holds on every tile.
    for terrain in (*smooth_terrains().values(), ramp):
        for tile in terrain.heightfield_tiles(GRID):
            x = np.linspace(tile.x_start, tile.x_end, 2001)
            curvature = max(np.max(np.abs(terrain.profile(s).derivatives(x)[2])) for s in (0, 1))
            assert tile.cell_x * curvature <= GRID.slope_tolerance * (1 + 1e-9)
            assert tile.cell_x <= GRID.cell_x_max
    assert TerrainGrid.for_rover(MICRO).cell_x_max == pytest.approx(MICRO.wheel_radius / 4)


@pytest.mark.parametrize("rise", [0.03, -0.02])
def test_step_has_a_vertical_face(client: int, rise: float) -> None:
    step = Step(rise, start=1.0)
    step.build(client, GRID)
    # Horizontal rays towards the face from the lower tread's side hit it at x = start.
    z = 0.5 * rise
    ys = [-0.2, 0.0, HALF_TRACK]
    if rise > 0:
        starts, ends = [(0.0, y, z) for y in ys], [(2.0, y, z) for y in ys]
    else:
        starts, ends = [(2.0, y, z) for y in ys], [(0.0, y, z) for y in ys]
    for hit in p.rayTestBatch(starts, ends, physicsClientId=client):
        assert hit[0] >= 0
        assert hit[3][0] == pytest.approx(1.0, abs=1e-6)
        np.testing.assert_allclose(hit[4], [-math.copysign(1.0, rise), 0.0, 0.0], atol=1e-6)
    x = np.array([0.5, 0.99, 1.01, 2.0])
    heights, angles = _rays_down(client, x, np.full_like(x, HALF_TRACK))
    np.testing.assert_allclose(heights, step.height(x, 0.0), atol=1e-6)
    np.testing.assert_allclose(angles, 0.0, atol=1e-6)


@pytest.mark.parametrize(
    "terrain",
    [
        Flat(friction_map=FrictionMap.of((0.5, 1.0, 0.3), (1.0, 1.4, 0.55), default=0.9)),
        Step(0.02, start=0.8, friction_map=FrictionMap.of((0.5, 1.0, 0.3), default=0.9)),
        Rough.generate(
            np.random.default_rng(1),
            0.1,
            friction_map=FrictionMap.of((0.5, 1.0, 0.3), (1.0, 1.4, 0.55), default=0.9),
        ),
    ],
    ids=["flat", "step", "rough"],
)
def test_friction_per_region_reads_back(client: int, terrain: Terrain) -> None:
    bodies = terrain.build(client, GRID)
    spans = []
    for body in bodies:
        lo, hi = p.getAABB(body, physicsClientId=client)
        mu = p.getDynamicsInfo(body, -1, physicsClientId=client)[1]
        mid = 0.5 * (lo[0] + hi[0])
        assert mu == pytest.approx(float(terrain.friction(mid, 0.0)))
        spans.append((lo[0], hi[0]))
    spans.sort()
    assert spans[0][0] == pytest.approx(GRID.x_start, abs=1e-6)
    assert spans[-1][1] == pytest.approx(GRID.x_end, abs=1e-6)
    edges = {round(e, 6) for span in spans for e in span}
    assert {0.5, 1.0}.issubset(edges)
    if len(terrain.friction_map.regions) > 1:
        assert 1.4 in edges


def test_tile_seams_are_continuous(client: int) -> None:
    """Heights either side of every seam agree with the exact surface and with each other."""
    terrain = smooth_terrains()["rough-friction"]
    terrain.build(client, GRID)
    seams = [t.x_end for t in terrain.heightfield_tiles(GRID)][:-1]
    assert len(seams) >= 2
    eps = 1e-5
    for seam in seams:
        x = np.array([seam - eps, seam + eps])
        z, _ = _rays_down(client, x, np.full(2, HALF_TRACK))
        np.testing.assert_allclose(z, terrain.height(x, HALF_TRACK), atol=1e-6)


def test_rover_crosses_friction_seams_smoothly(client: int) -> None:
    """Seams between boxes do not jolt a rolling rover: its height stays put on flat tiles."""
    p.setGravity(0.0, 0.0, -MICRO.gravity, physicsClientId=client)
    edges = np.arange(0.1, 0.7, 0.05)
    regions = tuple((a, b, 0.8) for a, b in itertools.pairwise(edges))
    terrain = Flat(friction_map=FrictionMap.of(*regions, default=0.8))
    bodies = terrain.build(client, GRID)
    assert len(bodies) >= 12
    handle = load_rover(client, MICRO, (0.0, 0.0, pivot_height(MICRO) + 1e-3))
    wheels = list(handle.wheel_joints)
    heights = []
    # Torque enough to cross every seam in 3 s: the reflected motor inertia (rover.motor_inertia)
    # triples the rover's effective mass under wheel torque.
    torque = 0.016
    for step in range(3 * 240):
        p.setJointMotorControlArray(
            handle.body_id, wheels, p.TORQUE_CONTROL, forces=[torque] * 6, physicsClientId=client
        )
        p.stepSimulation(physicsClientId=client)
        if step > 120:
            heights.append(
                p.getBasePositionAndOrientation(handle.body_id, physicsClientId=client)[0]
            )
    track = np.array(heights)
    assert track[-1, 0] + MICRO.rear_axle[0] > edges[-1]  # all wheels crossed all seams
    assert np.ptp(track[:, 2]) < 1e-4
