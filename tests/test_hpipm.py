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
from lsss_opt.bench import fuzz_case
from lsss_opt.design import DEFAULT_CHAIN, DesignStatus, design_command
from lsss_opt.design._setup import intersample_violations as _intersample_violations
from lsss_opt.design._solve import Chain, accurate, residuals
from lsss_opt.errors import InputError
from lsss_opt.solvers import QuadraticProgram, SolverNotInstalledError, Status, available_solvers, solve_qp

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"

needs_hpipm = pytest.mark.skipif(
    "hpipm" not in available_solvers(), reason="no HPIPM build loads here: pip install 'lsss-opt[hpipm]'"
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


def _with_design(problem, **changes):
    return dataclasses.replace(problem, design=dataclasses.replace(problem.design, **changes))


#: Clarabel at tight tolerances: its defaults stop 3e-5 short of the optimum in relative objective here.
TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


class _Built(Exception):
    pass


def _design_qp(problem, *, enforce_limits: bool = True):
    """The DesignQP ``design_command`` builds (unit record amplitude, smoothing, post-roll and rate rows),
    captured before its first solve."""

    def stop(self, design_qp, *args, **kwargs):
        raise _Built(design_qp)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Chain, "solve_round", stop)
        with pytest.raises(_Built) as built:
            design_command(problem, solver="clarabel", enforce_limits=enforce_limits)
    return built.value.args[0]


def _rate_limited(problem):
    """The problem with a command-rate bound of 0.25 m/s, which binds (the rate rows reach their bound)."""
    return _with_design(problem, command_rate_limit=0.25)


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


@pytest.mark.parametrize("name", ["yu2005_elcentro", "shear20_elcentro", "rate"])
def test_stage_form_is_the_same_problem_as_the_lifted_qp(name):
    """Every term and row of the designer's QP: tracking, regularisation, the second difference's smoothing
    penalty (state carrying the previous command, the held end in Q_N), terminal rows, limits over 1..N and
    the post-roll, rate rows, inter-sample rows within the horizon and in the post-roll."""
    problem = _rate_limited(_problem("yu2005_elcentro")) if name == "rate" else _problem(name)
    design_qp = _design_qp(problem)
    n = design_qp.n_steps
    assert design_qp.post_steps > 0
    design_qp.add_intersample(
        [("force", 3, 0.5), ("stroke", 1, 0.25), ("flow", n, 0.75), ("force", n + 1, 0.5), ("stroke", n + 7, 0.3)]
    )
    qp = design_qp.program()
    stages = qp.stages
    assert stages is not None
    assert stages.n_states == design_qp.model.system.n_states + 2  # [z_k; u_{k-1}; u_k]
    assert np.any(stages.cross_cost != 0) and np.any(stages.final_cost != stages.state_cost)
    if name == "rate":
        assert np.any(stages.constraint_input[stages.constraint_stage < n] != 0)
    rng = np.random.default_rng(7)
    for _ in range(2):
        stacked, states, inputs = _stage_trajectory(stages, rng)
        x = stacked[stages.variable_index]
        stage_objective = (
            0.5 * np.einsum("ki,ij,kj->", states[:-1], stages.state_cost, states[:-1])
            + 0.5 * states[-1] @ stages.final_cost @ states[-1]
            + np.sum(stages.state_linear * states)
            + 0.5 * np.einsum("ki,ij,kj->", inputs, stages.input_cost, inputs)
            + np.sum((inputs @ stages.cross_cost) * states[:-1])
        )
        assert qp.objective(x) == pytest.approx(stage_objective, rel=1e-11)
        activity = qp.A @ x
        scale = np.max(np.abs(activity))
        assert np.max(np.abs(activity[stages.initial_rows[stages.initial_rows >= 0]])) == 0.0
        assert np.max(np.abs(activity[stages.dynamics_rows])) < 1e-12 * scale
        padded = np.vstack([inputs, np.zeros((1, stages.n_inputs))])
        rows = np.sum(stages.constraint_state * states[stages.constraint_stage], axis=1) + np.sum(
            stages.constraint_input * padded[stages.constraint_stage], axis=1
        )
        assert np.max(np.abs(activity[stages.constraint_rows] - rows)) < 1e-12 * scale


def _iteration_qp(problem, *, step=1e-4, smooth=100.0, rough=100.0, design_smoothing=True, seed=3):
    """The update QP of an iteration (``iterate_command``'s terms) at a random smooth previous command, with
    random carried errors in the limit rows; the iteration's default weights unless given."""
    from lsss_opt.design._qp import build_qp, build_tracked_outputs
    from lsss_opt.model import build_design_model, reference_outputs

    model = build_design_model(problem)
    reference = reference_outputs(problem)
    n = reference.shape[0]
    rng = np.random.default_rng(seed)
    smooth_noise = np.convolve(rng.standard_normal(n + 40), np.hanning(41) / 20.0, mode="valid")
    previous = 0.2 * problem.shaker.stroke * smooth_noise * np.sin(np.pi * np.arange(n) / (n - 1))
    capacities = {"stroke": problem.shaker.stroke, "force": problem.shaker.force, "flow": problem.shaker.flow}
    offsets = {name: 0.05 * value * rng.standard_normal(n - 1) for name, value in capacities.items()}
    return build_qp(
        problem,
        model,
        build_tracked_outputs(problem, model, reference),
        limits=capacities,
        building_response=reference,
        post_steps=50,
        smoothing_scale=10.0 if design_smoothing else None,
        limit_offsets=offsets,
        change_penalty=step,
        change_smoothing=smooth,
        previous_input=previous,
        roughness=rough,
    )


@pytest.mark.parametrize(
    ("weights", "history", "leading"),
    [
        ({}, 3, 3),  # the iteration's defaults: u_{k-3..k-1} carried, stages 0..2 without the fourth difference
        ({"smooth": 0.0, "rough": 0.0}, 1, 0),  # the step penalty alone: no stage differs
        ({"step": 0.0, "rough": 0.0}, 1, 1),  # the change's second difference: none at stage 0
        ({"step": 0.0, "smooth": 0.0}, 3, 3),
        ({"rough": 0.0, "design_smoothing": False}, 1, 1),  # u_{k-1} carried for the change's smoothing alone
    ],
)
def test_stage_form_of_an_iteration_qp_is_the_same_problem(weights, history, leading):
    """The iteration's step penalty, the second difference of the change and the command's fourth difference
    (with the previous command's linear terms) in the stage form: objectives equal along random trajectories
    (the early stages' differences that would reach before the start are left out, as in the QP)."""
    design_qp = _iteration_qp(_problem("yu2005_elcentro"), **weights)
    n = design_qp.n_steps
    design_qp.add_intersample([("force", 3, 0.5), ("stroke", n, 0.75), ("flow", n + 2, 0.5)])
    qp = design_qp.program()
    stages = qp.stages
    assert stages is not None
    assert stages.n_states == design_qp.model.system.n_states + 1 + history
    assert stages.n_leading == leading
    rng = np.random.default_rng(11)
    for _ in range(2):
        inputs = rng.standard_normal((n, 1))
        states, stacked = stages.trajectory(inputs)
        x = stacked[stages.variable_index]
        assert stages.objective(states, inputs) == pytest.approx(qp.objective(x), rel=1e-11)
        activity = qp.A @ x
        assert np.max(np.abs(activity[stages.dynamics_rows])) < 1e-12 * np.max(np.abs(activity))


def test_leading_costs_come_as_three_of_a_shape_or_not_at_all():
    stages = _iteration_qp(_shortened(_problem("yu2005_elcentro"), 1.0, 0.0)).program().stages
    nx, nu = stages.n_states, stages.n_inputs
    with pytest.raises(InputError, match="stages.leading_state_cost"):
        dataclasses.replace(stages, leading_input_cost=None)
    with pytest.raises(InputError, match="stages.leading_cross_cost"):
        dataclasses.replace(stages, leading_cross_cost=np.zeros((3, nx, nu)))
    with pytest.raises(InputError, match="stages.leading_state_cost"):
        m = stages.n_stages
        dataclasses.replace(
            stages,
            leading_state_cost=np.zeros((m, nx, nx)),
            leading_input_cost=np.zeros((m, nu, nu)),
            leading_cross_cost=np.zeros((m, nu, nx)),
        )


@needs_hpipm
@pytest.mark.parametrize("weights", [{}, {"rough": 0.0}])
def test_hpipm_solves_an_iteration_qp_as_clarabel_does(weights):
    """hpipm's optimum of the update QP (the limits bind at x 0.3 with the carried errors) is Clarabel's."""
    # The record's first 10 s (its strong motion, where the limits bind) and 2 s of quiet: 1,200 steps, not 3,619.
    design_qp = _iteration_qp(_shortened(_problem("yu2005_elcentro"), 10.0, 2.0).at_scale(0.3), **weights)
    qp = design_qp.program()
    staged = solve_qp(qp, solver="hpipm")
    tight = solve_qp(qp, solver="clarabel", **TIGHT)
    assert staged.status is Status.OPTIMAL and tight.status is Status.OPTIMAL, staged.message
    assert staged.objective == pytest.approx(tight.objective, rel=1e-6)
    assert accurate(residuals(qp, staged))
    activity = qp.A @ staged.x
    assert np.max(activity - qp.u) < 1e-7 and np.max(qp.l - activity) < 1e-7
    inequality = qp.l < qp.u
    on_bound = np.minimum(np.abs(activity - qp.u), np.abs(activity - qp.l))[inequality]
    assert np.count_nonzero(on_bound < 1e-7) > 0, "expected a limit that binds"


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


def _case(name: str):
    if name == "rate":  # on the record's first 10 s (the rate bound binds there) and 2 s of quiet
        return _rate_limited(_shortened(_problem("yu2005_elcentro"), 10.0, 2.0))
    if name.startswith("fuzz"):
        return fuzz_case(12, int(name[4:]), PROBLEMS).problem
    return _problem(name)


@needs_hpipm
@pytest.mark.parametrize(
    "name",
    [
        pytest.param("yu2005_elcentro", marks=pytest.mark.slow),  # 6-12 s here; "rate" is the same example, bounded
        "rate",
        "fuzz1",
        "fuzz4",
        pytest.param("shear20_elcentro", marks=pytest.mark.slow),
    ],
)
def test_hpipm_matches_clarabel_on_the_designers_qps(name):
    """The designer's first-round QP and the one with every inter-sample point Clarabel's answer exceeds."""
    problem = _case(name)
    design_qp = _design_qp(problem)
    for round_ in range(2):
        qp = design_qp.program()
        assert qp.stages is not None
        reference = solve_qp(qp, solver="clarabel", **TIGHT)
        if reference.status is not Status.OPTIMAL:  # fuzz1: InsufficientProgress at 1e-10, Solved at its defaults
            reference = solve_qp(qp, solver="clarabel")
        assert reference.status is Status.OPTIMAL
        result = solve_qp(qp, solver="hpipm")
        assert result.raw_status == "SUCCESS"
        assert result.objective == pytest.approx(reference.objective, rel=1e-8)
        checked = residuals(qp, result)
        assert accurate(checked), checked
        assert checked["stationarity"] < 1e-8
        _check_duals(qp, result)
        if round_ == 0:
            states, inputs = design_qp.extended(*design_qp.unscale(reference.x))
            points = _intersample_violations(design_qp, states, inputs, problem.design.fine_factor)
            if not points:
                break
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
    reference = design_command(problem, solver="clarabel", **TIGHT)
    assert design.objective == pytest.approx(reference.objective, rel=1e-6)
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
    assert accurate(residuals(qp, result))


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
    qp = _design_qp(_problem("yu2005_elcentro")).program()
    result = solve_qp(qp, solver="hpipm", mode="speed_abs")
    assert result.raw_status == "SUCCESS"
    assert result.status is Status.OPTIMAL_INACCURATE  # so the designer does not count it as confirmed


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

    monkeypatch.setattr(_hpipm_lib, "library_directory", lambda build="casadi": None)  # neither build installed
    monkeypatch.delenv(_hpipm_lib.ENV_VARIABLE, raising=False)
    monkeypatch.setitem(sys.modules, "casadi", None)
    _hpipm_lib._load.cache_clear()
    try:
        with pytest.raises(SolverNotInstalledError, match=r"lsss-opt\[hpipm\]"):
            design_command(_problem("yu2005_elcentro"), solver="hpipm")
        assert "hpipm" not in available_solvers()
    finally:
        _hpipm_lib._load.cache_clear()


# ----------------------------------------------------------------- hpipm first in the designer's chain
@needs_hpipm
def test_default_design_is_hpipms_and_verified():
    assert DEFAULT_CHAIN[0] == "hpipm"
    problem = _shortened(_problem("yu2005_elcentro"), 6.0, 2.0)
    design = design_command(problem)
    assert design.status is DesignStatus.VERIFIED, design.message
    assert design.solver == "hpipm" and design.solver_chain[0] == "hpipm"
    assert design.tries[0].solver == "hpipm" and design.tries[-1].confirmed
    assert max(design.utilization.values()) <= 1.0
    reference = design_command(problem, solver="clarabel", **TIGHT)
    assert design.objective == pytest.approx(reference.objective, rel=1e-6)


@needs_hpipm
@pytest.mark.parametrize("index", [1, 4])
def test_random_designs_by_hpipm_verified(index):
    design = design_command(fuzz_case(12, index, PROBLEMS).problem, solver="hpipm")
    assert design.status is DesignStatus.VERIFIED, design.message
    assert max(design.utilization.values()) <= 1.0


@needs_hpipm
def test_shear20_design_by_hpipm_verified():
    design = design_command(_problem("shear20_elcentro"), solver="hpipm")
    assert design.status is DesignStatus.VERIFIED, design.message
    assert design.residuals["stationarity"] < 1e-8
    assert max(design.utilization.values()) <= 1.0


@needs_hpipm
def test_chain_skips_hpipm_where_the_qp_has_no_stage_form(monkeypatch):
    from lsss_opt.design import _stagewise

    monkeypatch.setattr(_stagewise.StageForm, "structure", lambda self, design_qp: None)
    lines: list[str] = []
    design = design_command(_shortened(_problem("yu2005_elcentro"), 4.0, 2.0), progress=lines.append)
    assert design.verified, design.message
    assert design.solver == "clarabel"
    assert "hpipm" not in {t.solver for t in design.tries}
    assert any("hpipm skipped: the QP has no stage-wise form; trying clarabel" in line for line in lines)


@needs_hpipm
def test_chain_moves_on_when_hpipm_fails(monkeypatch):
    import lsss_opt.design._solve as solve

    real = solve.attempts
    monkeypatch.setattr(solve, "attempts", lambda name, s: [{"iter_max": 2}] if name == "hpipm" else real(name, s))
    design = design_command(_shortened(_problem("yu2005_elcentro"), 4.0, 2.0))
    assert design.verified, design.message
    assert design.tries[0].solver == "hpipm" and design.tries[0].raw_status == "MAX_ITER"
    assert not design.tries[0].confirmed
    assert design.solver == "clarabel"


def test_settings_without_a_solver_go_to_the_first_backend_that_takes_them():
    problem = _shortened(_problem("yu2005_elcentro"), 4.0, 2.0)
    design = design_command(problem, max_iter=3)  # Clarabel's name (hpipm's is iter_max)
    assert design.solver_chain == ("clarabel",)
    with pytest.raises(InputError, match="settings.tolerance_of_doom"):
        design_command(problem, tolerance_of_doom=1.0)


@needs_hpipm
def test_hpipm_without_condensing_rescues_what_partial_condensing_misses():
    """Fuzz problems 19, 40 and 90: with 16-step blocks HPIPM stops unconfirmed (MAX_ITER, or SUCCESS with a
    stationarity residual our check refuses); the rescue try without condensing is confirmed, before any other
    backend.

    Which problems do this is rounding-sensitive (40 does with one BLAS thread and not with two; 9 and 33 did
    with the step-by-step ``simulate``), so every candidate must end verified by hpipm and at least one must
    have needed the rescue."""
    import lsss_opt.design._solve as solve

    assert solve.attempts("hpipm", {}) == [{}, {"block_size": 1}]
    rescued = []
    for index in (19, 40, 90):
        design = design_command(fuzz_case(12, index, PROBLEMS).problem)
        assert design.verified, design.message
        assert design.solver == "hpipm", index
        first = design.tries[0]
        assert first.solver == "hpipm"
        if not first.confirmed:
            rescue = design.tries[1]
            assert (rescue.solver, rescue.settings, rescue.confirmed) == ("hpipm", {"block_size": 1}, True)
            rescued.append(index)
    assert rescued, "no candidate needed the rescue: pick others (benchmarks/fuzz_design.py lists the tries)"
