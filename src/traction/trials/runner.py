"""The trial loop, in one visible place: sim → sensors → estimator → controller → sim.

:func:`run_trial` builds the world, the estimator and the controller from a :class:`TrialSpec`,
runs the closed loop at the scenario's fixed physics and control rates until a stop condition
(goal reached, time-out, tip-over, stuck), and returns a :class:`TrialResult`: the per-step time
series and the summary. A plugin that raises ends the trial with outcome ``"error"`` and the
message recorded; it never takes down a sweep.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.metadata
import importlib.util
import math
import platform
import time
import traceback
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from ..control import CONTROLLERS, Command
from ..errors import ConfigError, ControllerError, EstimatorError, read_only_hint
from ..estimation import (
    ESTIMATORS,
    EstimateStatus,
    RoverEstimate,
    RoverLog,
    RoverMeasurement,
    RoverNoise,
)
from ..estimation.rover_log import SIDES, WHEELS
from ..io import atomic_write_text
from ..registry import Registry, check_built, load_object
from ..rover import RockerBogie
from ..sim.backend import Backend
from ..sim.truth import Truth
from .scenario import Scenario

__all__ = [
    "LoopTiming",
    "Outcome",
    "TrialResult",
    "TrialSeries",
    "TrialSpec",
    "TrialSummary",
    "check_plugins",
    "code_fingerprint",
    "dependency_fingerprint",
    "plugin_fingerprint",
    "run_trial",
]

FloatArray = NDArray[np.float64]

OUTCOMES = ("success", "timeout", "tip-over", "stuck", "error")

#: Part of every trial's config hash, besides the code fingerprint (see
#: :func:`code_fingerprint`): bump it when results change for a reason outside the package's
#: sources (a dependency's behaviour, say), so that cached trials from before are not reused.
RESULTS_REVISION = 2


@functools.cache
def code_fingerprint() -> str:
    """SHA-256 (hex, 16 digits) of every Python source of the ``traction`` package: any change
    to the code gives trials a new identity, so the cache never serves results of older code."""
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode())
        digest.update(b"\0")
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


#: The distributions whose versions a trial's numbers depend on: the physics engine, the
#: solvers and the numerics. Their versions are part of every trial's identity
#: (:func:`dependency_fingerprint`).
RESULT_DEPENDENCIES = (
    "numpy",
    "scipy",
    "filterpy",
    "qpsolvers",
    "osqp",
    "clarabel",
    "daqp",
    "pybullet",
)


@functools.cache
def dependency_fingerprint() -> str:
    """The Python version, the machine's architecture and the installed version of each of
    :data:`RESULT_DEPENDENCIES` (``-`` where one is not installed), as one string.

    A trial's figures change in their last digits from one numpy, OSQP or PyBullet release to
    the next (measured: every regression digest of ``scripts/output_digest.py`` changed
    between two sessions' environments at the same commit), so the cache must not serve a
    trial run under other versions."""
    versions = []
    for name in RESULT_DEPENDENCIES:
        try:
            versions.append(f"{name}={importlib.metadata.version(name)}")
        except importlib.metadata.PackageNotFoundError:
            versions.append(f"{name}=-")
    return ";".join(
        [f"python={platform.python_version()}", f"machine={platform.machine()}", *versions]
    )


#: Control steps between two progress reports of :func:`run_trial`.
_PROGRESS_STEPS = 50

#: Most files of a plugin's packages that its fingerprint reads (a plugin living in a very
#: large package is fingerprinted by its own module and the package's first files, in path
#: order; hidden folders, ``site-packages`` and ``__pycache__`` are skipped).
MAX_PLUGIN_FILES = 2000

_SKIPPED_FOLDERS = frozenset({"site-packages", "__pycache__", "node_modules"})


def plugin_fingerprint(name: str, registry: Registry[Any] | None = None) -> str:
    """SHA-256 (hex, 16 digits) of the sources of a plugin from outside the ``traction``
    package, so that editing them invalidates its cached trials: the Python files of the
    top-level package of the module named (``pkg.mod:Class``) and of the module that defines
    the class (a re-export, an entry point's target), up to :data:`MAX_PLUGIN_FILES`.

    ``name`` is a ``module:Class`` string or a registry name (looked up in ``registry``).
    Empty for traction's own plugins (:func:`code_fingerprint` covers them), unknown names and
    plugins without source files. Code the plugin imports from other top-level packages is not
    covered: clear ``runs/cache/`` (or pass ``--no-cache``) after editing such code. Files are
    listed once per process and re-read only when their size or modification time changes.
    """
    files = _plugin_files(name, registry)
    if not files:
        return ""
    stamps = []
    for path, _label in files:
        try:
            st = path.stat()
        except OSError:
            continue
        stamps.append((str(path), st.st_size, st.st_mtime_ns))
    return _digest(files, tuple(stamps))


@functools.lru_cache(maxsize=256)
def _digest(files: tuple[tuple[Path, str], ...], stamps: tuple[tuple[str, int, int], ...]) -> str:
    """The fingerprint of ``files`` ((path, label) pairs) as of ``stamps``."""
    digest = hashlib.sha256()
    found = False
    for path, label in files:
        try:
            data = path.read_bytes()
        except OSError:  # unreadable: left out (the trial itself would fail to import it)
            continue
        found = True
        for part in (label.encode(), data):
            digest.update(len(part).to_bytes(8, "little"))
            digest.update(part)
    return digest.hexdigest()[:16] if found else ""


@functools.lru_cache(maxsize=256)
def _plugin_files(name: str, registry: Registry[Any] | None) -> tuple[tuple[Path, str], ...]:
    """(path, label inside its package) of every source file :func:`plugin_fingerprint` reads
    for ``name``: the key does not depend on where the package lives."""
    modules = _plugin_modules(name, registry)
    files: dict[Path, str] = {}
    for module in modules:
        top = module.partition(".")[0]
        if top == "traction":
            continue
        try:
            spec = importlib.util.find_spec(top)
            own = importlib.util.find_spec(module)
        except (ImportError, ValueError):
            continue
        if spec is not None and spec.submodule_search_locations:
            for folder in spec.submodule_search_locations:
                for path in _sources(Path(folder)):
                    if len(files) >= MAX_PLUGIN_FILES:
                        break
                    files.setdefault(path, f"{top}/{path.relative_to(folder).as_posix()}")
        elif spec is not None and spec.origin and Path(spec.origin).is_file():
            files.setdefault(Path(spec.origin), f"{top}.py")
        if own is not None and own.origin and Path(own.origin).is_file():
            files.setdefault(Path(own.origin), module)  # past the cap, its own file still counts
    return tuple(sorted(files.items(), key=lambda item: item[1]))


def _sources(folder: Path) -> list[Path]:
    """The ``.py`` files below ``folder``, in path order, outside hidden and skipped folders."""
    out: list[Path] = []
    for path in sorted(folder.rglob("*.py")):
        parts = path.relative_to(folder).parts[:-1]
        if any(p.startswith(".") or p in _SKIPPED_FOLDERS for p in parts):
            continue
        out.append(path)
        if len(out) >= MAX_PLUGIN_FILES:
            break
    return out


def _plugin_modules(name: str, registry: Registry[Any] | None) -> tuple[str, ...]:
    """The module named in ``name`` (``module:Class``) and the one defining its factory."""
    module, sep, _attr = name.partition(":")
    found: list[str] = [module] if sep and module else []
    if not sep and registry is None:
        return ()
    try:
        factory = registry.get(name) if registry is not None else load_object(name)
    except Exception:  # an unknown or broken plugin: its trials report that themselves
        return tuple(found)
    owner = getattr(factory, "__module__", None)
    if isinstance(owner, str) and owner and owner not in found:
        found.append(owner)
    return tuple(found)


@dataclass(frozen=True)
class TrialSpec:
    """One trial: a scenario, an estimator, a controller and a seed.

    Attributes:
        scenario: The scenario.
        estimator: Rover-estimator name (registry name or ``module:Class``).
        controller: Controller name.
        seed: Trial seed; with the scenario's seed it fixes all randomness.
        estimator_params: Tuning passed to the estimator.
        controller_params: Tuning passed to the controller.
    """

    scenario: Scenario
    estimator: str
    controller: str
    seed: int = 0
    estimator_params: dict[str, Any] = field(default_factory=dict)
    controller_params: dict[str, Any] = field(default_factory=dict)

    def config_hash(self) -> str:
        """Stable identity of the trial, for caching: the scenario, the plugins and their
        settings, the seed, the package version, :data:`RESULTS_REVISION`, the code fingerprint,
        the versions of the numerical dependencies (:func:`dependency_fingerprint`) and the
        sources of plugins from outside the package (:func:`plugin_fingerprint`)."""
        from .. import __version__

        return self.scenario.config_hash(
            self.estimator,
            self.controller,
            self.seed,
            self.estimator_params,
            self.controller_params,
            __version__,
            RESULTS_REVISION,
            code_fingerprint(),
            dependency_fingerprint(),
            plugin_fingerprint(self.estimator, ESTIMATORS),
            plugin_fingerprint(self.controller, CONTROLLERS),
        )

    def label(self) -> str:
        """``controller+estimator`` for tables and plots."""
        return f"{self.controller}+{self.estimator}"


@dataclass
class TrialSeries:
    """Per-control-step records. Per-wheel arrays have shape (n, 6), per-side (n, 2)."""

    t: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    speed: list[float] = field(default_factory=list)
    body_pitch: list[float] = field(default_factory=list)
    measured_pitch: list[float] = field(default_factory=list)
    true_angles: list[FloatArray] = field(default_factory=list)
    normal_angles: list[FloatArray] = field(default_factory=list)
    estimated_angles: list[FloatArray] = field(default_factory=list)
    estimated_std: list[FloatArray] = field(default_factory=list)
    model_angles: list[FloatArray] = field(default_factory=list)
    in_contact: list[NDArray[np.bool_]] = field(default_factory=list)
    wheel_rates: list[FloatArray] = field(default_factory=list)
    measured_wheel_rates: list[FloatArray] = field(default_factory=list)
    torques: list[FloatArray] = field(default_factory=list)
    slip: list[FloatArray] = field(default_factory=list)
    normal_force: list[FloatArray] = field(default_factory=list)
    traction_force: list[FloatArray] = field(default_factory=list)
    slip_speed: list[FloatArray] = field(default_factory=list)
    qp_found: list[tuple[bool, bool]] = field(default_factory=list)
    max_ratio: list[tuple[float, float]] = field(default_factory=list)
    fallback: list[bool] = field(default_factory=list)
    qp_status: list[tuple[str, str]] = field(default_factory=list)
    side_points: list[FloatArray] = field(default_factory=list)
    measurements: list[RoverMeasurement] = field(default_factory=list)
    #: The noise the estimator was built with (set once the simulation is up).
    sensor_noise: RoverNoise | None = None

    def record(
        self,
        truth: Truth,
        m: RoverMeasurement,
        est: RoverEstimate,
        cmd: Command,
        side_points: FloatArray,
    ) -> None:
        """Append one step; ``side_points`` (2, 5, 2) are each side's rocker pivot, bogie pivot
        and rear, middle, front axles in the side view (x, z) [m]."""
        self.t.append(truth.t)
        self.x.append(float(truth.body_position[0]))
        self.speed.append(float(truth.body_velocity[0]))
        self.body_pitch.append(truth.body_pitch)
        self.measured_pitch.append(m.body_pitch)
        self.true_angles.append(truth.contact_angles)
        self.normal_angles.append(truth.normal_angles)
        self.estimated_angles.append(est.contact_angles)
        self.estimated_std.append(est.contact_angle_std)
        self.model_angles.append(
            np.full(6, math.nan)
            if cmd.model_angles is None
            else np.asarray(cmd.model_angles, dtype=float)
        )
        self.in_contact.append(truth.in_contact)
        self.wheel_rates.append(truth.wheel_rates)
        self.measured_wheel_rates.append(m.wheel_rates)
        self.torques.append(cmd.torques)
        self.slip.append(truth.slip)
        self.normal_force.append(truth.normal_force)
        self.traction_force.append(truth.traction_force)
        self.slip_speed.append(
            np.full(6, math.nan) if truth.slip_speed is None else truth.slip_speed
        )
        self.qp_found.append(cmd.qp_found)
        self.max_ratio.append(cmd.max_ratio)
        self.fallback.append(cmd.fallback)
        self.qp_status.append(cmd.qp_status)
        self.side_points.append(side_points)
        self.measurements.append(m)

    def array(self, name: str) -> np.ndarray:
        """One field as a numpy array."""
        return np.array(getattr(self, name))

    def __len__(self) -> int:
        return len(self.t)

    def sensor_log(self) -> RoverLog:
        """What the estimator was given, step by step, as a rover log (the format of
        ``traction estimate-rover``), with the true contact angles where a wheel touched the
        ground as its truth."""
        truth = np.where(self.array("in_contact"), self.array("true_angles"), math.nan)
        return RoverLog.from_measurements(self.measurements, truth.reshape(-1, 6))

    def to_csv(self, path: str | Path) -> None:
        """Write the series as CSV (atomically): one row per control step, angles in radians.

        Per-wheel columns are suffixed with the wheel (``_lr`` left rear … ``_rf`` right front),
        per-side ones with ``_l`` / ``_r``.
        """
        per_wheel = {
            "gamma_true": "true_angles",
            "gamma_est": "estimated_angles",
            "gamma_std": "estimated_std",
            "gamma_model": "model_angles",
            "in_contact": "in_contact",
            "omega": "wheel_rates",
            "omega_meas": "measured_wheel_rates",
            "torque": "torques",
            "slip": "slip",
            "normal": "normal_force",
            "traction": "traction_force",
        }
        columns: dict[str, np.ndarray] = {
            "t": self.array("t"),
            "x": self.array("x"),
            "speed": self.array("speed"),
            "pitch": self.array("body_pitch"),
            "pitch_meas": self.array("measured_pitch"),
        }
        for prefix, name in per_wheel.items():
            values = self.array(name).astype(float)
            for w, suffix in enumerate(WHEELS):
                columns[f"{prefix}_{suffix}"] = values[:, w]
        found = self.array("qp_found").astype(float)
        ratio = self.array("max_ratio").astype(float)
        for s, suffix in enumerate(SIDES):
            columns[f"qp_found_{suffix}"] = found[:, s]
            columns[f"max_ratio_{suffix}"] = ratio[:, s]
        columns["fallback"] = self.array("fallback").astype(float)
        lines = [",".join(columns)]
        for row in zip(*columns.values(), strict=True):
            lines.append(",".join(f"{v:.6g}" for v in row))
        atomic_write_text(path, "\n".join(lines) + "\n")


#: How a trial ended.
Outcome = Literal["success", "timeout", "tip-over", "stuck", "error"]


@dataclass(frozen=True)
class LoopTiming:
    """Wall time a trial spent in each part of its loop, in [s] (the harness's own checks
    and records are not counted).

    Attributes:
        physics: Stepping the simulation, in [s].
        sensors: Reading the truth and the simulated sensors, in [s].
        estimator: The estimator's steps, in [s].
        controller: The controller's steps, in [s].
    """

    physics: float = 0.0
    sensors: float = 0.0
    estimator: float = 0.0
    controller: float = 0.0

    @property
    def total(self) -> float:
        """The four parts together, in [s]."""
        return self.physics + self.sensors + self.estimator + self.controller


@dataclass(frozen=True)
class TrialSummary:
    """Scores of one trial.

    Attributes:
        label: ``controller+estimator``.
        seed: Trial seed.
        outcome: One of ``success``, ``timeout``, ``tip-over``, ``stuck``, ``error``.
        error: The error message when ``outcome == "error"``.
        time: Simulated time at the end, in [s].
        distance: Progress along x, in [m].
        mean_slip: Mean |slip ratio| per wheel over the steps in contact where the wheel
            moves (its centre or rim faster than 1e-4 m/s; standing, it has no slip ratio).
        max_slip: Largest |slip ratio| per wheel.
        mean_slip_all: Mean |slip ratio| over all wheels and steps in contact.
        slip_distance: ∫ Σ |rω − v_t| dt over the wheels on the ground, the distance their
            rims slid, in [m] (NaN where the backend gives no slip speed).
        energy: ∫ Σ |τ ω| dt in [J].
        angle_rms: Estimator RMS error per wheel (in contact) in [rad].
        qp_found_rate: Share of QP solves that found a distribution (1 without a QP).
        fallback_steps: Steps where a fallback replaced the QP.
        mean_solve_us: Mean optimiser wall time per step, in [µs].
        timing: Wall time per part of the loop (:class:`LoopTiming`).
        steps: Control steps run.
    """

    label: str
    seed: int
    outcome: Outcome
    error: str
    time: float
    distance: float
    mean_slip: tuple[float, ...]
    max_slip: tuple[float, ...]
    mean_slip_all: float
    slip_distance: float
    energy: float
    angle_rms: tuple[float, ...]
    qp_found_rate: float
    fallback_steps: int
    mean_solve_us: float
    timing: LoopTiming
    steps: int

    @classmethod
    def empty(
        cls,
        label: str,
        seed: int,
        outcome: Outcome,
        error: str,
        timing: LoopTiming | None = None,
    ) -> TrialSummary:
        """The summary of a trial that recorded no step (it failed before the first; no
        time spent: ``timing`` None)."""
        nan6 = (math.nan,) * 6
        return cls(
            label,
            seed,
            outcome,
            error,
            0.0,
            0.0,
            nan6,
            nan6,
            math.nan,
            0.0,
            0.0,
            nan6,
            math.nan,
            0,
            math.nan,
            LoopTiming() if timing is None else timing,
            0,
        )

    @property
    def success(self) -> bool:
        """Whether the goal was reached."""
        return self.outcome == "success"

    @property
    def mean_angle_rms(self) -> float:
        """Estimator RMS error averaged over the wheels, in [rad]."""
        finite = [v for v in self.angle_rms if math.isfinite(v)]
        return float(np.mean(finite)) if finite else math.nan


@dataclass
class TrialResult:
    """A finished trial: its spec, summary and (optionally) its time series."""

    spec: TrialSpec
    summary: TrialSummary
    series: TrialSeries | None


def _summarise(
    spec: TrialSpec,
    series: TrialSeries,
    outcome: Outcome,
    error: str,
    dt: float,
    timing: LoopTiming,
    solve_time: float,
) -> TrialSummary:
    n = len(series)
    label = spec.label()
    if n == 0:
        return TrialSummary.empty(label, spec.seed, outcome, error, timing)
    contact = series.array("in_contact").astype(bool)
    slip = np.abs(series.array("slip"))
    slip_in = np.where(contact & np.isfinite(slip), slip, np.nan)
    # A wheel never in contact has an all-NaN column: its mean is NaN, without numpy's
    # "Mean of empty slice" warning on the terminal.
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        mean_slip = (
            tuple(float(v) for v in np.nanmean(slip_in, axis=0))
            if np.any(np.isfinite(slip_in))
            else (math.nan,) * 6
        )
        max_slip = tuple(
            float(v) for v in np.nanmax(np.where(np.isfinite(slip_in), slip_in, 0), axis=0)
        )
    mean_all = float(np.nanmean(slip_in)) if np.any(np.isfinite(slip_in)) else math.nan
    torques = series.array("torques")
    rates = series.array("wheel_rates")
    energy = float(np.sum(np.abs(torques * rates)) * dt)
    slip_speed = np.where(contact, series.array("slip_speed"), np.nan)
    slip_distance = (
        float(np.nansum(slip_speed) * dt) if np.any(np.isfinite(slip_speed)) else math.nan
    )
    true = series.array("true_angles")
    est = series.array("estimated_angles")
    err = np.where(contact & np.isfinite(true), est - true, np.nan)
    with np.errstate(invalid="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        rms = (
            np.sqrt(np.nanmean(err**2, axis=0)) if np.any(np.isfinite(err)) else np.full(6, np.nan)
        )
    found = series.array("qp_found")
    x = series.array("x")
    return TrialSummary(
        label=label,
        seed=spec.seed,
        outcome=outcome,
        error=error,
        time=float(series.t[-1]),
        distance=float(x[-1] - x[0]),
        mean_slip=mean_slip,
        max_slip=max_slip,
        mean_slip_all=mean_all,
        slip_distance=slip_distance,
        energy=energy,
        angle_rms=tuple(float(v) for v in rms),
        qp_found_rate=float(found.mean()),
        fallback_steps=int(np.sum(series.array("fallback"))),
        mean_solve_us=solve_time / n * 1e6,
        timing=timing,
        steps=n,
    )


#: The random streams a trial's seed gives a random plugin (one taking ``rng``): the
#: estimator's and the controller's, independent of each other and of the sensor noise.
_ESTIMATOR_STREAM, _CONTROLLER_STREAM = 1, 2


def check_plugins(spec: TrialSpec) -> None:
    """Build ``spec``'s estimator and controller once, without a world, so that a setting
    they refuse (``-C stall_hold_time=-1``) fails before any trial rather than in each.

    Raises:
        ConfigError: what the plugin says.
    """
    from ..sim.sensors import SensorModel
    from ..sim.world import assumed_noise

    sc = spec.scenario
    rover = RockerBogie.preset(sc.rover)
    model = SensorModel(sc.sensors, sc.faults, np.random.default_rng(0), True)
    noise = assumed_noise(rover, model)
    for kind, name, build in (
        (
            "estimator",
            spec.estimator,
            lambda: ESTIMATORS.make_seeded(
                (spec.seed, _ESTIMATOR_STREAM),
                spec.estimator,
                rover,
                noise,
                **spec.estimator_params,
            ),
        ),
        (
            "controller",
            spec.controller,
            lambda: CONTROLLERS.make_seeded(
                (spec.seed, _CONTROLLER_STREAM),
                spec.controller,
                rover,
                1.0 / sc.rates.control,
                **spec.controller_params,
            ),
        ),
    ):
        try:
            plugin = build()
        except ConfigError as exc:
            raise ConfigError(f"{kind} {name!r}: {exc}") from None
        except Exception as exc:  # a plugin's own error: one line, with what usually causes it
            raise ConfigError(
                f"{kind} {name!r} could not be built: {type(exc).__name__}: {exc}"
                f"{_build_hint(kind, exc)}"
            ) from exc
        check_built(plugin, f"{kind} {name!r}", "super().__init__(rover, …)")


def _build_hint(kind: str, exc: Exception) -> str:
    """What usually causes a plugin's constructor to raise ``exc`` (or '')."""
    flag = "-E" if kind == "estimator" else "-C"
    text = str(exc)
    if isinstance(exc, AttributeError):
        return (
            " (the base class's __init__ calls reset(): set the attributes reset() uses before "
            "calling super().__init__(…), and do call it)"
        )
    if isinstance(exc, TypeError) and "abstract" in text:
        return f" ({'an' if kind == 'estimator' else 'a'} {kind} implements reset() and step())"
    if isinstance(exc, TypeError) and "required" in text:
        return f" (give it as {flag} KEY=VALUE, or give the parameter a default)"
    if isinstance(exc, ValueError):
        return f" (probably a setting the {kind} refuses: check the {flag} values)"
    return ""


def run_trial(
    spec: TrialSpec,
    record: bool = True,
    world_factory: Callable[[RockerBogie, Scenario, int], Backend] | None = None,
    progress: Callable[[float, float], None] | None = None,
) -> TrialResult:
    """Run one closed-loop trial.

    Args:
        spec: What to run.
        record: Whether to keep the time series (the summary needs it internally anyway;
            ``False`` drops it from the result to save memory in sweeps).
        world_factory: Builds the simulation backend from ``(rover, scenario, seed)``; defaults
            to the PyBullet :class:`~traction.sim.world.World`. The loop uses only the
            :class:`~traction.sim.backend.Backend` interface.
        progress: Called with (progress along x [m], the goal distance [m]) every 50 control
            steps.

    Returns:
        The result. Errors raised by plugins are caught and recorded (outcome ``"error"``).
    """
    from ..sim.world import World

    sc = spec.scenario
    rover = RockerBogie.preset(sc.rover)
    factory = world_factory or World.from_scenario
    series = TrialSeries()
    physics_time = sensors_time = estimator_time = controller_time = 0.0  # [s]
    solve_time = 0.0
    outcome: Outcome = "timeout"
    error = ""
    dt = 1.0 / sc.rates.control
    world = None
    try:
        world = factory(rover, sc, spec.seed)
        world.reset(x=sc.start_x)
        series.sensor_noise = world.sensor_noise()
        estimator = ESTIMATORS.make_seeded(
            (spec.seed, _ESTIMATOR_STREAM),
            spec.estimator,
            rover,
            series.sensor_noise,
            **spec.estimator_params,
        )
        controller = CONTROLLERS.make_seeded(
            (spec.seed, _CONTROLLER_STREAM), spec.controller, rover, dt, **spec.controller_params
        )
        goal = sc.goal
        x0 = float(world.truth().body_position[0])
        window = max(1, round(goal.stuck_time / dt))
        tip = math.radians(goal.tip_over)
        steps = round(goal.timeout / dt)
        for k in range(steps):
            # --- the loop: sim → sensors → estimator → controller → sim ---------------------
            t0 = time.perf_counter()
            truth = world.truth()
            measurement = world.sensors()
            t1 = time.perf_counter()
            estimate = estimator.step(measurement)
            t2 = time.perf_counter()
            # The harness's checks are not timed.
            check_estimate(spec.estimator, estimate, spec.estimator_params.get("pair"))
            t2b = time.perf_counter()
            command = controller.step(measurement, estimate, sc.target_speed)
            t3 = time.perf_counter()
            # What the motors apply (the world saturates too): recorded, and the energy's.
            command = applied_command(spec.controller, command, rover.motor_torque_limit)
            t3b = time.perf_counter()
            world.step(command.torques)
            t4 = time.perf_counter()
            # -----------------------------------------------------------------------------
            sensors_time += t1 - t0
            estimator_time += t2 - t1
            controller_time += t3 - t2b
            physics_time += t4 - t3b
            solve_time += command.solve_time
            series.record(truth, measurement, estimate, command, world.side_points())
            travelled = float(truth.body_position[0]) - x0
            if progress is not None and k % _PROGRESS_STEPS == 0:
                progress(min(max(travelled, 0.0), goal.distance), goal.distance)
            if travelled >= goal.distance:
                outcome = "success"
                break
            if abs(truth.body_pitch) > tip or abs(truth.body_roll) > tip:
                outcome = "tip-over"
                break
            if len(series) > window and series.x[-1] - series.x[-1 - window] < goal.stuck_distance:
                outcome = "stuck"
                break
    except Exception as exc:  # a plugin (or the sim) failed: record it, let the sweep go on
        outcome = "error"
        error = f"{type(exc).__name__}: {exc}"
        tb = traceback.extract_tb(exc.__traceback__)
        if tb:
            error += f" (at {tb[-1].filename}:{tb[-1].lineno})"
        error += read_only_hint(exc)
    finally:
        if world is not None:
            world.close()
    timing = LoopTiming(physics_time, sensors_time, estimator_time, controller_time)
    try:
        summary = _summarise(spec, series, outcome, error, dt, timing, solve_time)
    except Exception as exc:  # pragma: no cover - the checks above keep the series sound
        summary = TrialSummary.empty(
            spec.label(), spec.seed, "error", f"summary failed: {type(exc).__name__}: {exc}", timing
        )
    return TrialResult(spec, summary, series if record else None)


def check_estimate(name: str, estimate: object, pair: object = None) -> None:
    """Raise :class:`EstimatorError` unless ``estimate`` keeps the rover-estimator contract:
    a :class:`RoverEstimate` of six finite angles in [-π, π], six finite standard deviations
    ≥ 0 and six :class:`EstimateStatus` values. ``pair``, the chain's pair estimator where the
    run chose one (``-E pair=…``), is named too: the fault may be its."""
    name_text = f"{name!r} (its pair estimator {pair!r})" if isinstance(pair, str) else repr(name)
    fix = (
        "; a rover estimator's step() returns a RoverEstimate of six finite contact angles "
        "[rad], six standard deviations >= 0 and six EstimateStatus values, NaN inputs included"
    )
    if not isinstance(estimate, RoverEstimate):
        raise EstimatorError(f"estimator {name_text} returned a {type(estimate).__name__}{fix}")
    try:
        angles = np.asarray(estimate.contact_angles, dtype=float)
        std = np.asarray(estimate.contact_angle_std, dtype=float)
    except (TypeError, ValueError) as exc:
        raise EstimatorError(f"estimator {name_text} returned non-numbers ({exc}){fix}") from None
    statuses = estimate.status
    count = len(statuses) if isinstance(statuses, tuple | list) else "not a sequence of"
    if angles.shape != (6,) or std.shape != (6,) or count != 6:
        raise EstimatorError(
            f"estimator {name_text} returned {angles.shape} angles, {std.shape} standard "
            f"deviations and {count} statuses{fix}"
        )
    # ±π, with room for an angle wrapped in float32 (whose π is 9e-8 past math.pi).
    if not np.all(np.isfinite(angles)):
        raise EstimatorError(f"estimator {name_text} returned contact angles {angles}{fix}")
    if not np.all(np.abs(angles) <= math.pi + 1e-6):
        raise EstimatorError(
            f"estimator {name_text} returned contact angles {angles}, past ±π: in degrees? "
            f"Angles are in radians{fix}"
        )
    if not (np.all(np.isfinite(std)) and np.all(std >= 0.0)):
        raise EstimatorError(f"estimator {name_text} returned standard deviations {std}{fix}")
    if not all(isinstance(s, EstimateStatus) for s in estimate.status):
        known = ", ".join(s.value for s in EstimateStatus)
        raise EstimatorError(
            f"estimator {name_text} returned statuses {estimate.status}{fix} (statuses: {known})"
        )


def applied_command(name: str, command: object, limit: float) -> Command:
    """``command`` with its torques saturated at the motor ``limit`` [N·m], as the motors apply
    them.

    Raises:
        ControllerError: unless ``command`` is a :class:`Command` of six finite torques.
    """
    fix = "; a controller's step() returns a Command of six finite wheel torques [N·m]"
    if not isinstance(command, Command):
        raise ControllerError(f"controller {name!r} returned a {type(command).__name__}{fix}")
    torques = np.asarray(command.torques, dtype=float)
    if torques.shape != (6,) or not np.all(np.isfinite(torques)):
        raise ControllerError(f"controller {name!r} returned torques {torques}{fix}")
    clipped = np.clip(torques, -limit, limit)
    return command if np.array_equal(clipped, torques) else replace(command, torques=clipped)
