"""Writing files safely: through a temporary file and a rename, so that a reader never sees a
half-written file, an interrupted write leaves the old one intact, and a symbolic link is
written through (its target replaced, the link kept).
"""

from __future__ import annotations

import errno
import os
import tempfile
from collections.abc import Iterable
from pathlib import Path

__all__ = ["atomic_write_lines", "atomic_write_text", "give_file_mode", "replaceable_target"]


def atomic_write_text(path: str | os.PathLike[str], text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename, so that a reader never
    sees a half-written file and an interrupted write leaves any old file intact. A symbolic
    link is written through (its target is replaced, the link kept).

    Raises:
        OSError: where ``path`` exists and is not a regular file (a pipe, a device, a folder),
            which the rename would replace, or where the file system refuses the write.
    """
    atomic_write_lines(path, (text,), end="")


def atomic_write_lines(path: str | os.PathLike[str], lines: Iterable[str], end: str = "\n") -> None:
    """:func:`atomic_write_text` of ``lines``, each followed by ``end``, written as they come
    (a file of millions of rows is never built whole in memory)."""
    target = replaceable_target(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as handle:
            chunk: list[str] = []
            for line in lines:
                chunk.append(line)
                if len(chunk) == 4096:
                    handle.write(end.join(chunk) + end)
                    chunk.clear()
            if chunk:
                handle.write(end.join(chunk) + end)
        give_file_mode(tmp, target)
        os.replace(tmp, target)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def replaceable_target(path: str | os.PathLike[str]) -> Path:
    """The file that writing ``path`` by a temporary file and a rename replaces: ``path``, or
    the target of a symbolic link (so the link is kept).

    Raises:
        OSError: where it exists and is not a regular file (a pipe, a device, a folder): the
            rename would replace it.
    """
    target = Path(os.path.realpath(path)) if Path(path).is_symlink() else Path(path)
    if target.exists() and not target.is_file():
        raise OSError(
            errno.EEXIST, "not a regular file (a pipe, device or folder): give a file name", path
        )
    return target


def give_file_mode(tmp: str | os.PathLike[str], target: Path) -> None:
    """Give the temporary file ``tmp`` that replaces ``target`` the permissions an ordinary
    new file would get (``0o666`` less the umask), or those of the ``target`` it replaces
    (``mkstemp`` creates it readable by its owner only)."""
    mode = target.stat().st_mode & 0o777 if target.exists() else 0o666 & ~_umask()
    os.chmod(tmp, mode)


def _umask() -> int:
    """The process's umask, read without changing it where the system says it (Linux); else
    set and restored at once (``os.umask`` has no read-only form)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    umask = os.umask(0o022)
    os.umask(umask)
    return umask
