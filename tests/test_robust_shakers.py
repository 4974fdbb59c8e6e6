"""Issue 11, item 4: several shakers and a robust design together, through design_command and check_capacity.

Independent reference: every scenario's command is replayed here through that scenario's continuous coupled
model (its own scipy.signal state space, every shaker on its floor) on a grid 10x finer than the design step,
with the command linearly interpolated: not the designer's verification (12x, its own code) nor its QP.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as signal

import lsss_opt
from lsss_opt.csi import coupled_model
from lsss_opt.design import design_command, design_report
from lsss_opt.errors import InputError
from lsss_opt.problem import build_scenarios, parse_uncertainty

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
#: A small set: story stiffness +/-10 % and the oil's bulk modulus +/-25 % (every shaker alike), 2 scenarios.
BOX = {"stiffness": [0.9, 1.1], "bulk_modulus": [0.75, 1.25], "scenarios": 2, "seed": 1}


def _short(problem, seconds, tail=2.0):
    """The problem's record cut to its first ``seconds`` and a ``tail`` of quiet."""
    from lsss_opt import from_array

    record = problem.record.resampled(problem.design.time_step)
    samples = record.acceleration[: int(seconds / record.time_step) + 1]
    motion = from_array(samples, time_step=record.time_step, unit="m/s**2", name=record.name).padded(tail)
    return dataclasses.replace(
        problem, ground_motion=motion, design=dataclasses.replace(problem.design, quiet_tail=tail)
    )


@pytest.fixture(scope="module")
def two():
    return lsss_opt.load_problem(PROBLEMS / "yu2005_two_shakers.toml")


@pytest.fixture(scope="module")
def robust_two(two):
    problem = _short(two.at_scale(0.3), 6.0)
    return problem, design_command(problem, uncertainty=BOX)


def _replay(building, shakers, floors, command, time_step, *, fine=10, post_roll=2.0):
    """Each shaker's stroke, force and flow peaks [m, N, m^3/s] on the continuous model (scipy.signal)."""
    model = coupled_model(building, list(shakers), shaker_floor=list(floors))
    steps = command.shape[0] - 1 + int(np.ceil(post_roll / time_step))
    fine_time = np.arange(steps * fine + 1) * time_step / fine
    sample_time = np.arange(command.shape[0]) * time_step
    drive = np.column_stack([np.interp(fine_time, sample_time, column) for column in command.T])
    _, outputs, _ = signal.lsim(signal.StateSpace(model.a, model.b, model.c, model.d), drive, fine_time)
    return [
        {
            name: float(np.max(np.abs(outputs[:, model.output(f"{name}{i + 1}")])))
            for name in ("stroke", "force", "flow")
        }
        for i in range(len(shakers))
    ]


def test_scenarios_perturb_every_shaker_alike_and_keep_them_on_their_floors(two):
    from lsss_opt.design.robust._stacked import _scenario_problem

    box = parse_uncertainty(
        {"flow_gain": [0.9, 1.1], "moving_mass": [0.98, 1.02], "scenarios": "vertices"},
        building=two.building,
        shaker=two.shaker,
    )
    scenarios = build_scenarios(two.building, two.shakers, box, shaker_floor=two.shaker_floors)
    assert len(scenarios) == 5  # the nominal and 4 vertices: the set's dimension does not grow with the shakers
    assert scenarios[0].shakers == two.shakers
    for scenario in scenarios[1:]:
        assert len(scenario.shakers) == 2
        for own, nominal in zip(scenario.shakers, two.shakers, strict=True):
            assert own.flow_gain == pytest.approx(scenario.values["flow_gain"] * nominal.flow_gain)
            assert own.moving_mass == pytest.approx(scenario.values["moving_mass"] * nominal.moving_mass)
            assert own.stroke == nominal.stroke and own.force == nominal.force
        problem = _scenario_problem(two, scenario)
        assert problem.shakers == scenario.shakers and problem.shaker_floors == (2, 3)
    # The stability check plays every shaker on its floor: a 5 ms delay is unstable on the paper's building.
    delayed = parse_uncertainty({"delay": ["0 ms", "5 ms"]}, building=two.building, shaker=two.shaker)
    with pytest.raises(InputError, match="unstable") as error:
        build_scenarios(two.building, two.shakers, delayed, shaker_floor=two.shaker_floors)
    assert error.value.field == "design.uncertainty.delay"  # issue 25: the parameter, not the table


def test_bad_input_with_several_shakers_is_refused_before_any_work(two):
    with pytest.raises(InputError, match="unstable"):
        design_command(two, uncertainty={"delay": ["0 ms", "5 ms"]})
    with pytest.raises(InputError, match="GiB") as error:
        design_command(two, uncertainty={"stiffness": [0.9, 1.1], "scenarios": 100_000})
    assert error.value.field == "design.uncertainty.scenarios"
    with pytest.raises(InputError) as error:
        design_command(two, solver="osqp", uncertainty={"stiffness": [0.9, 1.1], "robust": "worst"})
    assert error.value.field == "solver"


def test_stacked_qp_shares_every_command_and_keeps_each_scenarios_shaker_limits(two):
    from lsss_opt.design._qp import build_qp, build_tracked_outputs
    from lsss_opt.design._setup import shaker_capacities as _capacities
    from lsss_opt.design.robust._stacked import StackedQP, _scenario_problem
    from lsss_opt.model import build_design_model, reference_outputs

    problem = _short(two.at_scale(0.3), 1.0, tail=0.5)
    box = parse_uncertainty(BOX, building=problem.building, shaker=problem.shaker)
    scenarios = build_scenarios(problem.building, problem.shakers, box, shaker_floor=problem.shaker_floors)
    capacities = _capacities(problem)
    assert set(capacities) == {f"{name}{i}" for name in ("stroke", "force", "flow") for i in (1, 2)}
    parts = []
    for scenario in scenarios:
        own = _scenario_problem(problem, scenario)
        model = build_design_model(own)
        reference = reference_outputs(own)
        tracked = build_tracked_outputs(own, model, reference)
        parts.append(build_qp(own, model, tracked, limits=capacities, building_response=reference))
    stacked = StackedQP(parts)
    n_steps = parts[0].n_steps
    assert stacked.n_inputs == 2 * (n_steps + 1)
    x = np.random.default_rng(3).standard_normal(stacked.n_variables)
    commands = []
    for index, part in enumerate(parts):
        assert set(part.design_limits) == set(capacities)  # every scenario holds both shakers' limits
        _, inputs = part.unscale(stacked.part(x, index))
        assert inputs.shape == (n_steps + 1, 2)
        commands.append(inputs)
    assert np.allclose(commands[0], commands[1], rtol=1e-12, atol=0)  # one pair of commands for every scenario
    states = [part.unscale(stacked.part(x, index))[0] for index, part in enumerate(parts)]
    assert not np.allclose(states[0], states[1])  # each scenario its own states
    rows, lower, upper, row_maps = stacked.rows()
    for index, part in enumerate(parts):
        own = part.program()
        kept = row_maps[index] >= 0
        # Each scenario's rows (its limits on both shakers among them) on its own variables, as its QP has them.
        assert np.allclose(rows[row_maps[index][kept]] @ x, (own.A @ stacked.part(x, index))[kept])
        assert np.array_equal(upper[row_maps[index][kept]], own.u[kept])
        assert np.array_equal(lower[row_maps[index][kept]], own.l[kept])


def test_robust_two_shakers_hold_every_limit_on_every_scenario_between_samples(robust_two):
    problem, design = robust_two
    assert design.verified, design.message
    assert design.command.shape == (problem.ground_motion.n_samples, 2)
    summary = design.scenarios
    assert summary.count == 2 and summary.outcomes[1].values["bulk_modulus"] != 1.0
    box = summary.uncertainty
    scenarios = build_scenarios(problem.building, problem.shakers, box, shaker_floor=problem.shaker_floors)
    for scenario, outcome in zip(scenarios, summary.outcomes, strict=True):
        assert outcome.within_limits
        replayed = _replay(scenario.building, scenario.shakers, problem.shaker_floors, design.command, 0.01)
        for index, (peaks, shaker) in enumerate(zip(replayed, scenario.shakers, strict=True)):
            tag = f"shaker{index + 1}."
            for name, capacity in (("stroke", shaker.stroke), ("force", shaker.force), ("flow", shaker.flow)):
                assert peaks[name] <= capacity * (1 + 1e-6), (scenario.label, tag, name)
                key = {"stroke": "stroke_m", "force": "force_n", "flow": "flow_m3_s"}[name]
                assert peaks[name] == pytest.approx(outcome.peaks[tag + key], rel=2e-3)
        # a limit binds: the command uses the shakers, it is not trivially small
        assert max(outcome.utilization.values()) > 0.9
    for key, value in design.utilization.items():
        assert value == pytest.approx(max(outcome.utilization[key] for outcome in summary.outcomes))
    assert design.nrms == summary.outcomes[0].nrms
    assert summary.outcomes[1].nrms["x3"] != summary.outcomes[0].nrms["x3"]


def test_design_json_keys_every_scenarios_utilisation_per_shaker(robust_two):
    problem, design = robust_two
    report = json.loads(json.dumps(design_report(design, problem)))
    assert set(report["utilization"]) == {"shaker1", "shaker2"}
    entries = report["scenarios"]["scenarios"]
    assert [entry["label"] for entry in entries] == ["nominal", "sample 1"]
    for entry, outcome in zip(entries, design.scenarios.outcomes, strict=True):
        assert set(entry["utilization"]) == {"shaker1", "shaker2"}
        for shaker in ("shaker1", "shaker2"):
            assert set(entry["utilization"][shaker]) == {"stroke_m", "force_n", "flow_m3_s"}
            assert entry["peaks"][shaker]["stroke_m"] == pytest.approx(outcome.peaks[f"{shaker}.stroke_m"])
    for shaker in ("shaker1", "shaker2"):
        for key, value in report["utilization"][shaker].items():
            assert value == pytest.approx(max(entry["utilization"][shaker][key] for entry in entries))


@pytest.mark.slow
def test_check_capacity_of_a_robust_two_shaker_problem_at_two_scales(two):
    problem = _short(two.at_scale(0.3), 6.0)
    box = parse_uncertainty(BOX, building=problem.building, shaker=problem.shaker)
    problem = dataclasses.replace(problem, design=dataclasses.replace(problem.design, uncertainty=box))
    report = lsss_opt.check_capacity(problem, scales=[0.15, 0.3])
    assert report.design is not None and report.design.scenarios is not None
    assert report.design.verified and all(outcome.within_limits for outcome in report.design.scenarios.outcomes)
    points = {point.scale: point for point in report.capacity_curve}
    assert set(points) == {0.15, 0.3}
    for point in points.values():
        assert point.status == "verified"
        assert set(point.utilization) == {
            f"shaker{i}.{k}" for i in (1, 2) for k in ("stroke_m", "force_n", "flow_m3_s")
        }
        assert max(point.utilization.values()) <= 1.0 + 1e-6
    # Half the record needs less of the shakers: below the design limits at x 0.15, on them at x 0.3.
    assert max(points[0.15].utilization.values()) < max(points[0.3].utilization.values())
    assert max(points[0.3].utilization.values()) == pytest.approx(1 - problem.design.margin, abs=2e-3)
    assert report.max_reproducible_scale == pytest.approx(0.3)


@pytest.mark.slow
def test_worst_case_with_two_shakers(two):
    problem = _short(two.at_scale(0.3), 6.0)
    mean = design_command(problem, uncertainty={"stiffness": [0.9, 1.1], "scenarios": 2, "seed": 1})
    worst = design_command(problem, uncertainty={"stiffness": [0.9, 1.1], "scenarios": 2, "seed": 1, "robust": "worst"})
    assert worst.verified, worst.message
    assert all(outcome.within_limits for outcome in worst.scenarios.outcomes)
    mean_objectives = [outcome.objective for outcome in mean.scenarios.outcomes]
    worst_objectives = [outcome.objective for outcome in worst.scenarios.outcomes]
    assert max(worst_objectives) <= max(mean_objectives) * (1 + 1e-4)
    assert np.mean(mean_objectives) <= np.mean(worst_objectives) * (1 + 1e-4)
    scenarios = build_scenarios(
        problem.building, problem.shakers, worst.scenarios.uncertainty, shaker_floor=problem.shaker_floors
    )
    for scenario in scenarios:
        replayed = _replay(scenario.building, scenario.shakers, problem.shaker_floors, worst.command, 0.01)
        for peaks, shaker in zip(replayed, scenario.shakers, strict=True):
            assert peaks["stroke"] <= shaker.stroke * (1 + 1e-6) and peaks["flow"] <= shaker.flow * (1 + 1e-6)
