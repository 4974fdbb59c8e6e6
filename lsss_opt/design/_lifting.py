"""Variable layout of the lifted design problem: multiple shooting in short
segments.

The horizon k = 0..N is cut into S segments of at most ``segment`` steps;
segment s starts at the node step :math:`k_s` and has :math:`L_s` steps.
Block s of the variables holds :math:`[z_{k_s}; u_{k_s}; \\dots; u_{k_s + L_s - 1}]`
and a last block holds :math:`[z_N; u_N]`. Inside a segment a state is an
exact linear function of its block,

.. math::

    z_{k_s + j} = \\Phi^j z_{k_s} + \\sum_{i=0}^{j} H_{j,i}\\, u_{k_s + i},
    \\qquad H_{j,i} = \\Phi H_{j-1,i} + [i = j-1]\\, B_0 + [i = j]\\, B_1,

and consecutive nodes are tied by sparse equalities
:math:`z_{k_{s+1}} = \\Phi^{L_s} z_{k_s} + \\sum_i H_{L_s,i} u_{k_s+i}`. With
``segment = 1`` every state is a variable (the plain sparse lifting); longer
segments give the same optimum with fewer, denser blocks, which interior-point
factorisations handle faster. Either way the dynamics are sparse equality
constraints, never the dense G of Eq. 19.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ..discretize import DiscreteSystem

__all__ = ["Lifting"]


class Lifting:
    """Column layout and exact in-segment state maps for N steps.

    Parameters
    ----------
    system
        The discrete system (one input).
    n_steps
        N.
    segment
        Steps a segment (>= 1).
    """

    def __init__(self, system: DiscreteSystem, n_steps: int, segment: int) -> None:
        nz = system.n_states
        self.system = system
        self.n_steps = n_steps
        self.n_states = nz
        self.segment = max(1, min(int(segment), n_steps))
        self.node_steps = np.arange(0, n_steps, self.segment)
        self.lengths = np.minimum(self.segment, n_steps - self.node_steps)
        widths = np.concatenate([nz + self.lengths, [nz + 1]])
        self.block_start = np.concatenate([[0], np.cumsum(widths)[:-1]]).astype(np.int64)
        self.n_variables = int(np.sum(widths))
        powers = [np.eye(nz)]
        for _ in range(self.segment):
            powers.append(system.state_matrix @ powers[-1])
        self.powers = powers
        b0 = system.input_matrix_start[:, 0]
        b1 = system.input_matrix_end[:, 0]
        coefficients: list[list[NDArray[np.float64]]] = [[np.zeros(nz)]]
        for j in range(1, self.segment + 1):
            row = [system.state_matrix @ coefficients[j - 1][i] for i in range(j)] + [np.zeros(nz)]
            row[j - 1] = row[j - 1] + b0
            row[j] = row[j] + b1
            coefficients.append(row)
        self.coefficients = coefficients

    @property
    def n_segments(self) -> int:
        """Number of segments S."""
        return int(self.node_steps.size)

    # ------------------------------------------------------------------ maps
    def interior_map(self, position: int) -> NDArray[np.float64]:
        """:math:`[\\Phi^j, H_{j,0}, \\dots, H_{j,j}]` (nz, nz + j + 1): the state at
        position j of a segment from the first nz + j + 1 columns of its block."""
        return np.hstack([self.powers[position], np.column_stack(self.coefficients[position][: position + 1])])

    def interior(self, position: int) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Steps :math:`k_s + j` strictly inside a segment, and their blocks' first columns."""
        segments = np.flatnonzero(self.lengths > position)
        return self.node_steps[segments] + position, self.block_start[segments]

    def nodes(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Node steps :math:`k_1, \\dots, k_{S-1}, N` and their blocks' first columns
        (the state, then the input at that step)."""
        steps = np.concatenate([self.node_steps[1:], [self.n_steps]])
        return steps, self.block_start[1:]

    def input_column(self, step: int) -> int:
        """Column of :math:`u_k`, k = 0..N."""
        if step == self.n_steps:
            return int(self.block_start[-1] + self.n_states)
        segment = step // self.segment
        return int(self.block_start[segment] + self.n_states + step - self.node_steps[segment])

    def state(self, step: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """:math:`z_k` as ``matrix @ x[columns]``."""
        if step == self.n_steps or (step % self.segment == 0):
            block = self.n_segments if step == self.n_steps else step // self.segment
            start = self.block_start[block]
            return np.arange(start, start + self.n_states), np.eye(self.n_states)
        segment = step // self.segment
        position = step - int(self.node_steps[segment])
        start = self.block_start[segment]
        return np.arange(start, start + self.n_states + position + 1), self.interior_map(position)

    def reconstruct(self, solution: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States z(0..N) (N+1, nz) and inputs u(0..N) (N+1,) from unscaled variables."""
        nz = self.n_states
        states = np.zeros((self.n_steps + 1, nz))
        inputs = np.zeros(self.n_steps + 1)
        for segment, (node, length) in enumerate(zip(self.node_steps, self.lengths, strict=True)):
            start = self.block_start[segment]
            inputs[node : node + length] = solution[start + nz : start + nz + length]
            states[node] = solution[start : start + nz]
        states[-1] = solution[self.block_start[-1] : self.block_start[-1] + nz]
        inputs[-1] = solution[self.block_start[-1] + nz]
        for position in range(1, self.segment):
            steps, starts = self.interior(position)
            if steps.size:
                local = np.arange(nz + position + 1)
                states[steps] = solution[starts[:, None] + local[None, :]] @ self.interior_map(position).T
        return states, inputs
