"""The lifted QP's dynamics rows, built one broadcast a segment length: the matrix a loop over segments
builds, and satisfied by a trajectory of the plain discrete recursion."""

from __future__ import annotations

import numpy as np
import pytest

from lsss_opt.design._rows import Triplets, _equality_rows
from lsss_opt.discretize import DiscreteSystem
from lsss_opt.lifted import Lifting


def _system(n_states: int, n_inputs: int, seed: int) -> DiscreteSystem:
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n_states, n_states))
    a *= 0.9 / np.max(np.abs(np.linalg.eigvals(a)))
    b0 = rng.normal(size=(n_states, n_inputs))
    b1 = rng.normal(size=(n_states, n_inputs))
    return DiscreteSystem(a, b0, b1, 0.01, "foh")


def _looped(lifting: Lifting, state_scale: np.ndarray, scale: np.ndarray):
    nz, nu = lifting.n_states, lifting.n_inputs
    triplets = Triplets()
    triplets.add(np.arange(nz + nu), np.arange(nz + nu), np.ones(nz + nu))
    n_rows = nz + nu
    for previous_columns, previous, current_columns, current in lifting.dynamics():
        rows = n_rows + np.arange(nz)
        for columns, coefficients in ((previous_columns, previous), (current_columns, current)):
            triplets.add(rows[:, None], columns[None, :], coefficients / state_scale[:, None] * scale[columns])
        n_rows += nz
    return triplets.matrix((n_rows, lifting.n_variables))


@pytest.mark.parametrize(
    ("n_states", "n_inputs", "n_steps", "segment", "seed"),
    [(5, 1, 203, 4, 0), (9, 2, 100, 7, 1), (4, 3, 64, 16, 2), (6, 1, 37, 1, 3), (3, 1, 10, 10, 4)],
)
def test_rows_equal_the_segment_loop_and_hold_on_the_recursion(n_states, n_inputs, n_steps, segment, seed):
    system = _system(n_states, n_inputs, seed)
    lifting = Lifting(system, n_steps, segment)
    rng = np.random.default_rng(seed + 10)
    state_scale = rng.uniform(0.5, 2.0, n_states)
    scale = rng.uniform(0.5, 2.0, lifting.n_variables)
    matrix, defining = _equality_rows(None, lifting, state_scale, scale, end_at_rest=False)
    looped = _looped(lifting, state_scale, scale)
    assert matrix.shape == looped.shape
    assert abs(matrix - looped).max() <= 1e-14 * abs(looped).max()
    assert defining.size == n_states * (lifting.n_segments + 1)

    # A trajectory of z(k+1) = A z(k) + B0 u(k) + B1 u(k+1) from rest, packed into the lifted variables
    # (each block: its node state, then its inputs), meets every row.
    inputs = rng.normal(size=(n_steps + 1, n_inputs))
    inputs[0] = 0.0
    states = np.zeros((n_steps + 1, n_states))
    for k in range(n_steps):
        states[k + 1] = (
            system.state_matrix @ states[k]
            + system.input_matrix_start @ inputs[k]
            + system.input_matrix_end @ inputs[k + 1]
        )
    variables = np.zeros(lifting.n_variables)
    for block, node in enumerate([*lifting.node_steps, n_steps]):
        start = lifting.block_start[block]
        length = 1 if node == n_steps else int(lifting.lengths[block])
        variables[start : start + n_states] = states[node]
        variables[start + n_states : start + n_states + n_inputs * length] = inputs[node : node + length].ravel()
    residual = matrix @ (variables / scale)
    assert np.max(np.abs(residual)) <= 1e-9 * np.max(np.abs(states))
