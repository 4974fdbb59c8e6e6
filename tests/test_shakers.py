"""Several shakers, and the model layer they rest on: named signals, one lifting for any number of inputs.

Independent references: a state space built by hand for two identical shakers on one floor equals one shaker of
twice the size (its closed-form H_CSI, Eq. 34); the lifted equalities hold on trajectories from the plain recursion
(:func:`lsss_opt.discretize.simulate`); every command is replayed through the continuous coupled model
(:func:`lsss_opt.design.verify_command`, scipy.signal) on a finer grid than the design's.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import tomllib

from lsss_opt import InputError, design_command, from_array, load_problem
from lsss_opt.capacity import compare_placements, parse_placements
from lsss_opt.csi import coupled_model, h_csi
from lsss_opt.design import design_report, read_command_samples, verify_command, write_command_csv
from lsss_opt.discretize import DiscreteSystem, exact_discretization, simulate
from lsss_opt.export import drive_signal, read_command_csv
from lsss_opt.model import Lifting, Signals, build_design_model, dynamics_constraints
from lsss_opt.problem import problem_from_mapping

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
FIVE = PROBLEMS / "shear5_two_shakers.toml"
THREE = PROBLEMS / "yu2005_two_shakers.toml"


def _variant(path: Path, *, time_step: str | None = None, quiet_tail: str | None = None, **top) -> object:
    data = tomllib.loads(path.read_text())
    if time_step:
        data["design"]["time_step"] = time_step
    if quiet_tail:
        data["design"]["quiet_tail"] = quiet_tail
    data.update(top)
    return problem_from_mapping(data, base_dir=path.parent, source=path)


# ---------------------------------------------------------------- problem files
def test_shakers_tables_give_every_shaker_on_its_floor():
    problem = load_problem(FIVE)
    assert problem.n_shakers == 2 and problem.shaker_floors == (3, 5)
    assert all(shaker.moving_mass == pytest.approx(2268.9, rel=1e-3) for shaker in problem.shakers)
    one = load_problem(PROBLEMS / "yu2005_elcentro.toml")
    assert one.n_shakers == 1 and one.shaker_floors == (3,) and one.other_shakers == ()


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"shakers": [{"preset": "nees-ucla", "floor": 3}, {"preset": "nees-ucla", "floor": 7}]}, "shakers[1].floor"),
        ({"shakers": [{"preset": "nees-ucla", "floor": 0}]}, "shakers[0].floor"),
        ({"shakers": [{"preset": "nees-ucla"}]}, "shakers[0].floor"),
        ({"shakers": [{"preset": "nees-ucla", "floor": 2, "stroke": "ten"}]}, "shakers[0].stroke"),
        ({"shakers": []}, "shakers"),
        ({"shaker": {"preset": "nees-ucla"}}, "shakers"),  # both [shaker] and [[shakers]]
    ],
)
def test_bad_shakers_are_one_clear_error_naming_the_field(change, field):
    with pytest.raises(InputError) as error:
        _variant(FIVE, **change)
    assert error.value.field == field
    assert "\n" not in str(error.value)


@pytest.mark.parametrize("command", [["design"], ["check", "--placements", "3;5"]])
def test_cli_shaker_on_a_missing_floor_exits_2_and_writes_nothing(tmp_path, capsys, command):
    from lsss_opt.cli import main

    text = FIVE.read_text().replace("floor = 5", "floor = 6")
    problem = tmp_path / "bad.toml"
    problem.write_text(text.replace('file = "data/', f'file = "{PROBLEMS}/data/'))
    out = tmp_path / "out"
    # The command line's function in this process: its exit code and stderr (tests/test_cli.py runs processes).
    code = main([command[0], str(problem), *command[1:], "--out", str(out)])
    stderr = capsys.readouterr().err
    lines = stderr.strip().splitlines()
    assert code == 2 and len(lines) == 1, stderr
    assert "shakers[1].floor" in lines[0] and "1..5" in lines[0] and "Traceback" not in stderr
    assert not out.exists()


def test_one_shaker_tools_refuse_several_rather_than_drop_one():
    from lsss_opt import reproduce_table2
    from lsss_opt.lab import Plant

    problem = load_problem(FIVE)
    for call in (lambda: reproduce_table2(problem), lambda: Plant.from_problem(problem)):
        with pytest.raises(InputError) as error:
            call()
        assert error.value.field == "shakers" and "2 shakers" in str(error.value)


def test_iterating_several_shakers_is_refused_before_any_work():
    from lsss_opt.design import iterate_command

    problem = load_problem(FIVE)
    # Neither the command nor the recording is looked at: the refusal comes first.
    with pytest.raises(InputError) as error:
        iterate_command(problem, np.zeros(3), None, floors=["a1"])
    assert error.value.field == "shakers" and "2 shakers" in str(error.value)


def test_placements_parse_and_refuse_missing_floors():
    assert parse_placements("3;5;3,5") == [(3,), (5,), (3, 5)]
    for text in ("3;;5", "3;x"):
        with pytest.raises(InputError, match="--placements"):
            parse_placements(text)
    with pytest.raises(InputError) as error:
        compare_placements(load_problem(FIVE), [(3,), (2, 9)])
    assert error.value.field == "--placements" and "1..5" in str(error.value)


# ---------------------------------------------------------------- the model layer
def test_named_signals_and_the_coupled_model_of_two_shakers():
    problem = load_problem(FIVE)
    model = coupled_model(problem.building, problem.shakers, shaker_floor=problem.shaker_floors)
    assert model.inputs.names == ("x_c1", "x_c2") and model.b.shape == (20, 2)
    assert isinstance(model.states, Signals) and model.states["x_sa2"] == 15
    # Each actuator's reaction loads its own floor only: the force states enter those floors' accelerations.
    force1, force2 = model.states["force1"], model.states["force2"]
    floors_hit = [np.flatnonzero(model.a[5:10, column]) for column in (force1, force2)]
    assert [list(hit) for hit in floors_hit] == [[2], [4]]  # a shear building's mass is diagonal
    mass = problem.building.mass
    reaction = mass @ model.a[5:10][:, [force1, force2]]
    assert np.allclose(reaction, -np.eye(5)[:, [2, 4]], atol=1e-12)
    with pytest.raises(InputError, match="x_sa3"):
        model.states["x_sa3"]
    design = build_design_model(problem)
    assert design.shaker_floors == (3, 5) and design.limit_outputs[:3] == ("stroke1", "force1", "flow1")
    assert [design.state_names[i] for pair in design.rest_pairs() for i in pair] == [
        "x_sa1", "x3", "v_sa1", "v3", "x_sa2", "x5", "v_sa2", "v5",
    ]  # fmt: skip


def test_two_identical_shakers_on_one_floor_are_one_shaker_twice_the_size():
    problem = load_problem(PROBLEMS / "yu2005_elcentro.toml")
    shaker = problem.shaker
    model = coupled_model(problem.building, [shaker, shaker], shaker_floor=[3, 3])
    double = shaker.with_values(
        moving_mass=2 * shaker.moving_mass,
        piston_area=2 * shaker.piston_area,
        volume=2 * shaker.volume,
        flow_gain=2 * shaker.flow_gain,
    )
    frequencies = np.array([0.5, 2.85, 5.0, 9.26, 12.0, 16.4, 25.0])
    expected = h_csi(problem.building, double, shaker_floor=3, frequencies=frequencies)
    s = 2j * np.pi * frequencies
    row = model.output("x_sa1")
    both = model.b.sum(axis=1)  # one command to both
    identity = np.eye(model.a.shape[0])
    response = np.array([model.c[row] @ np.linalg.solve(value * identity - model.a, both) for value in s])
    assert np.allclose(response, expected, rtol=1e-9, atol=0)


def test_one_lifting_for_several_inputs_matches_the_recursion():
    rng = np.random.default_rng(7)
    nz, nu, n_steps = 5, 2, 23
    a = rng.normal(size=(nz, nz))
    a = a / (1.1 * np.max(np.abs(np.linalg.eigvals(a))))
    system = DiscreteSystem(a, rng.normal(size=(nz, nu)), rng.normal(size=(nz, nu)), 0.01, "foh")
    inputs = rng.normal(size=(n_steps + 1, nu))
    inputs[0] = 0.0
    states = simulate(system, inputs)
    e_z, e_u = dynamics_constraints(system, n_steps)
    residual = e_z @ states[1:].ravel() + e_u @ inputs[1:].ravel()
    assert np.max(np.abs(residual)) < 1e-12 * np.max(np.abs(states))
    for segment in (1, 4, 7):
        lifting = Lifting(system, n_steps, segment)
        x = np.zeros(lifting.n_variables)
        for k in range(n_steps + 1):
            x[lifting.input_columns(k)] = inputs[k]
        for start, node in zip(lifting.block_start, [*lifting.node_steps, n_steps], strict=True):
            x[start : start + nz] = states[node]
        got_states, got_inputs = lifting.reconstruct(x)
        assert np.allclose(got_states, states, rtol=0, atol=1e-12) and np.array_equal(got_inputs, inputs)
        for previous_columns, previous, current_columns, current in lifting.dynamics():
            assert np.max(np.abs(previous @ x[previous_columns] + current @ x[current_columns])) < 1e-12
        columns, matrix = lifting.state(n_steps - 2)
        assert np.allclose(matrix @ x[columns], states[n_steps - 2], atol=1e-12)


def test_one_input_lifting_keeps_its_layout():
    system = exact_discretization(np.array([[0.0, 1.0], [-4.0, -0.1]]), np.array([0.0, 1.0]), 0.05, hold="foh")
    lifting = Lifting(system, 10, 4)
    assert lifting.n_inputs == 1 and list(lifting.block_start) == [0, 6, 12, 16]
    assert lifting.input_column(5) == 6 + 2 + 1 and lifting.interior_map(2).shape == (2, 5)


# ---------------------------------------------------------------- designs
def _independent_peaks(problem, design):
    """Each shaker's peaks replayed through the continuous coupled model on a grid 12x finer."""
    check = verify_command(
        problem.building,
        problem.shakers,
        design.command,
        problem.design.time_step,
        shaker_floor=problem.shaker_floors,
        fine_factor=12,
        post_roll=problem.design.post_roll,
    )
    return check


@pytest.mark.slow
def test_paper_building_with_shakers_on_floors_2_and_3(tmp_path):
    problem = _variant(THREE, quiet_tail="2 s")
    # The record's first 12 s (its strong motion) and the 2 s of quiet: what two shakers change is shown there.
    dt = problem.design.time_step
    strong = from_array(problem.ground_motion.acceleration[: int(12.0 / dt)], time_step=dt, unit="m/s**2")
    problem = dataclasses.replace(problem, ground_motion=strong.padded(2.0))
    two = design_command(problem)
    assert two.verified, two.message
    assert two.command.shape == (problem.ground_motion.n_samples, 2)
    check = _independent_peaks(problem, two)
    assert check.within_limits, check.utilization
    for index, shaker in enumerate(problem.shakers):
        prefix = f"shaker{index + 1}."
        assert check.peaks[prefix + "stroke_m"] <= shaker.stroke * (1 + 1e-6)
        assert check.peaks[prefix + "flow_m3_s"] <= shaker.flow * (1 + 1e-6)
        assert check.peaks[prefix + "force_n"] <= shaker.force * (1 + 1e-6)
    # The same floors' responses as the designer's own verification (the two replays agree).
    assert np.allclose(check.displacement, two.displacement, rtol=0, atol=2e-3 * np.max(np.abs(two.displacement)))
    # A roof shaker alone reproduces the record worse at the same scale (paper: NRMS 0.116 on floor 1).
    one = design_command(problem.with_shakers(problem.shaker, 3))
    worst = {label: max(v for k, v in d.nrms.items() if k[0] == "x") for label, d in (("one", one), ("two", two))}
    assert worst["two"] < worst["one"]
    # Outputs: command.csv per shaker, design.json keyed per shaker.
    csv_path = tmp_path / "command.csv"
    csv_path.write_text(write_command_csv(two))
    header = csv_path.read_text().splitlines()[0].split(",")
    assert header == [
        "time_s",
        *[f"{name}{i}_{unit}" for i in (1, 2) for name, unit in (("xc", "m"), ("xsa", "m"), ("xs", "m"),
                                                              ("force", "n"), ("flow", "m3_s"))],
    ]  # fmt: skip
    samples = read_command_samples(csv_path, time_step=problem.design.time_step, n_shakers=2)
    assert samples.shape == two.command.shape and np.allclose(samples, two.command, rtol=1e-9, atol=1e-12)
    step, channels = read_command_csv(csv_path)
    assert list(channels) == ["shaker1", "shaker2"] and step == pytest.approx(problem.design.time_step)
    drive = drive_signal(channels, step, rate=1024.0)
    assert drive.channels == ("shaker1", "shaker2") and drive.samples.shape[1] == 2
    report = json.loads(json.dumps(design_report(two, problem)))
    assert set(report["utilization"]) == {"shaker1", "shaker2"}
    assert report["limits"]["shaker2"]["stroke_m"] == pytest.approx(problem.shakers[1].stroke)
    assert report["peaks"]["shaker1"]["flow_m3_s"] == pytest.approx(two.peaks["shaker1.flow_m3_s"])
    with pytest.raises(InputError, match="2 command column"):
        read_command_samples(csv_path, time_step=problem.design.time_step, n_shakers=1)


def test_one_shaker_keeps_todays_command_columns():
    problem = _variant(PROBLEMS / "yu2005_elcentro.toml", quiet_tail="1 s")
    design = design_command(problem.at_scale(0.05))
    assert design.verified and design.command.ndim == 1
    assert write_command_csv(design).splitlines()[0] == "time_s,xc_m,xsa_m,xs_m,force_n,flow_m3_s"
    assert set(design_report(design, problem)["utilization"]) == {"stroke_m", "force_n", "flow_m3_s"}


@pytest.mark.slow
def test_five_story_two_shakers_beat_one_on_the_roof():
    # The five-story building at 0.02 s on the record's first 12 s (its strong motion) and the file's 4 s of
    # quiet (N = 800, not 1,760): the many designs of two capacity checks at a fifth of the time.
    problem = _variant(FIVE, time_step="0.02 s", quiet_tail="4 s")
    dt = problem.design.time_step
    strong = from_array(problem.ground_motion.acceleration[: int(12.0 / dt)], time_step=dt, unit="m/s**2")
    problem = dataclasses.replace(problem, ground_motion=strong.padded(4.0))
    # The placements' capacity searches are what this compares, each design's limits at 1 - margin (the
    # plausible-plant margin of issue 23 would design most of them two or three times; it is tested in
    # tests/test_design_claims.py).
    problem = dataclasses.replace(problem, design=dataclasses.replace(problem.design, plausible_margin=False))
    comparison = compare_placements(problem, [(5,), (3, 5)], scales=[0.25, 0.4], solver="hpipm")
    roof, both = comparison.placements
    # One record, one scale (0.05): lower largest-floor NRMS with shakers on floors 3 and 5.
    assert both.nrms_max < roof.nrms_max
    assert both.nrms_max < 0.6 * roof.nrms_max
    # And a larger reproducible scale.
    assert roof.report.max_reproducible_scale is not None and both.report.max_reproducible_scale is not None
    assert both.report.max_reproducible_scale > roof.report.max_reproducible_scale
    assert comparison.best() is both
    # Every shaker within its limits between samples on the independent model, at the problem's scale.
    design = both.report.design
    check = _independent_peaks(both.report.problem, design)
    assert check.within_limits and len(check.peaks) == 6, check.utilization
    assert any(value > 0.9 for value in check.utilization.values())  # a limit is reached, and held


@pytest.mark.slow
def test_cli_compares_placements(tmp_path, capsys):
    # In process on the record's first 12 s (its strong motion): the CLI's exit codes from a subprocess are
    # tested in tests/test_cli.py; this checks what check --placements computes and writes.
    from lsss_opt.cli import main

    record = PROBLEMS / "data" / "elcentro_1940_ns_g_dt0.02.txt"
    np.savetxt(tmp_path / record.name, np.loadtxt(record)[:600])
    text = FIVE.read_text().replace('file = "data/', f'file = "{tmp_path.as_posix()}/')
    text = text.replace('time_step = "0.01 s"', 'time_step = "0.02 s"').replace('"18.82 s"', '"2 s"')
    problem = tmp_path / "five.toml"
    problem.write_text(text)
    out = tmp_path / "out"
    argv = ["check", str(problem), "--placements", "5;3,5", "--scales", "0.05", "--solver", "hpipm"]
    assert main([*argv, "--out", str(out)]) == 0
    data = json.loads((out / "placements.json").read_text())
    assert [p["floors"] for p in data["placements"]] == [[5], [3, 5]]
    roof, both = data["placements"]
    assert both["nrms_max"] < roof["nrms_max"]
    assert set(both["capacity_curve"][0]["utilization"]) == {"shaker1", "shaker2"}
    assert set(roof["capacity_curve"][0]["utilization"]) == {"stroke_m", "force_n", "flow_m3_s"}
    table = (out / "placements.txt").read_text().splitlines()
    assert table[0].split()[0] == "floors" and table[2].split()[0] == "5" and table[3].split()[0] == "3,5"
    assert "largest reproducible scale" in capsys.readouterr().out


@pytest.mark.slow
def test_hpipm_stage_form_of_two_commands_agrees_with_clarabel():
    from lsss_opt.design._qp import build_qp, build_tracked_outputs
    from lsss_opt.model import reference_outputs
    from lsss_opt.solvers import Status, solve_qp

    problem = _variant(THREE, quiet_tail="1 s").at_scale(0.3)
    # The record's first 12 s (its strong motion) and the 1 s of quiet: the two solvers' agreement on the stage
    # form is what this checks, on 1,300 steps rather than 3,219.
    dt = problem.design.time_step
    strong = from_array(problem.ground_motion.acceleration[: int(12.0 / dt)], time_step=dt, unit="m/s**2")
    problem = dataclasses.replace(problem, ground_motion=strong.padded(1.0))
    model = build_design_model(problem)
    reference = reference_outputs(problem)
    limits = {}
    for index, shaker in enumerate(problem.shakers):
        limits.update({f"stroke{index + 1}": shaker.stroke, f"force{index + 1}": shaker.force})
        limits[f"flow{index + 1}"] = shaker.flow
    design_qp = build_qp(
        problem,
        model,
        build_tracked_outputs(problem, model, reference),
        limits=limits,
        building_response=reference,
        post_steps=50,
        smoothing_scale=10.0,
        rate_limit=0.8,
    )
    post = design_qp.n_steps + 10  # a post-roll point
    design_qp.add_intersample([("stroke1", 40, 0.5), ("flow2", 100, 0.25), ("force1", post, 0.5)])
    qp = design_qp.program()
    assert qp.stages is not None and qp.stages.input_matrix.shape[1] == 2
    # Without partial condensing: HPIPM's condensed blocks of two commands can stall on this badly scaled QP
    # (raw scale, no unit record amplitude); the designer's chain retries so when it does.
    staged = solve_qp(qp, solver="hpipm", block_size=1)
    tight = solve_qp(qp, solver="clarabel")
    assert staged.status is Status.OPTIMAL and tight.status is Status.OPTIMAL
    assert staged.objective == pytest.approx(tight.objective, rel=1e-6, abs=1e-9)
    assert np.max(qp.A @ staged.x - qp.u) < 1e-6 and np.max(qp.l - qp.A @ staged.x) < 1e-6


@pytest.mark.slow
def test_placements_write_a_page_that_fits_at_1400_px(tmp_path):
    """Issue 24: ``check --placements`` wrote no HTML. Two placements of a 3-story frame on 8 s of El Centro:
    placements.html holds placements.json's numbers and names the best; at 1,400 px nothing overflows or
    overlaps (Chromium)."""
    from browser_helpers import layout, overlaps

    from lsss_opt.cli import main

    np.savetxt(tmp_path / "record.txt", np.loadtxt(PROBLEMS / "data" / "elcentro_1940_ns_g_dt0.02.txt")[:400])
    problem = tmp_path / "problem.toml"
    problem.write_text(
        '[building]\nmodel = "shear"\nstory_masses = [60, 50, 40]\nmass_unit = "t"\n'
        'story_stiffnesses = [120, 100, 80]\nstiffness_unit = "MN/m"\ndamping = 0.04\n'
        '[ground_motion]\nfile = "record.txt"\nformat = "two-column"\nunit = "g"\nscale = 0.3\n'
        '[shaker]\npreset = "nees-ucla"\n[design]\ntime_step = "0.02 s"\nquiet_tail = "3 s"\n'
    )
    out = tmp_path / "out"
    argv = ["check", str(problem), "--placements", "2;3", "--scales", "0.2,0.6", "--threshold", "0.35"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    data = json.loads((out / "placements.json").read_text())
    page = (out / "placements.html").read_text(encoding="utf-8")
    scales = {tuple(p["floors"]): p["max_reproducible_scale"] for p in data["placements"]}
    assert all(scale is not None for scale in scales.values())
    best = max(scales, key=scales.get)
    assert data["best"] == list(best) and f"floor {best[0]}, to {scales[best]:.4g}" in page
    for floors, scale in scales.items():
        assert f"<td>{floors[0]}</td>" in page and f"<td>{scale:.4g}</td>" in page
    assert page.count("data:image/png;base64,") == 1 and "http://" not in page and "https://" not in page
    laid = layout(out / "placements.html", tmp_path, width=1400)
    assert laid["document"] <= laid["window"], laid
    assert all(box["right"] <= laid["window"] for box in laid["boxes"]) and not overlaps(laid["boxes"])
