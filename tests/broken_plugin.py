"""A plugin module whose import fails (for the registry tests)."""

raise ZeroDivisionError("broken at import")
