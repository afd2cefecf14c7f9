"""Where ``traction estimate``'s ``ekf`` holds up on logs unlike the benchmark's, and where not.

    python scripts/estimation_regimes.py                          # every regime, 5 seeds
    python scripts/estimation_regimes.py --only terrain,wheelbase --seeds 5 --workers 2

Each regime changes one thing from a benchmark-like base (l = 1 m, wheel radius 0.1 l, the
benchmark terrain, 0.2 m/s, 50 Hz, 60 s, pitch σ 3°, speed σ 1 % of the speed, no gyro): the
wheelbase (the terrain scaled with it, or not), the speed (and reversing), the sample rate,
time-stamp jitter and dropped rows, the noise (with and without a gyro), the terrain (flat, a
ramp, one bump a wheelbase wide, waves a quarter wheelbase long), stops, a slipping wheel.
Logs come from :mod:`traction.sim.planar`; each is run through the command line exactly as a
user would (``traction estimate LOG -e NAME -l L -o OUT``, the noise estimated from the log)
for ``flat``, ``kinematic`` and ``ekf``, and scored after 5 s: RMS error per wheel, the share
of samples within 2σ and the RMS of error/σ, the innovation check's pitch figure and the
front speed scale ``ekf`` learned (the logs' speeds are equally scaled unless a wheel slips).

Prints markdown tables (mean ± std over the seeds). docs/results/estimation-regimes.md holds
the run; the working files go to a temporary folder (``--out`` to keep them).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import tempfile
from collections import defaultdict
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from traction.estimation import SensorNoise
from traction.sim.planar import PlanarPair, measure
from traction.sim.profiles import Bumps, FlatProfile, Profile, RampProfile, Sines

ESTIMATORS = ("flat", "kinematic", "ekf")
TRANSIENT = 5.0  # [s] left out of the scores
DURATION = 60.0  # [s] per log
#: The benchmark terrain (src/traction/bench/scenarios/paper-planar.toml): amplitudes [m],
#: wavelengths [m], phases [rad].
BENCH = ((0.165, 0.055, 0.022), (6.0, 2.9, 1.6), (0.0, 1.0, 2.5))
GROUPS = ("base", "wheelbase", "speed", "rate", "noise", "terrain", "events")


@dataclass(frozen=True)
class Regime:
    """One log family: what differs from the base (lengths in [m], speeds in [m/s])."""

    group: str
    name: str
    wheelbase: float = 1.0
    radius: float = 0.1
    terrain: str = "bench"  # bench, bench-scaled, flat, ramp, bump, short
    speed: float = 0.2  # rear wheel speed (negative: reversing)
    stops: bool = False  # two 7 s stops with 1 s ramps
    rate: float = 50.0  # [Hz]
    jitter: float = 0.0  # ± share of the sample interval
    drop: bool = False  # 5 % of rows deleted at random, and two 1 s gaps
    pitch_deg: float = 3.0
    speed_share: float = 0.01  # speed noise as a share of |speed|
    gyro: bool = False  # a pitch_rate column, σ 0.01 rad/s
    slip_rear: float = 0.0
    slip_front: float = 0.0
    start: float = 0.0  # [m] where the rear wheel starts


def regimes() -> list[Regime]:
    """Every regime, the base first."""
    base = Regime("base", "benchmark-like")
    out = [base]
    for length in (0.2, 0.5, 2.0):
        kw: dict[str, Any] = {"group": "wheelbase", "wheelbase": length, "radius": 0.1 * length}
        out.append(replace(base, name=f"l = {length:g} m, benchmark terrain", **kw))
        out.append(
            replace(
                base,
                name=f"l = {length:g} m, terrain and speed scaled with l",
                terrain="bench-scaled",
                speed=0.2 * length,
                **kw,
            )
        )
    for v in (0.02, 0.1, 0.5, 1.0):
        out.append(replace(base, group="speed", name=f"{v:g} m/s", speed=v))
    out.append(replace(base, group="speed", name="-0.2 m/s (reversing)", speed=-0.2, start=12.0))
    for hz in (10.0, 20.0, 100.0, 200.0):
        out.append(replace(base, group="rate", name=f"{hz:g} Hz", rate=hz))
    out.append(replace(base, group="rate", name="50 Hz, stamps jittered ±30 %", jitter=0.3))
    out.append(replace(base, group="rate", name="50 Hz, 5 % rows and two 1 s gone", drop=True))
    for pitch in (0.5, 3.0, 6.0):
        for share in (0.01, 0.10):
            for gyro in (False, True):
                if (pitch, share, gyro) == (3.0, 0.01, False):
                    continue  # the base
                name = f"pitch {pitch:g}°, speed {share:.0%}{', gyro' if gyro else ''}"
                out.append(
                    replace(
                        base,
                        group="noise",
                        name=name,
                        pitch_deg=pitch,
                        speed_share=share,
                        gyro=gyro,
                    )
                )
    for terrain, name in (
        ("flat", "flat ground"),
        ("ramp", "a 10° ramp (0.5 m blends)"),
        ("bump", "one bump 0.1 m high, 1 m wide"),
        ("short", "waves 0.25 m long, ±10°"),
    ):
        out.append(replace(base, group="terrain", name=name, terrain=terrain))
    out.append(replace(base, group="events", name="two 7 s stops", stops=True))
    out.append(replace(base, group="events", name="front speed 5 % high", slip_front=0.05))
    out.append(replace(base, group="events", name="rear speed 5 % high", slip_rear=0.05))
    out.append(replace(base, group="events", name="both 5 % high", slip_rear=0.05, slip_front=0.05))
    return out


def _profile(r: Regime) -> Profile:
    amplitudes, wavelengths, phases = BENCH
    if r.terrain == "bench":
        return Sines.of(amplitudes, wavelengths, phases)
    if r.terrain == "bench-scaled":  # in wheelbase units: the same angles and pitch range
        l = r.wheelbase
        return Sines.of([a * l for a in amplitudes], [w * l for w in wavelengths], phases)
    if r.terrain == "flat":
        return FlatProfile()
    if r.terrain == "ramp":
        return RampProfile(math.radians(10.0), start=3.0, blend=0.5, length=4.0)
    if r.terrain == "bump":  # a raised cosine at x = 5 m (17° steepest)
        return Bumps((5.0,), (0.1,), (1.0,))
    if r.terrain == "short":
        wavelength = 0.25
        amplitude = math.tan(math.radians(10.0)) * wavelength / (2.0 * math.pi)
        return Sines.of([amplitude], [wavelength], [0.0])
    raise ValueError(f"unknown terrain {r.terrain!r}")


def _speed(r: Regime) -> Any:
    """The rear wheel's speed: constant, or with two stops (14–23 s and 34–43 s, 1 s ramps)."""
    if not r.stops:
        return r.speed

    def v(t: float) -> float:
        for a, b in ((14.0, 23.0), (34.0, 43.0)):
            if a <= t <= b:
                if t < a + 1.0:
                    return r.speed * 0.5 * (1.0 + math.cos(math.pi * (t - a)))
                if t > b - 1.0:
                    return r.speed * 0.5 * (1.0 - math.cos(math.pi * (t - (b - 1.0))))
                return 0.0
        return r.speed

    return v


def _times(r: Regime, rng: np.random.Generator) -> np.ndarray:
    dt = 1.0 / r.rate
    if not r.jitter:
        return np.arange(round(DURATION * r.rate) + 1) * dt
    steps = dt * (1.0 + rng.uniform(-r.jitter, r.jitter, int(DURATION / dt * 1.5)))
    t = np.concatenate(([0.0], np.cumsum(steps)))
    return t[t <= DURATION]


def _write_log(r: Regime, seed: int, path: Path) -> None:
    rows = np.random.default_rng(10_000 + seed)  # time stamps and dropped rows
    t = _times(r, rows)
    truth = PlanarPair(_profile(r), r.wheelbase, r.radius).trajectory(t, _speed(r), u0=r.start)
    noise = SensorNoise(
        math.radians(r.pitch_deg), r.speed_share * abs(r.speed), 0.01 if r.gyro else None
    )
    log = measure(
        truth,
        noise,
        np.random.default_rng(seed),
        slip_rear=r.slip_rear,
        slip_front=r.slip_front,
    )
    if r.drop:
        keep = rows.random(len(t)) >= 0.05
        for gap in (20.0, 40.0):
            keep &= ~((t >= gap) & (t < gap + 1.0))
        keep[0] = True
        names = ("t", "pitch", "v_rear", "v_front", "pitch_rate", "gamma_rear", "gamma_front")
        columns = {k: getattr(log, k) for k in names}
        log = replace(log, **{k: None if v is None else v[keep] for k, v in columns.items()})
    log.to_csv(path)


def _score(out: Path, log_path: Path) -> dict[str, float]:
    est = np.genfromtxt(out, delimiter=",", names=True, dtype=None, encoding=None)
    log = np.genfromtxt(log_path, delimiter=",", names=True)
    late = log["t"] >= log["t"][0] + TRANSIENT
    score = {}
    for wheel in ("rear", "front"):
        err = est[f"gamma_{wheel}"][late] - log[f"gamma_{wheel}"][late]
        std = est[f"gamma_{wheel}_std"][late]
        score[f"rms_{wheel}"] = float(np.degrees(np.sqrt(np.mean(err**2))))
        score[f"within_{wheel}"] = float(np.mean(np.abs(err) < 2.0 * std))
        score[f"nees_{wheel}"] = float(np.sqrt(np.mean((err / std) ** 2)))
    return score


def _run(job: tuple[int, Regime, int, str, tuple[str, ...]]) -> dict[str, Any]:
    index, r, seed, folder, ekf_params = job
    log_path = Path(folder) / f"regime{index}-seed{seed}.csv"
    _write_log(r, seed, log_path)
    record: dict[str, Any] = {"regime": asdict(r), "seed": seed}
    for name in ESTIMATORS:
        out = log_path.with_suffix(f".{name}.out.csv")
        command = [sys.executable, "-m", "traction", "estimate", str(log_path), "-e", name]
        command += ["-l", repr(r.wheelbase), "-o", str(out), "--transient", str(TRANSIENT)]
        if name == "ekf":
            command += [arg for item in ekf_params for arg in ("-p", item)]
        done = subprocess.run(command, capture_output=True, text=True, timeout=900)
        text = done.stdout + done.stderr
        result: dict[str, Any] = {"rc": done.returncode}
        if done.returncode == 0:
            result.update(_score(out, log_path))
            fit = re.search(r"innovation.*?pitch ([\d.]+)", text)
            result["innovation"] = float(fit.group(1)) if fit else math.nan
            scale = re.search(r"the front speed reads ([\d.]+) ± ([\d.]+)", text)
            result["scale"] = float(scale.group(1)) if scale else math.nan
            result["scale_std"] = float(scale.group(2)) if scale else math.nan
            result["warned"] = "warning" in text.lower()
            out.unlink()
        else:
            result["error"] = text[-400:]
        record[name] = result
    log_path.unlink()
    return record


def _spread(values: list[float]) -> str:
    v = np.array([x for x in values if np.isfinite(x)])
    if not v.size:
        return "–"
    return f"{v.mean():.2f} ± {v.std(ddof=1):.2f}" if v.size > 1 else f"{v.mean():.2f}"


def tables(records: list[dict[str, Any]]) -> str:
    """Markdown tables of ``records`` (one per regime and seed), by group."""
    by: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for rec in records:
        by[(rec["regime"]["group"], rec["regime"]["name"])].append(rec)
    order = sorted(by, key=lambda k: GROUPS.index(k[0]))
    lines: list[str] = []
    group = None
    for key in order:
        runs = by[key]
        if key[0] != group:
            group = key[0]
            lines += [
                f"\n**{group}**\n",
                "| regime | flat rear / front | kinematic rear / front | ekf rear / front "
                "| ekf within 2σ | ekf error/σ RMS | innovation (pitch) | speed scale learned "
                "| warned |",
                "|---|---|---|---|---|---|---|---|---|",
            ]
        cells = []
        for name in ESTIMATORS:
            ok = [r[name] for r in runs if r[name]["rc"] == 0]
            failed = len(runs) - len(ok)
            cells.append(
                f"{_spread([x['rms_rear'] for x in ok])} / {_spread([x['rms_front'] for x in ok])}"
                + (f" ({failed} failed)" if failed else "")
            )
        ekf = [r["ekf"] for r in runs if r["ekf"]["rc"] == 0]
        within = (
            f"{np.mean([x['within_rear'] for x in ekf]):.0%} / "
            f"{np.mean([x['within_front'] for x in ekf]):.0%}"
        )
        nees = (
            f"{np.mean([x['nees_rear'] for x in ekf]):.2f} / "
            f"{np.mean([x['nees_front'] for x in ekf]):.2f}"
        )
        innovation = f"{np.nanmax([x['innovation'] for x in ekf]):.2f} (max)"
        scales = [x["scale"] for x in ekf if np.isfinite(x["scale"])]
        scale = f"{min(scales):.4f}–{max(scales):.4f}" if scales else "–"
        warned = f"{sum(x['warned'] for x in ekf)} of {len(ekf)}"
        lines.append(
            f"| {key[1]} | " + " | ".join(cells) + f" | {within} | {nees} | {innovation} | "
            f"{scale} | {warned} |"
        )
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", default="", help=f"comma-separated groups of {', '.join(GROUPS)}")
    ap.add_argument("--out", type=Path, help="keep the working files and results.jsonl here")
    ap.add_argument(
        "--ekf-param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a setting for ekf's runs (repeatable), e.g. curvature_psd=0.015",
    )
    args = ap.parse_args()
    chosen = [g for g in args.only.split(",") if g]
    unknown = [g for g in chosen if g not in GROUPS]
    if unknown:
        ap.error(f"unknown group(s) {', '.join(unknown)}; groups: {', '.join(GROUPS)}")
    selected = [r for r in regimes() if not chosen or r.group in chosen]
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.out or Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        jobs = [
            (i, r, seed, str(folder), tuple(args.ekf_param))
            for i, r in enumerate(selected)
            for seed in range(args.seeds)
        ]
        with ProcessPoolExecutor(args.workers) as pool:
            records = list(pool.map(_run, jobs))
        if args.out is not None:
            with (folder / "results.jsonl").open("w") as f:
                f.writelines(json.dumps(rec) + "\n" for rec in records)
    settings = f"; ekf with {' '.join(args.ekf_param)}" if args.ekf_param else ""
    print(
        f"{len(selected)} regimes, {args.seeds} seeds; RMS error [deg] mean ± std after 5 s"
        + settings
    )
    print(tables(records))


if __name__ == "__main__":
    main()
