"""The plan building of identified plan modes: the model a design runs on."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..plan import PlanBuilding, canonical_dof_names, plan_building_from_matrices, plan_building_from_modal
from ._plan import mass_orthonormalized
from ._result import ModalIdentification

__all__ = ["identified_building"]


def identified_building(result: ModalIdentification) -> tuple[PlanBuilding, tuple[str, ...]]:
    """A :class:`~lsss_opt.plan.PlanBuilding` from a plan identification, and notes on how.

    One mode a DOF (3 a floor), mass-normalised. With the floors' masses and inertias (ambient),
    :math:`M = \\mathrm{diag}(m_1, m_1, J_1, \\ldots)` and the shapes made M-orthonormal (Löwdin,
    the nearest such; the change is a note), then

    .. math::

        K = M \\Phi \\Omega^2 \\Phi^T M, \\qquad C = M \\Phi \\, \\mathrm{diag}(2 \\zeta_r \\omega_r) \\, \\Phi^T M .

    Without them (forced, shapes from the driving point) the shapes define the mass matrix,
    :math:`M = (\\Phi \\Phi^T)^{-1}`, and :math:`K = \\Phi^{-T} \\Omega^2 \\Phi^{-1}`,
    :math:`C = \\Phi^{-T} \\mathrm{diag}(2 \\zeta_r \\omega_r) \\Phi^{-1}`, as a modal model's.
    """
    layout = result.layout
    if layout is None:
        raise InputError("identification", "is planar (one channel a floor); a plan building needs a plan layout")
    n_dofs = 3 * layout.n_floors
    if not result.mass_normalized:
        raise InputError(
            "identification", "shapes are not mass-normalised; give the floors' masses and inertias in the layout"
        )
    if result.n_modes != n_dofs:
        raise InputError(
            "identification",
            f"found {result.n_modes} mode(s) for {n_dofs} DOFs ({layout.n_floors} floors x ux, uy, rz);"
            " a plan model needs one mode a DOF",
        )
    frequencies, ratios = result.frequencies, result.damping_ratios
    diagonal = layout.mass_diagonal
    if diagonal is not None:
        shapes, change = mass_orthonormalized(result.mode_shapes, diagonal)
        building = plan_building_from_modal(
            frequencies,
            shapes,
            list(ratios),
            masses=list(layout.masses),
            inertias=list(layout.inertias),
            plan=layout.plan,
        )
        notes = (f"shapes made orthonormal to diag(m, m, J) (Löwdin): each moved by at most {100 * change:.2g} %",)
        return building, notes
    inverse = np.linalg.inv(result.mode_shapes)
    omega = 2.0 * np.pi * frequencies
    mass = inverse.T @ inverse
    stiffness = inverse.T @ np.diag(omega**2) @ inverse
    damping = inverse.T @ np.diag(2.0 * ratios * omega) @ inverse
    building = plan_building_from_matrices(
        0.5 * (mass + mass.T),
        0.5 * (stiffness + stiffness.T),
        canonical_dof_names(layout.n_floors),
        damping=0.5 * (damping + damping.T),
        plan=layout.plan,
    )
    return building, ("mass matrix from the driving-point shapes, M = (Phi Phi^T)^-1",)
