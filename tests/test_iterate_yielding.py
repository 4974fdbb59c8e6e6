"""Yielding plants (issue 21, item 4): the lab plays a plant with ``[building.hysteresis]`` through the
nonlinear coupled model (checked against solve_ivp), and iterating on such a plant whose yield drift
differs from the model's re-fits it and reaches the true-plant design's fidelity within a few runs."""

from __future__ import annotations

import dataclasses
import io
import json
from pathlib import Path

import numpy as np
import pytest

from lsss_opt import Building, Shaker, from_array
from lsss_opt.design import (
    IterationStatus,
    design_command,
    iterate_command,
    iteration_html,
    iteration_json,
    write_command_csv,
)
from lsss_opt.design.iterate._yielding import scaled_yield, yielding_model, yielding_target
from lsss_opt.design.nonlinear import design_nonlinear
from lsss_opt.errors import InputError
from lsss_opt.hysteresis import parse_hysteresis
from lsss_opt.lab import Ambient, Command, Plant, load_plant, simulate_test
from lsss_opt.nonlinear import nonlinear_coupled_model, play_nonlinear, play_reference
from lsss_opt.problem import problem_from_mapping

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
#: SCP steps of the designs the loop starts from and compares with (13 to converge to 1 %; 6 keep the test short).
MAX_DESIGN_STEPS = 6
#: Seconds of El Centro in the iteration's record (then a 1 s quiet tail and a 0.5 s post-roll).
SECONDS = 2.0
SHAKER = Shaker.preset("nees-ucla")


def _yielding_problem(*, yield_drift: str, scale: float, seconds: float, tail: float = 1.0):
    """A three-story shear building of this test's own (28/26/22 t, 42/36/28 MN/m, 3 %), its first story
    Bouc-Wen (n = 2, alpha = 0.1), the NEES@UCLA shaker on the roof, El Centro's first seconds."""
    data = {
        "title": "yielding three-story frame",
        "building": {
            "model": "shear",
            "story_masses": [28, 26, 22],
            "mass_unit": "t",
            "story_stiffnesses": [42, 36, 28],
            "stiffness_unit": "MN/m",
            "damping": 0.03,
            "hysteresis": {"stories": [1], "yield_drift": yield_drift, "post_yield_ratio": 0.1, "exponent": 2},
        },
        "ground_motion": {"file": "data/elcentro_1940_ns_g_dt0.02.txt", "format": "two-column", "unit": "g"},
        "shaker": {"preset": "nees-ucla", "floor": 3},
        "design": {"time_step": "0.01 s", "quiet_tail": "1 s", "post_roll": "0.5 s"},
    }
    data["ground_motion"]["scale"] = scale
    problem = problem_from_mapping(data, base_dir=PROBLEMS)
    dt = problem.design.time_step
    motion = from_array(problem.ground_motion.acceleration[: int(seconds / dt)], time_step=dt, unit="m/s**2")
    return dataclasses.replace(problem, ground_motion=motion.padded(tail))


def test_a_yielding_plant_records_what_solve_ivp_plays() -> None:
    building = Building.from_shear([20e3, 18e3], [30e6, 24e6], 0.03)
    hysteresis = parse_hysteresis({"yield_drift": "0.4 mm", "exponent": 2, "post_yield_ratio": 0.05}, n_stories=2)
    plant = Plant(building, SHAKER, 2, hysteresis=hysteresis)
    dt = 0.01
    time = np.arange(151) * dt
    command = 0.02 * np.sin(2 * np.pi * 2.2 * time) * np.sin(np.pi * time / time[-1]) ** 2
    recording = simulate_test(plant, Command(command, dt), rate=200, start_delay=0.2)
    model = nonlinear_coupled_model(building, hysteresis, SHAKER, shaker_floor=2)
    fine_time, outputs = play_reference(model, command, dt, fine_factor=4, rtol=1e-8, method="LSODA")
    drift = outputs["drift1"]
    assert np.max(np.abs(drift)) > 2.0 * 0.4e-3  # it yields: ductility over 2
    recorded = recording.time - 0.2
    inside = (recorded >= 0) & (recorded <= time[-1])
    for name in ("a1", "a2", "stroke", "force", "flow"):
        reference = np.interp(recorded[inside], fine_time, outputs[name])
        error = np.max(np.abs(recording.channel(name)[inside] - reference))
        assert error < 2e-4 * np.max(np.abs(reference)), name
    # the linear plant (the same building without its hysteresis) records something else
    linear = simulate_test(Plant(building, SHAKER, 2), Command(command, dt), rate=200, start_delay=0.2)
    difference = np.max(np.abs(linear.channel("a1")[inside] - recording.channel("a1")[inside]))
    assert difference > 0.1 * np.max(np.abs(recording.channel("a1")))


def test_a_yielding_plant_file_and_its_ambient_guard(tmp_path: Path) -> None:
    file = tmp_path / "plant.toml"
    file.write_text(
        '[building]\nmodel = "shear"\nstory_masses = [20, 18]\nmass_unit = "t"\nstory_stiffnesses = [30, 24]\n'
        'stiffness_unit = "MN/m"\ndamping = 0.03\n[building.hysteresis]\nyield_drift = "0.4 mm"\nexponent = 2\n'
    )
    plant = load_plant(file)
    assert plant.hysteresis is not None and plant.hysteresis.yield_drift[0] == pytest.approx(4e-4)
    quiet = simulate_test(plant, Ambient(ground_rms=1e-4, band=(0.5, 20)), duration=10, seed=1)
    assert quiet.channel("a1").std() > 0
    with pytest.raises(InputError, match="plant.hysteresis.*yield drift"):
        simulate_test(plant, Ambient(ground_rms=0.5, band=(0.5, 20)), duration=10, seed=1)


def _design(problem):
    """The SCP design on the problem's own yielding model (:func:`lsss_opt.design.nonlinear.design_nonlinear`,
    verified through solve_ivp), aimed at its own base-excited response."""
    design = design_nonlinear(problem, max_steps=MAX_DESIGN_STEPS)
    assert design.status == "verified", design.message
    return design.command


def _true_nrms(truth, command):
    """Largest floor-displacement NRMS of the true plant (noise-free; the integrator on 8 substeps a step,
    1e-6 of solve_ivp on the drifts) against its own base-excited response, and its peaks over capacity
    (over the post-roll too)."""
    own = yielding_target(truth, truth.hysteresis, "own", "")
    padded = np.concatenate([command, np.zeros(100)])
    played = play_nonlinear(yielding_model(truth), padded, truth.design.time_step, substeps=8)
    n = own.displacement.shape[0]
    nrms = [
        np.linalg.norm(played.outputs[f"x{i}"][:n] - own.displacement[:, i - 1])
        / np.linalg.norm(own.displacement[:, i - 1])
        for i in (1, 2, 3)
    ]
    peaks = {
        kind: np.max(np.abs(played.fine_outputs[kind])) / getattr(truth.shaker, kind)
        for kind in ("stroke", "force", "flow")
    }
    return max(nrms), peaks


@pytest.mark.slow
def test_iterating_on_a_plant_yielding_20_percent_earlier_reaches_the_true_plant_design() -> None:
    """The model's yield drift is 0.25 mm, the plant's 20 % less (0.2 mm: a ductility over 2 under the
    record). The linear design is played, then iterated: the yield drift is re-fitted to each run
    and the next command is the SCP on the re-fitted model with the run's carried error. Within four runs
    the largest floor NRMS on the true plant is within 0.03 of the SCP design made on the true plant,
    and no run exceeds a capacity (the lab would refuse it)."""
    problem = _yielding_problem(yield_drift="0.25 mm", scale=0.05, seconds=SECONDS)
    truth = dataclasses.replace(problem, hysteresis=scaled_yield(problem.hysteresis, 0.8))
    own = yielding_target(truth, truth.hysteresis, "own", "")
    ductility = np.max(np.abs(own.displacement[:, 0])) / truth.hysteresis.yield_drift[0]  # story 1's drift is x1
    assert ductility >= 2.0
    best, best_peaks = _true_nrms(truth, _design(truth))
    assert max(best_peaks.values()) <= 1.0
    plant = Plant.from_problem(truth)
    # Run 0 is the linear design (the problem's model without its hysteresis: design_command), 0.42 on
    # this plant (0.54 on 3 s); from design_nonlinear on the model the loop goes the same way (bench_yieldlab,
    # on 3 s: 0.171).
    command = design_command(dataclasses.replace(problem, hysteresis=None)).command
    history = [_true_nrms(truth, command)[0]]
    assert history[0] > 0.3  # the linear design does not reproduce a yielding building
    for run in range(1, 4):  # runs 1..3 after run 0: four runs
        recording = simulate_test(
            plant, Command(command, problem.design.time_step), noise=0.01, start_delay=0.3, seed=run
        )
        result = iterate_command(problem, command, recording, floors=["a1", "a2", "a3"], iteration=run)
        assert result.playable, result.message
        assert result.hysteresis_fit["yield_drift_factor"] == pytest.approx(0.8, rel=0.02)
        if run == 1:
            with pytest.raises(InputError, match="run_scale.*full-scale"):  # a trial's error does not scale
                iterate_command(problem, command, recording, floors=["a1", "a2", "a3"], run_scale=0.5)
        if run == 1:  # what `lsss-opt iterate` writes: the command and its prediction, the JSON, the report
            table = np.loadtxt(io.StringIO(write_command_csv(result.design)), delimiter=",", skiprows=1)
            np.testing.assert_allclose(table[:, 1], result.command, rtol=1e-9, atol=1e-12)
            written = json.loads(json.dumps(iteration_json(result, problem)))
            assert written["hysteresis_fit"]["used"] and written["status"] == "updated"
            assert "<img" in iteration_html(result, problem, [])
        command = result.command
        value, peaks = _true_nrms(truth, command)
        history.append(value)
        assert max(peaks.values()) <= 1.0, peaks
        if value <= best + 0.03 or result.status is IterationStatus.CONVERGED:
            break
    assert history[-1] <= best + 0.03, (history, best)
