"""The ``traction`` command line.

Errors raised on purpose (:class:`~traction.errors.TractionError`), and file-system errors on a
named file, become one ``Error: …`` line and exit status 1; a command line click cannot parse
(a missing or malformed option) one ``Error: …`` line naming the command's ``--help`` and exit
status 2; nothing the user typed should ever produce a traceback. Ctrl-C prints ``Aborted!``
and exits with status 130.
"""

from __future__ import annotations

from typing import Any

import click

from ..errors import TractionError

__all__ = ["main"]


class _Group(click.Group):
    """A click group that turns library errors into one-line CLI errors."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except click.UsageError as exc:  # one line, as for every other error; exit status 2
            if exc.ctx is None:
                raise
            message = f"{exc.format_message()} (see '{exc.ctx.command_path} --help')"
            raise click.UsageError(message) from None
        except TractionError as exc:
            raise click.ClickException(str(exc)) from None
        except OSError as exc:
            if exc.filename is None:
                raise  # not a file the user named: a bug, shown in full
            # The commands check their output paths before they start; this is the last
            # resort for a file system that changes under them (a full disk, a folder removed).
            raise click.ClickException(f"{exc.filename}: {exc.strerror or exc}") from None
        except KeyboardInterrupt:  # Ctrl-C: the shell's convention, 128 + SIGINT
            click.echo("Aborted!", err=True)
            raise click.exceptions.Exit(130) from None


@click.group(name="traction", cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="traction")
def main() -> None:
    """Closed-loop traction-control trials for rocker-bogie rovers, with contact-angle
    estimation."""


def _register() -> None:
    from .bench import bench
    from .estimate import estimate
    from .estimate_rover import estimate_rover
    from .trials import compare, sweep, trial

    main.add_command(estimate)
    main.add_command(estimate_rover)
    main.add_command(trial)
    main.add_command(compare)
    main.add_command(sweep)
    main.add_command(bench)


_register()
