"""The paper's least-squares motion transformation (Eqs. 18-23).

Given the base-excitation states :math:`\\mathbf z` of a discrete model and the
top-excitation model :math:`z'(k+1) = A z'(k) + L' \\ddot x_{sa}(k+1)`, find the
shaker accelerations that minimise the error vector of Eq. 19,

.. math::

    \\min_{\\ddot{\\mathbf x}_{sa}} \\| W (\\mathbf z - G \\ddot{\\mathbf x}_{sa}) \\|_2^2
    \\quad\\Longleftrightarrow\\quad
    (G^T W^2 G)\\, \\ddot{\\mathbf x}_{sa} = G^T W^2 \\mathbf z \\;\\text{(Eq. 23)}.

Two solvers of the same problem: :func:`solve_dense`, the paper's baseline,
which builds the (nz N x N) lower block-triangular Toeplitz G; and
:func:`solve_sparse`, which keeps the states as unknowns with the dynamics as
sparse equality constraints (:mod:`lsss_opt.lifted`) and solves the KKT system.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numpy.typing import ArrayLike, NDArray

from .discretize import DiscreteSystem
from .errors import InputError, LsssError
from .lifted import dynamics_constraints

__all__ = ["LeastSquaresSolution", "dense_memory_bytes", "solve_dense", "solve_sparse"]


@dataclass(frozen=True)
class LeastSquaresSolution:
    """Unconstrained least-squares shaker input.

    Attributes
    ----------
    shaker_input : ndarray
        Input :math:`u(1..N)`, shape (N,) (for the paper's model: the shaker's
        absolute acceleration [m/s^2]).
    states : ndarray
        Predicted top-excitation states :math:`z'(1..N)`, shape (N, nz).
    objective : float
        :math:`\\| W (\\mathbf z - \\mathbf z') \\|_2^2` in the states' units squared.
    method : str
        ``"dense"`` or ``"sparse"``.
    build_time : float
        Time to assemble the matrices [s].
    solve_time : float
        Time to factor and solve [s].
    """

    shaker_input: NDArray[np.float64]
    states: NDArray[np.float64]
    objective: float
    method: str
    build_time: float
    solve_time: float


def dense_memory_bytes(system: DiscreteSystem, n_steps: int) -> int:
    """Bytes taken by the dense G of Eq. 19 (float64)."""
    return 8 * system.n_states * n_steps * n_steps


def solve_dense(
    system: DiscreteSystem,
    reference_states: ArrayLike,
    *,
    weights: ArrayLike | None = None,
    max_bytes: int = 8 * 2**30,
) -> LeastSquaresSolution:
    """The paper's dense solution: build G (Eq. 19), solve Eq. 23.

    Solved by an orthogonal least-squares factorisation of :math:`W G`
    (:func:`numpy.linalg.lstsq`), which gives the normal-equation solution of
    Eq. 23 without squaring the condition number.

    Parameters
    ----------
    system
        Top-excitation model with :math:`B_0 = 0` (the paper's form).
    reference_states
        Base-excitation states :math:`z(1..N)`, shape (N, nz).
    weights
        Weight of each state component, shape (nz,); default ones (the paper's
        unweighted error vector).
    max_bytes
        Refuse to build a G larger than this [bytes].
    """
    reference, weight = _check(system, reference_states, weights)
    n_steps, n_states = reference.shape
    if np.any(system.input_matrix_start):
        raise InputError("system", "the dense baseline takes the paper's form z(k+1) = A z(k) + L u(k+1)")
    if system.n_inputs != 1:
        raise InputError("system", f"got {system.n_inputs} inputs; the dense baseline takes one")
    needed = dense_memory_bytes(system, n_steps)
    if needed > max_bytes:
        raise InputError(
            "n_steps",
            f"the dense G for N = {n_steps} needs {needed / 2**30:.1f} GiB, above the"
            f" {max_bytes / 2**30:.1f} GiB allowed; use solve_sparse",
        )
    start = time.perf_counter()
    impulse = np.empty((n_steps, n_states))
    column = system.input_matrix_end[:, 0].copy()
    for k in range(n_steps):
        impulse[k] = column
        column = system.state_matrix @ column
    # G[k, :, j] = A^(k-j) L' for k >= j: each column is the impulse response shifted by j.
    lifted = np.zeros((n_steps, n_states, n_steps))
    for j in range(n_steps):
        lifted[j:, :, j] = impulse[: n_steps - j]
    lifted *= weight[None, :, None]
    lifted_matrix = lifted.reshape(n_steps * n_states, n_steps)
    build_time = time.perf_counter() - start
    start = time.perf_counter()
    shaker_input, *_ = np.linalg.lstsq(lifted_matrix, (reference * weight).reshape(-1), rcond=None)
    states = (lifted_matrix @ shaker_input).reshape(n_steps, n_states) / np.where(weight > 0, weight, 1.0)
    solve_time = time.perf_counter() - start
    del lifted, lifted_matrix
    objective = float(np.sum(((reference - states) * weight) ** 2))
    return LeastSquaresSolution(shaker_input, states, objective, "dense", build_time, solve_time)


def solve_sparse(
    system: DiscreteSystem,
    reference_states: ArrayLike,
    *,
    weights: ArrayLike | None = None,
) -> LeastSquaresSolution:
    """Sparse lifted solution of the same problem.

    .. math::

        \\min_{\\mathbf z', \\mathbf u} \\tfrac12 \\| W(\\mathbf z' - \\mathbf z) \\|^2
        \\quad \\text{s.t.} \\quad E_z \\mathbf z' + E_u \\mathbf u = 0,

    solved through its KKT system

    .. math::

        \\begin{bmatrix} W^2 & 0 & E_z^T \\\\ 0 & 0 & E_u^T \\\\ E_z & E_u & 0 \\end{bmatrix}
        \\begin{bmatrix} \\mathbf z' \\\\ \\mathbf u \\\\ \\lambda \\end{bmatrix} =
        \\begin{bmatrix} W^2 \\mathbf z \\\\ 0 \\\\ 0 \\end{bmatrix}

    by a sparse LU factorisation (SuperLU) with one step of iterative
    refinement. Cost and memory grow like N.

    Parameters
    ----------
    system
        Top-excitation model.
    reference_states
        Base-excitation states :math:`z(1..N)`, shape (N, nz).
    weights
        Weight of each state component, shape (nz,); default ones.
    """
    reference, weight = _check(system, reference_states, weights)
    n_steps, n_states = reference.shape
    start = time.perf_counter()
    state_block, input_block = dynamics_constraints(system, n_steps)
    n_z = n_states * n_steps
    n_u = system.n_inputs * n_steps
    hessian = sp.diags_array(np.tile(weight**2, n_steps))
    kkt = sp.block_array(
        [
            [hessian, None, state_block.T],
            [None, sp.csc_array((n_u, n_u)), input_block.T],
            [state_block, input_block, None],
        ],
        format="csc",
    )
    rhs = np.concatenate([(reference * weight**2).reshape(-1), np.zeros(n_u + n_z)])
    build_time = time.perf_counter() - start
    start = time.perf_counter()
    try:
        factor = spla.splu(kkt, permc_spec="COLAMD")
    except RuntimeError as exc:
        raise LsssError(
            f"the least-squares KKT system is singular ({exc}): some input moves no weighted"
            " response within the horizon (e.g. the last step when only displacements are weighted)"
        ) from None
    solution = factor.solve(rhs)
    solution += factor.solve(rhs - kkt @ solution)
    solve_time = time.perf_counter() - start
    states = solution[:n_z].reshape(n_steps, n_states)
    shaker_input = solution[n_z : n_z + n_u]
    if system.n_inputs == 1:
        shaker_input = shaker_input.copy()
    else:
        shaker_input = shaker_input.reshape(n_steps, system.n_inputs)
    objective = float(np.sum(((reference - states) * weight) ** 2))
    return LeastSquaresSolution(shaker_input, states, objective, "sparse", build_time, solve_time)


def _check(
    system: DiscreteSystem, reference_states: ArrayLike, weights: ArrayLike | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    reference = np.asarray(reference_states, dtype=float)
    if reference.ndim != 2 or reference.shape[1] != system.n_states:
        raise InputError("reference_states", f"got shape {reference.shape}; expected (N, {system.n_states})")
    if not np.all(np.isfinite(reference)):
        raise InputError("reference_states", "contains NaN or infinite values")
    if weights is None:
        weight = np.ones(system.n_states)
    else:
        weight = np.asarray(weights, dtype=float).reshape(-1)
        if weight.shape != (system.n_states,) or np.any(~np.isfinite(weight)) or np.any(weight < 0):
            raise InputError("weights", f"expected {system.n_states} finite non-negative weights")
    return reference, weight
