"""Benchmarks: scripts that measure and print figures for ``docs/results/``."""

from __future__ import annotations

import argparse
import os
import shlex
import statistics
import sys
from collections.abc import Sequence
from pathlib import Path

__all__ = [
    "NOTES_MARKER",
    "command_line",
    "markdown_header",
    "mean_std",
    "publish",
    "study_arguments",
    "write_keeping_notes",
]

#: Everything below this line in a results page is hand-written and kept when the script that
#: wrote the page re-runs (revise it when the figures change).
NOTES_MARKER = "<!-- hand-written below: revise when the figures change -->"


def mean_std(values: Sequence[float], digits: int = 2) -> str:
    """``mean ± std`` of ``values`` over seeds (std 0 for a single value), to ``digits``."""
    std = statistics.stdev(values) if len(values) > 1 else 0.0
    return f"{statistics.fmean(values):.{digits}f} ± {std:.{digits}f}"


def markdown_header(title: str, command: str) -> list[str]:
    """The opening lines every results page shares: its title and the command that made it."""
    return [f"# {title}", "", "Produced by:", "", "```", command, "```", ""]


def write_keeping_notes(path: str | os.PathLike[str], text: str) -> None:
    """Write a generated results page to ``path`` (atomically), keeping whatever the old page
    held below :data:`NOTES_MARKER`: the hand-written reading of the figures."""
    from ..io import atomic_write_text

    target = Path(path)
    text = text.rstrip("\n")
    if target.exists():
        old = target.read_text(encoding="utf-8")
        if NOTES_MARKER in old:
            text += "\n\n" + NOTES_MARKER + old.split(NOTES_MARKER, 1)[1].rstrip("\n")
    atomic_write_text(target, text + "\n")


def command_line() -> str:
    """This process's command line as ``python script args…`` (for a page's header)."""
    return "python " + " ".join(shlex.quote(a) for a in sys.argv)


def study_arguments(doc: str | None, seeds: int, output: str) -> argparse.Namespace:
    """Parse the options every study script shares: ``--seeds`` (at least 2, for a spread),
    ``--workers``/``-j`` and ``--output``/``-o``.

    Args:
        doc: The script's docstring (its ``--help``).
        seeds: Default number of seeds.
        output: Default results page, relative to the working directory.
    """
    ap = argparse.ArgumentParser(
        description=doc, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--seeds", type=int, default=seeds)
    ap.add_argument("--workers", "-j", type=int, default=2)
    ap.add_argument("--output", "-o", type=Path, default=Path(output))
    args = ap.parse_args()
    if args.seeds < 2:
        ap.error("--seeds must be at least 2 (the tables give a spread over seeds)")
    if args.workers < 1:
        ap.error("--workers must be at least 1")
    return args


def publish(lines: list[str], output: str | os.PathLike[str]) -> None:
    """Write a study's page (keeping its hand-written notes) and print it."""
    text = "\n".join(lines)
    write_keeping_notes(output, text)
    print(text)
    print(f"\nwrote {output}")
