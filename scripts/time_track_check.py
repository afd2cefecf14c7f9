"""Time the one-track check (``check_track``) and ``traction estimate-rover`` against an
earlier commit, interleaved, on the same logs and the same environment.

    python scripts/time_track_check.py                    # against 3f08d4a (session 18)
    python scripts/time_track_check.py --ref HEAD~1 --repeats 5 -o /tmp/cost.md

The earlier version's ``src/`` is unpacked from git into a temporary folder and put first on
``PYTHONPATH``; both versions run in fresh processes under this environment's Python and
libraries. Two logs are simulated with the current package (traction-qp + ekf, the
fsrl-microrover): ``undulating`` seed 2 at the preset's 50 Hz (1,546 rows) and
``undulating`` seed 3 with control at 500 Hz (15,444 rows; the check fits at most 3,000
rows). Each repeat times, for each version and log, ``check_track`` once in a fresh
process (after reading the CSV) and the whole ``estimate-rover`` command (wall clock, and
its largest resident set from Linux's ``/proc``). Medians over the repeats; the ratio is the
current version's median over the earlier one's.
"""

from __future__ import annotations

import argparse
import io
import os
import statistics
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

from traction.bench import command_line, markdown_header, publish

ROOT = Path(__file__).resolve().parents[1]

_TIME_CHECK = """
import sys, time
from traction.estimation import check_track
from traction.estimation.rover_log import read_rover_log_csv
from traction.rover import PRESETS
log = read_rover_log_csv(sys.argv[1])
start = time.perf_counter()
check_track(log, PRESETS["fsrl-microrover"])
print(time.perf_counter() - start)
"""

#: ``traction`` as a command, printing its own largest resident set [KiB] to stderr at exit:
#: Linux's ``VmHWM`` (``getrusage``'s ``ru_maxrss`` can report the parent's, from before the
#: child's exec).
_COMMAND = """
import runpy, sys
sys.argv = ["traction", *sys.argv[1:]]
try:
    runpy.run_module("traction", run_name="__main__")
finally:
    with open("/proc/self/status") as status:
        hwm = [line.split()[1] for line in status if line.startswith("VmHWM:")]
    print("maxrss", hwm[0], file=sys.stderr)
"""

#: Label -> (scenario, overrides, seed).
LOGS = {
    "undulating, 50 Hz": ("undulating", {}, 2),
    "undulating, 500 Hz": ("undulating", {"rates.physics": 1000.0, "rates.control": 500.0}, 3),
}


def _unpack(ref: str, into: Path) -> Path:
    """``ref``'s ``src/`` unpacked under ``into``; returns the ``src`` folder."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", ref, "src"], capture_output=True, check=True
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(into, filter="data")
    return into / "src"


def _write_logs(into: Path) -> dict[str, tuple[Path, int]]:
    from traction.trials.runner import TrialSpec, run_trial
    from traction.trials.scenario import load_scenario

    out = {}
    for label, (name, overrides, seed) in LOGS.items():
        sc = load_scenario(name).with_params(dict(overrides))
        result = run_trial(TrialSpec(sc, "ekf", "traction-qp", seed=seed))
        if result.series is None:
            raise RuntimeError(f"{label}: {result.summary.error}")
        log = result.series.sensor_log()
        path = into / f"{name}-{seed}.csv"
        log.to_csv(path, [])
        out[label] = (path, len(log.t))
    return out


def _run(src: Path, args: list[str]) -> tuple[float, str, str]:
    """Wall time [s], stdout and stderr of ``python args…`` with ``src`` first on the path."""
    env = dict(os.environ, PYTHONPATH=str(src))
    start = time.perf_counter()
    done = subprocess.run(
        [sys.executable, *args], env=env, capture_output=True, text=True, check=True
    )
    return time.perf_counter() - start, done.stdout, done.stderr


def _max_rss_mb(stderr: str) -> float:
    """The resident set [MiB] :data:`_COMMAND` printed."""
    [line] = [x for x in stderr.splitlines() if x.startswith("maxrss ")]
    return int(line.split()[1]) / 1024.0


def main() -> None:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--ref", default="3f08d4a", help="git revision of the earlier version")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("-o", "--output", default="docs/results/rover-track-cost.md")
    args = ap.parse_args()
    if args.repeats < 1:
        ap.error("--repeats must be at least 1")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        versions = {args.ref: _unpack(args.ref, folder / "old"), "now": ROOT / "src"}
        logs = _write_logs(folder)
        check: dict[tuple[str, str], list[float]] = {}
        command: dict[tuple[str, str], list[float]] = {}
        memory: dict[tuple[str, str], list[float]] = {}
        for repeat in range(args.repeats):
            order = list(versions.items())
            for version, src in order if repeat % 2 == 0 else order[::-1]:  # no order bias
                for label, (path, _) in logs.items():
                    _, printed, _ = _run(src, ["-c", _TIME_CHECK, str(path)])
                    check.setdefault((version, label), []).append(float(printed))
                    out = folder / f"out-{version.replace('/', '_')}.csv"
                    wall, _, err = _run(
                        src,
                        ["-c", _COMMAND, "estimate-rover", str(path), "-r", "fsrl-microrover",
                         "-o", str(out)],
                    )  # fmt: skip
                    command.setdefault((version, label), []).append(wall)
                    memory.setdefault((version, label), []).append(_max_rss_mb(err))
    lines = [
        *markdown_header("Cost of the one-track check", command_line()),
        f"Medians of {args.repeats} interleaved repeats on this machine (see the script's "
        "docstring; the versions alternate which runs first); *ratio* is now over the earlier "
        "version; *MiB*: the command's largest resident set, the most over the repeats. "
        "*now* is the working tree the script runs from.",
        "",
        "| log | rows | check_track at "
        f"{args.ref} [s] | check_track now [s] | ratio | estimate-rover at {args.ref} [s] "
        f"| estimate-rover now [s] | ratio | MiB at {args.ref} | MiB now |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for label, (_, rows) in logs.items():
        old_c = statistics.median(check[(args.ref, label)])
        new_c = statistics.median(check[("now", label)])
        old_e = statistics.median(command[(args.ref, label)])
        new_e = statistics.median(command[("now", label)])
        lines.append(
            f"| {label} | {rows:,} | {old_c:.2f} | {new_c:.2f} | {new_c / old_c:.2f} | "
            f"{old_e:.2f} | {new_e:.2f} | {new_e / old_e:.2f} | "
            f"{max(memory[(args.ref, label)]):.0f} | {max(memory[('now', label)]):.0f} |"
        )
    lines.append("")
    publish(lines, args.output)


if __name__ == "__main__":
    main()
