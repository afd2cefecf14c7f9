"""Assemble docs/results/closed-loop.md from the report folders the commands wrote.

    python scripts/collect_closed_loop.py            # after the commands below
    python scripts/collect_closed_loop.py --runs /elsewhere/runs

Reads runs/compare-<preset>/compare.json and table.md (``traction compare <preset> --seeds
20 -j 2`` for each of the five presets), runs/compare-<preset>-flat-ekf-ekf-map-truth/ (the
same with ``-e flat,ekf,ekf-map,truth``, optional), runs/sweep-incline-20-*/ (the sweeps the
page names) and docs/results/closed-loop-timing.md, and writes docs/results/closed-loop.md with
the tables and the targets computed from the JSON (nothing is typed in by hand). The compare
and sweep JSON files are copied to docs/results/closed-loop-data/, so that every percentage on
the page can be re-derived from the committed data.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

PRESETS = ("incline-20", "undulating", "step", "rough", "low-friction-patch")
ROOT = Path(__file__).resolve().parent.parent


def _row(doc: dict, controller: str, estimator: str) -> dict:
    for r in doc["rows"]:
        if r["controller"] == controller and r["estimator"] == estimator:
            return r
    raise KeyError((controller, estimator))


def _pct(a: float | None, b: float | None) -> str:
    if a is None or b is None or b == 0:
        return "–"
    return f"{100.0 * (a - b) / b:+.0f} %"


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__.split("\n\n")[0],
        epilog="The compare folders must exist; see the module docstring for the commands.",
    )
    parser.add_argument(
        "--runs", type=Path, default=ROOT / "runs", help="the commands' report folders [runs/]"
    )
    parser.add_argument(
        "--commit",
        default=None,
        help="the commit the trials ran at, for the page's header [this checkout's HEAD]",
    )
    args = parser.parse_args()
    commit = args.commit or _head()
    runs = args.runs
    missing = [n for n in PRESETS if not (runs / f"compare-{n}" / "compare.json").is_file()]
    if missing:
        sys.exit(
            f"collect_closed_loop: no {', '.join(f'{runs}/compare-{n}/' for n in missing)}; run "
            + "; ".join(f"traction compare {n} --seeds 20 -j 2" for n in missing)
            + " first (from the folder holding runs/)"
        )
    data = ROOT / "docs" / "results" / "closed-loop-data"
    data.mkdir(exist_ok=True)
    read = [runs / f"compare-{n}" for n in PRESETS]
    read += [runs / f"compare-{n}-{MAP_GRID.replace(',', '-')}" for n in PRESETS]
    read += sorted(runs.glob("sweep-incline-20-*"))
    for folder in read:  # the folders this page reads, and no other
        for name in ("compare.json", "sweep.json"):
            if (folder / name).is_file():
                shutil.copyfile(folder / name, data / f"{folder.name}.json")
    out = ["# Closed-loop results", ""]
    out += [
        "All figures measured on this project's shared 2-core machine. Each table comes from the",
        "command above it; `scripts/collect_closed_loop.py` assembled this page from the",
        "commands' JSON and markdown output, copied to `closed-loop-data/`."
        + (f" The trials ran at commit {commit}." if commit else ""),
        "",
        "## Comparisons over 20 seeds",
        "",
        "Mean slip is the mean |slip ratio| (DESIGN.md §6: 1 − v/(rω) driving, rω/v − 1 braking)",
        "over all wheels and the control steps where the wheel touches the ground and moves (its",
        "centre or its rim faster than 0.1 mm/s: a wheel standing still has no slip ratio), from",
        "the first step (the start-up counts), averaged over the trials that ran (failed ones",
        "included, errors left out), with the 95 % confidence interval of that mean (Student t",
        "over the 20 trials).",
        "Energy is ∫Σ|τω|dt over the trial (a trial that failed early had less time to spend it).",
        "Time is the mean time to the goal of successful trials. Angle RMS is",
        "the estimator's RMS contact-angle error (mean over wheels and trials).",
        "",
    ]
    targets = [
        "| preset | ekf vs flat (target ≤ −30 %) | ekf vs wheel-pi (target ≤ −50 %) | "
        "ekf vs truth (target ≤ +10 %) |",
        "|---|---|---|---|",
    ]
    for name in PRESETS:
        folder = runs / f"compare-{name}"
        doc = json.loads((folder / "compare.json").read_text())
        table = (folder / "table.md").read_text().split("\n", 2)[2].strip()
        out += [
            f"### `{name}`",
            "",
            "```",
            f"traction compare {name} --seeds 20 -j 2",
            "```",
            "",
            table,
            "",
            f"![{name}](compare-{name}.png)",
            "",
        ]
        ekf = _row(doc, "traction-qp", "ekf")["mean_slip"]
        flat = _row(doc, "traction-qp", "flat")["mean_slip"]
        pi = _row(doc, "wheel-pi", "none")["mean_slip"]
        truth = _row(doc, "traction-qp", "truth")["mean_slip"]
        targets.append(f"| {name} | {_pct(ekf, flat)} | {_pct(ekf, pi)} | {_pct(ekf, truth)} |")
        png = folder / "compare.png"
        if png.exists():
            (ROOT / "docs" / "results" / f"compare-{name}.png").write_bytes(png.read_bytes())
    out += ["## Targets: mean slip of traction-qp + ekf relative to the others", ""]
    out += [*targets, ""]
    for sweep in sorted(runs.glob("sweep-incline-20-*")):
        text = (sweep / "sweep.md").read_text().split("\n", 2)[2].strip()
        doc = json.loads((sweep / "sweep.json").read_text())
        values = doc["values"]
        step = values[1] - values[0] if len(values) > 1 else 0
        cmd = (
            f"traction sweep incline-20 --param terrain.angle={values[0]:g}:{values[-1]:g}:"
            f"{step:g} --seeds {doc['seeds']} -j 2 -o runs/{sweep.name}"
        )
        out += [
            f"## Max climbable incline ({values[0]:g}–{values[-1]:g}°)",
            "",
            "```",
            cmd,
            "```",
            "",
            text,
            "",
        ]
    timing = ROOT / "docs" / "results" / "closed-loop-timing.md"
    if timing.exists():
        out += [timing.read_text().strip(), ""]
    out += _map_section(runs)
    analysis = ROOT / "docs" / "results" / "closed-loop-analysis.md"
    if analysis.exists():
        out += [analysis.read_text().strip(), ""]
    target = ROOT / "docs" / "results" / "closed-loop.md"
    target.write_text("\n".join(out) + "\n")
    print(f"wrote {target}")


MAP_GRID = "flat,ekf,ekf-map,truth"


def _head() -> str:
    """This checkout's HEAD commit (short), or '' outside git."""
    try:
        out = subprocess.run(
            ["git", "-C", str(ROOT), "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        )
    except (OSError, subprocess.CalledProcessError):
        return ""
    return out.stdout.strip()


def _map_section(runs: Path) -> list[str]:
    """The experimental terrain-map rover estimator, where its comparison folders exist."""
    found = [(n, runs / f"compare-{n}-{MAP_GRID.replace(',', '-')}") for n in PRESETS]
    found = [(n, f) for n, f in found if (f / "compare.json").exists()]
    if not found:
        return []
    out = [
        "## Terrain-map estimator (`ekf-map`)",
        "",
        "The same trials with traction-qp + `ekf-map` added (the other rows are the cached trials",
        "of the standard comparison, identical to the tables above).",
        "",
    ]
    for name, folder in found:
        doc = json.loads((folder / "compare.json").read_text())
        table = (folder / "table.md").read_text().split("\n", 2)[2].strip()
        mapped = _row(doc, "traction-qp", "ekf-map")["mean_slip"]
        ekf = _row(doc, "traction-qp", "ekf")["mean_slip"]
        flat = _row(doc, "traction-qp", "flat")["mean_slip"]
        out += [
            f"### `{name}`",
            "",
            "```",
            f"traction compare {name} --seeds 20 -j 2 -e {MAP_GRID}",
            "```",
            "",
            table,
            "",
            f"ekf-map vs ekf: {_pct(mapped, ekf)}; ekf-map vs flat: {_pct(mapped, flat)}.",
            "",
        ]
    return out


if __name__ == "__main__":
    main()
