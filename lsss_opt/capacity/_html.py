"""The capacity report as one self-contained HTML page (images embedded)."""

from __future__ import annotations

import base64
import html

from ._check import CapacityReport

__all__ = ["report_html"]

_STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 62em; color: #222; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; }
#summary { background: #f2f6fa; border-left: 5px solid #2a6fb0; padding: 0.6em 1em; font-size: 1.05em; }
#summary li { margin: 0.35em 0; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.over { color: #b00; font-weight: bold; }
img { max-width: 100%; border: 1px solid #ddd; margin: 0.5em 0; }
.note { color: #555; font-size: 0.88em; }
"""

_METHOD_NAMES = {
    "least_squares": "least squares (Eq. 23)",
    "least_squares_csi": "least squares, CSI pre-corrected (Eq. 37)",
    "tfm": "transfer function (Eq. 12, shaker's floor)",
    "tfm_csi": "transfer function, CSI pre-corrected (Eq. 37)",
    "qp": "constrained design (QP, verified)",
}


def _optional(value: float | None) -> str:
    return "" if value is None else f"{value:.3f}"


def _cell(value: float) -> str:
    css = ' class="over"' if value > 1.0 else ""
    return f"<td{css}>{value:.3f}</td>"


def report_html(report: CapacityReport, figures: dict[str, bytes]) -> str:
    """The page: the summary first (the three questions), then tables and figures."""
    problem = report.problem
    limits = report.limits
    rows = []
    for name, demand in report.methods.items():
        use = demand.verification.utilization
        peaks = demand.verification.peaks
        scale = "" if demand.max_scale is None else f"{demand.max_scale:.4g}"
        rows.append(
            f"<tr><td>{html.escape(_METHOD_NAMES.get(name, name))}</td>"
            f"<td>{peaks['stroke_m']:.3f}</td>{_cell(use['stroke_m'])}"
            f"<td>{peaks['force_n'] / 1000:.1f}</td>{_cell(use['force_n'])}"
            f"<td>{peaks['flow_m3_s'] * 60000:.1f}</td>{_cell(use['flow_m3_s'])}"
            f"<td>{html.escape(demand.binding)}</td><td>{scale}</td></tr>"
        )
    curve = "".join(
        f"<tr><td>{p.scale:.4g}</td><td>{_optional(p.nrms_max)}</td><td>{p.status}</td></tr>"
        for p in report.capacity_curve
    )
    active = "".join(
        f"<tr><td>{a.limit}</td><td>{a.start:.2f}</td><td>{a.end:.2f}</td><td>{a.side}</td></tr>"
        for a in report.design.active
    )
    nrms = "".join(
        f"<tr><td>{key}</td><td>{report.command_nrms.get(key, float('nan')):.3f}</td>"
        f"<td>{report.unconstrained_nrms.get(key, float('nan')):.3f}</td></tr>"
        for key in report.unconstrained_nrms
    )
    images = "".join(
        f'<h3>{html.escape(name)}</h3><img alt="{html.escape(name)}" src="data:image/png;base64,'
        f'{base64.b64encode(data).decode("ascii")}">'
        for name, data in figures.items()
    )
    notes = "".join(
        f"<li><b>{html.escape(name)}</b>: {html.escape('; '.join(demand.notes))}</li>"
        for name, demand in report.methods.items()
    )
    summary = "".join(f"<li>{html.escape(line)}</li>" for line in report.summary)
    given = "qp" in report.methods and report.methods["qp"].notes == ("the given command",)
    checked = "the given command" if given else _METHOD_NAMES["qp"]
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Capacity check: {html.escape(problem.title)}</title>
<style>{_STYLE}</style></head><body>
<h1>Capacity check</h1>
<p class="note">{html.escape(problem.title)} &mdash; shaker {html.escape(problem.shaker.name)} on floor
{problem.shaker_floor}; record scale {problem.scale:g}; design step {problem.design.time_step:g} s; limits
stroke &plusmn;{limits["stroke_m"]:.3f} m, force {limits["force_n"] / 1000:.2f} kN,
flow {limits["flow_m3_s"] * 60000:.1f} lpm.</p>
<div id="summary"><ul>{summary}</ul></div>
<h2>Demand against the limits</h2>
<p class="note">Peaks from the continuous coupled model on a grid {problem.design.fine_factor}x finer than the design
step; utilisation = peak / capacity (red above 1); max scale = the largest record scale at which the command fits
every limit (exact: the response is linear in the scale). Force F = m_s xdd_sa.</p>
<table><tr><th>command</th><th>stroke [m]</th><th>use</th><th>force [kN]</th><th>use</th><th>flow [lpm]</th>
<th>use</th><th>binding</th><th>max scale</th></tr>{"".join(rows)}</table>
<h2>Fidelity of the constrained design</h2>
<table><tr><th>response</th><th>{html.escape(checked)}</th><th>unconstrained optimum</th></tr>{nrms}</table>
<h3>Where the design sits on a limit</h3>
<table><tr><th>limit</th><th>from [s]</th><th>to [s]</th><th>side</th></tr>{active}</table>
<h2>Capacity curve</h2>
<table><tr><th>scale</th><th>largest displacement NRMS</th><th>status</th></tr>{curve}</table>
<h2>Figures</h2>{images}
<h2>How each command was made</h2><ul class="note">{notes}</ul>
</body></html>
"""
