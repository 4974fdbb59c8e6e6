"""Tests of :mod:`lsss_opt.problem`: the paper's problem file and variants of it."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from lsss_opt.errors import InputError
from lsss_opt.problem import load_problem

PROBLEMS = Path(__file__).parents[1] / "problems"
PAPER_FILE = PROBLEMS / "yu2005_elcentro.toml"
RECORD = PROBLEMS / "data" / "elcentro_1940_ns_g_dt0.02.txt"
RECORD_ENTRY = 'file = "data/elcentro_1940_ns_g_dt0.02.txt"'
G = 9.80665  # m/s^2
KIP_S2_PER_IN = 4448.2216152605 / 0.0254  # kg
KIP_PER_IN = 4448.2216152605 / 0.0254  # N/m


def _raises(field: str):
    """pytest.raises for an InputError whose message starts with the field name."""
    return pytest.raises(InputError, match=rf"^{re.escape(field)}: ")


def _check_error(info, field: str) -> None:
    assert isinstance(info.value, ValueError)
    assert info.value.field == field


def _paper_text() -> str:
    """The paper's problem file with the record given by absolute path."""
    text = PAPER_FILE.read_text(encoding="utf-8")
    assert text.count(RECORD_ENTRY) == 1
    return text.replace(RECORD_ENTRY, f"file = {str(RECORD.resolve())!r}")


def _replace(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, old
    return text.replace(old, new)


def _write(tmp_path: Path, text: str, name: str = "variant.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def _section(text: str, name: str) -> tuple[int, int]:
    """Start and end offsets of a [name] table in the problem text."""
    start = text.index(f"[{name}]")
    following = [text.index(f"\n[{other}]") for other in ("building", "ground_motion", "shaker", "design")]
    end = min([offset for offset in following if offset > start], default=len(text))
    return start, end


def _with_building(text: str, body: str) -> str:
    start, end = _section(text, "building")
    return text[:start] + "[building]\n" + body + text[end:]


# ================================================================== the paper's problem
@pytest.fixture(scope="module")
def paper():
    return load_problem(PAPER_FILE)


def test_paper_problem_basics(paper):
    assert paper.title == "Yu et al. (2005): three-story frame, El Centro 1940 N-S x 0.15"
    assert paper.building.n_floors == 3
    assert paper.shaker_floor == 3
    assert paper.shaker.floor == 3
    assert paper.shaker.name == "nees-ucla"
    assert paper.design.time_step == 0.01
    assert paper.design.quiet_tail == 5.0
    assert paper.source == PAPER_FILE


def test_paper_problem_building(paper):
    np.testing.assert_allclose(paper.building.mass / KIP_S2_PER_IN, 0.15 * np.eye(3), atol=5e-5)
    modal = paper.building.modal_properties()
    np.testing.assert_allclose(modal.frequencies, [2.85, 9.26, 16.4], rtol=1e-9)
    np.testing.assert_allclose(modal.damping_ratios, 0.05, rtol=1e-9)


def test_paper_problem_record(paper):
    record = paper.record
    assert record.n_samples == 1560
    assert record.time_step == 0.02
    raw = np.loadtxt(RECORD)
    np.testing.assert_allclose(record.acceleration, 0.15 * G * raw[:, 1], rtol=1e-14)
    assert record.peak == pytest.approx(0.15 * np.abs(raw[:, 1]).max() * G, rel=1e-14)
    assert record.peak == pytest.approx(0.15 * 0.3188 * G, rel=1e-4)
    assert any("0.15" in line for line in record.history)


def test_paper_problem_ground_motion(paper):
    motion = paper.ground_motion
    assert motion.n_samples == 3119 + 500  # 5 s of quiet tail
    assert motion.time_step == 0.01
    assert motion.duration == pytest.approx(36.18, rel=1e-12)
    np.testing.assert_array_equal(motion.acceleration[3119:], 0.0)
    history = " | ".join(motion.history)
    assert "scaled by 0.15" in history
    assert "linear interpolation" in history
    # Even samples are the record's; odd ones the midpoints.
    record = paper.record.acceleration
    np.testing.assert_array_equal(motion.acceleration[:3119:2], record)
    np.testing.assert_allclose(motion.acceleration[1:3119:2], 0.5 * (record[:-1] + record[1:]), rtol=1e-14, atol=1e-16)


def test_absolute_path_variant_loads_like_the_paper(tmp_path, paper):
    problem = load_problem(_write(tmp_path, _paper_text()))
    np.testing.assert_array_equal(problem.ground_motion.acceleration, paper.ground_motion.acceleration)
    np.testing.assert_array_equal(problem.building.stiffness, paper.building.stiffness)


def test_record_path_is_relative_to_the_problem_file(tmp_path, monkeypatch, paper):
    (tmp_path / "data").mkdir()
    shutil.copy(RECORD, tmp_path / "data" / RECORD.name)
    path = _write(tmp_path, PAPER_FILE.read_text(encoding="utf-8"))
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    problem = load_problem(path)
    assert problem.record.n_samples == 1560
    np.testing.assert_array_equal(problem.record.acceleration, paper.record.acceleration)


def test_title_defaults_to_file_stem(tmp_path):
    text = _paper_text()
    text = "\n".join(line for line in text.splitlines() if not line.startswith("title"))
    assert load_problem(_write(tmp_path, text, "my_case.toml")).title == "my_case"


def test_quiet_tail_adds_samples(tmp_path):
    text = _replace(_paper_text(), 'quiet_tail = "5 s"', 'quiet_tail = "2 s"')
    problem = load_problem(_write(tmp_path, text))
    assert problem.design.quiet_tail == 2.0
    motion = problem.ground_motion
    assert motion.n_samples == 3119 + 200
    np.testing.assert_array_equal(motion.acceleration[3119:], 0.0)
    np.testing.assert_array_equal(
        motion.acceleration[:3119], load_problem(PAPER_FILE).ground_motion.acceleration[:3119]
    )
    assert "200 zero samples" in motion.history[-1]
    assert "quiet tail" in motion.history[-1]
    assert problem.record.n_samples == 1560  # the record itself is not padded


def test_bare_number_time_step_is_seconds(tmp_path):
    text = _replace(_paper_text(), 'time_step = "0.01 s"', "time_step = 0.01")
    assert load_problem(_write(tmp_path, text)).design.time_step == 0.01


def test_time_step_in_ms(tmp_path):
    text = _replace(_paper_text(), 'time_step = "0.01 s"', 'time_step = "5 ms"')
    problem = load_problem(_write(tmp_path, text))
    assert problem.ground_motion.time_step == pytest.approx(0.005, rel=1e-12)
    assert problem.ground_motion.n_samples == 6237 + 1000


def test_shaker_floor_defaults_to_the_roof(tmp_path):
    text = _replace(_paper_text(), "floor = 3", "")
    problem = load_problem(_write(tmp_path, text))
    assert problem.shaker.floor is None
    assert problem.shaker_floor == 3


def test_shaker_overrides_in_the_file(tmp_path):
    text = _replace(_paper_text(), 'preset = "nees-ucla"', 'preset = "nees-ucla"\nstroke = "10 in"')
    problem = load_problem(_write(tmp_path, text))
    assert problem.shaker.stroke == pytest.approx(0.254, rel=1e-12)
    assert "stroke" in problem.shaker.name


# ================================================================== building variants that load
def test_shear_variant(tmp_path):
    body = (
        'model = "shear"\n'
        "story_masses = [26.27, 25.0, 20.0]\n"
        'mass_unit = "t"\n'
        "story_stiffnesses = [150, 120, 90]\n"
        'stiffness_unit = "MN/m"\n'
        "damping = [0.02, 0.03, 0.04]\n"
    )
    problem = load_problem(_write(tmp_path, _with_building(_paper_text(), body)))
    building = problem.building
    np.testing.assert_allclose(building.mass, np.diag([26270.0, 25000.0, 20000.0]), rtol=1e-14)
    expected_k = 1e6 * np.array([[270.0, -120.0, 0.0], [-120.0, 210.0, -90.0], [0.0, -90.0, 90.0]])
    np.testing.assert_allclose(building.stiffness, expected_k, rtol=1e-14, atol=0)
    np.testing.assert_allclose(building.modal_properties().damping_ratios, [0.02, 0.03, 0.04], rtol=1e-10)


MATRICES_BODY = (
    'model = "matrices"\n'
    "mass = [[0.15, 0, 0], [0, 0.15, 0], [0, 0, 0.1]]\n"
    'mass_unit = "kip*s**2/in"\n'
    "stiffness = [[400, -200, 0], [-200, 350, -150], [0, -150, 150]]\n"
    'stiffness_unit = "kip/in"\n'
)
MASS_KIP = np.diag([0.15, 0.15, 0.1])
STIFFNESS_KIP = np.array([[400.0, -200.0, 0.0], [-200.0, 350.0, -150.0], [0.0, -150.0, 150.0]])


def test_matrices_variant_with_ratios(tmp_path):
    text = _with_building(_paper_text(), MATRICES_BODY + "damping = 0.05\n")
    building = load_problem(_write(tmp_path, text)).building
    np.testing.assert_allclose(building.mass, MASS_KIP * KIP_S2_PER_IN, rtol=1e-14)
    np.testing.assert_allclose(building.stiffness, STIFFNESS_KIP * KIP_PER_IN, rtol=1e-14)
    np.testing.assert_allclose(building.modal_properties().damping_ratios, 0.05, rtol=1e-10)
    # Frequencies of the matrices in kip and inch units are the same as in SI.
    from scipy.linalg import eigh

    expected = np.sqrt(eigh(STIFFNESS_KIP, MASS_KIP, eigvals_only=True)) / (2 * np.pi)
    np.testing.assert_allclose(building.modal_properties().frequencies, expected, rtol=1e-12)


def test_matrices_variant_with_damping_matrix(tmp_path):
    body = MATRICES_BODY + 'damping_matrix = [[2, -1, 0], [-1, 2, -1], [0, -1, 1]]\ndamping_unit = "kip*s/in"\n'
    building = load_problem(_write(tmp_path, _with_building(_paper_text(), body))).building
    expected = np.array([[2.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]]) * (4448.2216152605 / 0.0254)
    np.testing.assert_allclose(building.damping, expected, rtol=1e-14)


def test_modal_variant_with_masses_and_normalize(tmp_path):
    text = _paper_text()
    text = _replace(
        text,
        'mass_normalized_unit = "kip*s**2/in"',
        'masses = [0.15, 0.15, 0.15]\nmass_unit = "kip*s**2/in"\nnormalize = true',
    )
    building = load_problem(_write(tmp_path, text)).building
    np.testing.assert_allclose(building.mass, 0.15 * KIP_S2_PER_IN * np.eye(3), rtol=1e-14)
    # Table I's shapes, rounded to 4 digits, are orthogonal only to about 1e-5; the frequencies follow.
    np.testing.assert_allclose(building.modal_properties().frequencies, [2.85, 9.26, 16.4], rtol=1e-6)
    assert building.notes


# ================================================================== rejections
@pytest.mark.parametrize(
    ("after", "field"),
    [
        ("title = ", "colour"),
        ("[building]\n", "building.colour"),
        ("[ground_motion]\n", "ground_motion.colour"),
        ("[shaker]\n", "shaker.colour"),
        ("[design]\n", "design.colour"),
    ],
)
def test_unknown_key_in_each_section(tmp_path, after, field):
    text = _paper_text()
    if after == "title = ":
        text = 'colour = "red"\n' + text
    else:
        text = _replace(text, after, after + 'colour = "red"\n')
    with _raises(field) as info:
        load_problem(_write(tmp_path, text))
    _check_error(info, field)
    assert "unknown key" in str(info.value)


@pytest.mark.parametrize("section", ["building", "ground_motion", "shaker"])
def test_missing_section(tmp_path, section):
    text = _paper_text()
    start, end = _section(text, section)
    with _raises(section) as info:
        load_problem(_write(tmp_path, text[:start] + text[end:]))
    _check_error(info, section)
    assert f"[{section}]" in str(info.value)


def test_design_table_is_optional_and_format_takes_either_case(tmp_path, paper):
    """Issue 24: every [design] key has a default (the time step the record's own, 0.02 s), so the table may be
    left out; a documented format name in capitals ("TWO-COLUMN", as "AT2") is that format."""
    text = _paper_text()
    start, end = _section(text, "design")
    text = _replace(text[:start] + text[end:], 'format = "two-column"', 'format = "TWO-COLUMN"')
    problem = load_problem(_write(tmp_path, text))
    assert problem.design.time_step == pytest.approx(0.02)
    np.testing.assert_allclose(problem.record.acceleration, paper.record.acceleration)
    assert problem.design.margin == paper.design.margin and problem.design.csi == paper.design.csi
    no_step = _replace(_paper_text(), 'time_step = "0.01 s"', "")
    assert load_problem(_write(tmp_path, no_step, "no_step.toml")).design.time_step == pytest.approx(0.02)


@pytest.mark.parametrize(
    ("old", "new", "field"),
    [
        ('model = "modal"\n', "", "building.model"),
        ('model = "modal"', 'model = "frame"', "building.model"),
        ('mass_normalized_unit = "kip*s**2/in"', 'mass_normalized_unit = "m"', "building.mass_normalized_unit"),
        ('mass_normalized_unit = "kip*s**2/in"', 'mass_normalized_unit = "kips"', "building.mass_normalized_unit"),
        ('mass_normalized_unit = "kip*s**2/in"', "", "building.mass_normalized_unit"),
        ("frequencies = [2.85, 9.26, 16.4]", "frequencies = [2.85, 9.26, -16.4]", "building.frequencies[2]"),
        ("frequencies = [2.85, 9.26, 16.4]", 'frequencies = [2.85, 9.26, "16.4"]', "building.frequencies[2]"),
        ("frequencies = [2.85, 9.26, 16.4]", "frequencies = [2.85, 9.26]", "building.mode_shapes"),
        ("damping = 0.05", "damping = 1.0", "building.damping"),
        ("damping = 0.05", 'damping = "5 %"', "building.damping"),
        ("damping = 0.05", "", "building.damping"),
        ('time_step = "0.01 s"', 'time_step = "0 s"', "design.time_step"),
        ('time_step = "0.01 s"', 'time_step = "-0.01 s"', "design.time_step"),
        ('time_step = "0.01 s"', 'time_step = "0.01 m"', "design.time_step"),
        ('time_step = "0.01 s"', "time_step = true", "design.time_step"),
        ('time_step = "0.01 s"', 'time_step = "40 s"', "design.time_step"),  # longer than the record
        ('quiet_tail = "5 s"', 'quiet_tail = "-2 s"', "design.quiet_tail"),
        ('preset = "nees-ucla"', 'preset = "nees"', "shaker.preset"),
        ('preset = "nees-ucla"', 'preset = "nees-ucla"\nstroke = 15', "shaker.stroke"),
        ("floor = 3", "floor = 4", "shaker.floor"),
        ("floor = 3", "floor = 0", "shaker.floor"),
        ('format = "two-column"', 'format = "excel"', "ground_motion.format"),
        ("scale = 0.15", "scale = -0.15", "ground_motion.scale"),
        ("scale = 0.15", 'scale = "0.15"', "ground_motion.scale"),
        ('unit = "g"', 'unit = "m"', "ground_motion.unit"),
    ],
)
def test_bad_values_name_the_key(tmp_path, old, new, field):
    text = _replace(_paper_text(), old, new)
    with _raises(field) as info:
        load_problem(_write(tmp_path, text))
    _check_error(info, field)


def test_missing_mass_unit_for_masses(tmp_path):
    text = _replace(_paper_text(), 'mass_normalized_unit = "kip*s**2/in"', "masses = [0.15, 0.15, 0.15]")
    with _raises("building.mass_unit") as info:
        load_problem(_write(tmp_path, text))
    _check_error(info, "building.mass_unit")


def test_shear_variant_with_bad_units(tmp_path):
    body = (
        'model = "shear"\nstory_masses = [26.27, 26.27]\nmass_unit = "t"\n'
        'story_stiffnesses = [150, 120]\nstiffness_unit = "MN"\ndamping = 0.05\n'
    )
    text = _replace(_with_building(_paper_text(), body), "floor = 3", "floor = 2")
    with _raises("building.stiffness_unit") as info:
        load_problem(_write(tmp_path, text))
    _check_error(info, "building.stiffness_unit")
    with _raises("building.mass_unit"):
        load_problem(_write(tmp_path, text.replace('mass_unit = "t"', 'mass_unit = "kN"')))


def test_matrices_variant_with_both_dampings(tmp_path):
    body = MATRICES_BODY + "damping = 0.05\ndamping_matrix = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n"
    body += 'damping_unit = "kip*s/in"\n'
    with _raises("building.damping") as info:
        load_problem(_write(tmp_path, _with_building(_paper_text(), body)))
    _check_error(info, "building.damping")


def test_matrices_variant_with_ragged_rows(tmp_path):
    body = MATRICES_BODY.replace("[0, 0, 0.1]]", "[0, 0.1]]") + "damping = 0.05\n"
    with _raises("building.mass") as info:
        load_problem(_write(tmp_path, _with_building(_paper_text(), body)))
    _check_error(info, "building.mass")


def test_shaker_floor_above_a_shorter_building(tmp_path):
    body = 'model = "shear"\nstory_masses = [1, 1]\nmass_unit = "t"\nstory_stiffnesses = [1, 1]\n'
    body += 'stiffness_unit = "MN/m"\ndamping = 0.05\n'
    with _raises("shaker.floor") as info:
        load_problem(_write(tmp_path, _with_building(_paper_text(), body)))
    _check_error(info, "shaker.floor")
    assert "1..2" in str(info.value)


@pytest.mark.parametrize(
    "text",
    [
        "title = \n[building]\n",
        'title = "a"\n[building\nmodel = "modal"\n',
        'title = "a"\ntitle = "b"\n',
        "[design]\ntime_step = 0.01 s\n",
    ],
)
def test_invalid_toml(tmp_path, text):
    with _raises("problem") as info:
        load_problem(_write(tmp_path, text))
    _check_error(info, "problem")
    assert "TOML" in str(info.value)


def test_not_utf8(tmp_path):
    path = tmp_path / "latin1.toml"
    path.write_bytes('title = "Séisme"\n'.encode("latin-1"))
    with _raises("problem"):
        load_problem(path)


def test_missing_problem_file(tmp_path):
    with _raises("problem") as info:
        load_problem(tmp_path / "nowhere.toml")
    _check_error(info, "problem")
    assert "not found" in str(info.value)
    with _raises("problem"):
        load_problem(tmp_path)  # a directory is not a problem file


def test_missing_record_file(tmp_path):
    text = _replace(PAPER_FILE.read_text(encoding="utf-8"), RECORD_ENTRY, 'file = "data/nowhere.txt"')
    with _raises("ground_motion.file") as info:
        load_problem(_write(tmp_path, text))
    _check_error(info, "ground_motion.file")
    assert "nowhere.txt" in str(info.value)


def test_record_file_must_be_a_string(tmp_path):
    text = _replace(_paper_text(), f"file = {str(RECORD.resolve())!r}", "file = 3")
    with _raises("ground_motion.file"):
        load_problem(_write(tmp_path, text))


def test_example_problem_is_a_problem_and_its_path_has_its_own_name(paper):
    """Issue 24: ``example_problem()`` returns the loaded Problem; ``example_problem_path()`` the file; code that
    still calls load_problem on the result gets the problem with a DeprecationWarning."""
    import lsss_opt

    problem = lsss_opt.example_problem()
    assert isinstance(problem, lsss_opt.Problem) and problem.title == paper.title
    np.testing.assert_allclose(problem.ground_motion.acceleration, paper.ground_motion.acceleration)
    assert lsss_opt.example_problem_path().resolve() == PAPER_FILE.resolve()
    with pytest.warns(DeprecationWarning, match="example_problem_path"):
        assert load_problem(problem) is problem
    with _raises("problem"):
        lsss_opt.example_problem("no_such_example")
