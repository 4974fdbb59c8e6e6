"""Issue 11, items 1-2: uncertainty sets ([design.uncertainty]) and the robust design over them."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

import lsss_opt
from lsss_opt.building import Building
from lsss_opt.design import design_command, design_report
from lsss_opt.errors import InputError
from lsss_opt.lab import Command, Plant, simulate_test
from lsss_opt.problem import build_scenarios, parse_uncertainty, perturbed_building, perturbed_shaker

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@pytest.fixture(scope="module")
def paper():
    return lsss_opt.load_problem(PROBLEMS / "yu2005_elcentro.toml")


def _short(problem, seconds, tail=2.0):
    """The problem's record cut to its first ``seconds`` and a ``tail`` of quiet."""
    from lsss_opt import from_array

    record = problem.record.resampled(problem.design.time_step)
    samples = record.acceleration[: int(seconds / record.time_step) + 1]
    motion = from_array(samples, time_step=record.time_step, unit="m/s**2", name=record.name).padded(tail)
    design = dataclasses.replace(problem.design, quiet_tail=tail)
    return dataclasses.replace(problem, ground_motion=motion, design=design)


def _parse(problem, table, base_dir="."):
    return parse_uncertainty(table, building=problem.building, shaker=problem.shaker, base_dir=base_dir)


@pytest.mark.parametrize(
    ("table", "field", "words"),
    [
        ({"stiffness": [1.1, 0.9]}, "design.uncertainty.stiffness", "inverted"),
        ({"stiffness": [1.0, 1.0]}, "design.uncertainty.stiffness", "empty"),
        ({"stiffness": []}, "design.uncertainty.stiffness", "two values"),
        ({"bulk_modulus": [0.0, 1.2]}, "design.uncertainty.bulk_modulus", "factors > 0"),
        ({"damping": [0.03, 1.2]}, "design.uncertainty.damping", "[0, 1)"),
        ({"delay": ["5 ms", "0 ms"]}, "design.uncertainty.delay", "inverted"),
        ({"delay": ["0 ms", "5 kg"]}, "design.uncertainty.delay[1]", ""),
        ({"stifness": [0.9, 1.1]}, "design.uncertainty.stifness", "unknown key"),
        ({}, "design.uncertainty", "no uncertain parameter"),
        ({"stiffness": [0.9, 1.1], "scenarios": 1}, "design.uncertainty.scenarios", ">= 2"),
        ({"stiffness": [0.9, 1.1], "robust": "max"}, "design.uncertainty.robust", "worst"),
        ({"stiffness": [0.9, 1.1], "robust": "worst", "nominal_weight": 0.5}, "design.uncertainty.nominal_weight", ""),
        ({"stiffness": [0.9, 1.1], "sigmas": 2}, "design.uncertainty.sigmas", "from_identification"),
    ],
)
def test_bad_ranges_are_one_line_errors_naming_the_field(paper, table, field, words):
    with pytest.raises(InputError) as error:
        _parse(paper, table)
    assert error.value.field == field
    assert words in error.value.message
    assert "\n" not in str(error.value)


def test_the_problem_file_hook_reads_the_table_and_refuses_csi_off(tmp_path):
    text = (PROBLEMS / "yu2005_elcentro.toml").read_text(encoding="utf-8")
    text = text.replace('file = "data/', f'file = "{PROBLEMS}/data/')
    (tmp_path / "robust.toml").write_text(text + '\n[design.uncertainty]\ndelay = ["0 ms", "2 ms"]\n')
    problem = lsss_opt.load_problem(tmp_path / "robust.toml")
    (delay,) = problem.design.uncertainty.ranges
    assert (delay.low, delay.high, delay.unit) == (0.0, pytest.approx(0.002), "s")
    (tmp_path / "off.toml").write_text(text.replace("[design]", "[design]\ncsi = false") + "\n[design.uncertainty]\n")
    with pytest.raises(InputError, match="csi = true") as error:
        lsss_opt.load_problem(tmp_path / "off.toml")
    assert error.value.field == "design.uncertainty"


def test_vertices_and_seeded_halton_samples(paper):
    box = _parse(paper, {"stiffness": [0.9, 1.1], "bulk_modulus": [0.75, 1.25], "flow_gain": [0.9, 1.1]})
    assert box.sampling == "vertices" and box.n_scenarios == 9  # default: the nominal and 2^3 vertices
    points = box.points()
    assert points[0] == {"stiffness": 1.0, "bulk_modulus": 1.0, "flow_gain": 1.0}
    corners = {tuple(point[key] for key in ("stiffness", "bulk_modulus", "flow_gain")) for point in points[1:]}
    assert len(corners) == 8 and all(set(p.values()) <= {0.9, 1.1, 0.75, 1.25} for p in points[1:])
    sampled = _parse(paper, {"stiffness": [0.9, 1.1], "damping": [0.03, 0.08], "scenarios": 6, "seed": 3})
    first, again = sampled.points(), sampled.points()
    other = dataclasses.replace(sampled, seed=4).points()
    assert len(first) == 6 and first == again and first[1:] != other[1:]
    values = np.array([[p["stiffness"], p["damping"]] for p in first[1:]])
    assert np.all((values >= [0.9, 0.03]) & (values <= [1.1, 0.08]))
    # Five parameters: 33 vertices are too many by default; 8 quasi-random samples instead.
    many = _parse(paper, {key: [0.9, 1.1] for key in ("stiffness", "bulk_modulus", "flow_gain", "moving_mass")})
    assert many.sampling == "vertices"
    five = {k: [0.9, 1.1] for k in ("stiffness", "bulk_modulus", "flow_gain")}
    many = _parse(paper, {**five, "damping": [0.03, 0.08], "moving_mass": [0.98, 1.02]})
    assert many.sampling == "halton" and many.n_scenarios == 8


def test_scenario_models_change_what_they_say(paper):
    modes = paper.building.modal_properties()
    stiffer = perturbed_building(paper.building, {"stiffness": 0.81}).modal_properties()
    assert np.allclose(stiffer.frequencies, 0.9 * modes.frequencies)
    assert np.allclose(stiffer.damping_ratios, modes.damping_ratios)  # damping ratios kept
    damped = perturbed_building(paper.building, {"stiffness": 1.1, "damping": 0.07}).modal_properties()
    assert np.allclose(damped.frequencies, np.sqrt(1.1) * modes.frequencies)
    assert np.allclose(damped.damping_ratios, 0.07)
    shear = Building.from_shear([2e5, 2e5, 1.5e5], [3e8, 2e8, 1e8], 0.04)
    assert np.allclose(perturbed_building(shear, {"stiffness": 0.9}).stiffness, 0.9 * shear.stiffness)
    shaker = perturbed_shaker(paper.shaker, {"bulk_modulus": 0.75, "flow_gain": 1.1, "delay": 0.002})
    assert shaker.bulk_modulus == pytest.approx(0.75 * paper.shaker.bulk_modulus)
    assert shaker.flow_gain == pytest.approx(1.1 * paper.shaker.flow_gain)
    assert shaker.delay == 0.002 and shaker.stroke == paper.shaker.stroke


def test_a_delay_range_the_controller_cannot_hold_is_refused(paper):
    # The paper's position loop is unstable with a 5 ms servovalve delay (problems/yu2005_plant_differs.toml).
    box = _parse(paper, {"delay": ["0 ms", "5 ms"]})
    with pytest.raises(InputError, match="unstable") as error:
        build_scenarios(paper.building, paper.shaker, box, shaker_floor=3)
    assert error.value.field == "design.uncertainty.delay" and "vertex" in error.value.message


def test_more_scenarios_than_memory_allows_is_refused_before_any_work(paper):
    with pytest.raises(InputError, match="GiB") as error:
        design_command(paper, uncertainty={"stiffness": [0.9, 1.1], "scenarios": 100_000})
    assert error.value.field == "design.uncertainty.scenarios"
    assert "at most" in error.value.message


def _identification(path, frequencies, std=(0.02, 0.08, 0.2), floors=3):
    path.write_text(
        json.dumps(
            {
                "floors": [f"a{i + 1}" for i in range(floors)],
                "frequencies_hz": list(frequencies),
                "frequency_std_hz": list(std[: len(frequencies)]),
                "damping_ratios": [0.05] * len(frequencies),
                "damping_std": [0.01] * len(frequencies),
            }
        )
    )
    return path


def test_identification_ranges_and_another_buildings_file(paper, tmp_path):
    _identification(tmp_path / "good.json", [2.86, 9.2, 16.5])
    box = _parse(paper, {"from_identification": "good.json", "sigmas": 2, "flow_gain": [0.9, 1.1]}, tmp_path)
    names = [r.name for r in box.ranges]
    assert names == ["frequency1", "frequency2", "frequency3", "damping1", "damping2", "damping3", "flow_gain"]
    assert box.ranges[0].low == pytest.approx(1 - 2 * 0.02 / 2.86)
    assert (box.ranges[3].low, box.ranges[3].high) == (pytest.approx(0.03), pytest.approx(0.07))
    assert box.sampling == "halton"  # 7 parameters
    scenario = build_scenarios(paper.building, paper.shaker, box, shaker_floor=3)[1]
    expected = paper.building.modal_properties().frequencies * [scenario.values[f"frequency{i}"] for i in (1, 2, 3)]
    assert np.allclose(scenario.building.modal_properties().frequencies, expected)
    for name, frequencies, floors, words in (
        ("two.json", [2.86, 9.2], 2, "3"),
        ("four.json", [2.86, 9.2, 16.5], 4, "4 floors"),
        ("other.json", [3.6, 9.2, 16.5], 3, "mode 1"),
    ):
        _identification(tmp_path / name, frequencies, floors=floors)
        with pytest.raises(InputError, match=words) as error:
            _parse(paper, {"from_identification": name}, tmp_path)
        assert error.value.field == "design.uncertainty.from_identification"
    with pytest.raises(InputError, match="not both|one or the other"):
        _parse(paper, {"from_identification": "good.json", "stiffness": [0.9, 1.1]}, tmp_path)


def _lab_peaks(problem, scenario_building, scenario_shaker, command):
    plant = Plant(building=scenario_building, shaker=scenario_shaker, shaker_floor=problem.shaker_floor)
    step = problem.design.time_step
    recording = simulate_test(plant, Command(command, step), rate=4.0 / step, check_limits=False)
    return {name: float(np.max(np.abs(recording.channel(name)))) for name in ("stroke", "force", "flow")}


@pytest.fixture(scope="module")
def short_robust(paper):
    problem = _short(paper.at_scale(0.3), 8.0)
    uncertainty = {"stiffness": [0.9, 1.1], "scenarios": 2, "seed": 1}
    return problem, design_command(problem, solver="clarabel", uncertainty=uncertainty)


def test_robust_command_holds_every_limit_on_every_scenario(short_robust):
    problem, design = short_robust
    assert design.verified, design.message
    summary = design.scenarios
    assert summary.count == 2 and summary.outcomes[0].label == "nominal"
    scenarios = build_scenarios(problem.building, problem.shaker, summary.uncertainty, shaker_floor=3)
    capacity = {"stroke": problem.shaker.stroke, "force": problem.shaker.force, "flow": problem.shaker.flow}
    for scenario, outcome in zip(scenarios, summary.outcomes, strict=True):
        assert outcome.within_limits
        assert max(outcome.utilization.values()) <= 1.0 + 1e-6
        # The virtual lab (its own model, true hold, recorded 4x a step) agrees on every scenario's peaks.
        lab = _lab_peaks(problem, scenario.building, scenario.shaker, design.command)
        for name, key in (("stroke", "stroke_m"), ("force", "force_n"), ("flow", "flow_m3_s")):
            assert lab[name] <= capacity[name]
            assert lab[name] == pytest.approx(outcome.peaks[key], rel=2e-3)
    # The reported peaks are the worst over the scenarios; the nominal's NRMS is the design's.
    for key, value in design.utilization.items():
        assert value == pytest.approx(max(outcome.utilization[key] for outcome in summary.outcomes))
    assert design.nrms == summary.outcomes[0].nrms
    assert summary.outcomes[1].values["stiffness"] != 1.0
    assert summary.outcomes[1].nrms["x3"] != summary.outcomes[0].nrms["x3"]


def test_design_json_reports_the_scenarios(short_robust):
    problem, design = short_robust
    report = json.loads(json.dumps(design_report(design, problem)))
    scenarios = report["scenarios"]
    assert scenarios["count"] == 2 and scenarios["seed"] == 1 and scenarios["sampling"] == "halton"
    assert scenarios["parameters"] == [
        {"name": "stiffness", "low": 0.9, "high": 1.1, "kind": "factor", "nominal": 1.0, "unit": "-"}
    ]
    for entry in scenarios["scenarios"]:
        assert set(entry["utilization"]) == {"stroke_m", "force_n", "flow_m3_s"}
        assert set(entry["nrms"]) >= {"x1", "x2", "x3"}
    assert report["utilization"] == pytest.approx(
        {key: max(e["utilization"][key] for e in scenarios["scenarios"]) for key in report["utilization"]}
    )


def test_the_worst_case_factor_reproduces_the_tracking_terms(paper):
    from lsss_opt.design._qp import build_qp, build_tracked_outputs
    from lsss_opt.design.robust._socp import tracking_factor
    from lsss_opt.model import build_design_model, reference_outputs

    problem = _short(paper.at_scale(0.3), 3.0, tail=1.0)
    model = build_design_model(problem)
    reference = reference_outputs(problem)
    tracked = build_tracked_outputs(problem, model, reference)
    part = build_qp(problem, model, tracked, limits=None, building_response=reference, smoothing_scale=1.0)
    factor, target = tracking_factor(part, tracked)
    dense = part.hessian.toarray()
    full = dense + dense.T - np.diag(np.diag(dense))
    rest = full - (factor.T @ factor).toarray()
    inputs = [part.lifting.input_column(k) for k in range(part.n_steps + 1)]
    others = np.setdiff1d(np.arange(full.shape[0]), inputs)
    assert np.max(np.abs(rest[np.ix_(others, np.arange(full.shape[0]))])) <= 1e-9 * np.max(np.abs(full))
    assert np.allclose(-(factor.T @ target), part.linear, rtol=1e-9, atol=1e-12 * np.max(np.abs(part.linear)))
    assert float(target @ target) == pytest.approx(part.objective_constant, rel=1e-12)


@pytest.mark.slow
def test_worst_case_lowers_the_largest_scenario_error(short_robust):
    problem, mean = short_robust
    uncertainty = dataclasses.replace(mean.scenarios.uncertainty, robust="worst")
    worst = design_command(problem, uncertainty=uncertainty)
    assert worst.verified, worst.message
    mean_objectives = [outcome.objective for outcome in mean.scenarios.outcomes]
    worst_objectives = [outcome.objective for outcome in worst.scenarios.outcomes]
    # min-max: its largest scenario error is at most the mean design's; the mean design's mean at most its.
    assert max(worst_objectives) <= max(mean_objectives) * (1 + 1e-4)
    assert np.mean(mean_objectives) <= np.mean(worst_objectives) * (1 + 1e-4)
    assert worst.scenarios.objective == pytest.approx(max(worst_objectives))


def _lab_utilization(problem, command, values):
    building = perturbed_building(problem.building, values)
    shaker = perturbed_shaker(problem.shaker, values)
    peaks = _lab_peaks(problem, building, shaker, command)
    return max(peaks["stroke"] / shaker.stroke, peaks["force"] / shaker.force, peaks["flow"] / shaker.flow)


@pytest.mark.slow
def test_paper_example_robust_on_fifty_plants_the_nominal_design_is_not():
    """The must-show: x 0.3 of El Centro, stiffness +/-10 %, damping 3-8 %, bulk modulus +/-25 %, flow gain
    +/-10 %; 50 plants drawn uniformly from the set (their own seed), played by the virtual lab."""
    problem = lsss_opt.load_problem(PROBLEMS / "yu2005_robust.toml")
    uncertainty = problem.design.uncertainty
    assert [r.name for r in uncertainty.ranges] == ["stiffness", "damping", "bulk_modulus", "flow_gain"]
    assert problem.scale == 0.3
    robust = design_command(problem)  # the default: the QP in the command alone (design/_robust_reduced.py)
    assert robust.tries[0].solver == "reduced" and robust.tries[0].confirmed
    # The nominal design as before issue 23: its design limits at 1 - margin (0.005 here), not sized by its
    # sensitivity table (the default design, so sized, stays within capacity on these 50 plants: worst 0.996).
    nominal_design = dataclasses.replace(problem.design, uncertainty=None, plausible_margin=False)
    nominal = design_command(dataclasses.replace(problem, design=nominal_design))
    assert robust.verified, robust.message
    assert nominal.verified, nominal.message
    plants = uncertainty.sample_uniform(50, seed=2005)
    robust_use = np.array([_lab_utilization(problem, robust.command, values) for values in plants])
    nominal_use = np.array([_lab_utilization(problem, nominal.command, values) for values in plants])
    assert np.all(robust_use <= 1.0), robust_use.max()
    assert np.sum(nominal_use > 1.0) >= 1, nominal_use.max()
    gap = max(abs(robust.nrms[f"x{i}"] - nominal.nrms[f"x{i}"]) for i in (1, 2, 3))
    assert gap <= 0.03


def test_check_capacity_designs_robustly_when_the_problem_has_a_set(paper):
    problem = _short(paper.at_scale(0.3), 8.0)
    box = _parse(problem, {"stiffness": [0.9, 1.1], "scenarios": 2, "seed": 1})
    problem = dataclasses.replace(problem, design=dataclasses.replace(problem.design, uncertainty=box))
    report = lsss_opt.check_capacity(problem, scales=[0.3])
    assert report.design is not None and report.design.scenarios is not None
    assert report.design.verified and all(o.within_limits for o in report.design.scenarios.outcomes)
    assert report.max_reproducible_scale == pytest.approx(0.3)


def test_a_robust_design_with_several_shakers_refuses_bad_input_before_any_work():
    """Several shakers are designed robustly (tests/test_robust_shakers.py); bad input is still one line."""
    problem = lsss_opt.load_problem(PROBLEMS / "yu2005_two_shakers.toml")
    with pytest.raises(InputError, match="inverted") as error:
        design_command(problem, uncertainty={"flow_gain": [1.1, 0.9]})
    assert error.value.field == "design.uncertainty.flow_gain"
    with pytest.raises(InputError, match="csi = true") as error:
        design_command(dataclasses.replace(problem, design=dataclasses.replace(problem.design, csi=False)),
                       uncertainty={"stiffness": [0.9, 1.1]})  # fmt: skip
    assert error.value.field == "design.uncertainty"


def test_the_seeding_constrains_the_points_the_nominal_design_adds(paper):
    """One refinement loop (design/_pipeline.py solve_and_refine): the robust design's seeding
    (without the last solve) constrains every scenario at exactly the inter-sample points the
    nominal design's own refinement adds; with max_refinements = 0 neither adds any."""
    from lsss_opt.design._solve import installed_chain
    from lsss_opt.design.designer import _design_once
    from lsss_opt.design.robust._stacked import _build_parts, _seed_intersample, problem_scenarios

    problem = _short(paper, 6.0).scaled(2.0)  # stroke and flow bind, and between samples
    uncertainty = _parse(problem, {"stiffness": [0.9, 1.1]})
    for refinements in (problem.design.max_refinements, 0):
        case = dataclasses.replace(problem, design=dataclasses.replace(problem.design, max_refinements=refinements))
        design, points = _design_once(case, installed_chain(), {}, True, None, lambda _line: None)
        assert design.verified and design.refinements == (1 if refinements else 0)
        parts = _build_parts(case, problem_scenarios(case, uncertainty))[0]
        assert _seed_intersample(parts, case, lambda _line: None) == len(points)
        assert all(part.intersample == points for part in parts)
        assert (len(points) > 100) == bool(refinements)
