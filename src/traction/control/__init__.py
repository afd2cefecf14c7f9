"""Traction control: the quasi-static force model of a side and the slip-minimising optimiser."""

from .statics import contact_points, equilibrium
from .traction_qp import (
    TractionOptimizer,
    TractionSolution,
    build_traction_problem,
    optimize_traction,
    optimize_traction_qpsolvers,
)

__all__ = [
    "TractionOptimizer",
    "TractionSolution",
    "build_traction_problem",
    "contact_points",
    "equilibrium",
    "optimize_traction",
    "optimize_traction_qpsolvers",
]
