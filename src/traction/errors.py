"""Exception hierarchy.

Every error the library raises on purpose derives from :class:`TractionError`, so that the command
line can print one clear line instead of a traceback. Messages say what is wrong and how to fix it.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = [
    "ConfigError",
    "ControllerError",
    "EstimatorError",
    "LogFormatError",
    "MeasurementError",
    "NumericalError",
    "SimulationError",
    "TractionError",
    "UnknownNameError",
    "UnknownParameterError",
    "close_matches",
    "read_only_hint",
]


class TractionError(Exception):
    """Base class of every error raised on purpose by traction."""


class ConfigError(TractionError, ValueError):
    """A parameter, geometry or scenario field is invalid."""


class UnknownNameError(ConfigError, KeyError):
    """A name (plugin, preset, field) is not known.

    Attributes:
        name: The name that was asked for.
        kind: What kind of name it is, for example ``"estimator"``.
        known: The accepted names.
    """

    def __init__(self, kind: str, name: str, known: Iterable[str]) -> None:
        self.kind = kind
        self.name = name
        self.known = sorted(known)
        super().__init__(self._message())

    def _message(self) -> str:
        message = f"unknown {self.kind} {self.name!r}"
        matches = close_matches(self.name, self.known)
        if matches:
            message += f"; did you mean {' or '.join(repr(m) for m in matches)}?"
        if self.known:
            message += f" (known: {', '.join(self.known)})"
        return message

    def __str__(self) -> str:  # KeyError would otherwise quote the message
        return self._message()


class UnknownParameterError(ConfigError):
    """A plugin (or other factory) has no parameter of the name given.

    Attributes:
        what: The factory, as named in the message (``"estimator 'ekf'"``).
        key: The parameter that was given.
        known: The parameters it takes (empty: none).
        suggestions: Close matches of ``key`` among ``known`` (a typo, probably).
    """

    def __init__(self, what: str, key: str, known: Iterable[str], message: str = "") -> None:
        self.what = what
        self.key = key
        self.known = list(known)
        self.suggestions = difflib.get_close_matches(key, self.known, n=3)
        if not message:
            if not self.known:
                message = f"{what} takes no parameters, got {key!r}"
            else:
                hint = (
                    f"; did you mean {' or '.join(repr(c) for c in self.suggestions)}?"
                    if self.suggestions
                    else ""
                )
                message = (
                    f"{what} has no parameter {key!r}{hint} (parameters: {', '.join(self.known)})"
                )
        super().__init__(message)


class LogFormatError(TractionError, ValueError):
    """A log file given to ``traction estimate`` cannot be used as it is."""


class SimulationError(TractionError, RuntimeError):
    """The simulation was asked to do something it cannot do."""


class NumericalError(TractionError, RuntimeError):
    """An estimator's arithmetic broke down (a covariance lost its positive definiteness, or a
    geometric solve found no solution)."""


class EstimatorError(TractionError, RuntimeError):
    """An estimator failed on a log, or broke its contract (one finite estimate per row): most
    likely a plugin's own error."""


class ControllerError(TractionError, RuntimeError):
    """A controller broke its contract (six finite torques in a ``Command`` each step): most
    likely a plugin's own error."""


class MeasurementError(TractionError, ValueError):
    """A measurement cannot be used as given (a time stamp that is not finite or goes back)."""


def close_matches(name: str, known: Iterable[str], n: int = 3) -> list[str]:
    """Return up to ``n`` names in ``known`` that look like ``name``."""
    known = list(known)
    lowered = {k.lower(): k for k in known}
    hits = difflib.get_close_matches(name.lower(), list(lowered), n=n, cutoff=0.5)
    prefix = [k for k in known if k.lower().startswith(name.lower()) and name]
    out: list[str] = []
    for k in [*(lowered[h] for h in hits), *prefix]:
        if k not in out:
            out.append(k)
    return out[:n]


def read_only_hint(exc: BaseException) -> str:
    """For a plugin's ``exc``: why numpy refused a write ('' for any other error). The arrays
    of a measurement, an estimate and a command are read-only (the controller and the
    records read them too)."""
    if isinstance(exc, ValueError) and "read-only" in str(exc):  # numpy's words
        return (
            "; the arrays of a measurement and an estimate are read-only (the controller "
            "and the trial's records read them too): copy them before changing them"
        )
    return ""
