"""Capacity checks: which records this shaker can play on this building, up to
what scale, and which limit stops it.

Names are imported on first use (PEP 562): the checks load without matplotlib,
which only the figures need.
"""

from __future__ import annotations

from .._lazy import lazy_attributes

TYPE_CHECKING = False  # typing's costs import time; type checkers read this constant alike

#: Public name -> the private module that defines it.
_EXPORTS: dict[str, str] = {
    "CapacityReport": "_types",
    "CheckedCommand": "_types",
    "CurvePoint": "_types",
    "EnvelopeDemand": "_envelope",
    "FIGURE_TITLES": "_figures",
    "MethodDemand": "_demand",
    "Placement": "_placements",
    "PlacementComparison": "_placements",
    "compare_placements": "_placements",
    "parse_placements": "_placements",
    "placements_figure": "_figures",
    "placements_html": "_html",
    "placements_json": "_placements",
    "capacity_json": "_check",
    "capacity_lines": "_envelope",
    "check_capacity": "_check",
    "envelope_demand": "_envelope",
    "envelope_demands": "_figures",
    "paper_method_demands": "_demand",
    "report_figures": "_figures",
    "report_html": "_html",
    "write_capacity_report": "_html",
}

__all__ = [
    "FIGURE_TITLES",
    "CapacityReport",
    "CheckedCommand",
    "CurvePoint",
    "EnvelopeDemand",
    "MethodDemand",
    "Placement",
    "PlacementComparison",
    "capacity_json",
    "capacity_lines",
    "check_capacity",
    "compare_placements",
    "envelope_demand",
    "envelope_demands",
    "paper_method_demands",
    "parse_placements",
    "placements_figure",
    "placements_html",
    "placements_json",
    "report_figures",
    "report_html",
    "write_capacity_report",
]

__getattr__, __dir__ = lazy_attributes(__name__, _EXPORTS)

if TYPE_CHECKING:
    from ._check import capacity_json, check_capacity
    from ._demand import MethodDemand, paper_method_demands
    from ._envelope import EnvelopeDemand, capacity_lines, envelope_demand
    from ._figures import FIGURE_TITLES, envelope_demands, placements_figure, report_figures
    from ._html import placements_html, report_html, write_capacity_report
    from ._placements import Placement, PlacementComparison, compare_placements, parse_placements, placements_json
    from ._types import CapacityReport, CheckedCommand, CurvePoint
