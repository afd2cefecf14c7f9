"""Trial scenarios: typed, strictly validated, loaded from TOML (presets or a user's file).

A scenario fixes everything a trial needs except the estimator and controller: the rover preset,
terrain, friction, target speed, goal, sensor noise and faults, rates and seed. Every unknown
field, wrong type or out-of-range value is an error naming the field and the accepted values.

Angles in scenario files are in **degrees** (a display edge), and so are the spec dataclasses
that mirror the files field for field (``TerrainSpec.angle``, ``GoalSpec.tip_over``,
``SensorSpec``'s noise and biases). What is built from them works in radians, converted once:
the terrain (:meth:`TerrainSpec.angle_rad`), the sensor model, the tip-over check.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any, Literal

import numpy as np

from ..config import from_mapping, load_toml, to_mapping
from ..errors import ConfigError, UnknownNameError, close_matches
from ..rover import PRESETS, RockerBogie
from ..sim.sensors import FaultSpec, SensorSpec

if TYPE_CHECKING:
    from ..sim.terrain import Terrain

__all__ = [
    "PRESET_SCENARIOS",
    "FaultSpec",
    "FrictionPatch",
    "FrictionSpec",
    "GoalSpec",
    "RatesSpec",
    "Scenario",
    "SensorSpec",
    "TerrainSpec",
    "load_scenario",
    "preset_names",
]

TerrainKind = Literal["flat", "ramp", "undulating", "step", "bumps", "rough"]

#: Fields each terrain kind accepts (besides ``kind``).
TERRAIN_FIELDS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        "flat": (),
        "ramp": ("angle", "start", "blend", "length"),
        "undulating": ("amplitudes", "wavelengths", "phases", "start", "fade"),
        "step": ("height", "start"),
        "bumps": ("centres", "heights", "widths"),
        "rough": (
            "slope_rms",
            "longest",
            "shortest",
            "hurst",
            "components",
            "start",
            "same_tracks",
            "terrain_seed",
        ),
    }
)


#: Most sine components of a rough terrain (the presets use 24).
_MAX_COMPONENTS = 1000


@dataclass(frozen=True)
class TerrainSpec:
    """Terrain of a scenario. Which fields apply depends on ``kind`` (see TERRAIN_FIELDS).

    Attributes:
        kind: ``flat``, ``ramp``, ``undulating``, ``step``, ``bumps`` or ``rough``.
        angle: Ramp incline in [deg].
        start: Where the feature starts along the path, in [m].
        blend: Ramp corner rounding length in [m].
        length: Ramp length in [m] (then a plateau); 0 for no top.
        height: Step height in [m].
        amplitudes: Undulating: sine amplitudes in [m].
        wavelengths: Undulating: wavelengths in [m].
        phases: Undulating: phases in [rad].
        fade: Undulating: fade-in length in [m].
        centres: Bumps: centres in [m].
        heights: Bumps: heights in [m].
        widths: Bumps: widths in [m].
        slope_rms: Rough: RMS slope (dimensionless).
        longest: Rough: longest wavelength in [m].
        shortest: Rough: shortest wavelength in [m].
        hurst: Rough: Hurst exponent.
        components: Rough: number of sine components.
        same_tracks: Rough: whether the left and right tracks share one profile.
        terrain_seed: Rough: seed of the terrain itself (fixed per scenario, not per trial).
    """

    kind: TerrainKind
    angle: float = 20.0
    start: float = 0.3
    blend: float = 0.05
    length: float = 0.0
    height: float = 0.03
    amplitudes: tuple[float, ...] = ()
    wavelengths: tuple[float, ...] = ()
    phases: tuple[float, ...] = ()
    fade: float = 0.3
    centres: tuple[float, ...] = ()
    heights: tuple[float, ...] = ()
    widths: tuple[float, ...] = ()
    slope_rms: float = 0.15
    longest: float = 1.0
    shortest: float = 0.08
    hurst: float = 0.8
    components: int = 24
    same_tracks: bool = False
    terrain_seed: int = 0

    @property
    def angle_rad(self) -> float:
        """Ramp incline in [rad]."""
        return math.radians(self.angle)

    def __post_init__(self) -> None:
        if self.kind == "ramp" and not -60.0 < self.angle < 60.0:
            raise ConfigError(f"terrain.angle must be in (-60, 60) degrees, got {self.angle}")
        if self.kind == "step" and not self.height > 0:
            raise ConfigError(f"terrain.height must be > 0 m, got {self.height}")
        if self.kind == "undulating" and not (
            self.amplitudes and len(self.amplitudes) == len(self.wavelengths)
        ):
            raise ConfigError(
                "terrain.amplitudes and terrain.wavelengths must be non-empty lists of equal length"
            )
        if self.kind == "bumps" and not (
            self.centres and len(self.centres) == len(self.heights) == len(self.widths)
        ):
            raise ConfigError("terrain.centres, heights and widths must be lists of equal length")
        for name in ("start", "blend", "length", "fade", "slope_rms", "longest", "shortest"):
            v = getattr(self, name)
            if not math.isfinite(v) or (name != "start" and v < 0):
                raise ConfigError(f"terrain.{name} must be a finite number >= 0, got {v}")
        for name in ("amplitudes", "phases", "centres", "heights"):
            if not all(math.isfinite(v) for v in getattr(self, name)):
                raise ConfigError(f"terrain.{name} must hold finite numbers")
        for name in ("wavelengths", "widths"):
            if not all(math.isfinite(v) and v > 0 for v in getattr(self, name)):
                raise ConfigError(f"terrain.{name} must hold finite lengths > 0 m")
        if self.kind == "rough":
            if not 1 <= self.components <= _MAX_COMPONENTS:
                raise ConfigError(
                    f"terrain.components must be >= 1 and at most {_MAX_COMPONENTS} (each is a "
                    f"sine evaluated under every wheel at every step), got {self.components}"
                )
            if not 0 < self.shortest < self.longest:
                raise ConfigError(
                    f"terrain.shortest ({self.shortest} m) must be > 0 and below terrain.longest "
                    f"({self.longest} m)"
                )
        if self.terrain_seed < 0:
            raise ConfigError(f"terrain.terrain_seed must be >= 0, got {self.terrain_seed}")


#: The largest friction coefficient a scenario accepts (rubber on rock is about 1).
_MAX_FRICTION = 10.0


def _mu_hint(mu: float) -> str:
    """A hint for a friction coefficient past :data:`_MAX_FRICTION` (a percentage?)."""
    if math.isfinite(mu) and _MAX_FRICTION < mu <= 100.0:
        return f" (a percentage? {mu:g} % is {mu / 100.0:g})"
    return ""


@dataclass(frozen=True)
class FrictionPatch:
    """A region of different friction: ``start`` ≤ x < ``end`` [m] has coefficient ``mu``."""

    start: float
    end: float
    mu: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.start) and math.isfinite(self.end) and self.end > self.start):
            raise ConfigError(f"friction patch needs start < end, got {self.start}, {self.end}")
        if not (math.isfinite(self.mu) and 0 < self.mu <= _MAX_FRICTION):
            raise ConfigError(
                f"friction patch mu must be in (0, {_MAX_FRICTION:g}], got {self.mu}"
                f"{_mu_hint(self.mu)}"
            )


@dataclass(frozen=True)
class FrictionSpec:
    """Coulomb friction coefficient of the ground (``default``) and patches of other values."""

    default: float = 0.6
    patches: tuple[FrictionPatch, ...] = ()

    def __post_init__(self) -> None:
        if not (math.isfinite(self.default) and 0 < self.default <= _MAX_FRICTION):
            raise ConfigError(
                f"friction.default must be in (0, {_MAX_FRICTION:g}], got {self.default}"
                f"{_mu_hint(self.default)}"
            )


@dataclass(frozen=True)
class GoalSpec:
    """Stop conditions.

    Attributes:
        distance: Success when the body has advanced this far along x, in [m].
        timeout: Failure after this long, in [s].
        stuck_time: Failure when progress over this window is below ``stuck_distance``, in [s].
        stuck_distance: In [m].
        tip_over: Failure beyond this body pitch or roll magnitude, in [deg].
    """

    distance: float = 1.0
    timeout: float = 60.0
    stuck_time: float = 5.0
    stuck_distance: float = 0.01
    tip_over: float = 60.0

    def __post_init__(self) -> None:
        for name in ("distance", "timeout", "stuck_time", "stuck_distance", "tip_over"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ConfigError(f"goal.{name} must be > 0, got {v}")


#: The physics rates [Hz] a scenario accepts.
_PHYSICS_RATES = (100.0, 10_000.0)


@dataclass(frozen=True)
class RatesSpec:
    """Physics and control rates in [Hz]; the physics rate must be a multiple of the control."""

    physics: float = 200.0
    control: float = 50.0

    def __post_init__(self) -> None:
        if not (
            math.isfinite(self.physics)
            and math.isfinite(self.control)
            and self.physics > 0
            and self.control > 0
        ):
            raise ConfigError("rates.physics and rates.control must be finite and > 0 Hz")
        if self.physics < self.control:
            raise ConfigError(
                f"rates.physics ({self.physics} Hz) must be at least rates.control "
                f"({self.control} Hz): a physics step cannot be longer than a control step"
            )
        ratio = self.physics / self.control
        if abs(ratio - round(ratio)) > 1e-9:
            raise ConfigError(
                f"rates.physics ({self.physics} Hz) must be a whole multiple of rates.control "
                f"({self.control} Hz)"
            )
        low, high = _PHYSICS_RATES
        if not low <= self.physics <= high:
            raise ConfigError(
                f"rates.physics must be in [{low:g}, {high:g}] Hz, got {self.physics:g}: below, "
                "the contact solver is unstable at rover scale; above, a trial takes hours "
                "(200 Hz is the presets' rate)"
            )


#: Largest |start_x| [m] that gets no warning (see :meth:`Scenario.warnings`).
_FAR_START = 100.0


@dataclass(frozen=True)
class Scenario:
    """Everything a trial needs but the estimator and controller.

    Attributes:
        name: Scenario name.
        description: What it tests.
        rover: Rover preset name.
        terrain: The ground.
        friction: Friction map.
        target_speed: Commanded forward speed in [m/s].
        start_x: Where the rover starts along the path (rear axle), in [m].
        goal: Stop conditions.
        sensors: Noise.
        faults: Injected faults.
        rates: Physics and control rates.
        seed: Base seed of the trial's randomness (sensor noise, faults).
    """

    name: str
    terrain: TerrainSpec
    description: str = ""
    rover: str = "fsrl-microrover"
    friction: FrictionSpec = field(default_factory=FrictionSpec)
    target_speed: float = 0.05
    start_x: float = 0.0
    goal: GoalSpec = field(default_factory=GoalSpec)
    sensors: SensorSpec = field(default_factory=SensorSpec)
    faults: FaultSpec = field(default_factory=FaultSpec)
    rates: RatesSpec = field(default_factory=RatesSpec)
    seed: int = 0

    def __post_init__(self) -> None:
        if (
            not self.name.strip()
            or self.name in (".", "..")
            or any(c in self.name for c in "/\\\0")
        ):
            raise ConfigError(
                f"name must be a plain word, without / or \\ (it names the run folders under "
                f"runs/), got {self.name!r}"
            )
        if self.rover not in PRESETS:
            raise UnknownNameError("rover preset", self.rover, PRESETS)
        step = 1.0 / self.rates.control
        if self.goal.timeout < step:
            raise ConfigError(
                f"goal.timeout ({self.goal.timeout:g} s) is shorter than one control step "
                f"({step:g} s at rates.control = {self.rates.control:g} Hz): the trial would "
                "end before its first step"
            )
        if not (math.isfinite(self.target_speed) and self.target_speed > 0):
            raise ConfigError(f"target_speed must be > 0 m/s, got {self.target_speed}")
        if self.seed < 0:
            raise ConfigError(f"seed must be >= 0, got {self.seed}")
        if not math.isfinite(self.start_x):
            raise ConfigError(f"start_x must be a finite position in [m], got {self.start_x}")

    def warnings(self) -> list[str]:
        """Settings that are valid but probably not what was meant, one sentence each (the
        trial commands print them before running)."""
        out: list[str] = []
        top = PRESETS[self.rover].top_speed
        if self.target_speed > top:
            out.append(
                f"target_speed {self.target_speed:g} m/s is {self.target_speed / top:.3g} times "
                f"the {self.rover} rover's top speed ({top:g} m/s); the simulated motors allow "
                "it, but the sensor model's slip allowance and the presets' goals assume speeds "
                "up to the top speed"
            )
        if abs(self.start_x) > _FAR_START:
            out.append(
                f"start_x {self.start_x:g} m is far from the origin, where the physics "
                "engine's contact precision degrades (on flat ground a review measured mean "
                "slip 0.026 at 1000 m against 0.015 near 0); start within 100 m"
            )
        return out

    def build_terrain(self, rover: RockerBogie) -> Terrain:
        """The simulator terrain of this scenario (with its friction map) for ``rover``."""
        from ..sim import terrain as terrains

        spec = self.terrain
        friction = terrains.FrictionMap(
            tuple(terrains.FrictionRegion(pt.start, pt.end, pt.mu) for pt in self.friction.patches),
            default=self.friction.default,
        )
        common: dict[str, Any] = {"friction_map": friction}
        if spec.kind == "flat":
            return terrains.Flat(**common)
        if spec.kind == "ramp":
            length = spec.length if spec.length > 0 else math.inf
            return terrains.Ramp(
                spec.angle_rad, start=spec.start, blend=spec.blend, length=length, **common
            )
        if spec.kind == "undulating":
            phases = spec.phases or (0.0,) * len(spec.amplitudes)
            return terrains.Undulating(
                spec.amplitudes,
                spec.wavelengths,
                phases,
                start=spec.start,
                fade=spec.fade,
                **common,
            )
        if spec.kind == "step":
            return terrains.Step(spec.height, start=spec.start, **common)
        if spec.kind == "bumps":
            return terrains.Bumps(spec.centres, spec.heights, spec.widths, **common)
        rng = np.random.default_rng(spec.terrain_seed)
        return terrains.Rough.generate(
            rng,
            spec.slope_rms,
            independent_sides=not spec.same_tracks,
            track_half_width=0.5 * rover.track_width,
            longest=spec.longest,
            shortest=spec.shortest,
            hurst=spec.hurst,
            components=spec.components,
            start=spec.start,
            friction_map=friction,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain data (angles in degrees, as in the files)."""
        data: dict[str, Any] = to_mapping(self)
        kind = self.terrain.kind
        data["terrain"] = {
            k: v for k, v in data["terrain"].items() if k == "kind" or k in TERRAIN_FIELDS[kind]
        }
        return data

    def config_hash(self, *extra: object) -> str:
        """Stable hash of the scenario and ``extra`` items (estimator, controller, seed…)."""
        blob = json.dumps([self.to_dict(), *map(_jsonable, extra)], sort_keys=True)
        return hashlib.sha256(blob.encode()).hexdigest()[:16]

    def with_params(self, assignments: dict[str, Any]) -> Scenario:
        """A copy with dotted fields replaced, e.g. ``{"terrain.angle": 24.0, "seed": 3}``."""
        data = self.to_dict()
        for dotted, value in assignments.items():
            node = data
            parts = dotted.split(".")
            for depth, part in enumerate(parts[:-1]):
                if part not in node or not isinstance(node[part], dict):
                    tables = [k for k, v in node.items() if isinstance(v, dict)]
                    hint = close_matches(part, tables)
                    guess = ".".join([*parts[:depth], hint[0], *parts[depth + 1 :]]) if hint else ""
                    raise ConfigError(
                        f"unknown scenario field {dotted!r}"
                        + (f"; did you mean {guess!r}?" if guess else "")
                    )
                node = node[part]
            node[parts[-1]] = value
        return scenario_from_dict(data)


#: The top-level fields of a scenario file.
_SCENARIO_FIELDS = frozenset(f.name for f in dataclasses.fields(Scenario))


def _jsonable(obj: object) -> object:
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return to_mapping(obj)
    return obj


#: Keys a scenario file might be given for the plugins, which the command line chooses.
_PLUGIN_KEYS = frozenset({"estimator", "controller", "estimators", "controllers"})


def scenario_from_dict(data: dict[str, Any], where: str = "") -> Scenario:
    """Validate a parsed scenario mapping (terrain fields are checked per kind)."""
    terrain = data.get("terrain")
    if not isinstance(terrain, dict):
        others = [k for k in data if k not in _SCENARIO_FIELDS]
        hint = close_matches(others[0], ["terrain"]) if others else []
        raise ConfigError(
            f"{where}missing [terrain] table with a 'kind'"
            + (f" (is [{others[0]}] meant to be [terrain]?)" if hint else "")
        )
    kind = terrain.get("kind")
    if kind not in TERRAIN_FIELDS:
        hint = close_matches(str(kind), TERRAIN_FIELDS)
        raise ConfigError(
            f"{where}terrain.kind {kind!r} is not accepted; use one of "
            f"{', '.join(TERRAIN_FIELDS)}" + (f" (did you mean {hint[0]!r}?)" if hint else "")
        )
    plugins = [k for k in data if k in _PLUGIN_KEYS]
    if plugins:
        raise ConfigError(
            f"{where}a scenario does not choose the {plugins[0]}: give the plugins on the "
            "command line (-e ESTIMATOR -c CONTROLLER, their settings with -E/-C KEY=VALUE); "
            f"remove {plugins[0]!r} from the file"
        )
    allowed = TERRAIN_FIELDS[str(kind)]
    for key in terrain:
        if key != "kind" and key not in allowed:
            hint = close_matches(key, allowed)
            accepted = ", ".join(allowed) if allowed else "none besides 'kind'"
            raise ConfigError(
                f"{where}terrain.{key} does not apply to kind {kind!r}"
                + (f"; did you mean {hint[0]!r}?" if hint else "")
                + f" (accepted: {accepted})"
            )
    try:
        scenario = from_mapping(Scenario, data)
    except ConfigError as exc:
        raise ConfigError(f"{where}{exc}") from None
    # What only the terrain model checks (a Hurst exponent, phases per amplitude, overlapping
    # friction patches, bumps too sharp for a wheel) and what only the simulated world checks
    # (ground too sharply curved for the tangent-plane contact over the trial's stretch)
    # fails here, not in every trial.
    from ..sim.terrain import Step
    from ..sim.world import check_proxy_contact, scenario_x_range

    rover = RockerBogie.preset(scenario.rover)
    try:
        terrain = scenario.build_terrain(rover)
        if not isinstance(terrain, Step):  # a step is simulated as geometry, any shape
            x_range = scenario_x_range(rover, scenario.start_x, scenario.goal.distance)
            check_proxy_contact(terrain, rover.wheel_radius, x_range)
    except ConfigError as exc:
        raise ConfigError(f"{where}[terrain] or [friction]: {exc}") from None
    return scenario


def preset_names() -> list[str]:
    """Names of the shipped scenario presets."""
    folder = resources.files("traction.trials") / "presets"
    return sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml"))


#: Names of the shipped presets, for messages.
PRESET_SCENARIOS = ("incline-20", "undulating", "step", "rough", "low-friction-patch")


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Load a preset by name, or a scenario TOML file from a path.

    Raises:
        UnknownNameError: for an unknown preset name (with close matches).
        ConfigError: naming the field, for any invalid content.
    """
    text = str(name_or_path)
    path = Path(text)
    names = preset_names()
    # A preset name wins over a file or folder of that name in the working directory; a path
    # is anything ending in .toml or holding a separator.
    looks_like_path = path.suffix == ".toml" or "/" in text or "\\" in text
    if looks_like_path or (text not in names and path.is_file()):
        data = load_toml(path)
        data.setdefault("name", path.stem)
        return scenario_from_dict(data, where=f"{path}: ")
    if text not in names:
        raise UnknownNameError("scenario", text, names)
    ref = resources.files("traction.trials") / "presets" / f"{text}.toml"
    with resources.as_file(ref) as p:
        data = load_toml(p)
    data.setdefault("name", text)
    return scenario_from_dict(data, where=f"{text}: ")
