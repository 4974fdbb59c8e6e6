"""Hysteretic stories: the table, the Bouc-Wen law, the package's integrator against solve_ivp and its
linearisation against finite differences."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lsss_opt import load_problem
from lsss_opt.building import Building
from lsss_opt.csi import coupled_model
from lsss_opt.discretize import play_foh
from lsss_opt.errors import InputError
from lsss_opt.ground_motion import load_record
from lsss_opt.hysteresis import parse_hysteresis, story_stiffnesses
from lsss_opt.nonlinear import (
    linearise_trajectory,
    nonlinear_building_model,
    nonlinear_coupled_model,
    play_nonlinear,
    play_reference,
)
from lsss_opt.shaker import Shaker

DATA = Path(__file__).resolve().parents[1] / "problems" / "data"


@pytest.fixture(scope="module")
def building() -> Building:
    return Building.from_shear([28e3, 26e3, 22e3], [42e6, 36e6, 28e6], 0.035)


@pytest.fixture(scope="module")
def ground() -> np.ndarray:
    record = load_record(DATA / "RSN808_LOMAP_TRI000.AT2", format="at2").resampled(0.01)
    return record.acceleration[1000:1400] * 0.8  # 4 s of Loma Prieta, Treasure Island


def test_defaults_saturate_at_the_yield_drift(building):
    law = parse_hysteresis({"yield_drift": "4 mm", "post_yield_ratio": 0.1, "exponent": 3}, n_stories=3)
    assert law.stories == (0, 1, 2)
    np.testing.assert_allclose(law.beta, 0.5 / 0.004**3)
    # Loading at the yield drift: the rate vanishes; unloading from it, z follows d.
    at_yield = np.full(3, 0.004)
    np.testing.assert_allclose(law.rate(at_yield, np.full(3, 0.1)), 0.0, atol=1e-12)
    np.testing.assert_allclose(law.rate(at_yield, np.full(3, -0.1)), -0.1)
    np.testing.assert_allclose(story_stiffnesses(building), [42e6, 36e6, 28e6])


@pytest.mark.parametrize(
    ("table", "field", "words"),
    [
        ({"yield_drift": "-2 mm"}, "building.hysteresis.yield_drift", "expected > 0"),
        ({"yield_drift": 0.002, "post_yield_ratio": 1.0}, "building.hysteresis.post_yield_ratio", "[0, 1)"),
        ({"yield_drift": 0.002, "post_yield_ratio": -0.1}, "building.hysteresis.post_yield_ratio", "[0, 1)"),
        ({"yield_drift": 0.002, "exponent": 0.5}, "building.hysteresis.exponent", "expected >= 1"),
        ({"yield_drift": [0.002, 0.003], "stories": [1]}, "building.hysteresis.yield_drift", "1 or 1"),
        ({"yield_drift": 0.002, "stories": [4]}, "building.hysteresis.stories", "1..3"),
        ({"yield_drift": 0.002, "model": "takeda"}, "building.hysteresis.model", "bouc-wen"),
    ],
)
def test_bad_tables_name_the_field(table, field, words):
    with pytest.raises(InputError) as error:
        parse_hysteresis(table, n_stories=3)
    assert str(error.value).startswith(field) and words in str(error.value)
    assert "\n" not in str(error.value)


def test_a_modal_building_has_no_stories(tmp_path):
    problem = tmp_path / "modal.toml"
    problem.write_text(
        (Path(__file__).resolve().parents[1] / "problems" / "yu2005_elcentro.toml")
        .read_text()
        .replace("[ground_motion]", '[building.hysteresis]\nyield_drift = "5 mm"\n\n[ground_motion]')
        .replace('"data/', f'"{DATA}/')
    )
    with pytest.raises(InputError, match=r"^building\.hysteresis: .*no stories.*expected building.model = 'shear'"):
        load_problem(problem)


def test_own_integrator_within_1e6_of_solve_ivp(building, ground):
    law = parse_hysteresis(
        {"stories": [1, 2], "yield_drift": ["0.8 mm", "1 mm"], "post_yield_ratio": [0.1, 0.2], "exponent": [2, 1.5]},
        n_stories=3,
    )
    model = nonlinear_building_model(building, law)
    own = play_nonlinear(model, ground, 0.01, substeps=8)  # as the design plays its target
    _, reference = play_reference(model, ground, 0.01, fine_factor=1, rtol=1e-11)
    ductility = np.max(np.abs(reference["drift1"])) / 0.0008
    assert ductility > 2.0  # it yields
    for story in (1, 2, 3):
        drift, exact = own.outputs[f"drift{story}"], reference[f"drift{story}"]
        assert np.max(np.abs(drift - exact)) <= 1e-6 * np.max(np.abs(exact))


def test_below_yield_the_coupled_model_is_the_linear_one(building):
    shaker = Shaker.preset("nees-ucla")
    law = parse_hysteresis({"yield_drift": "100 m", "exponent": 2}, n_stories=3)  # (d / d_y)^2 < 1e-9
    model = nonlinear_coupled_model(building, law, shaker, shaker_floor=3)
    linear = coupled_model(building, shaker, shaker_floor=3)
    rng = np.random.default_rng(3)
    command = np.convolve(rng.standard_normal(301), np.ones(15) / 15, mode="same") * 0.05
    response = play_nonlinear(model, command, 0.01)
    outputs = play_foh(linear.a, linear.b, linear.c, linear.d, command, 0.01)
    for name in ("x1", "x3", "a2", "stroke", "force", "flow"):
        expected = outputs[:, linear.output(name)]
        assert np.max(np.abs(response.outputs[name] - expected)) <= 1e-7 * np.max(np.abs(expected))


def test_linearisation_matches_finite_differences(building):
    law = parse_hysteresis(
        {"stories": [1], "yield_drift": "1.5 mm", "post_yield_ratio": 0.1, "exponent": 2}, n_stories=3
    )
    model = nonlinear_coupled_model(building, law, Shaker.preset("nees-ucla"), shaker_floor=3)
    rng = np.random.default_rng(7)
    command = np.convolve(rng.standard_normal(201), np.ones(12) / 12, mode="same") * 0.08
    lin = linearise_trajectory(model, command, 0.01, substeps=4)
    base = play_nonlinear(model, command, 0.01, substeps=4)
    assert np.max(np.abs(base.outputs["z1"])) > 0.5 * 1.5e-3  # the story works in its nonlinear range
    change = np.zeros_like(command)
    change[60:90] = 1e-4
    moved = play_nonlinear(model, command + change, 0.01, substeps=4)
    predicted = np.zeros(model.n_states)
    error = 0.0
    for k in range(command.size - 1):
        predicted = (
            lin.phi[k] @ predicted + lin.gamma_start[k][:, 0] * change[k] + lin.gamma_end[k][:, 0] * change[k + 1]
        )
        error = max(
            error, float(np.max(np.abs(predicted - (moved.states[k + 1] - base.states[k + 1])) / model.state_scales))
        )
    scale = float(np.max(np.abs(moved.states - base.states) / model.state_scales))
    assert error <= 0.02 * scale


def test_step_qp_is_the_linearised_problem(building):
    """The SCP step's QP at the trajectory it linearises: its dynamics hold there, its objective is the design
    objective of the trajectory's outputs, its limit rows are the outputs over their limits."""
    from lsss_opt.design.nonlinear._ltv_qp import LimitRow, Objective, build_step_qp

    law = parse_hysteresis(
        {"stories": [1], "yield_drift": "1.5 mm", "post_yield_ratio": 0.1, "exponent": 2}, n_stories=3
    )
    model = nonlinear_coupled_model(building, law, Shaker.preset("nees-ucla"), shaker_floor=3)
    rng = np.random.default_rng(11)
    n_steps, post = 120, 20
    command = np.convolve(rng.standard_normal(n_steps + 1), np.ones(10) / 10, mode="same") * 0.05
    command[0] = 0.0  # at rest at the start, as the QP holds it
    extended = np.concatenate([command, np.full(post, command[-1])])
    lin = linearise_trajectory(model, extended, 0.01, substeps=4)
    rows = np.array([model.rows(f"x{i}")[0] for i in (1, 2, 3)])
    objective = Objective(
        rows, np.zeros((3, 1)), rng.standard_normal((n_steps, 3)) * 1e-3, np.array([2.0, 1.0, 3.0]), 0.1, 1e-3, 1e-2
    )
    stroke_row, stroke_d = model.rows("stroke")
    limits = [LimitRow("stroke", stroke_row, stroke_d, 0.3)]
    points = [(0, 40, 2), (0, 41, 1)]
    qp, scale = build_step_qp(
        model, lin, objective, limits, n_steps=n_steps, state_scale=model.state_scales, end_at_rest=False,
        points=points, proximal=0.0,
    )  # fmt: skip
    x = np.concatenate([lin.states.ravel(), command]) / scale
    values = qp.A @ x
    equal = qp.l == qp.u
    assert np.max(np.abs(values[equal] - qp.l[equal])) < 1e-9
    outputs = lin.states[1 : n_steps + 1] @ rows.T
    constant = float(np.sum(objective.weights * np.sum(objective.reference**2, axis=0)))
    assert qp.objective(x) + constant == pytest.approx(objective.value(outputs, command[:, None]), rel=1e-9)
    stroke = lin.states @ stroke_row
    limit_rows = values[~equal][: n_steps + post]
    np.testing.assert_allclose(limit_rows * 0.3, stroke[1:], atol=1e-12)
    between = values[~equal][n_steps + post :] * 0.3  # the points' rows, bounds shifted by their offsets
    shift = (qp.u[~equal][n_steps + post :] - 1.0) * 0.3
    np.testing.assert_allclose(
        between - shift, [lin.fine_states[40, 1] @ stroke_row, lin.fine_states[41, 0] @ stroke_row]
    )


def test_the_linear_front_doors_refuse_a_yielding_building():
    """A linear design or check of a building with hysteretic stories would be a claim about the elastic
    building: refused, naming the field and the front door that takes it."""
    import dataclasses

    from lsss_opt.capacity import check_capacity
    from lsss_opt.design import design_command
    from lsss_opt.problem import load_problem

    problem = load_problem(Path(__file__).resolve().parents[1] / "problems" / "shear3_yield_elcentro.toml")
    assert problem.hysteresis is not None
    with pytest.raises(InputError, match=r"building\.hysteresis.*design_nonlinear"):
        design_command(problem)
    with pytest.raises(InputError, match=r"building\.hysteresis.*nonlinear_capacity"):
        check_capacity(problem)
    assert dataclasses.replace(problem, hysteresis=None).hysteresis is None  # the elastic building, if meant
