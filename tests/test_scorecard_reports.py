"""The scorecard (issue 24) where it is reported: design.json, capacity.json and the reports, on the bundled
example and a bundled five-story building, every number recomputed here from the floor motions with
scipy.signal.lsim on the continuous models (the building under the record, each 5 %-damped oscillator)."""

from __future__ import annotations

import dataclasses
import html
import json
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import scipy.signal as signal

from lsss_opt import from_array, load_problem
from lsss_opt.capacity import capacity_json, check_capacity, report_html
from lsss_opt.design import design_command, design_report, design_report_html

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _oscillator_bank(periods, damping=0.05):
    """u'' + 2 z w u' + w^2 u = -a for every period at once: block-diagonal, one input, one output a period."""
    blocks, inputs = [], []
    for period in periods:
        omega = 2 * np.pi / period
        blocks.append(np.array([[0.0, 1.0], [-(omega**2), -2 * damping * omega]]))
        inputs.append([[0.0], [-1.0]])
    a = scipy.linalg.block_diag(*blocks)
    c = np.zeros((len(periods), a.shape[0]))
    c[np.arange(len(periods)), 2 * np.arange(len(periods))] = 1.0
    return signal.StateSpace(a, np.vstack(inputs), c, np.zeros((len(periods), 1)))


def _spectrum(bank, periods, acceleration, time_step):
    time = np.arange(acceleration.size) * time_step
    _, displacement, _ = signal.lsim(bank, acceleration, time, interp=True)
    return (2 * np.pi / np.asarray(periods)) ** 2 * np.max(np.abs(displacement), axis=0)


def _target(problem):
    """The building under the record at its base (lsim on M x'' + C x' + K x = -M 1 a_g, the record linear between
    the design samples): floor displacements relative to the base [m] and absolute accelerations [m/s^2]."""
    building = problem.building
    n = building.n_floors
    inverse = np.linalg.inv(building.mass)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-inverse @ building.stiffness, -inverse @ building.damping]])
    b = np.concatenate([np.zeros(n), -np.ones(n)])[:, None]
    c = np.block([[np.eye(n), np.zeros((n, n))], [-inverse @ building.stiffness, -inverse @ building.damping]])
    ground = problem.ground_motion.acceleration
    time = np.arange(ground.size) * problem.design.time_step
    _, outputs, _ = signal.lsim(signal.StateSpace(a, b, c, np.zeros((2 * n, 1))), ground, time, interp=True)
    return outputs[:, :n], outputs[:, n:]


def _modal_band(problem):
    building = problem.building
    circular = np.sqrt(scipy.linalg.eigh(building.stiffness, building.mass, eigvals_only=True))
    periods = 2 * np.pi / circular
    return periods.min(), periods.max()


def _scored(path, seconds=12.0):
    """The problem file on its record's first ``seconds`` (El Centro's strong motion) and its quiet tail: the
    scorecard's numbers are recomputed here whatever the record's length."""
    problem = load_problem(path)
    dt, tail = problem.design.time_step, problem.design.quiet_tail
    strong = from_array(problem.ground_motion.acceleration[: round(seconds / dt)], time_step=dt, unit="m/s**2")
    problem = dataclasses.replace(problem, ground_motion=strong.padded(tail))
    design = design_command(problem)
    assert design.verified, design.message
    data = json.loads(json.dumps(design_report(design, problem)))  # as design.json holds it
    page = design_report_html(design, problem, figures={})  # the scorecard's section draws its own figure
    return problem, design, data, page


@pytest.fixture(scope="module")
def paper():
    return _scored(PROBLEMS / "yu2005_elcentro.toml")


@pytest.fixture(scope="module")
def five_story():
    return _scored(PROBLEMS / "shear5_drift.toml")


def _check_against_independent(problem, design, scorecard):
    """Every number of ``scorecard`` (design.json's) recomputed here: spectra to 1 %, shares, ratios and drifts."""
    periods = np.array(scorecard["periods_s"])
    assert periods[0] == pytest.approx(0.05) and periods[-1] == pytest.approx(10.0) and periods.size == 60
    assert np.allclose(np.diff(np.log(periods)), np.log(periods[1] / periods[0]))  # log-spaced
    low, high = _modal_band(problem)
    assert scorecard["modal_band_s"] == pytest.approx([low, high], rel=1e-6)
    target_x, target_a = _target(problem)
    # The base-excited response the design aims at is the one computed here (relative, plus the record's).
    assert np.max(np.abs(target_x - design.reference_displacement)) < 1e-6 * np.max(np.abs(target_x))
    bank = _oscillator_bank(periods)
    inside = (periods >= low) & (periods <= high)
    dt = problem.design.time_step
    heights = problem.limits.story_heights
    for entry in scorecard["floors"]:
        i = entry["floor"] - 1
        reproduced_a = design.acceleration[:, i]  # the replay on the continuous coupled model, base at rest
        expected_target = _spectrum(bank, periods, target_a[:, i], dt)
        expected_reproduced = _spectrum(bank, periods, reproduced_a, dt)
        np.testing.assert_allclose(entry["spectrum_target_m_s2"], expected_target, rtol=0.01)
        np.testing.assert_allclose(entry["spectrum_reproduced_m_s2"], expected_reproduced, rtol=0.01)
        ratio = expected_reproduced[inside] / expected_target[inside]
        assert entry["outside_band"] == {
            "0.1": pytest.approx(np.mean(np.abs(ratio - 1) > 0.1)),
            "0.2": pytest.approx(np.mean(np.abs(ratio - 1) > 0.2)),
        }
        # What LSSS reproduces: the target's floor acceleration relative to the base (the record's taken off).
        expected_relative = _spectrum(bank, periods, target_a[:, i] - problem.ground_motion.acceleration, dt)
        np.testing.assert_allclose(entry["spectrum_target_relative_m_s2"], expected_relative, rtol=0.01)
        relative_ratio = expected_reproduced[inside] / expected_relative[inside]
        assert entry["outside_band_relative"] == {
            "0.1": pytest.approx(np.mean(np.abs(relative_ratio - 1) > 0.1)),
            "0.2": pytest.approx(np.mean(np.abs(relative_ratio - 1) > 0.2)),
        }
        peak_ratio = np.max(np.abs(reproduced_a)) / np.max(np.abs(target_a[:, i]))
        assert entry["peak_acceleration_ratio"] == pytest.approx(peak_ratio, rel=1e-4)
        below = 0.0 if i == 0 else target_x[:, i - 1]
        drift_target = target_x[:, i] - below
        drift = design.displacement[:, i] - (0.0 if i == 0 else design.displacement[:, i - 1])
        assert entry["peak_drift_target_m"] == pytest.approx(np.max(np.abs(drift_target)), rel=1e-4)
        assert entry["peak_drift_reproduced_m"] == pytest.approx(np.max(np.abs(drift)), rel=1e-9)
        assert entry["residual_drift_reproduced_m"] == pytest.approx(drift[-1], abs=1e-9 * np.max(np.abs(drift)))
        absolute_error = np.sqrt(np.sum((reproduced_a - target_a[:, i]) ** 2) / np.sum(target_a[:, i] ** 2))
        assert entry["nrms_absolute_acceleration"] == pytest.approx(absolute_error, rel=1e-4)
        assert entry["nrms_displacement"] == pytest.approx(design.nrms[f"x{i + 1}"], rel=1e-9)
        if heights:
            assert entry["peak_drift_ratio_reproduced"] == pytest.approx(np.max(np.abs(drift)) / heights[i])
        else:
            assert "peak_drift_ratio_reproduced" not in entry
    summary = scorecard["summary"]
    assert summary["outside_20pct_max"] == max(entry["outside_band"]["0.2"] for entry in scorecard["floors"])
    assert summary["peak_acceleration_ratio_min"] == min(e["peak_acceleration_ratio"] for e in scorecard["floors"])


def _section_rows(page):
    """The scorecard table's rows (floor label -> cells as text), from the report page."""
    section = page.split("Fidelity as earthquake engineers score it</h2>")[1]
    table = section.split("<table>")[1].split("</table>")[0]
    rows = {}
    for row in table.split("<tr>")[2:]:
        cells = [html.unescape(re.sub(r"<[^>]+>", "", cell)) for cell in row.split("<td")[1:]]
        cells = [cell.split(">", 1)[-1] if cell.startswith((" ", ">")) else cell for cell in cells]
        rows[cells[0]] = cells[1:]
    return section, rows


def _check_report(page, scorecard):
    section, rows = _section_rows(page)
    top = max(entry["floor"] for entry in scorecard["floors"])
    for entry in scorecard["floors"]:
        label = f"floor {entry['floor']}" + (" (roof)" if entry["floor"] == top else "")
        cells = rows[label]
        assert cells[2] == f"{entry['outside_band']['0.1']:.0%}" and cells[3] == f"{entry['outside_band']['0.2']:.0%}"
        assert cells[4] == f"{entry['outside_band_relative']['0.2']:.0%}"
        assert cells[5] == f"{entry['peak_acceleration_ratio']:.2f}"
        assert cells[1] == f"{entry['nrms_absolute_acceleration']:.3f}"
    assert section.count('src="data:image/png;base64,') >= 1  # the spectra, floor by floor


def test_scorecard_of_the_bundled_example(paper):
    problem, design, data, page = paper
    scorecard = data["scorecard"]
    assert [entry["floor"] for entry in scorecard["floors"]] == [1, 2, 3]
    _check_against_independent(problem, design, scorecard)
    _check_report(page, scorecard)
    # No story heights in this problem: drifts in metres, and the report says why.
    assert scorecard["drift_unit"] == "m" and "no [building] story_heights" in page


def test_check_scores_the_command_it_checks(paper):
    problem, design, data, _ = paper
    report = check_capacity(problem, command=design.command, command_label="command.csv", scales=[problem.scale])
    checked = json.loads(json.dumps(capacity_json(report)))["scorecard"]
    # The same command on the same model: the design's scorecard, number for number.
    for mine, theirs in zip(checked["floors"], data["scorecard"]["floors"], strict=True):
        np.testing.assert_allclose(mine["spectrum_reproduced_m_s2"], theirs["spectrum_reproduced_m_s2"], rtol=1e-9)
        assert mine["outside_band"] == theirs["outside_band"]
        assert mine["peak_acceleration_ratio"] == pytest.approx(theirs["peak_acceleration_ratio"], rel=1e-9)
    _check_report(report_html(report, {}), checked)


@pytest.mark.slow
def test_scorecard_of_a_five_story_building_with_story_heights(five_story):
    problem, design, data, page = five_story
    scorecard = data["scorecard"]
    assert [entry["floor"] for entry in scorecard["floors"]] == [1, 2, 3, 4, 5]
    assert scorecard["drift_unit"] == "ratio" and "story heights from [building] story_heights" in page
    _check_against_independent(problem, design, scorecard)
    _check_report(page, scorecard)
    # The drift ratios of the table are the JSON's, in %.
    _, rows = _section_rows(page)
    roof = next(entry for entry in scorecard["floors"] if entry["floor"] == 5)
    expected = f"{100 * roof['peak_drift_ratio_reproduced']:.3f} / {100 * roof['peak_drift_ratio_target']:.3f}"
    assert rows["floor 5 (roof)"][7] == expected
