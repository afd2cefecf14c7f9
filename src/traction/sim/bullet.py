"""PyBullet, imported once without the build-time banner it prints on standard error.

``import pybullet`` writes ``pybullet build time: …`` to file descriptor 2, which put a stray
line before every one-line error of the command line. The simulation modules import ``p``
from here; the banner is dropped only during that import (an import error still reaches the
caller as an exception).
"""

from __future__ import annotations

import os
import sys
from types import ModuleType

__all__ = ["p"]


def _import_quietly() -> ModuleType:
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # no file descriptor behind sys.stderr
        import pybullet

        return pybullet
    sys.stderr.flush()
    saved = os.dup(fd)
    try:
        with open(os.devnull, "w", encoding="utf-8") as null:
            os.dup2(null.fileno(), fd)
            import pybullet
    finally:
        os.dup2(saved, fd)
        os.close(saved)
    return pybullet


p = _import_quietly()
