"""Benchmarks: scripts that measure and print figures for ``docs/results/``."""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["NOTES_MARKER", "markdown_header", "write_keeping_notes"]

#: Everything below this line in a results page is hand-written and kept when the script that
#: wrote the page re-runs (revise it when the figures change).
NOTES_MARKER = "<!-- hand-written below: revise when the figures change -->"


def markdown_header(title: str, command: str) -> list[str]:
    """The opening lines every results page shares: its title and the command that made it."""
    return [f"# {title}", "", "Produced by:", "", "```", command, "```", ""]


def write_keeping_notes(path: str | os.PathLike[str], text: str) -> None:
    """Write a generated results page to ``path`` (atomically), keeping whatever the old page
    held below :data:`NOTES_MARKER`: the hand-written reading of the figures."""
    from ..estimation.log import atomic_write_text

    target = Path(path)
    text = text.rstrip("\n")
    if target.exists():
        old = target.read_text(encoding="utf-8")
        if NOTES_MARKER in old:
            text += "\n\n" + NOTES_MARKER + old.split(NOTES_MARKER, 1)[1].rstrip("\n")
    atomic_write_text(target, text + "\n")
