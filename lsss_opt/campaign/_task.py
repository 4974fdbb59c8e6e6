"""One case on a worker: a pure function of the case, which carries its data."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from .._scorecard_report import GRAVITY
from ..errors import LsssError
from ..limits import limit_word
from ._file import CampaignCase, CheckSettings

__all__ = ["COLUMNS", "SCORE_COLUMNS", "error_row", "run_case"]

#: Columns of ``campaign.csv``, in order.
COLUMNS = (
    "building",
    "record",
    "placement",
    "status",
    "max_reproducible_scale",
    "binding_limit",
    "ls_max_scale",
    "nrms_at_max",
    "max_scale_tried",
    "max_reproducible_pga_g",
    "scored_at_scale",
    "spectrum_outside_20pct",
    "pfa_ratio_min",
    "pfa_ratio_max",
    "peak_drift_over_target_max",
    "seconds",
    "error",
)
#: The scorecard's columns (:mod:`lsss_opt.scorecard`, the worst floor of the design at ``scored_at_scale``:
#: the largest reproducible scale, else the campaign's own): blank in a row without a verified design.
SCORE_COLUMNS = COLUMNS[COLUMNS.index("scored_at_scale") : COLUMNS.index("seconds")]

#: Row statuses.
REPRODUCIBLE, NOT_REPRODUCIBLE, ERROR = "reproducible", "not reproducible", "error"


# A deterministic failure (bad numbers, a solver's refusal) is the case's result: retrying cannot
# change it. Anything else (a worker out of memory, a lost file handle) propagates, so that Dask
# retries the task.
_CASE_ERRORS = (LsssError, ValueError, ArithmeticError, np.linalg.LinAlgError)


def _limit_word(key: str) -> str:
    """``stroke`` for ``stroke_m``; ``shaker 2 stroke`` for ``shaker2.stroke_m`` (several shakers); ``story 1 drift
    ratio`` for ``story1.drift_ratio`` (the table's words, :mod:`lsss_opt.limits`)."""
    return limit_word(key)


def error_row(case: CampaignCase, message: str, seconds: float | None = None) -> dict[str, Any]:
    """The row of a case that produced no result."""
    return {
        "building": case.building,
        "record": case.record,
        "placement": case.placement,
        "status": ERROR,
        "max_reproducible_scale": None,
        "binding_limit": "",
        "ls_max_scale": None,
        "nrms_at_max": None,
        "max_scale_tried": None,
        "max_reproducible_pga_g": None,
        **dict.fromkeys(SCORE_COLUMNS),
        "seconds": seconds,
        "error": " ".join(message.split()),
    }


def run_case(case: CampaignCase, check: CheckSettings) -> dict[str, Any]:
    """Run the capacity check of one case.

    Returns ``{"row": ..., "capacity": ..., "report": ...}``: the ``campaign.csv`` row, the
    case's ``capacity.json`` and its ``report.html`` (None when the check failed). The binding limit is
    the largest-utilised of the limits active (within 0.1 % of the design limit)
    in the verified design at the largest reproducible scale: the one that stops
    the record going further; ``none`` when no limit is active there.
    """
    from ..capacity import capacity_json, check_capacity, report_figures, report_html
    from ..design import design_command

    start = time.perf_counter()
    if case.problem is None:
        return {"row": error_row(case, case.error), "capacity": None, "report": None}
    problem = case.problem
    try:
        report = check_capacity(problem, scales=check.scales, nrms_threshold=check.threshold, solver=check.solver)
        best = report.max_reproducible_scale
        binding, nrms = "", None
        scored = (problem.scale, report.checked.scorecard)
        if best is not None:
            design = design_command(problem.at_scale(best), solver=check.solver)
            margin = problem.design.margin
            active = {k: v for k, v in design.utilization.items() if v >= 1 - margin - 1e-3}
            binding = _limit_word(max(active, key=active.__getitem__)) if active else "none"
            nrms = next(p.nrms_max for p in report.capacity_curve if p.scale == best)
            scored = (best, design.scorecard)
        page = report_html(report, report_figures(report) if check.figures else {}, spectra=check.figures)
    except _CASE_ERRORS as exc:
        row = error_row(case, f"{type(exc).__name__}: {exc}", time.perf_counter() - start)
        return {"row": row, "capacity": None, "report": None}
    capacity = capacity_json(report)
    capacity["case"] = {"building": case.building, "record": case.record, "placement": case.placement}
    capacity["binding_limit"] = binding
    capacity["scorecard_at_max"] = None if best is None or scored[1] is None else scored[1].to_dict()
    # The record's peak ground acceleration at the largest reproducible scale [g].
    pga = None if best is None else float(np.max(np.abs(problem.record.acceleration))) * best / problem.scale
    row = {
        "building": case.building,
        "record": case.record,
        "placement": case.placement,
        "status": REPRODUCIBLE if best is not None else NOT_REPRODUCIBLE,
        "max_reproducible_scale": best,
        "binding_limit": binding,
        "ls_max_scale": report.methods["least_squares"].max_scale,
        "nrms_at_max": nrms,
        "max_scale_tried": max(p.scale for p in report.capacity_curve),
        "max_reproducible_pga_g": None if pga is None else pga / GRAVITY,
        **_score_cells(*scored),
        "seconds": time.perf_counter() - start,
        "error": "",
    }
    return {"row": row, "capacity": capacity, "report": page}


def _score_cells(scale: float, scorecard: Any) -> dict[str, Any]:
    """The row's scorecard columns (:data:`SCORE_COLUMNS`) of the design at ``scale``; blank without one."""
    if scorecard is None:
        return dict.fromkeys(SCORE_COLUMNS)
    summary = scorecard.summary()
    return {
        "scored_at_scale": scale,
        "spectrum_outside_20pct": summary["outside_20pct_max"],
        "pfa_ratio_min": summary["peak_acceleration_ratio_min"],
        "pfa_ratio_max": summary["peak_acceleration_ratio_max"],
        "peak_drift_over_target_max": summary["peak_drift_over_target_max"],
    }
