"""Sparse lifted form of a discrete system over a horizon.

Stacking :math:`z(k+1) = A z(k) + B_0 u(k) + B_1 u(k+1)` for :math:`k = 0..N-1`
from rest (:math:`z(0) = 0, u(0) = 0`) gives the sparse equality constraints

.. math::

    E_z \\mathbf z + E_u \\mathbf u = 0,
    \\qquad \\mathbf z = [z(1); \\dots; z(N)], \\; \\mathbf u = [u(1); \\dots; u(N)],

a block-bidiagonal matrix with O(N) non-zeros. It is the sparse counterpart of
the dense :math:`\\mathbf z = G \\mathbf u` of the paper's Eq. 19, whose G has
O(N^2) entries.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .discretize import DiscreteSystem

__all__ = ["dynamics_constraints"]


def dynamics_constraints(system: DiscreteSystem, n_steps: int) -> tuple[sp.csc_array, sp.csc_array]:
    """Sparse :math:`(E_z, E_u)` with :math:`E_z \\mathbf z + E_u \\mathbf u = 0`.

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
        ``E_z`` of shape (nz N, nz N) and ``E_u`` of shape (nz N, nu N).
    """
    identity = sp.identity(n_steps, format="csc")
    lower_shift = sp.eye_array(n_steps, k=-1, format="csc")
    state_block = sp.kron(identity, sp.identity(system.n_states)) - sp.kron(
        lower_shift, sp.csc_array(system.state_matrix)
    )
    input_block = -sp.kron(identity, sp.csc_array(system.input_matrix_end))
    if np.any(system.input_matrix_start):
        input_block = input_block - sp.kron(lower_shift, sp.csc_array(system.input_matrix_start))
    return sp.csc_array(state_block), sp.csc_array(input_block)
