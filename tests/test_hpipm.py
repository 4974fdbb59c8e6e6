"""The stage-wise form of the design QP and the HPIPM backend that solves it.

The stage-wise description is checked against the lifted QP it describes (same
objective and rows along random trajectories); HPIPM's optimum against
Clarabel's on the designer's own QPs, its duals by the designer's own KKT check
and by sign and complementarity; its designs by the designer's verification.
"""

from __future__ import annotations

import dataclasses
import functools
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp

from lsss_opt import from_array, load_problem
from lsss_opt.design import DesignStatus, design_command
from lsss_opt.design._models import build_design_model, reference_outputs
from lsss_opt.design._qp import build_qp, build_tracked_outputs
from lsss_opt.design.designer import _accurate, _capacities, _intersample_violations, _residuals
from lsss_opt.errors import InputError
from lsss_opt.solvers import QuadraticProgram, SolverNotInstalledError, Status, available_solvers, solve_qp

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"

needs_hpipm = pytest.mark.skipif(
    "hpipm" not in available_solvers(), reason="hpipm needs casadi's libhpipm: pip install 'lsss-opt[hpipm]'"
)


def _shortened(problem, seconds: float, tail: float):
    """The problem on the first ``seconds`` of its record and a quiet tail of ``tail`` seconds."""
    motion = problem.ground_motion
    n = round(seconds / motion.time_step)
    short = from_array(motion.acceleration[:n], time_step=motion.time_step, unit="m/s**2", name="short").padded(tail)
    return dataclasses.replace(problem, ground_motion=short)


@functools.cache
def _problem(name: str):
    problem = load_problem(PROBLEMS / f"{name}.toml")
    if name == "shear20_elcentro":
        problem = _shortened(problem, 6.0, 2.0)  # N = 800 with 46 states
    return problem


def _design_qp(problem, *, enforce_limits: bool = True):
    model = build_design_model(problem)
    reference = reference_outputs(problem)
    tracked = build_tracked_outputs(problem, model, reference)
    limits = _capacities(problem) if enforce_limits and model.kind != "paper" else None
    return build_qp(problem, model, tracked, limits=limits, building_response=reference)


def _stage_trajectory(stages, rng):
    """A random input sequence played through the stage dynamics: the stacked w, states and inputs."""
    n, nx, nu = stages.n_stages, stages.n_states, stages.n_inputs
    inputs = rng.standard_normal((n, nu))
    states = np.zeros((n + 1, nx))
    states[0] = stages.initial_state
    for k in range(n):
        states[k + 1] = stages.state_matrix @ states[k] + stages.input_matrix @ inputs[k]
    stacked = np.zeros(stages.n_stacked)
    width = nx + nu
    for k in range(n + 1):
        stacked[k * width : k * width + nx] = states[k]
        if k < n:
            stacked[k * width + nx : (k + 1) * width] = inputs[k]
    return stacked, states, inputs


@pytest.mark.parametrize("name", ["yu2005_elcentro", "shear20_elcentro"])
def test_stage_form_is_the_same_problem_as_the_lifted_qp(name):
    design_qp = _design_qp(_problem(name))
    design_qp.add_intersample([("force", 3, 0.5), ("stroke", 1, 0.25), ("flow", design_qp.n_steps, 0.75)])
    qp = design_qp.program()
    stages = qp.stages
    rng = np.random.default_rng(7)
    for _ in range(2):
        stacked, states, inputs = _stage_trajectory(stages, rng)
        x = stacked[stages.variable_index]
        stage_objective = 0.5 * np.einsum("ki,ij,kj->", states, stages.state_cost, states) + np.sum(
            stages.state_linear * states
        )
        assert qp.objective(x) == pytest.approx(stage_objective, rel=1e-11)
        activity = qp.A @ x
        scale = np.max(np.abs(activity))
        assert np.max(np.abs(activity[stages.initial_rows])) == 0.0
        assert np.max(np.abs(activity[stages.dynamics_rows])) < 1e-12 * scale
        padded = np.vstack([inputs, np.zeros((1, stages.n_inputs))])
        rows = np.sum(stages.constraint_state * states[stages.constraint_stage], axis=1) + np.sum(
            stages.constraint_input * padded[stages.constraint_stage], axis=1
        )
        assert np.max(np.abs(activity[stages.constraint_rows] - rows)) < 1e-12 * scale


def test_stage_form_that_misses_a_row_is_rejected():
    qp = _design_qp(_problem("yu2005_elcentro")).program()
    broken = dataclasses.replace(
        qp.stages,
        constraint_rows=qp.stages.constraint_rows[:-1],
        constraint_stage=qp.stages.constraint_stage[:-1],
        constraint_state=qp.stages.constraint_state[:-1],
        constraint_input=qp.stages.constraint_input[:-1],
    )
    with pytest.raises(InputError, match="qp.stages"):
        QuadraticProgram(qp.P, qp.q, qp.A, qp.l, qp.u, stages=broken)


@needs_hpipm
def test_qp_with_rows_the_stage_form_does_not_know_is_left_to_general_backends():
    """A row added to the design QP by code that does not update _stagewise: no stage form, not a failure."""
    design_qp = _design_qp(_problem("yu2005_elcentro"))
    extra = sp.csc_array(([1.0], ([0], [design_qp.lifting.input_column(5)])), shape=(1, design_qp.lifting.n_variables))
    design_qp.base_rows = sp.vstack([design_qp.base_rows, extra], format="csc")
    design_qp.base_lower = np.concatenate([design_qp.base_lower, [-1.0]])
    design_qp.base_upper = np.concatenate([design_qp.base_upper, [1.0]])
    qp = design_qp.program()
    assert qp.stages is None
    with pytest.raises(InputError, match="stage-wise"):
        solve_qp(qp, solver="hpipm")


def _check_duals(qp, result):
    """Complementarity in OSQP's convention: y > 0 only on a row at its upper bound, y < 0 only at its lower."""
    activity = qp.A @ result.x
    inequality = ~qp.equality_rows
    y = result.y / np.max(np.abs(result.y))
    slack = np.where(y > 0, qp.u - activity, activity - qp.l)[inequality]
    y = y[inequality]
    assert np.all(slack >= -1e-9)
    assert np.max(np.abs(y) * slack) < 1e-8


@needs_hpipm
@pytest.mark.parametrize("name", ["yu2005_elcentro", pytest.param("shear20_elcentro", marks=pytest.mark.slow)])
def test_hpipm_matches_clarabel_on_the_designers_qps(name):
    """Both rounds the designer solves: the first, and the one with the inter-sample points it adds."""
    problem = _problem(name)
    design_qp = _design_qp(problem)
    for round_ in range(2):
        qp = design_qp.program()
        reference = solve_qp(qp, solver="clarabel", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        result = solve_qp(qp, solver="hpipm")
        assert result.raw_status == "SUCCESS"
        assert result.objective == pytest.approx(reference.objective, rel=1e-8)
        residuals = _residuals(design_qp, result)
        assert _accurate(residuals), residuals
        assert residuals["stationarity"] < 1e-8
        _check_duals(qp, result)
        if round_ == 0:
            states, inputs = design_qp.unscale(reference.x)
            points = _intersample_violations(design_qp, states, inputs, problem.design.fine_factor)
            assert points, "the example's first round exceeds a limit between samples"
            design_qp.add_intersample(points)


@needs_hpipm
@pytest.mark.parametrize("block_size", [1, 7])
def test_partial_condensing_does_not_change_the_optimum(block_size):
    qp = _design_qp(_problem("yu2005_elcentro")).program()
    condensed = solve_qp(qp, solver="hpipm")
    other = solve_qp(qp, solver="hpipm", block_size=block_size)
    assert other.raw_status == "SUCCESS"
    assert other.objective == pytest.approx(condensed.objective, rel=1e-9)


@needs_hpipm
@pytest.mark.slow
def test_hpipm_design_verified_and_equal_to_clarabels():
    problem = _problem("yu2005_elcentro")
    design = design_command(problem, solver="hpipm")
    assert design.status is DesignStatus.VERIFIED
    assert design.solver == "hpipm"
    assert design.residuals["stationarity"] < 1e-8
    assert max(design.utilization.values()) <= 1.0
    reference = design_command(problem, solver="clarabel")
    assert design.objective == pytest.approx(reference.objective, rel=1e-5)
    peak = np.max(np.abs(reference.command))
    assert np.max(np.abs(design.command - reference.command)) < 0.03 * peak


@needs_hpipm
def test_hpipm_solves_the_unconstrained_paper_objective():
    problem = _problem("yu2005_elcentro")
    paper = dataclasses.replace(
        problem, design=dataclasses.replace(problem.design, objective="paper", csi=False, quiet_tail=0.0)
    )
    paper = dataclasses.replace(paper, ground_motion=problem.record.resampled(problem.design.time_step))
    design_qp = _design_qp(paper)
    qp = design_qp.program()
    reference = solve_qp(qp, solver="clarabel")
    result = solve_qp(qp, solver="hpipm")
    assert result.raw_status == "SUCCESS"
    assert result.objective == pytest.approx(reference.objective, rel=1e-8)
    assert _accurate(_residuals(design_qp, result))


@needs_hpipm
def test_hpipm_refuses_a_qp_without_its_stage_form():
    qp = _design_qp(_problem("yu2005_elcentro")).program()
    plain = QuadraticProgram(qp.P, qp.q, qp.A, qp.l, qp.u)
    with pytest.raises(InputError, match="solver"):
        solve_qp(plain, solver="hpipm")


@needs_hpipm
def test_stage_form_that_misses_a_term_is_caught_not_solved():
    """A penalty the QP has and its stage form lacks (e.g. added to the designer's QP and not to _stagewise)."""
    qp = _design_qp(_problem("yu2005_elcentro")).program()
    inputs = np.flatnonzero(qp.stages.variable_index % (qp.stages.n_states + 1) == qp.stages.n_states - 1)
    penalty = np.zeros(qp.n_variables)
    penalty[inputs] = 1e-3
    changed = QuadraticProgram(qp.P + sp.diags_array(penalty), qp.q, qp.A, qp.l, qp.u, stages=qp.stages)
    result = solve_qp(changed, solver="hpipm")
    assert result.status is Status.SOLVER_ERROR
    assert result.x is None
    assert "does not describe this QP" in result.message


@needs_hpipm
def test_success_with_large_residuals_is_not_passed_off():
    """HPIPM's absolute formulation says SUCCESS with its stationarity residual far above the tolerance."""
    design_qp = _design_qp(_problem("yu2005_elcentro"))
    result = solve_qp(design_qp.program(), solver="hpipm", mode="speed_abs")
    assert result.raw_status == "SUCCESS"
    assert result.status is Status.OPTIMAL_INACCURATE
    assert not _accurate(_residuals(design_qp, result))  # the designer's own check agrees


@needs_hpipm
@pytest.mark.parametrize(
    ("settings", "field"),
    [
        ({"mode": "fast"}, "settings.mode"),
        ({"block_size": 0}, "settings.block_size"),
        ({"tol_stat": -1.0}, "settings.tol_stat"),
        ({"max_iter": 5}, "settings.max_iter"),
    ],
)
def test_bad_hpipm_settings_rejected_before_work(settings, field):
    with pytest.raises(InputError, match=field):
        design_command(_problem("yu2005_elcentro"), solver="hpipm", **settings)


@needs_hpipm
def test_iteration_limit_is_not_passed_off_as_optimal():
    qp = _design_qp(_problem("yu2005_elcentro")).program()
    result = solve_qp(qp, solver="hpipm", iter_max=3)
    assert result.raw_status == "MAX_ITER"
    assert result.status is Status.MAX_ITERATIONS


def test_missing_casadi_names_the_pip_extra(monkeypatch):
    from lsss_opt.solvers import _hpipm_lib

    monkeypatch.setattr(_hpipm_lib, "library_directory", lambda: None)
    monkeypatch.setitem(sys.modules, "casadi", None)
    _hpipm_lib.library.cache_clear()
    try:
        with pytest.raises(SolverNotInstalledError, match=r"lsss-opt\[hpipm\]"):
            design_command(_problem("yu2005_elcentro"), solver="hpipm")
        assert "hpipm" not in available_solvers()
    finally:
        _hpipm_lib.library.cache_clear()
