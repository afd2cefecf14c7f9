"""Choose ``ekf``'s ``chord_gate``: the terrain memory's check on the chord rule.

    python scripts/chord_check_study.py           # writes docs/results/chord-check.md
    python scripts/chord_check_study.py --seeds 3 --terrains 4 -o /tmp/c.md

The pair filter's chord rule, ``α ≈ (γ1 + γ2)/2 + l (κ1 − κ2)/12``, assumes a smooth slope
profile between the wheels. With a step's face between them and both wheels on level ground
it reads the chord's climb as a slope under both wheels, and the rigidity constraint and the
pitch dynamics cannot say otherwise (equal speeds and a steady pitch fit any common angle).
``chord_gate`` leaves the rule out where the ground the leading wheel remembers between the
two predicts its error beyond ``chord_gate`` standard deviations (``ContactEKF``,
``TerrainMemory.chord_error``).

Two sets of planar scenarios, none the benchmark's:

* **Steps** (the check's purpose): flat ground, a steep ramp standing in for a step's face (a
  point contact's centre path, ``RampProfile`` with a short blend), flat ground on top; up
  and down, at the fsrl-microrover's bogie scale (l = 0.14 m, 20 and 30 mm, 60° faces, 0.05
  m/s, σα 0.6°, σv 2 mm/s) and at the paper's (l = 1 m, 0.15 m, 45°, 0.2 m/s, σα 3°, σv
  0.01 m/s); 50 Hz, R at 150 % of the true noise. Scored: the RMS error of both wheels'
  angles while the face lies wholly between the wheels ("straddling"), and over the whole
  run after 2 s.
* **Smooth training terrains** (what it must not spoil): ``scripts/tune_pair_ekf.py``'s
  training family (sums of sines, l = 1 m), its paper and gyro noise variants.

The rule, for a default: a gate that does no harm, no worse than the ungated filter in the
mean whole-run error of every step case and in the mean front error of both training
variants, and lowers the mean straddling error over the step cases; of those, the lowest
straddling error. Otherwise the check stays off. (Written after a two-seed trial run of this
script had shown the figures' direction.)
"""

from __future__ import annotations

import argparse
import functools
import math
import multiprocessing as mp
import statistics
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tune_pair_ekf import GYRO_STD, training_terrains  # this folder is on the path

from traction.bench import command_line, markdown_header, publish
from traction.estimation import ContactEKF, SensorNoise
from traction.sim.planar import PairTruth, PlanarPair, measure
from traction.sim.profiles import RampProfile

#: The gates compared (None: no check, the filter before the check existed).
GATES: tuple[float | None, ...] = (None, 1.0, 2.0, 5.0)
#: Sample rate [Hz] and the transient [s] left out of the whole-run score.
RATE, TRANSIENT = 50.0, 2.0
#: Factor of the assumed noise on the true (the benchmark's R at 150 %).
R_FACTOR = 1.5


@dataclass(frozen=True)
class StepCase:
    """A planar step scenario (see the module docstring)."""

    name: str
    wheelbase: float  # [m]
    rise: float  # [m], negative for a step down
    face: float  # face angle [rad]
    blend: float  # [m]
    speed: float  # rear speed [m/s]
    pitch_std: float  # [rad]
    speed_std: float  # [m/s]

    def truth(self) -> tuple[PairTruth, float, float]:
        """The trajectory, and where the face starts and ends [m]."""
        start = 0.4 + self.wheelbase
        run = abs(self.rise) / math.tan(self.face) - self.blend
        incline = math.copysign(self.face, self.rise)
        profile = RampProfile(incline, start=start, blend=self.blend, length=max(run, 1e-3))
        end = start + 2 * self.blend + max(run, 1e-3)
        duration = (end + 2.5 * self.wheelbase) / self.speed
        pair = PlanarPair(profile, self.wheelbase, 0.0)
        return pair.trajectory(np.arange(0.0, duration, 1.0 / RATE), self.speed), start, end


STEPS = (
    StepCase(
        "bogie, 30 mm up", 0.14, 0.03, math.radians(60), 0.005, 0.05, math.radians(0.6), 0.002
    ),
    StepCase(
        "bogie, 30 mm down", 0.14, -0.03, math.radians(60), 0.005, 0.05, math.radians(0.6), 0.002
    ),
    StepCase(
        "bogie, 20 mm up", 0.14, 0.02, math.radians(60), 0.005, 0.05, math.radians(0.6), 0.002
    ),
    StepCase("paper, 0.15 m up", 1.0, 0.15, math.radians(45), 0.03, 0.2, math.radians(3.0), 0.01),
    StepCase(
        "paper, 0.15 m down", 1.0, -0.15, math.radians(45), 0.03, 0.2, math.radians(3.0), 0.01
    ),
)


def _rms(errors: np.ndarray) -> float:
    return math.degrees(math.sqrt(float(np.mean(errors**2))))


def _step_run(job: tuple[int, int, float | None]) -> tuple[float, float]:
    """(straddling RMS, whole-run RMS) [deg] of one step case, seed and gate."""
    case_index, seed, gate = job
    case = STEPS[case_index]
    truth, start, end = case.truth()
    true = SensorNoise(case.pitch_std, case.speed_std)
    log = measure(truth, true, np.random.default_rng(seed))
    est = ContactEKF(case.wheelbase, true.scaled(R_FACTOR), chord_gate=gate).run(log)
    rear, front = est.gamma_rear - truth.gamma_rear, est.gamma_front - truth.gamma_front
    straddle = (truth.u_rear < start) & (truth.u_front > end)
    after = truth.t >= TRANSIENT
    return (
        _rms(np.hstack([rear[straddle], front[straddle]])),
        _rms(np.hstack([rear[after], front[after]])),
    )


@functools.cache
def _terrains(n: int) -> list[PairTruth]:
    """The first ``n`` training terrains (made once per worker process)."""
    return training_terrains(n)


def _smooth_run(job: tuple[int, int, int, str, float | None]) -> tuple[float, float]:
    """(rear, front) RMS [deg] after 5 s on training terrain ``terrain`` of ``n``, one seed,
    variant and gate."""
    n, terrain, seed, variant, gate = job
    truth = _terrains(n)[terrain]
    speed = 0.1 * float(np.ptp(truth.v_front))
    true = SensorNoise(math.radians(3.0), speed, GYRO_STD if variant == "gyro" else None)
    log = measure(truth, true, np.random.default_rng(1000 + seed))
    est = ContactEKF(1.0, true.scaled(R_FACTOR), chord_gate=gate).run(log)
    after = truth.t >= 5.0
    return (
        _rms((est.gamma_rear - truth.gamma_rear)[after]),
        _rms((est.gamma_front - truth.gamma_front)[after]),
    )


def _label(gate: float | None) -> str:
    return "off" if gate is None else f"{gate:g}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10, help="noise seeds per step case")
    ap.add_argument("--terrains", type=int, default=12, help="smooth training terrains")
    ap.add_argument("--terrain-seeds", type=int, default=3, help="noise seeds per terrain")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("-o", "--output", type=Path, default=Path("docs/results/chord-check.md"))
    args = ap.parse_args()
    step_jobs = [(c, s, g) for g in GATES for c in range(len(STEPS)) for s in range(args.seeds)]
    variants = ("paper", "gyro")
    smooth_jobs = [
        (args.terrains, t, s, v, g)
        for g in GATES
        for v in variants
        for t in range(args.terrains)
        for s in range(args.terrain_seeds)
    ]
    with mp.get_context("spawn").Pool(args.workers) as pool:
        step_out = dict(zip(step_jobs, pool.map(_step_run, step_jobs), strict=True))
        smooth_out = dict(zip(smooth_jobs, pool.map(_smooth_run, smooth_jobs), strict=True))

    def pm(values: list[float]) -> str:
        return f"{statistics.mean(values):.2f} ± {statistics.pstdev(values):.2f}"

    lines = [
        *markdown_header(
            "The chord rule's check against the terrain memory (`chord_gate`)", command_line()
        ),
        f"`ekf` (`ContactEKF` defaults but `chord_gate`) on planar steps, {args.seeds} noise "
        "seeds each, and on smooth training terrains "
        f"({args.terrains} × {args.terrain_seeds} seeds per variant); see the script's "
        "docstring. RMS contact-angle error in degrees, mean ± std over runs.",
        "",
        "**Steps**: both wheels' RMS while the face lies between the wheels (straddling), "
        "and over the whole run after 2 s.",
        "",
        "| chord_gate | " + " | ".join(c.name for c in STEPS) + " | mean straddling |",
        "|---" * (len(STEPS) + 2) + "|",
    ]
    straddle_mean: dict[float | None, float] = {}
    whole: dict[tuple[float | None, int], float] = {}
    for g in GATES:
        cells, inside_all = [], []
        for c in range(len(STEPS)):
            runs = [step_out[(c, s, g)] for s in range(args.seeds)]
            inside = [r[0] for r in runs]
            inside_all.extend(inside)
            whole[(g, c)] = statistics.mean(r[1] for r in runs)
            cells.append(f"{pm(inside)} / {pm([r[1] for r in runs])}")
        straddle_mean[g] = statistics.mean(inside_all)
        lines.append(f"| {_label(g)} | " + " | ".join(cells) + f" | {straddle_mean[g]:.2f} |")
    lines += [
        "",
        "A cell: straddling / whole run.",
        "",
        "**Smooth training terrains**: rear / front RMS after 5 s.",
        "",
        "| chord_gate | " + " | ".join(f"{v} rear | {v} front" for v in variants) + " |",
        "|---" * (1 + 2 * len(variants)) + "|",
    ]
    fronts: dict[tuple[float | None, str], float] = {}
    for g in GATES:
        cells = []
        for v in variants:
            runs = [
                smooth_out[(args.terrains, t, s, v, g)]
                for t in range(args.terrains)
                for s in range(args.terrain_seeds)
            ]
            cells += [pm([r[0] for r in runs]), pm([r[1] for r in runs])]
            fronts[(g, v)] = statistics.mean(r[1] for r in runs)
        lines.append(f"| {_label(g)} | " + " | ".join(cells) + " |")
    harmless = [
        g
        for g in GATES[1:]
        if all(whole[(g, c)] <= whole[(None, c)] for c in range(len(STEPS)))
        and all(fronts[(g, v)] <= fronts[(None, v)] for v in variants)
        and straddle_mean[g] < straddle_mean[None]
    ]
    chosen = min(harmless, key=lambda g: straddle_mean[g]) if harmless else None
    lines += [
        "",
        "Gates that do no harm (see the docstring): "
        + (", ".join(_label(g) for g in harmless) or "none")
        + f". Chosen by the rule: {_label(chosen)}.",
        "",
    ]
    publish(lines, args.output)


if __name__ == "__main__":
    main()
