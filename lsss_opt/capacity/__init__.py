"""Capacity checks: which records this shaker can play on this building, up to
what scale, and which limit stops it.

Names are imported on first use (PEP 562): the checks load without matplotlib,
which only :func:`report_figures` needs.
"""

from __future__ import annotations

from .._lazy import lazy_attributes

TYPE_CHECKING = False  # typing's costs import time; type checkers read this constant alike

#: Public name -> the private module that defines it.
_EXPORTS: dict[str, str] = {
    "CapacityReport": "_check",
    "CurvePoint": "_check",
    "MethodDemand": "_demand",
    "capacity_json": "_check",
    "check_capacity": "_check",
    "paper_method_demands": "_demand",
    "report_figures": "_figures",
    "report_html": "_html",
}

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


__getattr__, __dir__ = lazy_attributes(__name__, _EXPORTS)


if TYPE_CHECKING:
    from ._check import CapacityReport, CurvePoint, capacity_json, check_capacity
    from ._demand import MethodDemand, paper_method_demands
    from ._figures import report_figures
    from ._html import report_html
