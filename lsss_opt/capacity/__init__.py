"""Capacity checks: which records this shaker can play on this building, up to
what scale, and which limit stops it."""

from __future__ import annotations

from ._check import CapacityReport, CurvePoint, capacity_json, check_capacity
from ._demand import MethodDemand, paper_method_demands
from ._figures import report_figures
from ._html import report_html

__all__ = [
    "CapacityReport",
    "CurvePoint",
    "MethodDemand",
    "capacity_json",
    "check_capacity",
    "paper_method_demands",
    "report_figures",
    "report_html",
]
