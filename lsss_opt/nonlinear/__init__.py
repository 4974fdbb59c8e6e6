"""Nonlinear buildings: hysteretic stories (:mod:`lsss_opt.hysteresis`) in the building alone or
coupled to its shakers, the package's own integrator (ETDRK4 on substeps, :func:`play_nonlinear`),
its exact linearisation along a trajectory (:func:`linearise_trajectory`, a time-varying linear
system for sequential convex programming and for iterating), and the independent integrator
(:func:`play_reference`, scipy's ``solve_ivp``).

::

    from lsss_opt.nonlinear import nonlinear_coupled_model, play_nonlinear
    model = nonlinear_coupled_model(building, hysteresis, shaker, shaker_floor=3)
    response = play_nonlinear(model, command, 0.01)      # response.outputs["drift1"], ["stroke"], ...
"""

from __future__ import annotations

from ._integrate import NonlinearResponse, TrajectoryLinearisation, linearise_trajectory, play_nonlinear
from ._model import NonlinearModel, nonlinear_building_model, nonlinear_coupled_model
from ._reference import play_reference

__all__ = [
    "NonlinearModel",
    "NonlinearResponse",
    "TrajectoryLinearisation",
    "linearise_trajectory",
    "nonlinear_building_model",
    "nonlinear_coupled_model",
    "play_nonlinear",
    "play_reference",
]
