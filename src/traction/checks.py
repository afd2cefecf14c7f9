"""Small input checks shared across the package."""

from __future__ import annotations

import numbers

__all__ = ["is_real_number"]


def is_real_number(value: object) -> bool:
    """Whether ``value`` is a real number (numpy scalars included), not a bool."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)
