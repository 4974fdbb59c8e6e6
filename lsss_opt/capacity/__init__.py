"""Capacity checks: which records this shaker can play on this building, up to
what scale, and which limit stops it."""

from __future__ import annotations

from ._check import capacity_json, check_capacity
from ._demand import MethodDemand, paper_method_demands
from ._envelope import EnvelopeDemand, capacity_lines, envelope_demand
from ._figures import envelope_demands, report_figures
from ._html import report_html
from ._types import CapacityReport, CheckedCommand, CurvePoint

__all__ = [
    "CapacityReport",
    "CheckedCommand",
    "CurvePoint",
    "EnvelopeDemand",
    "MethodDemand",
    "capacity_json",
    "capacity_lines",
    "check_capacity",
    "envelope_demand",
    "envelope_demands",
    "paper_method_demands",
    "report_figures",
    "report_html",
]
