"""``campaign.html``: one self-contained page, a heat map a placement and the sortable table."""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from typing import Any

from ._file import Campaign
from ._task import COLUMNS, ERROR

__all__ = ["campaign_html"]

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 70em; color: #222; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 1.4em; }
table { border-collapse: collapse; margin: 0.6em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.55em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.heat td { min-width: 5.5em; text-align: center; }
.error { background: #ddd; color: #700; }
.missing { background: #fff; color: #999; }
#rows th { cursor: pointer; background: #f2f6fa; user-select: none; }
#rows th:after { content: " \\2195"; color: #999; }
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


def campaign_html(campaign: Campaign, rows: Sequence[dict[str, Any]]) -> str:
    """The page: per placement, a records x buildings map of the largest
    reproducible scale, then every row in a table sortable by column."""
    by_key = {(r["building"], r["record"], r["placement"]): r for r in rows}
    scales = [r["max_reproducible_scale"] for r in rows if r["max_reproducible_scale"] is not None]
    top = max(scales, default=0.0)
    panels = []
    for placement in campaign.placements:
        head = "".join(f"<th>{html.escape(b)}</th>" for b in campaign.buildings)
        body = []
        for record in campaign.records:
            cells = []
            for building in campaign.buildings:
                row = by_key.get((building, record, placement))
                if row is None:
                    cells.append('<td class="missing">not run</td>')
                elif row["status"] == ERROR:
                    cells.append(f'<td class="error" title="{html.escape(row["error"])}">error</td>')
                elif row["max_reproducible_scale"] is None:
                    cells.append('<td title="no scale reproducible">none</td>')
                else:
                    value = row["max_reproducible_scale"]
                    tip = f"binding: {row['binding_limit']}; NRMS {_number(row['nrms_at_max'], '.3f')}"
                    cells.append(f'<td style="{_colour(value, top)}" title="{html.escape(tip)}">{value:.4g}</td>')
            body.append(f"<tr><th>{html.escape(record)}</th>{''.join(cells)}</tr>")
        panels.append(
            f'<h2>Placement {html.escape(placement)}</h2><table class="heat"><thead><tr><th>record \\ building</th>'
            f"{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"
        )
    header = "".join(f"<th>{html.escape(c)}</th>" for c in COLUMNS)
    lines = []
    for row in rows:
        cells = []
        for column in COLUMNS:
            value = row.get(column)
            text = (
                _number(value, ".2f" if column == "seconds" else ".6g")
                if isinstance(value, float) or value is None
                else str(value)
            )
            cells.append(f"<td>{html.escape(text)}</td>")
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
        " (to 1 %); hover for the binding limit. Grey: the case failed (hover for why).</p>"
        + "".join(panels)
        + '<h2>All cases</h2><p class="note">Click a column to sort.</p>'
        f'<table id="rows"><thead><tr>{header}</tr></thead><tbody>{"".join(lines)}</tbody></table>'
        f"<script>{_SCRIPT}</script></body></html>\n"
    )
