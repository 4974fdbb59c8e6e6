"""A test day that can be trusted (issue 23, items 1, 2, 3 and 7): every run on the
virtual lab's plant, which the design model does not equal.

1. the iteration aims at the base-excited response of the building fitted to the run;
2. a recorded flow channel over its capacity is read (without ``--flow``) and refused;
3. the next command's played peaks are within its predicted peaks plus their stated errors;
7. an update that predicts no gain beyond the tolerance is ``converged``: exit 0, the
   command kept and written again.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from test_iterate import UNTUNED, _reference_design, _short, play, true_plant

from lsss_opt import Building, from_array, load_problem
from lsss_opt.cli import main
from lsss_opt.design import IterationStatus, design_command, iterate_command, verify_command, write_command_csv
from lsss_opt.lab import Plant
from lsss_opt.metrics import floor_errors
from lsss_opt.model import base_response
from lsss_opt.recording import write_recording

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"

#: The paper's example on the first 6 s of El Centro with a 2 s quiet tail (as ``_short``), as a file.
SHORT_TOML = """
title = "Yu et al. (2005), El Centro first 6 s x {scale}"
[building]
model = "modal"
frequencies = [2.85, 9.26, 16.4]
mode_shapes = [[0.643, 1.719, -1.816], [1.479, 1.251, 1.707], [2.016, -1.466, -0.673]]
mass_normalized_unit = "kip*s**2/in"
damping = 0.05
[ground_motion]
file = "{record}"
format = "two-column"
unit = "g"
scale = {scale}
[shaker]
preset = "nees-ucla"
floor = 3
{shaker}
[design]
time_step = "0.01 s"
quiet_tail = "2 s"
"""


@pytest.fixture(scope="module")
def record_file(tmp_path_factory):
    lines = (PROBLEMS / "data" / "elcentro_1940_ns_g_dt0.02.txt").read_text().splitlines()
    path = tmp_path_factory.mktemp("record") / "elcentro_6s.txt"
    path.write_text("\n".join(lines[:300]) + "\n")
    return path


def _problem_file(folder, record, *, scale=0.15, shaker=""):
    path = folder / f"problem_{scale}_{abs(hash(shaker)) % 1000}.toml"
    path.write_text(SHORT_TOML.format(record=record.as_posix(), scale=scale, shaker=shaker))
    return path


def _own_nrms(plant, problem, command):
    """Largest floor displacement NRMS of the plant's response to the command (noise-free, true timing)
    against the plant's own base-excited response: the test's real goal."""
    dt = problem.design.time_step
    played = verify_command(plant.building, plant.shaker, command, dt, shaker_floor=plant.shaker_floor)
    own = dataclasses.replace(problem, building=plant.building)
    states, acceleration = base_response(own, problem.ground_motion.acceleration)
    n = problem.building.n_floors
    errors = floor_errors(states[1:, :n], played.displacement[1:], acceleration[1:], played.acceleration[1:])
    return max(value for key, value in errors.items() if key[0] == "x")


def _iterate_cli(problem_path, run, out, *extra):
    return main(
        [
            "iterate",
            str(problem_path),
            "--command",
            str(run / "command.csv"),
            "--measured",
            str(run / "recording.csv"),
            "--floors",
            "a1,a2,a3",
            "--out",
            str(out),
            "--quiet",
            *extra,
        ]
    )


def _write_run(folder, design, recording):
    folder.mkdir()
    (folder / "command.csv").write_text(write_command_csv(design))
    write_recording(recording, folder / "recording.csv")
    return folder


# ------------------------------------------------------------------ 2: the recorded flow is read by default
def test_a_recorded_flow_over_capacity_is_refused_without_naming_the_channel(tmp_path, record_file, capsys):
    # A command designed for a 97 gpm pump played on the 90 gpm one the problem file states: the
    # stroke binds at 0.98 (0.99 as recorded, within its noise allowance), the recorded flow peaks
    # 6 % over the capacity. Without --flow the flow channel is read, and the run is refused.
    optimistic = load_problem(_problem_file(tmp_path, record_file, scale=0.3, shaker='flow = "97 gpm"'))
    design = design_command(optimistic)
    assert design.verified and design.utilization["flow_m3_s"] > 0.97
    problem_path = _problem_file(tmp_path, record_file, scale=0.3)
    problem = load_problem(problem_path)
    recording = play(true_plant(problem), design.command, 0.01, seed=4, check=False)
    flow_peak = float(np.max(np.abs(recording.channel("flow")))) / problem.shaker.flow
    stroke_peak = float(np.max(np.abs(recording.channel("stroke")))) / problem.shaker.stroke
    assert flow_peak > 1.04 and stroke_peak < 1.0 + 0.5 * problem.design.margin
    run = _write_run(tmp_path / "run0", design, recording)
    out = tmp_path / "next"
    assert _iterate_cli(problem_path, run, out) == 3
    error = capsys.readouterr().err
    assert "refused (run_exceeded)" in error and "oil flow (channel 'flow')" in error and " lpm > " in error
    assert f"{flow_peak:.3f} of capacity" in error and "stroke" not in error.split("exceeded a limit")[1]
    assert "flow_m3_s" not in error  # issue 24: the design report's words and units, not raw keys and SI
    assert not out.exists()
    # The same through the API: the check states each allowance, none wider than the margin.
    result = iterate_command(problem, design.command, recording, floors=["a1", "a2", "a3"])
    assert result.status is IterationStatus.RUN_EXCEEDED and result.run_check.over == ("flow_m3_s",)
    assert result.channels["flow"] == "flow" and result.flow_source.startswith("measured")
    for key, allowance in result.run_check.allowance.items():
        assert 0 < allowance <= problem.design.margin * result.limits[key] * (1 + 1e-12), key


def test_an_estimated_flow_states_its_allowance_and_that_it_exceeds_the_margin(short_problem, short_design):
    # No flow channel: the estimate's uncertainty (4.5 sigma of its noise + 3 % for the model's oil
    # stiffness) is wider than the 2 % margin; the guard allows only the margin and says so.
    recording = play(true_plant(short_problem), short_design.command, 0.01, seed=5)
    without_flow = recording.select([name for name in recording.channels if name != "flow"])
    result = iterate_command(
        short_problem, short_design.command, without_flow, floors=["a1", "a2", "a3"], model_update=False
    )
    check = result.run_check
    assert check.sources["flow_m3_s"].startswith("estimated") and check.capped["flow_m3_s"]
    assert check.uncertainty["flow_m3_s"] > 0.03 * short_problem.shaker.flow
    assert check.allowance["flow_m3_s"] == pytest.approx(short_problem.design.margin * short_problem.shaker.flow)
    assert any(note.startswith("oil flow") and "wider than the 2.0% margin" in note for note in check.notes)


# ------------------------------------------------------------------ 7: converged is not refused
@pytest.mark.slow
def test_a_converged_update_exits_zero_keeps_the_command_and_writes_it_again(tmp_path, record_file, capsys):
    # On a plant that is its model, a design is already the optimum: the best update predicts the
    # run's own objective within 1 %, so the loop has converged. Exit 0, the command kept, every
    # file written, said so; the next iteration numbers itself from it.
    problem_path = _problem_file(tmp_path, record_file)
    problem = load_problem(problem_path)
    design = design_command(problem)
    plant = Plant(problem.building, problem.shaker, problem.shaker_floor)
    run = _write_run(tmp_path / "run0", design, play(plant, design.command, 0.01, noise=0.0, seed=1))
    out = tmp_path / "run1"
    assert _iterate_cli(problem_path, run, out, "--delay", "0.3", "--no-model-update") == 0
    printed = capsys.readouterr().out
    assert "converged" in printed and "the command is kept" in printed
    report = json.loads((out / "iteration.json").read_text())
    assert report["status"] == "converged" and report["iteration"] == 1
    assert abs(report["objective_predicted"] - report["objective_measured"]) <= 0.01 * report["objective_measured"]
    kept = np.loadtxt(out / "command.csv", delimiter=",", skiprows=1)[:, 1]
    assert np.max(np.abs(kept - design.command)) <= 1e-9 * np.max(np.abs(design.command))
    assert "converged" in (out / "report.html").read_text()


# ------------------------------------------------------------------ 1: the target is the fitted building's response
FIVE_STORY_SECONDS = (2.0, 12.0)


def _five_story(tmp_path):
    path = tmp_path / "five.toml"
    path.write_text(UNTUNED.format(record=(PROBLEMS / "data" / "RSN808_LOMAP_TRI000.AT2").as_posix()))
    problem = load_problem(path)
    dt = problem.design.time_step
    first, last = (int(t / dt) for t in FIVE_STORY_SECONDS)
    motion = from_array(problem.ground_motion.acceleration[first:last], time_step=dt, unit="m/s**2")
    problem = dataclasses.replace(problem, ground_motion=motion.padded(3.0))
    springs = np.array([70, 64, 58, 50, 42]) * 1e6 * (1 + np.array([-0.12, -0.04, 0.03, -0.09, -0.06]))
    stiffness = np.diag(springs + np.append(springs[1:], 0.0)) - np.diag(springs[1:], 1) - np.diag(springs[1:], -1)
    building = Building.from_matrices(problem.building.mass, stiffness, damping_ratios=0.045)
    s = problem.shaker
    plant = Plant(
        building,
        s.with_values(bulk_modulus=0.8 * s.bulk_modulus, flow_gain=0.93 * s.flow_gain, delay=0.002),
        problem.shaker_floor,
    )
    return problem, plant


@pytest.fixture(scope="module")
def short_problem(paper_problem):
    return _short(paper_problem)


@pytest.fixture(scope="module")
def short_design(short_problem):
    design = design_command(short_problem)
    assert design.verified
    return design


@pytest.mark.slow
@pytest.mark.parametrize("case", ["paper", "five-story"])
def test_after_one_fit_the_update_aims_at_the_buildings_own_response(case, short_problem, short_design, tmp_path):
    if case == "paper":
        problem, design = short_problem, short_design
        plant = true_plant(problem)
    else:
        problem, plant = _five_story(tmp_path)
        design = design_command(problem)
    floors = [f"a{i + 1}" for i in range(problem.building.n_floors)]
    assert design.verified
    recording = play(plant, design.command, problem.design.time_step, seed=11)
    fitted = iterate_command(problem, design.command, recording, floors=floors)
    old = iterate_command(problem, design.command, recording, floors=floors, target="problem")
    for result in (fitted, old):
        assert result.updated, result.message
        assert result.plant_fit.used and set(result.targets) == {"fitted", "problem"}
    assert fitted.target == "fitted" and old.target == "problem"
    assert fitted.measured_nrms == old.measured_nrms_by_target["fitted"]

    def largest(values):
        return max(value for key, value in values.items() if key[0] == "x")

    # Against the fitted building's own response: the update's prediction falls below the first design's run.
    before = largest(fitted.measured_nrms_by_target["fitted"])
    assert largest(fitted.predicted_nrms_by_target["fitted"]) < before
    # The problem model's response is not the building's: aiming at it moves away from the building's.
    assert largest(old.predicted_nrms_by_target["fitted"]) > before
    # On the true plant, against its own base-excited response (the real goal).
    first, aimed, at_the_model = (_own_nrms(plant, problem, c) for c in (design.command, fitted.command, old.command))
    print(
        f"{case}: own-response NRMS: design {first:.4f}, fitted target {aimed:.4f}, problem target {at_the_model:.4f}"
    )
    # As good as a design made on the true plant for its own response (without the valve delay's states).
    best = max(_reference_design(problem, plant).values())
    assert aimed < first and aimed <= best + 0.02
    assert aimed < 0.5 * at_the_model
    # The fitted building's response is the true one's within what the fit leaves.
    assert largest(fitted.predicted_nrms_by_target["fitted"]) == pytest.approx(aimed, abs=0.03)


# ------------------------------------------------------------------ 3: played peaks within the predicted bound
@pytest.mark.slow
@pytest.mark.parametrize("case", ["paper x 0.3", "five-story"])
def test_a_half_scale_trial_predicts_the_full_scale_peaks_within_their_errors(case, short_problem, tmp_path):
    # The case: a 50 % trial, then the update for full scale. Before, the prediction said
    # 0.980 of every capacity and the lab stopped the full-scale run at flow 1.024 (the loop's
    # resonance with the valve delay, between the samples, and the change's model error).
    if case == "paper x 0.3":
        problem = short_problem.at_scale(0.3)
        plant = true_plant(problem)
    else:  # Loma Prieta x 0.3: the stroke and flow bind
        problem, plant = _five_story(tmp_path)
        problem = problem.at_scale(0.3)
    floors = [f"a{i + 1}" for i in range(problem.building.n_floors)]
    dt = problem.design.time_step
    design = design_command(problem)
    assert design.verified and max(design.utilization.values()) > 0.97
    trial = play(plant, design.command, dt, level=0.5, seed=12)
    result = iterate_command(problem, design.command, trial, floors=floors, run_scale=0.5)
    assert result.updated, result.message
    full = play(plant, result.command, dt, noise=0.0, rate=1000.0, check=False)
    margin = problem.design.margin
    for name, key in (("stroke", "stroke_m"), ("force", "force_n"), ("flow", "flow_m3_s")):
        capacity = result.limits[key]
        played = float(np.max(np.abs(full.channel(name))))
        print(
            f"{case} {key}: predicted {result.utilization[key]:.4f} + {result.predicted_peak_error[key] / capacity:.4f}"
            f" = {result.predicted_peak_bound[key] / capacity:.4f}, played {played / capacity:.4f}"
        )
        assert played <= result.predicted_peak_bound[key], key
        assert result.predicted_peak_bound[key] <= capacity * (1 - margin) * (1 + 1e-3), key
