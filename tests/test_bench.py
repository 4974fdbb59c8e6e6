"""The solver benchmark: instance names, the --quick run's CSV, the summary maths."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from lsss_opt.bench import COLUMNS, FAMILY, QUICK_INSTANCES, Run, build_instance, full_plan, parse_instance, summarize
from lsss_opt.bench._check import judge, model_check
from lsss_opt.bench._runner import _judge
from lsss_opt.design import DesignStatus, design_command
from lsss_opt.errors import InputError

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def test_instance_names_round_trip():
    instance = parse_instance("shear20-n5000-csi-binding")
    assert (instance.n_stories, instance.n_steps, instance.csi, instance.limits) == (20, 5000, True, "binding")
    assert parse_instance("paper-n3618-nocsi-loose").n_stories == 3
    weak = parse_instance("shear6-n2000-csi-weak-dt5ms")
    assert (weak.n_stories, weak.limits, weak.time_step) == (6, "weak", 0.005)
    for bad in ("shear-n100-csi-loose", "paper-n10-csi-loose", "paper-n1000-csi-tight", "paper-n1000-csi-weak-dt0ms"):
        with pytest.raises(InputError, match="--instances"):
            parse_instance(bad)


@pytest.mark.slow
def test_quick_run_writes_columns_and_verified_successes(tmp_path, capsys):
    # The command line's function in this process (a process's imports cheaper; every run is its own process).
    from lsss_opt.cli import main

    out = tmp_path / "bench"
    code = main(["bench", "--quick", "--out", str(out), "--solvers", "clarabel"])
    assert code == 0, capsys.readouterr().err
    with (out / "results.csv").open() as stream:
        reader = csv.DictReader(stream)
        assert tuple(reader.fieldnames) == COLUMNS
        rows = list(reader)
    assert {row["instance"] for row in rows} == set(QUICK_INSTANCES)
    assert any(row["success"] == "True" for row in rows)
    for row in rows:
        if row["success"] == "True":
            assert row["verified"] == "True" and row["status"] == "verified"
            assert float(row["max_violation"]) == 0.0
            assert abs(float(row["gap"])) <= 1e-4
    binding = next(row for row in rows if row["instance"] == "paper-n1000-csi-binding")
    assert len(binding["binding_limits"].split("+")) >= 2, binding["binding_limits"]
    assert "shifted geometric mean" in (out / "report.md").read_text()
    # The journal holds every run: a second call without --resume refuses before any work.
    capsys.readouterr()
    code = main(["bench", "--quick", "--out", str(out), "--solvers", "clarabel"])
    stderr = capsys.readouterr().err
    assert code == 2 and "--resume" in stderr and "Traceback" not in stderr


def test_shifted_geometric_mean_and_exponent():
    rows = [
        {"solver": "s", "profile": "default", "success": True, "solve_time_s": t, "n_steps": n,
         "instance": f"paper-n{n}-csi-loose"}
        for t, n in ((1.0, 1000), (4.0, 2000), (16.0, 4000))
    ] + [{"solver": "s", "profile": "default", "success": False, "solve_time_s": 0.5, "n_steps": 8000,
          "instance": "paper-n8000-csi-loose"}]  # fmt: skip
    (item,) = summarize(rows, shift=1.0, time_limit=100.0)
    expected = math.exp((math.log(2) + math.log(5) + math.log(17) + math.log(101)) / 4) - 1
    assert item["shifted_geometric_mean_s"] == pytest.approx(expected)
    assert item["success_rate"] == 0.75
    assert item["time_exponent"] == pytest.approx(2.0)


def test_full_plan_covers_the_family():
    runs = full_plan(["clarabel", "piqp", "scipy", "osqp", "dense"])
    stories = {parse_instance(name).n_stories for name in FAMILY}
    steps = {parse_instance(name).n_steps for name in FAMILY}
    # The fuzz family's kinds (issue 12): 1-12 stories, 5 and 20 ms steps, weak records.
    assert stories == {1, 3, 6, 10, 12, 20, 40} and min(steps) == 1000 and max(steps) == 100000
    assert {parse_instance(name).time_step for name in FAMILY} == {0.005, 0.01, 0.02}
    assert {parse_instance(name).limits for name in FAMILY} == {"loose", "binding", "weak"}
    default_clarabel = {run.instance for run in runs if run.solver == "clarabel" and run.profile == "default"}
    assert default_clarabel == set(FAMILY)
    assert {parse_instance(r.instance).n_steps for r in runs if r.solver == "dense"} == {1000, 3000, 6000}
    assert all(parse_instance(r.instance).limits == "loose" for r in runs if r.solver == "scipy")
    assert len({(r.instance, r.solver, r.profile) for r in runs}) == len(runs)


def test_reference_objective_ignores_points_that_bend_the_dynamics():
    """A looser point may undercut the optimum; it neither sets the reference nor passes."""
    rows = [
        {"instance": "i", "solver": "ipm", "profile": "default", "verified": True, "objective": 1.0,
         "primal_residual": 1e-12},
        {"instance": "i", "solver": "admm", "profile": "default", "verified": True, "objective": 0.999,
         "primal_residual": 1e-7},
        {"instance": "i", "solver": "admm", "profile": "low", "verified": True, "objective": 0.999,
         "primal_residual": 1e-7},
    ]  # fmt: skip
    ipm, admm, admm_low = _judge(rows)
    assert ipm["gap"] == 0.0 and ipm["success"]
    assert admm["gap"] == pytest.approx(-1e-3) and not admm["success"]
    assert admm_low["success"]  # within the low profile's 1e-2


@pytest.mark.slow
def test_binding_instance_binds_two_limits_and_csi_off_is_judged_on_its_own_model():
    problem = build_instance("paper-n1000-nocsi-binding", PROBLEMS)
    design = design_command(problem, solver="clarabel")
    verified, utilization = judge(problem, design)
    assert verified
    assert sorted(utilization.values())[-2] >= 0.97
    # The independent lsim of the perfect-actuation model agrees with the QP's own prediction at the samples.
    within, fine = model_check(problem, design)
    assert within
    for name, key, limit in (("stroke", "stroke_m", problem.shaker.stroke), ("force", "force_n", problem.shaker.force)):
        predicted = float(np.max(np.abs(design.predicted[name]))) / limit
        assert fine[key] == pytest.approx(predicted, abs=2e-3)
    # CSI off is judged on that model, not on the coupled plant (reported beside it as plant_verified).
    assert utilization == fine


def test_weak_record_on_a_tall_building_is_solved_not_almost():
    """A record the shaker can barely reproduce (20 stories, binding at x0.004) once left
    Clarabel at AlmostSolved: floor states are now scaled by their own response peaks."""
    problem = build_instance("shear20-n1000-csi-binding", PROBLEMS, scale_factor=0.004)
    design = design_command(problem, solver="clarabel")
    assert design.status is DesignStatus.VERIFIED and design.solver_status == "Solved"
    assert design.residuals["primal"] < 1e-8


def test_weak_instance_at_a_small_step_is_a_thousandth_of_the_loose_scale():
    from lsss_opt.bench._instances import instance_scale, loose_scale

    name = "shear6-n1000-csi-weak-dt5ms"
    scale = instance_scale(name, PROBLEMS)
    assert scale == pytest.approx(1e-3 * loose_scale("shear6-n1000-csi-loose-dt5ms", PROBLEMS), rel=1e-12)
    problem = build_instance(name, PROBLEMS, scale_factor=scale)
    assert problem.design.time_step == 0.005 and problem.ground_motion.n_samples == 1001
    design = design_command(problem)
    assert design.verified, design.message
    assert max(design.utilization.values()) < 1e-3


def test_run_rejects_unknown_instance_before_work():
    from lsss_opt.bench import run_benchmark

    with pytest.raises(InputError, match="--instances"):
        run_benchmark([Run("paper-n10-csi-loose", "clarabel")], problems_dir=PROBLEMS)


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["clarabel", "piqp"])
def test_forty_stories_with_loose_limits_solve(solver):
    """Stopping every mode of a 40-story building at the end stalled both interior-point
    solvers (NumericalError / primal infeasible); the design now ends with the shaker at rest."""
    # The record scale is given, not searched for (loose_scale's unconstrained design): the value the solver
    # benchmark found, benchmarks/results/solvers/instances.json. The asserts below would catch a wrong one.
    # 400 steps (the 1,000-step instance's scale): the end condition is what stalled the solvers, at any horizon.
    problem = build_instance("shear40-n400-csi-loose", PROBLEMS, scale_factor=1.8048526803923542e-04)
    design = design_command(problem, solver=solver)
    assert design.status is DesignStatus.VERIFIED
    assert max(design.utilization.values()) < 0.5  # loose: inactive limits
    assert design.command[-1] == 0.0
    assert design.verification.residual_motion["stroke_m"] < 1e-5
