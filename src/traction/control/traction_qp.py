"""Slip-minimising traction distribution of one side: an exact minimax solved with OSQP.

Problem (DESIGN.md §4). With the quasi-static model ``A x = b`` of :mod:`.statics` (4 equations,
6 unknowns ``x = [T, N]``, so 2 degrees of freedom), find the wheel tractions ``T_i`` and normal
forces ``N_i`` [N] that minimise the largest traction-to-normal ratio

    ρ(x) = max_i |T_i| / N_i      subject to  A x = b,  N_min ≤ N_i ≤ N_cap,  |r T_i| ≤ τ_max.

``ρ`` is the friction coefficient the ground must at least offer for no wheel to slip: minimising
it keeps every wheel as far from slipping as the terrain allows (Iagnemma & Dubowsky's
rough-terrain traction control). ``N_cap`` (default ten times the side's weight) only bounds the
internal squeezing forces: without it the problem has no minimiser in the degenerate case where
two contact normals lie on the line through their contact points.

**Formulation: generalised Dinkelbach iterations** (Crouzeix, Ferland & Schaible, "A note on an
algorithm for generalized fractional programs", JOTA 50, 1986). ``|T_i| ≤ ρ N_i`` is bilinear in
``ρ`` and ``N``, but for a fixed ``ρ_k`` the subproblem

    min_{x, t}  t   s.t.  ±T_i − ρ_k N_i ≤ t w_i,  A x = b,  bounds          (LP_k)

is a linear program, with ``w_i = N_i`` of the previous iterate (``w = W/3`` on a cold start).
Its value ``t_k`` is ≥ 0 exactly when no distribution has every ratio strictly below ``ρ_k``,
and the ratio of its solution, ``ρ_{k+1} = ρ(x_k)``, is an upper bound of the optimum ``ρ*``.
The normalisation by ``w`` makes the update a Newton step on ``t(ρ)``: by the envelope theorem
``dt/dρ = −Σ_j μ_j N_j`` while stationarity in ``t`` gives ``Σ_j μ_j w_j = 1`` (``μ_j`` the
multipliers of the active ratio rows), so ``dt/dρ ≈ −1`` once ``w ≈ N``. After the first step
the iterates decrease monotonically, at least linearly and superlinearly near a regular solution.
Iterations stop when two successive ratios agree to ``tolerance``, which happens only when
``t_k ≈ 0``, i.e. at the exact minimax (to the LP's accuracy), not at a smoothed or weighted
surrogate. The returned ratio is that of the returned, feasible distribution: it never
under-reports.

Why this and not the alternatives: bisection over ``ρ`` needs ~20 feasibility solves per call
for 1e-6; a ratio-weighted least-squares QP minimises a sum of squared ratios, not the largest
one. In a control loop the optimiser extrapolates ``ρ_0`` from the two previous calls, so a call
typically takes two LPs: a Newton step from within ~1e-5 of the optimum and one that confirms it
(one LP with ``tolerance=1e-4``, still within ~1e-6 of the optimum on smooth inputs).

**OSQP.** :class:`TractionOptimizer` sets the LP up once, in variables scaled by the side's
weight ``W`` (moment rows divided by ``W`` times the bogie wheelbase, the ratio rows by their
norm, as OSQP's own equilibration is fixed at setup), so that the tolerances are relative. A call
only updates the matrix values (the equilibrium's right-hand side enters the matrix through an
auxiliary variable fixed to 1) and warm-starts from the previous call. Polishing makes each LP
solution exact at its active set; if polishing fails the LP is solved again at tolerance 1e-9.
Every solution's residual is checked before use.

ADMM converges slowly on some degenerate LPs (hundreds to thousands of iterations, seen on cold
starts at extreme poses). When an LP stalls, the optimiser switches for the rest of the call to
the *proximal* subproblem ``min t + (ε/2) ‖z − z_{k−1}‖²`` (``z`` the scaled variables, centred
on the previous iterate): a strongly convex QP on which ADMM is several times faster. For LPs the
regularisation is exact for small enough ``ε`` (Mangasarian & Meyer, SIAM J. Control Optim. 17,
1979: the QP's solution is the LP solution nearest the centre), and whatever ``ε`` a fixed point
``z_k = z_{k−1}`` solves LP_k exactly, so in proximal mode the iterations also require
``ε ‖z_k − z_{k−1}‖_∞ ≤ tolerance`` before stopping. ``mode="proximal"`` starts with proximal
subproblems and switches to plain LPs if those stall.

**Failure** never raises inside a control loop (only malformed inputs raise
:class:`~traction.errors.ConfigError`). When no distribution satisfies the constraints, an
elastic LP (slacks ``e_N`` on the normal-force floor and ``e_τ`` on the traction limit, solved by
proximal-point iterations) tells why and gives the best effort, with ``found=False`` and a
``status`` beginning:

* ``"loses-contact"``: even with unlimited torque some wheel would need ``N_i < N_min`` (it would
  lift off); the best effort keeps equilibrium, minimises the largest shortfall, then the
  largest torque excess.
* ``"torque-limit"``: contact can be kept but only with ``|τ_i| > τ_max``; the best effort keeps
  equilibrium and contact and minimises the largest torque excess (the caller saturates).
* ``"ratio-limit"``: a distribution exists but its least ratio exceeds ``ratio_limit``: slip is
  unavoidable. The solution is the true minimiser.
* ``"solver: …"``: OSQP did not converge and the fallback solver (below) did no better; the
  best feasible iterate if any, otherwise NaN tractions, torques and normal forces (no
  distribution: the caller needs a fallback of its own).

**Stalls.** Where an LP still stalls with both kinds of subproblem (or the diagnosis finds a
distribution the main LP missed), the best iterate may be far from the optimum: on the
fsrl-microrover at a pose with the middle wheel nearly unloaded and a net force of −10 N, OSQP's
best was a ratio of 3.81 (1.75 with ``max_iter`` 20,000) where the optimum is 0.468. The call is
then solved again by the reference path, :func:`optimize_traction_qpsolvers`, with an
interior-point solver (``fallback``, Clarabel by default; off the control loop's usual path,
about a millisecond), and its result is returned where it converged (its status then says
so: ``"optimal: by clarabel, after an OSQP LP stalled (…)"``); otherwise the better of the two
distributions, with both statuses. Not for ``"not converged in N LPs"`` where nothing
stalled: a cap the caller set.

The elastic LP is hard for ADMM (long flat valleys in ``T``). Where its proximal iterations do
not reach a fixed point, it is solved by scipy's HiGHS instead (``linprog``; off the control
loop's usual path: only after the main LP has found no distribution).

``"optimal"`` (with ``found=True``) otherwise.
"""

from __future__ import annotations

import difflib
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, replace
from types import MappingProxyType
from typing import Any, NamedTuple

import numpy as np
import osqp
import qpsolvers
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray
from qpsolvers import Problem, solve_problem

from ..checks import is_finite_number, is_integer, is_real_number
from ..errors import ConfigError
from ..rover import WHEEL_NAMES, RockerBogie, SidePose
from .statics import equilibrium

__all__ = [
    "DEFAULT_OSQP_SETTINGS",
    "TractionOptimizer",
    "TractionSolution",
    "build_traction_problem",
    "optimize_traction",
    "optimize_traction_qpsolvers",
]

FloatArray = NDArray[np.float64]

#: Status prefixes (:attr:`TractionSolution.reason`).
OPTIMAL, RATIO_LIMIT, TORQUE_LIMIT, LOSES_CONTACT, SOLVER = (
    "optimal",
    "ratio-limit",
    "torque-limit",
    "loses-contact",
    "solver",
)

#: OSQP settings used unless overridden (read-only). Polishing makes each LP solution exact at
#: its active set, so the ADMM tolerance only has to be tight enough to find that set; a fixed
#: adaptive-rho interval keeps runs deterministic.
DEFAULT_OSQP_SETTINGS: Mapping[str, Any] = MappingProxyType(
    {
        "verbose": False,
        "polishing": True,
        "polish_refine_iter": 3,
        "eps_abs": 1e-4,
        "eps_rel": 1e-4,
        "eps_prim_inf": 1e-6,
        "eps_dual_inf": 1e-6,
        "max_iter": 4000,
        "check_termination": 5,
        "adaptive_rho_interval": 25,
        "warm_starting": True,
    }
)

#: Largest residual (equilibrium and bounds, in units of the side's weight) accepted from OSQP.
_RESIDUAL = 1e-6

_SOLVED = frozenset(
    {int(osqp.SolverStatus.OSQP_SOLVED), int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)}
)
_INFEASIBLE = frozenset(
    {
        int(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE),
        int(osqp.SolverStatus.OSQP_PRIMAL_INFEASIBLE_INACCURATE),
    }
)


@dataclass(frozen=True)
class TractionSolution:
    """Result of one traction optimisation of one side.

    Attributes:
        traction: Wheel tractions ``T`` (rear, middle, front) along the contact tangents in [N].
        normal: Normal forces ``N`` in [N].
        torque: Drive torques ``r T`` in [N·m], positive forward. May exceed the motor limit when
            ``status`` starts with ``"torque-limit"`` or ``"loses-contact"`` (a best effort
            that keeps equilibrium at any torque): the caller saturates. NaN, as are
            ``traction`` and ``normal``, when there is no distribution at all (see the module
            docstring's ``"solver"``).
        max_ratio: Largest ``|T_i| / N_i`` of this distribution (dimensionless); ``inf`` if some
            ``N_i <= 0``, NaN if there is no distribution.
        found: Whether this is the optimal distribution within every limit.
        status: ``"optimal"`` or why not (see the module docstring).
        solve_time: Wall time of the call in [s].
        iterations: Subproblems (LPs or QPs) solved, diagnosis included.
        osqp_iterations: ADMM iterations summed over those solves.
        osqp_run_time: OSQP's own ``info.run_time`` summed over those solves in [s].
    """

    traction: FloatArray
    normal: FloatArray
    torque: FloatArray
    max_ratio: float
    found: bool
    status: str
    solve_time: float
    iterations: int = 0
    osqp_iterations: int = 0
    osqp_run_time: float = 0.0

    @property
    def reason(self) -> str:
        """The status prefix: ``"optimal"``, ``"ratio-limit"``, ``"torque-limit"``,
        ``"loses-contact"`` or ``"solver"``."""
        return self.status.split(":", 1)[0]

    @property
    def ratios(self) -> FloatArray:
        """Per-wheel ``|T_i| / N_i`` (dimensionless); ``inf`` where ``N_i <= 0``."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(self.normal > 0, np.abs(self.traction) / self.normal, np.inf)


def _max_ratio(x: FloatArray) -> float:
    """``max_i |T_i| / N_i`` of ``x = [T, N]``, ``inf`` if some ``N_i <= 0`` (plain floats:
    cheaper than numpy on three elements)."""
    t0, t1, t2, n0, n1, n2 = x.tolist()
    if not (n0 > 0.0 and n1 > 0.0 and n2 > 0.0):
        return math.inf
    return max(abs(t0) / n0, abs(t1) / n1, abs(t2) / n2)


# -- limits and checks shared by every path ----------------------------------------------------


@dataclass(frozen=True)
class _Limits:
    """Bounds in [N]: largest traction (torque limit / r), smallest and largest normal force."""

    traction_max: float
    normal_min: float
    normal_cap: float

    @classmethod
    def of(cls, rover: RockerBogie, normal_force_cap: float | None) -> _Limits:
        if not rover.min_normal_force > 0.0:
            raise ConfigError(
                f"rover {rover.name!r}: the traction optimiser needs min_normal_force > 0 N (the "
                "ratio |T|/N is undefined for an unloaded wheel); set for example "
                f"min_normal_force={0.05 * rover.side_weight / 3:.3g}"
            )
        if normal_force_cap is not None and not is_finite_number(normal_force_cap):
            cap = math.nan  # refused below
        else:
            cap = 10.0 * rover.side_weight if normal_force_cap is None else float(normal_force_cap)
        if not (math.isfinite(cap) and cap > rover.side_weight):
            raise ConfigError(
                f"normal_force_cap must be a finite force above the side's weight "
                f"({rover.side_weight:.3g} N), got {normal_force_cap!r}; leave it unset for "
                "ten times the side's weight"
            )
        return cls(rover.motor_torque_limit / rover.wheel_radius, rover.min_normal_force, cap)


def _row_scale(rover: RockerBogie) -> FloatArray:
    """Turns equilibrium rows into forces: moment rows are divided by the bogie wheelbase."""
    length = rover.bogie_wheelbase
    return np.array([1.0, 1.0, 1.0 / length, 1.0 / length])


def _admissible(
    x: FloatArray, A: FloatArray, b: FloatArray, limits: _Limits, row_scale: FloatArray, tol: float
) -> bool:
    """Whether ``x = [T, N]`` [N] satisfies ``A x = b`` and the bounds to within ``tol`` [N]."""
    residual = (A @ x - b) * row_scale
    return bool(
        np.all(np.abs(residual) <= tol)
        and np.all(np.abs(x[:3]) <= limits.traction_max + tol)
        and np.all(x[3:] >= limits.normal_min - tol)
        and np.all(x[3:] <= limits.normal_cap + tol)
    )


def _check_options(ratio_limit: float, tolerance: float, max_iterations: int) -> None:
    if not (is_real_number(ratio_limit) and ratio_limit > 0.0):  # inf is allowed: no limit
        raise ConfigError(f"ratio_limit must be > 0 (or inf for none), got {ratio_limit!r}")
    if not (is_finite_number(tolerance) and 0.0 < tolerance < 1e-2):
        raise ConfigError(f"tolerance must be in (0, 0.01), got {tolerance!r}; 1e-6 is typical")
    if not (is_integer(max_iterations) and max_iterations >= 1):
        raise ConfigError(f"max_iterations must be an integer >= 1, got {max_iterations!r}")


# -- the pure builder --------------------------------------------------------------------------


def build_traction_problem(
    rover: RockerBogie,
    pose: SidePose,
    contact_angles: ArrayLike,
    net_force: float,
    ratio: float,
    *,
    normalizer: ArrayLike | None = None,
    normal_force_cap: float | None = None,
    proximal: float = 0.0,
    centre: ArrayLike | None = None,
) -> Problem:
    """The Dinkelbach subproblem LP_k at a fixed ratio, in physical units.

    Variables ``z = [T_rear, T_mid, T_front, N_rear, N_mid, N_front, t]``: tractions and normal
    forces in [N], ``t`` dimensionless. Minimise ``t`` subject to ``±T_i − ratio N_i ≤ t w_i``
    (``G z ≤ h``), the equilibrium ``A z = b`` of :func:`.statics.equilibrium`, and the bounds
    ``|T_i| ≤ τ_max / r``, ``N_min ≤ N_i ≤ N_cap``. The optimal ``t`` is ≥ 0 exactly when no
    distribution has every ``|T_i| / N_i`` below ``ratio``.

    With ``proximal = ε > 0`` the objective gains ``(ε/2) ‖D⁻¹ (z − centre)‖²``, ``D`` scaling the
    forces by the side's weight ``W`` (``D = diag(W, …, W, 1)``): the proximal subproblem of
    :class:`TractionOptimizer`.

    Args:
        rover: Geometry, masses and limits.
        pose: The side's configuration.
        contact_angles: Rear, middle and front contact angles in [rad].
        net_force: Horizontal force to supply beyond gravity, positive forward, in [N].
        ratio: The fixed traction-to-normal ratio ``ρ_k`` (dimensionless, ``>= 0``).
        normalizer: Weights ``w_i`` in [N], positive; default a third of the side's weight each.
        normal_force_cap: ``N_cap`` in [N]; default ten times the side's weight.
        proximal: ``ε >= 0`` (dimensionless).
        centre: The proximal centre ``[T, N, t]`` ([N], [N], dimensionless); default zero.

    Raises:
        ConfigError: for malformed inputs.
    """
    limits = _Limits.of(rover, normal_force_cap)
    if not (is_finite_number(ratio) and ratio >= 0.0):
        raise ConfigError(f"ratio must be a finite number >= 0, got {ratio!r}")
    rho = float(ratio)
    if normalizer is None:
        w = np.full(3, rover.side_weight / 3.0)
    else:
        w = np.asarray(normalizer, dtype=float)
        if w.shape != (3,) or not np.all(np.isfinite(w)) or not np.all(w > 0):
            raise ConfigError(f"normalizer must be three positive forces [N], got {normalizer!r}")
    if not (is_finite_number(proximal) and proximal >= 0.0):
        raise ConfigError(f"proximal must be a finite weight >= 0, got {proximal!r}")
    eps = float(proximal)
    c = np.zeros(7) if centre is None else np.asarray(centre, dtype=float)
    if c.shape != (7,) or not np.all(np.isfinite(c)):
        raise ConfigError(f"centre must be 7 finite numbers [T, N, t], got {centre!r}")
    A_eq, b_eq = equilibrium(rover, pose, contact_angles, net_force)
    G = np.zeros((6, 7))
    for i in range(3):
        G[2 * i, i], G[2 * i + 1, i] = 1.0, -1.0
        G[2 * i : 2 * i + 2, 3 + i] = -rho
        G[2 * i : 2 * i + 2, 6] = -w[i]
    inf = math.inf
    lb = np.array([*(3 * [-limits.traction_max]), *(3 * [limits.normal_min]), -inf])
    ub = np.array([*(3 * [limits.traction_max]), *(3 * [limits.normal_cap]), inf])
    weights = eps * np.array([*(6 * [rover.side_weight**-2]), 1.0])
    q = -weights * c
    q[6] += 1.0
    return Problem(
        P=sp.diags(weights, format="csc"),
        q=q,
        G=sp.csc_matrix(G),
        h=np.zeros(6),
        A=sp.csc_matrix(np.hstack([A_eq, np.zeros((4, 1))])),
        b=b_eq,
        lb=lb,
        ub=ub,
    )


# -- the outer iterations, shared by both paths ------------------------------------------------


@dataclass
class _Tally:
    iterations: int = 0
    osqp_iterations: int = 0
    osqp_run_time: float = 0.0
    stalled: str | None = None  # OSQP's status the first time an LP stalled in this call


#: A subproblem solver: (ratio, normalizer [N]) -> (tractions and normal forces [N] or None if
#: there is no admissible solution, a status string, whether the solution is known to solve the
#: LP exactly: always for a plain LP, only at a fixed point for a proximal one).
_Subsolver = Callable[[float, FloatArray], tuple[FloatArray | None, str, bool]]


class _Outer(NamedTuple):  # internal records of the hot path: NamedTuples are cheaper to make
    x: FloatArray | None  # best admissible [T, N] in [N]
    ratio: float
    converged: bool
    status: str  # status of the last subproblem
    failed: bool = False  # whether the last subproblem found no solution (not the count's end)


def _dinkelbach(
    subsolve: _Subsolver, rho: float, w: FloatArray, tolerance: float, max_iterations: int
) -> _Outer:
    """Generalised Dinkelbach iterations from ``(rho, w)`` (see the module docstring)."""
    best: FloatArray | None = None
    best_ratio = math.inf
    status = "not run"
    for _ in range(max_iterations):
        x, status, exact = subsolve(rho, w)
        if x is None:
            return _Outer(best, best_ratio, False, status, True)
        new = _max_ratio(x)
        if new < best_ratio:
            best, best_ratio = x, new
        if exact and abs(new - rho) <= tolerance * (1.0 + new):
            return _Outer(best, best_ratio, True, status)
        rho, w = new, x[3:]
    return _Outer(best, best_ratio, False, status)


def _solution(
    x: FloatArray | None,  # [T, N] in [N], owned by the solution from here on
    rover: RockerBogie,
    found: bool,
    status: str,
    start: float,
    tally: _Tally,
) -> TractionSolution:
    if x is None:  # no distribution: nothing a caller could apply
        traction, normal = np.full(3, math.nan), np.full(3, math.nan)
        ratio = math.nan
    else:
        traction, normal = x[:3], x[3:6]
        ratio = _max_ratio(x)
    torque = rover.wheel_radius * traction
    traction.flags.writeable = normal.flags.writeable = torque.flags.writeable = False
    return TractionSolution(
        traction=traction,
        normal=normal,
        torque=torque,
        max_ratio=ratio,
        found=found,
        status=status,
        solve_time=time.perf_counter() - start,
        iterations=tally.iterations,
        osqp_iterations=tally.osqp_iterations,
        osqp_run_time=tally.osqp_run_time,
    )


def _optimal_status(ratio: float, ratio_limit: float) -> tuple[bool, str]:
    if ratio <= ratio_limit:
        return True, OPTIMAL
    return False, (
        f"{RATIO_LIMIT}: the least slip-prone distribution needs |T|/N = {ratio:.4g}, above "
        f"ratio_limit {ratio_limit:.4g}; slip is unavoidable on this terrain"
    )


# -- sparse patterns and the OSQP wrapper ------------------------------------------------------


@dataclass(frozen=True)
class _Pattern:
    """A fixed CSC pattern: ``positions[k]`` is where entry ``k`` of the list lives in data."""

    matrix: sp.csc_matrix
    positions: NDArray[np.intp]

    @classmethod
    def of(cls, entries: Sequence[tuple[int, int, float]], shape: tuple[int, int]) -> _Pattern:
        rows = np.array([e[0] for e in entries])
        cols = np.array([e[1] for e in entries])
        values = np.array([e[2] for e in entries], dtype=float)
        order = np.lexsort((rows, cols))  # column-major, rows sorted within a column
        positions = np.empty(len(entries), dtype=np.intp)
        positions[order] = np.arange(len(entries))
        indptr = np.searchsorted(cols[order], np.arange(shape[1] + 1))
        # Built from (data, indices, indptr): explicit zeros stay in the pattern.
        matrix = sp.csc_matrix((values[order], rows[order], indptr), shape=shape)
        return cls(matrix, positions)


def _eq_entries(scale: FloatArray, A: FloatArray) -> list[tuple[int, int, float]]:
    return [(r, c, scale[r] * A[r, c]) for r in range(4) for c in range(6)]


class _LPResult(NamedTuple):
    solved: bool  # OSQP status "solved" or "solved inaccurate"
    polished: bool  # polishing succeeded: the solution is exact at its active set
    infeasible: bool  # OSQP says primal infeasible
    status: str
    x: FloatArray
    prim_res: float


class _OsqpLP:
    """An OSQP workspace whose matrices keep one sparsity pattern.

    ``interface="direct"`` calls the compiled solver object behind :class:`osqp.OSQP` for the
    updates and ``solve()``: the Python wrapper's ``solve()`` copies every field of ``info`` and
    four arrays into new namespaces on each call, which costs about as much as OSQP's own warm
    solve of this small LP. ``"public"`` uses only the documented API; both give identical
    results (tested). Where the wrapper lacks that object (another osqp version), the direct
    interface falls back to the public one.
    """

    def __init__(
        self,
        pattern: _Pattern,
        P: sp.csc_matrix,
        q: FloatArray,
        l: FloatArray,
        u: FloatArray,
        settings: Mapping[str, Any],
        interface: str,
    ) -> None:
        self.data = pattern.matrix.data.copy()
        self.positions = pattern.positions
        self._indices, self._indptr = pattern.matrix.indices, pattern.matrix.indptr
        self._shape = pattern.matrix.shape
        self.solver = osqp.OSQP()
        try:
            self.solver.setup(P, q, pattern.matrix, l, u, **settings)
        except (ValueError, TypeError) as exc:
            raise ConfigError(
                f"OSQP refused the settings {sorted(settings)}: {exc}; pass only OSQP 1.x "
                "settings (see DEFAULT_OSQP_SETTINGS)"
            ) from exc
        self._eps = (float(settings["eps_abs"]), float(settings["eps_rel"]))
        raw = getattr(self.solver, "_solver", None)
        needed = ("solve", "update_data_mat", "update_data_vec", "info", "solution")
        self._raw = raw if interface == "direct" and all(hasattr(raw, a) for a in needed) else None

    @property
    def direct(self) -> bool:
        """Whether the direct interface is in use."""
        return self._raw is not None

    def matrix(self) -> sp.csc_matrix:
        """The constraint matrix as it stands (a copy of its values)."""
        return sp.csc_matrix((self.data.copy(), self._indices, self._indptr), shape=self._shape)

    def set_q(self, q: FloatArray) -> None:
        """Replace the linear cost."""
        if self._raw is not None:
            self._raw.update_data_vec(q=q, l=None, u=None)
        else:
            self.solver.update(q=q)

    def set_cost_diagonal(self, values: FloatArray) -> None:
        """Replace the values of the (diagonal) cost matrix."""
        if self._raw is not None:
            self._raw.update_data_mat(P_x=values, P_i=None, A_x=None, A_i=None)
        else:
            self.solver.update(Px=values)

    def _run(self, tally: _Tally) -> _LPResult:
        raw = self._raw
        if raw is not None:
            raw.update_data_mat(P_x=None, P_i=None, A_x=self.data, A_i=None)
            raw.solve()
            info = raw.info
            x = np.asarray(raw.solution.x)
        else:
            self.solver.update(Ax=self.data)
            res = self.solver.solve(raise_error=False)
            info, x = res.info, np.asarray(res.x)
        status = int(info.status_val)
        tally.iterations += 1
        tally.osqp_iterations += int(info.iter)
        tally.osqp_run_time += float(info.run_time)
        return _LPResult(
            solved=status in _SOLVED,
            polished=int(info.status_polish) == 1,
            infeasible=status in _INFEASIBLE,
            status=str(info.status),
            x=x,
            prim_res=float(info.prim_res),
        )

    def minimise(self, q: FloatArray, proximal: float, tally: _Tally) -> _LPResult:
        """The LP ``min q·z`` by proximal-point iterations ``min q·z + (ε/2) ‖z − z_k‖²`` from
        ``z_0 = 0``: each a strongly convex QP, which ADMM solves far faster than the LP. The
        workspace's cost matrix must be ``ε I``. Stops at a fixed point (an exact LP solution),
        or reports ``solved=False`` after 50 iterations."""
        centre = np.zeros(len(q))
        res = _LPResult(False, False, False, "not run", centre, math.inf)
        for _ in range(50):
            self.set_q(q - proximal * centre)
            res = self.solve(tally)
            if not (res.solved and res.prim_res <= _RESIDUAL):
                return res
            step = float(np.max(np.abs(res.x - centre)))
            centre = res.x
            if step <= 1e-7:
                return res
        return res._replace(solved=False, status="proximal iterations did not converge")

    def solve(self, tally: _Tally) -> _LPResult:
        """Push ``data`` into the workspace (values only) and solve.

        An unpolished solution is only as accurate as the tolerances: the problem is then solved
        again from there with tolerances 1e-9 (rare; the settings are restored afterwards).
        """
        res = self._run(tally)
        if not res.solved or res.polished or min(self._eps) <= 1e-9:
            return res
        self.solver.update_settings(eps_abs=1e-9, eps_rel=1e-9)
        try:
            return self._run(tally)
        finally:
            self.solver.update_settings(eps_abs=self._eps[0], eps_rel=self._eps[1])


def _minimise_elastic(
    lp: _OsqpLP, q: FloatArray, l: FloatArray, u: FloatArray, proximal: float, tally: _Tally
) -> _LPResult:
    """The elastic LP ``min q·z`` s.t. ``l ≤ M z ≤ u`` by OSQP's proximal points, or by HiGHS
    where those do not reach a fixed point (the elastic LP is always feasible: its slacks are
    unbounded above, so HiGHS failing means a broken input, reported as unsolved)."""
    res = lp.minimise(q, proximal, tally)
    if res.solved and res.prim_res <= _RESIDUAL:  # "solved inaccurate" is not good enough
        return res
    from scipy.optimize import linprog  # only here: the rare path

    M = lp.matrix().tocsr()
    equal = l == u
    upper = ~equal & np.isfinite(u)
    lower = ~equal & np.isfinite(l)
    A_ub = sp.vstack([M[upper], -M[lower]]).tocsr()
    b_ub = np.concatenate([u[upper], -l[lower]])
    tally.iterations += 1
    out = linprog(
        q, A_ub=A_ub, b_ub=b_ub, A_eq=M[equal], b_eq=u[equal], bounds=(None, None), method="highs"
    )
    if out.status != 0 or out.x is None:
        return res._replace(status=f"{res.status}; HiGHS: {out.message}")
    x = np.asarray(out.x, dtype=float)
    Mx = M @ x
    residual = float(max(np.max(l - Mx, initial=0.0), np.max(Mx - u, initial=0.0)))
    return _LPResult(True, True, False, "solved by HiGHS", x, residual)


# -- the OSQP workspace ------------------------------------------------------------------------


class _Warm(NamedTuple):
    """What a converged call leaves for the next one on the same side."""

    ratios: tuple[float, ...]  # the last one or two optimal ratios, newest first
    normal: FloatArray  # optimal normal forces [N]
    z: FloatArray  # OSQP primal solution (scaled variables)


class TractionOptimizer:
    """A reusable OSQP workspace for :func:`optimize_traction` in a control loop.

    The LP is set up once with a fixed sparsity pattern; :meth:`solve` only updates the values of
    its constraint matrix and warm-starts from the previous call: OSQP's primal-dual iterate, the
    normal forces (the normalisation ``w``) and the ratio, extrapolated linearly from the two
    previous calls (``2 ρ_{n−1} − ρ_{n−2}``), which on smoothly varying inputs starts the
    iterations within ~1e-5 of the optimum.

    Use one optimiser per side: consecutive calls on the same side are what makes warm starts
    pay off. Call :meth:`reset` after a jump in the inputs (a failed call resets by itself).

    Args:
        rover: Geometry, masses and limits (``min_normal_force`` must be > 0).
        ratio_limit: Largest acceptable ratio ``|T|/N`` (dimensionless): above it the result has
            ``found=False`` and status ``"ratio-limit"``. ``inf`` for no limit.
        normal_force_cap: ``N_cap`` in [N]; default ten times the side's weight.
        tolerance: Stop when two successive ratios agree to ``tolerance · (1 + ρ)``.
        max_iterations: Largest number of subproblems per attempt (a warm attempt that does not
            converge is followed by one cold attempt).
        mode: ``"lp"``: plain LP subproblems, falling back to proximal ones for the rest of a call
            when ADMM stalls; ``"proximal"``: proximal subproblems first, falling back to plain
            LPs (see the module docstring).
        proximal: The proximal weight ``ε`` (dimensionless, on forces divided by the side's
            weight).
        osqp_interface: ``"direct"`` (default) or ``"public"``: how OSQP is called in the loop
            (same results; the direct one has less Python overhead, see :class:`_OsqpLP`).
        fallback: The qpsolvers solver that solves a call again where OSQP stalls (see the
            module docstring's "Stalls"); None to return OSQP's best iterate instead.
        **osqp_settings: Override :data:`DEFAULT_OSQP_SETTINGS`.

    Raises:
        ConfigError: for invalid options.
    """

    def __init__(
        self,
        rover: RockerBogie,
        *,
        ratio_limit: float = 1.0,
        normal_force_cap: float | None = None,
        tolerance: float = 1e-6,
        max_iterations: int = 20,
        mode: str = "lp",
        proximal: float = 0.1,
        osqp_interface: str = "direct",
        fallback: str | None = "clarabel",
        **osqp_settings: Any,
    ) -> None:
        _check_options(ratio_limit, tolerance, max_iterations)
        if fallback is not None and fallback not in qpsolvers.available_solvers:
            close = difflib.get_close_matches(str(fallback), qpsolvers.available_solvers, n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise ConfigError(
                f"fallback solver {fallback!r} is not installed{hint}; installed: "
                f"{', '.join(sorted(qpsolvers.available_solvers))}; None for no fallback"
            )
        self._fallback = fallback
        self._normal_force_cap = normal_force_cap
        if mode not in ("lp", "proximal"):
            raise ConfigError(f"mode must be 'lp' or 'proximal', got {mode!r}")
        if not (is_finite_number(proximal) and proximal > 0.0):
            raise ConfigError(f"proximal must be a finite weight > 0, got {proximal!r}")
        if osqp_interface not in ("direct", "public"):
            raise ConfigError(
                f"osqp_interface must be 'direct' or 'public', got {osqp_interface!r}"
            )
        self._rover = rover
        self._ratio_limit = float(ratio_limit)
        self._tolerance = float(tolerance)
        self._max_iterations = int(max_iterations)
        self._mode = mode
        self._proximal = float(proximal)
        self._limits = _Limits.of(rover, normal_force_cap)
        self._settings = {**DEFAULT_OSQP_SETTINGS, **osqp_settings}
        self._interface = osqp_interface
        self._weight = rover.side_weight
        row_scale = _row_scale(rover)
        # Scales of the 24 equilibrium coefficients (row-major) and of the 4 right-hand sides,
        # which enter the matrix negated in the column of the auxiliary variable.
        self._eqb_scale = np.concatenate([np.repeat(row_scale, 6), -row_scale / self._weight])
        self._eqb = np.empty(28)
        A0, b0 = equilibrium(rover, rover.settled_pose(), np.zeros(3))
        self._main = self._setup_main(A0, b0, row_scale)
        self._diag = self._setup_diagnosis(A0, b0, row_scale)
        self._warm: _Warm | None = None
        self._tally = _Tally()
        self._proximal_on = mode == "proximal"
        self._centre = np.zeros(7)

    # -- setup ---------------------------------------------------------------------------------
    def _setup_main(self, A0: FloatArray, b0: FloatArray, row_scale: FloatArray) -> _OsqpLP:
        """Variables ``z = [T/W, N/W, t, s]``. Rows: equilibrium ``A' x − b' s = 0`` (4), ratio
        rows ``(±T_i − ρ N_i − w_i t) / norm ≤ 0`` (6), bounds of ``T`` and ``N`` (6), ``s = 1``.
        The cost is ``t`` plus, in proximal mode, ``(ε/2) ‖z_{0:7} − centre‖²``."""
        lim, W = self._limits, self._weight
        b = b0 * row_scale / W
        entries = _eq_entries(row_scale, A0)
        entries += [(r, 7, -b[r]) for r in range(4)]
        for i in range(3):
            for k, sign in enumerate((1.0, -1.0)):
                row = 4 + 2 * i + k
                entries += [(row, i, sign), (row, 3 + i, 0.0), (row, 6, -1.0 / 3.0)]
        entries += [(10 + j, j, 1.0) for j in range(6)]
        entries += [(16, 7, 1.0)]
        pattern = _Pattern.of(entries, (17, 8))
        inf = math.inf
        t_max, n_min, n_cap = lim.traction_max / W, lim.normal_min / W, lim.normal_cap / W
        l = np.array([*(4 * [0.0]), *(6 * [-inf]), *(3 * [-t_max]), *(3 * [n_min]), 1.0])
        u = np.array([*(4 * [0.0]), *(6 * [0.0]), *(3 * [t_max]), *(3 * [n_cap]), 1.0])
        self._q = np.zeros(8)
        self._q[6] = 1.0
        # The proximal diagonal is in the pattern from the start; its values switch on and off.
        diagonal = [self.proximal if self.mode == "proximal" else 0.0] * 7 + [0.0]
        P = sp.csc_matrix((diagonal, np.arange(8), np.arange(9)), shape=(8, 8))
        lp = _OsqpLP(pattern, P, self._q, l, u, self._settings, self._interface)
        pos = pattern.positions
        self._pos_eqb = pos[:28].copy()
        self._pos_ratio = pos[28:46].copy()  # (T, N, t) coefficients of the 6 ratio rows
        self._ratio_values = [0.0] * 18
        return lp

    def _setup_diagnosis(self, A0: FloatArray, b0: FloatArray, row_scale: FloatArray) -> _OsqpLP:
        """Variables ``[T/W, N/W, e_N, e_τ]``: the elastic problem that explains infeasibility.

        Rows: equilibrium (4); ``N_i + e_N ≥ N_min`` (3); ``T_i − e_τ ≤ T_max`` (3);
        ``T_i + e_τ ≥ −T_max`` (3); ``N_i ≤ N_cap`` (3); ``e_N ≥ 0``; ``e_τ ≥ 0``.
        """
        lim, W = self._limits, self._weight
        entries = _eq_entries(row_scale, A0)
        for i in range(3):
            entries += [(4 + i, 3 + i, 1.0), (4 + i, 6, 1.0)]
            entries += [(7 + i, i, 1.0), (7 + i, 7, -1.0)]
            entries += [(10 + i, i, 1.0), (10 + i, 7, 1.0)]
            entries += [(13 + i, 3 + i, 1.0)]
        entries += [(16, 6, 1.0), (17, 7, 1.0)]
        pattern = _Pattern.of(entries, (18, 8))
        inf = math.inf
        t_max, n_min, n_cap = lim.traction_max / W, lim.normal_min / W, lim.normal_cap / W
        b = b0 * row_scale / W
        self._diag_l = np.array(
            [*b, *(3 * [n_min]), *(3 * [-inf]), *(3 * [-t_max]), *(3 * [-inf]), 0.0, 0.0]
        )
        self._diag_u = np.array(
            [*b, *(3 * [inf]), *(3 * [t_max]), *(3 * [inf]), *(3 * [n_cap]), inf, inf]
        )
        return _OsqpLP(
            pattern,
            sp.diags([self.proximal] * 8, format="csc"),
            np.zeros(8),
            self._diag_l,
            self._diag_u,
            self._settings,
            self._interface,
        )

    # -- read-only options (the workspace is built from them) -----------------------------------
    @property
    def rover(self) -> RockerBogie:
        """The rover."""
        return self._rover

    @property
    def ratio_limit(self) -> float:
        """Largest acceptable ratio (dimensionless)."""
        return self._ratio_limit

    @property
    def tolerance(self) -> float:
        """Stopping tolerance on the ratio (dimensionless)."""
        return self._tolerance

    @property
    def max_iterations(self) -> int:
        """Largest number of subproblems per attempt."""
        return self._max_iterations

    @property
    def mode(self) -> str:
        """``"lp"`` or ``"proximal"``."""
        return self._mode

    @property
    def proximal(self) -> float:
        """The proximal weight (dimensionless)."""
        return self._proximal

    def reset(self) -> None:
        """Forget the warm start (for example after a jump in the terrain or the pose)."""
        self._warm = None

    @property
    def direct(self) -> bool:
        """Whether OSQP is called through its compiled object (``osqp_interface="direct"``)."""
        return self._main.direct

    # -- one call ------------------------------------------------------------------------------
    def solve(
        self, pose: SidePose, contact_angles: ArrayLike, net_force: float = 0.0
    ) -> TractionSolution:
        """The slip-minimising distribution of one side (see the module docstring).

        Args:
            pose: The side's configuration.
            contact_angles: Rear, middle and front contact angles in [rad].
            net_force: Horizontal force to supply beyond gravity, positive forward, in [N].

        Raises:
            ConfigError: only for malformed inputs (wrong shape, non-finite values, contact
                angles past ±π/2); numerical trouble is reported in the result's ``status``.
        """
        start = time.perf_counter()
        A, b = equilibrium(self.rover, pose, contact_angles, net_force)
        tally = self._tally = _Tally()
        try:
            sol, stall = self._solve(A, b, start, tally)
            if stall is not None and self._fallback is not None:
                sol = self._fall_back(
                    self._fallback, stall, sol, pose, contact_angles, net_force, start, tally
                )
            return sol
        except Exception as exc:  # never raise inside a control loop for numerical reasons
            self._warm = None
            return _solution(None, self.rover, False, f"{SOLVER}: {exc!r}", start, tally)

    def _fall_back(
        self,
        solver: str,
        stall: str,
        sol: TractionSolution,
        pose: SidePose,
        contact_angles: ArrayLike,
        net_force: float,
        start: float,
        tally: _Tally,
    ) -> TractionSolution:
        """Solve a stalled call again through :func:`optimize_traction_qpsolvers` with
        ``solver`` (``stall``: OSQP's status where it stalled); return its result where it
        converged, else the better distribution."""
        try:
            ref = optimize_traction_qpsolvers(
                self.rover,
                pose,
                contact_angles,
                net_force,
                solver=solver,
                ratio_limit=self.ratio_limit,
                normal_force_cap=self._normal_force_cap,
                tolerance=self.tolerance,
                max_iterations=self.max_iterations,
            )
        except Exception as exc:  # the fallback failing must not lose OSQP's best iterate
            return replace(sol, status=f"{sol.status}; {solver} failed: {exc!r}")
        if ref.reason != SOLVER:  # converged: the optimum (within the ratio limit or not)
            how = f"by {solver}, after an OSQP LP stalled ({stall})"
            status = f"{ref.status}: {how}" if ref.reason == OPTIMAL else f"{ref.status}; {how}"
            out = replace(ref, status=status)
        else:
            # The lower ratio; OSQP's NaN (no distribution at all) loses to any of the fallback's.
            better = ref if math.isnan(sol.max_ratio) or ref.max_ratio < sol.max_ratio else sol
            status = f"{sol.status}; {solver}: {ref.status.split(': ', 1)[-1]}"
            out = replace(better, status=status, found=False)
        return replace(
            out,
            solve_time=time.perf_counter() - start,
            iterations=tally.iterations + ref.iterations,
            osqp_iterations=tally.osqp_iterations,
            osqp_run_time=tally.osqp_run_time,
        )

    def _solve(
        self, A: FloatArray, b: FloatArray, start: float, tally: _Tally
    ) -> tuple[TractionSolution, str | None]:
        """The OSQP path's result, and OSQP's status where an LP stalled on the way to it
        (None where none did)."""
        eqb = self._eqb
        eqb[:24] = A.ravel()
        eqb[24:] = b
        eqb *= self._eqb_scale
        self._main.data[self._pos_eqb] = eqb
        if self._proximal_on != (self.mode == "proximal"):
            self._set_proximal(self.mode == "proximal")

        warm = self._warm
        outer = _Outer(None, math.inf, False, "not run")
        for attempt in (warm, None) if warm is not None else (None,):
            if attempt is None:  # cold: minimise max |T_i| / (W/3) first
                rho, w = 0.0, np.full(3, self._weight / 3.0)
                self._main.solver.warm_start(x=np.zeros(8), y=np.zeros(17))
                self._centre = np.zeros(7)
            else:  # OSQP warm-starts from its last iterate by itself
                r = attempt.ratios
                rho = max(0.0, 2.0 * r[0] - r[1]) if len(r) > 1 else r[0]
                w = attempt.normal
                self._centre = attempt.z
            outer = _dinkelbach(self._subsolve, rho, w, self.tolerance, self.max_iterations)
            if outer.converged or outer.status == "infeasible":
                break
        if outer.converged and outer.x is not None:
            history = (outer.ratio,) if warm is None else (outer.ratio, warm.ratios[0])
            self._warm = _Warm(history, outer.x[3:].copy(), self._centre)
            found, status = _optimal_status(outer.ratio, self.ratio_limit)
            return _solution(outer.x, self.rover, found, status, start, tally), None
        self._warm = None
        if outer.x is not None:  # feasible but not certified optimal
            if outer.failed:
                status = (
                    f"{SOLVER}: an LP stalled ({outer.status}) after {tally.iterations} "
                    "subproblems; the best distribution found is returned, its ratio not "
                    "certified optimal (try mode='proximal', or a larger OSQP max_iter)"
                )
            else:
                status = (
                    f"{SOLVER}: ratio not converged in {self.max_iterations} LPs; the best "
                    "distribution found is returned (raise max_iterations, or tolerance)"
                )
            # Not converged: after a stall (the other kind of subproblem then converging too
            # slowly for max_iterations), or within the cap the caller set.
            stall = outer.status if outer.failed else tally.stalled
            return _solution(outer.x, self.rover, False, status, start, tally), stall
        sol = self._diagnose(outer.status, eqb, start, tally)
        # A "solver" verdict of the diagnosis: it stalled, or found a distribution the main LP
        # called infeasible.
        return sol, (outer.status if sol.reason == SOLVER else None)

    def _set_proximal(self, on: bool) -> None:
        self._proximal_on = on
        self._main.set_cost_diagonal(np.array([self.proximal if on else 0.0] * 7 + [0.0]))
        if not on:
            self._q[:] = 0.0
            self._q[6] = 1.0
            self._main.set_q(self._q)

    def _subsolve(self, rho: float, w: FloatArray) -> tuple[FloatArray | None, str, bool]:
        # Ratio rows ±T_i − ρ N_i − w_i t ≤ 0, each divided by its norm: the matrix values change
        # with ρ and w, and OSQP's equilibration is computed only once, at setup.
        values, inv_w = self._ratio_values, 1.0 / self._weight
        for i, wi in enumerate(w.tolist()):
            wi *= inv_w
            k = 1.0 / math.sqrt(1.0 + rho * rho + wi * wi)
            values[6 * i : 6 * i + 6] = (k, -rho * k, -wi * k, -k, -rho * k, -wi * k)
        self._main.data[self._pos_ratio] = values
        proximal = self._proximal_on
        if proximal:
            self._set_q_centre()
        res = self._main.solve(self._tally)
        if not (res.solved and res.prim_res <= _RESIDUAL) and not res.infeasible:
            # ADMM stalled: switch to the other kind of subproblem for the rest of this call.
            if self._tally.stalled is None:
                self._tally.stalled = res.status
            proximal = not proximal
            self._set_proximal(proximal)
            if proximal:
                self._set_q_centre()
            res = self._main.solve(self._tally)
        if not res.solved:
            return None, ("infeasible" if res.infeasible else res.status), False
        if not res.prim_res <= _RESIDUAL:
            return None, f"{res.status} but its residual {res.prim_res:.1e} W is too large", False
        z = res.x[:7]
        exact = True
        if proximal:
            exact = self.proximal * float(np.max(np.abs(z - self._centre))) <= self.tolerance
        self._centre = z
        return res.x[:6] * self._weight, res.status, exact

    def _set_q_centre(self) -> None:
        q = self._q
        q[:7] = self._centre
        q *= -self.proximal
        q[6] += 1.0
        q[7] = 0.0
        self._main.set_q(q)

    # -- why no distribution holds -------------------------------------------------------------
    def _diagnose(
        self, reason: str, eqb: FloatArray, start: float, tally: _Tally
    ) -> TractionSolution:
        lim, W, tol = self._limits, self._weight, 1e-6
        lp, l, u = self._diag, self._diag_l, self._diag_u
        lp.data[lp.positions[:24]] = eqb[:24]
        l[:4] = u[:4] = -eqb[24:]
        u[16] = math.inf
        # Stage 1: can every wheel keep contact at all, with any torque? Minimise the shortfall
        # e_N. Stage 2: with that shortfall, minimise the torque excess e_τ: the best effort.
        # These LPs are hard for ADMM (long flat valleys in T): solve them by proximal points.
        q = np.zeros(8)
        q[6] = 1.0
        lp.solver.update(l=l, u=u)
        lp.solver.warm_start(x=np.zeros(8), y=np.zeros(18))
        first = _minimise_elastic(lp, q, l, u, self.proximal, tally)
        if not first.solved:
            return _solution(None, self.rover, False, f"{SOLVER}: {reason}", start, tally)
        shortfall = max(float(first.x[6]), 0.0)
        q[6], q[7] = 0.0, 1.0
        u[16] = shortfall + tol
        lp.solver.update(l=l, u=u)  # l with u: OSQP 1.1 checks a lone u against the scaled l
        second = _minimise_elastic(lp, q, l, u, self.proximal, tally)
        best = second if second.solved else first
        x = best.x[:6] * W
        if shortfall > 100 * tol:  # well above the solver's accuracy: contact is lost
            short = [WHEEL_NAMES[i] for i in range(3) if x[3 + i] < lim.normal_min - 10 * tol * W]
            status = (
                f"{LOSES_CONTACT}: no distribution keeps N >= min_normal_force "
                f"{lim.normal_min:.3g} N on the {' and '.join(short)} wheel(s), even with "
                f"unlimited torque: the least normal force possible is "
                f"{float(np.min(x[3:])):.3g} N (the wheel would lift off)"
            )
            return _solution(x, self.rover, False, status, start, tally)
        if second.solved and second.x[7] > 100 * tol:
            tau = self.rover.wheel_radius * np.abs(x[:3])
            over = [WHEEL_NAMES[i] for i in range(3) if abs(x[i]) > lim.traction_max + 10 * tol * W]
            status = (
                f"{TORQUE_LIMIT}: holding this pose and net force needs "
                f"{float(np.max(tau)):.3g} N·m at the {' and '.join(over)} wheel(s), above "
                f"motor_torque_limit {self.rover.motor_torque_limit:.3g} N·m; lower the net "
                "force demand"
            )
            return _solution(x, self.rover, False, status, start, tally)
        # The diagnosis found a feasible point that the main LP missed, or stalled itself.
        return _solution(x, self.rover, False, f"{SOLVER}: {reason}", start, tally)


def optimize_traction(
    rover: RockerBogie,
    pose: SidePose,
    contact_angles: ArrayLike,
    net_force: float = 0.0,
    **options: Any,
) -> TractionSolution:
    """The slip-minimising traction distribution of one side, from a fresh optimiser.

    Convenience for one-off calls; in a control loop keep a :class:`TractionOptimizer` per side
    for its warm starts.

    Args:
        rover: The rover's geometry and masses.
        pose: The side's configuration.
        contact_angles: Rear, middle and front contact angles in [rad].
        net_force: Horizontal force to supply beyond gravity, positive forward, in [N].
        options: Keyword arguments of :class:`TractionOptimizer`.
    """
    return TractionOptimizer(rover, **options).solve(pose, contact_angles, net_force)


def optimize_traction_qpsolvers(
    rover: RockerBogie,
    pose: SidePose,
    contact_angles: ArrayLike,
    net_force: float = 0.0,
    *,
    solver: str = "osqp",
    ratio_limit: float = 1.0,
    normal_force_cap: float | None = None,
    tolerance: float = 1e-6,
    max_iterations: int = 20,
    **solver_options: Any,
) -> TractionSolution:
    """The same iterations, each LP built by :func:`build_traction_problem` and solved through
    :func:`qpsolvers.solve_problem` (no workspace, no warm start, plain LPs).

    A reference path for cross-checks and benchmarks: it reports ``found=False`` with a
    ``"solver: …"`` status when a subproblem fails, without the infeasibility diagnosis.
    ``solver_options`` go to :func:`qpsolvers.solve_problem`; for OSQP they default to
    :data:`DEFAULT_OSQP_SETTINGS`. Built in physical units, without the workspace's scaling,
    some LPs are slow for ADMM: with ``solver="osqp"`` 11 of the tests' 40 random sojourner
    cases fail (one LP needs about 22,000 iterations against ``max_iter`` 4,000); for a
    reference, use ``"clarabel"`` or ``"daqp"`` (installed with the package).

    Args:
        rover: The rover's geometry and masses.
        pose: The side's configuration.
        contact_angles: Rear, middle and front contact angles in [rad].
        net_force: Horizontal force to supply beyond gravity, positive forward, in [N].
        solver: A qpsolvers solver name.
        ratio_limit: Largest acceptable ratio ``|T|/N`` (dimensionless), as for
            :class:`TractionOptimizer`.
        normal_force_cap: ``N_cap`` in [N]; default ten times the side's weight.
        tolerance: Stop when two successive ratios agree to ``tolerance · (1 + ρ)``.
        max_iterations: Largest number of subproblems.
        solver_options: Keyword arguments of :func:`qpsolvers.solve_problem`.
    """
    start = time.perf_counter()
    _check_options(ratio_limit, tolerance, max_iterations)
    limits = _Limits.of(rover, normal_force_cap)
    A, b = equilibrium(rover, pose, contact_angles, net_force)  # validates the inputs
    if solver == "osqp":  # the workspace's settings, for a like-for-like comparison
        skip = ("verbose", "warm_starting")
        defaults = {k: v for k, v in DEFAULT_OSQP_SETTINGS.items() if k not in skip}
        solver_options = {**defaults, **solver_options}
    row_scale = _row_scale(rover)
    tally = _Tally()

    def subsolve(rho: float, w: FloatArray) -> tuple[FloatArray | None, str, bool]:
        problem = build_traction_problem(
            rover,
            pose,
            contact_angles,
            net_force,
            rho,
            normalizer=w,
            normal_force_cap=limits.normal_cap,
        )
        tally.iterations += 1
        sol = solve_problem(problem, solver=solver, **solver_options)
        info = sol.extras.get("info") if solver == "osqp" else None
        if info is not None and sol.found and getattr(info, "status_polish", 1) != 1:
            # As in the workspace: an unpolished OSQP solution is only as good as its
            # tolerances, so solve again, tighter, from there.
            tight = {**solver_options, "eps_abs": 1e-9, "eps_rel": 1e-9}
            tally.iterations += 1
            sol = solve_problem(problem, solver=solver, initvals=sol.x, **tight)
        if not sol.found or sol.x is None:
            return None, f"{solver} found no solution", False
        x = np.array(sol.x[:6], dtype=float)
        if not _admissible(x, A, b, limits, row_scale, 1e-6 * rover.side_weight):
            return None, f"{solver} solution violates the constraints", False
        return x, "solved", True

    outer = _dinkelbach(
        subsolve, 0.0, np.full(3, rover.side_weight / 3.0), tolerance, max_iterations
    )
    if outer.converged and outer.x is not None:
        found, status = _optimal_status(outer.ratio, ratio_limit)
        return _solution(outer.x, rover, found, status, start, tally)
    return _solution(outer.x, rover, False, f"{SOLVER}: {outer.status}", start, tally)
