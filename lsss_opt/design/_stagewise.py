"""The design QP written stage-wise, for structure-exploiting backends (``hpipm``).

The lifted QP (:mod:`._qp`) keeps node states and every input as variables and
the in-segment states as exact maps of them. The same problem as a discrete
optimal-control problem has, at each step k = 0..N, the state and input

.. math::

    x_k = [\\hat z_k;\\ \\hat u_{k-1};\\ \\hat u_k], \\qquad v_k = \\hat u_{k+1},

(the scaled model states, the previous command and the command; the input is
the next command; :math:`\\hat u_{-1} = 0`), so that the first-order-hold dynamics
:math:`z_{k+1} = \\Phi z_k + B_0 u_k + B_1 u_{k+1}` become :math:`x_{k+1} = A x_k + B v_k` with

.. math::

    A = \\begin{bmatrix} S^{-1} \\Phi S & 0 & S^{-1} B_0 s_u \\\\ 0 & 0 & 1 \\\\ 0 & 0 & 0 \\end{bmatrix},\\qquad
    B = \\begin{bmatrix} S^{-1} B_1 s_u \\\\ 0 \\\\ 1 \\end{bmatrix},

:math:`S` the state scales and :math:`s_u` the input scale of the lifted QP. The
previous command is carried only when the QP penalises a second difference
(``smoothing``, or an iteration's ``change_smoothing``); without either :math:`x_k = [\\hat z_k; \\hat u_k]`.

Each tracked output is a row of :math:`M = [C_t S,\\ D_t s_u]` on :math:`x_k`, so
the stage cost is :math:`\\tfrac12 x_k^T M^T W M x_k - (W r_k)^T M x_k`, plus the
regularisation on :math:`\\hat u_k`, plus the smoothing term
:math:`\\tfrac{w}{2} (v_k - 2 \\hat u_k + \\hat u_{k-1})^2` (in Q, S and R); at the last
stage the command is held (:math:`\\hat u_{N+1} = \\hat u_N`), so its term is
:math:`\\tfrac{w}{2} (\\hat u_{N-1} - \\hat u_N)^2`, in :math:`Q_N`.

An iteration's QP (:func:`._qp.build_qp` with ``change_penalty``, ``change_smoothing``
and ``roughness``) adds, on :math:`\\delta_k = \\hat u_k - \\hat u_{old,k}`,
:math:`\\tfrac{\\rho}{2N} \\delta_k^2` at every stage,
:math:`\\tfrac{\\rho_2}{2N} (\\delta_{k-1} - 2 \\delta_k + \\delta_{k+1})^2` at k = 1..N-1 and
:math:`\\tfrac{\\rho_4}{2N} (\\Delta^4 \\hat u_{k-3})^2` on :math:`\\hat u_{k-3..k+1}` at k = 3..N-1:
their quadratic parts in Q, S and R, their terms in :math:`\\hat u_{old}` as the linear
coefficient of :math:`\\hat u_k` in :math:`q_k` (one QP variable, one stage). The fourth
difference needs :math:`\\hat u_{k-3..k-1}` in the state,
:math:`x_k = [\\hat z_k; \\hat u_{k-3}; \\hat u_{k-2}; \\hat u_{k-1}; \\hat u_k]` (A shifts them one lag
a stage); the first stages, whose differences would reach before the start, have
their own costs (``leading_*`` of the structure), so nothing the QP lacks is added.

Rows: a limit at step k = 1..N is a row on :math:`x_k`, an inter-sample point in
step k a row on :math:`x_{k-1}` and :math:`v_{k-1}`, a rate bound
:math:`\\hat u_k - \\hat u_{k-1}` a row on :math:`x_{k-1}` and :math:`v_{k-1}`; the
terminal rows, the post-roll limit rows and the post-roll inter-sample rows act
on the last block :math:`[\\hat z_N; \\hat u_N]` only and are rows on :math:`x_N`, read
from the QP's own matrix. The QP's own variables are a selection of the stacked
stage variables, so a backend can solve this form and give back x and y on the
QP's columns and rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..solvers import StageStructure

if TYPE_CHECKING:
    from ._objective import TrackedOutputs

#: A :class:`~._qp.DesignQP` (not imported: :mod:`._qp` builds this module's :class:`StageForm`, so an
#: import back would be a loop); what is read of it is its layout, scales, rows and inter-sample points.
DesignQP = Any

__all__ = ["StageForm"]


@dataclass
class StageForm:
    """What the stage-wise form needs beyond the :class:`~._qp.DesignQP`: the objective's terms.

    Parameters
    ----------
    tracked
        The objective's terms, as given to ``build_qp`` (with the perfect-actuation
        model's stroke-acceleration term, if any).
    regularization
        :math:`\\varepsilon` of the input penalty :math:`\\frac{\\varepsilon}{N} \\sum_k \\hat u_k^2`.
    smoothing
        :math:`w` of the penalty :math:`\\tfrac{w}{2} \\sum_{k=0}^{N} (\\hat u_{k+1} - 2 \\hat u_k + \\hat u_{k-1})^2`
        on the scaled inputs (0: none); with several commands an array, one a command.
    rate_rows
        Whether the QP has the N rows bounding :math:`\\hat u_k - \\hat u_{k-1}` after its limit rows.
    change_weights
        :math:`(\\rho, \\rho_2, \\rho_4) / N` of an iteration's penalties on the scaled inputs:
        :math:`\\tfrac{\\rho}{2N} \\sum_{k=0}^{N} \\hat u_k^2`,
        :math:`\\tfrac{\\rho_2}{2N} \\sum_{k=0}^{N-2} (\\Delta^2 \\hat u_k)^2` and
        :math:`\\tfrac{\\rho_4}{2N} \\sum_{k=0}^{N-4} (\\Delta^4 \\hat u_k)^2` (forward differences,
        none reaching before the start or past the end); their terms in the previous
        command are in ``change_linear``.
    change_linear
        (N + 1, nu): the QP's linear coefficient of each :math:`\\hat u_k` from those penalties
        (:math:`-M \\hat u_{old}`); None: none.
    """

    tracked: TrackedOutputs
    regularization: float
    smoothing: float | NDArray[np.float64] = 0.0
    rate_rows: bool = False
    change_weights: tuple[float, float, float] = (0.0, 0.0, 0.0)
    change_linear: NDArray[np.float64] | None = None
    _base: dict[str, Any] | None = field(default=None, repr=False)

    def structure(self, design_qp: DesignQP) -> StageStructure | None:
        """The stage-wise description of ``design_qp.program()``, inter-sample rows included.

        None where the QP's layout is not the one written here (rows or columns added by code that does not
        update this module): the general backends then solve it as before, and ``hpipm`` refuses it.
        """
        base = self._base
        if base is None or base["rows_of"] is not design_qp.base_rows:  # built once for these base rows
            base = self._base = self._build(design_qp)
        n_rows = design_qp.base_rows.shape[0] + sum(extra.shape[0] for extra in design_qp._extra_rows)
        if not base["layout_known"] or n_rows != design_qp.base_rows.shape[0] + len(design_qp.intersample):
            return None
        rows, stage, state, inputs = (base[key] for key in ("rows", "stage", "state", "input"))
        leading, nx = base["leading"], int(base["nx"])
        if design_qp.intersample:
            extra = self._intersample(design_qp, base)
            if extra is None:
                return None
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
            input_cost=base["R"],
            cross_cost=base["S"],
            state_linear=base["q"],
            input_linear=np.zeros((design_qp.n_steps, base["nu"])),
            variable_index=base["variable_index"],
            initial_rows=base["initial_rows"],
            dynamics_rows=base["dynamics_rows"],
            dynamics_stage=base["dynamics_stage"],
            dynamics_component=base["dynamics_component"],
            constraint_rows=rows,
            constraint_stage=stage,
            constraint_state=state,
            constraint_input=inputs,
            terminal_cost=base["QN"],
            leading_state_cost=np.array([cost[:nx, :nx] for cost in leading]) if leading else None,
            leading_input_cost=np.array([cost[nx:, nx:] for cost in leading]) if leading else None,
            leading_cross_cost=np.array([cost[nx:, :nx] for cost in leading]) if leading else None,
        )

    def _build(self, design_qp: DesignQP) -> dict[str, Any]:
        model, lifting, tracked = design_qp.model, design_qp.lifting, self.tracked
        system = model.system
        nz, nu = system.n_states, system.n_inputs
        weights = np.broadcast_to(np.asarray(self.smoothing, dtype=float), (nu,))
        step_weight, smooth_weight, rough_weight = (float(value) for value in self.change_weights)
        # Commands carried in the state before u_k: u_{k-3..k-1} for a fourth difference, u_{k-1} for a second.
        history = 3 if rough_weight > 0 else 1 if (np.any(weights > 0) or smooth_weight > 0) else 0
        nx = nz + nu * (1 + history)
        u_cols = np.arange(nx - nu, nx)  # the commands' components; u_{k-l} at nz + (history - l) nu + j
        u_of = int(u_cols[0])
        n_steps = lifting.n_steps
        state_scale = design_qp.variable_scale[:nz]
        input_scales = design_qp.variable_scale[lifting.input_columns(0)]
        inverse = 1.0 / state_scale
        model_part = np.r_[np.arange(nz), u_cols]  # the components [z_k; u_k]

        a = np.zeros((nx, nx))
        a[:nz, :nz] = inverse[:, None] * system.state_matrix * state_scale[None, :]
        a[:nz, u_cols] = inverse[:, None] * system.input_matrix_start * input_scales[None, :]
        for position in range(nz, nx - nu):  # each carried command moves one lag back
            a[position, position + nu] = 1.0
        b = np.zeros((nx, nu))
        b[:nz] = inverse[:, None] * system.input_matrix_end * input_scales[None, :]
        b[u_cols, np.arange(nu)] = 1.0

        def at(lag: int, j: int) -> int:
            """Position of u_{k-lag} (command j) in [x_k; v_k]; lag -1 is the input v_k = u_{k+1}."""
            return nx + j if lag < 0 else int(u_cols[j]) - lag * nu

        def difference(lags: tuple[int, ...], coefficients: tuple[float, ...], j: int) -> NDArray[np.float64]:
            row = np.zeros(nx + nu)
            for lag, coefficient in zip(lags, coefficients, strict=True):
                row[at(lag, j)] += coefficient
            return row

        outputs = np.zeros((tracked.rows.shape[0], nx))
        outputs[:, :nz] = tracked.rows * state_scale[None, :]
        outputs[:, u_cols] = np.reshape(tracked.feedthrough, (-1, nu)) * input_scales[None, :]
        weighted = outputs.T * tracked.weights[None, :]
        # The stage cost 1/2 [x; v]' H [x; v]: what every stage k < N has, and what it adds once k reaches the
        # first stage of a difference that starts at u_0 (a second difference of the change at k = 1, a fourth
        # difference at k = 3; before that the carried commands are the zeros before the start, not the QP's).
        common = np.zeros((nx + nu, nx + nu))
        common[:nx, :nx] = weighted @ outputs
        common[u_cols, u_cols] += self.regularization / n_steps + step_weight
        second_change = np.zeros_like(common)
        fourth = np.zeros_like(common)
        final = common[:nx, :nx].copy()
        for j in range(nu):
            # w/2 (v_k - 2 u_k + u_{k-1})^2 at k < N; w/2 (u_{N-1} - u_N)^2 at N (u_{N+1} = u_N); one a command.
            if weights[j] > 0:
                second = difference((1, 0, -1), (1.0, -2.0, 1.0), j)
                common += weights[j] * np.outer(second, second)
                held = difference((1, 0), (1.0, -1.0), j)[:nx]
                final += weights[j] * np.outer(held, held)
            if smooth_weight > 0:
                second = difference((1, 0, -1), (1.0, -2.0, 1.0), j)
                second_change += smooth_weight * np.outer(second, second)
            if rough_weight > 0:
                fourth_row = difference((3, 2, 1, 0, -1), (1.0, -4.0, 6.0, -4.0, 1.0), j)
                fourth += rough_weight * np.outer(fourth_row, fourth_row)

        def stage_cost(k: int) -> NDArray[np.float64]:
            return common + second_change * (1 <= k < n_steps) + fourth * (3 <= k < n_steps)

        body = stage_cost(n_steps - 1)  # stages m..N-1
        n_leading = min(3 if rough_weight > 0 else 1 if smooth_weight > 0 else 0, n_steps - 1)
        leading = [stage_cost(k) for k in range(n_leading)]
        linear = np.zeros((n_steps + 1, nx))
        linear[1:] = -(tracked.reference @ weighted.T)
        if self.change_linear is not None:
            linear[:, u_cols] += self.change_linear

        # The QP's columns in the stacked stage vector: block s is [z(k_s); u(k_s .. k_s + L_s - 1)], the last
        # block [z(N); u(N)]; u(k) is the command components of stage k.
        width = nx + nu
        index = np.empty(lifting.n_variables, dtype=np.int64)
        for segment, (node, length) in enumerate(zip(lifting.node_steps, lifting.lengths, strict=True)):
            start = lifting.block_start[segment]
            index[start : start + nz] = node * width + np.arange(nz)
            steps = (node + np.arange(length))[:, None] * width + u_cols[None, :]
            index[start + nz : start + nz + nu * length] = steps.ravel()
        last = lifting.block_start[-1]
        index[last : last + nz + nu] = n_steps * width + model_part

        rows, stages, states, inputs, layout_known = self._rows(design_qp, nx, u_cols, model_part)
        n_segments = lifting.n_segments
        dynamics_rows = nz + nu + np.arange(n_segments * nz)
        dynamics_stage = np.repeat(lifting.node_steps + lifting.lengths - 1, nz)
        dynamics_component = np.tile(np.arange(nz), n_segments)
        constraint_rows = np.concatenate(rows)
        initial_rows = np.full(nx, -1, dtype=np.int64)
        initial_rows[model_part] = np.arange(nz + nu)
        return {
            "rows_of": design_qp.base_rows,
            "layout_known": bool(layout_known),
            "nx": nx,
            "nu": nu,
            "u_of": u_of,
            "u_cols": u_cols,
            "model_part": model_part,
            "A": a,
            "B": b,
            "Q": body[:nx, :nx],
            "QN": final,
            "R": body[nx:, nx:],
            "S": body[nx:, :nx],
            "leading": leading,
            "q": linear,
            "variable_index": index,
            "initial_rows": initial_rows,
            "dynamics_rows": dynamics_rows,
            "dynamics_stage": dynamics_stage,
            "dynamics_component": dynamics_component,
            "rows": constraint_rows,
            "stage": np.concatenate(stages),
            "state": np.vstack(states),
            "input": np.vstack(inputs),
        }

    def _rows(
        self, design_qp: DesignQP, nx: int, u_cols: NDArray[np.int64], model_part: NDArray[np.int64]
    ) -> tuple[list, list, list, list, bool]:
        """The QP's inequality and terminal rows as stage rows: (QP rows, stages, state coefficients,
        input coefficients, whether the QP's rows are laid out as expected)."""
        model, lifting = design_qp.model, design_qp.lifting
        nz, nu = model.system.n_states, model.system.n_inputs
        n_steps = lifting.n_steps
        state_scale = design_qp.variable_scale[:nz]
        input_scales = design_qp.variable_scale[lifting.input_columns(0)]
        last = lifting.block_start[-1]
        # Rows in build_qp's order: x(0) fixed, the segment dynamics, the terminal rows, each limit over 1..N
        # then over the post-roll N+1..N+P, then the rate rows.
        matrix = sp.csr_array(design_qp.base_rows)
        n_limits = len(design_qp.design_limits)
        n_post = design_qp.post_steps
        n_rate = n_steps * nu if self.rate_rows else 0
        n_equalities = matrix.shape[0] - n_limits * (n_steps + n_post) - n_rate
        n_segments = lifting.n_segments
        terminal = np.arange(nz + nu + n_segments * nz, max(n_equalities, nz + nu + n_segments * nz))
        layout_known = matrix.shape[1] == lifting.n_variables and n_equalities >= nz + nu + n_segments * nz
        rows, stages, states = [terminal], [np.full(terminal.size, n_steps)], []
        known, terminal_states = self._on_last_block(matrix, terminal, last, nz, nx, model_part)
        layout_known &= known
        states.append(terminal_states)
        first = n_equalities
        for name in design_qp.design_limits:
            row, d = model.rows(name)
            divisor = design_qp.limit_scales.get(name, design_qp.design_limits[name])
            coefficients = np.zeros(nx)
            coefficients[:nz] = row * state_scale / divisor
            coefficients[u_cols] = d * input_scales / divisor
            rows.append(first + np.arange(n_steps))
            stages.append(np.arange(1, n_steps + 1))
            states.append(np.broadcast_to(coefficients, (n_steps, nx)))
            first += n_steps
            post = first + np.arange(n_post)
            known, post_states = self._on_last_block(matrix, post, last, nz, nx, model_part)
            layout_known &= known
            rows.append(post)
            stages.append(np.full(n_post, n_steps))
            states.append(post_states)
            first += n_post
        inputs = [np.zeros((sum(r.size for r in rows), nu))]
        all_columns = lifting.input_matrix()
        for j in range(nu if n_rate else 0):
            # u_k - u_{k-1} (k = 1..N) on stage k - 1: u_{k-1} is its command, u_k its input; N rows a command.
            rate = first + j * n_steps + np.arange(n_steps)
            columns = all_columns[:, j]
            block = matrix[rate]
            current = np.asarray(block[np.arange(n_steps), columns[1:]]).ravel()
            before = np.asarray(block[np.arange(n_steps), columns[:-1]]).ravel()
            layout_known &= bool(block.nnz == np.count_nonzero(current) + np.count_nonzero(before))
            rate_states = np.zeros((n_steps, nx))
            rate_states[:, u_cols[j]] = before
            rate_inputs = np.zeros((n_steps, nu))
            rate_inputs[:, j] = current
            rows.append(rate)
            stages.append(np.arange(n_steps))
            states.append(rate_states)
            inputs.append(rate_inputs)
        return rows, stages, states, inputs, bool(layout_known)

    @staticmethod
    def _on_last_block(
        matrix: sp.csr_array, rows: NDArray[np.int64], last: int, nz: int, nx: int, model_part: NDArray[np.int64]
    ) -> tuple[bool, NDArray[np.float64]]:
        """QP rows that act on the last block [z_N; u_N] only, as rows on x_N: (whether they do, C)."""
        block = matrix[rows]
        states = np.zeros((rows.size, nx))
        if not rows.size:
            return True, states
        width = model_part.size  # nz + nu
        inside = block[:, last : last + width]
        states[:, model_part] = inside.toarray()
        return bool(inside.nnz == block.nnz and block.shape[1] == last + width), states

    def _intersample(self, design_qp: DesignQP, base: dict[str, NDArray]) -> tuple[NDArray, NDArray, NDArray] | None:
        """Each inter-sample row in step k as a row on stage k - 1 (k <= N) or on stage N: (stages, C, D)."""
        nx, nu, u_cols = int(base["nx"]), int(base["nu"]), np.asarray(base["u_cols"])
        nz = design_qp.model.system.n_states
        n_steps = design_qp.n_steps
        state_scale = design_qp.variable_scale[:nz]
        input_scales = design_qp.variable_scale[design_qp.lifting.input_columns(0)]
        points = design_qp.intersample
        stage = np.empty(len(points), dtype=np.int64)
        state = np.zeros((len(points), nx))
        inputs = np.zeros((len(points), nu))
        post = [index for index, (_, step, _) in enumerate(points) if step > n_steps]
        for index, (name, step, fraction) in enumerate(points):
            if step > n_steps:
                continue
            phi, gamma0, gamma1 = design_qp._fraction(fraction)
            row, d = design_qp.model.rows(name)
            divisor = design_qp.limit_scales.get(name, design_qp.design_limits[name])
            stage[index] = step - 1
            state[index, :nz] = (row @ phi) * state_scale / divisor
            if nu == 1:  # as the one-input form always did
                on_start = float(row @ (gamma0[:, 0] - gamma1[:, 0])) + float(d[0]) * (1.0 - fraction)
                state[index, u_cols[0]] = on_start * float(input_scales[0])
                state[index, u_cols[0]] /= divisor
                inputs[index, 0] = (
                    (float(row @ gamma1[:, 0]) + float(d[0]) * fraction) * float(input_scales[0]) / divisor
                )
            else:
                state[index, u_cols] = (row @ (gamma0 - gamma1) + d * (1.0 - fraction)) * input_scales / divisor
                inputs[index] = (row @ gamma1 + d * fraction) * input_scales / divisor
        if post:
            # In the post-roll both ends of the step are maps of [z_N; u_N]: read the rows from the QP.
            extra = sp.vstack(design_qp._extra_rows, format="csr")
            last = design_qp.lifting.block_start[-1]
            known, on_last = self._on_last_block(extra, np.array(post), last, nz, nx, np.asarray(base["model_part"]))
            if not known:
                return None
            stage[post] = n_steps
            state[post] = on_last
        return stage, state, inputs
