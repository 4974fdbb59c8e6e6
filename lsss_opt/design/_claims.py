"""What a design claims and what the claim was checked on, in the report's and the CLI's words:
the headline, the sensitivity table (:mod:`._sensitivity`) and a robust design's scenarios."""

from __future__ import annotations

import html
import math
from typing import TYPE_CHECKING

from .._html import limit_header, table_html
from ._sensitivity_result import PLAUSIBLE_TEXT

if TYPE_CHECKING:
    from ._result import CommandDesign
    from ._sensitivity_result import Sensitivity

__all__ = ["claim_line", "headline", "scenarios_html", "sensitivity_claim", "sensitivity_html"]


def sensitivity_claim(table: Sensitivity) -> str:
    """What the table says about plausible plants, in one clause."""
    unstable = [c.label for c in table.changes if not all(map(math.isfinite, c.utilization.values()))]
    if unstable:
        return (
            f"on plausible plants ({PLAUSIBLE_TEXT}) the shaker's control loop is unstable with "
            + ", ".join(unstable)
            + ": no margin covers that"
        )
    worst = max(table.projected, key=table.projected.get)
    if table.within:
        return (
            f"on plausible plants ({PLAUSIBLE_TEXT}): within capacity to first order over the box"
            f" (worst {worst} {table.projected[worst]:.3f})"
        )
    over = [key for key, value in table.projected.items() if value > 1.0 + 1e-9]
    return (
        f"on plausible plants ({PLAUSIBLE_TEXT}): "
        + ", ".join(f"{key} may reach {table.projected[key]:.3f}" for key in over)
        + " of capacity to first order over the box; a margin of "
        + ", ".join(f"{table.covering_margin[key]:.3f} on {key}" for key in over)
        + " would cover it"
    )


def _where(design: CommandDesign) -> str:
    if design.scenarios is None:
        return "on the model"
    return f"on all {design.scenarios.count} scenarios of the uncertainty set"


def claim_line(design: CommandDesign) -> str:
    """One line (the CLI's last): is the command safe to play, and on what was that checked."""
    if not design.verified:
        return f"claim: none ({design.status.value.replace('_', ' ')}): do not play it"
    line = f"claim: within limits {_where(design)}"
    if design.sensitivity is not None:
        line += "; " + sensitivity_claim(design.sensitivity)
    return line


def headline(design: CommandDesign) -> list[str]:
    """The report's first lines about safety: the claim, what it was checked on, and the plausible plants."""
    if not design.verified:
        return [f"Not verified ({design.status.value.replace('_', ' ')}): do not play it. {design.message}"]
    lines = [
        f"Within limits {_where(design)}: the solver's optimum is confirmed by our own residuals, and the command"
        " played through the continuous coupled model"
        + (" of every scenario" if design.scenarios is not None else "")
        + " keeps every peak within the shaker's capacity. That is a claim about the model"
        + ("s" if design.scenarios is not None else "")
        + ", not yet about the building."
    ]
    table = design.sensitivity
    if table is not None:
        sized = " Its design limits were sized by this table (a second design)." if table.guarded else ""
        lines.append("By the sensitivity table below, " + sensitivity_claim(table) + "." + sized)
    return lines


def _cell(value: float, *, over: bool = False) -> str:
    if not math.isfinite(value):
        return '<td class="over">unstable</td>'
    return f'<td class="over">{value:.3f}</td>' if over else f"<td>{value:.3f}</td>"


def sensitivity_html(design: CommandDesign) -> str:
    """The sensitivity table: each limited quantity's peak / capacity with one plant parameter changed."""
    table = design.sensitivity
    if table is None:
        return "<p>No sensitivity table: no command was verified.</p>"
    keys = list(table.nominal)
    header = ["plant", *[f"{limit_header(key)} / capacity" for key in keys]]
    rows = [["the model", *[_cell(table.nominal[key]) for key in keys]]]
    for change in table.changes:
        used = change.utilization
        rows.append([html.escape(change.label), *[_cell(used[key], over=used[key] > 1) for key in keys]])
    rows.append(
        [
            "<b>first order over the box</b>",
            *[_cell(table.projected[key], over=table.projected[key] > 1) for key in keys],
        ]
    )
    rows.append(["margin that covers it", *[_cell(table.covering_margin[key]) for key in keys]])
    rows.append(
        [
            "design limit / capacity",
            *[_cell(table.design_fraction[key]) if key in table.design_fraction else "" for key in keys],
        ]
    )
    return (
        '<p class="note">The command replayed on the continuous coupled model with one parameter changed at a'
        " time (a valve delay by its Pad&eacute; model); &ldquo;first order over the box&rdquo; takes, instant by"
        " instant, every parameter at its worse end (a corner of the box of plausible plants); the margin that"
        " covers it is 1 - design limit / capacity plus 1.5 times any excess over the capacity (the increase"
        " grows as the limit drops), else the smallest margin that still covers the increase.</p>"
        + table_html(header, rows)
    )


def scenarios_html(design: CommandDesign) -> str:
    """A robust design's scenarios, each with its parameters, peaks and NRMS; empty for a nominal design."""
    summary = design.scenarios
    if summary is None:
        return ""
    keys = list(summary.outcomes[0].utilization)
    header = ["scenario", "parameters", *[f"{limit_header(key)} / capacity" for key in keys], "largest floor NRMS"]
    rows = []
    for outcome in summary.outcomes:
        worst = max((value for key, value in outcome.nrms.items() if key.startswith("x")), default=float("nan"))
        rows.append(
            [
                html.escape(outcome.label),
                html.escape(outcome.description),
                *[_cell(outcome.utilization[key], over=outcome.utilization[key] > 1 + 1e-6) for key in keys],
                f"{worst:.4f}",
            ]
        )
    uncertainty = summary.uncertainty
    return (
        f"<h2>The scenarios it was checked on ({summary.count}, {uncertainty.sampling},"
        f" objective the {html.escape(uncertainty.robust)})</h2>" + table_html(header, rows)
    )
