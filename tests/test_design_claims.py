"""What a design claims about the building, and what it was checked on (issue 23, item 4).

The sensitivity table's peaks are checked against the virtual lab (its own simulation of the
plant, the valve delay a true delay, not the Padé model the table uses), the plausible-plant margin
against plants drawn from the box, and a robust report against its own scenarios.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from lsss_opt import load_problem
from lsss_opt.design import claim_line, design_command, design_report, design_report_html
from lsss_opt.errors import InputError
from lsss_opt.ground_motion import from_array
from lsss_opt.lab import Command, Plant, simulate_test
from lsss_opt.problem import perturbed_building

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _short(problem, seconds: float, tail: float = 2.0):
    """The problem with its record cut to its first ``seconds`` and ``tail`` of zeros after."""
    step = problem.design.time_step
    kept = problem.ground_motion.acceleration[: round(seconds / step)]
    motion = from_array(np.concatenate([kept, np.zeros(round(tail / step))]), time_step=step, unit="m/s**2")
    return dataclasses.replace(problem, ground_motion=motion)


def _with(problem, **changes):
    return dataclasses.replace(problem, design=dataclasses.replace(problem.design, **changes))


@pytest.fixture(scope="module")
def five_story():
    """The stiff five-story building on the first 8 s of El Centro x 0.25: force and flow bind."""
    return _short(load_problem(PROBLEMS / "shear5_stiff_elcentro.toml"), 8.0)


@pytest.fixture(scope="module")
def model_only(five_story):
    """Its design with the design limits at 1 - margin only (design.plausible_margin = false)."""
    return design_command(_with(five_story, plausible_margin=False))


@pytest.fixture(scope="module")
def guarded(five_story):
    """Its default design: the margins sized by the sensitivity table."""
    return design_command(five_story)


def _lab_utilization(problem, command, building, shaker) -> dict[str, float]:
    """Peak / capacity of stroke, force, flow with the command played in the virtual lab on that plant."""
    plant = Plant(building=building, shaker=shaker, shaker_floor=problem.shaker_floor)
    step = problem.design.time_step
    recording = simulate_test(plant, Command(command, step), rate=4.0 / step, check_limits=False)
    return {
        key: float(np.max(np.abs(recording.channel(name)))) / capacity
        for key, name, capacity in (
            ("stroke_m", "stroke", shaker.stroke),
            ("force_n", "force", shaker.force),
            ("flow_m3_s", "flow", shaker.flow),
        )
    }


def _lab_plant(problem, parameter: str, value: float):
    """The plant with one parameter changed, built here from the problem's building and shaker."""
    building, shaker = problem.building, problem.shaker
    if parameter == "delay":
        return building, shaker.with_values(delay=shaker.delay + value)
    if parameter == "stiffness":
        return perturbed_building(building, {"stiffness": value}), shaker
    if parameter == "damping":
        ratios = building.modal_properties().damping_ratios
        return perturbed_building(building, {f"damping{i + 1}": value * r for i, r in enumerate(ratios)}), shaker
    return building, shaker.with_values(**{parameter: getattr(shaker, parameter) * value})


def test_sensitivity_table_matches_the_lab_replay_to_one_percent(five_story, model_only):
    table = model_only.sensitivity
    assert model_only.verified and table is not None
    labels = [change.label for change in table.changes]
    assert labels[:4] == ["valve delay +2 ms", "moving mass x0.98", "moving mass x1.02", "bulk modulus x0.8"]
    assert {change.parameter for change in table.changes} == {
        "delay", "moving_mass", "bulk_modulus", "stiffness", "flow_gain", "damping",
    }  # fmt: skip
    for change in table.changes:
        building, shaker = _lab_plant(five_story, change.parameter, change.value)
        lab = _lab_utilization(five_story, model_only.command, building, shaker)
        for key, value in lab.items():
            assert change.utilization[key] == pytest.approx(value, rel=0.01), (change.label, key)
    # The numbers the issue saw on its own five-story design: a 2 ms delay takes force and flow past the
    # capacity, the moving mass +2 % the force. (Here force 1.06 and flow 1.04 with the delay.)
    delay = table.changes[0].utilization
    assert delay["force_n"] > 1.03 and delay["flow_m3_s"] > 1.02
    assert table.changes[2].utilization["force_n"] > model_only.utilization["force_n"] + 0.005
    # The first-order worst case is at least each change's peak and at most the sum of the increases.
    for key in table.nominal:
        worst_each = {}
        for change in table.changes:
            worst_each[change.parameter] = max(worst_each.get(change.parameter, 0.0), change.increase[key])
        assert max(change.utilization[key] for change in table.changes) <= table.projected[key] + 1e-9
        assert table.projected[key] <= table.nominal[key] + sum(worst_each.values()) + 1e-9
    # Without the plausible margin the design says so: force and flow over their capacity there.
    assert not table.within and table.projected["force_n"] > 1.05
    assert "within limits on the model" in model_only.message
    assert "force_n may reach" in model_only.message and "would cover it" in model_only.message


def test_default_margin_covers_plausible_plants(five_story, model_only, guarded):
    table = guarded.sensitivity
    assert guarded.verified and table.guarded and table.within
    # The force and flow design limits were lowered, the stroke's (insensitive) left at 1 - margin.
    assert guarded.design_limits["force_n"] < 0.9 * guarded.limits["force_n"]
    assert guarded.design_limits["flow_m3_s"] < 0.95 * guarded.limits["flow_m3_s"]
    assert guarded.design_limits["stroke_m"] == pytest.approx(0.98 * guarded.limits["stroke_m"])
    assert "within capacity to first order" in guarded.message
    # Eight plants drawn from the box of plausible plants, played in the lab: none over a capacity,
    # where the model-only design exceeds one on most of them.
    rng = np.random.default_rng(8)
    over_model_only = 0
    for _ in range(8):
        values = {
            "stiffness": rng.uniform(0.95, 1.05),
            "damping": rng.uniform(0.03, 0.06),
            "bulk_modulus": rng.uniform(0.8, 1.1),
            "flow_gain": rng.uniform(0.93, 1.07),
            "moving_mass": rng.uniform(0.98, 1.02),
        }
        delay = max(rng.uniform(0.0, 0.002), 1e-4)
        building = perturbed_building(five_story.building, values)
        shaker = five_story.shaker.with_values(
            delay=delay,
            **{
                key: getattr(five_story.shaker, key) * values[key]
                for key in ("bulk_modulus", "flow_gain", "moving_mass")
            },
        )
        assert max(_lab_utilization(five_story, guarded.command, building, shaker).values()) <= 1.0
        over_model_only += max(_lab_utilization(five_story, model_only.command, building, shaker).values()) > 1.0
    assert over_model_only >= 4
    # What the margin costs: the largest floor-displacement NRMS within 0.02 of the model-only design's.
    worst = max(value for key, value in guarded.nrms.items() if key.startswith("x"))
    worst_model_only = max(value for key, value in model_only.nrms.items() if key.startswith("x"))
    assert worst_model_only < worst < worst_model_only + 0.02


def test_claims_in_design_json_report_and_cli_line(five_story, guarded):
    report = design_report(guarded, five_story)
    assert report["checked_on"].startswith("the model; plausible plants")
    table = report["sensitivity"]
    assert len(table["changes"]) == 11 and table["guarded"] is True
    assert table["within_capacity_first_order"] is True
    assert table["design_fraction"]["force_n"] == pytest.approx(
        guarded.design_limits["force_n"] / guarded.limits["force_n"]
    )
    json.dumps(report)  # plain JSON types
    page = design_report_html(guarded, five_story)
    assert "Within limits on the model" in page and "not yet about the building" in page
    assert "valve delay +2 ms" in page and "first order over the box" in page
    assert claim_line(guarded).startswith("claim: within limits on the model; on plausible plants")


def test_plausible_margin_key_is_checked(tmp_path):
    text = (PROBLEMS / "yu2005_elcentro.toml").read_text(encoding="utf-8")
    text = text.replace('file = "data/', f'file = "{(PROBLEMS / "data").as_posix()}/')
    path = tmp_path / "p.toml"
    path.write_text(text + "plausible_margin = false\n", encoding="utf-8")
    assert load_problem(path).design.plausible_margin is False
    path.write_text(text + 'plausible_margin = "no"\n', encoding="utf-8")
    with pytest.raises(InputError, match="design.plausible_margin"):
        load_problem(path)


def test_robust_report_lists_its_scenarios(tmp_path):
    # El Centro at 0.3, its first 4 s (the peak near 2 s): what the page lists, not the record's length.
    problem = _short(load_problem(PROBLEMS / "yu2005_elcentro.toml").scaled(2.0), 4.0)
    from lsss_opt.problem import parse_uncertainty

    uncertainty = parse_uncertainty(
        {"bulk_modulus": [0.8, 1.1], "stiffness": [0.95, 1.05], "scenarios": 3, "seed": 1},
        building=problem.building,
        shaker=problem.shaker,
    )
    design = design_command(problem, uncertainty=uncertainty)
    assert design.scenarios is not None and design.scenarios.count == 3
    page = design_report_html(design, problem)
    assert "The scenarios it was checked on (3" in page
    for outcome in design.scenarios.outcomes:
        assert outcome.label in page and outcome.description in page
        assert f"{outcome.utilization['stroke_m']:.3f}" in page
    assert "on all 3 scenarios of the uncertainty set" in page
    report = design_report(design, problem)
    assert [entry["label"] for entry in report["scenarios"]["scenarios"]] == [
        o.label for o in design.scenarios.outcomes
    ]
    assert report["checked_on"].startswith("3 scenarios of the uncertainty set")
    assert report["sensitivity"]["changes"][0]["label"] == "valve delay +2 ms"
