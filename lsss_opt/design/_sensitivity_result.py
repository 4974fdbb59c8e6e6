"""The sensitivity table as data: each limited quantity's peak on each changed plant
(computed by :mod:`._sensitivity`, said in words by :mod:`._claims`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from .._signals import nest_per_shaker

__all__ = ["PLAUSIBLE_TEXT", "PlantChange", "Sensitivity"]

#: The ranges in words, for the claims.
PLAUSIBLE_TEXT = (
    "valve delay +2 ms, moving mass +/-2 %, bulk modulus -20/+10 %, stiffness +/-5 %, flow gain +/-7 %,"
    " damping x0.6/x1.2"
)


@dataclass(frozen=True)
class PlantChange:
    """The command replayed on the model with one parameter changed.

    Attributes
    ----------
    parameter : str
        ``delay``, ``moving_mass``, ``bulk_modulus``, ``stiffness``, ``flow_gain`` or ``damping``.
    value : float
        The factor on the model's value [-], or the delay added to the model's [s].
    label : str
        The change in words (``valve delay +2 ms``, ``moving mass x1.02``).
    utilization : dict
        Peak / capacity on the changed plant [-], keyed as the design's ``utilization``
        (inf where the changed plant's control loop is unstable).
    increase : dict
        ``utilization`` less the model's [-].
    """

    parameter: str
    value: float
    label: str
    utilization: dict[str, float]
    increase: dict[str, float]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types (an unstable plant's utilisation as null)."""
        finite = {key: value if math.isfinite(value) else None for key, value in self.utilization.items()}
        rises = {key: value if math.isfinite(value) else None for key, value in self.increase.items()}
        return {
            "parameter": self.parameter,
            "value": self.value,
            "unit": "s (added)" if self.parameter == "delay" else "factor",
            "label": self.label,
            "utilization": nest_per_shaker(finite),
            "increase": nest_per_shaker(rises),
        }


@dataclass(frozen=True)
class Sensitivity:
    """The sensitivity table of a command: each limited quantity's peak on each changed plant.

    Attributes
    ----------
    changes : tuple of PlantChange
        One a replay, in :data:`PLAUSIBLE_CHANGES` order.
    nominal : dict
        Peak / capacity on the model (the verification's) [-].
    combined : dict
        ``projected - nominal``: the first-order combined increase over the box [-].
    projected : dict
        :math:`\\hat u`: the first-order worst-case peak / capacity on a plausible plant [-]
        (see the module docstring; inf if a changed plant's loop is unstable).
    covering_margin : dict
        :math:`m_{cover}`: the margin (1 - design limit / capacity) that covers the combined
        increase [-] (see the module docstring).
    design_fraction : dict
        The design limit / capacity the command was designed with [-].
    guarded : bool
        The design limits were sized by this table's first pass (a redesign), not the margin alone.
    """

    changes: tuple[PlantChange, ...]
    nominal: dict[str, float]
    combined: dict[str, float]
    projected: dict[str, float]
    covering_margin: dict[str, float]
    design_fraction: dict[str, float]
    guarded: bool = False

    @property
    def within(self) -> bool:
        """Every first-order plausible peak within its capacity."""
        return all(value <= 1.0 + 1e-9 for value in self.projected.values())

    def to_dict(self) -> dict[str, Any]:
        """``design.json``'s ``sensitivity``."""
        return {
            "method": "the command replayed on the continuous coupled model with one parameter changed at a time"
            " (a delay by its Pade model); projected = the first-order worst case over the box, instant by instant",
            "ranges": PLAUSIBLE_TEXT,
            "guarded": self.guarded,
            "within_capacity_first_order": self.within,
            "nominal": nest_per_shaker(self.nominal),
            "combined_increase": nest_per_shaker(self.combined),
            "projected": nest_per_shaker(self.projected),
            "covering_margin": nest_per_shaker(self.covering_margin),
            "design_fraction": nest_per_shaker(self.design_fraction),
            "changes": [change.to_dict() for change in self.changes],
        }
