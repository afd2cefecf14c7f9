"""Paper benchmark: the planar two-wheel simulation of paper §4 on a terrain fixed in the repo.

Every estimator runs over the same noisy logs (one per seed) of the exact planar truth; the RMS
contact-angle error per wheel after the transient is averaged over the seeds (mean ± standard
deviation), next to the paper's reported 1.60° (front) and 1.65° (rear). Three variants: the
paper's noise (σ_v = 10 % of the front-wheel speed range), a harder one (σ_v = 0.02 m/s) and,
outside the paper's setup, the paper's noise plus a measured pitch rate (a gyro), which shows
what the cheapest extra sensor buys.
"""

from __future__ import annotations

import math
import statistics
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from types import MappingProxyType

import numpy as np

from ..config import from_mapping, load_toml
from ..errors import ConfigError
from ..estimation import PAIR_ESTIMATORS, PairEstimates, PairLog, SensorNoise, rts_smooth
from ..sim.planar import PairTruth, PlanarPair, measure
from ..sim.profiles import Sines
from . import markdown_header

__all__ = [
    "CONFIGURED",
    "MAP_SMOOTHER",
    "SCALED",
    "SINGLE",
    "SMOOTHER",
    "SMOOTHERS",
    "VARIANTS",
    "BenchRow",
    "EstimationBench",
    "PlanarScenario",
    "load_planar_scenario",
    "render_markdown",
    "run_estimation_bench",
]

#: Label of the offline smoother row (RTS over the ``ekf`` model).
SMOOTHER = "ekf + RTS smoother (offline)"
#: Label of the offline smoother row over the terrain-map model.
MAP_SMOOTHER = "ekf-map + RTS smoother (offline)"
#: Smoother rows and the estimator each one smooths.
SMOOTHERS: Mapping[str, str] = MappingProxyType({SMOOTHER: "ekf", MAP_SMOOTHER: "ekf-map"})
#: Label of the row for ``ekf`` without its sign hypotheses (one filter, the sign gate).
SINGLE = "ekf, one hypothesis (sign gate)"
#: Label of the row for ``ekf`` taking the two speed readings as equally scaled (it learns
#: their ratio by default; on these logs it is 1, so the row measures what learning it costs
#: where it is not needed).
SCALED = "ekf, equal speed scales"
#: Extra rows of registered estimators with non-default settings: (name, parameters).
CONFIGURED: Mapping[str, tuple[str, Mapping[str, object]]] = MappingProxyType(
    {
        SINGLE: ("ekf", MappingProxyType({"sign_hypotheses": False})),
        SCALED: ("ekf", MappingProxyType({"speed_scale_std": None})),
    }
)
#: Noise variants: the paper's, a harder speed noise, the paper's plus a gyro.
VARIANTS = ("paper", "hard", "gyro")


@dataclass(frozen=True)
class Vehicle:
    """wheelbase [m], wheel_radius [m], rear_speed [m/s]."""

    wheelbase: float
    wheel_radius: float
    rear_speed: float


@dataclass(frozen=True)
class Sampling:
    """rate [Hz], duration [s], transient [s] left out of the scores."""

    rate: float
    duration: float
    transient: float

    def __post_init__(self) -> None:
        if not (self.rate > 0 and self.duration > 0 and 0 <= self.transient < self.duration):
            raise ConfigError("sampling needs rate > 0, duration > 0 and 0 <= transient < duration")


@dataclass(frozen=True)
class TerrainSines:
    """Parallel lists of amplitudes [m], wavelengths [m] and phases [rad]."""

    amplitudes: tuple[float, ...]
    wavelengths: tuple[float, ...]
    phases: tuple[float, ...]


@dataclass(frozen=True)
class NoiseSpec:
    """Pitch noise [deg], speed noise as a fraction of the front-speed range, the hard variant's
    speed noise [m/s], the factor from true noise to the filters' R, and the gyro variant's
    pitch-rate noise [rad/s]."""

    pitch_std_deg: float
    speed_std_fraction: float
    hard_speed_std: float
    r_factor: float
    gyro_std: float = 0.01


@dataclass(frozen=True)
class Reference:
    """The paper's reported RMS errors [deg]."""

    paper_rms_front_deg: float
    paper_rms_rear_deg: float


@dataclass(frozen=True)
class PlanarScenario:
    """The benchmark scenario (see ``bench/scenarios/paper-planar.toml``)."""

    vehicle: Vehicle
    sampling: Sampling
    terrain: TerrainSines
    noise: NoiseSpec
    reference: Reference
    name: str = "paper-planar"

    def profile(self) -> Sines:
        """The terrain profile."""
        t = self.terrain
        return Sines.of(t.amplitudes, t.wavelengths, t.phases)

    def truth(self) -> PairTruth:
        """The exact trajectory (deterministic)."""
        pair = PlanarPair(self.profile(), self.vehicle.wheelbase, self.vehicle.wheel_radius)
        n = round(self.sampling.duration * self.sampling.rate) + 1
        t = np.arange(n) / self.sampling.rate
        return pair.trajectory(t, self.vehicle.rear_speed)

    def true_noise(self, truth: PairTruth, variant: str) -> SensorNoise:
        """The simulated sensor noise of ``variant`` (one of :data:`VARIANTS`)."""
        pitch = math.radians(self.noise.pitch_std_deg)
        paper_speed = self.noise.speed_std_fraction * float(np.ptp(truth.v_front))
        if variant == "paper":
            return SensorNoise(pitch, paper_speed)
        if variant == "hard":
            return SensorNoise(pitch, self.noise.hard_speed_std)
        if variant == "gyro":
            return SensorNoise(pitch, paper_speed, self.noise.gyro_std)
        raise ConfigError(f"unknown variant {variant!r}; use one of {', '.join(VARIANTS)}")


def load_planar_scenario(path: str | Path | None = None) -> PlanarScenario:
    """Load the benchmark scenario, by default the one shipped with the package."""
    if path is None:
        ref = resources.files("traction.bench") / "scenarios" / "paper-planar.toml"
        with resources.as_file(ref) as p:
            data = load_toml(p)
        name = "paper-planar"
    else:
        data = load_toml(path)
        name = Path(path).stem
        try:
            return from_mapping(PlanarScenario, {**data, "name": name})
        except ConfigError as exc:
            raise ConfigError(
                f"{path}: not a valid planar benchmark scenario ({exc}); the format is that of "
                "src/traction/bench/scenarios/paper-planar.toml (a trial scenario TOML is for "
                "traction trial, compare and sweep)"
            ) from exc
    return from_mapping(PlanarScenario, {**data, "name": name})


@dataclass(frozen=True)
class BenchRow:
    """One estimator on one variant, over all seeds.

    Attributes:
        variant: One of :data:`VARIANTS`.
        estimator: Registry name, or a label of :data:`SMOOTHERS` or :data:`CONFIGURED`.
        rear_deg: RMS rear error per seed [deg].
        front_deg: RMS front error per seed [deg].
        us_per_step: Wall time per step per seed [µs].
    """

    variant: str
    estimator: str
    rear_deg: tuple[float, ...]
    front_deg: tuple[float, ...]
    us_per_step: tuple[float, ...]

    @staticmethod
    def _ms(values: Sequence[float]) -> tuple[float, float]:
        mean = statistics.fmean(values)
        std = statistics.stdev(values) if len(values) > 1 else 0.0
        return mean, std

    @property
    def rear(self) -> tuple[float, float]:
        """Mean and standard deviation over seeds of the rear RMS error [deg]."""
        return self._ms(self.rear_deg)

    @property
    def front(self) -> tuple[float, float]:
        """Mean and standard deviation over seeds of the front RMS error [deg]."""
        return self._ms(self.front_deg)

    @property
    def median_us(self) -> float:
        """Median wall time per step [µs]."""
        return statistics.median(self.us_per_step)


def filterpy_floor_us(dim_x: int = 7, dim_z: int = 6, repeats: int = 3000) -> float:
    """Median wall time [µs] of one bare filterpy ``predict()`` + ``update()`` of the given
    dimensions: the cost no estimator wrapping filterpy can go below."""
    from filterpy.kalman import ExtendedKalmanFilter

    kf = ExtendedKalmanFilter(dim_x, dim_z)
    kf.x = np.zeros((dim_x, 1))
    kf.P = np.eye(dim_x)
    kf.Q = 1e-3 * np.eye(dim_x)
    H = np.eye(dim_z, dim_x)
    R = np.eye(dim_z)
    z = np.ones((dim_z, 1))
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        kf.predict()
        kf.update(z, lambda _x: H, lambda x: H @ x, R=R)
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e6


@dataclass
class EstimationBench:
    """All rows of a benchmark run, plus the logs and estimates of the first seed for plots."""

    scenario: PlanarScenario
    seeds: int
    rows: list[BenchRow] = field(default_factory=list)
    filterpy_us: float = math.nan
    #: The size (states, measurements) at which ``filterpy_us`` was timed: ``ekf``'s (its
    #: seven states and the learned speed scale).
    filterpy_size: tuple[int, int] = (8, 6)
    #: The bare filterpy step at the size of ``ekf-map``'s filter: (states, measurements, µs).
    filterpy_ekf: tuple[int, int, float] = (0, 0, math.nan)
    example_log: dict[str, PairLog] = field(default_factory=dict)
    example: dict[tuple[str, str], PairEstimates] = field(default_factory=dict)

    @property
    def index(self) -> set[tuple[str, str]]:
        """The (variant, estimator) pairs that have a row."""
        return {(r.variant, r.estimator) for r in self.rows}

    def row(self, variant: str, estimator: str) -> BenchRow:
        """The row of one variant and estimator."""
        for r in self.rows:
            if r.variant == variant and r.estimator == estimator:
                return r
        raise KeyError((variant, estimator))


def run_estimation_bench(
    scenario: PlanarScenario,
    seeds: int = 20,
    estimators: Sequence[str] = ("flat", "kinematic", "ekf-paper", "ekf", "ekf-map"),
    variants: Sequence[str] = VARIANTS,
    smoother: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> EstimationBench:
    """Run every estimator over ``seeds`` noisy logs of each variant.

    Args:
        scenario: The benchmark scenario.
        seeds: Number of noise seeds (0 … seeds − 1).
        estimators: Pair-estimator names.
        variants: Noise variants.
        smoother: Whether to add the offline RTS smoothers over the ``ekf`` and ``ekf-map``
            models (each only when its estimator is in ``estimators``).
        progress: Called with (done, total) after each run.
    """
    if seeds < 1:
        raise ConfigError(f"seeds must be >= 1, got {seeds}")
    for name in estimators:
        PAIR_ESTIMATORS.get(name)  # fail early on an unknown name
    truth = scenario.truth()
    l = scenario.vehicle.wheelbase
    after = scenario.sampling.transient
    smoothers = [s for s, e in SMOOTHERS.items() if smoother and e in estimators]
    names = [
        *(n for e in estimators for n in (e, *(c for c, (b, _) in CONFIGURED.items() if b == e))),
        *smoothers,
    ]
    bench = EstimationBench(scenario, seeds)
    noises = {v: scenario.true_noise(truth, v) for v in variants}  # unknown variants fail here
    total, done = len(variants) * seeds * len(names), 0
    for variant in variants:
        true = noises[variant]
        assumed = true.scaled(scenario.noise.r_factor)
        per: dict[str, list[tuple[float, float, float]]] = {n: [] for n in names}
        for seed in range(seeds):
            log = measure(truth, true, np.random.default_rng(seed))
            for name in names:
                est_name, params = CONFIGURED.get(name, (SMOOTHERS.get(name, name), {}))
                estimator = PAIR_ESTIMATORS.make(est_name, l, assumed, **params)
                start = time.perf_counter()
                result = rts_smooth(estimator, log) if name in SMOOTHERS else estimator.run(log)
                elapsed = time.perf_counter() - start
                rear, front = result.rms_error(log, after)
                per[name].append(
                    (math.degrees(rear), math.degrees(front), elapsed / len(log) * 1e6)
                )
                if seed == 0:
                    bench.example_log[variant] = log
                    bench.example[(variant, name)] = result
                done += 1
                if progress is not None:
                    progress(done, total)
        for name in names:
            rear_deg, front_deg, us = zip(*per[name], strict=True)
            bench.rows.append(BenchRow(variant, name, rear_deg, front_deg, us))
    bench.filterpy_us = filterpy_floor_us(*bench.filterpy_size)
    if "ekf-map" in estimators:
        probe = PAIR_ESTIMATORS.make("ekf-map", l, SensorNoise(0.05, 0.01))
        dims = getattr(probe, "dim", 0), 3
        bench.filterpy_ekf = (*dims, filterpy_floor_us(*dims))
    return bench


def _single_cost(bench: EstimationBench) -> str:
    """The one-hypothesis ``ekf``'s cost, as a clause, when it was run."""
    if ("paper", SINGLE) not in bench.index:
        return ""
    one = bench.row("paper", SINGLE)
    return (
        f"; with one hypothesis {one.median_us:.0f} µs, "
        f"{one.median_us / bench.filterpy_us:.1f}×, at front {one.front[0]:.2f}°"
    )


def _targets(bench: EstimationBench) -> list[str]:
    """The issue's targets for ``ekf``, computed from the rows: met or missed, with figures.

    Each verdict is given when the rows it needs were run (a partial run gives fewer)."""
    if ("paper", "ekf") not in bench.index:
        return []
    ekf = bench.row("paper", "ekf")
    ref = bench.scenario.reference

    def verdict(ok: bool) -> str:
        return "met" if ok else "**missed**"

    worst = max(ekf.rear[0], ekf.front[0])
    out = [
        "## Targets (paper noise unless stated)",
        "",
        f"* `ekf` ≤ 1.0° RMS on both wheels: {verdict(worst <= 1.0)} (rear {ekf.rear[0]:.2f}°, "
        f"front {ekf.front[0]:.2f}°).",
    ]
    if ("paper", SMOOTHER) in bench.index:
        smooth = bench.row("paper", SMOOTHER)
        ratio = max(ekf.rear[0] / smooth.rear[0], ekf.front[0] / smooth.front[0])
        out.append(
            f"* `ekf` within 1.5× of the smoother: {verdict(ratio <= 1.5)} "
            f"(worst wheel {ratio:.2f}×)."
        )
    out.append(
        f"* ≤ 50 µs per step: {verdict(ekf.median_us <= 50)} ({ekf.median_us:.0f} µs median, "
        f"{ekf.median_us / bench.filterpy_us:.1f}× the bare filterpy step timed in the same "
        f"run{_single_cost(bench)})."
    )
    beats = []
    if ("paper", "ekf-paper") in bench.index:
        paper = bench.row("paper", "ekf-paper")
        ok = ekf.rear[0] < paper.rear[0] and ekf.front[0] < paper.front[0]
        beats.append(f"beats `ekf-paper`: {verdict(ok)}")
    beats.append(
        f"beats the paper's reported {ref.paper_rms_rear_deg:.2f}° rear / "
        f"{ref.paper_rms_front_deg:.2f}° front: rear "
        f"{verdict(ekf.rear[0] < ref.paper_rms_rear_deg)}, front "
        f"{verdict(ekf.front[0] < ref.paper_rms_front_deg)} (the paper's figures are for its "
        "own, unpublished terrain)"
    )
    text = "; ".join(beats)
    out.append(f"* {text[0].upper()}{text[1:]}.")
    if ("paper", "ekf-map") in bench.index:
        mapped = bench.row("paper", "ekf-map")
        hard = [bench.row("hard", n) for n in ("ekf", "ekf-map") if ("hard", n) in bench.index]
        line = (
            f"* `ekf-map` (terrain map) against `ekf`: rear {mapped.rear[0]:.2f}° vs "
            f"{ekf.rear[0]:.2f}°, front {mapped.front[0]:.2f}° vs {ekf.front[0]:.2f}°"
        )
        if len(hard) == 2:
            line += (
                f"; harder variant rear {hard[1].rear[0]:.2f}° vs {hard[0].rear[0]:.2f}°, front "
                f"{hard[1].front[0]:.2f}° vs {hard[0].front[0]:.2f}°"
            )
        out.append(line + ".")
    gyro = {n: bench.row("gyro", n) for n in ("ekf", "ekf-map") if ("gyro", n) in bench.index}
    if gyro:
        sigma = bench.scenario.noise.gyro_std
        parts = [
            f"`{n}` rear {r.rear[0]:.2f}°, front {r.front[0]:.2f}° "
            f"(≤ 1.0° on both wheels: {verdict(max(r.rear[0], r.front[0]) <= 1.0)})"
            for n, r in gyro.items()
        ]
        out.append(
            f"* Not the paper's setup: with a gyro (σα̇ = {sigma:g} rad/s) and the paper's other "
            f"noise, {'; '.join(parts)}."
        )
    return [*out, ""]


def render_markdown(bench: EstimationBench, command: str, figure: str | None = None) -> str:
    """The results as a markdown document: settings, one table per variant, the targets."""
    sc = bench.scenario
    truth_note = (
        f"l = {sc.vehicle.wheelbase} m, r = {sc.vehicle.wheel_radius} m, rear speed "
        f"{sc.vehicle.rear_speed} m/s, {sc.sampling.rate:g} Hz, {sc.sampling.duration:g} s, "
        f"first {sc.sampling.transient:g} s left out; σα = {sc.noise.pitch_std_deg}°, "
        f"R = ({sc.noise.r_factor}·σ)², pitch rate not measured (except in the gyro variant); "
        f"{bench.seeds} seed{'s' if bench.seeds != 1 else ''}."
    )
    lines = [
        *markdown_header("Contact-angle estimation benchmark (paper §4)", command),
        f"Scenario `{sc.name}`: {truth_note}",
        "",
    ]
    for variant, title in (
        (
            "paper",
            f"Paper noise: σv = {100 * sc.noise.speed_std_fraction:g} % of the front-speed range",
        ),
        ("hard", f"Harder: σv = {sc.noise.hard_speed_std} m/s"),
        (
            "gyro",
            f"Paper noise plus a gyro: σα̇ = {sc.noise.gyro_std:g} rad/s (not in the paper)",
        ),
    ):
        rows = [r for r in bench.rows if r.variant == variant]
        if not rows:
            continue
        lines += [
            f"## {title}",
            "",
            "| estimator | rear RMS [deg] | front RMS [deg] | median µs/step |",
            "|---|---|---|---|",
        ]
        for r in rows:
            (rm, rs), (fm, fs) = r.rear, r.front
            lines.append(
                f"| {r.estimator} | {rm:.2f} ± {rs:.2f} | {fm:.2f} ± {fs:.2f} | {r.median_us:.0f} |"
            )
        lines.append(
            f"| paper (reported, its own terrain) | {sc.reference.paper_rms_rear_deg:.2f} | "
            f"{sc.reference.paper_rms_front_deg:.2f} | – |"
        )
        lines.append("")
    lines += _targets(bench)
    lines += [
        f"A bare filterpy `predict()` + `update()` ({bench.filterpy_size[0]} states, "
        f"{bench.filterpy_size[1]} measurements) takes "
        f"{bench.filterpy_us:.0f} µs per step in the same run: the floor for any estimator "
        "that wraps filterpy.",
        "",
    ]
    if any(r.estimator == SINGLE for r in bench.rows):
        lines += [
            "`ekf` runs as a two-component Gaussian sum while the sign of the front wheel's "
            "relative angle γ2 − α is uncertain (each component linearised on its own side, "
            "weighted by its measurement likelihood), which doubles its cost while both live; "
            f"`{SINGLE}` is the same filter with one hypothesis and the sign gate instead, timed "
            "in the same run.",
            "",
        ]
    if any(r.estimator == MAP_SMOOTHER for r in bench.rows):
        lines += [
            f"The {MAP_SMOOTHER} does not smooth across the filter's restarts (a restart "
            "replaces the state by the pitch-only twin's): seeds whose last restart comes near "
            "the end of the log keep filtered errors there, hence its wide spread.",
            "",
        ]
    n, m, us = bench.filterpy_ekf
    if n:
        lines += [
            f"At the size of `ekf-map`'s filter ({n} states, {m} measurements) the bare step "
            f"takes {us:.0f} µs; without a gyro `ekf-map` runs two filters of about that size "
            "(the estimate and its pitch-only guard, which has no speed scale), with one only "
            "the estimate.",
            "",
        ]
    if figure:
        lines += [f"![Fig. 5 style: actual against estimated contact angles]({figure})", ""]
    return "\n".join(lines)
