"""The design report: ``lsss-opt design --report`` and the CommandDesign helpers
(issue 14, item 4)."""

from __future__ import annotations

import dataclasses
import html
import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from browser_helpers import layout, overlaps, render, summary_rows

from lsss_opt.design import design_report_html, fidelity_line, fidelity_ok

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "lsss_opt.cli", *args], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def designed(tmp_path_factory):
    """The paper's example designed from the command line with a strict fidelity threshold."""
    out = tmp_path_factory.mktemp("design") / "out"
    result = _run(
        "design", str(PROBLEMS / "yu2005_elcentro.toml"), "--out", str(out), "--report", "--threshold", "0.05"
    )
    return out, result


@pytest.mark.slow
def test_design_report_beside_command_and_fidelity_stated(designed):
    out, result = designed
    assert result.returncode == 0, result.stderr  # verified: safe to play ...
    assert sorted(p.name for p in out.iterdir()) == ["command.csv", "design.json", "report.html"]
    report = json.loads((out / "design.json").read_text())
    worst = max(v for k, v in report["nrms"].items() if k.startswith("x"))
    assert 0.05 < worst < 0.15  # ... and it reproduces the record to 0.15 but not to 0.05
    assert report["verified"] is True and report["fidelity_ok"] is False and report["nrms_threshold"] == 0.05
    fidelity, last = result.stdout.strip().splitlines()[-2:]
    assert fidelity.startswith("fidelity:") and f"{worst:.3f}" in fidelity and "> threshold 0.05" in fidelity
    assert "safe to play, but it does not reproduce the record" in fidelity
    # The last line says what "safe" was checked on: the model, and plausible plants by the sensitivity table.
    assert last.startswith("claim: within limits on the model; on plausible plants") and "first order" in last
    assert report["checked_on"].startswith("the model; plausible plants")
    page = (out / "report.html").read_text()
    assert "http://" not in page and "https://" not in page  # self-contained
    text = html.unescape(re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", page))
    # The limits table shows design.json's peaks and times in display units; every active stretch is listed.
    for key, factor, digits in (("stroke_m", 1.0, ".3f"), ("force_n", 1e-3, ".1f"), ("flow_m3_s", 60000.0, ".0f")):
        assert f"<td>{report['peaks'][key] * factor:{digits}}</td><td>{report['peak_times_s'][key]:.2f}</td>" in text
    assert text.count("<td>stroke [m]</td>") >= 1 + sum(a["limit"] == "stroke_m" for a in report["active_limits"])
    # NRMS one row a floor, roof first: displacement (verified, design model), then acceleration.
    nrms, predicted = report["nrms"], report["nrms_predicted"]
    plain = text.replace(' class="over"', "")
    for floor in (3, 2, 1):
        name = "floor 3 (roof)" if floor == 3 else f"floor {floor}"
        cells = [nrms[f"x{floor}"], predicted[f"x{floor}"], nrms[f"a{floor}"], predicted[f"a{floor}"]]
        assert f"<td>{name}</td>" + "".join(f"<td>{v:.3f}</td>" for v in cells) in plain
    assert text.count('<td class="over">') == sum(v[f"x{f}"] > 0.05 for v in (nrms, predicted) for f in (1, 2, 3))
    assert f"<td>{report['solver']}</td>" in text and "solve time [s]" in text
    assert "does not reproduce the record to the threshold 0.05" in text
    # command against limits, every floor's responses, the scorecard's floor response spectra
    assert page.count("data:image/png;base64,") == 3


@pytest.fixture(scope="module")
def short_design(paper_problem):
    """The paper's example on the record's first 8 s and a 3 s quiet tail (a fast verified design)."""
    from lsss_opt.design import design_command

    motion = paper_problem.ground_motion
    keep = round(8.0 / motion.time_step)
    acceleration = np.concatenate([motion.acceleration[:keep], np.zeros(round(3.0 / motion.time_step))])
    short = dataclasses.replace(
        paper_problem, ground_motion=dataclasses.replace(motion, acceleration=acceleration, history=("first 8 s",))
    )
    return short, design_command(short)


@pytest.mark.slow
def test_command_design_helpers(short_design, tmp_path):
    from lsss_opt.design import design_figures, write_command_csv, write_design_report

    problem, design = short_design
    assert design.verified
    worst = max(v for k, v in design.nrms.items() if k.startswith("x"))
    assert fidelity_ok(design, worst * 1.01) and not fidelity_ok(design, worst * 0.99)
    assert fidelity_ok(design) is (worst <= 0.15)
    text = write_command_csv(design)
    assert text.splitlines()[0] == "time_s,xc_m,xsa_m,xs_m,force_n,flow_m3_s"
    table = np.loadtxt(text.splitlines()[1:], delimiter=",")
    np.testing.assert_allclose(table[:, 1], design.command, rtol=1e-9, atol=1e-15)
    figures = design_figures(design)
    assert sorted(figures) == ["command.png", "responses.png"]
    path = write_design_report(design, tmp_path / "new" / "folder", problem, nrms_threshold=worst * 0.99)
    assert path == tmp_path / "new" / "folder" / "report.html"
    text = html.unescape(path.read_text())
    assert "does not reproduce the record" in text and f"NRMS {worst:.3f}" in text
    assert fidelity_line(design, worst * 1.01).endswith("it reproduces the record")


def test_bad_threshold_is_refused_before_work(tmp_path, capsys):
    from lsss_opt.cli import main

    out = tmp_path / "out"
    # The command line's function in this process (exit code and stderr; tests/test_cli.py runs processes).
    code = main(["design", str(PROBLEMS / "yu2005_elcentro.toml"), "--out", str(out), "--threshold", "0"])
    stderr = capsys.readouterr().err
    assert code == 2 and "--threshold" in stderr
    assert len(stderr.strip().splitlines()) == 1 and not out.exists()


@pytest.mark.slow
def test_design_report_first_screen_shows_the_summary(designed, tmp_path):
    out, _ = designed
    pixels, text = render(out / "report.html", tmp_path)
    rows = summary_rows(pixels)
    assert rows.size > 50 and rows.max() < 800
    assert "Within limits on the model:" in text and "Fidelity, separately:" in text
    # The three figures decode and render at a readable size in the browser's DOM.
    assert text.count("<img") == 3
    laid = layout(out / "report.html", tmp_path, width=1400)  # issue 24: nothing overflows or overlaps at 1,400 px
    assert laid["document"] <= laid["window"] and not overlaps(laid["boxes"]), laid
    assert all(box["right"] <= laid["window"] for box in laid["boxes"])


@pytest.mark.slow
def test_unverified_design_report_says_do_not_play(short_design):
    from lsss_opt.design import design_command

    problem, _ = short_design  # the record's first 8 s: what the page says does not depend on its length
    failed = design_command(problem, solver="clarabel", max_iter=2)
    assert not failed.verified
    page = design_report_html(failed, problem)
    assert "do not play it" in html.unescape(page)
    assert fidelity_line(failed).startswith("fidelity:")
    assert fidelity_ok(failed) is (failed.verification is not None and max(
        v for k, v in failed.nrms.items() if k.startswith("x")) <= 0.15)  # fmt: skip


@pytest.mark.parametrize("floors", [3, 7])
def test_panel_labels_sit_where_the_traces_are_quiet_and_every_column_has_a_time_axis(monkeypatch, floors):
    """Issue 24: a floor's "floor N: NRMS" label covers none of the samples drawn (the strong motion comes
    early, the label goes where the trace is quiet), and in the small multiples of a 7-story building the
    floor-4 panel, above an empty slot, has its own time axis like every column's lowest panel."""
    import lsss_opt._figures as figures

    drawn = []
    monkeypatch.setattr(figures, "png", lambda figure: drawn.append(figure) or b"")
    time = np.arange(0.0, 30.0, 0.01)
    envelope = np.exp(-(((time - 4.0) / 2.5) ** 2))  # the strong motion in the first seconds, then quiet
    shapes = np.arange(1, floors + 1)
    x = envelope[:, None] * np.sin(2 * np.pi * 1.2 * time)[:, None] * shapes * 1e-3
    a = envelope[:, None] * np.sin(2 * np.pi * 3.1 * time)[:, None] * shapes
    nrms = {f"{kind}{floor}": 0.1 for kind in "xa" for floor in shapes}
    figures.response_figures(time, {"x": 1.05 * x, "a": 1.05 * a}, {"x": x, "a": a}, nrms, label="design")
    assert len(drawn) == (1 if floors <= figures.ROWS_SIDE_BY_SIDE else 2)
    for figure in drawn:
        figure.canvas.draw()
        renderer = figure.canvas.get_renderer()
        panels = [axis for axis in figure.axes if axis.get_visible()]
        assert len(panels) == (2 * floors if len(drawn) == 1 else floors)
        for axis in panels:
            (label,) = [text for text in axis.texts if text.get_text().startswith("floor ")]
            box = label.get_window_extent(renderer)
            for line in axis.get_lines():
                points = axis.transData.transform(np.column_stack(line.get_data()))
                inside = (points[:, 0] >= box.x0) & (points[:, 0] <= box.x1)
                inside &= (points[:, 1] >= box.y0) & (points[:, 1] <= box.y1)
                assert not inside.any(), (label.get_text(), int(inside.sum()))
        if len(drawn) == 2:
            by_floor = {int(axis.texts[0].get_text().split()[1].rstrip(":")): axis for axis in panels}
            ticks = [tick for tick in by_floor[4].get_xticklabels() if tick.get_visible() and tick.get_text()]
            assert ticks and by_floor[4].get_xlabel() == "time [s]"
    figures.pyplot().close("all")


def test_a_shakers_figure_is_headed_by_its_shaker_not_its_file_name():
    """Issue 24: a two-shaker report headed its command figures "command1.png", "command2.png"."""
    from lsss_opt._html import figure_titles
    from lsss_opt.capacity import FIGURE_TITLES

    heading, caption = figure_titles(FIGURE_TITLES, "command2.png")
    assert heading.startswith("Shaker 2: ") and "command" in heading and caption == FIGURE_TITLES["command.png"][1]
    assert figure_titles(FIGURE_TITLES, "nrms.png") == FIGURE_TITLES["nrms.png"]
    assert ".png" not in figure_titles({}, "error_spectra.png")[0]
