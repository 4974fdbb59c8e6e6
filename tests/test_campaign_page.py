"""The campaign page (issue 24): each case's report linked, the heat map's colour legend, scales as PGA in g,
the scorecard's columns, and no horizontal overflow at 1,400 px in Chromium."""

from __future__ import annotations

import json

import numpy as np
import pytest
from browser_helpers import overflow_at
from campaign_helpers import write_campaign

from lsss_opt.campaign import COLUMNS, campaign_html, load_campaign, run_case


@pytest.fixture(scope="module")
def campaign_folder(tmp_path_factory):
    """The helpers' small campaign, one case of it run here (no cluster), its files where a campaign writes them."""
    folder = tmp_path_factory.mktemp("campaign_page")
    campaign = load_campaign(write_campaign(folder))
    case = next(c for c in campaign.cases if c.building == "soft" and c.record == "elcentro-a")
    result = run_case(case, campaign.check)
    out = folder / "out"
    (out / "cases" / case.slug).mkdir(parents=True)
    (out / "cases" / case.slug / "report.html").write_text(result["report"], encoding="utf-8")
    return campaign, case, result, out


def _rows(campaign, case, result):
    """The real row, and made-up ones for every other case: long errors, every column filled."""
    rows = []
    for index, other in enumerate(campaign.cases):
        if other.key == case.key:
            rows.append(result["row"])
            continue
        broken = other.problem is None
        row = dict.fromkeys(COLUMNS)
        row.update(building=other.building, record=other.record, placement=other.placement, seconds=12.3456)
        row.update(
            status="error" if broken else "reproducible",
            binding_limit="" if broken else "shaker 2 stroke",
            error=(other.error + " " + "a long explanation of why " * 8) if broken else "",
            max_reproducible_scale=None if broken else 0.123456789 * (index + 1),
            max_reproducible_pga_g=None if broken else 0.0412345 * (index + 1),
            ls_max_scale=0.0123456789, nrms_at_max=0.149999, max_scale_tried=0.8,
            scored_at_scale=0.123456789, spectrum_outside_20pct=0.35, pfa_ratio_min=0.812345,
            pfa_ratio_max=1.2345678, peak_drift_over_target_max=1.0456789,
        )  # fmt: skip
        rows.append(row)
    return rows


@pytest.mark.slow  # the fixture runs a case's whole check: 3-9 s
def test_a_case_reports_its_scorecard_and_pga(campaign_folder):
    _, _, result, out = campaign_folder
    row, capacity = result["row"], result["capacity"]
    best = row["max_reproducible_scale"]
    assert best is not None and row["status"] == "reproducible"
    # The record's PGA at that scale, in g, from the record file itself.
    record = np.loadtxt(out.parent / "records" / "elcentro-a.txt")  # in g, at scale 1
    assert row["max_reproducible_pga_g"] == pytest.approx(np.max(np.abs(record[:, 1])) * best, rel=1e-9)
    # The row's scorecard columns are the worst floors of capacity.json's scorecard at that scale.
    scorecard = json.loads(json.dumps(capacity["scorecard_at_max"]))
    floors = scorecard["floors"]
    assert row["scored_at_scale"] == best
    assert row["spectrum_outside_20pct"] == max(entry["outside_band"]["0.2"] for entry in floors)
    assert row["pfa_ratio_min"] == min(entry["peak_acceleration_ratio"] for entry in floors)
    assert row["pfa_ratio_max"] == max(entry["peak_acceleration_ratio"] for entry in floors)
    assert "Fidelity as earthquake engineers score it" in result["report"]


@pytest.mark.slow
def test_campaign_page_links_reports_has_a_legend_and_fits_1400_px(campaign_folder):
    campaign, case, result, out = campaign_folder
    page = campaign_html(campaign, _rows(campaign, case, result), folder=out)
    link = f'href="cases/{case.slug}/report.html"'
    heat = page.split('<table class="heat">')[1].split("</table>")[0]
    table = page.split('<table id="rows">')[1].split("</table>")[0]
    assert link in heat and link in table and (out / "cases" / case.slug / "report.html").is_file()
    # Linked only where the case's report is there (the others' folders were never written).
    assert page.count('report.html"') == 2
    assert f"PGA {result['row']['max_reproducible_pga_g']:.3g} g" in heat
    legend = page.split('<div class="legend">')[1].split("</div>")[0]
    assert legend.count('class="swatch"') == 6 and "error" in legend and "not run" in legend
    path = out / "campaign.html"
    path.write_text(page, encoding="utf-8")
    pixels, scroll = overflow_at(path, out, width=1400)
    assert scroll <= 1400, f"the page is {scroll} px wide at 1,400 px"
    # Nothing drawn in the rightmost 8 px: the table ends inside the window, not cut at its edge.
    assert np.all(pixels[:, -8:, :] > 0.97)
