"""Campaign files: cases, their problems, and one-line errors before any work."""

from __future__ import annotations

import socket
import subprocess
import sys
import time

import numpy as np
import pytest
from campaign_helpers import write_campaign, write_problem

from lsss_opt.campaign import COLUMNS, campaign_html, load_campaign, read_rows
from lsss_opt.errors import InputError
from lsss_opt.problem import load_problem

#: campaign.csv's columns before the scorecard's (issue 24).
EARLIER_COLUMNS = (
    "building", "record", "placement", "status", "max_reproducible_scale", "binding_limit", "ls_max_scale",
    "nrms_at_max", "max_scale_tried", "seconds", "error",
)  # fmt: skip


def test_cases_are_buildings_x_records_x_placements(tmp_path):
    campaign = load_campaign(write_campaign(tmp_path))
    assert campaign.buildings == ("soft", "stiff")
    assert campaign.records == ("broken", "elcentro-a", "elcentro-b")  # the glob's files, sorted, named by stem
    assert len(campaign.cases) == 6
    assert campaign.check.scales == (0.1, 0.2, 0.4) and campaign.check.threshold == 0.15
    # The unreadable record is its cases' error, not the campaign's.
    broken = [case for case in campaign.cases if case.record == "broken"]
    assert [case.problem for case in broken] == [None, None]
    assert all("broken.txt" in case.error and "line 2" in case.error for case in broken)
    # Every other case carries the same problem a single problem file makes.
    for case in campaign.cases:
        if case.problem is None:
            continue
        single = load_problem(write_problem(tmp_path, case.building, case.record))
        assert np.array_equal(case.problem.ground_motion.acceleration, single.ground_motion.acceleration)
        assert np.array_equal(case.problem.building.stiffness, single.building.stiffness)
        assert case.problem.shaker == single.shaker
        assert case.problem.design == single.design
        assert case.problem.scale == single.scale == 0.1


def test_a_placement_of_several_shakers_drives_them_together(tmp_path):
    path = _with(
        tmp_path,
        'shakers = [{ preset = "nees-ucla" }]',
        'shakers = [{ preset = "nees-ucla", floor = 1 }, { preset = "nees-ucla", floor = 2 }]',
    )
    problems = [case.problem for case in load_campaign(path).cases if case.problem is not None]
    assert problems and all(p.n_shakers == 2 and p.shaker_floors == (1, 2) for p in problems)


def _with(tmp_path, old, new):
    path = write_campaign(tmp_path)
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))
    return path


@pytest.mark.parametrize(
    ("old", "new", "field", "words"),
    [
        ('glob = "records/*.txt"', 'glob = "records/*.AT2"', "records[0].glob", "matched no file"),
        ('shakers = [{ preset = "nees-ucla" }]', 'shakers = [{ preset = "nees-ucla" }, { preset = "nees-ucla" }]',
         "placements[0] 'roof'.shakers[0].floor", "each names its floor"),
        ('shakers = [{ preset = "nees-ucla" }]',
         'shakers = [{ preset = "nees-ucla", floor = 1 }, { preset = "nees-ucla", floor = 3 }]',
         "placements[0] 'roof'.shakers[1].floor", "1..2"),
        ('name = "stiff"', 'name = "soft"', "buildings[1].name", "used twice"),
        ("story_stiffnesses = [90, 70]", "story_stiffnesses = [90]", "buildings[1] 'stiff'.story_stiffnesses", ""),
        ("threshold = 0.15", "threshold = -1", "check.threshold", "positive"),
        ('unit = "g"', 'unit = "furlong"', "records[0] 'elcentro-a'.unit", "'furlong'"),
        ('[[placements]]', 'stray = 1\n[[placements]]', "records[0].stray", "unknown key"),
    ],
)  # fmt: skip
def test_bad_campaign_names_the_field(tmp_path, old, new, field, words):
    with pytest.raises(InputError) as caught:
        load_campaign(_with(tmp_path, old, new))
    assert caught.value.field == field, str(caught.value)
    assert words in caught.value.message


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@pytest.mark.slow
def test_unreachable_scheduler_fails_in_seconds_writing_nothing(tmp_path):
    path = write_campaign(tmp_path)
    out = tmp_path / "out"
    start = time.monotonic()
    result = subprocess.run(
        [sys.executable, "-m", "lsss_opt.cli", "campaign", str(path), "--out", str(out),
         "--scheduler", f"tcp://127.0.0.1:{_free_port()}"],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    elapsed = time.monotonic() - start
    assert result.returncode == 2, result.stderr
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("lsss-opt: error: --scheduler: no Dask scheduler answered at 'tcp://127.0.0.1:")
    assert "Traceback" not in result.stderr
    assert elapsed < 60  # the connect timeout is 5 s; the rest is Python starting on a shared machine
    assert not out.exists()


@pytest.mark.slow
def test_no_record_matched_exits_2(tmp_path):
    path = _with(tmp_path, 'glob = "records/*.txt"', 'glob = "nowhere/*.AT2"')
    result = subprocess.run(
        [sys.executable, "-m", "lsss_opt.cli", "campaign", str(path), "--out", str(tmp_path / "out")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"lsss-opt: error: records[0].glob: 'nowhere/*.AT2' matched no file under {str(tmp_path)!r}"
    )
    assert not (tmp_path / "out").exists()


def test_html_heat_map_and_table(tmp_path):
    campaign = load_campaign(write_campaign(tmp_path))
    rows = []
    for index, case in enumerate(campaign.cases):
        broken = case.problem is None
        rows.append({
            "building": case.building, "record": case.record, "placement": case.placement,
            "status": "error" if broken else "reproducible", "max_reproducible_scale": None if broken else 0.1 * index,
            "binding_limit": "" if broken else "stroke", "ls_max_scale": None, "nrms_at_max": None,
            "max_scale_tried": None, "seconds": 1.0, "error": case.error,
        })  # fmt: skip
    page = campaign_html(campaign, rows)
    assert page.count("<h2>Placement roof</h2>") == 1
    # Heat map: one row a record, one cell a building, the scale printed in it.
    heat = page.split('<table class="heat">')[1].split("</table>")[0]
    assert heat.count("<tr>") == 1 + len(campaign.records)
    assert ">0.5<" in heat and heat.count(">error<") == 2
    table = page.split('<table id="rows">')[1].split("</table>")[0]
    assert table.count("<tr>") == 1 + len(rows)
    assert all(f"<th>{column}</th>" in table.replace("\u200b", "") for column in COLUMNS)  # may break after a _
    assert "addEventListener('click'" in page and "<script src" not in page and "http" not in page


def test_read_rows_drops_a_line_cut_short(tmp_path):
    path = tmp_path / "campaign.csv"
    full = "soft,a,roof,reproducible,0.25,stroke,0.04,0.149,0.4,1.5,\n"
    path.write_text(",".join(EARLIER_COLUMNS) + "\n" + full + "stiff,a,roof,reprodu", encoding="utf-8")
    rows = read_rows(path)
    assert len(rows) == 1 and rows[0]["max_reproducible_scale"] == 0.25 and rows[0]["error"] == ""
    # A campaign.csv from before the scorecard's columns (issue 24) is read, those columns blank.
    assert rows[0]["spectrum_outside_20pct"] is None and set(rows[0]) == set(COLUMNS)
    now = ",".join(COLUMNS) + "\n" + full.replace("0.4,1.5,", "0.4,0.0312,0.25,0.35,0.9,1.1,1.02,1.5,")
    path.write_text(now, encoding="utf-8")
    row = read_rows(path)[0]
    assert row["max_reproducible_pga_g"] == 0.0312 and row["peak_drift_over_target_max"] == 1.02


def test_fingerprints_follow_what_a_case_depends_on(tmp_path):
    path = write_campaign(tmp_path)
    before = {case.key: case.fingerprint for case in load_campaign(path).cases}
    path.write_text(path.read_text().replace("story_stiffnesses = [90, 70]", "story_stiffnesses = [90, 71]"))
    record = tmp_path / "records" / "elcentro-a.txt"
    record.write_text(record.read_text().replace("0.006300", "0.006301"))
    after = {case.key: case.fingerprint for case in load_campaign(path).cases}
    changed = {key for key in before if before[key] != after[key]}
    assert changed == {key for key in before if key[0] == "stiff" or key[1] == "elcentro-a"}


def test_resume_refuses_rows_of_another_campaign(tmp_path):
    from lsss_opt.campaign import run_campaign

    campaign = load_campaign(write_campaign(tmp_path))
    out = tmp_path / "out"
    out.mkdir()
    (out / "campaign.json").write_text(
        '{"design": {"time_step": "0.02 s", "quiet_tail": "1 s"}, "check": '
        + f'{{"threshold": 0.15, "scales": {[0.1, 0.2, 0.4]}, "solver": "clarabel", "figures": false}}}}'
    )
    earlier = ",".join(EARLIER_COLUMNS) + "\nother,elcentro-a,roof,reproducible,0.2,force,,,,1.0,\n"
    (out / "campaign.csv").write_text(earlier)
    with pytest.raises(InputError, match="other x elcentro-a x roof, which is not in this campaign") as caught:
        run_campaign(campaign, out, resume=True)
    assert caught.value.field == "--resume"
    assert sorted(p.name for p in out.iterdir()) == ["campaign.csv", "campaign.json"]


@pytest.mark.slow
def test_html_table_sorts_in_a_browser(tmp_path):
    import re
    import shutil

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        pytest.skip("chromium is not installed here (CI installs it): the browser check did not run")
    campaign = load_campaign(write_campaign(tmp_path))
    scales = [0.3, None, 0.05, 1.2, None, 0.7]
    rows = [
        {"building": case.building, "record": case.record, "placement": case.placement,
         "status": "error" if scale is None else "reproducible", "max_reproducible_scale": scale,
         "binding_limit": "", "ls_max_scale": None, "nrms_at_max": None, "max_scale_tried": None,
         "seconds": 1.0, "error": "" if scale else "broken"}
        for case, scale in zip(campaign.cases, scales, strict=True)
    ]  # fmt: skip
    column = COLUMNS.index("max_reproducible_scale")
    click = f"<script>document.querySelectorAll('#rows th')[{column}].click();</script></body>"
    page = tmp_path / "campaign.html"
    page.write_text(campaign_html(campaign, rows).replace("</body>", click), encoding="utf-8")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}"]  # fmt: skip
    dom = subprocess.run([browser, *flags, "--dump-dom", page.as_uri()], capture_output=True, timeout=120, text=True)
    assert dom.returncode == 0, dom.stderr[-500:]
    body = dom.stdout.split('<table id="rows">')[1].split("</tbody>")[0]
    cells = [re.findall(r"<td>(.*?)</td>", row)[column] for row in body.split("<tr>")[2:]]
    assert cells == ["0.05", "0.3", "0.7", "1.2", "", ""]  # ascending, the blanks last
