"""Does the joint-sign check of ``traction estimate-rover`` find flipped sign conventions,
and does it stay quiet on logs that are right?

    python scripts/joint_sign_check.py          # writes docs/results/rover-joint-signs.md
    python scripts/joint_sign_check.py --seeds 2 -o /tmp/s.md

For each scenario and seed, one closed-loop trial (traction-qp + ekf) is run and its sensor
log taken, as ``traction estimate-rover`` would read it. Then the log is checked by
:func:`~traction.estimation.rover_track.joint_sign_warnings` as logged and with one sign
convention broken: the left bogie angle negated, both bogie angles, the pitch with its rate,
the left rocker angle, the left side's three wheel rates, all six wheel rates. *Faults* rows
add the trial's fault injection: 10 % of the samples dropped (every channel NaN) and 1 %
spikes. The *sojourner* row checks the fsrl-microrover's log with the Sojourner's geometry
(a wrong ``--rover``).

Each cell counts the logs (of the seeds run) on which the check warned, and of those the
ones whose warning names the broken column (for the pitch: names the pitch). In the *as
logged* column every warning is a false alarm. The residuals are the median over seeds of
the left side's RMS height residual [mm] for the log's signs and with the left bogie
angle flipped.

The second table checks the wheel radius on the same logs (as recorded):
:func:`~traction.estimation.rover_track.wheel_radius_fit` with the geometry's wheel radius
set to the log's true radius (the fsrl-microrover's) times each of :data:`RADIUS_ERRORS`, and
with the geometry's own radius (for the *sojourner* row, the Sojourner's wheel: a wrong
``--rover`` as a user would give it).
Its cells count the logs warned about (every one is a false alarm at × 1) and give the
radius the fit found over the true one.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import statistics
from dataclasses import replace

from traction.bench import command_line, markdown_header, publish, study_arguments
from traction.estimation.rover_log import RoverLog
from traction.estimation.rover_track import (
    joint_sign_fits,
    joint_sign_suspicions,
    wheel_radius_fit,
)
from traction.rover import PRESETS
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario

FAULTS = {"faults.dropout_rate": 0.1, "faults.spike_rate": 0.01}
#: Row label -> (scenario, scenario overrides, the geometry the check assumes or None for the
#: scenario's rover).
SCENARIOS: dict[str, tuple[str, dict[str, float], str | None]] = {
    "incline-20": ("incline-20", {}, None),
    "undulating": ("undulating", {}, None),
    "low-friction-patch": ("low-friction-patch", {}, None),
    "rough": ("rough", {}, None),
    "step": ("step", {}, None),
    "undulating, faults": ("undulating", FAULTS, None),
    "rough, faults": ("rough", FAULTS, None),
    "undulating, checked as sojourner": ("undulating", {}, "sojourner"),
}


def _negate(log: RoverLog, field: str, columns: tuple[int, ...]) -> RoverLog:
    values = getattr(log, field)
    if values is None:
        return log
    values = values.copy()
    if values.ndim == 1:
        values = -values
    else:
        values[:, list(columns)] *= -1.0
    return replace(log, **{field: values})


#: Column label -> (how the log is broken, the column a right warning names).
BREAKS = {
    "as logged": (lambda log: log, None),
    "bogie_l negated": (lambda log: _negate(log, "bogie_angles", (0,)), "bogie_l"),
    "both bogies negated": (lambda log: _negate(log, "bogie_angles", (0, 1)), "bogie_l"),
    "pitch negated": (
        lambda log: _negate(_negate(log, "pitch", ()), "pitch_rate", ()),
        "pitch",
    ),
    "rocker_l negated": (lambda log: _negate(log, "rocker_angles", (0,)), "rocker_l"),
    "left wheel rates negated": (
        lambda log: _negate(log, "wheel_rates", (0, 1, 2)),
        "omega_l",
    ),
    "all wheel rates negated": (
        lambda log: _negate(log, "wheel_rates", tuple(range(6))),
        "omega_l",
    ),
}

#: Factors on the true wheel radius the check is given (a wrong ``--rover`` radius); None
#: stands for the geometry's own radius (a whole wrong ``--rover``, as a user would give it).
RADIUS_ERRORS: tuple[float | None, ...] = (1.0, 0.5, 0.7, 0.8, 1.25, 1.5, None)

Job = tuple[str, int]
Radius = tuple[bool, float]


def run_one(
    job: Job,
) -> tuple[str, dict[str, tuple[bool, bool]], tuple[float, float], dict[float | None, Radius]]:
    """(row label, per break: (warned, named the broken column), left residuals [mm], per
    radius error: (warned, the radius found over the true one))."""
    label, seed = job
    name, overrides, geometry = SCENARIOS[label]
    sc = load_scenario(name).with_params(dict(overrides))
    result = run_trial(TrialSpec(sc, "ekf", "traction-qp", seed))
    if result.series is None or result.summary.outcome == "error":
        raise RuntimeError(f"{label} seed {seed}: {result.summary.error}")
    log = result.series.sensor_log()
    rover = PRESETS[geometry or sc.rover]
    cells: dict[str, tuple[bool, bool]] = {}
    for column, (brk, culprit) in BREAKS.items():
        suspicions = joint_sign_suspicions(brk(log), rover)
        named = culprit is not None and any(s.names(culprit) for s in suspicions)
        cells[column] = (bool(suspicions), named)
    fits = joint_sign_fits(log, rover)
    left = [f for f in fits if f.side == "l"]
    residuals = (
        (1e3 * left[0].residuals_m[0], 1e3 * left[0].residuals_m[1])
        if left
        else (float("nan"), float("nan"))
    )
    radii: dict[float | None, Radius] = {}
    true_radius = PRESETS[sc.rover].wheel_radius
    for error in RADIUS_ERRORS:
        given = rover if error is None else replace(rover, wheel_radius=error * true_radius)
        fit = wheel_radius_fit(log, given)
        radii[error] = (
            (False, math.nan)
            if fit is None
            else (fit.off, fit.best_scale * given.wheel_radius / true_radius)
        )
    return label, cells, residuals, radii


def main() -> None:
    args = study_arguments(__doc__, seeds=10, output="docs/results/rover-joint-signs.md")
    jobs = [(label, seed) for label in SCENARIOS for seed in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    lines = [
        *markdown_header("Joint and pitch signs checked from a rover log", command_line()),
        f"Each scenario's closed-loop trial (traction-qp + ekf), {args.seeds} seeds; its "
        "sensor log checked as logged and with one sign broken (see the script's docstring). "
        "A cell is *warned / named the broken column*, out of the seeds. Residuals: median "
        "over seeds of the left side's RMS height residual about one track [mm], with the "
        "log's signs and with the bogie's flipped.",
        "",
        "| scenario | " + " | ".join(BREAKS) + " | residual, log's signs | bogie flipped |",
        "|---|" + "---|" * (len(BREAKS) + 2),
    ]
    for label in SCENARIOS:
        runs = [r for r in results if r[0] == label]
        cells = []
        for column in BREAKS:
            warned = sum(r[1][column][0] for r in runs)
            named = sum(r[1][column][1] for r in runs)
            cells.append(f"{warned}" if column == "as logged" else f"{warned} / {named}")
        logged = [r[2][0] for r in runs if r[2][0] == r[2][0]]
        flipped = [r[2][1] for r in runs if r[2][1] == r[2][1]]
        res = (
            [f"{statistics.median(logged):.2f}", f"{statistics.median(flipped):.2f}"]
            if logged
            else ["no verdict", "no verdict"]
        )
        lines.append(f"| {label} | " + " | ".join(cells + res) + " |")
    lines += [
        "",
        "The wheel radius, checked with the geometry's radius off by a factor (the same "
        "logs as recorded), and with the geometry as it is (the last column; the same as "
        "× 1 but for the row checked with another rover's geometry): a cell is *warned, out "
        "of the seeds; the radius found over the true one, median [min–max]*.",
        "",
        "| scenario | "
        + " | ".join(
            "geometry's own radius" if e is None else f"radius × {e:g}" for e in RADIUS_ERRORS
        )
        + " |",
        "|---|" + "---|" * len(RADIUS_ERRORS),
    ]
    for label in SCENARIOS:
        runs = [r for r in results if r[0] == label]
        cells = []
        for error in RADIUS_ERRORS:
            warned = sum(r[3][error][0] for r in runs)
            found = [r[3][error][1] for r in runs if not math.isnan(r[3][error][1])]
            cells.append(
                f"{warned}; {statistics.median(found):.3f} [{min(found):.3f}–{max(found):.3f}]"
                if found
                else f"{warned}; no verdict"
            )
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
