"""Identification in plan (issue 20, item 6): accelerometers at plan points, plan modes, a plan building.

The truth is an eccentric four-story plan building assembled here from its frames (``_plan_data``:
20 m x 12 m, 60 t floors, the y frames at 70 % / 130 %, first modes 1.58 / 1.69 / 2.94 Hz, all
12 under 16 Hz, 2 % damping), recorded by two biaxial accelerometers a floor at opposite corners
(16 channels; 12, three a floor, in one case). Shapes are compared mass-weighted
(:math:`M^{1/2}\\phi`, the plan DOFs mix metres and radians) and at the plan's four corners (x and y
a corner and floor, in metres).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from _plan_data import (
    DEPTH,
    FLOOR_MASS,
    INERTIA,
    WIDTH,
    corner_channels,
    location_matrix,
    plan_ambient,
    plan_building,
    plan_forced,
)

from lsss_opt.errors import InputError
from lsss_opt.identify import identified_building, identify, identify_ambient, mac_matrix, plan_layout

ROOT = Path(__file__).resolve().parents[1]
SHAKER = {"floor": 3, "at": [-10.0, 6.0], "direction": [1, 1]}


def _corner_rows(n_floors: int = 4) -> np.ndarray:
    corners = [{"floor": f, "at": [sx * WIDTH / 2, sy * DEPTH / 2], "direction": d}
               for f in range(1, n_floors + 1) for sx in (-1, 1) for sy in (-1, 1) for d in ("x", "y")]  # fmt: skip
    return location_matrix(corners, n_floors)


def _check_modes(result, building, *, frequency_tol=0.01, mac_min=0.98):
    truth = building.modal_properties()
    assert result.n_modes == truth.frequencies.size == 12
    assert np.all(np.abs(result.frequencies / truth.frequencies - 1) <= frequency_tol)
    weight = np.sqrt(np.diag(building.mass))[:, None]
    assert np.all(np.diag(mac_matrix(weight * result.mode_shapes, weight * truth.shapes)) >= mac_min)
    corners = _corner_rows()
    assert np.all(np.diag(mac_matrix(corners @ result.mode_shapes, corners @ truth.shapes)) >= mac_min)
    return truth


# ------------------------------------------------------------------------------------------ the layout
def test_location_matrix_and_floor_map_match_the_rigid_floor():
    layout = plan_layout(corner_channels(), masses="60 t", plan=["20 m", "12 m"])
    matrix = layout.location_matrix()
    assert np.allclose(matrix, location_matrix(corner_channels(), 4))
    assert np.allclose(layout.floor_map() @ matrix, np.eye(12))  # every floor resolved
    assert np.allclose(layout.mass_diagonal, np.tile([FLOOR_MASS, FLOOR_MASS, INERTIA], 4))
    assert layout.dofs[:3] == ("ux1", "uy1", "rz1") and layout.plan == (WIDTH, DEPTH)
    # A direction is read as its unit vector; a point at (10, -6) along 45 degrees twists by 16/sqrt(2) m.
    shaker = plan_layout(corner_channels(), shaker={"floor": 4, "at": ["10 m", "-6 m"], "direction": [2, 2]})
    assert np.allclose(shaker.shaker_vector()[9:], [2**-0.5, 2**-0.5, 16 * 2**-0.5])


def _with(index: int, **changes):
    channels = [dict(channel) for channel in corner_channels()]
    channels[index].update(changes)
    return channels


def _all_x_on_floor_1():
    channels = [dict(channel) for channel in corner_channels()]
    for channel in channels[:4]:
        channel["direction"] = "x"
    return channels


@pytest.mark.parametrize(
    ("channels", "options", "field", "words"),
    [
        ([{k: v for k, v in corner_channels()[0].items() if k != "floor"}, *corner_channels()[1:]], {},
         "channels[0] ('a1nex'): floor", "a point without a floor"),
        (_with(4, direction=[0, 0]), {}, "channels[4] ('a2nex'): direction", "zero direction"),
        (_all_x_on_floor_1(), {}, "channels: floor 1", "resolving 2 of its 3 DOFs"),
        (corner_channels()[:-2], {}, "channels: floor 4", "has 2 channel(s)"),
        (_with(2, floor=6), {"masses": ["60 t"] * 4}, "channels[2] ('a1swx'): floor", "has 4 floors"),
        (_with(3, name="a1nex"), {}, "channels: 'a1nex'", "listed twice"),
        (_with(0, at=["10 m"]), {}, "channels[0] ('a1nex'): at", "expected [x, y]"),
        (corner_channels(), {"masses": "60 t"}, "inertias (or plan)", "missing"),
        (corner_channels(), {"masses": "60 t", "plan": ["20 m", "-1 m"]}, "plan", "positive"),
        (corner_channels(), {"plan": ["20 m", "10 m"]}, "channels[0] ('a1nex'): at", "inside the plan"),
        (corner_channels(), {"plan": [20, 12], "shaker": {**SHAKER, "at": [11, 0]}}, "shaker: at", "inside the plan"),
    ],
)  # fmt: skip
def test_bad_layout_is_one_line_naming_the_field(channels, options, field, words):
    with pytest.raises(InputError) as caught:
        plan_layout(channels, **options)
    assert caught.value.field == field and words in str(caught.value) and "\n" not in str(caught.value)


def test_layout_and_planar_arguments_exclude_each_other():
    layout = plan_layout(corner_channels(), masses="60 t", plan=["20 m", "12 m"])
    data = np.random.default_rng(0).normal(size=(100, 16))
    with pytest.raises(InputError, match="masses"):
        identify_ambient(data, 0.02, masses=[1.0] * 16, layout=layout)
    with pytest.raises(InputError, match="shaker"):
        from lsss_opt.identify import identify_forced

        identify_forced(data, data[:, 0], 0.02, layout=layout)
    with pytest.raises(InputError, match="floors"):
        identify_ambient(data[:, :3], 0.02, floors=["a", "b", "c"], layout=layout)


# ------------------------------------------------------------------------------- ambient, plan modes
@pytest.fixture(scope="module")
def building():
    return plan_building()


@pytest.mark.parametrize(("seed", "noise", "per_floor"), [(4, 0.03, 4), (31, 0.05, 4), (5, 0.03, 3)])
def test_ambient_plan_modes_every_mode_within_1_percent_and_mac(building, seed, noise, per_floor):
    # 4 a floor: x and y at two corners; 3: the second corner's y left out (still resolves ux, uy, rz).
    channels = [c for c in corner_channels() if per_floor == 4 or not c["name"].endswith("swy")]
    accelerations, step = plan_ambient(building, channels, duration=300.0, rate=50.0, noise=noise, seed=seed)
    layout = plan_layout(channels, masses="60 t", plan=["20 m", "12 m"])
    result = identify_ambient(accelerations, step, band=(0.5, 20.0), layout=layout)
    _check_modes(result, building)
    assert np.allclose(np.diag(result.mode_shapes.T @ building.mass @ result.mode_shapes), 1.0)
    model, notes = identified_building(result)
    assert model.dof_names == building.dof_names and model.plan == (WIDTH, DEPTH) and "Löwdin" in notes[0]
    assert (
        np.allclose(np.diag(model.mass), np.diag(building.mass))
        and np.count_nonzero(model.mass - np.diag(np.diag(model.mass))) == 0
    )
    assert np.allclose(model.modal_properties().frequencies, result.frequencies, rtol=1e-9)


# --------------------------------------------------------- forced, and a design on the identified model
def _window(problem, samples: int):
    x = dataclasses.replace(problem.ground_motion, acceleration=problem.ground_motion.acceleration[:samples])
    y = dataclasses.replace(problem.ground_motion_y, acceleration=problem.ground_motion_y.acceleration[:samples])
    return dataclasses.replace(problem, ground_motion=x, ground_motion_y=y)


def _corner_nrms(reference, displacement, building):
    out = []
    for floor in range(1, 5):
        for px, py in building.corners():
            for row in ([1.0, 0.0, -py], [0.0, 1.0, px]):
                dofs = slice(3 * floor - 3, 3 * floor)
                target, got = reference[:, dofs] @ row, displacement[:, dofs] @ row
                out.append(np.sqrt(np.sum((target - got) ** 2) / np.sum(target**2)))
    return np.array(out)


@pytest.mark.slow
def test_forced_plan_test_then_a_design_on_the_identified_model(building, tmp_path):
    import lsss_opt
    from lsss_opt.design import design_command, verify_command
    from lsss_opt.recording import Recording, write_recording

    channels = corner_channels()
    shaker = (SHAKER["floor"], tuple(SHAKER["at"]), tuple(SHAKER["direction"]))
    accelerations, force, step = plan_forced(
        building, channels, shaker, duration=300.0, rate=50.0, band=(0.5, 22.0), noise=0.03, seed=12
    )
    layout = plan_layout(channels, masses="60 t", plan=["20 m", "12 m"], shaker=SHAKER)
    names = [*layout.names, "force"]
    units = ["m/s^2"] * len(layout.names) + ["N"]
    recording = Recording(step, tuple(names), tuple(units), np.column_stack([accelerations, force]))
    result = identify(recording, kind="forced", force="force", band=(0.5, 20.0), layout=layout)
    _check_modes(result, building)
    # The driving point scaled the shapes (the masses were not used): unit modal mass within 3 %.
    assert np.allclose(np.diag(result.mode_shapes.T @ building.mass @ result.mode_shapes), 1.0, atol=0.03)

    # The problem's three roof shakers and both record components, on the truth and on the identified model.
    true = _window(lsss_opt.load_problem(ROOT / "problems" / "plan4_eccentric.toml"), 450)
    true = dataclasses.replace(true, building=building)
    model, _ = identified_building(result)
    on_true_model = design_command(true, progress=None)
    on_identified = design_command(dataclasses.replace(true, building=model), progress=None)
    assert on_true_model.verified and on_identified.verified
    settings = true.design
    played = verify_command(building, true.shakers, on_identified.command, settings.time_step,
                            shaker_floor=true.shaker_floors, fine_factor=settings.fine_factor,
                            post_roll=settings.post_roll, pade_order=settings.pade_order)  # fmt: skip
    assert played.within_limits
    reference = on_true_model.reference_displacement[1:]
    nrms_true = _corner_nrms(reference, on_true_model.displacement[1:], building)
    nrms_played = _corner_nrms(reference, played.displacement[1:], building)
    assert np.max(np.abs(nrms_played - nrms_true)) <= 0.02, (nrms_played, nrms_true)

    # The model file (what write_identification writes as building.toml, without its report's 16-panel FRF
    # figure) loads as the same plan building.
    write_recording(recording, tmp_path / "forced.csv")
    from lsss_opt.identify import building_toml

    (tmp_path / "identified").mkdir()
    (tmp_path / "identified" / "building.toml").write_text(building_toml(result), encoding="utf-8")
    loaded = lsss_opt.problem.building_from_mapping({"from": "identified/building.toml"}, base_dir=tmp_path)
    assert loaded.dof_names == model.dof_names and loaded.plan == model.plan
    for name in ("mass", "stiffness", "damping"):
        assert np.allclose(
            getattr(loaded, name), getattr(model, name), rtol=1e-7, atol=1e-9 * np.abs(getattr(model, name)).max()
        )


# -------------------------------------------------------------------------------------------- the CLI
def _layout_toml(path: Path, *, shaker: bool) -> Path:
    lines = ['plan = ["20 m", "12 m"]', 'masses = "60 t"']
    if shaker:
        lines += ["[shaker]", "floor = 3", 'at = ["-10 m", "6 m"]', "direction = [1, 1]"]
    for channel in corner_channels():
        x, y = channel["at"]
        lines += ["[[channels]]", f'name = "{channel["name"]}"', f"floor = {channel['floor']}",
                  f'at = ["{x:g} m", "{y:g} m"]', f'direction = "{channel["direction"]}"']  # fmt: skip
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def test_cli_identifies_in_plan_and_writes_a_plan_building(building, tmp_path, capsys):
    from lsss_opt.cli._main import main
    from lsss_opt.recording import Recording, write_recording

    accelerations, step = plan_ambient(building, corner_channels(), duration=200.0, rate=50.0, noise=0.03, seed=7)
    names = tuple(channel["name"] for channel in corner_channels())
    write_recording(Recording(step, names, ("m/s^2",) * 16, accelerations), tmp_path / "ambient.csv")
    layout = _layout_toml(tmp_path / "layout.toml", shaker=False)
    out = tmp_path / "identified"
    code = main(["identify", str(tmp_path / "ambient.csv"), "--kind", "ambient", "--channels", str(layout),
                 "--band", "0.5 Hz,20 Hz", "--modes", "12", "--out", str(out)])  # fmt: skip
    assert code == 0, capsys.readouterr()
    data = json.loads((out / "identification.json").read_text())
    assert data["dofs"][:3] == ["ux1", "uy1", "rz1"] and len(data["plan"]["channels"]) == 16
    truth = building.modal_properties()
    assert np.allclose(data["frequencies_hz"], truth.frequencies, rtol=0.01)
    import lsss_opt

    loaded = lsss_opt.problem.building_from_mapping({"from": "identified/building.toml"}, base_dir=tmp_path)
    assert loaded.dof_names == building.dof_names
    assert np.allclose(loaded.modal_properties().frequencies, data["frequencies_hz"], rtol=1e-8)
    page = (out / "report.html").read_text()
    assert "in plan: 16 channels at plan points" in page and "<th>rz4 [kg<sup>-1/2</sup>]</th>" in page


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        (["--floors", "a1nex"], "--floors"),
        (["--masses", "60 t"], "--masses"),
    ],
)
def test_cli_plan_refuses_planar_options_before_any_work(tmp_path, capsys, extra, field):
    from lsss_opt.cli._main import main

    layout = _layout_toml(tmp_path / "layout.toml", shaker=False)
    out = tmp_path / "out"
    code = main(["identify", str(tmp_path / "missing.csv"), "--kind", "ambient", "--channels", str(layout),
                 *extra, "--out", str(out)])  # fmt: skip
    assert code == 2 and field in capsys.readouterr().err and not out.exists()


def test_twin_poles_of_one_shape_keep_the_stronger():
    from lsss_opt.identify._physical import without_twins

    masses = np.tile([FLOOR_MASS, FLOOR_MASS, INERTIA], 4)
    shapes = plan_building().modal_properties().shapes[:, [0, 3, 3]] * np.array([1.0, 1.0, -0.98])
    notes: list[str] = []
    kept = without_twins(shapes, np.array([3.0, 1.0, 2.0]), np.array([1.58, 11.88, 11.95]), masses, notes)
    assert kept.tolist() == [0, 2] and len(notes) == 1 and notes[0].startswith("pole at 11.880 Hz dropped")
