"""Least squares (Eq. 23): the sparse lifted solve equals the paper's dense G."""

from __future__ import annotations

import numpy as np
import pytest

from lsss_opt import InputError, LsssError, newmark_explicit, simulate, solve_dense, solve_sparse
from lsss_opt.least_squares import dense_memory_bytes


def _paper_systems(problem, n_steps):
    building = problem.building
    dt = problem.design.time_step
    base = newmark_explicit(building, -building.mass @ np.ones(3), dt)
    top = newmark_explicit(building, [0.0, 0.0, -problem.shaker.moving_mass], dt)
    ground = problem.ground_motion.acceleration[:n_steps]
    reference = simulate(base, np.concatenate([[0.0], ground]))[1:]
    return top, reference


# 200 steps and four times as many (the dense solve grows as the cube): the agreement holds as the horizon grows.
@pytest.mark.parametrize("n_steps", [200, pytest.param(800, marks=pytest.mark.slow)])
def test_sparse_equals_dense(paper_problem, n_steps):
    top, reference = _paper_systems(paper_problem, n_steps)
    dense = solve_dense(top, reference)
    sparse = solve_sparse(top, reference)
    difference = np.linalg.norm(sparse.shaker_input - dense.shaker_input) / np.linalg.norm(dense.shaker_input)
    assert difference < 1e-6
    assert sparse.objective == pytest.approx(dense.objective, rel=1e-9)
    # The predicted states are the top-excitation model driven by the solution.
    replay = simulate(top, np.concatenate([[0.0], sparse.shaker_input]))[1:]
    assert np.max(np.abs(replay - sparse.states)) < 1e-9 * np.max(np.abs(reference))


def test_solution_satisfies_normal_equations(paper_problem):
    # Eq. 23 independently: G^T (z - G u) = 0, with G built column by column by simulation.
    top, reference = _paper_systems(paper_problem, 150)
    sparse = solve_sparse(top, reference)
    columns = []
    for j in range(150):
        impulse = np.zeros(151)
        impulse[j + 1] = 1.0
        columns.append(simulate(top, impulse)[1:].reshape(-1))
    lifted = np.array(columns).T
    residual = reference.reshape(-1) - lifted @ sparse.shaker_input
    gradient = lifted.T @ residual
    assert np.linalg.norm(gradient) < 1e-9 * np.linalg.norm(lifted.T @ reference.reshape(-1))


def test_weights_change_the_fit(paper_problem):
    top, reference = _paper_systems(paper_problem, 300)
    unweighted = solve_sparse(top, reference)
    # Velocity must stay weighted: the last input moves no displacement within the horizon.
    weights = [1, 1, 1, 1, 1, 1, 0, 0, 0]
    displacement_only = solve_sparse(top, reference, weights=weights)
    dense = solve_dense(top, reference, weights=weights)
    assert np.linalg.norm(displacement_only.shaker_input - dense.shaker_input) < 1e-6 * np.linalg.norm(
        dense.shaker_input
    )
    assert not np.allclose(unweighted.shaker_input, displacement_only.shaker_input, rtol=1e-3)


def test_unobservable_input_is_a_clear_error(paper_problem):
    top, reference = _paper_systems(paper_problem, 100)
    with pytest.raises(LsssError, match="weighted"):
        solve_sparse(top, reference, weights=[1, 1, 1, 0, 0, 0, 0, 0, 0])


def test_dense_refuses_oversized_g(paper_problem):
    top, reference = _paper_systems(paper_problem, 500)
    assert dense_memory_bytes(top, 500) == 8 * 9 * 500 * 500
    with pytest.raises(InputError, match="n_steps"):
        solve_dense(top, reference, max_bytes=1000)


def test_reference_shape_checked(paper_problem):
    top, reference = _paper_systems(paper_problem, 50)
    with pytest.raises(InputError, match="reference_states"):
        solve_sparse(top, reference[:, :3])
    with pytest.raises(InputError, match="weights"):
        solve_sparse(top, reference, weights=[1.0, -1.0])
