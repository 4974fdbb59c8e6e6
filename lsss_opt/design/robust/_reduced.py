"""The robust mean-objective QP solved in the command alone: the scenarios' states eliminated.

The stacked QP (:class:`~._stacked.StackedQP`) couples every scenario's states through the
shared command at every step, so a sparse factorisation of it carries all S scenarios'
states across each time boundary (about 1.3 s an interior-point iteration for 8 scenarios
of the paper's example). Yet given the command :math:`\\hat u`, each scenario's states are
fixed by its own dynamics rows :math:`E_s z^{(s)} + G_s \\hat u = 0` (at rest at the start,
then the node dynamics: :attr:`~._qp.DesignQP.defining_rows`), so the QP is one in
:math:`\\hat u` alone:

.. math::

    \\min_{\\hat u}\\; \\tfrac12 \\hat u^T H \\hat u + g^T \\hat u
    \\quad\\text{s.t.}\\quad l \\le C \\hat u \\le u, \\qquad
    C = A_u - A_z E^{-1} G,

with every other row of the stacked QP (limits at the samples, over the post-roll and
between samples; the shakers at rest at the end; the rate bound) as a row of :math:`C`.
The mean objective's Hessian is a sum of Toeplitz Gram matrices: with the impulse
response :math:`h_t[m]` of each tracked output (:math:`h_t[0] = c_t B_1 + d_t`,
:math:`h_t[m] = c_t A^{m-1} (A B_1 + B_0)`, the first-order hold of :mod:`lsss_opt.discretize`),

.. math::

    H_{ij} = \\sum_s w_s \\sum_t \\omega_t \\sum_{m=0}^{N - \\max(i, j)} h_t[m]\\, h_t[m + |i - j|]
    + R_{ij},

O(N^2) a term, and :math:`R` the command's own penalty (:func:`~._qp.command_penalty`).
:math:`H` is dense (N + 1 = 3,619 for the paper's example) and factored once
(:math:`H = L L^T`). The limit rows are met by constraint generation: the working set
starts with the equalities; each round solves the QP on it through its dual,
:math:`\\min_{\\lambda} \\tfrac12 \\lambda^T M M^T \\lambda + (M f + b)^T \\lambda`,
:math:`\\lambda_I \\ge 0`, :math:`M = C_W L^{-T}`, :math:`f = L^{-1} g` (a small dense
interior point, :func:`_dual_qp`), then adds the rows the command violates (the peaks of
each row block), until none does.

The point is not taken on trust: it is lifted back to the stacked QP's variables (every
scenario's states from its own dynamics), the dynamics rows' multipliers come from the
adjoint :math:`E_s^T \\mu_s = -(\\nabla_z f + A_z^T y)`, and our residuals
(:meth:`~lsss_opt.solvers.SolverResult.residuals`) check primal feasibility and stationarity
of the stacked QP itself. Anything this
module cannot handle (a Hessian that is not positive definite, a working set that
does not settle) returns None and the stacked QP goes to the solver
chain as before.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import scipy.linalg as sl
import scipy.sparse as sp
import scipy.sparse.linalg as spl
from numpy.typing import NDArray

from ...solvers import QuadraticProgram, SolverResult, Status
from .._qp import command_penalty

if TYPE_CHECKING:
    from ._stacked import StackedQP

__all__ = ["ReducedQP"]

NAME = "reduced"
#: A row is added when the command exceeds it by more than this (scaled rows: 1 is the design limit).
ADD_TOLERANCE = 1e-9
#: Rows added a round at most (the largest peaks first).
ROWS_A_ROUND = 600
#: Rounds of constraint generation before giving up.
MAX_ROUNDS = 40


class ReducedQP:
    """The stacked mean-objective QP written in the command alone (see the module docstring).

    Parameters
    ----------
    stacked
        The scenarios' QPs (one command or several, one a shaker).

    Raises
    ------
    ValueError
        Where the stacked QP is not of the form this module reduces (iteration penalties,
        a command's scale changing along it, the defining rows not square in a scenario's states).
    """

    def __init__(self, stacked: StackedQP) -> None:
        self.stacked = stacked
        self.n_inputs = stacked.n_inputs
        self._hessian, self._linear = _objective(stacked)
        self._factors: list[tuple[NDArray[np.int64], spl.SuperLU, sp.csr_array]] | None = None
        self._cholesky: tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]] | None = None
        self._whitened: dict[tuple[int, int], NDArray[np.float64]] = {}
        #: The limit rows the last solve held, (scenario, row) -> side: the next round starts from them.
        self.working: dict[tuple[int, int], int] = {}

    # ----------------------------------------------------------------- elimination
    def prepare(self, program: QuadraticProgram, row_maps: list[NDArray[np.int64]]) -> None:
        """Factor each scenario's defining rows of ``program`` (the stacked QP as it stands)."""
        self.program = program
        self.matrix = sp.csr_array(program.A)
        n_rows = program.A.shape[0]
        self.owner = np.full(n_rows, -1, dtype=np.int64)
        defining = np.zeros(n_rows, dtype=bool)
        factors = []
        self.part_row = np.full(n_rows, -1, dtype=np.int64)
        self.row_of: dict[tuple[int, int], int] = {}
        for index, (part, row_map) in enumerate(zip(self.stacked.parts, row_maps, strict=True)):
            kept = row_map >= 0
            self.owner[row_map[kept]] = index
            self.part_row[row_map[kept]] = np.flatnonzero(kept)
            own_rows = np.flatnonzero(kept).tolist()
            self.row_of.update({(index, p): r for p, r in zip(own_rows, row_map[kept].tolist(), strict=True)})
            rows = row_map[part.defining_rows]
            own = self.stacked.own_columns[index]
            if np.any(rows < 0) or rows.size != own.size:
                raise ValueError(f"scenario {index}: {rows.size} defining rows for {own.size} states")
            defining[rows] = True
            block = sp.csr_array(self.matrix[rows])
            on_states = sp.csc_array(block[:, own])
            on_inputs = sp.csr_array(block[:, : self.n_inputs])
            factors.append((own, spl.splu(on_states), on_inputs))
        self._factors = factors
        self.defining = defining

    def lift(self, command: NDArray[np.float64]) -> NDArray[np.float64]:
        """The stacked QP's variables for the scaled command :math:`\\hat u` (N + 1,)."""
        assert self._factors is not None
        x = np.zeros(self.program.A.shape[1])
        x[: self.n_inputs] = command
        for own, lu, on_inputs in self._factors:
            x[own] = -lu.solve(on_inputs @ command)
        return x

    def command_rows(self, rows: NDArray[np.int64]) -> NDArray[np.float64]:
        """Rows of the stacked QP as rows on the command: :math:`A_u - A_z E^{-1} G` (len(rows), N + 1)."""
        assert self._factors is not None
        block = sp.csr_array(self.matrix[rows])
        dense = block[:, : self.n_inputs].toarray()
        owners = self.owner[rows]
        for index, (own, lu, on_inputs) in enumerate(self._factors):
            mine = np.flatnonzero(owners == index)
            if not mine.size:
                continue
            on_states = sp.csr_array(block[mine][:, own])
            if on_states.nnz == 0:
                continue
            adjoint = lu.solve(np.asarray(on_states.T.toarray()), trans="T")  # E^{-T} A_z^T
            dense[mine] -= (on_inputs.T @ adjoint).T
        return dense

    def multipliers(self, x: NDArray[np.float64], y: NDArray[np.float64]) -> NDArray[np.float64]:
        """``y`` with the defining rows' multipliers from the adjoint equations (stationarity
        in every scenario's states)."""
        assert self._factors is not None
        program = self.program
        gradient = program.gradient(x)
        y = y.copy()
        y[self.defining] = 0.0
        residual = gradient + self.matrix.T @ y
        for index, (own, lu, _) in enumerate(self._factors):
            rows = np.flatnonzero(self.defining & (self.owner == index))
            y[rows] = lu.solve(-residual[own], trans="T")
        return y

    # ----------------------------------------------------------------- the solve
    def key(self, row: int) -> tuple[int, int]:
        """A stacked row as (scenario, its row in the scenario's QP): stable as rows are added."""
        return int(self.owner[row]), int(self.part_row[row])

    def solve(
        self, say: Callable[[str], None], working: dict[tuple[int, int], int] | None = None
    ) -> tuple[SolverResult, dict[tuple[int, int], int]] | None:
        """Constraint generation on the command (see the module docstring); None where it cannot.

        ``working``: limit rows to hold from the start, (scenario, row) -> side (+1 the upper
        bound, -1 the lower), as an earlier solve returned them.
        """
        start = time.perf_counter()
        program = self.program
        lower, upper = program.l, program.u
        candidate = ~self.defining
        equality = candidate & (lower == upper)
        # Inputs a single-column equality fixes at zero (at rest at the start and the end).
        indptr, indices = self.matrix.indptr, self.matrix.indices
        fixed_rows = np.flatnonzero(equality & (np.diff(indptr) == 1) & (lower == 0.0))
        fixed_rows = fixed_rows[indices[indptr[fixed_rows]] < self.n_inputs]
        fixed_columns = indices[indptr[fixed_rows]]
        fixed = np.zeros(self.n_inputs, dtype=bool)
        fixed[fixed_columns] = True
        free = np.flatnonzero(~fixed)
        equality[fixed_rows] = False
        inequality = candidate & (lower < upper)
        if self._cholesky is None or not np.array_equal(self._cholesky[0], free):
            try:
                factor = np.linalg.cholesky(self._hessian[np.ix_(free, free)])
            except np.linalg.LinAlgError:
                say("  the reduced robust QP's Hessian is not positive definite: the stacked QP is solved instead")
                return None
            self._cholesky = (free, factor, sl.solve_triangular(factor, self._linear[free], lower=True))
            self._whitened = {}
        _, factor, f = self._cholesky
        equality_rows = np.flatnonzero(equality)
        rows_cache = self._whitened
        earlier = {self.row_of.get(key): side for key, side in (working or {}).items()}
        # stacked row -> side (+1 upper, -1 lower): the earlier solve's rows that are still limits
        working = {row: side for row, side in earlier.items() if row is not None and inequality[row]}

        def whitened(rows: list[int]) -> NDArray[np.float64]:
            missing = [row for row in rows if self.key(row) not in rows_cache]
            if missing:
                dense = self.command_rows(np.array(missing, dtype=np.int64))[:, free]
                solved = sl.solve_triangular(factor, dense.T, lower=True).T
                for row, values in zip(missing, solved, strict=True):
                    rows_cache[self.key(row)] = values
            return np.array([rows_cache[self.key(row)] for row in rows]).reshape(len(rows), free.size)

        iterations = 0
        command = np.zeros(self.n_inputs)
        lam = np.zeros(0)
        order: list[int] = []
        m_signed = np.zeros((0, free.size))
        kernel = np.zeros((0, 0))
        for round_number in range(1, MAX_ROUNDS + 1):
            order = [*equality_rows.tolist(), *working]
            sides = np.array([1.0] * equality_rows.size + [working[row] for row in order[equality_rows.size :]])
            bounds = np.where(sides > 0, upper[order], -lower[order]) if order else np.zeros(0)
            held = m_signed.shape[0]  # rows are only appended: the Gram matrix grows by a border
            new = whitened(order[held:]) * sides[held:, None]
            border = m_signed @ new.T
            kernel = np.block([[kernel, border], [border.T, new @ new.T]])
            m_signed = np.vstack([m_signed, new])
            lam, count = _dual_qp(kernel, m_signed @ f + bounds, equality_rows.size)
            iterations += count
            v = -(f + m_signed.T @ lam)
            command = np.zeros(self.n_inputs)
            command[free] = sl.solve_triangular(factor.T, v, lower=False)
            x = self.lift(command)
            activity = self.matrix @ x
            excess = np.where(inequality, np.maximum(activity - upper, lower - activity), -np.inf)
            worst = float(np.max(excess))
            if worst <= ADD_TOLERANCE:
                break
            peaks = _peaks(excess, ADD_TOLERANCE)
            peaks = [row for row in peaks if row not in working][:ROWS_A_ROUND]
            if not peaks:
                break
            for row in peaks:
                working[row] = 1 if activity[row] > upper[row] else -1
            say(
                f"  reduced QP round {round_number}: {len(working)} limit rows held, the command exceeds"
                f" {len(peaks)} more by up to {worst:.2e}"
            )
        else:
            say(f"  the reduced robust QP did not settle in {MAX_ROUNDS} rounds: the stacked QP is solved instead")
            return None
        y = np.zeros(program.A.shape[0])
        y[order] = lam * np.concatenate([np.ones(equality_rows.size), sides[equality_rows.size :]])
        x = self.lift(command)
        y = self.multipliers(x, y)
        residual = program.gradient(x) + self.matrix.T @ y
        for row, column in zip(fixed_rows, fixed_columns, strict=True):
            y[row] = -residual[column] / self.matrix[row, column]
        seconds = time.perf_counter() - start
        kept = {self.key(row): side for row, side in working.items() if abs(y[row]) > 0}
        return (
            SolverResult(
                solver=NAME,
                status=Status.OPTIMAL,
                raw_status=f"settled after {round_number} rounds ({len(working)} limit rows held)",
                x=x,
                y=y,
                objective=program.objective(x),
                iterations=iterations,
                setup_time=0.0,
                solve_time=seconds,
                settings={},
            ),
            kept,
        )


# --------------------------------------------------------------------- the objective
def _objective(stacked: StackedQP) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:math:`H` and :math:`g` of the mean objective in the scaled commands, (N + 1) k square and long,
    step by step (the stacked QP's input columns: :math:`\\hat u_0^{(1..k)}, \\hat u_1^{(1..k)}, \\dots`)."""
    from scipy.signal import fftconvolve  # lazily: scipy.signal takes a second to import

    parts = stacked.parts
    n = stacked.n_steps
    k = parts[0].lifting.n_inputs
    size = (n + 1) * k
    reference_scale = None
    penalties = sp.csr_array((size, size))
    linear = np.zeros(size)
    powers: list[NDArray[np.float64]] = []  # a scenario each: (k, N, nz)
    observed: list[NDArray[np.float64]] = []
    leading = np.zeros((k, k, n))
    for part, weight in zip(parts, stacked.weights, strict=True):
        form = part.stage_form
        if form is None or any(form.change_weights) or form.change_linear is not None:
            raise ValueError("the reduced robust QP takes the design objective (no iteration penalties)")
        inputs = part.lifting.input_matrix()  # (N + 1, k)
        scale = part.variable_scale[inputs]
        reference_scale = scale if reference_scale is None else reference_scale
        if not np.allclose(reference_scale, reference_scale[:1]):
            raise ValueError("the reduced robust QP takes one scale a command")
        ratio = (reference_scale / scale).ravel()  # x_s = ratio * u-hat on the input columns
        tracked = form.tracked
        per_unit = reference_scale[0]  # SI input per unit scaled command, one a command
        feedthrough = np.reshape(tracked.feedthrough, (tracked.rows.shape[0], k)) * per_unit[None, :]
        terms = _gram_terms(part.model.system, tracked.rows, feedthrough, per_unit, weight * tracked.weights, n)
        powers.append(terms[0])
        observed.append(terms[1])
        leading += terms[2]
        kernel = terms[3]  # (k, n_t, N)
        reference = tracked.reference  # (N, n_t) at steps 1..N
        for command in range(k):
            for row in range(kernel.shape[1]):
                correlation = fftconvolve(reference[::-1, row], kernel[command, row])[:n][::-1]
                linear[k + command :: k] -= weight * tracked.weights[row] * correlation
        smoothing = np.broadcast_to(np.ravel(form.smoothing), (k,))
        for command in range(k):
            penalty = sp.coo_array(command_penalty(n, form.regularization, float(smoothing[command])))
            columns = np.arange(n + 1) * k + command  # the command's stacked columns
            rows_, cols_ = columns[penalty.row], columns[penalty.col]
            values = weight * penalty.data * ratio[rows_] * ratio[cols_]
            upper = sp.csr_array((values, (rows_, cols_)), shape=(size, size))
            penalties = penalties + upper + sp.csr_array(sp.triu(upper, k=1)).T
    hessian = np.zeros((size, size))
    blocks = {}
    for a in range(k):
        for b in range(k):
            # lagged[c, d] = sum over scenarios of (W_{N-c-2} b~_b) . (A^d b~_a): entry ((c - d, a), (c, b))
            lagged = np.hstack([o[b] for o in observed]) @ np.hstack([p[a] for p in powers]).T
            lower = np.zeros((n, n))
            for c in range(n):  # row c: lags c..0, the transposed upper triangle of block (a, b)
                lower[c, : c + 1] = lagged[c, c::-1] + leading[a, b, c::-1]
            blocks[a, b] = lower
    for a in range(k):
        for b in range(k):
            # entries i <= j from pair (a, b); i > j from pair (b, a), the Hessian being symmetric
            block = blocks[a, b].T + np.tril(blocks[b, a], -1)
            hessian[k + a :: k, k + b :: k] = block
    coo = sp.coo_array(penalties)
    np.add.at(hessian, (coo.row, coo.col), coo.data)
    return hessian, linear


def _power_sequence(a: NDArray[np.float64], v: NDArray[np.float64], count: int, block: int = 64) -> NDArray[np.float64]:
    """:math:`A^k v` for k = 0..count-1, shape (count, *v.shape): a block of steps at a time."""
    v = np.asarray(v, dtype=float)
    out = np.empty((count, *v.shape))
    out[0] = v
    for k in range(1, min(block, count)):
        out[k] = a @ out[k - 1]
    if count > block:
        jump = np.linalg.matrix_power(a, block)
        for start in range(block, count, block):
            stop = min(start + block, count)
            out[start:stop] = np.einsum("ij,kj...->ki...", jump, out[start - block : stop - block])
    return out


def _gram_terms(
    system,
    rows: NDArray[np.float64],
    feedthrough: NDArray[np.float64],
    per_unit: NDArray[np.float64],
    weights: NDArray[np.float64],
    n_steps: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """One scenario's :math:`\\sum_t \\omega_t T_{t,a}^T T_{t,b}` on inputs 1..N, in pieces, and its kernels.

    With command a's columns scaled to a unit scaled command (``per_unit``, [SI input] each),
    :math:`\\tilde b_a = A B_{1,a} + B_{0,a}`, :math:`h_{t,a}[0] = c_t B_{1,a} + d_{t,a}` and
    :math:`h_{t,a}[m] = c_t A^{m-1} \\tilde b_a`, the entry of inputs (i, a), (j, b) with i <= j (1..N) is

    .. math::

        \\sum_{k=j}^{N} \\sum_t \\omega_t h_{t,a}[k-i]\\, h_{t,b}[k-j]
        = e_{ab}[j - i] + (A^{j-i} \\tilde b_a)^T W_{N-j-1} \\tilde b_b,
        \\qquad e_{ab}[d] = \\sum_t \\omega_t h_{t,a}[d]\\, h_{t,b}[0],

    with :math:`W_n \\tilde b = \\sum_{q=0}^{n} (C A^q)^T \\Omega\\, C A^q \\tilde b` (:math:`W_{-1} = 0`).
    Returns :math:`A^d \\tilde b_a` (k, N, nz), row c: :math:`W_{N-c-2} \\tilde b_a` (k, N, nz),
    :math:`e_{ab}` (k, k, N) and the kernels (k, n_t, N) (m = 0..N-1).
    """
    a = system.state_matrix
    b0 = system.input_matrix_start * per_unit[None, :]
    b1 = system.input_matrix_end * per_unit[None, :]
    tilde = a @ b1 + b0  # (nz, k)
    powers = np.moveaxis(_power_sequence(a, tilde, n_steps), 2, 0)  # (k, N, nz)
    observability = _power_sequence(a.T, rows.T, n_steps - 1)  # [q] = (C A^q)^T (nz, n_t)
    kernel = np.empty((tilde.shape[1], rows.shape[0], n_steps))
    kernel[:, :, 0] = (rows @ b1 + feedthrough).T
    kernel[:, :, 1:] = np.einsum("qzt,zk->ktq", observability, tilde)
    terms = np.einsum("qzt,ktq->kqz", observability, weights[None, :, None] * kernel[:, :, 1:])
    observed = np.zeros_like(powers)
    observed[:, : n_steps - 1] = np.cumsum(terms, axis=1)[:, ::-1]  # row c = N-2-n holds W_n b~
    leading = np.einsum("t,atd,bt->abd", weights, kernel, kernel[:, :, 0])
    return powers, observed, leading, kernel


# --------------------------------------------------------------------- small pieces
def _peaks(excess: NDArray[np.float64], tolerance: float) -> list[int]:
    """Rows whose excess over their bound is above ``tolerance`` and a local maximum along the rows
    (one row block holds an output at consecutive steps), largest first."""
    over = excess > tolerance
    left = np.concatenate([[-np.inf], excess[:-1]])
    right = np.concatenate([excess[1:], [-np.inf]])
    peaks = np.flatnonzero(over & (excess >= left) & (excess >= right))
    return peaks[np.argsort(-excess[peaks])].tolist()


def _dual_qp(kernel: NDArray[np.float64], linear: NDArray[np.float64], n_free: int) -> tuple[NDArray[np.float64], int]:
    """:math:`\\min \\tfrac12 \\lambda^T K \\lambda + p^T \\lambda` with :math:`\\lambda_i \\ge 0`
    for i >= ``n_free``: a primal-dual interior point (Mehrotra's predictor-corrector).

    Its slack :math:`s = K \\lambda + p` is the working rows' margin to their bounds (scaled
    rows: 1 is the design limit), so the residual tolerance is one on the rows' feasibility.
    """
    m = linear.size
    if m == 0:
        return np.zeros(0), 0
    bounded = np.arange(m) >= n_free
    count = max(int(bounded.sum()), 1)
    scale = max(float(np.max(np.abs(np.diag(kernel)))), 1e-300)
    regularized = kernel + 1e-13 * scale * np.eye(m)
    lam = np.where(bounded, 1.0, 0.0)
    slack = np.where(bounded, 1.0, 0.0)
    norm = 1.0 + float(np.max(np.abs(linear)))
    for iteration in range(1, 101):
        residual = kernel @ lam + linear - slack  # the regularisation only steers the steps
        gap = float(lam[bounded] @ slack[bounded]) / count
        # K's entries are large where H is nearly singular: its round-off sets the floor
        floor = 1e-14 * scale * max(1.0, float(np.max(np.abs(lam))))
        if float(np.max(np.abs(residual))) <= max(1e-9 * norm, floor) and gap <= 1e-12 * norm:
            return _polish(kernel, linear, lam, slack, bounded, norm), iteration
        ratio = np.where(bounded, slack / np.where(bounded, lam, 1.0), 0.0)
        factor = sl.cho_factor(regularized + np.diag(ratio), check_finite=False)
        affine, affine_slack = _newton(factor, residual, lam, slack, bounded, np.zeros(m))
        alpha = _step(lam, affine, slack, affine_slack, bounded)
        mu_affine = float((lam + alpha * affine)[bounded] @ (slack + alpha * affine_slack)[bounded]) / count
        sigma = (mu_affine / gap) ** 3 if gap > 0 else 0.0
        target = np.where(bounded, sigma * gap - affine * affine_slack, 0.0)
        step, step_slack = _newton(factor, residual, lam, slack, bounded, target)
        alpha = min(1.0, 0.99 * _step(lam, step, slack, step_slack, bounded))
        lam = lam + alpha * step
        slack = slack + alpha * step_slack
    return lam, 100


def _newton(factor, residual, lam, slack, bounded, target) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A Newton step of the interior point towards :math:`\\lambda_i s_i = ` ``target`` on the bounded rows."""
    safe = np.where(bounded, lam, 1.0)
    rhs = -residual + np.where(bounded, (target - lam * slack) / safe, 0.0)
    step = sl.cho_solve(factor, rhs, check_finite=False)
    step_slack = np.where(bounded, (target - lam * slack - slack * step) / safe, 0.0)
    return step, step_slack


def _polish(kernel, linear, lam, slack, bounded, norm: float) -> NDArray[np.float64]:
    """The interior point's active set solved exactly (the regularisation's bias and the
    last digits of the interior point removed), where that keeps every sign."""
    active = ~bounded | (lam > slack)
    block = kernel[np.ix_(active, active)]
    rhs = -linear[active]
    scale = max(float(np.max(np.abs(np.diag(block)))), 1e-300)
    try:
        factor = sl.cho_factor(block + 1e-14 * scale * np.eye(block.shape[0]), check_finite=False)
    except np.linalg.LinAlgError:
        return lam
    values = sl.cho_solve(factor, rhs, check_finite=False)
    for _ in range(3):  # iterative refinement on the unregularised block
        values = values + sl.cho_solve(factor, rhs - block @ values, check_finite=False)
    polished = np.zeros_like(lam)
    polished[active] = values
    slack_after = kernel @ polished + linear
    if np.any(polished[bounded] < -1e-12 * max(1.0, float(np.max(np.abs(values))))) or np.any(
        slack_after[bounded & ~active] < -1e-9 * norm
    ):
        return lam
    return polished


def _step(lam, step, slack, step_slack, bounded) -> float:
    """The largest step in [0, 1] that keeps the bounded multipliers and slacks non-negative."""
    alpha = 1.0
    for value, change in ((lam, step), (slack, step_slack)):
        falling = bounded & (change < 0)
        if np.any(falling):
            alpha = min(alpha, float(np.min(-value[falling] / change[falling])))
    return alpha
