"""The command line: output, JSON, and one-line errors with exit code 2."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from lsss_opt import PAPER_TABLE2

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _run(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "lsss_opt.cli", *args], capture_output=True, text=True, cwd=cwd, timeout=300
    )


def _first_seconds(folder: Path, seconds: float = 6.0) -> Path:
    """The bundled example with El Centro's first ``seconds`` (its strongest) only, written into ``folder``."""
    lines = (PROBLEMS / "data" / "elcentro_1940_ns_g_dt0.02.txt").read_text().splitlines()
    (folder / "record.txt").write_text("\n".join(line for line in lines if float(line.split()[0]) <= seconds) + "\n")
    text = (PROBLEMS / "yu2005_elcentro.toml").read_text()
    path = folder / "first_seconds.toml"
    path.write_text(text.replace('file = "data/elcentro_1940_ns_g_dt0.02.txt"', 'file = "record.txt"'))
    return path


def _main(capsys, *args: str) -> subprocess.CompletedProcess[str]:
    """The same command through ``lsss_opt.cli.main`` in this process: its exit code and what it printed
    (a second of imports cheaper than a process; the true processes are the design writing its files, exit 3,
    argparse's refusals, ``--version`` and one bad problem file)."""
    from lsss_opt.cli import main

    code = main(list(args))
    captured = capsys.readouterr()
    return subprocess.CompletedProcess(list(args), code, captured.out, captured.err)


def test_table2_json(tmp_path):
    out = tmp_path / "table2.json"
    result = _run("table2", "--json", str(out))
    assert result.returncode == 0, result.stderr
    assert "least_squares" in result.stdout and "paper" in result.stdout
    assert "variant: newmark (the default)" in result.stdout and "tfm_x1.x1 (ours" in result.stdout
    data = json.loads(out.read_text())
    errors = data["errors"]
    assert set(errors) == {"tfm_x1", "tfm_x2", "tfm_x3", "tfm_drift32", "least_squares"}
    for floor in (1, 2, 3):
        assert errors["least_squares"][f"x{floor}"] == pytest.approx(
            PAPER_TABLE2["least_squares"][f"x{floor}"], abs=0.005
        )
    assert errors["tfm_x3"]["x3"] < 0.01
    assert data["variant"] == "newmark" and len(data["reproduced"]) == 36
    assert set(data["reasons"]) == {key for key, ok in data["reproduced"].items() if not ok}
    assert "tfm_x1.a3" in data["reasons"] and "25 Hz" in data["reasons"]["tfm_x1.a3"]


def _bad_problem(tmp_path: Path, replace: tuple[str, str]) -> Path:
    text = (PROBLEMS / "yu2005_elcentro.toml").read_text()
    text = text.replace('file = "data/', f'file = "{PROBLEMS}/data/')
    assert replace[0] in text
    path = tmp_path / "bad.toml"
    path.write_text(text.replace(*replace))
    return path


@pytest.mark.parametrize(
    ("replace", "field"),
    [
        (("damping = 0.05", "damping = 1.5"), "building.damping"),
        (('time_step = "0.01 s"', 'time_step = "0.02 s"'), "design.time_step"),
        (('unit = "g"', 'unit = "furlong"'), "ground_motion.unit"),
        (('preset = "nees-ucla"', 'preset = "nees-ucla"\nstroke = "15 kip"'), "shaker.stroke"),
        (("floor = 3", "floor = 4"), "shaker.floor"),
    ],
)
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, capsys, replace, field):
    problem = _bad_problem(tmp_path, replace)
    out = tmp_path / "table2.json"
    result = _main(capsys, "table2", "--problem", str(problem), "--json", str(out))
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert field in lines[0]
    assert "Traceback" not in result.stderr
    assert not out.exists()


def test_unknown_command_and_missing_folder(tmp_path, capsys):
    result = _run("tabel2")
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    result = _main(capsys, "table2", "--json", str(tmp_path / "missing" / "t.json"))
    assert result.returncode == 2 and "--json" in result.stderr


@pytest.mark.slow
def test_design_writes_verified_command_and_report(tmp_path):
    out = tmp_path / "out"
    result = _run("design", str(PROBLEMS / "yu2005_elcentro.toml"), "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "solving with " in result.stderr  # progress (the chain's first installed backend)
    lines = (out / "command.csv").read_text().splitlines()
    assert lines[0] == "time_s,xc_m,xsa_m,xs_m,force_n,flow_m3_s"
    assert len(lines) == 1 + 3119 + 500
    table = [[float(v) for v in line.split(",")] for line in lines[1:]]
    assert table[0] == [0.0] * 6
    assert max(abs(row[3]) for row in table) <= 0.381
    report = json.loads((out / "design.json").read_text())
    assert report["status"] == "verified"
    assert (report["solver"], report["solver_status"]) in {("hpipm", "SUCCESS"), ("clarabel", "Solved")}
    assert report["solver"] == report["solver_chain"][0]
    for key in ("build_time_s", "solve_time_s"):
        assert report[key] > 0
    for table_name in ("limits", "peaks", "utilization"):
        assert set(report[table_name]) == {"stroke_m", "force_n", "flow_m3_s"}
    assert report["limits"]["stroke_m"] == pytest.approx(0.381)
    assert report["limits"]["flow_m3_s"] == pytest.approx(340.7 / 60000, rel=1e-4)
    assert all(report["peaks"][k] <= report["limits"][k] * (1 + 1e-6) for k in report["limits"])
    assert set(report["nrms"]) == {"x1", "x2", "x3", "a1", "a2", "a3"}


@pytest.mark.slow
def test_design_that_cannot_be_verified_exits_3_without_command(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "command.csv").write_text("stale\n")
    result = _run("design", str(_first_seconds(tmp_path)), "--out", str(out), "--setting", "max_iter=2")
    assert result.returncode == 3, result.stderr
    report = json.loads((out / "design.json").read_text())
    assert report["status"] in ("solver_failed", "inaccurate")
    assert report["verified"] is False and "clarabel" in report["message"]
    assert not (out / "command.csv").exists()


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (("--solver", "nonsense"), "clarabel"),
        (("--setting", "no_such_setting=1"), "settings.no_such_setting"),
        (("--setting", "oops"), "--setting"),
    ],
)
def test_design_bad_input_exit_2_nothing_written(tmp_path, capsys, args, expected):
    out = tmp_path / "out"
    result = _main(capsys, "design", str(PROBLEMS / "yu2005_elcentro.toml"), "--out", str(out), *args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and expected in lines[0] and "Traceback" not in result.stderr
    assert not out.exists()


def test_design_bad_problem_exit_2_nothing_written(tmp_path):
    problem = _bad_problem(tmp_path, ('time_step = "0.01 s"', 'time_step = "0.01 s"\nmargin = 1.5'))
    out = tmp_path / "out"
    result = _run("design", str(problem), "--out", str(out))
    assert result.returncode == 2 and "design.margin" in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


@pytest.mark.slow
def test_check_writes_capacity_json(tmp_path, capsys):
    # In this process (a process's imports cheaper; a process writing its files: test_design_writes_...).
    out = tmp_path / "check"
    toml = str(_first_seconds(tmp_path))  # the files and their numbers; the whole record's: tests/test_capacity.py
    result = _main(capsys, "check", toml, "--out", str(out), "--scales", "0.15", "--quiet")
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""  # --quiet: no progress lines
    from lsss_opt.cli import main

    with pytest.raises(SystemExit) as done:
        main(["check", "--help"])
    assert done.value.code == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert all(path.name in help_text for path in out.iterdir())  # --help names every file check writes
    data = json.loads((out / "capacity.json").read_text())
    assert data["methods"]["least_squares"]["utilization"]["stroke_m"] > 1.5
    assert data["max_reproducible_scale"] == pytest.approx(0.15)
    assert "may go further" in result.stdout
    page = (out / "report.html").read_text()
    assert data["summary"][0].split(" at scale")[0].replace("'", "&#x27;") in page
    assert page.count("data:image/png;base64,") == 7  # the six files' and the scorecard's spectra (embedded only)
    assert sorted(p.name for p in out.glob("*.png")) == [
        "capacity_curve.png", "command.png", "envelope.png", "filters.png", "h_csi.png", "responses.png",
    ]  # fmt: skip


@pytest.mark.parametrize(
    ("args", "field"), [(("--scales", "0.1,abc"), "--scales"), (("--threshold", "-1"), "--threshold")]
)
def test_check_bad_input_exit_2(tmp_path, capsys, args, field):
    out = tmp_path / "check"
    result = _main(capsys, "check", str(PROBLEMS / "yu2005_elcentro.toml"), "--out", str(out), *args)
    assert result.returncode == 2 and field in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1
    assert not out.exists()


def test_version():
    import lsss_opt

    result = _run("--version")
    lines = result.stdout.strip().splitlines()
    assert result.returncode == 0 and lines[0] == f"lsss-opt {lsss_opt.__version__}"
    assert lines[1].startswith("backends: ") and "clarabel" in lines[1]
    assert lines[2].startswith("hpipm library: ")


def test_every_subcommand_takes_quiet():
    from lsss_opt.cli._main import _build_parser

    parser = _build_parser()
    subcommands = next(action for action in parser._actions if action.dest == "command").choices
    assert {"table2", "design", "check", "bench"} <= set(subcommands)
    for name, subparser in subcommands.items():
        assert "--quiet" in subparser._option_string_actions, name


def test_table2_quiet_prints_the_table_and_nothing_on_stderr(capsys):
    loud = _main(capsys, "table2")
    quiet = _main(capsys, "table2", "--quiet")
    assert loud.returncode == quiet.returncode == 0
    assert "Table II: least_squares" in loud.stderr and quiet.stderr == ""
    assert quiet.stdout == loud.stdout


def test_the_verdict_of_a_design_beyond_capacity_is_said_once(tmp_path, capsys):
    """Issue 24: 4 s of El Centro x2 on a 3-story frame is beyond the shaker (exit 3): the fidelity verdict is
    printed once (on stderr, the reason for the exit code, not also on stdout), with the largest NRMS."""
    import numpy as np

    from lsss_opt.cli import main

    np.savetxt(tmp_path / "record.txt", np.loadtxt(PROBLEMS / "data" / "elcentro_1940_ns_g_dt0.02.txt")[:200])
    problem = tmp_path / "problem.toml"
    problem.write_text(
        '[building]\nmodel = "shear"\nstory_masses = [60, 50, 40]\nmass_unit = "t"\n'
        'story_stiffnesses = [120, 100, 80]\nstiffness_unit = "MN/m"\ndamping = 0.04\n'
        '[ground_motion]\nfile = "record.txt"\nformat = "two-column"\nunit = "g"\nscale = 2.0\n'
        '[shaker]\npreset = "nees-ucla"\n[design]\ntime_step = "0.02 s"\nquiet_tail = "2 s"\n'
    )
    code = main(["design", str(problem), "--out", str(tmp_path / "out"), "--quiet"])
    captured = capsys.readouterr()
    assert code == 3, captured.err
    said = (captured.out + captured.err).splitlines()
    fidelity = [line for line in said if "does not reproduce" in line]
    assert len(fidelity) == 1 and captured.err.splitlines() == fidelity, said
    nrms = json.loads((tmp_path / "out" / "design.json").read_text())["nrms"]
    assert f"{max(nrms[f'x{floor}'] for floor in (1, 2, 3)):.3f}" in fidelity[0]


def test_a_stopped_campaign_says_resume(tmp_path, capsys, monkeypatch):
    """Issue 24: SIGTERM (SystemExit 143 from cli._main's handler) in the middle of a campaign says where the
    finished cases are and that --resume runs the rest; the exit code stays the signal's."""
    from campaign_helpers import write_campaign, write_records

    import lsss_opt.campaign
    from lsss_opt.cli import main

    write_records(tmp_path)
    out = tmp_path / "out"

    def stopped(campaign, folder, **_options):
        (out / "campaign.csv").parent.mkdir(parents=True)
        (out / "campaign.csv").write_text("building,record\n")
        raise SystemExit(143)  # as the SIGTERM handler does mid-run

    monkeypatch.setattr(lsss_opt.campaign, "run_campaign", stopped)
    with pytest.raises(SystemExit) as caught:
        main(["campaign", str(write_campaign(tmp_path)), "--out", str(out)])
    assert caught.value.code == 143
    (line,) = capsys.readouterr().err.splitlines()
    assert str(out / "campaign.csv") in line and "--resume" in line


def test_every_help_names_the_files_its_command_writes(capsys):
    """Issue 24: --help of iterate omitted report.html, of check nrms.png: each now ends with what it writes,
    from one table (cli._common.WRITES), the check's figures the same names as capacity.FIGURE_TITLES."""
    from lsss_opt.capacity import FIGURE_TITLES
    from lsss_opt.cli import main
    from lsss_opt.cli._common import CHECK_FIGURES, CHECK_OUTPUTS, WRITES
    from lsss_opt.cli._main import SUBCOMMANDS
    from lsss_opt.cli.design import DESIGN_OUTPUTS
    from lsss_opt.cli.iterate import ITERATE_OUTPUTS

    assert set(CHECK_FIGURES) == set(FIGURE_TITLES)
    expected = {
        "design": DESIGN_OUTPUTS,
        "check": (*CHECK_OUTPUTS, *CHECK_FIGURES),
        "iterate": (*ITERATE_OUTPUTS, "drive_002.drv"),
        "identify": ("building.toml", "identification.json", "report.html"),  # identify/_output's IDENTIFY_OUTPUTS
        "campaign": ("campaign.csv", "campaign.html", "capacity.json"),
    }
    assert set(WRITES) == {module.__name__.rsplit(".", 1)[1] for module in SUBCOMMANDS}
    for command, files in expected.items():
        with pytest.raises(SystemExit) as done:
            main([command, "--help"])
        assert done.value.code == 0
        text = " ".join(capsys.readouterr().out.split())
        missing = [name for name in files if name not in text]
        assert not missing, (command, missing)
