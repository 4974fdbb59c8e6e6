"""What a robust design reports about each scenario (``design.json``'s ``scenarios``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..._signals import nest_per_shaker
from ...problem import UncertaintySet

__all__ = ["RobustSummary", "ScenarioOutcome"]


@dataclass(frozen=True)
class ScenarioOutcome:
    """The command played on one scenario's continuous coupled model.

    Attributes
    ----------
    index : int
        0 for the nominal.
    label : str
        ``nominal``, ``vertex <k>`` or ``sample <k>``.
    values : dict
        The scenario's parameter values (factors [-], damping ratios [-], delay [s]).
    description : str
        The same in words.
    peaks, peak_times, utilization : dict
        Stroke [m], force [N], flow [m^3/s] peaks on the verification grid, when [s], peak / capacity [-];
        keyed ``stroke_m``, ... (one shaker) or ``shaker1.stroke_m``, ... (several; nested per shaker
        in :meth:`to_dict`, as the rest of ``design.json``).
    within_limits : bool
        Every peak within its capacity.
    nrms : dict
        Normalised RMS errors (Eq. 28) against this scenario's own base-excitation response.
    objective : float
        The design objective on this scenario (weighted squared normalised errors plus regularisation) [-].
    """

    index: int
    label: str
    values: dict[str, float]
    description: str
    peaks: dict[str, float]
    peak_times: dict[str, float]
    utilization: dict[str, float]
    within_limits: bool
    nrms: dict[str, float]
    objective: float

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types."""
        return {
            "index": self.index,
            "label": self.label,
            "values": self.values,
            "within_limits": self.within_limits,
            "utilization": nest_per_shaker(self.utilization),
            "peaks": nest_per_shaker(self.peaks),
            "peak_times_s": nest_per_shaker(self.peak_times),
            "nrms": self.nrms,
            "objective": self.objective if np.isfinite(self.objective) else None,
        }


@dataclass(frozen=True)
class RobustSummary:
    """A robust design over an uncertainty set.

    Attributes
    ----------
    uncertainty : UncertaintySet
        The set, its sampling and seed.
    outcomes : tuple of ScenarioOutcome
        One a scenario, the nominal first.
    objective : float
        The robust objective: the mean or the largest of the scenarios' [-].
    """

    uncertainty: UncertaintySet
    outcomes: tuple[ScenarioOutcome, ...]
    objective: float

    @property
    def count(self) -> int:
        """Scenarios, the nominal included."""
        return len(self.outcomes)

    @property
    def exceeded(self) -> tuple[ScenarioOutcome, ...]:
        """The scenarios with a limit exceeded."""
        return tuple(outcome for outcome in self.outcomes if not outcome.within_limits)

    def worst_nrms(self, key: str) -> float:
        """The largest NRMS of one response (``x3``...) over the scenarios [-]."""
        return max(outcome.nrms[key] for outcome in self.outcomes)

    def to_dict(self) -> dict[str, Any]:
        """``design.json``'s ``scenarios``: count, parameters, seed, and each scenario's utilisation and NRMS."""
        return {
            **self.uncertainty.to_dict(),
            "count": self.count,
            "objective": self.objective,
            "exceeded": [outcome.label for outcome in self.exceeded],
            "scenarios": [outcome.to_dict() for outcome in self.outcomes],
        }
