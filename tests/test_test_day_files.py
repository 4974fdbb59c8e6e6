"""Issue 23, items 5, 6, 8 and 9: one margin in ``check --command``, every run owning its
``--out`` files, drive files written as drives, and commands played at a level.

Each runs on a small problem (three stories, 3 s of El Centro) and, where a plant enters,
on a plant the design model does not equal (stiffness and damping changed, a softer oil
column, a valve delay)."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
import rpc3
import rpc3.rpc3 as rpc3_module
from campaign_helpers import EL_CENTRO

from lsss_opt import check_capacity
from lsss_opt._atomic import write_outputs
from lsss_opt.design import design_command, verify_command, write_command_csv
from lsss_opt.errors import InputError
from lsss_opt.export import export_drive
from lsss_opt.lab import Command, load_plant, simulate_test
from lsss_opt.problem import load_problem
from lsss_opt.recording import read_recording

rpc3_module.progressbar = False

BUILDING = (
    '[building]\nmodel = "shear"\nstory_masses = [60, 50, 40]\nmass_unit = "t"\n'
    'story_stiffnesses = [{k}]\nstiffness_unit = "MN/m"\ndamping = {damping}\n'
)
REST = (
    '[ground_motion]\nfile = "record.txt"\nformat = "two-column"\nunit = "g"\nscale = 0.1\n'
    '[design]\ntime_step = "0.01 s"\nquiet_tail = "2 s"\n'
)
#: The lab's plant: stories 6 % softer, unevenly; damping 4.5 %; bulk modulus -20 %, flow gain -7 %, 1 ms delay.
PLANT_SHAKER = (
    '[shaker]\npreset = "nees-ucla"\nbulk_modulus = "{bulk} Pa"\nflow_gain = "{gain} m**3/s/V"\ndelay = "1 ms"\n'
)


def _cli(*args: str, cwd=None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "lsss_opt.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def _main(capsys, *args: str) -> subprocess.CompletedProcess[str]:
    """The same command through ``lsss_opt.cli.main`` in this process (exit code, stdout, stderr): a process's
    imports cheaper; the runs that write the files stay true processes."""
    from lsss_opt.cli import main

    capsys.readouterr()
    code = main(list(args))
    captured = capsys.readouterr()
    return subprocess.CompletedProcess(list(args), code, captured.out, captured.err)


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """The model's problem, a plant that differs from it, and the model's verified design."""
    folder = tmp_path_factory.mktemp("testday")
    np.savetxt(folder / "record.txt", np.loadtxt(EL_CENTRO)[:150], fmt="%.6f")
    (folder / "problem.toml").write_text(
        BUILDING.format(k="120, 100, 80", damping=0.04) + REST + '[shaker]\npreset = "nees-ucla"\n', encoding="utf-8"
    )
    problem = load_problem(folder / "problem.toml")
    shaker = problem.shaker
    (folder / "plant.toml").write_text(
        BUILDING.format(k="110, 96, 77", damping=0.045)
        + REST
        + PLANT_SHAKER.format(bulk=0.8 * shaker.bulk_modulus, gain=0.93 * shaker.flow_gain),
        encoding="utf-8",
    )
    design = design_command(problem)
    assert design.verified
    (folder / "run0").mkdir()
    (folder / "run0" / "command.csv").write_text(write_command_csv(design), encoding="utf-8")
    return folder, problem, design


@pytest.mark.slow
def test_check_command_finds_its_scale_at_the_design_limit(case):
    """Item 5: the largest scale of a given command is where it reaches capacity x (1 - margin), as on the
    design's own curve, and not the capacity itself; checked on the model and on a building that differs."""
    folder, problem, design = case
    allowed = 1 - problem.design.margin
    on_model = check_capacity(problem, command=design.command, scales=[problem.scale])
    # The design sits on its design limit (stroke 0.980): checked, it fits up to its own scale and no further.
    assert max(design.utilization.values()) == pytest.approx(allowed, abs=1e-3)
    assert on_model.checked.max_scale == pytest.approx(problem.scale, rel=2e-3)
    plant = load_problem(folder / "plant.toml")  # the plant's building and shaker: the design did not see them
    report = check_capacity(plant, command=design.command, scales=[plant.scale])
    played = verify_command(
        plant.building, plant.shaker, design.command, plant.design.time_step, shaker_floor=plant.shaker_floor
    )
    largest = max(played.utilization.values())
    assert report.checked.max_scale == pytest.approx(plant.scale * allowed / largest, rel=1e-3)
    assert report.checked.max_scale * largest / plant.scale == pytest.approx(allowed, rel=1e-3)
    assert report.max_reproducible_scale in (None, report.checked.max_scale)
    assert any(f"design limit ({allowed:.3g} of capacity" in line for line in report.summary)
    for point in report.capacity_curve:  # the curve's verdict at the same limit
        assert (point.status == "verified") == (max(point.utilization.values()) <= allowed * (1 + 1e-6))


def test_write_outputs_removes_what_this_run_did_not_write(tmp_path):
    (tmp_path / "report.html").write_text("old verified report")
    (tmp_path / "notes.txt").write_text("the engineer's")
    written = write_outputs(tmp_path, {"design.json": "{}"}, owned=("design.json", "command.csv", "report.html"))
    assert [path.name for path in written] == ["design.json"]
    assert sorted(path.name for path in tmp_path.iterdir()) == ["design.json", "notes.txt"]
    with pytest.raises(ValueError, match="not among the run's owned outputs"):
        write_outputs(tmp_path, {"other.csv": ""}, owned=("design.json",))


@pytest.mark.slow
def test_a_failed_design_leaves_no_earlier_report_beside_it(case, tmp_path, capsys):
    """Item 6: a verified design's report, then a failed design into the same folder without --report."""
    folder = case[0]
    out = tmp_path / "out"
    first = _cli("design", str(folder / "problem.toml"), "--out", str(out), "--report", "--quiet")
    assert first.returncode == 0, first.stderr
    assert sorted(path.name for path in out.iterdir()) == ["command.csv", "design.json", "report.html"]
    failed = _main(
        capsys,
        "design", str(folder / "problem.toml"), "--out", str(out), "--solver", "osqp", "--setting", "max_iter=5",
    )  # fmt: skip
    assert failed.returncode == 3
    assert sorted(path.name for path in out.iterdir()) == ["design.json"]
    assert json.loads((out / "design.json").read_text())["status"] == "solver_failed"
    assert str(out / "report.html") not in failed.stdout


@pytest.mark.slow
def test_drive_files_are_drives_and_carry_their_level(case, tmp_path):
    """Items 8 and 9: ``export`` writes TIME_TYPE = DRIVE and the level, and --level scales every sample."""
    folder, _, design = case
    command = folder / "run0" / "command.csv"
    full = tmp_path / "full.drv"
    half = tmp_path / "half.drv"
    for out, level in ((full, []), (half, ["--level", "50%"])):
        result = _cli("export", str(command), "--format", "rpc3", "--precision", "float32", "--rate", "200",
                      "--out", str(out), *level)  # fmt: skip
        assert result.returncode == 0, result.stderr
    (full_channels, full_header), (half_channels, half_header) = rpc3.read(str(full)), rpc3.read(str(half))
    assert full_header["TIME_TYPE"] == half_header["TIME_TYPE"] == "DRIVE"
    assert full_header["LSSS.LEVEL"] == 1.0 and half_header["LSSS.LEVEL"] == 0.5
    full_values = np.asarray(full_channels[0].data, dtype=float)
    np.testing.assert_allclose(np.asarray(half_channels[0].data), 0.5 * full_values, rtol=1e-6, atol=1e-9)
    assert np.max(np.abs(full_values)) == pytest.approx(np.max(np.abs(design.command)), rel=1e-6)
    table = tmp_path / "half.csv"
    drive = export_drive(command, table, format="csv", rate=200, level=0.5)
    assert table.read_text().splitlines()[0] == "# level 0.5: 50 % of the designed command"
    assert drive.signal.level == 0.5 and "level 50 %" in drive.describe()
    assert read_recording(table).channel("shaker") == pytest.approx(np.asarray(half_channels[0].data), abs=1e-7)


@pytest.mark.parametrize(
    ("level", "words"), [("150%", "at most 100 %"), ("0", "above 0"), ("half", "such as '50%'"), ("-5%", "above 0")]
)
def test_bad_level_is_refused_before_any_file(case, tmp_path, level, words):
    folder = case[0]
    out = tmp_path / "x.drv"
    with pytest.raises(InputError) as caught:
        export_drive(folder / "run0" / "command.csv", out, format="rpc3", rate=200, level=level)
    assert caught.value.field == "--level" and words in caught.value.message
    assert not out.exists()


@pytest.mark.slow
def test_simulate_plays_a_command_at_a_level_on_a_plant_that_differs(case, tmp_path, capsys):
    """Item 9: ``simulate --command --level 50%`` records half of what the full command does on the
    plant (it is linear), and the level is refused for anything but a command."""
    folder = case[0]
    plant = load_plant(folder / "plant.toml")
    command = Command.from_csv(folder / "run0" / "command.csv")
    full = simulate_test(plant, command, rate=200, seed=1)
    out = tmp_path / "half.csv"
    result = _cli("simulate", str(folder / "plant.toml"), "--command", str(folder / "run0" / "command.csv"),
                  "--level", "50 %", "--seed", "1", "--out", str(out))  # fmt: skip
    assert result.returncode == 0, result.stderr
    half = read_recording(out)
    for name in ("a1", "a3", "stroke", "force", "flow"):
        scale = np.max(np.abs(full.channel(name)))
        np.testing.assert_allclose(half.channel(name), 0.5 * full.channel(name), rtol=0, atol=1e-6 * scale)
    refused = _main(capsys, "simulate", str(folder / "plant.toml"), "--random", "0.1 mm", "--duration", "5",
                   "--level", "50%", "--out", str(tmp_path / "r.csv"))  # fmt: skip
    assert refused.returncode == 2 and "--level: is for --command" in refused.stderr
    assert not (tmp_path / "r.csv").exists()
