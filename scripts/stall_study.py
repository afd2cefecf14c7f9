"""What traction-qp's stall observer does on the ``step`` preset, and how its hold time matters.

    python scripts/stall_study.py            # writes docs/results/closed-loop-stall.md
    python scripts/stall_study.py --seeds 2 -o /tmp/s.md

``traction-qp`` on ``step`` (a 30 mm vertical step), trial seeds 0 … ``--seeds`` − 1, with the
``flat`` and ``ekf`` estimators:

* **Hold time.** The observer off (``stall_observer=False``) and on with ``stall_hold_time``
  0.05, 0.15 (the default), 0.5 and 1 s: success, mean slip (mean |slip ratio| over wheels and
  steps in contact; mean ± std over seeds) and time to the goal of the successful trials.
* **Stalls.** At the default, each stretch of steps where the force model was given another
  angle than the estimate (``Command.model_angles``, recorded in the series) is one stall of one
  side: which wheel (R, M, F), how long, the largest angle solved, and over those steps the
  RMS error against the true contact angle of the observer's angle and of the estimate it
  replaced. The true angle is the simulation's (see ``traction.sim``), whose definition at a
  wheel touching the floor and the edge at once is its own; read the error as indicative.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import statistics
from typing import Any

import numpy as np

from traction.bench import command_line, markdown_header, publish, study_arguments
from traction.trials.runner import TrialSpec, run_trial
from traction.trials.scenario import load_scenario

SCENARIO = "step"
CONTROLLER = "traction-qp"
ESTIMATORS = ("flat", "ekf")
#: Hold times [s]; None: the observer off.
HOLDS: tuple[float | None, ...] = (None, 0.05, 0.15, 0.5, 1.0)
DEFAULT_HOLD = 0.15
WHEEL_LETTERS = "RMF"


def _params(hold: float | None) -> dict[str, Any]:
    return {"stall_observer": False} if hold is None else {"stall_hold_time": hold}


def _stalls(series: Any) -> list[dict[str, Any]]:
    """The stretches of steps where one side's force model was not given the estimates."""
    t = series.array("t")
    model = series.array("model_angles")
    estimated = series.array("estimated_angles")
    true = series.array("true_angles")
    replaced = model != estimated
    out = []
    for side in range(2):
        cols = slice(3 * side, 3 * side + 3)
        on = replaced[:, cols].any(axis=1)
        edges = np.flatnonzero(np.diff(np.concatenate(([0], on.astype(int), [0]))))
        for start, stop in zip(edges[::2], edges[1::2], strict=True):
            rows = slice(int(start), int(stop))
            wheels = np.flatnonzero(replaced[rows, cols].any(axis=0))
            wheel = int(wheels[0])
            k = 3 * side + wheel
            out.append(
                {
                    "side": side,
                    "wheels": "".join(WHEEL_LETTERS[w] for w in wheels),
                    "start": float(t[int(start)]),
                    "duration": float(t[int(stop) - 1] - t[int(start)]) + float(t[1] - t[0]),
                    "max_angle": math.degrees(float(np.max(model[rows, k]))),
                    "model_sq": np.degrees(model[rows, k] - true[rows, k]) ** 2,
                    "estimate_sq": np.degrees(estimated[rows, k] - true[rows, k]) ** 2,
                }
            )
    out.sort(key=lambda s: (s["start"], s["side"]))
    return out


def run_one(job: tuple[str, float | None, int]) -> tuple[str, float | None, int, dict[str, Any]]:
    estimator, hold, seed = job
    result = run_trial(
        TrialSpec(load_scenario(SCENARIO), estimator, CONTROLLER, seed, {}, _params(hold))
    )
    s, series = result.summary, result.series
    if series is None:  # pragma: no cover - run_trial records by default
        raise RuntimeError("the trial kept no series")
    return (
        estimator,
        hold,
        seed,
        {
            "success": s.outcome == "success",
            "slip": s.mean_slip_all,
            "time": s.time,
            "stalls": _stalls(series) if hold == DEFAULT_HOLD else [],
        },
    )


def _spread(values: list[float]) -> str:
    return f"{statistics.fmean(values):.4f} ± {statistics.stdev(values):.4f}"


def main() -> None:
    args = study_arguments(__doc__, 10, "docs/results/closed-loop-stall.md")
    jobs = [(e, h, s) for e in ESTIMATORS for h in HOLDS for s in range(args.seeds)]
    with mp.get_context("fork").Pool(args.workers) as pool:
        results = pool.map(run_one, jobs)
    by: dict[tuple[str, float | None], list[dict[str, Any]]] = {}
    for estimator, hold, _seed, figures in results:
        by.setdefault((estimator, hold), []).append(figures)

    lines = markdown_header("traction-qp's stall observer on `step`", command_line())
    lines += [
        f"`{SCENARIO}` preset, `{CONTROLLER}`, trial seeds 0–{args.seeds - 1}; see the script's "
        "docstring.",
        "",
        "## Hold time",
        "",
        "| estimator | stall observer | success | mean slip | time [s] |",
        "|---|---|---|---|---|",
    ]
    for estimator in ESTIMATORS:
        for hold in HOLDS:
            runs = by[(estimator, hold)]
            label = (
                "off"
                if hold is None
                else f"hold {hold:g} s" + (" (default)" if hold == DEFAULT_HOLD else "")
            )
            times = [r["time"] for r in runs if r["success"]]
            lines.append(
                f"| {estimator} | {label} | {sum(r['success'] for r in runs)}/{len(runs)} | "
                f"{_spread([r['slip'] for r in runs])} | "
                f"{statistics.fmean(times) if times else math.nan:.1f} |"
            )
    lines += [
        "",
        f"## Stalls at the default hold ({DEFAULT_HOLD:g} s)",
        "",
        "Per estimator, over all trials: the sequences of wheels the stalls were put on (per "
        "side, in time order), how many trials showed each; then each stall's duration and "
        "largest solved angle (mean, min–max), and the RMS error against the true angle over "
        "the stalls' steps (those with the wheel in contact) of the observer's angle and of "
        "the estimate it replaced.",
        "",
        "| estimator | wheel sequences per side (trials × sides) | stalls per trial | "
        "duration [s] | largest angle [deg] | observer's error [deg] | estimate's error [deg] |",
        "|---|---|---|---|---|---|---|",
    ]
    for estimator in ESTIMATORS:
        runs = by[(estimator, DEFAULT_HOLD)]
        sequences: dict[str, int] = {}
        for r in runs:
            for side in range(2):
                seq = " ".join(s["wheels"] for s in r["stalls"] if s["side"] == side) or "none"
                sequences[seq] = sequences.get(seq, 0) + 1
        stalls = [s for r in runs for s in r["stalls"]]
        seq_text = "; ".join(f"{k}: {v}" for k, v in sorted(sequences.items()))
        if not stalls:
            lines.append(f"| {estimator} | {seq_text} | 0 | – | – | – | – |")
            continue
        durations = [s["duration"] for s in stalls]
        angles = [s["max_angle"] for s in stalls]
        # Steps where the wheel touched nothing have no true angle (NaN): left out.
        model_rms = math.sqrt(float(np.nanmean(np.concatenate([s["model_sq"] for s in stalls]))))
        est_rms = math.sqrt(float(np.nanmean(np.concatenate([s["estimate_sq"] for s in stalls]))))
        lines.append(
            f"| {estimator} | {seq_text} | {len(stalls) / len(runs):.1f} | "
            f"{statistics.fmean(durations):.2f} ({min(durations):.2f}–{max(durations):.2f}) | "
            f"{statistics.fmean(angles):.0f} ({min(angles):.0f}–{max(angles):.0f}) | "
            f"{model_rms:.1f} | {est_rms:.1f} |"
        )
    publish(lines, args.output)


if __name__ == "__main__":
    main()
