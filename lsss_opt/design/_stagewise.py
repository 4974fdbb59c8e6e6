"""The design QP written stage-wise, for structure-exploiting backends (``hpipm``).

The lifted QP (:mod:`._qp`) keeps node states and every input as variables and
the in-segment states as exact maps of them. The same problem as a discrete
optimal-control problem has, at each step k = 0..N, the state and input

.. math::

    x_k = [\\hat z_k;\\ \\hat u_k], \\qquad v_k = \\hat u_{k+1},

(the scaled model states plus the command, the input being the next command),
so that the first-order-hold dynamics :math:`z_{k+1} = \\Phi z_k + B_0 u_k + B_1 u_{k+1}`
become :math:`x_{k+1} = A x_k + B v_k` with

.. math::

    A = \\begin{bmatrix} S^{-1} \\Phi S & S^{-1} B_0 s_u \\\\ 0 & 0 \\end{bmatrix},\\qquad
    B = \\begin{bmatrix} S^{-1} B_1 s_u \\\\ 1 \\end{bmatrix},

:math:`S` the state scales and :math:`s_u` the input scale of the lifted QP.
Each tracked output is a row of :math:`M = [C_t S,\\ D_t s_u]` on :math:`x_k`, so
the stage cost is :math:`\\tfrac12 x_k^T M^T W M x_k - (W r_k)^T M x_k` plus the
regularisation on :math:`\\hat u_k`; a limit at step k is a row on :math:`x_k`,
an inter-sample point in step k a row on :math:`x_{k-1}` and :math:`v_{k-1}`.
The QP's own variables are a selection of the stacked stage variables, so a
backend can solve this form and give back x and y on the QP's columns and rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..solvers import StageStructure

if TYPE_CHECKING:
    from ._qp import DesignQP, TrackedOutputs

__all__ = ["StageForm"]


@dataclass
class StageForm:
    """What the stage-wise form needs beyond the :class:`~._qp.DesignQP`: the objective's terms.

    Parameters
    ----------
    tracked
        The objective's terms, as given to ``build_qp``.
    regularization
        :math:`\\varepsilon` of the input penalty :math:`\\frac{\\varepsilon}{N} \\sum_k \\hat u_k^2`.
    """

    tracked: TrackedOutputs
    regularization: float
    _base: dict[str, NDArray] | None = field(default=None, repr=False)

    def structure(self, design_qp: DesignQP) -> StageStructure | None:
        """The stage-wise description of ``design_qp.program()``, inter-sample rows included.

        None where the QP's layout is not the one written here (rows or columns added by code that does not
        update this module): the general backends then solve it as before, and ``hpipm`` refuses it.
        """
        base = self._base if self._base is not None else self._build(design_qp)
        self._base = base
        n_rows = design_qp.base_rows.shape[0] + sum(extra.shape[0] for extra in design_qp._extra_rows)
        if not base["layout_known"] or n_rows != design_qp.base_rows.shape[0] + len(design_qp.intersample):
            return None
        rows, stage, state, inputs = (base[key] for key in ("rows", "stage", "state", "input"))
        if design_qp.intersample:
            extra = self._intersample(design_qp, base["nx"])
            first = design_qp.base_rows.shape[0]
            rows = np.concatenate([rows, first + np.arange(extra[0].size)])
            stage = np.concatenate([stage, extra[0]])
            state = np.vstack([state, extra[1]])
            inputs = np.vstack([inputs, extra[2]])
        return StageStructure(
            n_stages=design_qp.n_steps,
            state_matrix=base["A"],
            input_matrix=base["B"],
            initial_state=np.zeros(base["nx"]),
            state_cost=base["Q"],
            input_cost=np.zeros((1, 1)),
            cross_cost=np.zeros((1, base["nx"])),
            state_linear=base["q"],
            input_linear=np.zeros((design_qp.n_steps, 1)),
            variable_index=base["variable_index"],
            initial_rows=base["initial_rows"],
            dynamics_rows=base["dynamics_rows"],
            dynamics_stage=base["dynamics_stage"],
            dynamics_component=base["dynamics_component"],
            constraint_rows=rows,
            constraint_stage=stage,
            constraint_state=state,
            constraint_input=inputs,
        )

    def _build(self, design_qp: DesignQP) -> dict[str, NDArray]:
        model, lifting, tracked = design_qp.model, design_qp.lifting, self.tracked
        system = model.system
        nz = system.n_states
        nx = nz + 1
        n_steps = lifting.n_steps
        state_scale = design_qp.variable_scale[:nz]
        input_scale = float(design_qp.variable_scale[nz])
        inverse = 1.0 / state_scale

        a = np.zeros((nx, nx))
        a[:nz, :nz] = inverse[:, None] * system.state_matrix * state_scale[None, :]
        a[:nz, nz] = inverse * system.input_matrix_start[:, 0] * input_scale
        b = np.zeros((nx, 1))
        b[:nz, 0] = inverse * system.input_matrix_end[:, 0] * input_scale
        b[nz, 0] = 1.0

        outputs = np.hstack([tracked.rows * state_scale[None, :], tracked.feedthrough[:, None] * input_scale])
        weighted = outputs.T * tracked.weights[None, :]
        cost = weighted @ outputs
        cost[nz, nz] += self.regularization / n_steps
        linear = np.zeros((n_steps + 1, nx))
        linear[1:] = -(tracked.reference @ weighted.T)

        # The QP's columns in the stacked stage vector: block s is [z(k_s); u(k_s .. k_s + L_s - 1)], the last
        # block [z(N); u(N)]; u(k) is the last state component of stage k.
        width = nx + 1
        index = np.empty(lifting.n_variables, dtype=np.int64)
        for segment, (node, length) in enumerate(zip(lifting.node_steps, lifting.lengths, strict=True)):
            start = lifting.block_start[segment]
            index[start : start + nz] = node * width + np.arange(nz)
            index[start + nz : start + nz + length] = (node + np.arange(length)) * width + nz
        last = lifting.block_start[-1]
        index[last : last + nx] = n_steps * width + np.arange(nx)

        # Rows in build_qp's order: x(0) fixed, the segment dynamics, the terminal rows, each limit over 1..N.
        n_limits = len(design_qp.design_limits)
        n_equalities = design_qp.base_rows.shape[0] - n_limits * n_steps
        n_segments = lifting.n_segments
        dynamics_rows = nx + np.arange(n_segments * nz)
        dynamics_stage = np.repeat(lifting.node_steps + lifting.lengths - 1, nz)
        dynamics_component = np.tile(np.arange(nz), n_segments)
        terminal = np.arange(nx + n_segments * nz, n_equalities)
        # The rows taken as terminal must touch the last block only, and the columns be the lifting's.
        outside = design_qp.base_rows[terminal][:, :last]
        layout_known = bool(
            outside.nnz == 0
            and design_qp.base_rows.shape[1] == lifting.n_variables
            and n_equalities >= nx + n_segments * nz
        )
        rows = [terminal]
        stages = [np.full(terminal.size, n_steps)]
        states = [design_qp.base_rows[terminal][:, last : last + nx].toarray()]
        for position, (name, limit) in enumerate(design_qp.design_limits.items()):
            row, d = model.row(name)
            coefficients = np.concatenate([row * state_scale, [d * input_scale]]) / limit
            rows.append(n_equalities + position * n_steps + np.arange(n_steps))
            stages.append(np.arange(1, n_steps + 1))
            states.append(np.broadcast_to(coefficients, (n_steps, nx)))
        constraint_rows = np.concatenate(rows)
        return {
            "layout_known": layout_known,
            "nx": nx,
            "A": a,
            "B": b,
            "Q": cost,
            "q": linear,
            "variable_index": index,
            "initial_rows": np.arange(nx),
            "dynamics_rows": dynamics_rows,
            "dynamics_stage": dynamics_stage,
            "dynamics_component": dynamics_component,
            "rows": constraint_rows,
            "stage": np.concatenate(stages),
            "state": np.vstack(states),
            "input": np.zeros((constraint_rows.size, 1)),
        }

    @staticmethod
    def _intersample(design_qp: DesignQP, nx: int) -> tuple[NDArray, NDArray, NDArray]:
        """Each inter-sample row in step k as a row on stage k - 1: (stages, C, D)."""
        nz = nx - 1
        state_scale = design_qp.variable_scale[:nz]
        input_scale = float(design_qp.variable_scale[nz])
        points = design_qp.intersample
        stage = np.empty(len(points), dtype=np.int64)
        state = np.empty((len(points), nx))
        inputs = np.empty((len(points), 1))
        for index, (name, step, fraction) in enumerate(points):
            phi, gamma0, gamma1 = design_qp._fraction(fraction)
            row, d = design_qp.model.row(name)
            limit = design_qp.design_limits[name]
            stage[index] = step - 1
            state[index, :nz] = (row @ phi) * state_scale / limit
            state[index, nz] = (float(row @ (gamma0[:, 0] - gamma1[:, 0])) + d * (1.0 - fraction)) * input_scale / limit
            inputs[index, 0] = (float(row @ gamma1[:, 0]) + d * fraction) * input_scale / limit
        return stage, state, inputs
