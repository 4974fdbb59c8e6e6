"""The model layer: named signals, the coupled and design models, the lifting, the
Newmark set-up and the first-order hold, each implemented once and used by the
designer, the capacity check, the benchmarks and the paper's Table II.

Named signals
-------------
Every model carries an index map of its states, inputs and outputs
(:class:`Signals`, as python-control's named signals)::

    model = coupled_model(building, [shaker, shaker], shaker_floor=[3, 5])
    model.states["x_sa2"], model.outputs["stroke1"], model.inputs.names  # ('x_c1', 'x_c2')

Floors are ``x<i>``, ``v<i>`` (``a<i>`` outputs), 1-based. One shaker's signals
are ``x_sa``, ``v_sa``, ``force``, ``stroke``, ``flow``, ... and its input ``x_c``;
with several shakers each name carries the shaker's number in file order
(``x_sa1``, ``stroke2``, ``x_c2``). Consumers ask for an index by name and never
assume an order.
"""

from __future__ import annotations

from .._signals import Signals, shaker_suffix
from ..csi import CoupledModel, coupled_model
from ..discretize import DiscreteSystem, exact_discretization, hold_matrices, newmark_explicit, simulate
from ..lifted import Lifting, dynamics_constraints
from ._design import (
    LIMIT_OUTPUTS,
    DesignModel,
    base_response,
    build_design_model,
    limit_outputs,
    newmark_models,
    perfect_actuation_model,
    reference_outputs,
    shaker_load,
)
from ._plan import TrackedPoint, plan_ground, plan_nrms, plan_tracked_terms, torsion_nrms, tracked_points

__all__ = [
    "LIMIT_OUTPUTS",
    "CoupledModel",
    "DesignModel",
    "DiscreteSystem",
    "Lifting",
    "Signals",
    "TrackedPoint",
    "base_response",
    "build_design_model",
    "coupled_model",
    "dynamics_constraints",
    "exact_discretization",
    "hold_matrices",
    "limit_outputs",
    "newmark_explicit",
    "newmark_models",
    "perfect_actuation_model",
    "plan_ground",
    "plan_nrms",
    "plan_tracked_terms",
    "reference_outputs",
    "shaker_load",
    "shaker_suffix",
    "simulate",
    "torsion_nrms",
    "tracked_points",
]
