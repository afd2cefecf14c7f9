"""Results pages: the figures are rewritten, the hand-written reading below the marker kept."""

from __future__ import annotations

from pathlib import Path

from traction.bench import NOTES_MARKER, markdown_header, write_keeping_notes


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
