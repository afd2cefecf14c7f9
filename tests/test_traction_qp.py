"""The traction optimiser: optimality against brute-force LPs, cross-solver agreement, failures.

The reference is independent of the optimiser: feasibility LPs of ``{A x = b, |T_i| ≤ ρ N_i,
bounds}`` solved by HiGHS (scipy's ``linprog``), with ``(A, b)`` from the force model.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from qpsolvers import solve_problem
from scipy.optimize import linprog

from traction.bench.qp import drive_sequence
from traction.control import traction_qp
from traction.control.statics import equilibrium
from traction.control.traction_qp import (
    TractionOptimizer,
    TractionSolution,
    build_traction_problem,
    optimize_traction,
    optimize_traction_qpsolvers,
)
from traction.errors import ConfigError
from traction.rover import PRESETS, RockerBogie, SidePose

ROVERS = sorted(PRESETS)
Case = tuple[SidePose, np.ndarray, float]


# -- the brute-force reference -----------------------------------------------------------------


def _lp(
    rover: RockerBogie,
    A: np.ndarray,
    b: np.ndarray,
    ratio: float | None,
    *,
    torque: bool = True,
) -> np.ndarray | None:
    """A distribution with every ``|T_i| / N_i ≤ ratio`` (none: no ratio rows) within the limits
    (``torque=False``: without the torque limit), or None if HiGHS proves there is none."""
    t_max = rover.motor_torque_limit / rover.wheel_radius if torque else None
    rows = []
    if ratio is not None:
        for i in range(3):
            for sign in (1.0, -1.0):
                row = np.zeros(6)
                row[i], row[3 + i] = sign, -ratio
                rows.append(row)
    cap = 10.0 * rover.side_weight
    bounds = [(-t_max if t_max else None, t_max)] * 3 + [(rover.min_normal_force, cap)] * 3
    res = linprog(
        np.zeros(6),
        A_ub=np.array(rows) if rows else None,
        b_ub=np.zeros(len(rows)) if rows else None,
        A_eq=A,
        b_eq=b,
        bounds=bounds,
        method="highs",
    )
    return np.asarray(res.x) if res.status == 0 else None


def _reference_ratio(rover: RockerBogie, A: np.ndarray, b: np.ndarray) -> float | None:
    """The minimax ratio by bisection over feasibility LPs (to 1e-8), None if infeasible."""
    x = _lp(rover, A, b, None)
    if x is None:
        return None
    lo, hi = 0.0, float(np.max(np.abs(x[:3]) / x[3:]))
    if _lp(rover, A, b, 0.0) is not None:
        return 0.0
    while hi - lo > 1e-8:
        mid = 0.5 * (lo + hi)
        if _lp(rover, A, b, mid) is not None:
            hi = mid
        else:
            lo = mid
    return hi


def _cases(rover: RockerBogie, n: int, seed: int) -> Iterator[Case]:
    """Poses around the settled one, contact angles within ±0.5 rad, net forces from −20 % to
    +30 % of the side's weight: rough terrain, climbing and braking."""
    rng = np.random.default_rng(seed)
    base = rover.settled_pose()
    for _ in range(n):
        pose = SidePose(
            rng.uniform(-0.4, 0.4),
            base.rocker_angle + rng.uniform(-0.25, 0.25),
            base.bogie_angle + rng.uniform(-0.3, 0.3),
        )
        gamma = rng.uniform(-0.5, 0.5, 3)
        yield pose, gamma, float(rng.uniform(-0.2, 0.3) * rover.side_weight)


def _check_distribution(rover: RockerBogie, case: Case, sol: TractionSolution) -> None:
    """The returned distribution is in equilibrium, within the limits and self-consistent."""
    pose, gamma, force = case
    A, b = equilibrium(rover, pose, gamma, force)
    x = np.concatenate([sol.traction, sol.normal])
    scale = np.array([1.0, 1.0, rover.bogie_wheelbase, rover.bogie_wheelbase])
    tol = 1e-5 * rover.side_weight
    assert np.max(np.abs(A @ x - b) / scale) <= tol
    assert np.all(sol.normal >= rover.min_normal_force - tol)
    assert np.all(np.abs(sol.torque) <= rover.motor_torque_limit + tol * rover.wheel_radius)
    np.testing.assert_allclose(sol.torque, rover.wheel_radius * sol.traction)
    assert sol.max_ratio == pytest.approx(float(np.max(np.abs(sol.traction) / sol.normal)))


# -- optimality --------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ROVERS)
def test_optimal_ratio_matches_lp_bisection(name: str) -> None:
    rover = RockerBogie.preset(name)
    optimizer = TractionOptimizer(rover, ratio_limit=math.inf)
    compared = 0
    for case in _cases(rover, 60, seed=11):
        A, b = equilibrium(rover, *case)
        reference = _reference_ratio(rover, A, b)
        optimizer.reset()
        sol = optimizer.solve(*case)
        if reference is None:
            assert not sol.found
            continue
        assert sol.found, sol.status
        _check_distribution(rover, case, sol)
        assert sol.max_ratio == pytest.approx(reference, abs=1e-6)
        compared += 1
    assert compared >= 50


@pytest.mark.parametrize("name", ROVERS)
def test_no_distribution_beats_the_optimum(name: str) -> None:
    """A proof per case, on hundreds of cases: the returned distribution achieves ``ρ`` (upper
    bound, checked independently) and HiGHS proves that none has every ratio below
    ``ρ − 1e-5`` (lower bound)."""
    rover = RockerBogie.preset(name)
    optimizer = TractionOptimizer(rover, ratio_limit=math.inf)
    proved = 0
    for case in _cases(rover, 300, seed=12):
        sol = optimizer.solve(*case)  # warm-started from an unrelated case: the worst start
        if not sol.found:
            A, b = equilibrium(rover, *case)
            assert _lp(rover, A, b, None) is None, sol.status
            continue
        _check_distribution(rover, case, sol)
        if sol.max_ratio > 1e-5:
            A, b = equilibrium(rover, *case)
            assert _lp(rover, A, b, sol.max_ratio - 1e-5) is None
        proved += 1
    assert proved >= 290


@pytest.mark.parametrize("slope", [0.05, 0.2, 0.35, -0.3])
def test_on_a_uniform_slope_the_least_ratio_is_the_slope(slope: float) -> None:
    """Every contact force can be vertical on a uniform slope, so ρ* = |tan(slope)|: the
    tractions push uphill, in proportion to the normal forces."""
    rover = RockerBogie.preset("sojourner")
    flat = rover.settled_pose()
    pose = SidePose(flat.body_pitch + slope, flat.rocker_angle, flat.bogie_angle)
    sol = optimize_traction(rover, pose, np.full(3, slope))
    assert sol.found
    assert sol.max_ratio == pytest.approx(abs(math.tan(slope)), abs=1e-7)
    np.testing.assert_allclose(sol.traction, math.tan(slope) * sol.normal, atol=1e-6)


def test_flat_ground_at_rest_needs_no_traction() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    pose = rover.settled_pose()
    sol = optimize_traction(rover, pose, np.zeros(3))
    assert sol.found
    assert sol.max_ratio == pytest.approx(0.0, abs=1e-9)
    A, b = equilibrium(rover, pose, np.zeros(3))
    np.testing.assert_allclose(sol.normal, np.linalg.solve(A[1:, 3:], b[1:]), atol=1e-7)


def test_warm_starts_in_a_control_loop_keep_the_optimum_and_save_work() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    steps = drive_sequence(rover, duration=2.0)
    warm = [TractionOptimizer(rover) for _ in range(2)]
    warm_lps, cold_lps = [], []
    for k, step in enumerate(steps):
        for side in range(2):
            args = (step.poses[side], step.contact_angles[side], step.net_force)
            sol = warm[side].solve(*args)
            cold = optimize_traction(rover, *args)
            assert sol.found and cold.found
            assert sol.max_ratio == pytest.approx(cold.max_ratio, abs=1e-7)
            warm_lps.append(sol.iterations)
            cold_lps.append(cold.iterations)
            if k % 20 == 0:
                A, b = equilibrium(rover, *args)
                ref = _reference_ratio(rover, A, b)
                assert ref is not None
                assert sol.max_ratio == pytest.approx(ref, abs=1e-6)
    assert np.mean(warm_lps) < np.mean(cold_lps)
    assert np.median(warm_lps) <= 2


# -- the QP itself, and other solvers ----------------------------------------------------------


def test_subproblem_agrees_across_solvers() -> None:
    """LP_k from the pure builder: Clarabel and DAQP (through qpsolvers) and HiGHS (directly)
    find the same optimal value."""
    rover = RockerBogie.preset("sojourner")
    for case in _cases(rover, 10, seed=13):
        w = np.array([10.0, 20.0, 15.0])
        problem = build_traction_problem(rover, *case, ratio=0.2, normalizer=w)
        _P, q, G, h, A, b, lb, ub = problem.unpack()
        bounds = list(zip(lb, ub, strict=True))
        highs = linprog(
            q, A_ub=G.toarray(), b_ub=h, A_eq=A.toarray(), b_eq=b, bounds=bounds, method="highs"
        )
        if highs.status != 0:
            continue
        values = {"highs": float(highs.fun)}
        for solver in ("clarabel", "daqp"):
            sol = solve_problem(problem, solver=solver)
            assert sol.found, solver
            values[solver] = float(sol.x[6])
        assert max(values.values()) - min(values.values()) < 1e-6, values


def test_proximal_subproblem_is_exact_at_its_fixed_point() -> None:
    """Centred on an LP solution, the proximal subproblem returns that solution."""
    rover = RockerBogie.preset("fsrl-microrover")
    for case in _cases(rover, 10, seed=14):
        lp = solve_problem(build_traction_problem(rover, *case, ratio=0.3), solver="clarabel")
        if not lp.found:
            continue
        prox = build_traction_problem(rover, *case, ratio=0.3, proximal=1.0, centre=lp.x)
        qp = solve_problem(prox, solver="clarabel")
        assert qp.found
        np.testing.assert_allclose(qp.x, lp.x, atol=1e-6 * rover.side_weight)


@pytest.mark.parametrize("solver", ["clarabel", "daqp"])
def test_qpsolvers_path_agrees_with_the_osqp_workspace(solver: str) -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    optimizer = TractionOptimizer(rover, ratio_limit=math.inf)
    agreed = 0
    for case in _cases(rover, 40, seed=15):
        sol = optimizer.solve(*case)
        ref = optimize_traction_qpsolvers(rover, *case, solver=solver, ratio_limit=math.inf)
        assert sol.found == ref.found, (sol.status, ref.status)
        if sol.found:
            assert sol.max_ratio == pytest.approx(ref.max_ratio, abs=1e-6)
            agreed += 1
    assert agreed >= 35


def test_public_and_direct_osqp_interfaces_agree() -> None:
    rover = RockerBogie.preset("sojourner")
    direct = TractionOptimizer(rover)
    public = TractionOptimizer(rover, osqp_interface="public")
    assert direct.direct and not public.direct
    for step in drive_sequence(rover, duration=0.5):
        a = direct.solve(step.poses[0], step.contact_angles[0], step.net_force)
        b = public.solve(step.poses[0], step.contact_angles[0], step.net_force)
        assert a.status == b.status
        np.testing.assert_allclose(a.traction, b.traction, atol=1e-12)
        np.testing.assert_allclose(a.normal, b.normal, atol=1e-12)
        assert a.osqp_iterations == b.osqp_iterations


@pytest.mark.parametrize("name", ROVERS)
def test_proximal_mode_reaches_the_same_optimum(name: str) -> None:
    rover = RockerBogie.preset(name)
    lp = TractionOptimizer(rover, ratio_limit=math.inf)
    proximal = TractionOptimizer(rover, ratio_limit=math.inf, mode="proximal")
    for case in _cases(rover, 40, seed=16):
        a, b = lp.solve(*case), proximal.solve(*case)
        assert a.found == b.found
        if a.found:
            assert b.max_ratio == pytest.approx(a.max_ratio, abs=1e-6)
            _check_distribution(rover, case, b)


# -- when no distribution holds ----------------------------------------------------------------


def _classify(rover: RockerBogie, case: Case) -> str:
    A, b = equilibrium(rover, *case)
    if _lp(rover, A, b, None) is not None:
        return "optimal"
    if _lp(rover, A, b, None, torque=False) is not None:
        return "torque-limit"
    return "loses-contact"


def test_infeasible_demands_are_classified_like_the_reference() -> None:
    """A grid from easy to impossible: net forces up to several times what the motors can
    push, poses that tip the rover. Each case's reason matches the reference LPs."""
    rover = RockerBogie.preset("fsrl-microrover")
    optimizer = TractionOptimizer(rover, ratio_limit=math.inf)
    push = 3 * rover.motor_torque_limit / rover.wheel_radius  # all three motors at the limit
    flat = rover.settled_pose()
    seen: dict[str, int] = {}
    for pitch in (-0.6, 0.0, 0.6):
        for slope in (-0.6, 0.0, 0.6):
            for force in (-1.5 * push, -0.5 * push, 0.0, 0.5 * push, 1.5 * push):
                pose = SidePose(flat.body_pitch + pitch, flat.rocker_angle, flat.bogie_angle)
                case = (pose, np.array([slope, slope, slope]), force)
                expected = _classify(rover, case)
                sol = optimizer.solve(*case)
                assert sol.reason == expected, (case, sol.status)
                seen[expected] = seen.get(expected, 0) + 1
                if expected == "torque-limit":
                    # Best effort: in equilibrium, in contact, the least torque excess.
                    assert np.max(np.abs(sol.torque)) > rover.motor_torque_limit
                    assert np.all(sol.normal >= rover.min_normal_force - 1e-4)
                    assert "motor_torque_limit" in sol.status
                if expected == "loses-contact":
                    assert np.min(sol.normal) < rover.min_normal_force
                    assert "lift off" in sol.status
                assert sol.found == (expected == "optimal")
    assert set(seen) == {"optimal", "torque-limit", "loses-contact"}, seen


def test_ratio_limit_flags_unavoidable_slip_and_keeps_the_optimum() -> None:
    rover = RockerBogie.preset("sojourner")
    flat = rover.settled_pose()
    pose = SidePose(flat.body_pitch + 0.3, flat.rocker_angle, flat.bogie_angle)
    sol = optimize_traction(rover, pose, np.full(3, 0.3), ratio_limit=0.2)
    assert not sol.found
    assert sol.reason == "ratio-limit"
    assert sol.max_ratio == pytest.approx(math.tan(0.3), abs=1e-7)  # still the minimiser


@pytest.mark.parametrize(("factor", "found"), [(0.97, False), (1.03, True)])
def test_the_ratio_limit_is_drawn_at_the_optimum(factor: float, found: bool) -> None:
    # On a uniform slope s the optimum is |T|/N = tan s on every wheel: a limit 3 % below it
    # is slip, 3 % above it is found (nothing tested near the limit before).
    rover = RockerBogie.preset("sojourner")
    flat = rover.settled_pose()
    pose = SidePose(flat.body_pitch + 0.3, flat.rocker_angle, flat.bogie_angle)
    sol = optimize_traction(rover, pose, np.full(3, 0.3), ratio_limit=factor * math.tan(0.3))
    assert sol.found is found
    assert sol.reason == ("optimal" if found else "ratio-limit")


def test_a_looser_tolerance_stops_the_iterations_sooner() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    rng = np.random.default_rng(1)
    counts = {1e-9: 0, 5e-3: 0}
    for _ in range(12):
        pose = SidePose(*rng.uniform(-0.3, 0.3, 3))
        angles, force = rng.uniform(-0.5, 0.6, 3), rng.uniform(-2.0, 3.0)
        ratios = []
        for tolerance in counts:
            sol = TractionOptimizer(rover, tolerance=tolerance).solve(pose, angles, force)
            assert sol.found, sol.status
            counts[tolerance] += sol.iterations
            ratios.append(sol.max_ratio)
        assert ratios[1] == pytest.approx(ratios[0], abs=5e-3 * (1.0 + ratios[0]))
    assert counts[5e-3] < counts[1e-9], counts


def test_a_stalling_solver_is_reported_not_raised() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    optimizer = TractionOptimizer(rover, max_iter=1, polishing=False, fallback=None)
    pose = SidePose(0.2, -0.1, 0.1)
    sol = optimizer.solve(pose, np.array([0.3, -0.2, 0.1]), 2.0)
    assert not sol.found
    assert sol.reason == "solver"
    assert sol.traction.shape == sol.normal.shape == sol.torque.shape == (3,)
    # The case itself is easy: an optimiser with OSQP's default iteration limit solves it.
    good = TractionOptimizer(rover).solve(pose, np.array([0.3, -0.2, 0.1]), 2.0)
    assert good.found
    # With the fallback (the default) the stalled call is solved again, to the same optimum.
    rescued = TractionOptimizer(rover, max_iter=1, polishing=False).solve(
        pose, np.array([0.3, -0.2, 0.1]), 2.0
    )
    assert rescued.found and rescued.reason == "optimal"
    assert "by clarabel, after an OSQP LP stalled" in rescued.status
    assert rescued.max_ratio == pytest.approx(good.max_ratio, abs=1e-6)
    _check_distribution(rover, (pose, np.array([0.3, -0.2, 0.1]), 2.0), rescued)


#: A pose where OSQP stalls with either kind of subproblem, even at 20,000 ADMM iterations (a
#: review found it): the middle wheel nearly unloaded, a net force of -10 N.
_STALL_CASE = (
    SidePose(-0.005698100761546754, -0.31468471043938534, -0.4570074350953863),
    np.array([0.06591931808600515, -0.050216153013805664, 0.7329021176028458]),
    -10.226427758274447,
)


def test_a_stall_is_solved_again_by_the_fallback_not_left_far_from_the_optimum() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    reference = optimize_traction_qpsolvers(rover, *_STALL_CASE, solver="clarabel")
    assert reference.found
    alone = TractionOptimizer(rover, fallback=None).solve(*_STALL_CASE)
    assert not alone.found and "an LP stalled" in alone.status
    assert alone.max_ratio > 2.0 * reference.max_ratio  # OSQP's best iterate: far off
    for options in ({}, {"mode": "proximal"}):
        sol = TractionOptimizer(rover, **options).solve(*_STALL_CASE)
        assert sol.found and sol.reason == "optimal", sol.status
        assert "clarabel" in sol.status
        assert sol.max_ratio == pytest.approx(reference.max_ratio, rel=1e-6)
        _check_distribution(rover, _STALL_CASE, sol)
    daqp = TractionOptimizer(rover, fallback="daqp").solve(*_STALL_CASE)
    assert daqp.found and "by daqp" in daqp.status


def test_a_failing_fallback_keeps_the_osqp_iterate(monkeypatch: pytest.MonkeyPatch) -> None:
    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("simulated fallback crash")

    rover = RockerBogie.preset("fsrl-microrover")
    monkeypatch.setattr(traction_qp, "optimize_traction_qpsolvers", broken)
    sol = TractionOptimizer(rover).solve(*_STALL_CASE)
    alone = TractionOptimizer(rover, fallback=None).solve(*_STALL_CASE)
    assert not sol.found and "simulated fallback crash" in sol.status
    np.testing.assert_array_equal(sol.traction, alone.traction)


def test_the_fallbacks_distribution_beats_no_distribution(monkeypatch: pytest.MonkeyPatch) -> None:
    """Where OSQP stalled with no distribution at all (NaN ratio) and the fallback found one
    but did not converge, the NaN result was kept (NaN compares False)."""
    rover = RockerBogie.preset("fsrl-microrover")
    optimizer = TractionOptimizer(rover)
    nothing = traction_qp._solution(
        None, rover, False, "solver: stalled", 0.0, traction_qp._Tally()
    )
    monkeypatch.setattr(optimizer, "_solve", lambda *a: (nothing, "maximum iterations reached"))
    reference = optimize_traction_qpsolvers(rover, *_STALL_CASE, solver="clarabel")
    unconverged = replace(reference, found=False, status="solver: not converged")
    monkeypatch.setattr(traction_qp, "optimize_traction_qpsolvers", lambda *a, **k: unconverged)
    sol = optimizer.solve(*_STALL_CASE)
    assert not sol.found and sol.reason == "solver"
    np.testing.assert_array_equal(sol.traction, reference.traction)
    assert math.isfinite(sol.max_ratio)


def test_an_unknown_fallback_solver_is_refused_with_suggestions() -> None:
    with pytest.raises(ConfigError, match="clarabel"):
        TractionOptimizer(RockerBogie.preset("fsrl-microrover"), fallback="clarabl")


def test_an_internal_failure_is_reported_with_no_distribution(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Whatever goes wrong inside, solve() returns, and without a distribution it says so by
    NaN tractions and torques (zeros would read as a valid command to stand still)."""

    def broken(*args: object, **kwargs: object) -> None:
        raise RuntimeError("simulated solver crash")

    monkeypatch.setattr(traction_qp, "_dinkelbach", broken)
    sol = TractionOptimizer(RockerBogie.preset("fsrl-microrover")).solve(
        SidePose(0.2, -0.1, 0.1), np.array([0.3, -0.2, 0.1]), 2.0
    )
    assert not sol.found and sol.reason == "solver" and "simulated solver crash" in sol.status
    for array in (sol.traction, sol.torque, sol.normal):
        assert array.shape == (3,) and np.all(np.isnan(array))
    assert math.isnan(sol.max_ratio)


def test_too_few_lps_say_so_and_return_the_best_distribution() -> None:
    rover = RockerBogie.preset("fsrl-microrover")
    case = (SidePose(0.2, -0.1, 0.1), np.array([0.3, -0.2, 0.1]), 2.0)
    sol = TractionOptimizer(rover, max_iterations=1).solve(*case)  # a cold start needs >= 2
    assert not sol.found
    assert "not converged in 1 LPs" in sol.status and "raise max_iterations" in sol.status
    _check_distribution(rover, case, replace(sol, found=True))
    best = TractionOptimizer(rover).solve(*case)
    assert sol.max_ratio >= best.max_ratio - 1e-9  # an upper bound, never under-reported


def _largest_least_normal_force(rover: RockerBogie, A: np.ndarray, b: np.ndarray) -> float:
    """max over distributions in equilibrium (any torque, N <= the cap) of min_i N_i [N]."""
    cap = 10.0 * rover.side_weight
    res = linprog(
        np.r_[np.zeros(6), -1.0],
        A_ub=np.hstack([np.zeros((3, 3)), -np.eye(3), np.ones((3, 1))]),
        b_ub=np.zeros(3),
        A_eq=np.hstack([A, np.zeros((4, 1))]),
        b_eq=b,
        bounds=[(None, None)] * 3 + [(None, cap)] * 3 + [(None, None)],
        method="highs",
    )
    assert res.status == 0
    return float(-res.fun)


def _least_torque_excess(rover: RockerBogie, A: np.ndarray, b: np.ndarray) -> float:
    """min over distributions in equilibrium and contact (N_min <= N <= the cap) of
    max_i |T_i| - T_max [N], T_max the motor limit's traction."""
    t_max = rover.motor_torque_limit / rover.wheel_radius
    cap = 10.0 * rover.side_weight
    rows = np.hstack([np.eye(3), np.zeros((3, 3)), -np.ones((3, 1))])
    res = linprog(
        np.r_[np.zeros(6), 1.0],
        A_ub=np.vstack([rows, rows * [-1, -1, -1, 0, 0, 0, 1]]),
        b_ub=np.full(6, t_max),
        A_eq=np.hstack([A, np.zeros((4, 1))]),
        b_eq=b,
        bounds=[(None, None)] * 3 + [(rover.min_normal_force, cap)] * 3 + [(None, None)],
        method="highs",
    )
    assert res.status == 0
    return float(res.fun)


def test_extreme_infeasible_cases_are_explained_not_left_without_a_distribution() -> None:
    """Extreme random poses, angles and net forces (up to three times the side's weight): every
    case the main LP finds infeasible is classified like the reference LPs, with a best-effort
    distribution. Before the elastic LP fell back to HiGHS, 23 of these 800 came back as
    'solver: infeasible' with NaN normal forces (its proximal iterations had not converged)."""
    rng = np.random.default_rng(1)
    reasons: dict[str, int] = {}
    for name in ("fsrl-microrover", "sojourner"):
        rover = RockerBogie.preset(name)
        optimizer = TractionOptimizer(rover, ratio_limit=math.inf)
        t_max = rover.motor_torque_limit / rover.wheel_radius
        for _ in range(400):
            pose = SidePose(*rng.uniform(-1.5, 1.5, 1), *rng.uniform(-1.0, 1.0, 2))
            case = (pose, rng.uniform(-1.5, 1.5, 3), rng.uniform(-3, 3) * rover.side_weight)
            sol = optimizer.solve(*case)
            reasons[sol.reason] = reasons.get(sol.reason, 0) + 1
            assert np.all(np.isfinite(sol.normal)) and np.all(np.isfinite(sol.torque)), sol.status
            expected = _classify(rover, case)
            if sol.reason == "solver":  # an LP stalled on a feasible case: the best iterate
                assert expected == "optimal", (case, sol.status)
                continue
            assert sol.reason == expected, (case, sol.status)
            A, b = equilibrium(rover, *case)
            if expected == "loses-contact":
                least = _largest_least_normal_force(rover, A, b)
                assert np.min(sol.normal) == pytest.approx(least, abs=1e-3 * rover.side_weight)
            if expected == "torque-limit":  # the best effort: the least torque excess
                excess = float(np.max(np.abs(sol.traction))) - t_max
                want = _least_torque_excess(rover, A, b)
                assert excess == pytest.approx(want, abs=1e-3 * rover.side_weight), sol.status
    assert reasons.get("loses-contact", 0) > 50 and reasons.get("torque-limit", 0) > 50, reasons


@settings(max_examples=60, deadline=None)
@given(
    pose=st.tuples(st.floats(-1.5, 1.5), st.floats(-1.0, 1.0), st.floats(-1.0, 1.0)),
    gamma=st.tuples(*(3 * [st.floats(-1.5, 1.5)])),
    force=st.floats(-200.0, 200.0),
)
def test_never_raises_on_extreme_inputs(
    pose: tuple[float, float, float], gamma: tuple[float, float, float], force: float
) -> None:
    rover = RockerBogie.preset("sojourner")
    case = (SidePose(*pose), np.array(gamma), force)
    sol = optimize_traction(rover, *case, ratio_limit=math.inf)
    assert isinstance(sol, TractionSolution)
    if sol.found:
        _check_distribution(rover, case, sol)
    else:
        assert sol.reason in {"torque-limit", "loses-contact", "solver"}


# -- inputs and results ------------------------------------------------------------------------


def test_solution_arrays_are_read_only() -> None:
    sol = optimize_traction(RockerBogie.preset("fsrl-microrover"), SidePose(), np.zeros(3))
    for array in (sol.traction, sol.normal, sol.torque):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 1.0


@pytest.mark.parametrize(
    "angles", [np.zeros(2), np.zeros((3, 1)), np.array([0.0, math.nan, 0.0]), "abc"]
)
def test_malformed_inputs_raise_config_errors(angles: object) -> None:
    optimizer = TractionOptimizer(RockerBogie.preset("fsrl-microrover"))
    with pytest.raises(ConfigError):
        optimizer.solve(SidePose(), angles)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("options", "match"),
    [
        ({"ratio_limit": 0.0}, "ratio_limit"),
        ({"tolerance": 0.5}, "tolerance"),
        ({"tolerance": "1e-6"}, "tolerance"),
        ({"max_iterations": 0}, "max_iterations"),
        ({"max_iterations": True}, "max_iterations"),
        ({"mode": "newton"}, "mode"),
        ({"proximal": -1.0}, "proximal"),
        ({"osqp_interface": "fast"}, "osqp_interface"),
        ({"normal_force_cap": 1.0}, "normal_force_cap"),
        ({"eps_absolute": 1e-5}, "OSQP refused the settings"),
    ],
)
def test_invalid_options_say_how_to_fix_them(options: dict[str, object], match: str) -> None:
    with pytest.raises(ConfigError, match=match):
        TractionOptimizer(RockerBogie.preset("fsrl-microrover"), **options)  # type: ignore[arg-type]


def test_a_rover_without_minimum_normal_force_is_refused() -> None:
    rover = replace(RockerBogie.preset("fsrl-microrover"), min_normal_force=0.0)
    with pytest.raises(ConfigError, match="min_normal_force > 0"):
        TractionOptimizer(rover)
