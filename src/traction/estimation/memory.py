"""What a pair's wheels saw of the ground, remembered by position: :class:`TerrainMemory`.

The rear wheel crosses the ground the front wheel crossed a wheelbase of travel earlier (and
the front wheel, reversing, the rear's): ``ekf`` and the rover chains read the other wheel's
remembered contact angle and curvature as a measurement.
"""

from __future__ import annotations

import math

__all__ = ["TerrainMemory"]


class TerrainMemory:
    """Contact angles and curvatures remembered against horizontal position, per wheel.

    Positions are binned in cells of ``cell`` metres; a cell keeps the latest value written to
    it. :meth:`read` returns what the *other* wheel wrote, linearly interpolated between the two
    nearest written cells around the position (None when the other wheel has not been there).

    Args:
        cell: Cell length in [m].
    """

    def __init__(self, cell: float) -> None:
        self.cell = cell
        self._cells: tuple[dict[int, tuple[float, float, float, float]], ...] = ({}, {})

    def clear(self) -> None:
        """Forget everything."""
        for cells in self._cells:
            cells.clear()

    def __deepcopy__(self, memo: dict[int, object]) -> TerrainMemory:
        """A copy that shares the remembered values (immutable tuples): the cells' dicts are
        copied, not their contents, so a fork (:meth:`ContactEKF.fork`) stays cheap however
        far the vehicle has gone."""
        twin = TerrainMemory(self.cell)
        twin._cells = tuple(dict(cells) for cells in self._cells)
        return twin

    def write(
        self, wheel: int, x: float, gamma: float, gamma_var: float, kappa: float, kappa_var: float
    ) -> None:
        """Remember wheel ``wheel``'s (0 rear, 1 front) estimate at position ``x`` [m]."""
        self._cells[wheel][round(x / self.cell)] = (gamma, gamma_var, kappa, kappa_var)

    def read(self, wheel: int, x: float) -> tuple[float, float, float, float] | None:
        """The other wheel's remembered ``(γ, var γ, κ, var κ)`` at ``x`` for wheel ``wheel``."""
        cells = self._cells[1 - wheel]
        u = x / self.cell
        lo = math.floor(u)
        a, b = cells.get(lo), cells.get(lo + 1)
        if a is None or b is None:
            return None
        w = u - lo
        return (
            (1 - w) * a[0] + w * b[0],
            max(a[1], b[1]),
            (1 - w) * a[2] + w * b[2],
            max(a[3], b[3]),
        )
