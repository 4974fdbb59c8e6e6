"""The design report: one self-contained HTML page (figures embedded) about one
designed command: is it safe to play, does it reproduce the record, what it asks
of the shaker and where it sits on a limit, every floor's response, and how the
solver got there."""

from __future__ import annotations

import html
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .._html import (
    STYLE,
    figure_html,
    floor_nrms_table,
    limit_header,
    limit_text,
    limit_unit,
    shakers_text,
    table_html,
)
from ..limits import limit_word
from ._claims import headline, scenarios_html, sensitivity_html
from ._plan_report import plan_html

if TYPE_CHECKING:
    from ..problem import Problem
    from ._result import CommandDesign

__all__ = [
    "DEFAULT_NRMS_THRESHOLD",
    "design_figures",
    "design_report_html",
    "fidelity_line",
    "fidelity_ok",
    "write_design_report",
]

#: Largest per-floor displacement NRMS (Eq. 28) that counts as reproducing the record [-].
DEFAULT_NRMS_THRESHOLD = 0.15
#: A displacement NRMS (Eq. 28) from which a command within limits is said not to reproduce the
#: record at all [-]: the error is half the target's RMS or more, and near 1 the shaker barely
#: moves the building against the record's demand (a scale beyond its capacity).
NOT_REPRODUCED_NRMS = 0.5

_TITLES = {
    "command.png": (
        "The command and what it asks of the shaker",
        "Command x_c, and stroke, force and oil flow on the continuous coupled model (verification) against the"
        " shaker's capacities (dashed); shaded where the design sits on its design limit (capacity x (1 - margin));"
        " the marker is each peak.",
    ),
    "responses.png": (
        "Every floor's displacement and acceleration: top against base excitation",
        "Orange: the building under the command (coupled model); black: under the record at its base. Roof first.",
    ),
    "responses_displacement.png": (
        "Every floor's displacement: top against base excitation",
        "Orange: the building under the command (coupled model); black: under the record at its base. Roof first.",
    ),
    "responses_acceleration.png": (
        "Every floor's acceleration: top against base excitation",
        "Orange: the building under the command (coupled model); black: under the record at its base. Roof first.",
    ),
    "nrms.png": ("Tracking error by floor", "Normalised RMS error (Eq. 28) of each floor's response."),
}

LABEL = "the designed command"


def nrms_max(design: CommandDesign) -> float | None:
    """Largest floor-displacement NRMS of a verified command [-]; None without one."""
    values = [value for key, value in design.nrms.items() if key.startswith("x")]
    return max(values) if values and design.verification is not None else None


def fidelity_ok(design: CommandDesign, nrms_threshold: float = DEFAULT_NRMS_THRESHOLD) -> bool:
    """Whether the command reproduces the record: every floor's displacement
    NRMS (Eq. 28) on the coupled model at most ``nrms_threshold`` [-].

    Separate from ``design.verified`` (safe to play): a verified command may
    still track the record poorly where a limit holds it back.
    """
    worst = nrms_max(design)
    return worst is not None and worst <= nrms_threshold


def beyond_capacity(design: CommandDesign, nrms_threshold: float = DEFAULT_NRMS_THRESHOLD) -> bool:
    """Whether a verified command does not reproduce the record at all: its largest displacement
    NRMS is above ``nrms_threshold`` and at least :data:`NOT_REPRODUCED_NRMS` [-]."""
    worst = nrms_max(design)
    return design.verified and worst is not None and worst > nrms_threshold and worst >= NOT_REPRODUCED_NRMS


def fidelity_line(design: CommandDesign, nrms_threshold: float = DEFAULT_NRMS_THRESHOLD) -> str:
    """One sentence: whether the command reproduces the record (apart from whether it is safe to play)."""
    worst = nrms_max(design)
    if worst is None:
        return "fidelity: not assessed (no command was verified)"
    floor = max((k for k in design.nrms if k.startswith("x")), key=design.nrms.get)[1:]
    if beyond_capacity(design, nrms_threshold):
        return (
            f"fidelity: largest displacement NRMS {worst:.3f} (floor {floor}): within limits, but it does not"
            " reproduce the record: an NRMS near 1 means the shaker barely moves the building against the"
            " record's demand (the record is beyond its capacity at this scale); lsss-opt check gives the"
            " largest scale it reproduces"
        )
    if worst <= nrms_threshold:
        return (
            f"fidelity: largest displacement NRMS {worst:.3f} (floor {floor}) <= threshold {nrms_threshold:g}:"
            " it reproduces the record"
        )
    return (
        f"fidelity: largest displacement NRMS {worst:.3f} (floor {floor}) > threshold {nrms_threshold:g}:"
        + (" safe to play, but" if design.verified else "")
        + " it does not reproduce the record to that threshold"
    )


def design_figures(design: CommandDesign, *, nrms_threshold: float = DEFAULT_NRMS_THRESHOLD) -> dict[str, bytes]:
    """The report's figures, by file name; none without a verified command."""
    from .._figures import limits_figure, nrms_figure, response_figures

    verification = design.verification
    if verification is None:
        return {}
    if design.command.ndim == 1:
        figures = {
            "command.png": limits_figure(
                design.time,
                design.command,
                {"stroke_m": verification.stroke, "force_n": verification.force, "flow_m3_s": verification.flow},
                design.limits,
                active=[(a.limit, a.start, a.end) for a in design.active],
                title="The designed command and what it asks of the shaker (capacities dashed)",
                active_label="on its design limit",
                peaks=verification.peaks,
                peak_times=verification.peak_times,
            )
        }
    else:  # one figure a shaker
        figures = {}
        for index in range(design.command.shape[1]):
            prefix = f"shaker{index + 1}."

            def own(values: dict, prefix: str = prefix) -> dict:
                return {key[len(prefix) :]: value for key, value in values.items() if key.startswith(prefix)}

            figures[f"command{index + 1}.png"] = limits_figure(
                design.time,
                design.command[:, index],
                {
                    "stroke_m": verification.stroke[:, index],
                    "force_n": verification.force[:, index],
                    "flow_m3_s": verification.flow[:, index],
                },
                own(design.limits),
                active=[(a.limit[len(prefix) :], a.start, a.end) for a in design.active if a.limit.startswith(prefix)],
                title=f"Shaker {index + 1}'s command and what it asks of it (capacities dashed)",
                active_label="on its design limit",
                peaks=own(verification.peaks),
                peak_times=own(verification.peak_times),
            )
    figures.update(
        response_figures(
            design.time,
            {"x": verification.displacement, "a": verification.acceleration},
            {"x": design.reference_displacement, "a": design.reference_acceleration},
            design.nrms,
            label=LABEL,
        )
    )
    if design.displacement.shape[1] > 3:
        figures["nrms.png"] = nrms_figure(design.nrms, label=LABEL, threshold=nrms_threshold)
    return figures


def _seconds(value: float) -> str:
    return f"{value:.3f}" if np.isfinite(value) else ""


def _word(key: str) -> str:
    return limit_word(key, long=True)


def _summary(design: CommandDesign, problem: Problem, nrms_threshold: float) -> list[str]:
    lines = headline(design)
    worst = nrms_max(design)
    if worst is not None:
        verdict = "reproduces the record" if worst <= nrms_threshold else "does not reproduce the record"
        lines.append(
            f"Fidelity, separately: it {verdict} to the threshold {nrms_threshold:g} (largest floor-displacement"
            f" NRMS {worst:.3f}; largest acceleration NRMS"
            f" {max(v for k, v in design.nrms.items() if k.startswith('a')):.3f})."
        )
    keys = list(design.limits)
    if design.peaks:
        peaks = "; ".join(
            f"{_word(k)} {limit_text(k, design.peaks[k])}{limit_unit(k)}"
            f" at {design.peak_times[k]:.2f} s ({design.utilization[k]:.2f} of capacity)"
            for k in keys
        )
        lines.append(f"Peaks on the coupled model: {peaks}.")
    on = sorted({a.limit for a in design.active}, key=keys.index)
    if on:
        counts = ", ".join(f"{_word(k)} ({sum(1 for a in design.active if a.limit == k)} stretches)" for k in on)
        lines.append(f"It sits on its design limit for: {counts}.")
    elif design.verified:
        lines.append("It does not reach any design limit: the record at this scale fits the shaker freely.")
    lines.append(
        f"Solved by {design.solver} ({design.solver_status}) in {design.solve_time:.2f} s,"
        f" {design.iterations if design.iterations is not None else '?'} iterations,"
        f" {design.refinements} inter-sample refinement round(s); verified in {design.verify_time:.2f} s."
    )
    return lines


def design_report_html(
    design: CommandDesign,
    problem: Problem,
    *,
    nrms_threshold: float = DEFAULT_NRMS_THRESHOLD,
    figures: dict[str, bytes] | None = None,
) -> str:
    """The design report page.

    Parameters
    ----------
    design
        From :func:`~lsss_opt.design.design_command`.
    problem
        The problem it was designed for.
    nrms_threshold
        Largest floor-displacement NRMS (Eq. 28) that counts as reproducing the record [-].
    figures
        From :func:`design_figures` (drawn here when not given).
    """
    if figures is None:
        figures = design_figures(design, nrms_threshold=nrms_threshold)
    if getattr(problem.building, "n_stories", 0):  # plan: one DOF a column is no floor; the plan section draws it
        figures = {name: data for name, data in figures.items() if not name.startswith(("responses", "nrms"))}
    summary = "".join(f"<li>{html.escape(line)}</li>" for line in _summary(design, problem, nrms_threshold))
    limit_rows = []
    for key in design.limits:
        peak = design.peaks.get(key)
        use = design.utilization.get(key)
        css = ' class="over"' if use is not None and use > 1 + 1e-6 else ""
        limit_rows.append(
            [
                html.escape(limit_header(key)),
                limit_text(key, design.limits[key]),
                limit_text(key, design.design_limits[key]) if key in design.design_limits else "",
                "" if peak is None else limit_text(key, peak),
                "" if peak is None else f"{design.peak_times[key]:.2f}",
                "<td></td>" if use is None else f"<td{css}>{use:.3f}</td>",
            ]
        )
    limits_table = table_html(
        ["quantity", "capacity", "design limit", "peak (coupled model)", "at [s]", "of capacity"], limit_rows
    )
    active_rows = [
        [html.escape(limit_header(a.limit)), f"{a.start:.2f}", f"{a.end:.2f}", a.side] for a in design.active
    ]
    active_table = (
        table_html(["limit", "from [s]", "to [s]", "side"], active_rows)
        if active_rows
        else "<p>The design does not reach any design limit.</p>"
    )
    nrms_table = floor_nrms_table(
        {"verified (coupled model)": design.nrms, f"design model ({design.model})": design.nrms_predicted},
        threshold=nrms_threshold,
    )
    solver_rows = [
        ["solver", html.escape(design.solver)],
        ["its status", html.escape(design.solver_status)],
        ["status (mapped)", html.escape(design.solver_result_status.value)],
        ["design status", html.escape(design.status.value)],
        ["iterations", "" if design.iterations is None else f"{design.iterations:,}"],
        ["inter-sample refinement rounds", str(design.refinements)],
        ["inter-sample points constrained", f"{design.intersample_constraints:,}"],
        ["objective", f"{design.objective:.6g}" if np.isfinite(design.objective) else ""],
        *[[f"residual: {html.escape(k)}", f"{v:.2e}"] for k, v in design.residuals.items()],
        ["build time [s]", _seconds(design.build_time)],
        ["solve time [s] (every round)", _seconds(design.solve_time)],
        ["verification time [s]", _seconds(design.verify_time)],
        *[[f"setting: {html.escape(str(k))}", html.escape(str(v))] for k, v in design.solver_settings.items()],
    ]
    solver_table = table_html(["", "value"], solver_rows)
    images = "".join(
        figure_html(*_TITLES.get(name, (name, "")), data, alt=_TITLES.get(name, (name,))[0])
        for name, data in figures.items()
    )
    notes = "".join(f"<li>{html.escape(note)}</li>" for note in design.notes)
    verification = design.verification
    fine = "" if verification is None else f" (verified on a {verification.fine_time_step:g} s grid)"
    floors = getattr(problem.building, "n_stories", 0) or problem.building.n_floors  # a plan building's floors
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Design report: {html.escape(problem.title)}</title>
<style>{STYLE}</style></head><body>
<h1>Design report</h1>
<p class="note">{html.escape(problem.title)} &mdash; {floors} floors;
{shakers_text(problem, limits_word="capacities")}; record {html.escape(problem.ground_motion.name)} at scale
{problem.scale:g}; design step {problem.design.time_step:g} s{fine}; margin {problem.design.margin:g}.</p>
<div id="summary"><ul>{summary}</ul></div>
<h2>Against the limits</h2>
{limits_table}
<h3>Where the design sits on a limit</h3>
{active_table}
<h2>On a plant that is not the model: the sensitivity table</h2>
{sensitivity_html(design)}
{scenarios_html(design)}
<h2>Fidelity: normalised RMS errors (Eq. 28)</h2>
<p class="note">Top- against base-excitation response, each normalised by the base-excitation RMS; the
fidelity threshold {nrms_threshold:g} applies to the floor displacements.</p>
{nrms_table}
{plan_html(design, problem, nrms_threshold)}
<h2>Figures</h2>{images}
<h2>Solver and timings</h2>
{solver_table}
<h2>Modelling notes</h2><ul class="note">{notes}</ul>
</body></html>
"""


def write_design_report(
    design: CommandDesign, folder: str | Path, problem: Problem, *, nrms_threshold: float = DEFAULT_NRMS_THRESHOLD
) -> Path:
    """Write ``report.html`` (:func:`design_report_html`) into ``folder`` (created if needed); returns its path."""
    path = Path(folder) / "report.html"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(design_report_html(design, problem, nrms_threshold=nrms_threshold), encoding="utf-8")
    return path
