"""Buildings in plan: two horizontal directions and a torsion a floor (issue 20).

Degrees of freedom, floor-major: floor i (1-based, bottom up) has ``ux<i>``, ``uy<i>`` [m] and ``rz<i>``
[rad], at the floor's centre of mass. Every floor's centre of mass is assumed on one vertical line, so a
plan point (px, py) [m] from it is the same point in every floor's frame. A point moves

.. math::

    u_x = u_{x,i} - p_y r_{z,i}, \\qquad u_y = u_{y,i} + p_x r_{z,i},

so its location vector along a unit direction (cx, cy) is :math:`L = [c_x, c_y, p_x c_y - p_y c_x]` on
floor i's three DOFs (:meth:`PlanBuilding.location_vector`): a force F there loads the floor by
:math:`F L` and the point's motion along the direction is :math:`L^T u`. The ground's x component
drives the ``ux`` DOFs (influence :math:`r_x`), its y component the ``uy`` DOFs (:math:`r_y`):
Eq. 1 becomes :math:`M \\ddot u + C \\dot u + K u = -M (r_x \\ddot x_g + r_y \\ddot y_g)`.

A floor's mass matrix is :math:`\\mathrm{diag}(m, m, J)`, :math:`J` [kg m^2] its moment of inertia about
its centre of mass (given, or :math:`m (L_x^2 + L_y^2) / 12` for a uniform rectangle
:math:`L_x \\times L_y`). A lateral element of story i at (px, py) with stiffness :math:`k_x` [N/m]
joins floor i to floor i - 1 (floor 0 the ground) along x at that point:
:math:`K \\mathrel{+}= k_x (L_i - L_{i-1})(L_i - L_{i-1})^T` with :math:`L` the x location vectors.

The pipeline sees a :class:`PlanBuilding` as a :class:`~lsss_opt.building.Building` of 3n DOFs
(``n_floors`` counts DOFs, the design's outputs ``x<j>`` are DOF j in this order); ``n_stories``
counts floors.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .building import Building
from .errors import InputError

__all__ = [
    "PlanBuilding",
    "PlanElement",
    "PlanFloor",
    "canonical_dof_names",
    "is_plan",
    "plan_building_from_floors",
    "plan_building_from_matrices",
    "plan_building_from_modal",
]

_DOF_KINDS = ("ux", "uy", "rz")


def canonical_dof_names(n_stories: int) -> tuple[str, ...]:
    """``ux1, uy1, rz1, ux2, ...``: the DOF order of every plan model."""
    return tuple(f"{kind}{i + 1}" for i in range(n_stories) for kind in _DOF_KINDS)


@dataclass(frozen=True)
class PlanElement:
    """A lateral element of a story: at ``at`` = (px, py) [m] from the centre of mass, stiffness
    ``kx`` and/or ``ky`` [N/m] between its floor and the one below (the ground for floor 1)."""

    at: tuple[float, float]
    kx: float = 0.0
    ky: float = 0.0


@dataclass(frozen=True)
class PlanFloor:
    """A floor: mass ``mass`` [kg], moment of inertia ``inertia`` [kg m^2] about its centre of mass
    (None: from the building's plan dimensions), and the elements of the story below it."""

    mass: float
    inertia: float | None = None
    elements: tuple[PlanElement, ...] = ()


@dataclass(frozen=True)
class PlanBuilding(Building):
    """A building in plan: :class:`~lsss_opt.building.Building` matrices over the DOFs ``ux<i>, uy<i>,
    rz<i>`` a floor (module docstring).

    Attributes
    ----------
    n_stories : int
        Floors (each with three DOFs).
    plan : tuple of float or None
        The plan's dimensions (Lx, Ly) [m], centred on the centre of mass: the corners tracked by
        default and the bounds shakers must lie within. None: no outline known.
    dof_names : tuple of str
        ``ux1, uy1, rz1, ...`` in matrix order.
    """

    n_stories: int = 0
    plan: tuple[float, float] | None = None
    dof_names: tuple[str, ...] = field(default=())

    @property
    def n_dofs(self) -> int:
        """3 n."""
        return int(self.mass.shape[0])

    def floor_index(self, floor: int, *, field_name: str = "shaker.floor") -> int:
        """0-based index of a 1-based floor number (1..n_stories), checked."""
        if isinstance(floor, bool) or not isinstance(floor, (int, np.integer)):
            raise InputError(field_name, f"got {floor!r}; expected a whole floor number 1..{self.n_stories}")
        if not 1 <= floor <= self.n_stories:
            raise InputError(field_name, f"got {floor}; expected a floor number 1..{self.n_stories}")
        return int(floor) - 1

    def dof(self, name: str) -> int:
        """Index of a DOF by name (``uy3``)."""
        if name not in self.dof_names:
            raise InputError("dof", f"got {name!r}; expected one of {', '.join(self.dof_names)}")
        return self.dof_names.index(name)

    def location_vector(
        self,
        floor: int,
        at: Sequence[float] | None = None,
        direction: Sequence[float] | None = None,
        *,
        field_name: str = "shaker",
    ) -> NDArray[np.float64]:
        """:math:`L` (3n,): a point ``at`` = (px, py) [m] (default the centre of mass) of ``floor``
        along the unit ``direction`` (cx, cy) (default x): :math:`[c_x, c_y, p_x c_y - p_y c_x]` on the
        floor's DOFs."""
        index = self.floor_index(floor, field_name=f"{field_name}.floor")
        px, py = (0.0, 0.0) if at is None else (float(at[0]), float(at[1]))
        cx, cy = (1.0, 0.0) if direction is None else (float(direction[0]), float(direction[1]))
        norm = float(np.hypot(cx, cy))
        if not np.isclose(norm, 1.0, rtol=1e-9, atol=0.0):
            raise InputError(f"{field_name}.direction", f"got {[cx, cy]}; expected a unit vector")
        vector = np.zeros(self.n_dofs)
        vector[3 * index : 3 * index + 3] = (cx, cy, px * cy - py * cx)
        return vector

    def point_rows(self, floor: int, at: Sequence[float]) -> NDArray[np.float64]:
        """(2, 3n): the x and y displacement of point ``at`` [m] of ``floor`` from the DOFs."""
        return np.vstack([self.location_vector(floor, at, (1.0, 0.0)), self.location_vector(floor, at, (0.0, 1.0))])

    def ground_influence(self) -> NDArray[np.float64]:
        """(3n, 2): :math:`[r_x, r_y]`, 1 on the ``ux`` (``uy``) DOFs."""
        influence = np.zeros((self.n_dofs, 2))
        influence[0::3, 0] = 1.0
        influence[1::3, 1] = 1.0
        return influence

    def corners(self) -> tuple[tuple[float, float], ...]:
        """The plan's four corners [m] from the centre of mass: (-,-), (+,-), (+,+), (-,+)."""
        if self.plan is None:
            raise InputError("building.plan", "not given; the corners need the plan's dimensions [Lx, Ly]")
        hx, hy = self.plan[0] / 2.0, self.plan[1] / 2.0
        return ((-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy))

    def check_in_plan(self, at: Sequence[float], *, field_name: str) -> None:
        """Refuse a point outside the plan (when its outline is known)."""
        if self.plan is None:
            return
        hx, hy = self.plan[0] / 2.0, self.plan[1] / 2.0
        if abs(at[0]) > hx * (1 + 1e-12) or abs(at[1]) > hy * (1 + 1e-12):
            raise InputError(
                field_name,
                f"got [{at[0]:g} m, {at[1]:g} m]; expected a point inside the plan"
                f" (|x| <= {hx:g} m, |y| <= {hy:g} m from the centre of mass)",
            )


def is_plan(building: Building) -> bool:
    """Whether ``building`` is a plan model (three DOFs a floor)."""
    return isinstance(building, PlanBuilding)


def plan_building_from_floors(
    floors: Sequence[PlanFloor],
    damping: float | Sequence[float],
    *,
    plan: Sequence[float] | None = None,
) -> PlanBuilding:
    """A plan building from its floors and the elements of the stories below them (module docstring).

    Parameters
    ----------
    floors
        Bottom up.
    damping
        Modal damping ratio [-], one for all modes or one a mode (classical damping).
    plan
        (Lx, Ly) [m]: the inertia of a floor without one, the corners, the shakers' bounds.
    """
    if not floors:
        raise InputError("building.floors", "got no floors; expected one [[building.floors]] table a floor")
    outline = _outline(plan)
    n = len(floors)
    masses = np.zeros(3 * n)
    stiffness = np.zeros((3 * n, 3 * n))
    for index, floor in enumerate(floors):
        name = f"building.floors[{index}]"
        if not (np.isfinite(floor.mass) and floor.mass > 0):
            raise InputError(f"{name}.mass", f"got {floor.mass!r} kg; expected > 0")
        inertia = floor.inertia
        if inertia is None:
            if outline is None:
                raise InputError(f"{name}.inertia", "missing; give it or the building's plan = [Lx, Ly]")
            inertia = floor.mass * (outline[0] ** 2 + outline[1] ** 2) / 12.0
        if not (np.isfinite(inertia) and inertia > 0):
            raise InputError(f"{name}.inertia", f"got {inertia!r} kg m^2; expected > 0")
        masses[3 * index : 3 * index + 3] = (floor.mass, floor.mass, inertia)
        stiffness += _story_stiffness(floor.elements, index, n, name)
    building = _plan_from_matrices(np.diag(masses), stiffness, n, outline, damping=None, damping_ratios=damping)
    return _with_description(building, f"{n}-floor plan building from its elements")


def _story_stiffness(elements: Sequence[PlanElement], index: int, n: int, name: str) -> NDArray[np.float64]:
    """Story ``index``'s stiffness over all 3n DOFs, refused if the story alone is a mechanism."""
    if not elements:
        raise InputError(f"{name}.elements", "got none; expected the lateral elements of the story below this floor")
    local = np.zeros((3, 3))
    for number, element in enumerate(elements):
        where = f"{name}.elements[{number}]"
        px, py = element.at
        for key, k, vector in (("kx", element.kx, (1.0, 0.0, -py)), ("ky", element.ky, (0.0, 1.0, px))):
            if not (np.isfinite(k) and k >= 0):
                raise InputError(f"{where}.{key}", f"got {k!r} N/m; expected >= 0")
            local += k * np.outer(vector, vector)
        if element.kx == 0 and element.ky == 0:
            raise InputError(where, "has neither kx nor ky; expected a stiffness along x and/or y")
    values, vectors = np.linalg.eigh(local)
    if values[0] <= 1e-9 * values[-1]:
        mode = vectors[:, 0]
        what = ("a translation along x", "a translation along y", "a torsion")[int(np.argmax(np.abs(mode)))]
        raise InputError(
            f"{name}.elements",
            f"story {index + 1} is a mechanism: its stiffness is singular in {what} (its elements do not"
            " resist it, e.g. all on one line); expected elements that resist x, y and torsion",
        )
    full = np.zeros((3 * n, 3 * n))
    top = slice(3 * index, 3 * index + 3)
    full[top, top] += local
    if index > 0:
        below = slice(3 * index - 3, 3 * index)
        full[below, below] += local
        full[top, below] -= local
        full[below, top] -= local
    return full


def plan_building_from_matrices(
    mass: ArrayLike,
    stiffness: ArrayLike,
    dof_names: Sequence[str],
    *,
    damping: ArrayLike | None = None,
    damping_ratios: float | Sequence[float] | None = None,
    plan: Sequence[float] | None = None,
) -> PlanBuilding:
    """A plan building from M [kg, kg m^2], K [N/m, N m/rad, N m] (and C [N s/m ...] or modal damping
    ratios [-]) over named DOFs, ``ux<i>``, ``uy<i>``, ``rz<i>`` for every floor in any order (reordered
    floor-major)."""
    names = [str(name) for name in dof_names]
    n_dofs = len(names)
    if n_dofs == 0 or n_dofs % 3:
        raise InputError("building.dofs", f"got {n_dofs} names; expected ux<i>, uy<i>, rz<i> for every floor")
    n = n_dofs // 3
    canonical = canonical_dof_names(n)
    if sorted(names) != sorted(canonical) or len(set(names)) != n_dofs:
        unknown = sorted(set(names) - set(canonical)) or sorted(name for name in names if names.count(name) > 1)
        raise InputError("building.dofs", f"got {unknown[0]!r}; expected each of {', '.join(canonical)} once")
    order = [names.index(name) for name in canonical]

    def reordered(matrix: ArrayLike | None, field_name: str) -> NDArray[np.float64] | None:
        if matrix is None:
            return None
        values = np.asarray(matrix, dtype=float)
        if values.shape != (n_dofs, n_dofs):
            raise InputError(field_name, f"got shape {values.shape}; expected ({n_dofs}, {n_dofs}), one a DOF")
        return values[np.ix_(order, order)]

    building = _plan_from_matrices(
        reordered(mass, "building.mass"),
        reordered(stiffness, "building.stiffness"),
        n,
        _outline(plan),
        damping=reordered(damping, "building.damping"),
        damping_ratios=damping_ratios,
    )
    return _with_description(building, f"{n}-floor plan building from matrices")


def plan_building_from_modal(
    frequencies: Sequence[float],
    mode_shapes: ArrayLike,
    damping: float | Sequence[float],
    *,
    masses: Sequence[float],
    inertias: Sequence[float],
    plan: Sequence[float] | None = None,
) -> PlanBuilding:
    """A plan building from plan modes (one row a DOF in the order ``ux1, uy1, rz1, ...``, one column a
    mode, 3n of them), the floor masses [kg] and moments of inertia [kg m^2] (shapes scaled to unit
    modal mass, as :meth:`~lsss_opt.building.Building.from_modal` with ``normalize``)."""
    floor_masses = np.asarray(masses, dtype=float)
    floor_inertias = np.asarray(inertias, dtype=float)
    if floor_masses.shape != floor_inertias.shape or floor_masses.ndim != 1:
        raise InputError("building.inertias", "expected one moment of inertia a floor, as building.masses")
    diagonal = np.column_stack([floor_masses, floor_masses, floor_inertias]).ravel()
    modal = Building.from_modal(frequencies, mode_shapes, damping, masses=list(diagonal), normalize=True)
    building = _plan_from_matrices(
        modal.mass, modal.stiffness, floor_masses.size, _outline(plan), damping=modal.damping, damping_ratios=None
    )
    return _with_description(building, f"{floor_masses.size}-floor plan building from plan modes")


def _plan_from_matrices(
    mass: NDArray[np.float64] | None,
    stiffness: NDArray[np.float64] | None,
    n: int,
    outline: tuple[float, float] | None,
    *,
    damping: NDArray[np.float64] | None,
    damping_ratios: float | Sequence[float] | None,
) -> PlanBuilding:
    building = Building.from_matrices(mass, stiffness, damping=damping, damping_ratios=damping_ratios)
    return PlanBuilding(
        building.mass,
        building.damping,
        building.stiffness,
        building.description,
        building.notes,
        n_stories=n,
        plan=outline,
        dof_names=canonical_dof_names(n),
    )


def _with_description(building: PlanBuilding, description: str) -> PlanBuilding:
    from dataclasses import replace

    return replace(building, description=description)


def _outline(plan: Sequence[float] | None) -> tuple[float, float] | None:
    if plan is None:
        return None
    values = tuple(float(value) for value in plan)
    if len(values) != 2 or not all(np.isfinite(value) and value > 0 for value in values):
        raise InputError("building.plan", f"got {list(plan)!r}; expected [Lx, Ly], two lengths > 0")
    return values  # type: ignore[return-value]
