"""Command design: the constrained QP with CSI, verified before it is returned."""

from __future__ import annotations

from ._report import COMMAND_COLUMNS, design_report, read_command_csv, write_command_csv
from ._result import ActiveInterval, CommandDesign, DesignStatus
from .designer import design_command
from .verify import Verification, verify_command

__all__ = [
    "COMMAND_COLUMNS",
    "ActiveInterval",
    "CommandDesign",
    "DesignStatus",
    "Verification",
    "design_command",
    "design_report",
    "read_command_csv",
    "verify_command",
    "write_command_csv",
]
