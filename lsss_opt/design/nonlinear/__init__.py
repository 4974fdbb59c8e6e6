"""Commands for buildings that yield: sequential convex programming on the trajectory linearisation of
the coupled nonlinear model (:func:`design_nonlinear`, :class:`NonlinearDesign`)."""

from __future__ import annotations

from ._capacity import NonlinearCapacity, nonlinear_capacity
from ._design import EXTRAPOLATION_RATIO, design_nonlinear
from ._report import nonlinear_command_csv, nonlinear_json, nonlinear_report_html
from ._result import NonlinearDesign, ScpStep
from ._setup import check_problem as check_nonlinear

__all__ = [
    "EXTRAPOLATION_RATIO",
    "NonlinearCapacity",
    "NonlinearDesign",
    "ScpStep",
    "check_nonlinear",
    "design_nonlinear",
    "nonlinear_capacity",
    "nonlinear_command_csv",
    "nonlinear_json",
    "nonlinear_report_html",
]
