"""Benchmarks: scripts that measure and print figures for ``docs/results/``."""

__all__ = ["markdown_header"]


def markdown_header(title: str, command: str) -> list[str]:
    """The opening lines every results page shares: its title and the command that made it."""
    return [f"# {title}", "", "Produced by:", "", "```", command, "```", ""]
