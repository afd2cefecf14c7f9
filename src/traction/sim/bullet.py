"""PyBullet, imported once without the build-time banner it prints on standard error.

``import pybullet`` writes ``pybullet build time: …`` to file descriptor 2 (from C, whatever
``sys.stderr`` is), which put a stray line before every one-line error of the command line.
The simulation modules import ``p`` from here; only that import's output on descriptor 2 is
dropped: warnings raised during it are issued again afterwards, and an import error reaches
the caller as an exception. Where descriptor 2 is closed, pybullet is imported as it is.
"""

from __future__ import annotations

import contextlib
import os
import sys
import warnings
from types import ModuleType

__all__ = ["p"]

_STDERR = 2


def _import_quietly() -> ModuleType:
    try:
        saved = os.dup(_STDERR)
    except OSError:  # descriptor 2 is closed: there is nothing to silence
        import pybullet

        return pybullet
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            with contextlib.suppress(AttributeError, OSError, ValueError):
                sys.stderr.flush()
            null = os.open(os.devnull, os.O_WRONLY)
            try:
                os.dup2(null, _STDERR)
            finally:
                os.close(null)
            try:
                import pybullet
            finally:
                os.dup2(saved, _STDERR)
    finally:
        os.close(saved)
    for w in caught:
        warnings.warn_explicit(w.message, w.category, w.filename, w.lineno, source=w.source)
    return pybullet


p = _import_quietly()
