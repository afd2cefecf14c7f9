"""Plugin registries: built-ins, entry points and ``module:Class`` strings.

A :class:`Registry` maps a name to a factory (usually a class). Names come from three places, in
this order: the built-ins registered in code, the installed distributions' entry points in the
registry's group (for example ``traction.estimators``), and ``"package.module:Class"`` strings,
which are imported on demand. An unknown name raises
:class:`~traction.errors.UnknownNameError` with close matches.
"""

from __future__ import annotations

import importlib
import inspect
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any, Generic, TypeVar

import numpy as np

from .errors import ConfigError, UnknownNameError, UnknownParameterError, close_matches

__all__ = [
    "Registry",
    "check_built",
    "check_parameters",
    "load_object",
    "seeded",
    "takes_keyword",
]

T = TypeVar("T")


def load_object(spec: str) -> object:
    """Import ``"package.module:attribute"`` and return the attribute.

    Raises:
        ConfigError: if the string is malformed, the module cannot be imported or the attribute is
            missing.
    """
    module_name, sep, attr = spec.partition(":")
    if not sep or not module_name or not attr:
        raise ConfigError(f"{spec!r} is not of the form 'package.module:Class'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        top = module_name.split(".")[0]
        here = Path(f"{top}.py").is_file() or Path(top, "__init__.py").is_file()
        hint = (
            f" ({top} is in the current folder, which Python does not search here: run with "
            "PYTHONPATH=. or install the package)"
            if here and getattr(exc, "name", None) == top
            else ""
        )
        raise ConfigError(
            f"cannot import module {module_name!r} for {spec!r}: {exc}{hint}"
        ) from exc
    except Exception as exc:  # the module's own code failed while importing
        raise ConfigError(
            f"importing module {module_name!r} for {spec!r} failed: {type(exc).__name__}: {exc}"
        ) from exc
    obj: object = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError as exc:
            public = [n for n in dir(obj) if not n.startswith("_")]
            close = close_matches(part, public)
            hint = f"; did you mean {' or '.join(repr(c) for c in close)}?" if close else ""
            raise ConfigError(f"module {module_name!r} has no attribute {attr!r}{hint}") from exc
    return obj


def check_parameters(
    what: str, factory: Callable[..., object], kwargs: Mapping[str, object], positional: int = 0
) -> None:
    """Raise :class:`UnknownParameterError` if ``factory`` accepts no keyword named like a key of
    ``kwargs`` (factories taking ``**kwargs``, and those without a signature, accept any).
    The first ``positional`` parameters are taken by positional arguments and not offered."""
    try:
        signature = inspect.signature(factory)
    except (TypeError, ValueError):
        return
    params = signature.parameters.values()
    if any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params):
        return
    known = [
        p.name
        for i, p in enumerate(params)
        if p.kind is inspect.Parameter.KEYWORD_ONLY
        or (p.kind is inspect.Parameter.POSITIONAL_OR_KEYWORD and i >= positional)
    ]
    taken = [p.name for i, p in enumerate(params) if i < positional]
    for key in kwargs:
        if key in taken:
            raise ConfigError(f"{what}: {key!r} is given by its own argument, not as a setting")
        if key not in known:
            raise UnknownParameterError(what, key, known)


class Registry(Generic[T]):
    """Named factories of one plugin family.

    Args:
        kind: Human name of the family, used in messages (``"estimator"``).
        group: Entry-point group scanned for third-party plugins.
        base: Every factory must return instances of this class (checked on load when the factory
            is a class).
        builtins: Built-in names and their factories (``module:Class`` strings are imported
            lazily, on first use).
    """

    def __init__(
        self,
        kind: str,
        group: str,
        base: type[Any],
        builtins: Mapping[str, str | Callable[..., T]] | None = None,
    ) -> None:
        self.kind = kind
        self.group = group
        self.base = base
        self._builtins: dict[str, str | Callable[..., T]] = dict(builtins or {})
        self._checked: set[str] = set()  # built-in names checked for a plugin they shadow

    def register(self, name: str, factory: str | Callable[..., T]) -> None:
        """Register a built-in under ``name``; ``factory`` may be a ``module:Class`` string."""
        if name in self._builtins:
            raise ConfigError(f"{self.kind} {name!r} is registered twice")
        self._builtins[name] = factory

    def _warn_shadowed(self, name: str, factory: object) -> None:
        """Warn (once per name) where an installed plugin registers a built-in's ``name`` for
        another object: the built-in is used, and the plugin would otherwise never run
        without a word."""
        if name in self._checked:
            return
        self._checked.add(name)
        own = f"{getattr(factory, '__module__', '')}:{getattr(factory, '__qualname__', '')}"
        others = sorted(
            ep.value
            for ep in entry_points(group=self.group)
            if ep.name == name and ep.value.replace(" ", "") != own
        )
        if others:
            warnings.warn(
                f"an installed {self.kind} plugin registers the built-in name {name!r} "
                f"({', '.join(others)}); the built-in {own} is used: give the plugin another "
                "name in its entry points",
                stacklevel=3,
            )

    def _entry_points(self) -> dict[str, object]:
        return {ep.name: ep for ep in entry_points(group=self.group)}

    def names(self) -> list[str]:
        """All registered names: built-ins and entry points."""
        return sorted({*self._builtins, *self._entry_points()})

    def __contains__(self, name: object) -> bool:
        return isinstance(name, str) and (name in self._builtins or name in self._entry_points())

    def __iter__(self) -> Iterator[str]:
        return iter(self.names())

    def get(self, name: str) -> Callable[..., T]:
        """Return the factory registered under ``name`` (or named by a ``module:Class`` string)."""
        factory: object
        if name in self._builtins:
            entry = self._builtins[name]
            factory = load_object(entry) if isinstance(entry, str) else entry
            self._warn_shadowed(name, factory)
        else:
            eps = self._entry_points()
            if name in eps:
                try:
                    factory = eps[name].load()  # type: ignore[attr-defined]
                except Exception as exc:  # a broken third-party plugin
                    raise ConfigError(
                        f"{self.kind} plugin {name!r} failed to load from entry point "
                        f"{eps[name].value!r}: {exc}"  # type: ignore[attr-defined]
                    ) from exc
            elif ":" in name:
                factory = load_object(name)
            else:
                raise UnknownNameError(self.kind, name, self.names())
        if isinstance(factory, type) and not issubclass(factory, self.base):
            raise ConfigError(
                f"{self.kind} {name!r} resolves to {factory.__qualname__}, which does not "
                f"derive from {self.base.__module__}.{self.base.__qualname__}"
            )
        if not callable(factory):
            raise ConfigError(f"{self.kind} {name!r} resolves to a non-callable {factory!r}")
        return factory

    def make(self, name: str, *args: object, **kwargs: object) -> T:
        """Build the plugin ``name`` with the given arguments.

        Raises:
            ConfigError: if a keyword argument is not one of the factory's parameters (with
                close matches), so that a typo in a tuning parameter is never ignored.
        """
        factory = self.get(name)
        if kwargs:
            check_parameters(f"{self.kind} {name!r}", factory, kwargs, positional=len(args))
        return factory(*args, **kwargs)

    def make_seeded(
        self, seed: int | Sequence[int], name: str, *args: object, **kwargs: object
    ) -> T:
        """:meth:`make`, giving a plugin that takes an ``rng`` keyword (a random plugin: a
        particle filter, a dithering controller) ``numpy.random.default_rng(seed)`` unless
        ``kwargs`` holds one; a plugin without it is built as by :meth:`make`."""
        return self.make(name, *args, **{**seeded(self.get(name), seed), **kwargs})


def seeded(factory: Callable[..., object], seed: int | Sequence[int]) -> dict[str, object]:
    """``{"rng": numpy.random.default_rng(seed)}`` for a random plugin (one whose factory
    takes an ``rng`` keyword), else nothing: the keyword arguments that seed it."""
    return {"rng": np.random.default_rng(seed)} if takes_keyword(factory, "rng") else {}


def takes_keyword(factory: Callable[..., object], name: str) -> bool:
    """Whether ``factory`` declares a parameter ``name`` that can be given by keyword (a
    ``**kwargs`` does not count)."""
    try:
        param = inspect.signature(factory).parameters.get(name)
    except (TypeError, ValueError):
        return False
    return param is not None and param.kind in (
        inspect.Parameter.KEYWORD_ONLY,
        inspect.Parameter.POSITIONAL_OR_KEYWORD,
    )


def check_built(plugin: object, what: str, call: str) -> None:
    """Raise :class:`ConfigError` unless ``plugin`` went through its base class's
    ``__init__`` (which sets ``base_initialised``): ``what`` names it, ``call`` the call to
    make (``"super().__init__(rover, …)"``)."""
    if getattr(plugin, "base_initialised", False) is not True:
        raise ConfigError(
            f"{what} was built without its base class's __init__: call {call} in its __init__, "
            "after setting the attributes reset() uses (it keeps its arguments and calls "
            "reset())"
        )
