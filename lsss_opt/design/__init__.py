"""Command design: the constrained QP with CSI, verified before it is returned, and
its iteration on measured runs (:func:`iterate_command`)."""

from __future__ import annotations

from ..problem import Scenario, UncertaintySet, build_scenarios, parse_uncertainty
from ._claims import claim_line, sensitivity_claim
from ._html import beyond_capacity, design_figures, design_report_html, fidelity_line, fidelity_ok, write_design_report
from ._pipeline import replay, replay_nrms
from ._report import (
    COMMAND_COLUMNS,
    command_columns,
    design_report,
    read_command_csv,
    read_command_samples,
    read_command_table,
    write_command_csv,
)
from ._result import ActiveInterval, CommandDesign, DesignStatus, SolveTry
from ._sensitivity import PlantChange, Sensitivity
from ._solve import installed_chain, settings_backend
from .designer import DEFAULT_CHAIN, design_command, estimated_utilization
from .iterate import (
    DEFAULT_CHANGE_PENALTY,
    DEFAULT_CHANGE_SMOOTHING,
    IterationResult,
    IterationStatus,
    iterate_command,
    iteration_html,
    iteration_json,
)
from .robust import RobustSummary, ScenarioOutcome
from .verify import Verification, verify_command

__all__ = [
    "COMMAND_COLUMNS",
    "DEFAULT_CHAIN",
    "DEFAULT_CHANGE_PENALTY",
    "DEFAULT_CHANGE_SMOOTHING",
    "ActiveInterval",
    "CommandDesign",
    "DesignStatus",
    "IterationResult",
    "IterationStatus",
    "PlantChange",
    "RobustSummary",
    "Scenario",
    "ScenarioOutcome",
    "Sensitivity",
    "SolveTry",
    "UncertaintySet",
    "Verification",
    "beyond_capacity",
    "build_scenarios",
    "claim_line",
    "command_columns",
    "design_command",
    "design_figures",
    "design_report",
    "design_report_html",
    "estimated_utilization",
    "fidelity_line",
    "fidelity_ok",
    "installed_chain",
    "iterate_command",
    "iteration_html",
    "iteration_json",
    "parse_uncertainty",
    "read_command_csv",
    "read_command_samples",
    "read_command_table",
    "replay",
    "replay_nrms",
    "sensitivity_claim",
    "settings_backend",
    "verify_command",
    "write_command_csv",
    "write_design_report",
]
