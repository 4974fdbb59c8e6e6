"""The building-side limits (issue 19): ``[limits] story_drift_ratio`` and ``floor_acceleration``.

On the bundled five-story problem (its building and story heights, the first seconds of its
record), a limit set to 70 % of what the design without it reaches is held: the design is
verified, and an independent replay (scipy's lsim on the continuous coupled model, the
command linearly interpolated, on a grid eight times finer than the design's, post-roll
included: exact for that input) finds the limited quantity within it; the capacity check's
capacity.json names it as binding at the largest reproducible scale (the file's margin alone: with
``plausible_margin`` the sensitivity table sizes each limit's margin, and a drift ratio's is wide).
Bad inputs are one-line errors before any work.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from lsss_opt.csi import coupled_model
from lsss_opt.design import design_command
from lsss_opt.limits import LimitSettings
from lsss_opt.problem import load_problem

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "problems" / "shear5_drift.toml"
RECORD = ROOT / "problems" / "data" / "elcentro_1940_ns_g_dt0.02.txt"
SECONDS = 5.0


CHECK_SCALES = "0.07,0.09,0.11,0.13"
HEIGHTS = 'story_heights = ["4.0 m", "3.5 m", "3.5 m", "3.5 m", "3.5 m"]'


def _write_problem(folder: Path, limits: str = "", heights: str = HEIGHTS) -> Path:
    """The bundled building and shaker, the record's first seconds, the given [limits] lines."""
    lines = RECORD.read_text().splitlines()
    record = folder / "record.txt"
    record.write_text("\n".join(line for line in lines if float(line.split()[0]) <= SECONDS) + "\n")
    text = BUNDLED.read_text()
    text = text.replace('file = "data/elcentro_1940_ns_g_dt0.02.txt"', f'file = "{record.name}"')
    text = text.replace(HEIGHTS, heights)
    head, _, tail = text.partition("[limits]")
    tail = tail[tail.index("[design]") :]
    path = folder / "problem.toml"
    section = "[limits]\n" + limits + "\n\n" if limits else ""
    # The margin is the file's 2 % alone (no plausible-plant sizing), so a held limit sits at 0.98 of it.
    design = tail.replace('quiet_tail = "4 s"', 'quiet_tail = "2 s"\nplausible_margin = false')
    design = design.replace('time_step = "0.01 s"', 'time_step = "0.02 s"')
    path.write_text(head + section + design)
    return path


def _replay(problem, command: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Floor displacements [m] and accelerations [m/s^2] of the continuous coupled model under the
    command played linearly between samples and held 2 s after, on a grid dt / 8: scipy's lsim with
    linear interpolation, exact for this piecewise-linear input (it agreed with an RK45 solve_ivp at
    rtol 1e-9 to 2e-7 of the peaks, at a fifth of the time)."""
    from scipy.signal import lsim

    model = coupled_model(problem.building, problem.shaker, shaker_floor=problem.shaker_floor)
    dt = problem.design.time_step
    samples = np.arange(command.size) * dt
    grid = np.arange(0.0, samples[-1] + 2.0, dt / 8)
    inputs = np.interp(grid, samples, command)
    _, outputs, _ = lsim((model.a, model.b[:, :1], model.c, model.d[:, :1]), inputs, grid, interp=True)
    n = problem.building.n_floors
    x = outputs[:, [model.output(f"x{i + 1}") for i in range(n)]]
    a = outputs[:, [model.output(f"a{i + 1}") for i in range(n)]]
    return x, a


def _drift_ratios(problem, x: np.ndarray) -> np.ndarray:
    below = np.hstack([np.zeros((x.shape[0], 1)), x[:, :-1]])
    return np.max(np.abs(x - below), axis=0) / np.array(problem.limits.story_heights)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("building_limits")


@pytest.fixture(scope="module")
def free_design(folder):
    """The design without building limits."""
    problem = load_problem(_write_problem(folder))
    design = design_command(problem)
    assert design.verified
    return problem, design


@pytest.fixture(scope="module")
def free(free_design):
    """The design without building limits and its replayed peaks: largest drift ratio, acceleration."""
    problem, design = free_design
    x, a = _replay(problem, design.command)
    return problem, float(np.max(_drift_ratios(problem, x))), float(np.max(np.abs(a)))


def _limited(folder: Path, name: str, limits: str):
    (folder / name).mkdir()
    path = _write_problem(folder / name, limits)
    problem = load_problem(path)
    design = design_command(problem)
    return path, problem, design


@pytest.mark.slow
def test_drift_ratio_held_and_binding(free, folder):
    problem, largest, _ = free
    limit = 0.7 * largest
    _, problem, design = _limited(folder, "drift", f"story_drift_ratio = {limit!r}")
    assert design.verified, design.message
    x, _ = _replay(problem, design.command)
    replayed = float(np.max(_drift_ratios(problem, x)))
    assert replayed <= limit * (1 + 1e-4), (replayed, limit)
    assert replayed >= 0.9 * limit  # it is held at the limit, not far below it
    assert max(design.utilization[f"story{i}.drift_ratio"] for i in range(1, 6)) >= 0.97
    capacity = _capacity(problem)
    best = capacity["max_reproducible_scale"]
    point = next(p for p in capacity["capacity_curve"] if p["scale"] == best)
    assert any(key.endswith(".drift_ratio") for key in point["binding"]), point["binding"]
    assert "drift ratio" in " ".join(capacity["summary"])


@pytest.mark.slow
def test_floor_acceleration_held_and_binding(free, folder):
    problem, _, largest = free
    limit = 0.7 * largest
    _, problem, design = _limited(folder, "acceleration", f'floor_acceleration = "{limit:.6g} m/s**2"')
    limit = float(f"{limit:.6g}")
    assert design.verified, design.message
    _, a = _replay(problem, design.command)
    replayed = float(np.max(np.abs(a)))
    assert replayed <= limit * (1 + 1e-4), (replayed, limit)
    assert replayed >= 0.9 * limit
    capacity = _capacity(problem)
    point = next(p for p in capacity["capacity_curve"] if p["scale"] == capacity["max_reproducible_scale"])
    assert any(key.endswith(".acceleration_m_s2") for key in point["binding"]), point["binding"]
    assert "acceleration" in " ".join(capacity["summary"])


def _capacity(problem) -> dict:
    """What ``lsss-opt check --scales CHECK_SCALES`` writes to capacity.json, from the Python front door (the
    CLI's own files are tests/test_cli.py's; its figures are most of its time). A grid around the bundled
    record's answer (about 0.1) instead of the default search: those scales only, the largest that passes
    is the answer."""
    from lsss_opt.capacity import capacity_json, check_capacity

    report = check_capacity(problem, scales=[float(scale) for scale in CHECK_SCALES.split(",")])
    return json.loads(json.dumps(capacity_json(report)))


def _cli(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "lsss_opt.cli", *args], capture_output=True, text=True, env=env)


@pytest.mark.parametrize(
    ("limits", "heights", "field"),
    [
        ("story_drift_ratio = [0.002, 0.002, 0.002, 0.002, 0.002, 0.002]", None, "limits.story_drift_ratio[5]"),
        ('floor_acceleration = "-0.3 g"', None, "limits.floor_acceleration"),
        ("floor_acceleration = 0.3", None, "limits.floor_acceleration"),
        ("story_drift_ratio = 0", None, "limits.story_drift_ratio"),
        ("story_drift_ratio = -0.002", None, "limits.story_drift_ratio"),
        ("story_drift_ratio = 0.002", 'story_heights = ["4 m", "3.5 m"]', "building.story_heights"),
        ("story_drift_ratio = 0.002", "", "limits.story_drift_ratio"),
        ('floor_acceleration = "0.3 m"', None, "limits.floor_acceleration"),
    ],
)
def test_bad_limits_refused_before_any_work(tmp_path, capsys, limits, heights, field):
    from lsss_opt.cli import main

    path = _write_problem(tmp_path, limits, **({} if heights is None else {"heights": heights}))
    out = tmp_path / "out"
    assert main(["design", str(path), "--out", str(out)]) == 2
    stderr = capsys.readouterr().err
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in stderr, stderr
    assert not out.exists()


def test_bad_limit_is_one_line_and_exit_2_from_the_command_line_process(tmp_path):
    path = _write_problem(tmp_path, 'floor_acceleration = "-0.3 g"')
    out = tmp_path / "out"
    run = _cli("design", str(path), "--out", str(out))
    assert run.returncode == 2, run.stderr
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "limits.floor_acceleration" in lines[0] and "Traceback" not in run.stderr
    assert not out.exists()


def test_limits_parsed_in_si():
    problem = load_problem(BUNDLED)
    assert problem.limits.story_heights == (4.0, 3.5, 3.5, 3.5, 3.5)
    assert problem.limits.story_drift_ratio == (0.0006,) * 5
    assert problem.limits.floor_acceleration == pytest.approx((0.5 * 9.80665,) * 5)


def test_overload_stop_refuses_a_run_over_a_building_limit():
    """Iterate's run check on a run's floor traces against the building-side limits."""
    from lsss_opt.design.iterate._run import building_overload

    problem = load_problem(BUNDLED)
    t = np.arange(0, 2, 0.01)
    x = np.column_stack([np.sin(2 * np.pi * t) * 1e-3 * (i + 1) for i in range(5)])  # 1 mm a story
    a = np.zeros_like(x)
    heights = (3.5,) * 5
    within = replace(problem, limits=LimitSettings(story_drift_ratio=(1e-3 / 3.5 * 1.01,) * 5, story_heights=heights))
    assert building_overload(within, x, a) is None
    over = replace(problem, limits=LimitSettings(story_drift_ratio=(1e-3 / 3.5 * 0.9,) * 5, story_heights=heights))
    message = building_overload(over, x, a)
    assert message is not None and "drift ratio" in message
    shaking = replace(problem, limits=LimitSettings(floor_acceleration=(1.0,) * 5))
    assert building_overload(shaking, None, a + 0.99) is None
    assert "floor 1 acceleration" in building_overload(shaking, None, a + 1.01)


@pytest.mark.slow
def test_lab_refuses_a_simulated_run_over_a_building_limit(free_design, free):
    """The virtual lab's overload stop: the free design's command played on its plant, with a
    limit below what it does (refused) and above (recorded, the floors' channels only)."""
    from lsss_opt.lab import CapacityExceeded, Command, Plant, simulate_test

    problem, design = free_design
    _, drift, acceleration = free
    command = Command(design.command, problem.design.time_step)
    heights = problem.limits.story_heights
    for limits, word in (
        (LimitSettings(story_drift_ratio=(0.9 * drift,) * 5, story_heights=heights), "drift ratio"),
        (LimitSettings(floor_acceleration=(0.9 * acceleration,) * 5), "acceleration"),
    ):
        plant = Plant.from_problem(replace(problem, limits=limits))
        with pytest.raises(CapacityExceeded, match=word):
            simulate_test(plant, command, rate=200)
    relaxed = LimitSettings(
        story_drift_ratio=(1.1 * drift,) * 5, floor_acceleration=(1.1 * acceleration,) * 5, story_heights=heights
    )
    recording = simulate_test(Plant.from_problem(replace(problem, limits=relaxed)), command, rate=200)
    assert recording.channels == ("a1", "a2", "a3", "a4", "a5", "stroke", "force", "flow")


@pytest.mark.slow
def test_iterate_refuses_a_run_over_a_floor_acceleration_limit(free_design, free):
    """Iterate's run check: a (simulated) run whose floors' recorded accelerations exceed the
    problem's floor_acceleration is refused, before any model update or design."""
    from lsss_opt.design import iterate_command
    from lsss_opt.design.iterate._result import IterationStatus
    from lsss_opt.lab import Command, Plant, simulate_test

    problem, design = free_design
    _, _, acceleration = free
    recording = simulate_test(Plant.from_problem(problem), Command(design.command, problem.design.time_step), rate=200)
    floors = [f"a{i + 1}" for i in range(5)]
    limited = replace(problem, limits=LimitSettings(floor_acceleration=(0.8 * acceleration,) * 5))
    result = iterate_command(limited, design.command, recording, floors=floors, delay=0.0)
    assert result.status is IterationStatus.RUN_EXCEEDED, result.message
    assert "acceleration" in result.message and "building limit" in result.message
