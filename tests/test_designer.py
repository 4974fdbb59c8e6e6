"""The command designer: the QP against the paper's least squares, the limits
against an independent frequency-domain playback, and every refusal."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest
import scipy.fft

from lsss_opt import PAPER_TABLE2, from_array, newmark_explicit, simulate, solve_dense, solve_sparse
from lsss_opt.csi import h_building, h_csi
from lsss_opt.design import DesignStatus, design_command
from lsss_opt.errors import InputError
from lsss_opt.solvers import SolverNotInstalledError, available_solvers

# Relative agreement with the direct least-squares solution, per backend.
PAPER_TOLERANCE = {"piqp": 2e-5, "cvxpy:PIQP": 2e-5, "osqp": 2e-3, "cvxpy:OSQP": 2e-2, "cvxpy:SCS": 5e-2}


def _with_design(problem, **changes):
    return dataclasses.replace(problem, design=dataclasses.replace(problem.design, **changes))


def _first_seconds(problem, seconds, tail=2.0):
    """The problem's record cut to its first ``seconds`` (El Centro's strongest are its first 6 s) and a
    ``tail`` of quiet [s]."""
    record = problem.record.resampled(problem.design.time_step)
    samples = record.acceleration[: round(seconds / record.time_step) + 1]
    motion = from_array(samples, time_step=record.time_step, unit="m/s**2", name=record.name).padded(tail)
    return dataclasses.replace(_with_design(problem, quiet_tail=tail), ground_motion=motion)


def _paper_objective(problem, n_samples=None):
    record = problem.record.resampled(problem.design.time_step)
    samples = record.acceleration if n_samples is None else record.acceleration[:n_samples]
    motion = from_array(samples, time_step=record.time_step, unit="m/s**2", name=record.name)
    paper = _with_design(problem, objective="paper", csi=False, quiet_tail=0.0)
    return dataclasses.replace(paper, ground_motion=motion)


def _least_squares(problem):
    building = problem.building
    dt = problem.design.time_step
    base = newmark_explicit(building, -building.mass @ np.ones(3), dt)
    top = newmark_explicit(building, [0.0, 0.0, -problem.shaker.moving_mass], dt)
    reference = simulate(base, np.concatenate([[0.0], problem.ground_motion.acceleration]))[1:]
    return top, reference


@pytest.fixture(scope="module")
def paper_design(paper_problem):
    return design_command(paper_problem)


@pytest.fixture(scope="module")
def unconstrained(paper_problem):
    return design_command(paper_problem, solver="scipy", enforce_limits=False)


@pytest.mark.parametrize("solver", [s for s in available_solvers() if s not in ("cvxpy:HIGHS",)])
def test_paper_objective_equals_least_squares(paper_problem, solver):
    problem = _paper_objective(paper_problem, 500)
    design = design_command(problem, solver=solver)
    top, reference = _least_squares(problem)
    dense = solve_dense(top, reference)
    sparse = solve_sparse(top, reference)
    assert np.linalg.norm(sparse.shaker_input - dense.shaker_input) < 1e-9 * np.linalg.norm(dense.shaker_input)
    # The QP's command is the stroke of the least-squares acceleration: compare the
    # force (m_s xdd_sa) it implies with the least-squares one.
    acceleration = design.predicted["force"][1:] / paper_problem.shaker.moving_mass
    tolerance = PAPER_TOLERANCE.get(solver, 1e-6)
    difference = np.linalg.norm(acceleration - dense.shaker_input) / np.linalg.norm(dense.shaker_input)
    assert difference < tolerance, solver


@pytest.mark.parametrize("segment", [1, 7])
def test_paper_objective_reproduces_table2_least_squares(paper_problem, segment):
    problem = _with_design(_paper_objective(paper_problem), segment=segment)
    design = design_command(problem)
    for floor in (1, 2, 3):
        assert design.nrms_predicted[f"x{floor}"] == pytest.approx(
            PAPER_TABLE2["least_squares"][f"x{floor}"], abs=0.005
        )
        assert design.nrms_predicted[f"a{floor}"] == pytest.approx(PAPER_TABLE2["least_squares"][f"a{floor}"], abs=0.06)
    # The paper's unconstrained command needs about twice the stroke the shaker has (NOTES.md).
    assert design.status is DesignStatus.LIMITS_EXCEEDED
    assert 1.7 < design.utilization["stroke_m"] < 2.4


def _frequency_domain_playback(problem, command):
    """x_sa, stroke and force from the closed-form H_CSI (Eq. 34) and H_B (Eq. 36),
    on a zero-padded DFT: independent of the state-space model and of lsim."""
    dt = problem.design.time_step
    n_fft = scipy.fft.next_fast_len(4 * command.size)
    frequencies = scipy.fft.rfftfreq(n_fft, dt)
    frequencies[0] = 1e-9  # H_CSI(0) = 1 and H_B(0) = 0: the limits are smooth
    spectrum = scipy.fft.rfft(command, n_fft)
    csi = h_csi(problem.building, problem.shaker, shaker_floor=3, frequencies=frequencies)
    building = h_building(problem.building, problem.shaker, shaker_floor=3, frequencies=frequencies)
    shaker = csi * spectrum
    s = 2j * np.pi * frequencies
    stroke = scipy.fft.irfft((1 - building) * shaker, n_fft)
    force = scipy.fft.irfft(problem.shaker.moving_mass * s**2 * shaker, n_fft)
    return stroke, force


def test_paper_example_verified_within_every_limit(paper_problem, paper_design):
    design = paper_design
    assert design.status is DesignStatus.VERIFIED, design.message
    assert design.peaks["stroke_m"] <= 0.381 * (1 + 1e-6)
    assert design.peaks["force_n"] <= 66750 * (1 + 1e-6)
    assert design.peaks["flow_m3_s"] <= 340.7 / 60000 * (1 + 1e-4)
    assert design.verification.fine_time_step == pytest.approx(paper_problem.design.time_step / 4)
    # Independent playback through Eq. 34: the same stroke and force, within the limits.
    stroke, force = _frequency_domain_playback(paper_problem, design.command)
    assert np.max(np.abs(stroke)) <= 0.381 * 1.005
    assert np.max(np.abs(force)) <= 66750 * 1.005
    n = design.command.size
    assert np.max(np.abs(stroke[:n] - design.verification.stroke)) < 5e-3 * 0.381


def test_paper_example_starts_and_ends_at_rest(paper_design):
    design = paper_design
    assert design.command[0] == 0.0
    assert design.command[-1] == 0.0
    assert abs(design.verification.stroke[-1]) < 1e-6
    assert design.verification.residual_motion["stroke_m"] < 1e-6
    # The moving mass is centred and still on its floor; the floor itself keeps the small free
    # vibration the base-excitation response also has after the record (about 1e-5 m/s here).
    assert design.verification.residual_motion["velocity_m_s"] < 1e-4


def test_limits_cost_little_fidelity(paper_design, unconstrained):
    # The unconstrained optimum of the same objective needs about twice the stroke ...
    assert unconstrained.status is DesignStatus.LIMITS_EXCEEDED
    assert 1.7 < unconstrained.utilization["stroke_m"] < 2.6
    # ... and the verified command stays within 0.01 of its displacement errors.
    for floor in (1, 2, 3):
        assert paper_design.nrms[f"x{floor}"] - unconstrained.nrms[f"x{floor}"] < 0.01
    assert any(interval.limit == "stroke_m" for interval in paper_design.active)


def test_design_model_prediction_matches_the_verification(paper_design):
    # The QP's first-order hold and lsim's linear interpolation are both exact.
    assert np.max(np.abs(paper_design.predicted["stroke"] - paper_design.verification.stroke)) < 1e-8
    for key in paper_design.nrms:
        assert paper_design.nrms[key] == pytest.approx(paper_design.nrms_predicted[key], abs=1e-6)


@pytest.mark.slow
@pytest.mark.parametrize("scale", [2.0, 8.0 / 3.0])  # 0.3 and 0.4 of El Centro
def test_binding_limits_still_verified_between_samples(paper_problem, scale):
    design = design_command(_first_seconds(paper_problem, 8.0).scaled(scale))  # the record's strongest 8 s
    assert design.status is DesignStatus.VERIFIED, design.message
    assert all(value <= 1 + 1e-6 for value in design.utilization.values())
    # At these scales the stroke and the flow bind, each at its design limit: 1 - margin for the stroke, and
    # for the flow at 0.4 of El Centro lower, where the sensitivity table finds a plausible plant (a 2 ms valve
    # delay, ...) over the flow capacity (issue 23). (Before the default smoothing term the force bound too,
    # but only through the high-frequency start it no longer plays: issue 12.)
    assert design.utilization["stroke_m"] > 0.97
    flow_limit = design.design_limits["flow_m3_s"] / design.limits["flow_m3_s"]
    assert 0.9 < flow_limit <= 0.98 + 1e-9 and design.utilization["flow_m3_s"] > flow_limit - 0.01
    assert {"stroke_m", "flow_m3_s"} <= {interval.limit for interval in design.active}
    assert design.sensitivity.within


@pytest.mark.slow
def test_tiny_stroke_is_a_plain_answer_not_a_crash(paper_problem):
    shaker = paper_problem.shaker.with_values(stroke=0.001)
    design = design_command(dataclasses.replace(_first_seconds(paper_problem, 6.0), shaker=shaker))
    assert design.status is DesignStatus.VERIFIED
    assert design.peaks["stroke_m"] <= 0.001 * (1 + 1e-6)
    assert design.nrms["x3"] > 0.7  # little of the earthquake fits in 1 mm


@pytest.mark.slow
def test_segment_length_does_not_change_the_optimum(paper_problem):
    short = _with_design(paper_problem, segment=1, quiet_tail=2.0)
    long = _with_design(paper_problem, segment=9, quiet_tail=2.0)
    a = design_command(short, enforce_limits=False, solver="scipy")
    b = design_command(long, enforce_limits=False, solver="scipy")
    assert np.max(np.abs(a.command - b.command)) < 1e-7 * np.max(np.abs(a.command))


@pytest.mark.parametrize(("solver", "settings"), [("clarabel", {"max_iter": 3}), ("osqp", {"max_iter": 20})])
def test_unfinished_solve_is_never_passed_off(paper_problem, solver, settings):
    design = design_command(_first_seconds(paper_problem, 6.0), solver=solver, **settings)
    assert design.status in (DesignStatus.SOLVER_FAILED, DesignStatus.INACCURATE)
    assert not design.verified
    assert design.command.size == 0
    assert solver in design.message


def test_unknown_solver_and_setting_rejected_before_work(paper_problem):
    with pytest.raises(InputError, match="solver") as info:
        design_command(paper_problem, solver="gurobi-ish")
    assert "clarabel" in str(info.value)
    with pytest.raises(InputError, match="settings.tolerance_of_doom"):
        design_command(paper_problem, tolerance_of_doom=1.0)


def test_missing_solver_names_the_pip_extra(paper_problem, monkeypatch):
    monkeypatch.setitem(sys.modules, "piqp", None)
    with pytest.raises(SolverNotInstalledError, match="pip install"):
        design_command(paper_problem, solver="piqp")


@pytest.mark.parametrize(
    ("key", "value", "field"),
    [
        ("stroke", "0 m", "shaker.stroke"),
        ("force", "-1 kN", "shaker.force"),
        ("flow", "inf gpm", "shaker.flow"),
        ("flow", "nan gpm", "shaker.flow"),
    ],
)
def test_bad_limits_rejected(key, value, field):
    from lsss_opt import Shaker

    with pytest.raises(InputError, match=field):
        Shaker.from_mapping({"preset": "nees-ucla", key: value})


@pytest.mark.parametrize("margin", [-0.1, 1.0, 1.5])
def test_margin_outside_unit_interval_rejected(margin):
    from pathlib import Path

    from lsss_opt.problem import problem_from_mapping

    data = {
        "building": {"model": "shear", "story_masses": [1.0], "mass_unit": "t", "story_stiffnesses": [1.0],
                     "stiffness_unit": "MN/m", "damping": 0.05},
        "ground_motion": {"file": "data/elcentro_1940_ns_g_dt0.02.txt", "format": "two-column", "unit": "g"},
        "shaker": {"preset": "nees-ucla"},
        "design": {"time_step": "0.01 s", "margin": margin},
    }  # fmt: skip
    with pytest.raises(InputError, match="design.margin"):
        problem_from_mapping(data, base_dir=Path(__file__).resolve().parents[1] / "problems")


def test_acceleration_weights_trade_displacement_for_acceleration(paper_problem, unconstrained):
    from lsss_opt.problem import TrackingWeights

    weights = TrackingWeights(displacement=(0.0,) * 3, velocity=(0.0,) * 3, acceleration=(1.0,) * 3, drift=(0.0,) * 3)
    # Without the smoothness term, which the objective would otherwise include.
    problem = _with_design(paper_problem, weights=weights, smoothing=0.0)
    design = design_command(problem, solver="scipy", enforce_limits=False)

    def squares(result, kind):
        return sum(result.nrms[f"{kind}{i}"] ** 2 for i in (1, 2, 3))

    # The objective is the sum of squared normalised errors of what is weighted.
    assert design.objective == pytest.approx(squares(design, "a"), rel=1e-3)
    assert squares(design, "a") < squares(unconstrained, "a") - 1e-4
    assert squares(design, "x") > squares(unconstrained, "x") + 1e-3


def test_design_that_ignores_csi_is_checked_against_the_coupled_model(paper_problem):
    design = design_command(_with_design(paper_problem, csi=False))
    assert design.model == "perfect"
    # Designed for perfect actuation, played through the real (coupled) shaker: the
    # verification, not the design model, decides.
    assert design.nrms["x3"] > design.nrms_predicted["x3"] + 0.02
    assert design.status in (DesignStatus.VERIFIED, DesignStatus.LIMITS_EXCEEDED)
    if design.status is DesignStatus.LIMITS_EXCEEDED:
        assert max(design.utilization.values()) > 1.0


@pytest.mark.slow
def test_fast_first_try_falls_back_to_solver_defaults(paper_problem, monkeypatch):
    # A first try that cannot be confirmed (here: stopped after 2 iterations) is
    # solved again with the solver's own defaults, never returned as it is.
    import lsss_opt.design._solve as solve
    import lsss_opt.design.designer as designer

    monkeypatch.setattr(solve, "DEFAULT_CHAIN", ["clarabel", "piqp", "osqp"])
    monkeypatch.setitem(designer._FAST_SETTINGS, "clarabel", {"max_iter": 2})
    lines: list[str] = []
    design = design_command(_first_seconds(paper_problem, 6.0), progress=lines.append)
    assert design.status is DesignStatus.VERIFIED
    assert any("solving again with its defaults" in line for line in lines)
    assert design.solver_settings.get("max_iter") != 2


@pytest.mark.slow
def test_warm_start_from_another_scale_saves_osqp_iterations(paper_problem):
    # One QP a design (max_refinements=0): the inter-sample points each design would search for over several
    # rounds (about 220,000 OSQP iterations for the cold design at x2.2) are not what a warm start is about.
    short = _with_design(paper_problem, quiet_tail=1.0, max_refinements=0)
    motion = from_array(short.ground_motion.acceleration[:400], time_step=0.01, unit="m/s**2")
    short = dataclasses.replace(short, ground_motion=motion)
    first = design_command(short.scaled(2.0), solver="osqp")
    cold = design_command(short.scaled(2.1), solver="osqp")
    warm = design_command(short.scaled(2.1), solver="osqp", warm_start=first.solution)
    assert cold.solver_status == warm.solver_status == "solved"
    assert cold.status is warm.status
    # From x2.0 to x2.1, both over the limits (the QP's bounds bind), the warm start saves 60 % of the cold
    # solve (13,100 against 33,100 iterations; OSQP is deterministic). (x2.0 to x2.2, 44,025 against 58,000,
    # took twice the time; at x1.0 to x1.1 no limit binds, a warm start there proves less.)
    assert warm.iterations < 0.8 * cold.iterations
    assert np.max(np.abs(warm.command - cold.command)) < 1e-3 * np.max(np.abs(cold.command))


def test_tries_respect_the_users_settings():
    import lsss_opt.design.designer as designer

    assert designer._attempts("osqp", {}) == [{}]
    assert designer._attempts("piqp", {}) == [{"preconditioner_scale_cost": True}, {}]
    assert designer._attempts("clarabel", {}) == [
        {"iterative_refinement_enable": False},
        {},
        {"static_regularization_constant": 1e-7},
    ]
    # A setting the user chose is never overridden by a try of ours.
    chosen = {"static_regularization_constant": 1e-8, "iterative_refinement_enable": True}
    assert designer._attempts("clarabel", chosen) == [{}]


@pytest.mark.slow
def test_piqp_first_try_scales_the_cost_where_its_defaults_stall():
    """A 10-story building with CSI off: PIQP's defaults stopped at 250 iterations
    before the QP was solved at unit record amplitude; scaling the cost too (the
    designer's first try for PIQP) solves it in a few, and now its defaults do too."""
    pytest.importorskip("piqp")
    from pathlib import Path

    from lsss_opt.bench import build_instance

    problem = build_instance("shear10-n1000-nocsi-loose", Path(__file__).resolve().parents[1] / "problems")
    lines: list[str] = []
    design = design_command(problem, solver="piqp", progress=lines.append)
    assert design.solver_status == "PIQP_SOLVED" and not any("not confirmed" in line for line in lines)
    assert design.residuals["primal"] < 1e-6
    defaults = design_command(problem, solver="piqp", preconditioner_scale_cost=False)
    assert defaults.verified
    assert np.max(np.abs(defaults.command - design.command)) < 1e-4 * np.max(np.abs(design.command))


@pytest.mark.slow
def test_forty_story_building_with_binding_limits_verified_by_clarabel():
    from pathlib import Path

    from lsss_opt.bench import build_instance

    # The scale at which two limits bind is given, not searched for (binding_scale runs up to six 40-story designs):
    # found once by lsss_opt.bench binding_scale on the smooth default design (issue 12; the solver benchmark's
    # instances.json value, 0.03125, predates it: there only the sawtooth start's force bound). The assert on two
    # binding limits checks it. 400 steps (El Centro's strongest first 3.6 s, then 0.4 s quiet) rather than the
    # family's 1,000: the same 40-story QP structure at a third of the solve time, and here all three limits bind.
    problems = Path(__file__).resolve().parents[1] / "problems"
    problem = build_instance("shear40-n400-csi-binding", problems, scale_factor=0.12336331150657419)
    # The solve is what this checks: the design limits at 1 - margin, not lowered by the plausible-plant margin
    # (issue 23; here its table projects force 1.11 on a plausible plant, and two more Clarabel designs would
    # follow: tests/test_design_claims.py tests that margin).
    problem = _with_design(problem, plausible_margin=False)
    design = design_command(problem, solver="clarabel")
    assert design.status is DesignStatus.VERIFIED
    assert sorted(design.utilization.values())[-2] >= 0.97  # two limits bind
