"""The capacity report as one self-contained HTML page (images embedded)."""

from __future__ import annotations

import html
from pathlib import Path

from .._html import (
    STYLE,
    figure_html,
    figure_titles,
    floor_nrms_table,
    limit_header,
    limit_text,
    shakers_text,
    table_html,
)
from .._scorecard_report import scorecard_html
from ..limits import oversample
from ._figures import FIGURE_TITLES
from ._summary import limit_word
from ._types import CapacityReport

TYPE_CHECKING = False
if TYPE_CHECKING:
    from ._placements import PlacementComparison

__all__ = ["placements_html", "report_html", "write_capacity_report"]

METHOD_NAMES = {
    "least_squares": "least squares (Eq. 23)",
    "least_squares_csi": "least squares, CSI pre-corrected (Eq. 37)",
    "tfm": "transfer function (Eq. 12, shaker's floor)",
    "tfm_csi": "transfer function, CSI pre-corrected (Eq. 37)",
    "qp": "constrained design (QP, verified)",
}


def _use(value: float) -> str:
    css = ' class="over"' if value > 1.0 + 1e-6 else ""
    return f"<td{css}>{value:.3f}</td>"


def _optional(value: float | None, digits: str = ".3f") -> str:
    return "" if value is None else format(value, digits)


def report_html(report: CapacityReport, figures: dict[str, bytes], *, spectra: bool = True) -> str:
    """The page: the summary first (the three questions), then tables and figures (``spectra``: the
    scorecard's floor response spectra too)."""
    problem = report.problem
    limits = report.limits
    checked = report.checked
    names = {**METHOD_NAMES, "given": checked.label}
    keys = list(limits)  # one shaker: stroke_m, force_n, flow_m3_s; several: shaker1.stroke_m, ...
    rows = []
    for name, demand in report.methods.items():
        verification = demand.verification
        cells = [html.escape(names.get(name, name))]
        for key in keys:
            cells += [
                limit_text(key, verification.peaks[key]),
                f"{verification.peak_times[key]:.2f}",
                _use(verification.utilization[key]),
            ]
        cells += [html.escape(limit_word(demand.binding)), _optional(demand.max_scale, ".4g")]
        rows.append(cells)
    header = ["command"]
    for key in keys:
        header += [f"peak {limit_header(key)}", "at [s]", "of capacity"]
    demand_table = table_html([*header, "largest use", "fits up to scale"], rows)
    curve_rows = []
    for p in report.capacity_curve:
        cells = [f"{p.scale:.4g}", _optional(p.nrms_max), html.escape(p.status.replace("_", " "))]
        cells.append(html.escape(", ".join(limit_word(k) for k in p.binding) or "none"))
        for key in keys:
            if p.peaks:
                cells += [limit_text(key, p.peaks[key]), f"{p.peak_times[key]:.2f}"]
            else:
                cells += ["", ""]
        curve_rows.append(cells)
    curve_header = ["scale", "largest displacement NRMS", "status", "binding limit"]
    for key in keys:
        curve_header += [f"peak {limit_header(key)}", "at [s]"]
    curve_table = table_html(curve_header, curve_rows)
    active_rows = [
        [html.escape(limit_header(a.limit)), f"{a.start:.2f}", f"{a.end:.2f}", a.side] for a in checked.active
    ]
    active_table = (
        table_html(["limit", "from [s]", "to [s]", "side"], active_rows)
        if active_rows
        else "<p>It does not reach any limit.</p>"
    )
    nrms_table = floor_nrms_table(
        {checked.label: checked.nrms, "unconstrained optimum": report.unconstrained_nrms},
        threshold=report.nrms_threshold,
    )
    images = "".join(
        figure_html(*figure_titles(FIGURE_TITLES, name), data, alt=figure_titles(FIGURE_TITLES, name)[0])
        for name, data in figures.items()
    )
    notes = "".join(
        f"<li><b>{html.escape(names.get(name, name))}</b>: {html.escape('; '.join(demand.notes))}</li>"
        for name, demand in report.methods.items()
    )
    summary = "".join(f"<li>{html.escape(line)}</li>" for line in report.summary)
    about = (
        f"the given command, {html.escape(checked.label)}: nothing is designed here"
        if checked.given
        else "the package's constrained design at the problem's scale"
    )
    on_limit = (
        "Stretches at 99.9 % of the capacity or over."
        if checked.given
        else "Stretches on the design limit (capacity x (1 - margin))."
    )
    reach = "the given command scaled with the record" if checked.given else "constrained designs, one a scale"
    shakers = shakers_text(problem, limits_word="limits")
    grid = problem.design.fine_factor * oversample(problem.limits)  # as the verification's
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Capacity check: {html.escape(problem.title)}</title>
<style>{STYLE}</style></head><body>
<h1>Capacity check</h1>
<p class="note">{html.escape(problem.title)} &mdash; {shakers}; record scale {problem.scale:g};
design step {problem.design.time_step:g} s. This report is about {about}.</p>
<div id="summary"><ul>{summary}</ul></div>
<h2>Demand against the limits</h2>
<p class="note">Peaks from the continuous coupled model on a grid {grid}x finer than the design
step, with the time of each peak; "of capacity" = peak / capacity (red above 1); "fits up to scale" = the largest
record scale at which the command fits every design limit, capacity x (1 - margin) = {1 - problem.design.margin:.3g}
of capacity, the limit every design is held to (exact: the response is linear in the scale). Force
F = m_s xdd_sa.</p>
{demand_table}
<h2>Fidelity of the {html.escape(checked.label)}</h2>
<p class="note">Normalised RMS errors (Eq. 28) of each floor's response against base excitation; red: a floor
displacement above the threshold {report.nrms_threshold:g}. The unconstrained optimum ignores the limits and
minimises the design's objective, a weighted sum of the floors' squared errors; the verdict is the worst floor's
NRMS, so a constrained command may do better than it on that floor (and worse on the sum).</p>
{nrms_table}
<h3>Where the {html.escape(checked.label)} sits on a limit</h3>
<p class="note">{on_limit}</p>
{active_table}
{scorecard_html(checked.scorecard, label=checked.label, figure=spectra)}
<h2>Capacity curve</h2>
<p class="note">{reach}; at each scale, the limit the command sits on and every peak with its time.</p>
{curve_table}
<h2>Figures</h2>{images}
<h2>How each command was made</h2><ul class="note">{notes}</ul>
</body></html>
"""


def write_capacity_report(report: CapacityReport, folder: str | Path) -> Path:
    """Write ``report.html`` (:func:`report_html`, its figures embedded) into ``folder`` (created if needed);
    returns its path. The capacity check's twin of :func:`lsss_opt.design.write_design_report`."""
    from ._figures import report_figures

    path = Path(folder) / "report.html"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(report_html(report, report_figures(report)), encoding="utf-8")
    return path


def placements_html(comparison: PlacementComparison, figure: bytes | None = None) -> str:
    """``check --placements``' page: which floors reproduce the record to what scale, the table of
    ``placements.txt`` with what stops each placement, its curve figure and each placement's summary."""
    from ..limits import limit_word as _limit_word

    best = comparison.best()
    problem = comparison.placements[0].report.problem
    if best is None:
        verdict = f"No placement tried reproduces the record (displacement NRMS <= {comparison.nrms_threshold:g})."
    else:
        verdict = (
            f"Largest reproducible scale: floor{'s' if len(best.floors) > 1 else ''} {best.label}, to"
            f" {best.report.max_reproducible_scale:.4g} (displacement NRMS <= {comparison.nrms_threshold:g})."
        )
    rows = []
    for placement in comparison.placements:
        report = placement.report
        scale = report.max_reproducible_scale
        at = [p for p in report.capacity_curve if scale is not None and p.scale == scale]
        binding = ", ".join(_limit_word(key, long=True) for key in at[0].binding) if at else ""
        rows.append(
            [
                html.escape(placement.label),
                _optional(placement.nrms_max, ".4f") or "-",
                "none" if scale is None else f"{scale:.4g}",
                html.escape(report.stopped_by or "-"),
                html.escape(binding or "-"),
            ]
        )
    header = ["floors", f"NRMS at scale {comparison.scale:g}", "largest reproducible scale", "stopped by",
              "limits it sits on there"]  # fmt: skip
    image = figure_html(
        "Each placement's capacity curve",
        "Largest floor-displacement NRMS of the verified design at each scale tried; dashed: the threshold.",
        figure,
        alt="capacity curves of the placements",
    ) if figure else ""  # fmt: skip
    details = "".join(
        f"<h3>Floor{'s' if len(p.floors) > 1 else ''} {html.escape(p.label)}</h3><ul>"
        + "".join(f"<li>{html.escape(line)}</li>" for line in p.report.summary)
        + "</ul>"
        for p in comparison.placements
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Shaker placements: {html.escape(problem.title)}</title>
<style>{STYLE}</style></head><body>
<h1>Shaker placements</h1>
<p class="note">{html.escape(problem.title)} &mdash; every placement's shakers are the problem's first shaker
({html.escape(problem.shaker.name)}) on the floors named; record {html.escape(problem.ground_motion.name)} at scale
{comparison.scale:g}.</p>
<div id="summary"><ul><li>{html.escape(verdict)}</li></ul></div>
<h2>Placements</h2>
{table_html(header, rows)}
{image}
<h2>Each placement's capacity check</h2>
{details}
</body></html>
"""
