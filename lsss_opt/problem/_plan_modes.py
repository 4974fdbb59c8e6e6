"""A plan building from plan modes in a problem file: the ``[building]`` identification writes in plan.

Keys (``model = "modal"`` with ``dofs``)::

    [building]
    model = "modal"
    dofs = ["ux1", "uy1", "rz1", ...]   # the rows of mode_shapes, ux, uy [m] and rz [rad] a floor
    frequencies = [...]                 # Hz, one a mode (3 a floor)
    mode_shapes = [[...], ...]          # one row a DOF, one column a mode, Phi^T M Phi = I in SI
    damping = 0.02                      # or one a mode
    masses = [...]                      # a floor (mass_unit, default kg), with
    inertias = [...]                    # a floor (inertia_unit, default kg*m**2): M = diag(m, m, J)
    # or mass_normalized_unit = "kg":   M = (Phi Phi^T)^-1 (the shapes define the mass matrix)
    plan = ["20 m", "12 m"]             # optional: the corners tracked, the shakers' bounds
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..errors import InputError
from ..plan import PlanBuilding, canonical_dof_names, plan_building_from_matrices, plan_building_from_modal
from ..units import to_si, unit_factor

__all__ = ["plan_building_from_modes_table"]

_KEYS = {
    "model", "dofs", "frequencies", "mode_shapes", "damping", "masses", "mass_unit", "inertias", "inertia_unit",
    "mass_normalized_unit", "plan",
}  # fmt: skip


def _numbers(value: Any, field: str) -> list[float]:
    if isinstance(value, str) or not isinstance(value, list) or not value:
        raise InputError(field, f"got {value!r}; expected a non-empty list of numbers")
    if not all(isinstance(item, (int, float)) and not isinstance(item, bool) for item in value):
        raise InputError(field, f"got {value!r}; expected numbers")
    return [float(item) for item in value]


def plan_building_from_modes_table(table: Mapping[str, Any]) -> PlanBuilding:
    """The :class:`~lsss_opt.plan.PlanBuilding` of a plan modal ``[building]`` table (module docstring)."""
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise InputError(f"building.{unknown[0]}", f"unknown key; expected one of {', '.join(sorted(_KEYS))}")
    dofs = table["dofs"]
    if not isinstance(dofs, list) or not dofs or len(dofs) % 3:
        raise InputError("building.dofs", f"got {dofs!r}; expected ux<i>, uy<i>, rz<i> for every floor")
    n = len(dofs) // 3
    if [str(name) for name in dofs] != list(canonical_dof_names(n)):
        raise InputError("building.dofs", f"got {dofs!r}; expected {', '.join(canonical_dof_names(n))} in this order")
    for key in ("frequencies", "mode_shapes", "damping"):
        if key not in table:
            raise InputError(f"building.{key}", "missing; a plan modal model needs frequencies, mode_shapes, damping")
    frequencies = _numbers(table["frequencies"], "building.frequencies")
    shapes = np.array(table["mode_shapes"], dtype=float)
    if shapes.shape != (3 * n, 3 * n):
        raise InputError("building.mode_shapes", f"got shape {shapes.shape}; expected ({3 * n}, {3 * n}), a row a DOF")
    damping = table["damping"]
    damping = _numbers(damping, "building.damping") if isinstance(damping, list) else damping
    plan = None
    if "plan" in table:
        value = table["plan"]
        if not isinstance(value, list) or len(value) != 2:
            raise InputError("building.plan", f"got {value!r}; expected [Lx, Ly]")
        plan = tuple(to_si(part, field="building.plan", unit="m", default_unit="m") for part in value)
    has_masses = "masses" in table or "inertias" in table
    if has_masses == ("mass_normalized_unit" in table):
        raise InputError(
            "building.masses", "give masses and inertias (M = diag(m, m, J)) or mass_normalized_unit, one of them"
        )
    if not has_masses:
        unit = unit_factor(table["mass_normalized_unit"], "kg", field="building.mass_normalized_unit")
        inverse = np.linalg.inv(shapes / np.sqrt(unit))
        omega = 2.0 * np.pi * np.asarray(frequencies)
        ratios = np.broadcast_to(np.asarray(damping, dtype=float), omega.shape)
        mass, stiffness = inverse.T @ inverse, inverse.T @ np.diag(omega**2) @ inverse
        viscous = inverse.T @ np.diag(2.0 * ratios * omega) @ inverse
        return plan_building_from_matrices(
            0.5 * (mass + mass.T), 0.5 * (stiffness + stiffness.T), canonical_dof_names(n),
            damping=0.5 * (viscous + viscous.T), plan=plan,
        )  # fmt: skip
    for key in ("masses", "inertias"):
        if key not in table:
            raise InputError(f"building.{key}", "missing; M = diag(m, m, J) needs both masses and inertias")
    masses = np.array(_numbers(table["masses"], "building.masses")) * unit_factor(
        table.get("mass_unit", "kg"), "kg", field="building.mass_unit"
    )
    inertias = np.array(_numbers(table["inertias"], "building.inertias")) * unit_factor(
        table.get("inertia_unit", "kg*m**2"), "kg*m**2", field="building.inertia_unit"
    )
    for key, values in (("masses", masses), ("inertias", inertias)):
        if values.size != n or np.any(values <= 0):
            raise InputError(f"building.{key}", f"got {values.tolist()}; expected {n} positive values, one a floor")
    return plan_building_from_modal(
        frequencies, shapes, damping, masses=list(masses), inertias=list(inertias), plan=plan
    )
