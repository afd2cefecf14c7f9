"""Does the one-track check of ``traction estimate-rover`` stay quiet on a rover that turns?

    python scripts/turning_check.py                 # writes docs/results/rover-track-turning.md
    python scripts/turning_check.py --seeds 2 -o /tmp/t.md

The check assumes that the wheels of a side follow one another over the same ground, and it
lays the axles out along x by the wheel odometry. A skid-steered turn disturbs both: the
wheels roll further than the body moves along x (1/cos of the heading, and the sideways
scrub of skid steering), and on real ground each wheel's path is its own. This simulation
tests the first only: its contact puts each side's wheels on that side's profile at their
x whatever their y (``undulating`` does not depend on y anyway; ``rough``'s two profiles
stay with their sides), so a turn never puts the wheels of a side on different ground.
The trials elsewhere all drive straight, so here the wheel-pi baseline is made to steer:
its left wheels are driven at ``1 + s(t)`` times the target rate and its right wheels at
``1 − s(t)``, with ``s(t) = bias + weave · sin(2π t / period)`` (:class:`SteeringWheelPI`;
it feeds the PI loops the measured rates divided by those factors, so each loop settles at
its own side's rate). *weave* is a slalom (the heading swings and comes back), *curve* a
steady turn to the left, *weave + curve* both.

For each scenario, drive and seed one closed-loop trial of that controller (with ``ekf``,
whose estimates it ignores) runs to the scenario's goal or its timeout, and its sensor log
is checked as logged (a warning is a false alarm) and with the left bogie angle negated
(the warning should name ``bogie_l``). The heading is the body's yaw in the simulation,
sampled every 50 control steps: its largest magnitude and its largest change over any 5 s
are given (the median over seeds of each log's largest), with the body's largest distance
sideways.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import statistics
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pybullet as p

from traction.bench import command_line, markdown_header, publish, study_arguments
from traction.control.base import Command
from traction.control.wheel_pi import WheelPI
from traction.estimation.rover_track import check_track
from traction.estimation.rover_types import RoverEstimate, RoverMeasurement
from traction.rover import PRESETS, RockerBogie
from traction.sim.world import World
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario


class SteeringWheelPI(WheelPI):
    """wheel-pi with the sides driven at ``1 ± s(t)`` times the target wheel rate.

    Args:
        rover: Geometry, inertia and motor limit.
        dt: Control period in [s].
        weave: Amplitude of the slalom term of ``s`` [1].
        period: Its period [s].
        bias: Constant term of ``s`` [1] (positive: the left side faster, a right turn).
    """

    name = "steering-wheel-pi"

    def __init__(
        self,
        rover: RockerBogie,
        dt: float,
        *,
        weave: float = 0.0,
        period: float = 10.0,
        bias: float = 0.0,
    ) -> None:
        self.weave, self.period, self.bias = weave, period, bias
        super().__init__(rover, dt)

    def reset(self) -> None:
        super().reset()
        self._t = 0.0

    def step(
        self, measurement: RoverMeasurement, estimate: RoverEstimate, target_speed: float
    ) -> Command:
        s = self.bias + self.weave * math.sin(2.0 * math.pi * self._t / self.period)
        self._t += self.dt
        factors = np.array([1.0 + s] * 3 + [1.0 - s] * 3)
        steered = replace(measurement, wheel_rates=measurement.wheel_rates / factors)
        return super().step(steered, estimate, target_speed)


#: Drive label -> SteeringWheelPI settings.
#: Turns gentle enough that the rover still heads along x to the goal (skid steering turns
#: it far less than the side speeds' difference would without scrub).
DRIVES: dict[str, dict[str, float]] = {
    "straight": {},
    "weave ±20 %, 20 s": {"weave": 0.2, "period": 20.0},
    "weave ±30 %, 20 s": {"weave": 0.3, "period": 20.0},
    "curve 12 %": {"bias": -0.12},
    "weave ±30 % + curve 12 %": {"weave": 0.3, "period": 20.0, "bias": -0.12},
}
SCENARIOS = ("undulating", "rough")

Job = tuple[str, str, int]


@dataclass(frozen=True)
class DriveResult:
    """One log's findings.

    Attributes:
        scenario, drive, seed: The job.
        false_alarm: Whether the log as logged was warned about.
        flip_warned: Whether it was with ``bogie_l`` negated...
        flip_named: ...and the warning named ``bogie_l``.
        heading_deg: Largest |heading| [deg].
        swing_deg: Largest heading change within 5 s [deg].
        drift_m: Largest distance sideways from the start line [m].
        sides_judged: Sides with a sign verdict, as logged.
        summary: The check's summary line, as logged.
    """

    scenario: str
    drive: str
    seed: int
    false_alarm: bool
    flip_warned: bool
    flip_named: bool
    heading_deg: float
    swing_deg: float
    drift_m: float
    sides_judged: int
    summary: str


def run_one(job: Job) -> DriveResult:
    """The trial of one (scenario, drive, seed) and the check of its log."""
    scenario, drive, seed = job
    sc = load_scenario(scenario)
    worlds: list[World] = []

    def factory(*args: Any, **kwargs: Any) -> World:
        world = World.from_scenario(*args, **kwargs)
        worlds.append(world)
        return world

    headings: list[float] = []  # yaw [rad]
    drift: list[float] = []  # |y| [m]

    def progress(_x: float, _goal: float) -> None:
        world = worlds[-1]
        client = world.client_id  # the body's pose, which Truth does not hold
        pos, quat = p.getBasePositionAndOrientation(world.handle.body_id, physicsClientId=client)
        headings.append(p.getEulerFromQuaternion(quat, physicsClientId=client)[2])
        drift.append(abs(pos[1]))

    controller = f"{__name__}:SteeringWheelPI"
    spec = TrialSpec(sc, "ekf", controller, seed, controller_params=dict(DRIVES[drive]))
    result = run_trial(spec, world_factory=factory, progress=progress)
    if result.series is None or result.summary.outcome == "error":
        raise RuntimeError(f"{scenario} {drive} seed {seed}: {result.summary.error}")
    log = result.series.sensor_log()
    rover = PRESETS[sc.rover]
    logged = check_track(log, rover)
    bogies = log.bogie_angles.copy()
    bogies[:, 0] *= -1.0
    flipped = check_track(replace(log, bogie_angles=bogies), rover)
    named = any(s.names("bogie_l") for s in flipped.suspicions)
    h = np.unwrap(headings) if headings else np.zeros(1)
    worst = float(np.degrees(np.max(np.abs(h))))
    window = max(1, round(5.0 * sc.rates.control / 50.0))  # samples in 5 s
    swing = max(
        float(np.degrees(np.ptp(h[i : i + window + 1]))) for i in range(max(1, h.size - window))
    )
    return DriveResult(
        scenario,
        drive,
        seed,
        false_alarm=bool(logged.warnings()),
        flip_warned=bool(flipped.warnings()),
        flip_named=named,
        heading_deg=worst,
        swing_deg=swing,
        drift_m=max(drift, default=0.0),
        sides_judged=len(logged.fits),
        summary=logged.summary(),
    )


def main() -> None:
    args = study_arguments(__doc__, seeds=10, output="docs/results/rover-track-turning.md")
    jobs = [(s, d, seed) for s in SCENARIOS for d in DRIVES for seed in range(args.seeds)]
    with mp.Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    lines = [
        *markdown_header("The one-track check on turning drives", command_line()),
        f"wheel-pi steered (see the script's docstring), {args.seeds} seeds per row; the log "
        "checked as logged (*false alarms*: any warning) and with `bogie_l` negated (*warned "
        "/ named bogie_l*). Heading: the body's yaw; median over seeds of each log's "
        "largest |heading|, of its largest change within 5 s and of the body's largest "
        "distance sideways from the start line. The simulated contact keeps each side's "
        "wheels on that side's ground profile whatever their y (see the docstring).",
        "",
        "| scenario | drive | false alarms | bogie_l negated: warned / named | max heading [deg] "
        "| heading change in 5 s [deg] | max sideways drift [m] | logs with a verdict |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for scenario in SCENARIOS:
        for drive in DRIVES:
            runs = [r for r in results if r.scenario == scenario and r.drive == drive]
            lines.append(
                f"| {scenario} | {drive} | {sum(r.false_alarm for r in runs)} | "
                f"{sum(r.flip_warned for r in runs)} / {sum(r.flip_named for r in runs)} | "
                f"{statistics.median(r.heading_deg for r in runs):.0f} | "
                f"{statistics.median(r.swing_deg for r in runs):.0f} | "
                f"{statistics.median(r.drift_m for r in runs):.2f} | "
                f"{sum(r.sides_judged > 0 for r in runs)} of {len(runs)} |"
            )
    lines += ["", "Summaries as logged, seed 0:", ""]
    lines += [f"* {r.scenario}, {r.drive}: {r.summary}" for r in results if r.seed == 0]
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
