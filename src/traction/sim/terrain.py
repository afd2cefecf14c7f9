"""Terrains: analytic 2.5-D ground shapes with friction maps, and their PyBullet geometry.

A terrain is a surface ``z = f(x, y)`` over the world plane (x forward along the path, y left,
z up). Its shape comes from the analytic profiles of :mod:`traction.sim.profiles`, one under each
wheel track, so that the exact queries (:meth:`Terrain.height`, :meth:`Terrain.slope`,
:meth:`Terrain.profile`) and the simulated ground never disagree beyond the grid's interpolation.

Two tracks
    On a 2-D terrain the surface does not depend on y and both tracks share one profile. Where the
    left and right profiles differ (:class:`Rough` with independent sides) the surface is the right
    profile for ``y <= −h/2``, the left profile for ``y >= h/2`` and a quintic smoothstep blend
    ``s f_L + (1 − s) f_R`` with ``s = s((y + h/2) / h)`` in between, ``h = track_half_width``. It
    is thus constant across y beyond the middle half of the track, and each wheel (at ``y = ±h``,
    narrower than ``h``) rolls on its own profile exactly.

Friction
    :class:`FrictionMap` gives μ per region along x. The geometry is split into separate bodies
    (tiles) at the region boundaries, each with ``lateralFriction = μ``. Bullet multiplies the two
    bodies' coefficients, so the wheels must have ``lateralFriction = 1`` (as
    :func:`traction.sim.urdf.load_rover` sets) for the terrain's μ to be the contact's.

Geometry
    :class:`Flat` and :class:`Step` are built of boxes (a step has a real vertical face); the other
    terrains of heightfields, whose cells follow the local curvature (:class:`TerrainGrid`). A
    PyBullet heightfield is centred on its origin: vertex ``i`` of ``numHeightfieldRows`` lies at
    ``x = (i − (rows − 1)/2)·meshScale[0]``, vertex ``j`` of ``numHeightfieldColumns`` at
    ``y = (j − (cols − 1)/2)·meshScale[1]``, datum ``i + j·rows``, and the heights are shifted by
    ``(max + min)/2``; :func:`_heightfield_tile` relies on all three (checked in the tests).
    Tiles share their seam vertices, sampled from the same function at the same x, so the surface
    is continuous across seams. TinyRenderer draws no heightfields; boxes get plain visuals.

Known Bullet artefact
    Bullet generates contacts per body and per triangle, so a wheel crossing an edge (between two
    tiles, or between two triangles inside a heightfield) briefly touches that edge with a
    slightly tilted normal, although the surface is continuous. Measured with the microrover's
    sphere wheels rolling on level ground: jolts of ~20 µm in body height at box seams, ~60 µm on
    a level heightfield, and on heightfields a spurious rolling resistance of about 1 % of the
    weight on level ground and more on rough ground (the rover covers 0.63 m instead of 0.99 m on
    boxes under the same small torque). Keep this in mind when reading rolling resistance or slip
    at very small traction.
"""

from __future__ import annotations

import abc
import itertools
import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import ConfigError
from ..rover import RockerBogie
from .bullet import p
from .profiles import (
    Bumps as BumpsProfile,
)
from .profiles import (
    FlatProfile,
    FractalProfile,
    Profile,
    RampProfile,
    Sines,
    StepProfile,
)

__all__ = [
    "Bumps",
    "Flat",
    "FrictionMap",
    "FrictionRegion",
    "HeightfieldTile",
    "Ramp",
    "Rough",
    "Step",
    "Terrain",
    "TerrainGrid",
    "Undulating",
]

FloatArray = NDArray[np.float64]

LEFT, RIGHT = 0, 1

#: Smallest heightfield cell along x [m], whatever the curvature asks for.
MIN_CELL = 0.5e-3


def _finite(owner: str, name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{owner}: {name} must be a number, got {value!r}") from None
    if not math.isfinite(value):
        raise ConfigError(f"{owner}: {name} must be a finite number, got {value!r}")
    return value


def _positive(owner: str, name: str, value: float, unit: str) -> float:
    value = _finite(owner, name, value)
    if value <= 0.0:
        raise ConfigError(f"{owner}: {name} must be > 0 {unit}, got {value!r}")
    return value


# -- friction --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class FrictionRegion:
    """Friction coefficient ``mu`` on ``x_start <= x < x_end``.

    Attributes:
        x_start: In [m].
        x_end: In [m], greater than ``x_start``.
        mu: Coulomb friction coefficient, ``>= 0``.
    """

    x_start: float
    x_end: float
    mu: float

    def __post_init__(self) -> None:
        owner = "friction region"
        _finite(owner, "x_start", self.x_start)
        _finite(owner, "x_end", self.x_end)
        if not self.x_start < self.x_end:
            raise ConfigError(
                f"{owner}: x_start ({self.x_start}) must be below x_end ({self.x_end}); swap them"
            )
        mu = _finite(owner, "mu", self.mu)
        if mu < 0.0:
            raise ConfigError(f"{owner}: mu must be >= 0, got {self.mu!r}")


@dataclass(frozen=True)
class FrictionMap:
    """Friction coefficient per region along x, ``default`` elsewhere.

    Attributes:
        regions: Non-overlapping regions (any order; kept sorted by ``x_start``).
        default: μ outside every region, ``>= 0``.
    """

    regions: tuple[FrictionRegion, ...] = ()
    default: float = 0.8

    def __post_init__(self) -> None:
        mu = _finite("friction map", "default", self.default)
        if mu < 0.0:
            raise ConfigError(f"friction map: default must be >= 0, got {self.default!r}")
        regions = tuple(sorted(self.regions, key=lambda r: r.x_start))
        for a, b in itertools.pairwise(regions):
            if b.x_start < a.x_end:
                raise ConfigError(
                    f"friction map: regions [{a.x_start}, {a.x_end}) and [{b.x_start}, {b.x_end}) "
                    "overlap; make each x_start >= the previous region's x_end"
                )
        object.__setattr__(self, "regions", regions)

    @classmethod
    def of(cls, *regions: tuple[float, float, float], default: float = 0.8) -> FrictionMap:
        """Build from ``(x_start, x_end, mu)`` triples [m, m, -]."""
        return cls(tuple(FrictionRegion(*r) for r in regions), default=default)

    def mu(self, x: ArrayLike) -> FloatArray:
        """μ at ``x`` [m] (vectorised)."""
        x = np.asarray(x, dtype=float)
        out = np.full(x.shape, float(self.default))
        for region in self.regions:
            out = np.where((x >= region.x_start) & (x < region.x_end), region.mu, out)
        return out

    def tiles(self, x_start: float, x_end: float) -> list[tuple[float, float, float]]:
        """Split ``[x_start, x_end]`` into consecutive ``(x0, x1, mu)`` pieces of constant μ."""
        cuts = {x_start, x_end}
        for region in self.regions:
            cuts.update(c for c in (region.x_start, region.x_end) if x_start < c < x_end)
        edges = sorted(cuts)
        return [(a, b, float(self.mu(0.5 * (a + b)))) for a, b in itertools.pairwise(edges)]


# -- build extent and resolution -------------------------------------------------------------------


@dataclass(frozen=True)
class TerrainGrid:
    """Extent and resolution of the PyBullet geometry of a terrain.

    Along x, the ground is cut into segments of at most ``segment_length``; a segment's heightfield
    cell is ``cell_x_max / k`` with the smallest integer k >= 1 for which ``cell · max|∂²z/∂x²| <=
    slope_tolerance`` on that segment (but not below 0.5 mm), so that a facet's slope differs
    from the exact slope anywhere in its cell by at most ``slope_tolerance``. ``cell_x_max`` is
    ``max_cell_x``, by default a quarter of the wheel radius (8.75 mm for a 35 mm wheel). Along y
    the cell is ``max_cell_y`` on 2-D terrains and at most ``track_half_width / 8`` where the
    tracks differ.

    Attributes:
        wheel_radius: Smallest wheel radius that will drive on it, in [m] (no default: the
            rover's, see :meth:`for_rover`).
        x_start: Rear end of the ground in [m].
        x_end: Front end of the ground in [m].
        width: Ground width along y, centred on y = 0, in [m].
        max_cell_x: Upper bound on the cell length along x in [m]; None for ``wheel_radius / 4``.
        max_cell_y: Upper bound on the cell width along y in [m].
        slope_tolerance: Largest slope error of a facet in [rad].
        segment_length: Length of the stretches whose cell is chosen separately, in [m].
        depth: Thickness of boxes below the lowest surface point in [m].
    """

    wheel_radius: float
    x_start: float = -1.0
    x_end: float = 4.0
    width: float = 1.0
    max_cell_x: float | None = None
    max_cell_y: float = 0.05
    slope_tolerance: float = math.radians(0.5)
    segment_length: float = 0.25
    depth: float = 0.1

    def __post_init__(self) -> None:
        owner = "terrain grid"
        _finite(owner, "x_start", self.x_start)
        _finite(owner, "x_end", self.x_end)
        if not self.x_start < self.x_end:
            raise ConfigError(
                f"{owner}: x_start ({self.x_start}) must be below x_end ({self.x_end}); swap them"
            )
        _positive(owner, "width", self.width, "m")
        _positive(owner, "wheel_radius", self.wheel_radius, "m")
        if self.max_cell_x is not None:
            _positive(owner, "max_cell_x", self.max_cell_x, "m")
        _positive(owner, "max_cell_y", self.max_cell_y, "m")
        _positive(owner, "slope_tolerance", self.slope_tolerance, "rad")
        _positive(owner, "segment_length", self.segment_length, "m")
        _positive(owner, "depth", self.depth, "m")

    @property
    def cell_x_max(self) -> float:
        """Coarsest cell along x [m]: ``max_cell_x``, or a quarter of the wheel radius."""
        return self.wheel_radius / 4.0 if self.max_cell_x is None else self.max_cell_x

    @classmethod
    def for_rover(
        cls,
        rover: RockerBogie,
        x_start: float = -1.0,
        x_end: float = 4.0,
        width: float | None = None,
    ) -> TerrainGrid:
        """A grid for ``rover``: its wheel radius, and a width of four track widths by default."""
        return cls(
            x_start=x_start,
            x_end=x_end,
            width=4.0 * rover.track_width if width is None else width,
            wheel_radius=rover.wheel_radius,
        )


# -- the terrain base ------------------------------------------------------------------------------


def _smoothstep(u: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Quintic smoothstep s(u) on [0, 1] (clipped) and ds/du."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2), 30.0 * u**2 * (1.0 - u) ** 2


@dataclass(frozen=True)
class Terrain(abc.ABC):
    """A 2.5-D terrain ``z = f(x, y)`` with a friction map (see the module docstring).

    Attributes:
        friction_map: μ per region along x.
        track_half_width: Half the rover's track width [m] (``rover.track_width / 2``); needed
            only where the left and right profiles differ, to place the blend between the tracks.
    """

    friction_map: FrictionMap = field(default_factory=FrictionMap, kw_only=True)
    track_half_width: float | None = field(default=None, kw_only=True)

    def __post_init__(self) -> None:
        name = type(self).__name__
        if self.track_half_width is not None:
            _positive(name, "track_half_width", self.track_half_width, "m")
        if not self.is_2d and self.track_half_width is None:
            raise ConfigError(
                f"{name}: the left and right tracks differ, so track_half_width is needed to "
                "blend between them; pass track_half_width=rover.track_width / 2"
            )

    @abc.abstractmethod
    def profile(self, side: int) -> Profile:
        """The exact profile under the left (0) or right (1) wheel track."""

    @property
    def is_2d(self) -> bool:
        """Whether both tracks share one profile (the surface does not depend on y)."""
        return self.profile(LEFT) is self.profile(RIGHT)

    def _check_side(self, side: int) -> int:
        if side not in (LEFT, RIGHT):
            raise ConfigError(f"side must be 0 (left) or 1 (right), got {side!r}")
        return side

    def _blend(self, y: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Weight of the left profile at y and its y derivative [1/m]."""
        if self.track_half_width is None:  # pragma: no cover - rejected at construction
            raise ConfigError("track_half_width is needed to blend two tracks")
        h = self.track_half_width
        s, ds = _smoothstep((y + 0.5 * h) / h)
        return s, ds / h

    def surface(self, x: ArrayLike, y: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Height z [m], ∂z/∂x [-] and ∂²z/∂x² [1/m] at (x, y) [m] (broadcast together)."""
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        left = self.profile(LEFT).derivatives(xa)
        if self.is_2d:
            return left[0], left[1], left[2]
        right = self.profile(RIGHT).derivatives(xa)
        w, _ = self._blend(ya)
        z, d1, d2 = (w * lv + (1.0 - w) * r for lv, r in zip(left, right, strict=True))
        return z, d1, d2

    def height(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Exact surface height z(x, y) in [m]."""
        return self.surface(x, y)[0]

    def slope(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Exact slope along the path ∂z/∂x (dimensionless) at (x, y) [m]."""
        return self.surface(x, y)[1]

    def grid_heights(self, xs: ArrayLike, ys: ArrayLike) -> FloatArray:
        """Heights [m] on the grid ``xs`` × ``ys`` [m], shape ``(len(ys), len(xs))``.

        Same values as :meth:`height` on the meshgrid, but each profile is evaluated once per x.
        """
        xa, ya = np.asarray(xs, dtype=float), np.asarray(ys, dtype=float)
        left = self.profile(LEFT).height(xa)
        if self.is_2d:
            return np.broadcast_to(left, (ya.size, xa.size)).copy()
        right = self.profile(RIGHT).height(xa)
        w, _ = self._blend(ya)
        result: FloatArray = w[:, None] * left[None, :] + (1.0 - w[:, None]) * right[None, :]
        return result

    def friction(self, x: ArrayLike, y: ArrayLike) -> FloatArray:
        """Friction coefficient μ at (x, y) [m]; it depends on x only."""
        xa, _ = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        return self.friction_map.mu(xa)

    # -- PyBullet ------------------------------------------------------------------------------
    def cell_y(self, grid: TerrainGrid) -> float:
        """Heightfield cell width along y [m] for ``grid`` (see :class:`TerrainGrid`)."""
        dy = grid.max_cell_y
        if self.track_half_width is not None and not self.is_2d:
            dy = min(dy, self.track_half_width / 8.0)
        return min(dy, 0.5 * grid.width)

    def cell_x(self, grid: TerrainGrid, x_start: float, x_end: float) -> float:
        """Heightfield cell length along x [m] on ``[x_start, x_end]`` (see :class:`TerrainGrid`):
        the largest ``grid.cell_x_max / k`` (k = 1, 2, …) whose facets meet ``grid.slope_tolerance``
        there."""
        base = grid.cell_x_max
        samples = max(2, math.ceil((x_end - x_start) / MIN_CELL) + 1)
        xs = np.linspace(x_start, x_end, samples)
        curvature = max(
            float(np.max(np.abs(self.profile(side).derivatives(xs)[2]))) for side in (LEFT, RIGHT)
        )
        divisor = max(1, math.ceil(curvature * base / grid.slope_tolerance))
        return max(base / divisor, MIN_CELL)

    def heightfield_tiles(self, grid: TerrainGrid) -> list[HeightfieldTile]:
        """The heightfield bodies :meth:`build` creates: one per run of equal friction and cell.

        Each friction tile is cut into segments of at most ``grid.segment_length``; each segment
        gets :meth:`cell_x` from its own curvature, and neighbours with equal cells are merged, so
        that only curved stretches pay for a fine grid.
        """
        dy = self.cell_y(grid)
        tiles: list[HeightfieldTile] = []
        for x0, x1, mu in self.friction_map.tiles(grid.x_start, grid.x_end):
            count = max(1, math.ceil((x1 - x0) / grid.segment_length))
            edges = [x0 + (x1 - x0) * k / count for k in range(count)] + [x1]
            for a, b in itertools.pairwise(edges):
                dx = self.cell_x(grid, a, b)
                last = tiles[-1] if tiles else None
                if last is not None and last.x_end == a and last.mu == mu and last.cell_x == dx:
                    tiles[-1] = replace(last, x_end=b)
                else:
                    tiles.append(HeightfieldTile(a, b, dx, dy, mu))
        return tiles

    def build(self, client_id: int, grid: TerrainGrid) -> list[int]:
        """Create the ground in PyBullet world ``client_id``; return the new body ids.

        Static bodies with their ``lateralFriction``: the :meth:`heightfield_tiles` unless the
        terrain builds boxes.
        """
        bodies = []
        for tile in self.heightfield_tiles(grid):
            body = _heightfield_tile(client_id, self, tile, grid.width)
            _set_friction(client_id, body, tile.mu)
            bodies.append(body)
        return bodies


@dataclass(frozen=True)
class HeightfieldTile:
    """One heightfield body.

    Attributes:
        x_start: In [m].
        x_end: In [m].
        cell_x: Largest cell length along x in [m] (the tile's own is ``length / ceil(length /
            cell_x)``, so that vertices land on both ends).
        cell_y: Largest cell width along y in [m].
        mu: Friction coefficient.
    """

    x_start: float
    x_end: float
    cell_x: float
    cell_y: float
    mu: float


def _set_friction(client_id: int, body: int, mu: float) -> None:
    p.changeDynamics(
        body,
        -1,
        lateralFriction=mu,
        rollingFriction=0.0,
        spinningFriction=0.0,
        restitution=0.0,
        physicsClientId=client_id,
    )


def _heightfield_tile(client_id: int, terrain: Terrain, tile: HeightfieldTile, width: float) -> int:
    """A static heightfield body sampling ``terrain`` on ``tile`` × [−width/2, width/2]."""
    x0, x1 = tile.x_start, tile.x_end
    rows = math.ceil((x1 - x0) / tile.cell_x) + 1
    cols = max(2, math.ceil(width / tile.cell_y) + 1)
    xs = np.linspace(x0, x1, rows)
    ys = np.linspace(-0.5 * width, 0.5 * width, cols)
    z = terrain.grid_heights(xs, ys)  # (cols, rows): datum index i + j * rows
    base = 0.5 * (float(z.max()) + float(z.min()))
    data = (z - base).astype(np.float32).ravel()
    shape = p.createCollisionShape(
        p.GEOM_HEIGHTFIELD,
        meshScale=[(x1 - x0) / (rows - 1), width / (cols - 1), 1.0],
        heightfieldData=data.tolist(),
        numHeightfieldRows=rows,
        numHeightfieldColumns=cols,
        physicsClientId=client_id,
    )
    # The shape re-centres the stored heights on (max + min) / 2; data are float32 of z − base.
    stored = data.astype(np.float64)
    offset = 0.5 * (float(stored.max()) + float(stored.min()))
    return int(
        p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            basePosition=[0.5 * (x0 + x1), 0.0, base + offset],
            physicsClientId=client_id,
        )
    )


def _box(
    client_id: int, x0: float, x1: float, width: float, top: float, bottom: float, rgba: list[float]
) -> int:
    """A static box [x0, x1] × [−width/2, width/2] × [bottom, top]."""
    half = [0.5 * (x1 - x0), 0.5 * width, 0.5 * (top - bottom)]
    shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=client_id)
    visual = p.createVisualShape(
        p.GEOM_BOX, halfExtents=half, rgbaColor=rgba, physicsClientId=client_id
    )
    return int(
        p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=shape,
            baseVisualShapeIndex=visual,
            basePosition=[0.5 * (x0 + x1), 0.0, 0.5 * (top + bottom)],
            physicsClientId=client_id,
        )
    )


def _tile_colour(mu: float) -> list[float]:
    """Grey, bluer for lower friction."""
    shade = float(np.clip(mu, 0.0, 1.0))
    return [0.45 + 0.2 * shade, 0.45 + 0.2 * shade, 0.7 - 0.1 * shade, 1.0]


# -- concrete terrains -----------------------------------------------------------------------------


def _cache(terrain: Terrain, profile: Profile) -> None:
    object.__setattr__(terrain, "_profile", profile)


@dataclass(frozen=True)
class Flat(Terrain):
    """Level ground at height ``level`` [m], built of boxes."""

    level: float = 0.0
    _profile: Profile = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        _finite("Flat", "level", self.level)
        _cache(self, FlatProfile(self.level))
        super().__post_init__()

    def profile(self, side: int) -> Profile:
        self._check_side(side)
        return self._profile

    def build(self, client_id: int, grid: TerrainGrid) -> list[int]:
        bodies = []
        for x0, x1, mu in self.friction_map.tiles(grid.x_start, grid.x_end):
            body = _box(
                client_id, x0, x1, grid.width, self.level, self.level - grid.depth, _tile_colour(mu)
            )
            _set_friction(client_id, body, mu)
            bodies.append(body)
        return bodies


@dataclass(frozen=True)
class Ramp(Terrain):
    """Flat ground, then an incline of ``angle`` [rad] from ``start`` [m], the corner rounded
    over ``blend`` [m] (:class:`~traction.sim.profiles.RampProfile`); heightfield.

    Attributes:
        angle: Incline in [rad], in (−π/2, π/2); negative for a descent.
        start: Where the corner blend begins, in [m].
        blend: Horizontal length of the rounded corner in [m], ``>= 0``.
        length: Horizontal length of the incline after the blend in [m]; ``inf`` for no top.
    """

    angle: float
    start: float = 1.0
    blend: float = 0.1
    length: float = math.inf
    _profile: Profile = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        angle = _finite("Ramp", "angle", self.angle)
        if not abs(angle) < 0.5 * math.pi:
            raise ConfigError(f"Ramp: angle must be in (-pi/2, pi/2) rad, got {angle!r}")
        _finite("Ramp", "start", self.start)
        if _finite("Ramp", "blend", self.blend) < 0.0:
            raise ConfigError(f"Ramp: blend must be >= 0 m, got {self.blend!r}")
        if math.isnan(self.length) or self.length <= 0.0:
            raise ConfigError(f"Ramp: length must be > 0 m (or inf), got {self.length!r}")
        _cache(self, RampProfile(angle, self.start, self.blend, self.length))
        super().__post_init__()

    def profile(self, side: int) -> Profile:
        self._check_side(side)
        return self._profile


@dataclass(frozen=True)
class Undulating(Terrain):
    """A sum of sines (:class:`~traction.sim.profiles.Sines`), faded in from flat ground at
    ``start`` over ``fade``; heightfield.

    Attributes:
        amplitudes: In [m].
        wavelengths: In [m], each > 0.
        phases: In [rad]; zeros if empty.
        start: Flat ground before this position [m].
        fade: Fade-in length [m], ``>= 0``.
    """

    amplitudes: tuple[float, ...]
    wavelengths: tuple[float, ...]
    phases: tuple[float, ...] = ()
    start: float = 0.0
    fade: float = 0.5
    _profile: Profile = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        n = len(self.amplitudes)
        if n == 0:
            raise ConfigError("Undulating: amplitudes must hold at least one sine")
        phases = self.phases or (0.0,) * n
        if not len(self.wavelengths) == len(phases) == n:
            raise ConfigError(
                "Undulating: amplitudes, wavelengths and phases must have the same length"
            )
        for a, lam, ph in zip(self.amplitudes, self.wavelengths, phases, strict=True):
            _finite("Undulating", "amplitudes", a)
            _positive("Undulating", "wavelengths", lam, "m")
            _finite("Undulating", "phases", ph)
        _finite("Undulating", "start", self.start)
        if _finite("Undulating", "fade", self.fade) < 0.0:
            raise ConfigError(f"Undulating: fade must be >= 0 m, got {self.fade!r}")
        _cache(self, Sines.of(self.amplitudes, self.wavelengths, phases, self.start, self.fade))
        super().__post_init__()

    def profile(self, side: int) -> Profile:
        self._check_side(side)
        return self._profile


@dataclass(frozen=True)
class Step(Terrain):
    """Flat ground with a vertical step of ``step_height`` [m] at ``start`` [m], built of boxes.

    The face is a real vertical box face. The profile is a
    :class:`~traction.sim.profiles.StepProfile`: the slope is 0 on both treads and ``±inf`` at
    ``x == start`` exactly; a wheel touching the top edge has its contact normal from the edge
    ``(start, step_height)`` to its centre, which the slope does not describe.

    Attributes:
        step_height: In [m], non-zero; negative for a step down.
        start: Position of the face in [m].
    """

    step_height: float
    start: float = 1.0
    _profile: Profile = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        rise = _finite("Step", "step_height", self.step_height)
        if rise == 0.0:
            raise ConfigError("Step: step_height must be non-zero; use Flat for level ground")
        _finite("Step", "start", self.start)
        _cache(self, StepProfile(rise, self.start))
        super().__post_init__()

    def profile(self, side: int) -> Profile:
        self._check_side(side)
        return self._profile

    @property
    def edge(self) -> tuple[float, float]:
        """The step's upper edge (x, z) in [m]."""
        return self.start, max(self.step_height, 0.0)

    def build(self, client_id: int, grid: TerrainGrid) -> list[int]:
        bottom = min(0.0, self.step_height) - grid.depth
        bodies = []
        for x0, x1, mu in self.friction_map.tiles(grid.x_start, grid.x_end):
            pieces = [(x0, x1)]
            if x0 < self.start < x1:
                pieces = [(x0, self.start), (self.start, x1)]
            for a, b in pieces:
                top = self.step_height if a >= self.start else 0.0
                body = _box(client_id, a, b, grid.width, top, bottom, _tile_colour(mu))
                _set_friction(client_id, body, mu)
                bodies.append(body)
        return bodies


@dataclass(frozen=True)
class Bumps(Terrain):
    """Flat ground with raised-cosine bumps (:class:`~traction.sim.profiles.Bumps`); heightfield.

    Attributes:
        centres: Bump centres in [m].
        heights: Bump heights in [m] (negative for dips).
        widths: Full bump widths in [m], each > 0.
    """

    centres: tuple[float, ...]
    heights: tuple[float, ...]
    widths: tuple[float, ...]
    _profile: Profile = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        if not len(self.centres) == len(self.heights) == len(self.widths):
            raise ConfigError("Bumps: centres, heights and widths must have the same length")
        for c, h, w in zip(self.centres, self.heights, self.widths, strict=True):
            _finite("Bumps", "centres", c)
            _finite("Bumps", "heights", h)
            _positive("Bumps", "widths", w, "m")
        _cache(self, BumpsProfile(tuple(self.centres), tuple(self.heights), tuple(self.widths)))
        super().__post_init__()

    def profile(self, side: int) -> Profile:
        self._check_side(side)
        return self._profile


@dataclass(frozen=True)
class Rough(Terrain):
    """Seeded random fractal terrain (:class:`~traction.sim.profiles.FractalProfile`); heightfield.

    Build with :meth:`generate`. With ``right`` None both tracks share ``left`` (2-D); otherwise the
    surface blends between the tracks (module docstring) and ``track_half_width`` is required.

    Attributes:
        left: The profile under the left track (and the right one when ``right`` is None).
        right: The profile under the right track, or None.
    """

    left: FractalProfile
    right: FractalProfile | None = None

    @classmethod
    def generate(
        cls,
        rng: np.random.Generator,
        slope_rms: float,
        *,
        independent_sides: bool = False,
        track_half_width: float | None = None,
        longest: float = 2.0,
        shortest: float = 0.25,
        hurst: float = 0.8,
        components: int = 24,
        start: float = 0.5,
        fade: float = 0.5,
        friction_map: FrictionMap | None = None,
    ) -> Rough:
        """Draw a rough terrain; all randomness comes from ``rng``.

        Args:
            rng: Source of randomness.
            slope_rms: RMS slope of each track (tan of an angle), ``>= 0``.
            independent_sides: Draw a second, independent profile for the right track.
            track_half_width: ``rover.track_width / 2`` [m]; required with independent sides.
            longest: Longest wavelength [m].
            shortest: Shortest wavelength [m], in (0, longest).
            hurst: Hurst exponent, in (0, 1).
            components: Number of sines per track.
            start: Flat ground before this position [m].
            fade: Fade-in length [m].
            friction_map: μ along x; the default map if None.
        """
        _finite("Rough", "slope_rms", slope_rms)
        if slope_rms < 0.0:
            raise ConfigError(f"Rough: slope_rms must be >= 0, got {slope_rms!r}")
        _positive("Rough", "longest", longest, "m")
        _positive("Rough", "shortest", shortest, "m")
        if not shortest < longest:
            raise ConfigError(
                f"Rough: shortest ({shortest} m) must be below longest ({longest} m); swap them"
            )
        if not 0.0 < _finite("Rough", "hurst", hurst) < 1.0:
            raise ConfigError(f"Rough: hurst must be in (0, 1), got {hurst!r}")
        if _finite("Rough", "fade", fade) < 0.0:
            raise ConfigError(f"Rough: fade must be >= 0 m, got {fade!r}")
        _finite("Rough", "start", start)

        def draw() -> FractalProfile:
            return FractalProfile.generate(
                rng,
                slope_rms=slope_rms,
                longest=longest,
                shortest=shortest,
                hurst=hurst,
                components=components,
                start=start,
                fade=fade,
            )

        left = draw()
        right = draw() if independent_sides else None
        return cls(
            left,
            right,
            friction_map=friction_map or FrictionMap(),
            track_half_width=track_half_width,
        )

    def profile(self, side: int) -> Profile:
        self._check_side(side)
        return self.left if side == LEFT or self.right is None else self.right
