"""Aggregating trial summaries into comparison tables (and their JSON)."""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError
from .runner import TrialSummary

__all__ = [
    "COMPARE_ESTIMATORS",
    "COMPARE_GRID",
    "CompareRow",
    "aggregate",
    "compare_grid",
    "compare_json",
    "error_note",
    "markdown_table",
    "max_climbable",
]

#: The comparison grid of ``traction compare``: (controller, estimator).
#: The traction-qp estimators of :data:`COMPARE_GRID`.
COMPARE_ESTIMATORS: tuple[str, ...] = ("flat", "ekf", "truth")
COMPARE_GRID: tuple[tuple[str, str], ...] = (
    ("wheel-pi", "none"),
    *(("traction-qp", e) for e in COMPARE_ESTIMATORS),
)


def compare_grid(
    estimators: tuple[str, ...] = COMPARE_ESTIMATORS,
    controllers: tuple[str, ...] = ("traction-qp",),
) -> tuple[tuple[str, str], ...]:
    """The wheel-pi baseline, then each of ``controllers`` with each of ``estimators`` (names
    checked against the registries: unknown names fail with close matches).

    Raises:
        ConfigError: on an empty list, a name given twice, or wheel-pi among the controllers
            (it is the baseline, which ignores the estimate and always runs).
    """
    from ..control import CONTROLLERS
    from ..estimation import ESTIMATORS

    for flag, names in (("estimator", estimators), ("controller", controllers)):
        if not names:
            raise ConfigError(f"give at least one {flag} to compare")
        repeated = sorted({n for n in names if names.count(n) > 1})
        if repeated:
            raise ConfigError(f"{flag} {', '.join(map(repr, repeated))} given more than once")
    for name in estimators:
        ESTIMATORS.get(name)
    for name in controllers:
        CONTROLLERS.get(name)
        if name == "wheel-pi":
            raise ConfigError(
                "wheel-pi is the comparison's baseline and always runs (it ignores the "
                "estimate): leave it out of the controllers"
            )
    return (("wheel-pi", "none"), *((c, e) for c in controllers for e in estimators))


def _t975(dof: int) -> float:
    """The 97.5 % Student t quantile for ``dof`` degrees of freedom (the half-width factor of a
    95 % confidence interval); NaN without any."""
    if dof <= 0:
        return math.nan
    from scipy.stats import t as student_t

    return float(student_t.ppf(0.975, dof))


@dataclass(frozen=True)
class CompareRow:
    """One (controller, estimator) cell of a comparison, over its trials.

    Attributes:
        controller: Controller name.
        estimator: Estimator name (``"none"`` for controllers that ignore it).
        trials: Number of trials (errors included).
        errors: Trials that ended in an error.
        success_rate: Share of trials that reached the goal.
        mean_slip: Mean over trials of the mean |slip ratio|.
        slip_ci: Half-width of its 95 % confidence interval (Student t over trials).
        energy: Mean energy ∫Σ|τω|dt in [J].
        time: Mean time to the goal over successful trials in [s] (NaN if none).
        angle_rms: Mean estimator RMS error in [rad] (NaN for ``none``).
        distance: Mean progress in [m].
    """

    controller: str
    estimator: str
    trials: int
    errors: int
    success_rate: float
    mean_slip: float
    slip_ci: float
    energy: float
    time: float
    angle_rms: float
    distance: float

    @property
    def label(self) -> str:
        """``controller + estimator``."""
        return (
            self.controller if self.estimator == "none" else f"{self.controller} + {self.estimator}"
        )


def _mean(values: Sequence[float]) -> float:
    finite = [v for v in values if math.isfinite(v)]
    return statistics.fmean(finite) if finite else math.nan


def aggregate(controller: str, estimator: str, summaries: Sequence[TrialSummary]) -> CompareRow:
    """Reduce one cell's trials to a row."""
    ok = [s for s in summaries if s.outcome != "error"]
    slips = [s.mean_slip_all for s in ok if math.isfinite(s.mean_slip_all)]
    mean_slip = statistics.fmean(slips) if slips else math.nan
    ci = (
        _t975(len(slips) - 1) * statistics.stdev(slips) / math.sqrt(len(slips))
        if len(slips) > 1
        else math.nan
    )
    return CompareRow(
        controller=controller,
        estimator=estimator,
        trials=len(summaries),
        errors=len(summaries) - len(ok),
        success_rate=(sum(s.success for s in summaries) / len(summaries)) if summaries else 0.0,
        mean_slip=mean_slip,
        slip_ci=ci,
        energy=_mean([s.energy for s in ok]),
        time=_mean([s.time for s in ok if s.success]),
        angle_rms=math.nan if estimator == "none" else _mean([s.mean_angle_rms for s in ok]),
        distance=_mean([s.distance for s in ok]),
    )


def _fmt(value: float, spec: str) -> str:
    return "–" if not math.isfinite(value) else format(value, spec)


def error_note(errors: int) -> str:
    """`` (N errors)`` after a table cell with trials that ended in an error, else nothing."""
    return f" ({errors} error{'' if errors == 1 else 's'})" if errors else ""


def markdown_table(rows: Sequence[CompareRow]) -> str:
    """The comparison as a markdown table."""
    lines = [
        "| controller + estimator | trials | success | mean slip (95 % CI) | energy [J] | "
        "time [s] | angle RMS [deg] |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r.label} | {r.trials}{error_note(r.errors)} | {r.success_rate:.0%} | "
            f"{_fmt(r.mean_slip, '.4f')} ± {_fmt(r.slip_ci, '.4f')} | {_fmt(r.energy, '.2f')} | "
            f"{_fmt(r.time, '.1f')} | {_fmt(math.degrees(r.angle_rms), '.2f')} |"
        )
    return "\n".join(lines)


def compare_json(scenario: str, rows: Sequence[CompareRow]) -> dict[str, Any]:
    """The ``--json`` document: ``{"scenario": …, "rows": [{controller, estimator, trials,
    success_rate, mean_slip, energy, time, angle_rms_deg}, …]}`` (NaN becomes null; the angle
    RMS in degrees, as in the markdown table)."""

    def clean(v: float) -> float | None:
        return v if math.isfinite(v) else None

    return {
        "scenario": scenario,
        "rows": [
            {
                "controller": r.controller,
                "estimator": r.estimator,
                "trials": r.trials,
                "success_rate": r.success_rate,
                "mean_slip": clean(r.mean_slip),
                "mean_slip_ci95": clean(r.slip_ci),
                "energy": clean(r.energy),
                "time": clean(r.time),
                "angle_rms_deg": clean(math.degrees(r.angle_rms)),
                "errors": r.errors,
            }
            for r in rows
        ],
    }


def max_climbable(values: Sequence[float], success: Sequence[float], level: float = 0.5) -> float:
    """Largest swept value at which the success rate is at least ``level`` (NaN if none)."""
    best = math.nan
    for v, s in zip(values, success, strict=True):
        if s >= level and (math.isnan(best) or v > best):
            best = v
    return best
