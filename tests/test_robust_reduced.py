"""Issue 11, the speed line: the robust mean-objective QP in the command alone
(lsss_opt/design/robust/_reduced.py), checked against the stacked QP it reduces and against
Clarabel solving that stacked QP as it stands."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from test_robust_design import _short

import lsss_opt
from lsss_opt.design import design_command
from lsss_opt.design._solve import accurate, residuals
from lsss_opt.design.robust._reduced import ReducedQP, _dual_qp
from lsss_opt.design.robust._stacked import build_stacked
from lsss_opt.problem import parse_uncertainty
from lsss_opt.solvers import QuadraticProgram, solve_qp

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _case(name: str, seconds: float, scale: float, table: dict):
    problem = _short(lsss_opt.load_problem(PROBLEMS / name).at_scale(scale), seconds)
    uncertainty = parse_uncertainty(table, building=problem.building, shaker=problem.shaker, base_dir=".")
    return problem, uncertainty


CASES = {
    # the paper's frame, four parameters, Halton points with their own seed
    "paper": (
        "yu2005_elcentro.toml",
        6.0,
        0.3,
        {"stiffness": [0.9, 1.1], "damping": [0.03, 0.08], "bulk_modulus": [0.75, 1.25], "scenarios": 3, "seed": 4},
    ),
    # two shakers (floors 2 and 3): two commands, each with its own limits and penalty
    "two shakers": (
        "yu2005_two_shakers.toml",
        4.0,
        0.2,
        {"stiffness": [0.9, 1.1], "bulk_modulus": [0.8, 1.2], "scenarios": 3, "seed": 2},
    ),
    # twenty stories (42 + 5 states a scenario), another record scale, the flow gain and the moving mass
    "shear20": (
        "shear20_elcentro.toml",
        3.0,
        0.5,
        {"stiffness": [0.92, 1.05], "flow_gain": [0.9, 1.1], "moving_mass": [0.98, 1.02], "scenarios": 2, "seed": 9},
    ),
}


def _reduced(problem, uncertainty):
    stacked = build_stacked(problem, uncertainty)
    reduced = ReducedQP(stacked)
    hessian, linear = stacked.objective()
    rows, lower, upper, row_maps = stacked.rows()
    qp = QuadraticProgram(P=hessian, q=linear, A=rows, l=lower, u=upper)
    reduced.prepare(qp, row_maps)
    return stacked, reduced, qp


@pytest.mark.parametrize("case", sorted(CASES))
def test_objective_and_rows_in_the_command_alone_are_the_stacked_qps(case):
    problem, uncertainty = _case(*CASES[case])
    stacked, reduced, qp = _reduced(problem, uncertainty)
    rng = np.random.default_rng(11)
    command = rng.standard_normal(stacked.n_inputs)
    k = stacked.parts[0].lifting.n_inputs
    command[:k] = command[-k:] = 0.0  # at rest at the start and the end, as the QP's equalities hold them
    x = reduced.lift(command)
    # Every scenario's states follow its own dynamics rows exactly.
    activity = qp.A @ x
    assert np.max(np.abs(activity[reduced.defining])) <= 1e-9 * max(1.0, float(np.max(np.abs(x))))
    # The stacked objective of the lifted point is the Toeplitz-Gram objective in the command.
    stacked_value = qp.objective(x) - qp.objective(reduced.lift(np.zeros_like(command)))
    reduced_value = 0.5 * command @ reduced._hessian @ command + reduced._linear @ command
    assert reduced_value == pytest.approx(stacked_value, rel=1e-9)
    # Any row of the stacked QP (limits, post-roll, end conditions) as a row on the command.
    candidates = np.flatnonzero(~reduced.defining)
    rows = rng.choice(candidates, size=60, replace=False)
    on_command = reduced.command_rows(rows) @ command
    assert np.max(np.abs(on_command - activity[rows])) <= 1e-9 * max(1.0, float(np.max(np.abs(activity[rows]))))


def test_the_reduced_optimum_is_the_stacked_qps_and_clarabel_agrees():
    problem, uncertainty = _case(*CASES["paper"])
    _, reduced, qp = _reduced(problem, uncertainty)
    solved = reduced.solve(lambda _line: None)
    assert solved is not None
    result, working = solved
    checked = residuals(qp, result)  # primal feasibility and stationarity of the stacked QP itself
    assert accurate(checked), checked
    assert checked["primal"] <= 1e-6 and checked["stationarity"] <= 1e-8
    assert working  # some limit binds at x 0.3
    # Complementarity: a multiplier only where its row is at its bound, of the bound's sign.
    activity = qp.A @ result.x
    big = 1e-6 * float(np.max(np.abs(result.y[~reduced.defining])))
    rows = np.flatnonzero(~reduced.defining & (qp.l < qp.u) & (np.abs(result.y) > big))
    at_upper = np.abs(activity[rows] - qp.u[rows]) <= 1e-6
    at_lower = np.abs(activity[rows] - qp.l[rows]) <= 1e-6
    assert np.all(np.where(result.y[rows] > 0, at_upper, at_lower))
    clarabel = solve_qp(qp, solver="clarabel")
    assert accurate(residuals(qp, clarabel))
    ours, theirs = qp.objective(result.x), qp.objective(clarabel.x)
    assert ours == pytest.approx(theirs, rel=1e-3)
    # Weak duality at our KKT point: no point does better than ours by more than its own
    # violations weighted by our multipliers; Clarabel's point (feasible to ~1e-6) is below ours
    # by what its violations buy.
    theirs_activity = qp.A @ clarabel.x
    violation = np.maximum(np.maximum(theirs_activity - qp.u, qp.l - theirs_activity), 0.0)
    assert ours - theirs <= float(np.abs(result.y) @ violation) + 1e-9
    n = reduced.n_inputs
    # The same command (the objective is flat in the quiet tail, where the two differ most).
    assert np.linalg.norm(result.x[:n] - clarabel.x[:n]) <= 5e-2 * np.linalg.norm(result.x[:n])


def test_the_dual_interior_point_on_a_degenerate_bound_qp_against_clarabel():
    rng = np.random.default_rng(5)
    rows = rng.standard_normal((30, 12))
    rows = np.vstack([rows, rows[:6] * 1.5])  # repeated rows: the degenerate case of near-parallel scenario rows
    point = rng.standard_normal(12)
    n_free = 4
    bounds = rows @ point + np.concatenate([np.zeros(n_free), rng.uniform(0.0, 0.5, rows.shape[0] - n_free)])
    f = rng.standard_normal(12) * 3.0
    kernel, linear = rows @ rows.T, rows @ f + bounds
    lam, _ = _dual_qp(kernel, linear, n_free)
    gradient = kernel @ lam + linear
    assert np.max(np.abs(gradient[:n_free])) <= 1e-8
    assert np.all(lam[n_free:] >= 0) and np.all(gradient[n_free:] >= -1e-8)
    assert np.max(np.abs(lam[n_free:] * gradient[n_free:])) <= 1e-8
    # The primal it gives: v = -(f + M' lam) is the projection solved by Clarabel.
    v = -(f + rows.T @ lam)
    import scipy.sparse as sp

    a = sp.csc_array(rows)
    lower = np.concatenate([bounds[:n_free], np.full(rows.shape[0] - n_free, -np.inf)])
    qp = QuadraticProgram(P=sp.csc_array(sp.eye(12)), q=f, A=a, l=lower, u=bounds)
    clarabel = solve_qp(qp, solver="clarabel")
    assert np.max(np.abs(v - clarabel.x)) <= 1e-6


def test_design_command_takes_the_command_alone_and_matches_the_stacked_solve():
    problem, uncertainty = _case(*CASES["paper"])
    fast = design_command(problem, uncertainty=uncertainty)
    stacked = design_command(problem, uncertainty=uncertainty, solver="clarabel")
    assert fast.verified, fast.message
    assert stacked.verified, stacked.message
    assert fast.tries[0].solver == "reduced" and fast.tries[0].confirmed
    assert all(entry.solver == "clarabel" for entry in stacked.tries)
    # Not the same QP: each path adds the inter-sample rows its own solutions need.
    assert fast.objective == pytest.approx(stacked.objective, rel=2e-2)
    for key in ("x1", "x2", "x3"):  # the displacements the design tracks best
        assert fast.nrms[key] == pytest.approx(stacked.nrms[key], abs=1e-2), key
    # The worst scenario's peaks stay within capacity on the independent verification.
    assert max(fast.utilization.values()) <= 1.0
    assert fast.scenarios is not None and fast.scenarios.count == 3


def test_the_worst_case_and_an_explicit_solver_keep_the_stacked_qp():
    paper, box = _case("yu2005_elcentro.toml", 3.0, 0.2, {"stiffness": [0.95, 1.05], "scenarios": 2, "seed": 1})
    design = design_command(paper, uncertainty=dataclasses.replace(box, robust="worst"))
    assert design.tries and all(entry.solver == "clarabel" for entry in design.tries)
    design = design_command(paper, uncertainty=box, solver="piqp")
    assert design.tries and all(entry.solver == "piqp" for entry in design.tries)


def test_two_shakers_robust_in_the_command_alone():
    problem, uncertainty = _case(*CASES["two shakers"])
    design = design_command(problem, uncertainty=uncertainty)
    assert design.verified, design.message
    assert design.tries[0].solver == "reduced" and design.tries[0].confirmed
    assert design.command.shape[1] == 2
    assert set(design.utilization) >= {"shaker1.stroke_m", "shaker2.stroke_m"}
    assert max(design.utilization.values()) <= 1.0


def test_a_long_record_keeps_the_stacked_qp():
    from lsss_opt.design.robust._design import DENSE_COLUMNS, _dense_fits

    paper = lsss_opt.load_problem(PROBLEMS / "yu2005_elcentro.toml")
    assert _dense_fits(paper, 0)  # 3,619 columns: the command alone
    steps = paper.ground_motion.n_samples
    long = dataclasses.replace(paper, ground_motion=paper.ground_motion.padded(1.01 * DENSE_COLUMNS * 0.01))
    assert long.ground_motion.n_samples > DENSE_COLUMNS > steps
    assert not _dense_fits(long, 0)
    two = lsss_opt.load_problem(PROBLEMS / "yu2005_two_shakers.toml")
    assert _dense_fits(two, 0) == (2 * two.ground_motion.n_samples <= DENSE_COLUMNS)
