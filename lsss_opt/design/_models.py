"""The design models live in :mod:`lsss_opt.model` (one model layer); these names stay for old imports."""

from __future__ import annotations

from ..model import (
    LIMIT_OUTPUTS,
    DesignModel,
    base_response,
    build_design_model,
    perfect_actuation_model,
    reference_outputs,
)

__all__ = [
    "LIMIT_OUTPUTS",
    "DesignModel",
    "base_response",
    "build_design_model",
    "perfect_actuation_model",
    "reference_outputs",
]
