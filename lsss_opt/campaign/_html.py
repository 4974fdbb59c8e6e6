"""``campaign.html``: one self-contained page, a heat map a placement and the sortable table."""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from ._file import Campaign
from ._task import COLUMNS, ERROR

__all__ = ["campaign_html"]

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 84em; color: #222; padding: 0 1em; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 1.4em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.wide { max-width: 100%; overflow-x: auto; }
.heat td { min-width: 5.5em; text-align: center; }
.heat td a { color: inherit; }
.heat .pga { font-size: 0.8em; }
.error { background: #ddd; color: #700; }
.missing { background: #fff; color: #999; }
.legend { display: flex; flex-wrap: wrap; align-items: center; gap: 0.3em; font-size: 0.85em; margin: 0.6em 0; }
.legend span.swatch { display: inline-block; min-width: 4.2em; padding: 0.2em 0.4em; border: 1px solid #ccc;
  text-align: center; }
#rows { font-size: 0.8em; }
#rows th { cursor: pointer; background: #f2f6fa; user-select: none; overflow-wrap: anywhere; }
#rows th, #rows td { padding: 0.2em 0.4em; }
#rows th:after { content: " \\2195"; color: #999; }
#rows td.text { max-width: 10em; white-space: nowrap; overflow: hidden; text-overflow: ellipsis; text-align: left; }
.note { color: #555; font-size: 0.88em; }
"""

_SCRIPT = """
document.querySelectorAll('#rows th').forEach(function (th, column) {
  th.addEventListener('click', function () {
    var body = document.querySelector('#rows tbody');
    var rows = Array.prototype.slice.call(body.rows);
    var up = th.dataset.up !== '1';
    th.dataset.up = up ? '1' : '0';
    rows.sort(function (a, b) {
      var x = a.cells[column].textContent, y = b.cells[column].textContent;
      var u = parseFloat(x), v = parseFloat(y);
      var c = (isNaN(u) || isNaN(v)) ? x.localeCompare(y) : u - v;
      if (isNaN(u) !== isNaN(v)) { c = isNaN(u) ? 1 : -1; }
      return up ? c : -c;
    });
    rows.forEach(function (r) { body.appendChild(r); });
  });
});
"""


def _colour(value: float, top: float) -> str:
    # White (0) to deep blue (the campaign's largest scale); text turns white on dark cells.
    level = 0.0 if top <= 0 else min(1.0, value / top)
    red, green, blue = (round(255 + (c - 255) * level) for c in (33, 102, 172))
    text = "#fff" if level > 0.55 else "#000"
    return f"background: rgb({red},{green},{blue}); color: {text}"


def _number(value: Any, digits: str = ".4g") -> str:
    return "" if value is None or (isinstance(value, float) and math.isnan(value)) else format(value, digits)


def _legend(top: float) -> str:
    """The heat map's colours: five steps from 0 to the campaign's largest scale, and the other cells."""
    steps = "".join(
        f'<span class="swatch" style="{_colour(top * i / 4, top)}">{top * i / 4:.3g}</span>' for i in range(5)
    )
    return (
        f'<div class="legend"><span>largest reproducible scale:</span>{steps}'
        '<span class="swatch">none</span><span>no scale reproducible;</span>'
        '<span class="swatch error">error</span><span>the case failed;</span>'
        '<span class="swatch missing">not run</span></div>'
    )


def _report_links(campaign: Campaign, rows: Sequence[dict[str, Any]], folder: Path | None) -> dict[tuple, str]:
    """Case key -> its report's path relative to the page (``cases/<case>/report.html``), for every case with
    a result (where ``folder`` is given: whose report is there)."""
    slugs = {case.key: case.slug for case in campaign.cases}
    links = {}
    for row in rows:
        key = (row["building"], row["record"], row["placement"])
        if row["status"] == ERROR or key not in slugs:
            continue
        relative = f"cases/{slugs[key]}/report.html"
        if folder is None or (folder / relative).is_file():
            links[key] = relative
    return links


def _heat_cell(row: dict[str, Any], top: float, link: str | None) -> str:
    value = row["max_reproducible_scale"]
    if value is None:
        text = "none"
        style, tip = "", "no scale reproducible"
    else:
        pga = row.get("max_reproducible_pga_g")
        text = f"{value:.4g}" + ("" if pga is None else f'<br><span class="pga">PGA {pga:.3g} g</span>')
        style = f' style="{_colour(value, top)}"'
        tip = f"binding: {row['binding_limit']}; NRMS {_number(row['nrms_at_max'], '.3f')}"
        share = row.get("spectrum_outside_20pct")
        if share is not None:
            tip += f"; floor spectra outside \u00b120 %: up to {share:.0%} of the modal band"
    if link is not None:
        text = f'<a href="{html.escape(link)}">{text}</a>'
    return f'<td{style} title="{html.escape(tip)}">{text}</td>'


def campaign_html(campaign: Campaign, rows: Sequence[dict[str, Any]], *, folder: str | Path | None = None) -> str:
    """The page: per placement, a records x buildings map of the largest
    reproducible scale (with its PGA in g, linking each case's report), its colour legend,
    then every row in a table sortable by column. ``folder``: the campaign's ``--out``
    (a case's report is linked where it is there); None links every case with a result."""
    by_key = {(r["building"], r["record"], r["placement"]): r for r in rows}
    links = _report_links(campaign, rows, None if folder is None else Path(folder))
    scales = [r["max_reproducible_scale"] for r in rows if r["max_reproducible_scale"] is not None]
    top = max(scales, default=0.0)
    panels = []
    for placement in campaign.placements:
        head = "".join(f"<th>{html.escape(b)}</th>" for b in campaign.buildings)
        body = []
        for record in campaign.records:
            cells = []
            for building in campaign.buildings:
                key = (building, record, placement)
                row = by_key.get(key)
                if row is None:
                    cells.append('<td class="missing">not run</td>')
                elif row["status"] == ERROR:
                    cells.append(f'<td class="error" title="{html.escape(row["error"])}">error</td>')
                else:
                    cells.append(_heat_cell(row, top, links.get(key)))
            body.append(f"<tr><th>{html.escape(record)}</th>{''.join(cells)}</tr>")
        panels.append(
            f'<h2>Placement {html.escape(placement)}</h2><div class="wide"><table class="heat"><thead><tr>'
            f"<th>record \\ building</th>{head}</tr></thead><tbody>{''.join(body)}</tbody></table></div>"
        )
    # A header may break after an underscore (a zero-width space there): the table fits the page.
    header = "".join(f"<th>{html.escape(c).replace('_', '_' + chr(0x200B))}</th>" for c in COLUMNS)
    header += "<th>report</th>"
    lines = []
    for row in rows:
        cells = []
        for column in COLUMNS:
            value = row.get(column)
            # Four digits on the page (campaign.csv has them all); an error cut to a line, whole on hover.
            text = (
                _number(value, ".1f" if column == "seconds" else ".4g")
                if isinstance(value, float) or value is None
                else str(value)
            )
            css = f' class="text" title="{html.escape(text)}"' if column == "error" and text else ""
            cells.append(f"<td{css}>{html.escape(text)}</td>")
        link = links.get((row["building"], row["record"], row["placement"]))
        cells.append("<td></td>" if link is None else f'<td><a href="{html.escape(link)}">report</a></td>')
        lines.append(f"<tr>{''.join(cells)}</tr>")
    failed = sum(r["status"] == ERROR for r in rows)
    threshold = campaign.check.threshold
    return (
        '<!DOCTYPE html><html><head><meta charset="utf-8">'
        f"<title>{html.escape(campaign.title)}</title><style>{_STYLE}</style></head><body>"
        f"<h1>{html.escape(campaign.title)}</h1>"
        f"<p>{len(rows)} of {len(campaign.cases)} cases ({len(campaign.buildings)} buildings x {len(campaign.records)}"
        f" records x {len(campaign.placements)} placements), {failed} failed. Each cell: the largest record scale"
        f" whose verified constrained command keeps every floor's displacement NRMS at or below {threshold:g}"
        " (to 1 %), and the record's peak ground acceleration at that scale in g; click it for the case's check"
        " report, hover for the binding limit. Grey: the case failed (hover for why).</p>"
        + _legend(top)
        + "".join(panels)
        + '<h2>All cases</h2><p class="note">Click a column to sort; hover over an error for all of it;'
        " every digit is in campaign.csv. The scorecard's columns"
        " (<code>spectrum_outside_20pct</code>: the worst floor's share of the floor response spectrum's ordinates in"
        " the modal band outside &plusmn;20 % of the target's; <code>pfa_ratio_min</code>, <code>pfa_ratio_max</code>:"
        " peak floor acceleration reproduced / target; <code>peak_drift_over_target_max</code>) are those of the"
        " design at <code>scored_at_scale</code>: the largest reproducible scale, else the campaign's own.</p>"
        f'<div class="wide"><table id="rows"><thead><tr>{header}</tr></thead><tbody>{"".join(lines)}</tbody>'
        f"</table></div><script>{_SCRIPT}</script></body></html>\n"
    )
