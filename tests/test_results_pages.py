"""Results pages: the figures are rewritten, the hand-written reading below the marker kept."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from traction.bench import (
    NOTES_MARKER,
    command_line,
    markdown_header,
    publish,
    study_arguments,
    write_keeping_notes,
)


def test_markdown_header_names_the_command() -> None:
    lines = markdown_header("Title", "traction bench estimation --seeds 3")
    assert lines[0] == "# Title"
    assert "traction bench estimation --seeds 3" in lines


def test_a_new_page_is_written_as_generated(tmp_path: Path) -> None:
    page = tmp_path / "sub" / "page.md"
    write_keeping_notes(page, "# figures\n\n| a |\n")
    assert page.read_text(encoding="utf-8") == "# figures\n\n| a |\n"


def test_rewriting_keeps_the_notes_and_replaces_the_figures(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text(f"# old figures\n\n{NOTES_MARKER}\nThe reading.\n", encoding="utf-8")
    write_keeping_notes(page, "# new figures\n")
    text = page.read_text(encoding="utf-8")
    assert "old figures" not in text
    assert text.startswith("# new figures\n\n" + NOTES_MARKER)
    assert text.endswith("The reading.\n")
    write_keeping_notes(page, "# newer figures\n")  # idempotent: one marker, one reading
    text = page.read_text(encoding="utf-8")
    assert text.count(NOTES_MARKER) == 1 and text.count("The reading.") == 1


def test_a_page_without_marker_is_replaced(tmp_path: Path) -> None:
    page = tmp_path / "page.md"
    page.write_text("# old\nno notes here\n", encoding="utf-8")
    write_keeping_notes(page, "# new")
    assert page.read_text(encoding="utf-8") == "# new\n"


def test_study_arguments_and_publish(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(sys, "argv", ["study.py", "--seeds", "3", "-o", str(tmp_path / "p.md")])
    args = study_arguments("A study.", seeds=10, output="docs/results/x.md")
    assert args.seeds == 3 and args.workers == 2 and args.output == tmp_path / "p.md"
    assert command_line().startswith("python study.py --seeds 3")
    publish(["# page", "", "| a |"], args.output)
    assert (tmp_path / "p.md").read_text(encoding="utf-8") == "# page\n\n| a |\n"
    assert "wrote" in capsys.readouterr().out
    monkeypatch.setattr(sys, "argv", ["study.py", "--seeds", "1"])
    with pytest.raises(SystemExit):
        study_arguments("A study.", seeds=10, output="x.md")
