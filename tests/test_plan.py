"""Buildings in plan (issue 20): the plan model, shakers anywhere, both components, tracking in plan.

Each design runs on a short window (the records' first seconds at the design step) to stay lean; the
independent replay is written here from the floors' masses, the elements and the shaker's equations,
not from the package's matrices.
"""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import lsss_opt
from lsss_opt.design import design_command
from lsss_opt.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = ROOT / "problems" / "plan4_eccentric.toml"
G = 9.80665


def _window(problem, samples: int):
    """The problem on the first ``samples`` design samples of both components (a short test window)."""
    x = dataclasses.replace(problem.ground_motion, acceleration=problem.ground_motion.acceleration[:samples])
    changes = {"ground_motion": x}
    if problem.ground_motion_y is not None:
        y = problem.ground_motion_y.acceleration[:samples]
        changes["ground_motion_y"] = dataclasses.replace(problem.ground_motion_y, acceleration=y)
    return dataclasses.replace(problem, **changes)


def _one_shaker_x(problem):
    shaker = dataclasses.replace(problem.shaker, at=(0.0, 0.0), direction=(1.0, 0.0))
    return dataclasses.replace(problem, shaker=shaker, shaker_floor=4, other_shakers=())


@pytest.fixture(scope="module")
def eccentric():
    problem = _window(lsss_opt.load_problem(BUNDLED), 450)
    return problem, design_command(problem, progress=None)


# ---------------------------------------------------------------------------------------------- the model
def _independent_matrices():
    """M, K of the bundled building written from its floors and elements (module docstring of plan.py)."""
    m, lx, ly = 60e3, 20.0, 12.0
    inertia = m * (lx**2 + ly**2) / 12.0
    elements = [
        ((0.0, 6.0), 25e6, 0.0),
        ((0.0, -6.0), 25e6, 0.0),
        ((10.0, 0.0), 0.0, 17.5e6),
        ((-10.0, 0.0), 0.0, 32.5e6),
    ]
    story = np.zeros((3, 3))
    for (px, py), kx, ky in elements:
        story += kx * np.outer([1, 0, -py], [1, 0, -py]) + ky * np.outer([0, 1, px], [0, 1, px])
    n = 4
    stiffness = np.zeros((3 * n, 3 * n))
    for i in range(n):
        top = slice(3 * i, 3 * i + 3)
        stiffness[top, top] += story
        if i:
            below = slice(3 * i - 3, 3 * i)
            stiffness[below, below] += story
            stiffness[top, below] -= story
            stiffness[below, top] -= story
    mass = np.diag(np.tile([m, m, inertia], n))
    return mass, stiffness


def test_plan_matrices_match_an_independent_assembly_and_named_dofs_reorder():
    problem = lsss_opt.load_problem(BUNDLED)
    mass, stiffness = _independent_matrices()
    assert np.allclose(problem.building.mass, mass, rtol=1e-12)
    assert np.allclose(problem.building.stiffness, stiffness, rtol=1e-12, atol=1e-3)
    from lsss_opt.plan import plan_building_from_matrices

    names = list(problem.building.dof_names)
    order = np.random.default_rng(3).permutation(len(names))
    shuffled = plan_building_from_matrices(
        mass[np.ix_(order, order)], stiffness[np.ix_(order, order)], [names[i] for i in order], damping_ratios=0.03
    )
    assert np.allclose(shuffled.stiffness, stiffness, atol=1e-3)
    assert np.allclose(shuffled.damping, problem.building.damping, rtol=1e-8, atol=1e-6)
    # y-eccentric: the y frames at 70 % and 130 % couple uy with rz; x stays alone
    frequencies = problem.building.modal_properties().frequencies
    assert frequencies[0] == pytest.approx(1.518, abs=2e-3)


# ------------------------------------------------------------------ must-show 1: the planar twin
def _write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def _short_records(folder: Path) -> tuple[Path, Path]:
    from lsss_opt.ground_motion import load_record

    x = load_record(ROOT / "problems/data/elcentro_1940_ns_g_dt0.02.txt", format="two-column", unit="g")
    y = load_record(ROOT / "problems/data/RSN808_LOMAP_TRI000.AT2", format="at2")
    x_file, y_file = folder / "x.txt", folder / "y.txt"
    np.savetxt(x_file, np.column_stack([x.time[:200], x.acceleration[:200] / G]))
    np.savetxt(y_file, np.column_stack([y.time[:801], y.acceleration[:801] / G]))
    return x_file, y_file


_SYMMETRIC_FLOOR = """
[[building.floors]]
mass = "50 t"
elements = [{at = ["0 m", "5 m"], kx = "20 MN/m"}, {at = ["0 m", "-5 m"], kx = "20 MN/m"},
            {at = ["8 m", "0 m"], ky = "30 MN/m"}, {at = ["-8 m", "0 m"], ky = "30 MN/m"}]
"""


def test_symmetric_plan_building_gives_its_planar_twins_command(tmp_path):
    x_file, _ = _short_records(tmp_path)
    common = f"""
[ground_motion]
file = "{x_file}"
format = "two-column"
unit = "g"
scale = 0.1
[shaker]
preset = "nees-ucla"
floor = 3
"""
    design_table = '[design]\ntime_step = "0.01 s"\nquiet_tail = "1 s"\nplausible_margin = false\n'
    planar = _write(
        tmp_path / "planar.toml",
        '[building]\nmodel = "shear"\nstory_masses = [50, 50, 50]\nmass_unit = "t"\n'
        'story_stiffnesses = [40, 40, 40]\nstiffness_unit = "MN/m"\ndamping = 0.04\n' + common + design_table,
    )
    plan = _write(
        tmp_path / "plan.toml",
        '[building]\nmodel = "plan"\nplan = ["16 m", "10 m"]\ndamping = 0.04\n'
        + _SYMMETRIC_FLOOR * 3
        + common.replace("floor = 3\n", 'floor = 3\nat = ["0 m", "0 m"]\ndirection = [1, 0]\n')
        + design_table
        + 'track = "centres"\n',
    )
    twin = design_command(lsss_opt.load_problem(planar), progress=None)
    in_plan = design_command(lsss_opt.load_problem(plan), progress=None)
    assert twin.verified and in_plan.verified
    difference = np.max(np.abs(in_plan.command - twin.command)) / np.max(np.abs(twin.command))
    assert difference < 1e-6
    for floor in (1, 2, 3):
        assert in_plan.nrms[f"x{floor}"] == pytest.approx(twin.nrms[f"x{floor}"], rel=1e-5, abs=1e-7)


# ------------------------------------------------ must-show 2: three shakers, an independent replay
def _independent_plant(problem):
    """The coupled plant from the test's own M, K, classical damping and the shaker equations (Eqs. 30-33):
    states [u, v, then per shaker x_sa, v_sa, F, w1, w2]; outputs stroke, force, flow per shaker."""
    from scipy.linalg import eigh

    mass, stiffness = _independent_matrices()
    omega2, shapes = eigh(stiffness, mass)
    force_shapes = mass @ shapes
    damping = force_shapes @ np.diag(2 * 0.03 * np.sqrt(omega2)) @ force_shapes.T
    n, k = 12, problem.n_shakers
    size = 2 * n + 5 * k
    a, b = np.zeros((size, size)), np.zeros((size, k))
    a[:n, n : 2 * n] = np.eye(n)
    inverse = np.linalg.inv(mass)
    a[n : 2 * n, :n], a[n : 2 * n, n : 2 * n] = -inverse @ stiffness, -inverse @ damping
    strokes, forces, flows = [], [], []
    for j, (shaker, floor) in enumerate(zip(problem.shakers, problem.shaker_floors, strict=True)):
        (px, py), (cx, cy) = shaker.at, shaker.direction
        location = np.zeros(n)
        location[3 * floor - 3 : 3 * floor] = (cx, cy, px * cy - py * cx)
        xs, vs, f, w1, w2 = (2 * n + 5 * j + i for i in range(5))
        stroke = np.zeros(size)
        stroke[xs], stroke[:n] = 1.0, -location
        kp, kd, kdp = shaker.proportional_gain, shaker.derivative_gain, shaker.pressure_gain
        area, p1, p2 = shaker.piston_area, shaker.controller_pole, shaker.pressure_pole
        # V_c = (kp + kd) (x_c - stroke) - kd p1 w1 - kdp (F/A - p2 w2); Q = kq V_c
        valve = -(kp + kd) * stroke
        valve[w1] -= kd * p1
        valve[f] -= kdp / area
        valve[w2] += kdp * p2
        flow = shaker.flow_gain * valve
        hydraulic = 4 * shaker.bulk_modulus * area / shaker.volume
        relative_velocity = np.zeros(size)
        relative_velocity[vs], relative_velocity[n : 2 * n] = 1.0, -location
        a[f] = hydraulic * (flow - area * relative_velocity)
        a[f, f] -= hydraulic * shaker.leakage
        b[f, j] = hydraulic * shaker.flow_gain * (kp + kd)
        a[xs, vs], a[vs, f] = 1.0, 1.0 / shaker.moving_mass
        a[n : 2 * n, f] -= inverse @ location  # the reaction on the floor at the shaker's point
        a[w1] = -stroke
        a[w1, w1] -= p1
        b[w1, j] = 1.0
        a[w2, w2], a[w2, f] = -p2, 1.0 / area
        feed = np.zeros(k)
        feed[j] = shaker.flow_gain * (kp + kd)
        force = np.zeros(size)
        force[f] = 1.0
        strokes.append((stroke, np.zeros(k)))
        forces.append((force, np.zeros(k)))
        flows.append((flow, feed))
    return a, b, strokes, forces, flows


def test_three_shakers_verified_and_an_independent_replay_agrees(eccentric):
    import scipy.signal as signal

    problem, design = eccentric
    assert design.verified
    plan = lsss_opt.design.design_report(design, problem)["plan"]
    corners = [f"u{d}{floor}@c{c}" for floor in range(1, 5) for c in range(1, 5) for d in "xy"]
    assert set(corners) <= set(plan["nrms"]) and all(plan["nrms"][name] is not None for name in corners)
    assert max(plan["nrms"][name] for name in corners) < 0.3
    a, b, strokes, forces, flows = _independent_plant(problem)
    n_out = 12
    dt, fine = problem.design.time_step, 8
    samples = design.command.shape[0]
    post = int(np.ceil(problem.design.post_roll / dt))
    t = np.arange((samples - 1 + post) * fine + 1) * dt / fine
    command = np.column_stack([np.interp(t, design.time, column) for column in design.command.T])
    rows = [row for group in (strokes, forces, flows) for row, _ in group]
    feeds = [feed for group in (strokes, forces, flows) for _, feed in group]
    c = np.vstack([np.eye(a.shape[0])[:n_out], rows])
    d = np.vstack([np.zeros((n_out, b.shape[1])), feeds])
    _, y, _ = signal.lsim(signal.StateSpace(a, b, c, d), command, t, interp=True)
    k = problem.n_shakers
    peaks = np.max(np.abs(y[:, n_out:]), axis=0)  # 8 points a step: between the verification's 4 too
    on_verification_grid = np.max(np.abs(y[:: fine // problem.design.fine_factor, n_out:]), axis=0)
    for j in range(k):
        tag = f"shaker{j + 1}."
        for index, (name, capacity) in enumerate(
            (
                ("stroke_m", problem.shakers[j].stroke),
                ("force_n", problem.shakers[j].force),
                ("flow_m3_s", problem.shakers[j].flow),
            )
        ):
            peak = peaks[index * k + j]
            assert peak <= capacity * (1 - problem.design.margin) * (1 + 1e-3), (tag + name, peak)
            assert on_verification_grid[index * k + j] == pytest.approx(design.peaks[tag + name], rel=1e-4)
            assert peak == pytest.approx(design.peaks[tag + name], rel=5e-3)
    # corner NRMS against the base-excited response, written here too (both components, exact hold)
    base_a, *_ = _independent_plant(problem)
    structural = base_a[:24, :24]
    ground = np.column_stack([problem.ground_motion.acceleration, problem.ground_motion_y.acceleration])
    load = np.zeros((24, 2))
    load[12::3, 0] = -1.0  # -M^{-1} M r_x
    load[13::3, 1] = -1.0
    _, base, _ = signal.lsim(signal.StateSpace(structural, load, np.eye(24), np.zeros((24, 2))), ground, design.time)
    got = y[::fine][:samples, :n_out]
    for floor in (1, 4):
        for c_index, (px, py) in enumerate(problem.building.corners()):
            for direction, row in (("x", [1, 0, -py]), ("y", [0, 1, px])):
                dofs = slice(3 * floor - 3, 3 * floor)
                reference = base[1:, dofs] @ row
                response = got[1:, dofs] @ row
                nrms = np.sqrt(np.sum((reference - response) ** 2) / np.sum(reference**2))
                assert nrms == pytest.approx(plan["nrms"][f"u{direction}{floor}@c{c_index + 1}"], abs=2e-3)


# --------------------------------------------- must-show 3: one shaker along x does not drive y
@pytest.mark.slow
def test_one_shaker_along_x_says_y_and_torsion_not_reproduced(eccentric):
    problem, _ = eccentric
    single = _one_shaker_x(problem)
    design = design_command(single, progress=None)
    assert design.verified
    report = lsss_opt.design.design_report(design, single)
    plan = report["plan"]
    assert plan["reproduced"] == {"x": plan["directions"]["x"] <= 0.15, "y": False, "torsion": False}
    assert plan["directions"]["y"] > 0.9 and plan["directions"]["torsion"] > 0.9
    assert any("y response is NOT reproduced" in line for line in plan["statement"])
    assert any("torsion is NOT reproduced" in line for line in plan["statement"])
    assert not report["fidelity_ok"]
    # The statements, not the figures (the design report's own, drawn in tests/test_design_report.py).
    html = lsss_opt.design.design_report_html(design, single, figures={})
    assert "The y response is NOT reproduced" in html and "The torsion is NOT reproduced" in html
    assert "x and y components of the record" in html and "zero sample(s) to one grid" in html  # the grid, said


# ------------------------------------------------------------- must-show 4: bad input, before any work
_BAD = [
    ('at = ["0 m", "5 m"]', 'at = ["11 m", "0 m"]', "shakers[0].at"),
    ("direction = [1, 0]\n", "direction = [0, 0]\n", "shakers[0].direction"),
    (
        "[[building.floors]]",
        '[[building.elements]]\nfloor = 7\nat = ["0 m", "0 m"]\nkx = "1 MN/m"\n\n[[building.floors]]',
        "building.elements[0].floor",
    ),
    (
        'elements = [{at = ["0 m", "6 m"], kx = "25 MN/m"}, {at = ["0 m", "-6 m"], kx = "25 MN/m"},\n'
        '            {at = ["10 m", "0 m"], ky = "17.5 MN/m"}, {at = ["-10 m", "0 m"], ky = "32.5 MN/m"}]',
        'elements = [{at = ["0 m", "0 m"], kx = "50 MN/m"}, {at = ["0 m", "0 m"], ky = "50 MN/m"}]',
        "building.floors[0].elements",
    ),
    ('file_y = "data/RSN808_LOMAP_TRI000.AT2"', 'file_y = "data/no_such_record.AT2"', "ground_motion.file_y"),
]


def _bad_file(tmp_path, old, new):
    text = BUNDLED.read_text(encoding="utf-8")
    assert old in text
    bad = tmp_path / "problems" / "bad.toml"
    bad.parent.mkdir()
    (tmp_path / "problems" / "data").symlink_to(ROOT / "problems" / "data")
    bad.write_text(text.replace(old, new, 1), encoding="utf-8")
    return bad


@pytest.mark.parametrize(
    ("old", "new", "field"), _BAD, ids=["outside", "zero-direction", "no-floor", "mechanism", "file_y"]
)
def test_bad_plan_input_is_one_line_naming_the_field(tmp_path, old, new, field):
    with pytest.raises(InputError) as caught:
        lsss_opt.load_problem(_bad_file(tmp_path, old, new))
    assert caught.value.field == field
    assert "\n" not in str(caught.value)
    if field == "building.floors[0].elements":
        assert "mechanism" in str(caught.value) and "torsion" in str(caught.value)


@pytest.mark.parametrize(("old", "new", "field"), [_BAD[0], _BAD[3]], ids=["outside", "mechanism"])
def test_bad_plan_input_exits_2_and_writes_nothing(tmp_path, old, new, field):
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, "-m", "lsss_opt.cli", "design", str(_bad_file(tmp_path, old, new)), "--out", str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert run.returncode == 2
    assert len(run.stderr.strip().splitlines()) == 1 and field in run.stderr
    assert not out.exists() or not any(out.iterdir())


def test_components_of_different_steps_and_lengths_share_one_grid_and_say_so(eccentric):
    problem, _ = eccentric
    full = lsss_opt.load_problem(BUNDLED)
    assert full.ground_motion.n_samples == full.ground_motion_y.n_samples
    said = " ".join(full.ground_motion.history + full.ground_motion_y.history)
    assert "both resampled to 0.01 s" in said and "padded with" in said and "zero sample(s) to one grid" in said
    report = lsss_opt.design.design_report(eccentric[1], problem)
    assert any("one grid" in line for line in report["plan"]["record_x"] + report["plan"]["record_y"])
    assert json.dumps(report)  # plain JSON types


@pytest.mark.slow
def test_check_placements_ranks_three_shakers_above_one_along_x(tmp_path):
    x_file, y_file = _short_records(tmp_path)
    text = BUNDLED.read_text(encoding="utf-8")
    text = text.replace("data/elcentro_1940_ns_g_dt0.02.txt", str(x_file)).replace(
        "data/RSN808_LOMAP_TRI000.AT2", str(y_file)
    )
    text = text.replace('format_y = "at2"', 'format_y = "two-column"').replace(
        'time_step = "0.01 s"', 'time_step = "0.01 s"\nquiet_tail = "1 s"'
    )
    problem = _write(tmp_path / "plan.toml", text)
    out = tmp_path / "out"
    three, one = "4@0,5@1,0+4@0,-5@1,0+4@0,0@0,1", "4@0,0@1,0"
    # In process: the CLI's exit codes from a subprocess are tested in test_bad_plan_input_exits_2_and_writes_nothing.
    from lsss_opt.cli import main

    argv = ["check", str(problem), "--placements", f"{one};{three}", "--scales", "0.02"]
    assert main([*argv, "--out", str(out), "--quiet"]) == 0
    data = json.loads((out / "placements.json").read_text())
    assert data["ranking"] == [three, one]
    single, triple = data["placements"]
    assert triple["nrms_max"] < 0.5 < 0.99 < single["nrms_max"]  # nothing drives y with one shaker along x
    assert (out / "placements.txt").read_text().splitlines()[-1] == f"ranked, best first: {three}; {one}"


# ------------------------------------------------------ item 7: the lab, the iteration, the robust design
@pytest.fixture(scope="module")
def off_centre(eccentric):
    """One shaker along x at the long edge (it twists the building), its design."""
    problem = eccentric[0]
    shaker = dataclasses.replace(problem.shaker, at=(0.0, 5.0), direction=(1.0, 0.0))
    single = dataclasses.replace(problem, shaker=shaker, shaker_floor=4, other_shakers=())
    return single, design_command(single, progress=None)


def test_the_lab_plays_a_plan_plant_as_the_design_was_verified(off_centre):
    from lsss_opt.lab import Command, Plant, simulate_test

    problem, design = off_centre
    assert design.verified
    recording = simulate_test(Plant.from_problem(problem), Command(design.command, problem.design.time_step), rate=100)
    samples = design.verification.stroke.size
    stroke = recording.channel("stroke")[:samples]
    assert np.max(np.abs(stroke - design.verification.stroke)) <= 1e-9 * np.max(np.abs(stroke))
    # the off-centre shaker twists the roof: its rotation (DOF 12) moves; the lab records a<j> a DOF
    roof_rotation = recording.channel("a12")[:samples]
    assert np.max(np.abs(roof_rotation)) > 1e-3 * np.max(np.abs(recording.channel("a10")[:samples]))


@pytest.mark.slow
def test_iteration_and_robust_design_run_on_a_plan_problem(off_centre):
    from lsss_opt.design.iterate import iterate_command
    from lsss_opt.lab import Command, Plant, simulate_test
    from lsss_opt.problem import parse_uncertainty, perturbed_building

    problem, design = off_centre
    truth = dataclasses.replace(problem, building=perturbed_building(problem.building, {"stiffness": 0.95}))
    run = simulate_test(Plant.from_problem(truth), Command(design.command, problem.design.time_step), rate=100)
    result = iterate_command(problem, design.command, run, floors=[f"a{j + 1}" for j in range(12)], progress=None)
    assert result.command.shape == design.command.shape and np.all(np.isfinite(result.command))
    floors = {f"{kind}{i}" for kind in "xa" for i in range(1, 5)}  # a plan floor's worst point and direction
    assert set(result.measured_nrms) == floors and set(result.predicted_nrms) == floors
    three = _window(lsss_opt.load_problem(BUNDLED), 300)
    uncertainty = parse_uncertainty(
        {"bulk_modulus": [0.8, 1.1]}, building=three.building, shaker=three.shaker, base_dir=ROOT
    )
    robust = design_command(
        dataclasses.replace(three, design=dataclasses.replace(three.design, uncertainty=uncertainty)), progress=None
    )
    assert robust.verified and robust.scenarios is not None and robust.scenarios.count == 3
    nominal = design_command(three, progress=None)
    assert max(robust.nrms[f"x{i}"] for i in range(1, 5)) < max(nominal.nrms[f"x{i}"] for i in range(1, 5)) + 0.05


def test_a_campaign_takes_plan_placements_and_both_components(tmp_path):
    from lsss_opt.campaign import load_campaign

    x_file, y_file = _short_records(tmp_path)
    elements = ", ".join(
        f'{{floor = 1, at = ["{x} m", "{y} m"], {key} = "{k} MN/m"}}'
        for x, y, key, k in ((0, 6, "kx", 25), (0, -6, "kx", 25), (10, 0, "ky", 17.5), (-10, 0, "ky", 32.5))
    )
    campaign = _write(
        tmp_path / "campaign.toml",
        f"""[[buildings]]
name = "eccentric"
model = "plan"
plan = ["20 m", "12 m"]
damping = 0.03
floors = [{{mass = "60 t"}}]
elements = [{elements}]
[[records]]
name = "two"
file = "{x_file}"
format = "two-column"
unit = "g"
file_y = "{y_file}"
[[placements]]
name = "edges"
shakers = [{{preset = "nees-ucla", floor = 1, at = ["0 m", "5 m"]}},
           {{preset = "nees-ucla", floor = 1, at = ["0 m", "-5 m"]}}]
[[placements]]
name = "outside"
shakers = [{{preset = "nees-ucla", floor = 1, at = ["0 m", "7 m"]}}]
""",
    )
    with pytest.raises(InputError) as caught:
        load_campaign(campaign)
    assert (
        caught.value.field.startswith("placements[1] 'outside'.shakers") and "inside the plan" in caught.value.message
    )
    campaign.write_text(campaign.read_text().split('[[placements]]\nname = "outside"')[0])
    (case,) = load_campaign(campaign).cases
    assert [(s.at, s.direction) for s in case.problem.shakers] == [((0.0, 5.0), (1.0, 0.0)), ((0.0, -5.0), (1.0, 0.0))]
    assert case.problem.ground_motion_y.n_samples == case.problem.ground_motion.n_samples


def test_plan_building_from_named_matrices_in_a_problem_file():
    from lsss_opt.problem import building_from_mapping

    bundled = lsss_opt.load_problem(BUNDLED).building
    mass, stiffness = _independent_matrices()
    names = list(bundled.dof_names)
    order = list(reversed(range(len(names))))
    table = {
        "model": "plan",
        "plan": ["20 m", "12 m"],
        "damping": 0.03,
        "dofs": [names[i] for i in order],
        "mass": mass[np.ix_(order, order)].tolist(),
        "stiffness": stiffness[np.ix_(order, order)].tolist(),
    }
    building = building_from_mapping(table)
    assert building.dof_names == bundled.dof_names and building.plan == (20.0, 12.0)
    assert np.allclose(building.stiffness, bundled.stiffness, atol=1e-3)
    assert np.allclose(building.damping, bundled.damping, rtol=1e-8, atol=1e-6)
    with pytest.raises(InputError) as caught:
        building_from_mapping({**table, "dofs": ["ux1", *table["dofs"][1:]]})
    assert caught.value.field == "building.dofs"


def test_plan_building_from_plan_modes_gives_back_the_building():
    from lsss_opt.plan import plan_building_from_modal

    bundled = lsss_opt.load_problem(BUNDLED).building
    modes = bundled.modal_properties()
    masses = np.diag(bundled.mass)
    rebuilt = plan_building_from_modal(
        modes.frequencies, modes.shapes * 3.0, modes.damping_ratios, masses=masses[0::3], inertias=masses[2::3]
    )  # shapes at any scale: scaled back to unit modal mass
    assert rebuilt.n_stories == 4 and rebuilt.dof_names[:3] == ("ux1", "uy1", "rz1")
    assert np.allclose(rebuilt.stiffness, bundled.stiffness, rtol=1e-9, atol=1e-3)
    assert np.allclose(rebuilt.modal_properties().frequencies, modes.frequencies, rtol=1e-10)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ('track = "corners"', 'track = "corners"\ncsi = false', "design.csi"),
        ('track = "corners"', 'track = "corners"\n[design.weights]\nacceleration = 1.0', "design.weights.acceleration"),
        ("[design]", "[limits]\nstory_drift_ratio = 0.002\n\n[design]", "limits.story_drift_ratio"),
        ('track = "corners"', 'track = [["0 m", "7 m"]]', "design.track[0]"),
        (
            "direction = [0, 1]",
            'direction = [0, 1]\n\n[[shakers]]\npreset = "nees-ucla"\nfloor = 4\nat = ["0 m", "5 m"]',
            "shakers[3].at",
        ),
    ],
    ids=["csi-off", "acceleration-weight", "drift-limit", "track-outside", "same-site"],
)
def test_what_plan_does_not_define_yet_is_refused_by_name(tmp_path, old, new, field):
    with pytest.raises(InputError) as caught:
        lsss_opt.load_problem(_bad_file(tmp_path, old, new))
    assert caught.value.field == field


def test_planar_problems_take_no_plan_keys(tmp_path):
    text = (ROOT / "problems" / "yu2005_elcentro.toml").read_text(encoding="utf-8")
    for extra, field in (('\ntrack = "centres"\n', "design.track"), (None, "ground_motion.file_y")):
        bad = tmp_path / "problems" / f"{field}.toml"
        bad.parent.mkdir(exist_ok=True)
        if not (tmp_path / "problems" / "data").exists():
            (tmp_path / "problems" / "data").symlink_to(ROOT / "problems" / "data")
        if extra is None:
            changed = text.replace("[ground_motion]\n", '[ground_motion]\nfile_y = "data/RSN808_LOMAP_TRI000.AT2"\n', 1)
        else:
            changed = text.rstrip("\n") + extra
        bad.write_text(changed, encoding="utf-8")
        with pytest.raises(InputError) as caught:
            lsss_opt.load_problem(bad)
        assert caught.value.field == field


def test_h_csi_in_plan_is_the_coupled_models_response_at_the_shakers_point():
    from lsss_opt.csi import coupled_model, h_csi

    problem = lsss_opt.load_problem(BUNDLED)
    shaker = dataclasses.replace(problem.shaker, at=(3.0, 5.0), direction=(0.6, 0.8))
    model = coupled_model(problem.building, shaker, shaker_floor=4)
    frequencies = np.array([0.7, 1.6, 2.9, 6.0, 15.0])
    row = model.output("x_sa")
    state_space = [
        (model.c[row] @ np.linalg.solve(2j * np.pi * f * np.eye(model.a.shape[0]) - model.a, model.b[:, 0]))
        for f in frequencies
    ]
    closed_form = h_csi(problem.building, shaker, shaker_floor=4, frequencies=frequencies)
    assert np.allclose(closed_form, state_space, rtol=1e-6)
