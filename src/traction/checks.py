"""Small input checks shared across the package."""

from __future__ import annotations

import math
import numbers

import numpy as np

__all__ = ["is_finite_number", "is_integer", "is_real_number"]


def is_real_number(value: object) -> bool:
    """Whether ``value`` is a real number: a Python or numpy scalar, or a 0-d numpy array of
    one (``np.array(0.1)``), not a bool."""
    if isinstance(value, np.ndarray):
        return value.ndim == 0 and value.dtype.kind in "iuf"
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def is_integer(value: object) -> bool:
    """Whether ``value`` is an integer (Python or numpy), not a bool."""
    return isinstance(value, numbers.Integral) and not isinstance(value, bool | np.bool_)


def is_finite_number(value: object) -> bool:
    """Whether ``value`` is a real number (see :func:`is_real_number`) and finite."""
    return is_real_number(value) and math.isfinite(value)  # type: ignore[arg-type]
