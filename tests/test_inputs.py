"""Inputs refused before any work, each named right (issue 14, item 7)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from lsss_opt import load_problem
from lsss_opt.building import Building
from lsss_opt.errors import InputError
from lsss_opt.ground_motion import from_array, load_record

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
PAPER = PROBLEMS / "yu2005_elcentro.toml"


def _run(capsys, *args: str) -> subprocess.CompletedProcess[str]:
    """The command through ``lsss_opt.cli.main`` in this process: its exit code and what it printed (a
    process's imports cheaper; tests/test_cli.py and test_building_limits.py run bad inputs as processes)."""
    from lsss_opt.cli import main

    capsys.readouterr()
    code = main(list(args))
    captured = capsys.readouterr()
    return subprocess.CompletedProcess(list(args), code, captured.out, captured.err)


def _one_line_error(result: subprocess.CompletedProcess[str], *words: str) -> str:
    assert result.returncode == 2, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr  # no progress line: refused before the design started
    assert "Traceback" not in result.stderr
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("command", ["design", "check"])
def test_out_under_a_file_is_refused_before_the_design(tmp_path, capsys, command):
    blocker = tmp_path / "notes.txt"
    blocker.write_text("a file where a folder would go\n")
    out = blocker / "out"
    line = _one_line_error(_run(capsys, command, str(PAPER), "--out", str(out)), "--out", str(blocker), "is a file")
    assert "solving" not in line
    assert blocker.read_text() == "a file where a folder would go\n"


def test_out_that_cannot_be_written_is_refused_before_the_design(tmp_path, capsys):
    # /sys is not writable even by root; the probe file finds it (as it finds a read-only filesystem).
    target = Path("/sys/lsss-opt-test/out")
    if not Path("/sys").is_dir() or _writable(Path("/sys")):
        pytest.skip("no unwritable /sys here")
    _one_line_error(_run(capsys, "design", str(PAPER), "--out", str(target)), "--out", "/sys", "not writable")
    assert not target.parent.exists()


def _writable(folder: Path) -> bool:
    try:
        (folder / ".lsss-probe").touch()
    except OSError:
        return False
    (folder / ".lsss-probe").unlink()
    return True


def _problem_with_record(tmp_path: Path, record: Path, fmt: str = "two-column") -> Path:
    text = PAPER.read_text()
    text = text.replace('file = "data/elcentro_1940_ns_g_dt0.02.txt"', f'file = "{record}"')
    text = text.replace('format = "two-column"', f'format = "{fmt}"')
    path = tmp_path / "problem.toml"
    path.write_text(text)
    return path


def test_all_zero_record_is_named_as_the_record(tmp_path, capsys):
    record = tmp_path / "quiet.txt"
    record.write_text("".join(f"{0.02 * k:.2f} 0.0\n" for k in range(200)))
    problem = _problem_with_record(tmp_path, record)
    with pytest.raises(InputError) as info:
        load_problem(problem)
    assert info.value.field == "ground_motion.file"
    assert str(record) in str(info.value) and "zero" in str(info.value)
    line = _one_line_error(_run(capsys, "design", str(problem), "--out", str(tmp_path / "out")), "ground_motion.file")
    assert "design.weights" not in line
    assert not (tmp_path / "out").exists()
    with pytest.raises(InputError, match=r"^ground_motion.acceleration: every one of the 5 samples"):
        from_array(np.zeros(5), time_step=0.01, unit="g")


@pytest.mark.parametrize("dt", ["-.0050", "0.0"])
def test_at2_header_with_a_bad_dt_names_the_file(tmp_path, capsys, dt):
    record = tmp_path / "BAD.AT2"
    record.write_text(
        "PEER NGA STRONG MOTION DATABASE RECORD\nA test, 2026\nACCELERATION TIME SERIES IN UNITS OF G\n"
        f"NPTS=    4, DT=   {dt} SEC,\n  .1E-02  .2E-02  -.1E-02  .0E+00\n"
    )
    with pytest.raises(InputError) as info:
        load_record(record, format="at2")
    assert info.value.field == "ground_motion.file"
    assert str(record) in str(info.value) and f"DT={dt}" in str(info.value)
    line = _one_line_error(
        _run(capsys, "design", str(_problem_with_record(tmp_path, record, "at2")), "--out", str(tmp_path / "o")),
        str(record),
    )
    assert "ground_motion.time_step" not in line


def test_messages_show_plain_numbers():
    with pytest.raises(InputError) as info:
        Building.from_modal(np.array([0.0, 2.0]), np.eye(2), 0.05, masses=[1.0, 1.0])
    assert str(info.value) == "building.frequencies[0]: got 0 Hz; expected > 0"
    with pytest.raises(InputError) as info:
        Building.from_shear([1.0, 1.0], np.array([1.0, -2.5]), 0.05)
    assert "np." not in str(info.value) and "got -2.5;" in str(info.value)
    # Whatever a message was built from, it reads as a number.
    assert str(InputError("x", f"got {np.float64(0.5)!r} and {np.int64(3)!r}")) == "x: got 0.5 and 3"


def test_free_rigid_body_mode_is_refused_from_a_problem_file(tmp_path, capsys):
    text = PAPER.read_text()
    start, end = text.index("[building]"), text.index("[ground_motion]")
    building = (
        '[building]\nmodel = "matrices"\nmass = [[1000, 0], [0, 1000]]\n'
        'stiffness = [[1e6, -1e6], [-1e6, 1e6]]\nmass_unit = "kg"\nstiffness_unit = "N/m"\ndamping = 0.05\n\n'
    )
    text = text[:start] + building + text[end:]
    text = text.replace('file = "data/', f'file = "{PROBLEMS}/data/').replace("floor = 3", "floor = 2")
    path = tmp_path / "free.toml"
    path.write_text(text)
    line = _one_line_error(_run(capsys, "design", str(path), "--out", str(tmp_path / "out")), "building.stiffness")
    assert "rigid-body" in line and "grounded" in line
