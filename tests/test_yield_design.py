"""Commands for buildings that yield (issue 21): the SCP design against the best linear design on the
same yielding plant, through the independent integrator; a building that never yields gets the
linear design's command; bad hysteresis input is refused on the command line."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from lsss_opt.nonlinear import nonlinear_building_model, play_reference
from lsss_opt.problem import TrackingWeights, problem_from_mapping

ROOT = Path(__file__).resolve().parents[1]


def _problem(building: dict, hysteresis: dict, *, scale: float, window: tuple[float, float], drift: float = 0.0):
    """A problem on El Centro, its record cut to ``window`` [s] (at 0.02 s, 2 s quiet tail)."""
    mapping = {
        "title": "yielding building",
        "building": {
            "model": "shear",
            "mass_unit": "t",
            "stiffness_unit": "MN/m",
            **building,
            "hysteresis": hysteresis,
        },
        "ground_motion": {"file": "data/elcentro_1940_ns_g_dt0.02.txt", "format": "two-column", "unit": "g"},
        "shaker": {"preset": "nees-ucla", "floor": 3},
        "design": {"time_step": "0.02 s", "quiet_tail": "2 s"},
    }
    problem = problem_from_mapping(mapping, base_dir=ROOT / "problems")
    record = problem.record
    start, end = (round(t / record.time_step) for t in window)
    record = dataclasses.replace(record, acceleration=record.acceleration[start:end] * scale)
    n = problem.building.n_floors
    design = problem.design
    if drift:
        design = dataclasses.replace(design, weights=TrackingWeights((1.0,) * n, (0.0,) * n, (0.0,) * n, (drift,) * n))
    return dataclasses.replace(
        problem,
        record=record,
        ground_motion=record.resampled(design.time_step).padded(design.quiet_tail),
        scale=scale,
        design=design,
    )


@pytest.mark.slow
def test_scp_command_reproduces_a_yielding_building():
    from lsss_opt.design.nonlinear import design_nonlinear

    # Not the building, law, scale, window or weights the SCP was developed on (30/30/25 t, 45/40/30 MN/m,
    # n = 2, El Centro 1-9 s x 0.15).
    problem = _problem(
        {"story_masses": [25, 25, 20], "story_stiffnesses": [35, 30, 25], "damping": 0.04},
        {"stories": [1], "yield_drift": "0.8 mm", "post_yield_ratio": 0.05, "exponent": 1.5},
        scale=0.12,
        window=(2.0, 7.0),
        drift=0.3,
    )
    design = design_nonlinear(problem)
    print(f"SCP: {design.n_steps} steps ({len(design.steps)} tried) in {design.design_time:.1f} s")
    assert design.verified, design.message
    # The target through solve_ivp too (the design's is the package's integrator); the command's response is
    # the design's verification, solve_ivp on the coupled nonlinear model, at the samples.
    dt = problem.design.time_step
    building = nonlinear_building_model(problem.building, problem.hysteresis)
    _, target = play_reference(building, problem.ground_motion.acceleration, dt, fine_factor=1)
    assert np.max(np.abs(target["drift1"])) / 0.8e-3 >= 2.0  # ductility
    predicted = design.predicted
    for floor in ("x1", "x2", "x3"):
        nrms = np.sqrt(np.sum((predicted[floor] - target[floor]) ** 2) / np.sum(target[floor] ** 2))
        assert nrms <= 0.15
        assert nrms <= design.nrms_linear[floor] / 3.0  # the best linear design on the same yielding plant
    for story in ("drift1", "drift2", "drift3"):
        peak, wanted = np.max(np.abs(predicted[story])), np.max(np.abs(target[story]))
        assert abs(peak / wanted - 1.0) <= 0.10
    shaker = problem.shaker
    for key, capacity in (("stroke_m", shaker.stroke), ("force_n", shaker.force), ("flow_m3_s", shaker.flow)):
        assert design.peaks[key] <= capacity  # on the fine grid, over the post-roll too
    assert design.n_steps >= 1 and design.design_time > 0


@pytest.mark.slow
def test_a_building_that_never_yields_gets_the_linear_command():
    from lsss_opt.design.nonlinear import design_nonlinear

    # A sharp law (n = 20) with a yield drift ten times the largest drift: (d / d_y)^20 ~ 1e-20.
    problem = _problem(
        {"story_masses": [30, 30, 25], "story_stiffnesses": [45, 40, 30], "damping": 0.03},
        {"yield_drift": "30 mm", "post_yield_ratio": 0.1, "exponent": 20, "amplitude": "5 mm"},
        scale=0.08,
        window=(0.0, 3.0),
    )
    design = design_nonlinear(problem)
    assert design.verified
    assert max(design.target_drift_peaks.values()) < 0.1 * 0.030
    linear = np.asarray(design.linear.command)
    assert np.linalg.norm(design.command - linear) <= 1e-6 * np.linalg.norm(linear)
    assert design.n_steps == 0 and design.converged
    # The law says it was identified at an RMS drift of 5 mm; this record's is over ten times smaller.
    assert design.amplitude < 0.5e-3 and design.notes[0].startswith("extrapolates")
    # The linear design's own verified NRMS (lsim on the linear model) is what solve_ivp finds on this one.
    for floor, value in design.nrms.items():
        assert value == pytest.approx(design.linear.nrms[floor], rel=1e-4)


SHEAR = (
    'model = "shear"\nstory_masses = [30, 30]\nmass_unit = "t"\nstory_stiffnesses = [40, 30]\nstiffness_unit = "MN/m"'
)
MODAL = (
    'model = "modal"\nfrequencies = [2.0, 6.0]\nmode_shapes = [[0.5, 1.0], [1.0, -0.5]]\n'
    'masses = [1, 1]\nmass_unit = "t"'
)


@pytest.mark.parametrize(
    ("building", "hysteresis", "field"),
    [
        (SHEAR, 'yield_drift = "-1 mm"', "building.hysteresis.yield_drift"),
        (SHEAR, 'yield_drift = "1 mm"\npost_yield_ratio = 1.0', "building.hysteresis.post_yield_ratio"),
        (SHEAR, 'yield_drift = "1 mm"\nexponent = 0.8', "building.hysteresis.exponent"),
        (MODAL + "\nnormalize = true", 'yield_drift = "1 mm"', "building.hysteresis"),
    ],
)
def test_bad_hysteresis_is_refused_before_any_work(tmp_path, capsys, building, hysteresis, field):
    from lsss_opt.cli._main import main

    problem = tmp_path / "problem.toml"
    problem.write_text(
        f"[building]\n{building}\ndamping = 0.03\n[building.hysteresis]\n{hysteresis}\n"
        f'[ground_motion]\nfile = "{ROOT / "problems" / "data" / "elcentro_1940_ns_g_dt0.02.txt"}"\n'
        'format = "two-column"\nunit = "g"\n[shaker]\npreset = "nees-ucla"\nfloor = 2\n[design]\ntime_step = "0.02 s"\n'
    )
    out = tmp_path / "out"
    code = main(["design", str(problem), "--out", str(out)])
    assert code == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and field in lines[0], lines
    assert not out.exists() or not any(out.iterdir())
