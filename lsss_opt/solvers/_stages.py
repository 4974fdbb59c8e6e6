"""The optional stage-wise description of a QP: the same problem as a discrete optimal-control problem.

A structure-exploiting backend (a Riccati-based interior point such as HPIPM)
needs the problem stage by stage; general backends ignore this and see only
P, q, A, l, u. The description is in the QP's own (scaled) variables, so the
backend can solve the stage-wise problem and hand back x and y on the QP's
variables and rows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["StageStructure"]


def _array(value: object, name: str, shape: tuple[int, ...], dtype: type = np.float64) -> NDArray:
    array = np.array(value, dtype=dtype)
    if array.shape != shape:
        raise InputError(f"stages.{name}", f"expected shape {shape}, got {array.shape}")
    if dtype is np.float64 and not np.all(np.isfinite(array)):
        raise InputError(f"stages.{name}", "holds a non-finite entry (nan or inf)")
    array.flags.writeable = False
    return array


@dataclass(frozen=True)
class StageStructure:
    """A :class:`~lsss_opt.solvers.QuadraticProgram` as a linear-quadratic optimal-control problem.

    Stages :math:`k = 0..N`, state :math:`x_k` (nx), input :math:`u_k` (nu, k < N):

    .. math::

        \\min \\sum_{k=0}^{N} \\left(\\tfrac12 x_k^T Q x_k + q_k^T x_k\\right)
        + \\sum_{k=0}^{N-1} \\left(\\tfrac12 u_k^T R u_k + u_k^T S x_k + r_k^T u_k\\right)

        x_{k+1} = A x_k + B u_k, \\qquad x_0 = \\bar x_0, \\qquad
        l_i \\le C_i x_{k_i} + D_i u_{k_i} \\le u_i,

    its objective equal to the QP's at corresponding points. With
    :math:`w = [x_0; u_0; x_1; u_1; \\dots; x_N]` stacked, the QP's variables
    are a selection of it, ``x_qp = w[variable_index]``, and each QP row is one of

    - an *initial row*: ``c * (x_0)_j = c * (x0bar)_j``, one for each component j
      that is a QP variable (a component that is not, such as a copy of an
      earlier input, is fixed with no QP row: ``initial_rows`` -1 there);
    - a *dynamics row*: :math:`c\\,(x_{k+1})_i` minus its expression through the
      dynamics of stages up to k (a multiple-shooting segment); its multiplier
      is that of the stage-k dynamics of component i, over c;
    - a *constraint row* i: :math:`C_i x_{k_i} + D_i u_{k_i}`, bounds the QP row's.

    The scale c of initial and dynamics rows is read from the QP's A, at the
    column of :math:`(x_0)_j` or :math:`(x_{k+1})_i`, which must be a QP variable.

    Parameters
    ----------
    n_stages : int
        N.
    state_matrix, input_matrix : ndarray
        A (nx, nx), B (nx, nu), the same at every stage.
    initial_state : ndarray
        :math:`\\bar x_0` (nx,).
    state_cost, input_cost, cross_cost : ndarray
        Q (nx, nx), R (nu, nu), S (nu, nx), the same at every stage (Q at k < N).
    state_linear, input_linear : ndarray
        :math:`q_k` (N + 1, nx) and :math:`r_k` (N, nu).
    variable_index : ndarray of int
        (n,): position in w of each QP variable.
    initial_rows : ndarray of int
        (nx,): the QP row fixing each component of :math:`x_0`, -1 for none.
    dynamics_rows, dynamics_stage, dynamics_component : ndarray of int
        (m_d,) each: a QP row, its stage k and state component i.
    constraint_rows, constraint_stage : ndarray of int
        (m_c,) each: a QP row and its stage.
    constraint_state, constraint_input : ndarray
        :math:`C_i` (m_c, nx) and :math:`D_i` (m_c, nu).
    terminal_cost : ndarray or None
        :math:`Q_N` (nx, nx); None: Q.
    leading_state_cost, leading_input_cost, leading_cross_cost : ndarray or None
        :math:`Q_k` (m, nx, nx), :math:`R_k` (m, nu, nu), :math:`S_k` (m, nu, nx) of the first
        m < N stages k = 0..m-1, where they differ from Q, R and S (a penalty on a
        difference that needs commands before the start); None (all three): none.
    """

    n_stages: int
    state_matrix: NDArray[np.float64]
    input_matrix: NDArray[np.float64]
    initial_state: NDArray[np.float64]
    state_cost: NDArray[np.float64]
    input_cost: NDArray[np.float64]
    cross_cost: NDArray[np.float64]
    state_linear: NDArray[np.float64]
    input_linear: NDArray[np.float64]
    variable_index: NDArray[np.int64]
    initial_rows: NDArray[np.int64]
    dynamics_rows: NDArray[np.int64]
    dynamics_stage: NDArray[np.int64]
    dynamics_component: NDArray[np.int64]
    constraint_rows: NDArray[np.int64]
    constraint_stage: NDArray[np.int64]
    constraint_state: NDArray[np.float64]
    constraint_input: NDArray[np.float64]
    terminal_cost: NDArray[np.float64] | None = None
    leading_state_cost: NDArray[np.float64] | None = None
    leading_input_cost: NDArray[np.float64] | None = None
    leading_cross_cost: NDArray[np.float64] | None = None

    def __post_init__(self) -> None:
        n = int(self.n_stages)
        if n < 1:
            raise InputError("stages.n_stages", f"expected at least 1 stage, got {self.n_stages}")
        nx, nu = np.shape(self.input_matrix) if np.ndim(self.input_matrix) == 2 else (0, 0)
        if nx == 0 or nu == 0:
            raise InputError(
                "stages.input_matrix", f"expected a (nx, nu) matrix, got shape {np.shape(self.input_matrix)}"
            )
        m_d = np.size(self.dynamics_rows)
        m_c = np.size(self.constraint_rows)
        fields = {
            "state_matrix": ((nx, nx), np.float64),
            "input_matrix": ((nx, nu), np.float64),
            "initial_state": ((nx,), np.float64),
            "state_cost": ((nx, nx), np.float64),
            "input_cost": ((nu, nu), np.float64),
            "cross_cost": ((nu, nx), np.float64),
            "state_linear": ((n + 1, nx), np.float64),
            "input_linear": ((n, nu), np.float64),
            "initial_rows": ((nx,), np.int64),
            "dynamics_rows": ((m_d,), np.int64),
            "dynamics_stage": ((m_d,), np.int64),
            "dynamics_component": ((m_d,), np.int64),
            "constraint_rows": ((m_c,), np.int64),
            "constraint_stage": ((m_c,), np.int64),
            "constraint_state": ((m_c, nx), np.float64),
            "constraint_input": ((m_c, nu), np.float64),
        }
        object.__setattr__(self, "n_stages", n)
        if self.terminal_cost is not None:
            fields["terminal_cost"] = ((nx, nx), np.float64)
        leading = (self.leading_state_cost, self.leading_input_cost, self.leading_cross_cost)
        if any(cost is not None for cost in leading):
            if any(cost is None for cost in leading):
                raise InputError("stages.leading_state_cost", "expected the three leading costs (Q, R, S) or none")
            m = int(np.shape(self.leading_state_cost)[0]) if np.ndim(self.leading_state_cost) == 3 else -1
            if not 0 < m < n:
                raise InputError(
                    "stages.leading_state_cost", f"expected (m, nx, nx) with 0 < m < {n}, got {np.shape(leading[0])}"
                )
            fields["leading_state_cost"] = ((m, nx, nx), np.float64)
            fields["leading_input_cost"] = ((m, nu, nu), np.float64)
            fields["leading_cross_cost"] = ((m, nu, nx), np.float64)
        for name, (shape, dtype) in fields.items():
            object.__setattr__(self, name, _array(getattr(self, name), name, shape, dtype))
        if np.any(self.initial_rows < -1):
            raise InputError("stages.initial_rows", "expected QP rows, or -1 for a component with none")
        index = np.array(self.variable_index, dtype=np.int64).reshape(-1)
        index.flags.writeable = False
        object.__setattr__(self, "variable_index", index)
        if index.size and (index.min() < 0 or index.max() >= self.n_stacked):
            raise InputError("stages.variable_index", f"expected positions in 0..{self.n_stacked - 1}")
        if m_d and (self.dynamics_stage.min() < 0 or self.dynamics_stage.max() >= n):
            raise InputError("stages.dynamics_stage", f"expected stages in 0..{n - 1}")
        if m_d and (self.dynamics_component.min() < 0 or self.dynamics_component.max() >= nx):
            raise InputError("stages.dynamics_component", f"expected components in 0..{nx - 1}")
        if m_c and (self.constraint_stage.min() < 0 or self.constraint_stage.max() > n):
            raise InputError("stages.constraint_stage", f"expected stages in 0..{n}")
        if m_c and np.any(self.constraint_input[self.constraint_stage == n] != 0):
            raise InputError("stages.constraint_input", f"is non-zero at the last stage {n}, which has no input")

    @property
    def final_cost(self) -> NDArray[np.float64]:
        """:math:`Q_N`."""
        return self.state_cost if self.terminal_cost is None else self.terminal_cost

    @property
    def n_leading(self) -> int:
        """m: the first stages with their own costs (0: none)."""
        return 0 if self.leading_state_cost is None else int(self.leading_state_cost.shape[0])

    def objective(self, states: NDArray[np.float64], inputs: NDArray[np.float64]) -> float:
        """The stage-wise objective at states :math:`x_{0..N}` (N + 1, nx) and inputs :math:`u_{0..N-1}` (N, nu)."""
        m = self.n_leading
        body, before = states[m:-1], inputs[m:]
        total = (
            0.5 * np.sum((body @ self.state_cost) * body)
            + 0.5 * float(states[-1] @ self.final_cost @ states[-1])
            + 0.5 * np.sum((before @ self.input_cost) * before)
            + np.sum((before @ self.cross_cost) * body)
            + np.sum(self.state_linear * states)
            + np.sum(self.input_linear * inputs)
        )
        if m:
            first, first_inputs = states[:m], inputs[:m]
            total += (
                0.5 * np.einsum("ki,kij,kj->", first, self.leading_state_cost, first)
                + 0.5 * np.einsum("ki,kij,kj->", first_inputs, self.leading_input_cost, first_inputs)
                + np.einsum("ki,kij,kj->", first_inputs, self.leading_cross_cost, first)
            )
        return float(total)

    def trajectory(self, inputs: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States :math:`x_{0..N}` (N + 1, nx) from :math:`\\bar x_0` and inputs (N, nu), and the stacked w."""
        n, nx, nu = self.n_stages, self.n_states, self.n_inputs
        states = np.empty((n + 1, nx))
        states[0] = self.initial_state
        for k in range(n):
            states[k + 1] = self.state_matrix @ states[k] + self.input_matrix @ inputs[k]
        stacked = np.empty(self.n_stacked)
        width = nx + nu
        positions = np.arange(n + 1)[:, None] * width
        stacked[(positions + np.arange(nx)[None, :]).ravel()] = states.ravel()
        stacked[(positions[:n] + nx + np.arange(nu)[None, :]).ravel()] = np.asarray(inputs).ravel()
        return states, stacked

    @property
    def n_states(self) -> int:
        """nx."""
        return int(self.state_matrix.shape[0])

    @property
    def n_inputs(self) -> int:
        """nu."""
        return int(self.input_matrix.shape[1])

    @property
    def n_stacked(self) -> int:
        """Length of w: (N + 1) nx + N nu."""
        return (self.n_stages + 1) * self.n_states + self.n_stages * self.n_inputs

    def state_position(self, stage: NDArray[np.int64] | int) -> NDArray[np.int64] | int:
        """Position in w of :math:`(x_k)_0`."""
        return stage * (self.n_states + self.n_inputs)

    def check_rows(self, n_variables: int, n_rows: int) -> None:
        """Check that the description covers a QP of this size: every variable, every row exactly once.

        Raises
        ------
        InputError
            Naming ``qp.stages`` for a size that does not match or a row covered twice or not at all.
        """
        if self.variable_index.size != n_variables:
            raise InputError("qp.stages", f"maps {self.variable_index.size} variables, the QP has {n_variables}")
        rows = np.concatenate([self.initial_rows[self.initial_rows >= 0], self.dynamics_rows, self.constraint_rows])
        if rows.size and (rows.min() < 0 or rows.max() >= n_rows):
            raise InputError("qp.stages", f"names rows outside 0..{n_rows - 1}")
        count = np.bincount(rows, minlength=n_rows)
        if np.any(count != 1):
            bad = np.flatnonzero(count != 1)
            raise InputError(
                "qp.stages", f"covers {bad.size} of the QP's {n_rows} rows not exactly once (e.g. row {bad[0]})"
            )
