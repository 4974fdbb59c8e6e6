"""The lifted form of a discrete system over a horizon: one implementation, used by
the design QP (:mod:`lsss_opt.design`), the paper's least squares
(:mod:`lsss_opt.least_squares`) and everything built on them.

Multiple shooting in short segments. The horizon k = 0..N is cut into S
segments of at most ``segment`` steps; segment s starts at the node step
:math:`k_s` and has :math:`L_s` steps. Block s of the variables holds
:math:`[z_{k_s}; u_{k_s}; \\dots; u_{k_s + L_s - 1}]` (each :math:`u` the nu inputs
of one step) and a last block holds :math:`[z_N; u_N]`. Inside a segment a
state is an exact linear function of its block,

.. math::

    z_{k_s + j} = \\Phi^j z_{k_s} + \\sum_{i=0}^{j} H_{j,i}\\, u_{k_s + i},
    \\qquad H_{j,i} = \\Phi H_{j-1,i} + [i = j-1]\\, B_0 + [i = j]\\, B_1,

and consecutive nodes are tied by sparse equalities
:math:`z_{k_{s+1}} = \\Phi^{L_s} z_{k_s} + \\sum_i H_{L_s,i} u_{k_s+i}`. With
``segment = 1`` every state is a variable (the plain sparse lifting, which
:func:`dynamics_constraints` writes as :math:`E_z \\mathbf z + E_u \\mathbf u = 0`);
longer segments give the same optimum with fewer, denser blocks, which
interior-point factorisations handle faster. Either way the dynamics are sparse
equality constraints with O(N) non-zeros, never the dense G of the paper's
Eq. 19 (O(N^2) entries).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from .discretize import DiscreteSystem

__all__ = ["Lifting", "dynamics_constraints"]


class Lifting:
    """Column layout and exact in-segment state maps for N steps.

    Parameters
    ----------
    system
        The discrete system (nu >= 1 inputs; with one input the layout is the
        one-input layout of earlier versions, column for column).
    n_steps
        N.
    segment
        Steps a segment (>= 1).
    """

    def __init__(self, system: DiscreteSystem, n_steps: int, segment: int) -> None:
        nz, nu = system.n_states, system.n_inputs
        self.system = system
        self.n_steps = n_steps
        self.n_states = nz
        self.n_inputs = nu
        self.segment = max(1, min(int(segment), n_steps))
        self.node_steps = np.arange(0, n_steps, self.segment)
        self.lengths = np.minimum(self.segment, n_steps - self.node_steps)
        widths = np.concatenate([nz + nu * self.lengths, [nz + nu]])
        self.block_start = np.concatenate([[0], np.cumsum(widths)[:-1]]).astype(np.int64)
        self.n_variables = int(np.sum(widths))
        powers = [np.eye(nz)]
        for _ in range(self.segment):
            powers.append(system.state_matrix @ powers[-1])
        self.powers = powers
        b0 = system.input_matrix_start
        b1 = system.input_matrix_end
        coefficients: list[list[NDArray[np.float64]]] = [[np.zeros((nz, nu))]]
        for j in range(1, self.segment + 1):
            row = [self._propagate(coefficients[j - 1][i]) for i in range(j)] + [np.zeros((nz, nu))]
            row[j - 1] = row[j - 1] + b0
            row[j] = row[j] + b1
            coefficients.append(row)
        #: :math:`H_{j,i}` (nz, nu) for j = 0..segment, i = 0..j.
        self.coefficients = coefficients

    def _propagate(self, block: NDArray[np.float64]) -> NDArray[np.float64]:
        if block.shape[1] == 1:  # matrix-vector, as the one-input lifting always did
            return (self.system.state_matrix @ block[:, 0])[:, None]
        return self.system.state_matrix @ block

    @property
    def n_segments(self) -> int:
        """Number of segments S."""
        return int(self.node_steps.size)

    # ------------------------------------------------------------------ maps
    def interior_map(self, position: int) -> NDArray[np.float64]:
        """:math:`[\\Phi^j, H_{j,0}, \\dots, H_{j,j}]` (nz, nz + (j + 1) nu): the state at
        position j of a segment from the first nz + (j + 1) nu columns of its block (one array a
        position, shared: not to be changed in place)."""
        cache = self.__dict__.setdefault("_interior_maps", {})
        if position not in cache:
            cache[position] = np.hstack([self.powers[position], *self.coefficients[position][: position + 1]])
            cache[position].flags.writeable = False
        return cache[position]

    def interior(self, position: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Steps :math:`k_s + j` strictly inside a segment, and their blocks' first columns."""
        segments = np.flatnonzero(self.lengths > position)
        return self.node_steps[segments] + position, self.block_start[segments]

    def nodes(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Node steps :math:`k_1, \\dots, k_{S-1}, N` and their blocks' first columns
        (the state, then the inputs at that step)."""
        steps = np.concatenate([self.node_steps[1:], [self.n_steps]])
        return steps, self.block_start[1:]

    def input_columns(self, step: int) -> NDArray[np.int64]:
        """Columns of the nu inputs :math:`u_k`, k = 0..N."""
        return self.input_column(step) + np.arange(self.n_inputs)

    def input_column(self, step: int) -> int:
        """Column of :math:`u_k` (its first input), k = 0..N."""
        if step == self.n_steps:
            return int(self.block_start[-1] + self.n_states)
        segment = step // self.segment
        return int(self.block_start[segment] + self.n_states + self.n_inputs * (step - self.node_steps[segment]))

    def input_matrix(self) -> NDArray[np.int64]:
        """Columns of every input, (N + 1, nu): row k holds :math:`u_k`'s."""
        steps = np.arange(self.n_steps)
        segments = steps // self.segment
        first = self.block_start[segments] + self.n_states + self.n_inputs * (steps - self.node_steps[segments])
        first = np.concatenate([first, [self.block_start[-1] + self.n_states]]).astype(np.int64)
        return first[:, None] + np.arange(self.n_inputs, dtype=np.int64)[None, :]

    def state(self, step: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """:math:`z_k` as ``matrix @ x[columns]``."""
        if step == self.n_steps or (step % self.segment == 0):
            block = self.n_segments if step == self.n_steps else step // self.segment
            start = self.block_start[block]
            return np.arange(start, start + self.n_states), np.eye(self.n_states)
        segment = step // self.segment
        position = step - int(self.node_steps[segment])
        start = self.block_start[segment]
        return np.arange(start, start + self.n_states + self.n_inputs * (position + 1)), self.interior_map(position)

    def dynamics(
        self,
    ) -> Iterator[tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.int64], NDArray[np.float64]]]:
        """The node equalities, segment by segment: ``(previous columns, previous
        coefficients, current columns, current coefficients)`` of the nz rows

        .. math:: z_{k_{s+1}} - H_{L,L} u_{k_{s+1}} - [\\Phi^L, H_{L,0}, \\dots, H_{L,L-1}]
                  [z_{k_s}; u_{k_s}; \\dots] = 0.
        """
        nz, nu = self.n_states, self.n_inputs
        for segment in range(self.n_segments):
            length = int(self.lengths[segment])
            start, following = self.block_start[segment], self.block_start[segment + 1]
            previous, current = self.segment_maps(length)
            yield start + np.arange(nz + nu * length), previous, following + np.arange(nz + nu), current

    def segment_maps(self, length: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The node equality of a segment of ``length`` steps (:meth:`dynamics`): the coefficients on the
        segment's own block, :math:`-[\\Phi^L, H_{L,0}, \\dots, H_{L,L-1}]`, and on the next node's,
        :math:`[I, -H_{L,L}]`; the same for every segment of that length."""
        nz, nu = self.n_states, self.n_inputs
        previous = -self.interior_map(length)[:, : nz + nu * length]
        return previous, np.hstack([np.eye(nz), -self.coefficients[length][length]])

    def reconstruct(self, solution: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States z(0..N) (N+1, nz) and inputs u(0..N) from unscaled variables: (N+1,)
        with one input, (N+1, nu) with several."""
        nz, nu = self.n_states, self.n_inputs
        states = np.zeros((self.n_steps + 1, nz))
        inputs = np.zeros((self.n_steps + 1, nu))
        for segment, (node, length) in enumerate(zip(self.node_steps, self.lengths, strict=True)):
            start = self.block_start[segment]
            inputs[node : node + length] = solution[start + nz : start + nz + nu * length].reshape(length, nu)
            states[node] = solution[start : start + nz]
        states[-1] = solution[self.block_start[-1] : self.block_start[-1] + nz]
        inputs[-1] = solution[self.block_start[-1] + nz : self.block_start[-1] + nz + nu]
        for position in range(1, self.segment):
            steps, starts = self.interior(position)
            if steps.size:
                local = np.arange(nz + nu * (position + 1))
                states[steps] = solution[starts[:, None] + local[None, :]] @ self.interior_map(position).T
        return states, (inputs[:, 0] if nu == 1 else inputs)


def dynamics_constraints(system: DiscreteSystem, n_steps: int) -> tuple[sp.csc_array, sp.csc_array]:
    """Sparse :math:`(E_z, E_u)` with :math:`E_z \\mathbf z + E_u \\mathbf u = 0`, from
    :class:`Lifting` with one step a segment.

    Row block k (k = 1..N) reads
    :math:`z(k) - A z(k-1) - B_0 u(k-1) - B_1 u(k) = 0` with :math:`z(0) = u(0) = 0`.

    Parameters
    ----------
    system
        The discrete system.
    n_steps
        Horizon N (number of steps).

    Returns
    -------
    tuple of scipy.sparse.csc_array
        ``E_z`` of shape (nz N, nz N) and ``E_u`` of shape (nz N, nu N), over
        :math:`\\mathbf z = [z(1); \\dots; z(N)]`, :math:`\\mathbf u = [u(1); \\dots; u(N)]`.
    """
    lifting = Lifting(system, n_steps, 1)
    nz = lifting.n_states
    # With one step a segment every segment's equality is the same: [I, -B_1] on [z_k; u_k] and
    # -[A, B_0] on [z_{k-1}; u_{k-1}] (the lifting's own maps), step 0 at rest and dropped.
    _, previous, _, current = next(lifting.dynamics())
    identity = sp.identity(n_steps, format="csc")
    lower_shift = sp.eye_array(n_steps, k=-1, format="csc")

    def stacked(columns: slice) -> sp.csc_array:
        matrix = sp.kron(identity, sp.csc_array(current[:, columns]))
        if np.any(previous[:, columns]):
            matrix = matrix + sp.kron(lower_shift, sp.csc_array(previous[:, columns]))
        return sp.csc_array(matrix)

    return stacked(slice(0, nz)), stacked(slice(nz, None))
