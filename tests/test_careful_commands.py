"""Every command as careful as ``design`` (issue 25): bad input refused before any work.

Each kind of bad input a new user tried is a row of one table; every row asserts
the exit code, one line on stderr naming the field or path (no traceback, no
progress line before it) and an ``--out`` left byte for byte as it was (the
folder or file holds an earlier run's outputs before the call).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from campaign_helpers import TWO_STORY, write_campaign, write_command, write_iterate_run

from lsss_opt.cli import main

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
PAPER = PROBLEMS / "yu2005_elcentro.toml"


def _state(path: Path) -> dict[str, bytes] | None:
    """Every byte under ``path`` (a folder's files by relative name, a file as ''), None if absent."""
    if path.is_dir():
        return {str(p.relative_to(path)): p.read_bytes() for p in sorted(path.rglob("*")) if p.is_file()} or {}
    return {"": path.read_bytes()} if path.exists() else None


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    """The inputs the rows share; built once."""
    from lsss_opt.lab import Ambient, load_plant, simulate_test
    from lsss_opt.recording import write_recording

    folder = tmp_path_factory.mktemp("inputs")
    paths = {"command": write_command(folder / "command.csv")}
    paths["off_rest"] = write_command(folder / "off_rest.csv", at_rest=False)
    text = paths["command"].read_text().splitlines()
    paths["latin1"] = folder / "latin1.csv"
    paths["latin1"].write_bytes(("\n".join(text[:3]) + "\n# \xe9t\xe9\n").encode("latin-1"))
    paths["two_xc"] = folder / "two_xc.csv"
    rows = [f"{row},{2 * float(row.split(',')[1])!r}" for row in text[1:]]
    paths["two_xc"].write_text("\n".join([text[0] + ",xc_m", *rows]) + "\n")
    paths["two_time"] = folder / "two_time.csv"
    rows = [f"{3 * float(row.split(',')[0])!r},{row}" for row in text[1:]]
    paths["two_time"].write_text("\n".join(["time_s," + text[0], *rows]) + "\n")
    paths["plant"] = folder / "two_story.toml"
    paths["plant"].write_text(TWO_STORY)
    short = simulate_test(load_plant(paths["plant"]), Ambient(ground_rms=0.02), duration=5.0, rate=200.0, seed=1)
    paths["short"] = write_recording(short, folder / "short.csv")
    paths["ambient_latin1"] = folder / "ambient_latin1.csv"
    paths["ambient_latin1"].write_bytes(b"time_s,a1_m_s2,a2_m_s2\n0,0.1,0.2\n0.005,0.1\xe9,0.2\n")
    paths["ambient_twice"] = folder / "ambient_twice.csv"
    paths["ambient_twice"].write_text("time_s,a1_m_s2,a2_m_s2,a1_g\n0,0.1,0.2,0.01\n0.005,0.2,0.1,0.02\n")
    paths["a_file"] = folder / "a_file"
    paths["a_file"].write_text("not a folder\n")
    paths["campaign"] = write_campaign(folder / "campaign")
    twice = '[{ preset = "nees-ucla", floor = 2 }, { preset = "nees-ucla", floor = 2 }]'
    paths["campaign_twice"] = folder / "campaign" / "twice.toml"
    paths["campaign_twice"].write_text(paths["campaign"].read_text().replace('[{ preset = "nees-ucla" }]', twice))
    text = PAPER.read_text().replace('file = "data/', f'file = "{PROBLEMS / "data"}/')
    start = text.index("[shaker]")
    end = text.index("[design]")
    twice = '[[shakers]]\npreset = "nees-ucla"\nfloor = 3\n\n[[shakers]]\npreset = "nees-ucla"\nfloor = 3\n\n'
    paths["two_on_one_floor"] = folder / "two_on_one_floor.toml"
    paths["two_on_one_floor"].write_text(text[:start] + twice + text[end:])
    paths["unstable_delay"] = folder / "unstable_delay.toml"
    paths["unstable_delay"].write_text(text + '\n[design.uncertainty]\ndelay = ["0 ms", "400 ms"]\nscenarios = 2\n')
    trial = write_iterate_run(folder / "iterate")
    paths |= {f"iter_{name}": path for name, path in trial.items()}
    for name, content in (("not_utf8", b'{"iteration": "\xe9"}\n'), ("list", b"[1]\n"), ("one", ITERATION_ONE)):
        (folder / f"history_{name}").mkdir()
        (folder / f"history_{name}" / "iteration.json").write_bytes(content)
        paths[f"history_{name}"] = folder / f"history_{name}"
    paths["iter_bad_run"] = folder / "bad_run"  # the run's own iteration.json (the number) is not one
    paths["iter_bad_run"].mkdir()
    paths["iter_bad_command"] = paths["iter_bad_run"] / "command.csv"
    paths["iter_bad_command"].write_bytes(trial["command"].read_bytes())
    (paths["iter_bad_run"] / "iteration.json").write_bytes(b"[1]\n")
    return paths


#: An earlier iteration's file whose number is a word (the report drew it, after the new files were written).
ITERATION_ONE = b'{"iteration": "one", "measured_nrms": {"x1": 0.1}}\n'


def _earlier(out: Path, names: tuple[str, ...]) -> None:
    """An earlier run's outputs in ``out`` (a folder, or the file itself for one name ``''``)."""
    if names == ("",):
        out.write_bytes(b"an earlier run's file\n")
        return
    out.mkdir(parents=True, exist_ok=True)
    for name in names:
        (out / name).write_text(f"an earlier run's {name}\n")


ITERATE = (
    "iterate {iter_problem} --command {iter_command} --measured {iter_recording} --floors a1,a2 --run-scale 0.5"
    " --out {out}"
)
ITERATED = "dir:command.csv,iteration.json,report.html"

# id: (argv with {placeholders}, --out kind, expected exit code, text the one stderr line must hold)
# --out kinds: "dir:<names>" a folder holding an earlier run's files, "file" an earlier file, "new" absent.
ROWS = {
    # simulate: memory bombs, a folder as --out
    "simulate-duration-1e9": (
        "simulate {plant} --ambient --ground-rms '0.002 g' --duration 1e9 --out {out}.csv", "file", 2, "duration"
    ),
    "simulate-ambient-duration-1e8": (
        "simulate {plant} --ambient --ground-rms '0.002 g' --duration 1e8 --out {out}.csv", "file", 2, "duration"
    ),
    "simulate-rate-1e9": (
        "simulate {plant} --ambient --ground-rms '0.002 g' --duration 10 --rate 1e9 --out {out}.csv", "file", 2,
        "rate: got 1e+09 Hz",
    ),
    "simulate-out-is-a-folder": (
        "simulate {plant} --ambient --ground-rms '0.002 g' --duration 10 --out {out}.csv", "dir:keep.txt", 2,
        "is a folder",
    ),
    "simulate-out-under-a-file": (
        "simulate {plant} --ambient --ground-rms '0.002 g' --duration 10 --out {a_file}/x.csv", "none", 2,
        "is a file, not a folder",
    ),
    # export: memory bombs, the command reader, channel names, --out
    "export-rpc3-rate-1e12": ("export {command} --format rpc3 --rate 1e12 --out {out}.rsp", "file", 2, "--rate"),
    "export-csv-rate-1e9": ("export {command} --format csv --rate 1e9 --out {out}.csv", "file", 2, "--rate"),
    "export-ramp-1e10": ("export {off_rest} --format csv --rate 200 --ramp 1e10 --out {out}.csv", "file", 2, "--ramp"),
    "export-not-utf8": ("export {latin1} --format csv --rate 200 --out {out}.csv", "file", 2, "not UTF-8"),
    "export-two-xc-columns": ("export {two_xc} --format csv --rate 200 --out {out}.csv", "file", 2, "'xc_m' twice"),
    "export-two-time-columns": (
        "export {two_time} --format csv --rate 200 --out {out}.csv", "file", 2, "'time_s' twice"
    ),
    "export-rpc3-long-channel": (
        "export {command} --format rpc3 --rate 200 --channel " + "c" * 200 + " --out {out}.rsp", "file", 2,
        "--channel: got 'ccc",
    ),
    "export-out-unwritable": ("export {command} --format csv --rate 200 --out {a_file}/x.csv", "none", 2, "--out"),
    # the shared command reader, through check
    "check-command-not-utf8": ("check {paper} --command {latin1} --out {out}", "dir:report.html", 2, "not UTF-8"),
    # identify: --out under a file before the work, reader, record length advice, no numpy warnings
    "identify-out-under-a-file": (
        "identify {short} --kind ambient --floors a1,a2 --out {a_file}/id", "none", 2, "is a file, not a folder"
    ),
    "identify-not-utf8": (
        "identify {ambient_latin1} --kind ambient --floors a1,a2 --out {out}", "dir:building.toml", 2, "not UTF-8"
    ),
    "identify-duplicated-channel": (
        "identify {ambient_twice} --kind ambient --floors a1,a2 --out {out}", "dir:building.toml", 2,
        "channel 'a1': appears 2 times",
    ),
    "identify-5-s-record": (
        "identify {short} --kind ambient --floors a1,a2 --out {out}", "dir:building.toml,identification.json", 2,
        "periods of the lowest mode (4.",
    ),
    # campaign: every error before the first progress line
    "campaign-workers-0": ("campaign {campaign} --workers 0 --out {out}", "new", 2, "--workers: got 0"),
    "campaign-workers-minus-2": ("campaign {campaign} --workers -2 --out {out}", "new", 2, "--workers: got -2"),
    "campaign-retries-minus-1": ("campaign {campaign} --retries -1 --out {out}", "new", 2, "--retries: got -1"),
    "campaign-scheduler-not-a-port": (
        "campaign {campaign} --scheduler tcp://127.0.0.1:notaport --out {out}", "new", 2, "--scheduler: got"
    ),
    "campaign-scheduler-unreachable": (
        "campaign {campaign} --scheduler tcp://127.0.0.1:9 --out {out}", "new", 2, "no Dask scheduler answered"
    ),
    "campaign-scheduler-and-workers": (
        "campaign {campaign} --scheduler tcp://127.0.0.1:9 --workers 2 --out {out}", "new", 2, "--workers"
    ),
    "campaign-out-a-file": ("campaign {campaign} --out {out}", "file", 2, "exists and is not a folder"),
    "campaign-out-holds-campaign-csv": (
        "campaign {campaign} --out {out}", "dir:campaign.csv", 2, "holds an earlier campaign.csv"
    ),
    "campaign-resume-unreadable-settings": (
        "campaign {campaign} --resume --out {out}", "dir:campaign.csv,campaign.json", 2, "--resume"
    ),
    "campaign-resume-other-settings": (
        "campaign {campaign} --resume --out {out}", "resume:settings", 2, "differ from those of the rows"
    ),
    "campaign-resume-foreign-row": (
        "campaign {campaign} --resume --out {out}", "resume:row", 2, "which is not in this campaign"
    ),
    # iterate: --history and the run's own iteration.json, --out, --delay, the command reader
    "iterate-history-not-utf8": (
        ITERATE + " --history {history_not_utf8}", ITERATED, 2, "--history: '{history_not_utf8}/iteration.json' is not"
    ),
    "iterate-history-a-list": (
        ITERATE + " --history {history_list}", ITERATED, 2, "--history: '{history_list}/iteration.json' holds a JSON"
    ),
    "iterate-history-iteration-one": (
        ITERATE + " --history {history_one}", ITERATED, 2, "{history_one}/iteration.json': 'iteration' is 'one'"
    ),
    "iterate-run-iteration-json-a-list": (
        ITERATE.replace("{iter_command}", "{iter_bad_command}"), ITERATED, 2, "--command: '{iter_bad_run}/iteration"
    ),
    "iterate-out-under-a-file": (
        ITERATE.replace("{out}", "{a_file}/next"), "none", 2, "is a file, not a folder"
    ),
    "iterate-delay-500": (ITERATE + " --delay 500", ITERATED, 2, "delay: the recording covers 0.000..5.275 s"),
    "iterate-delay-minus-5": (ITERATE + " --delay -5", ITERATED, 2, "delay: the recording covers 0.000..5.275 s"),
    "iterate-command-not-utf8": (ITERATE.replace("{iter_command}", "{latin1}"), ITERATED, 2, "not UTF-8"),
    # problem files: one rule for two shakers on one floor; the unstable delay named
    "design-two-shakers-one-floor": (
        "design {two_on_one_floor} --out {out}", "dir:design.json", 2, "shakers[1].floor: got 3, the floor of"
    ),
    "check-two-shakers-one-floor": (
        "check {two_on_one_floor} --out {out}", "dir:report.html", 2, "shakers[1].floor: got 3, the floor of"
    ),
    "campaign-two-shakers-one-floor": (
        "campaign {campaign_twice} --out {out}", "new", 2, "'roof'.shakers[1].floor: got 2, the floor of"
    ),
    "design-unstable-uncertainty-delay": (
        "design {unstable_delay} --out {out}", "dir:design.json", 2, "design.uncertainty.delay:"
    ),
}  # fmt: skip


def _resume_folder(out: Path, campaign: Path, kind: str) -> None:
    """An --out of an earlier run of ``campaign`` whose settings or rows do not belong to it."""
    from lsss_opt.campaign import COLUMNS, load_campaign

    out.mkdir()
    loaded = load_campaign(campaign)
    settings = {"design": loaded.design, "check": loaded.check.as_dict(), "cases": {}}
    if kind == "settings":
        settings["check"] = {**settings["check"], "threshold": 0.5}
    (out / "campaign.json").write_text(json.dumps(settings))
    row = ["elsewhere", "other", "roof", *([""] * (len(COLUMNS) - 3))]
    (out / "campaign.csv").write_text(",".join(COLUMNS) + "\n" + (",".join(row) + "\n" if kind == "row" else ""))


@pytest.mark.parametrize("row", list(ROWS), ids=list(ROWS))
def test_bad_input_is_one_line_exit_2_and_out_untouched(row, files, tmp_path, capsys):
    import re
    import shlex

    template, kind, code, text = ROWS[row]
    suffix = re.search(r"\{out\}(\.\w+)?", template)
    out = tmp_path / ("out" + (suffix.group(1) or "" if suffix else ""))
    if kind == "file":
        _earlier(out, ("",))
    elif kind.startswith("dir:"):
        _earlier(out, tuple(kind[4:].split(",")))
    elif kind.startswith("resume:"):
        _resume_folder(out, files["campaign"], kind.split(":")[1])
    if row == "campaign-resume-unreadable-settings":
        (out / "campaign.json").write_text("{not json")
    places = {name: str(path) for name, path in files.items()} | {"out": str(tmp_path / "out"), "paper": str(PAPER)}
    argv = [part.format(**places) for part in shlex.split(template)]
    before = _state(out), _state(files["a_file"])
    try:
        exit_code = main(argv)
    except SystemExit as exc:  # argparse's own refusals
        exit_code = exc.code
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert exit_code == code, captured.err
    assert len(lines) == 1, lines  # no progress line, no warning, no traceback before or after it
    assert lines[0].startswith("lsss-opt: error: "), lines
    assert text.format(**places) in lines[0], lines[0]
    assert captured.out == ""
    assert (_state(out), _state(files["a_file"])) == before
    assert [p.name for p in tmp_path.rglob(".*")] == []  # no temporary, probe or staging folder


def test_short_record_advice_is_the_first_modes(files, tmp_path, capsys):
    """A 5 s ambient record of a two-story building (first mode 4.50 Hz): the length asked for is 200
    periods of that mode (44 s), not of the second (10.7 Hz, 19 s), and no numpy warning is printed."""
    import re

    from lsss_opt.lab import load_plant

    first = load_plant(files["plant"]).building.modal_properties().frequencies[0]
    code = main(["identify", str(files["short"]), "--kind", "ambient", "--floors", "a1,a2", "--out", str(tmp_path)])
    line = capsys.readouterr().err.strip()
    found = re.search(r"lowest mode \(([0-9.]+) Hz\); expected at least 200 periods \(([0-9]+) s\)", line)
    assert code == 2 and found and "\n" not in line, line
    assert abs(float(found.group(1)) / first - 1) < 0.03
    assert abs(float(found.group(2)) * first / 200 - 1) < 0.05


@pytest.mark.parametrize("scale", [0.1, 1000.0])
def test_a_record_beyond_capacity_is_said_not_reproduced_and_exits_3(scale, files, tmp_path, capsys):
    """The soft two-story building on El Centro x 0.1 reproduces it (exit 0); x 1000 (the issue's 1e4 times)
    the command is within limits but its NRMS is 0.999 on every floor: exit 3, said on stderr, pointed to check."""
    source = files["iter_problem"].read_text()
    problem = files["iter_problem"].parent / f"scale_{scale:g}.toml"
    problem.write_text(source.replace("scale = 0.1\n", f"scale = {scale!r}\n"), encoding="utf-8")
    code = main(["design", str(problem), "--out", str(tmp_path / "out"), "--quiet"])
    captured = capsys.readouterr()
    report = json.loads((tmp_path / "out" / "design.json").read_text())
    worst = max(value for key, value in report["nrms"].items() if key.startswith("x"))
    assert report["verified"] and report["beyond_capacity"] is (scale > 1), report["nrms"]
    if scale < 1:
        assert code == 0 and worst < 0.15 and captured.err == "", captured.err
        assert "it reproduces the record" in captured.out
        return
    assert code == 3 and worst > 0.99, (code, report["nrms"])
    lines = captured.err.splitlines()
    assert len(lines) == 1 and "does not reproduce the record" in lines[0] and "lsss-opt check" in lines[0], lines
    assert "NRMS 0.99" in lines[0]
