"""A yielding plant in the virtual lab: a plant with ``[building.hysteresis]`` plays shaker tests
through the nonlinear coupled model (:func:`lsss_opt.nonlinear.nonlinear_coupled_model`, the shaker's
equations those of the linear lab, the hysteretic stories' Bouc-Wen law), on the lab's fine grid.

The model is integrated by :func:`lsss_opt.nonlinear.play_nonlinear` (ETDRK4: the linear part exact
for inputs linear between the fine points, the hysteretic rate to fourth order, a step split where
the law switches), one step a fine interval; the tests check it against ``solve_ivp``
(:func:`lsss_opt.nonlinear.play_reference`). A servovalve delay is there the coupled model's Padé
approximation (order :data:`PADE_ORDER`), not the linear lab's exact delay register.

Ambient tests are played on the elastic (initial-stiffness) building, the linear lab's model, and
only where that is the yielding building to within 1e-4: every hysteretic story's peak drift below
:data:`AMBIENT_YIELD_FRACTION` of its yield drift (then :math:`|z|^n (\\beta + \\gamma) \\le 10^{-4}`
for n = 2); above it the test is refused.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ._models import LabModel, run_model
from ._plant import Plant

__all__ = ["AMBIENT_YIELD_FRACTION", "PADE_ORDER", "play_yielding"]

#: Largest peak drift of a hysteretic story in an ambient test, as a fraction of its yield drift [-].
AMBIENT_YIELD_FRACTION = 0.01
#: Padé order of a servovalve delay in the yielding plant's model [-].
PADE_ORDER = 8


def play_yielding(
    plant: Plant, model: LabModel, inputs: NDArray[np.float64], fine_step: float, *, ambient: bool
) -> NDArray[np.float64]:
    """The yielding plant's outputs on the fine grid (columns ``model.output_names``), from rest.

    Parameters
    ----------
    plant
        The plant; ``plant.hysteresis`` is not None.
    model
        The linear lab's model of the test (its input and output names; played as such for an ambient test).
    inputs
        The test's inputs on the fine grid (columns ``model.input_names``): the command [m], the ground
        acceleration [m/s^2], the floor forces [N].
    fine_step
        The fine grid's step [s].
    ambient
        An ambient test (ground and floor forces; the command held at zero).
    """
    assert plant.hysteresis is not None
    if ambient:
        _check_ambient_elastic(plant, model, inputs, fine_step)
        return run_model(model, inputs, fine_step)
    from ..nonlinear import nonlinear_coupled_model, play_nonlinear

    shaker = plant.require_shaker("a test with the shaker")
    nonlinear = nonlinear_coupled_model(
        plant.building, plant.hysteresis, shaker, shaker_floor=plant.shaker_floor, pade_order=PADE_ORDER
    )
    # At rest before the first point, as the linear lab: one zero sample first.
    command = np.concatenate([[0.0], inputs[:, 0]])
    response = play_nonlinear(nonlinear, command, fine_step, substeps=1)
    columns = []
    for name in model.output_names:
        columns.append(command if name == "command" else response.outputs[name])
    return np.column_stack(columns)[1:]


def _check_ambient_elastic(plant: Plant, model: LabModel, inputs: NDArray[np.float64], fine_step: float) -> None:
    """Refuse an ambient test that drifts a hysteretic story past :data:`AMBIENT_YIELD_FRACTION` of its
    yield drift, on the building alone under the same ground and floor forces (the mounted shaker's
    mass left out of this check only)."""
    from ._models import lab_model

    hysteresis = plant.hysteresis
    assert hysteresis is not None
    alone, _ = lab_model(replace(plant, shaker=None), False, False, False)
    n = plant.building.n_floors
    displacement = replace(
        alone,
        c=np.hstack([np.eye(n), np.zeros((n, alone.a.shape[0] - n))]),
        d=np.zeros((n, alone.b.shape[1])),
        output_names=tuple(f"x{i + 1}" for i in range(n)),
    )
    chosen = [model.input_names.index(name) for name in alone.input_names]
    x = run_model(displacement, inputs[:, chosen], fine_step)
    drifts = np.diff(np.column_stack([np.zeros(x.shape[0]), x]), axis=1)
    for j, story in enumerate(hysteresis.stories):
        peak = float(np.max(np.abs(drifts[:, story])))
        if peak > AMBIENT_YIELD_FRACTION * hysteresis.yield_drift[j]:
            raise InputError(
                "plant.hysteresis",
                f"the ambient test drifts story {story + 1} to {peak:.3g} m, {peak / hysteresis.yield_drift[j]:.1%}"
                f" of its yield drift {hysteresis.yield_drift[j]:.3g} m; the lab plays ambient tests on the elastic"
                f" building below {AMBIENT_YIELD_FRACTION:.0%} of it: expected a lower ambient level",
            )
