"""The plan schema (issue 20): ``[building] model = "plan"``, shakers at plan points along directions,
the record's y component and what the design tracks in plan (:mod:`lsss_opt.plan`).

Keys (quantities with units; SI inside)::

    [building]
    model = "plan"
    plan = ["20 m", "12 m"]          # [Lx, Ly], centred on the floors' centre of mass (one vertical line)
    damping = 0.03                   # modal damping ratio(s) [-]
    [[building.floors]]              # bottom up
    mass = "60 t"
    inertia = "2720 t*m**2"          # about the centre of mass; default m (Lx^2 + Ly^2) / 12
    elements = [{at = ["0 m", "6 m"], kx = "25 MN/m"}, {at = ["10 m", "0 m"], ky = "20 MN/m"}]
    [[building.elements]]            # or elements listed apart, each naming the floor above its story
    floor = 2, at = [...], kx = ..., ky = ...
    # or from matrices over named DOFs (SI: kg, kg m^2; N/m, N/rad, N m/rad; any order, reordered):
    #   dofs = ["ux1", "uy1", "rz1", ...], mass = [[...]], stiffness = [[...]],
    #   damping = 0.03 (ratio(s)) or damping_matrix = [[...]]; plan optional
    [[shakers]]
    floor = 4, at = ["0 m", "5 m"], direction = [1, 0]   # position from the centre of mass, unit direction
    [ground_motion]
    file_y = "..."                   # the y component; format_y, unit_y, scale_y, time_step_y, columns_y, name_y
                                     # where they differ from the x component's
    [design]
    track = "corners" | "centres" | [["10 m", "6 m"], ...]   # points tracked on every floor, x and y
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..ground_motion import GroundMotion, load_record
from ..plan import PlanBuilding, PlanElement, PlanFloor, plan_building_from_floors
from ..shaker import Shaker
from ..units import to_si

__all__ = [
    "Y_KEYS",
    "check_plan_limits",
    "on_one_grid",
    "plan_building_from_table",
    "plan_design",
    "plan_shakers",
    "plan_track",
    "record_y",
]

#: The y component's keys in ``[ground_motion]``.
Y_KEYS = ("file_y", "format_y", "unit_y", "scale_y", "time_step_y", "columns_y", "name_y")

_BUILDING_KEYS = {"model", "plan", "damping", "floors", "elements"}
_MATRIX_KEYS = {"model", "plan", "damping", "dofs", "mass", "stiffness", "damping_matrix"}


def plan_building_from_table(table: Mapping[str, Any]) -> PlanBuilding:
    """The :class:`~lsss_opt.plan.PlanBuilding` of a ``[building] model = "plan"`` table."""
    if "dofs" in table:
        return _from_matrices(table)
    unknown = sorted(set(table) - _BUILDING_KEYS)
    if unknown:
        raise InputError(f"building.{unknown[0]}", f"unknown key; expected one of {', '.join(sorted(_BUILDING_KEYS))}")
    plan = None
    if "plan" in table:
        plan = _pair(table["plan"], "building.plan", "m")
    floors_value = table.get("floors")
    if not isinstance(floors_value, list) or not floors_value or not all(isinstance(f, Mapping) for f in floors_value):
        raise InputError("building.floors", f"got {floors_value!r}; expected one [[building.floors]] table a floor")
    elements: list[list[PlanElement]] = [[] for _ in floors_value]
    floors = []
    for index, floor in enumerate(floors_value):
        name = f"building.floors[{index}]"
        unknown = sorted(set(floor) - {"mass", "inertia", "elements"})
        if unknown:
            raise InputError(f"{name}.{unknown[0]}", "unknown key; expected mass, inertia, elements")
        if "mass" not in floor:
            raise InputError(f"{name}.mass", "missing")
        mass = to_si(floor["mass"], field=f"{name}.mass", unit="kg")
        inertia = None if "inertia" not in floor else to_si(floor["inertia"], field=f"{name}.inertia", unit="kg*m**2")
        for number, element in enumerate(_list(floor.get("elements", []), f"{name}.elements")):
            elements[index].append(_element(element, f"{name}.elements[{number}]", plan))
        floors.append((mass, inertia))
    for number, element in enumerate(_list(table.get("elements", []), "building.elements")):
        where = f"building.elements[{number}]"
        if not isinstance(element, Mapping) or "floor" not in element:
            raise InputError(f"{where}.floor", "missing; an element names the floor above its story (1 = bottom)")
        floor = element["floor"]
        if isinstance(floor, bool) or not isinstance(floor, int) or not 1 <= floor <= len(floors_value):
            raise InputError(
                f"{where}.floor",
                f"got {floor!r}; expected a floor 1..{len(floors_value)} (the element is on no floor of the building)",
            )
        elements[floor - 1].append(_element({k: v for k, v in element.items() if k != "floor"}, where, plan))
    damping = table.get("damping")
    if damping is None:
        raise InputError("building.damping", "missing")
    if isinstance(damping, list):
        damping = [float(value) for value in damping]
    elif isinstance(damping, bool) or not isinstance(damping, (int, float)):
        raise InputError("building.damping", f"got {damping!r}; expected a ratio or a list of ratios")
    return plan_building_from_floors(
        [PlanFloor(mass, inertia, tuple(items)) for (mass, inertia), items in zip(floors, elements, strict=True)],
        damping,
        plan=plan,
    )


def _from_matrices(table: Mapping[str, Any]) -> PlanBuilding:
    """``dofs``, ``mass``, ``stiffness`` and ``damping`` (ratios) or ``damping_matrix``, SI."""
    from ..plan import plan_building_from_matrices

    unknown = sorted(set(table) - _MATRIX_KEYS)
    if unknown:
        raise InputError(f"building.{unknown[0]}", f"unknown key; expected one of {', '.join(sorted(_MATRIX_KEYS))}")
    dofs = table["dofs"]
    if not isinstance(dofs, list) or not all(isinstance(name, str) for name in dofs):
        raise InputError("building.dofs", f"got {dofs!r}; expected DOF names such as ['ux1', 'uy1', 'rz1']")
    matrices = {}
    for key in ("mass", "stiffness", "damping_matrix"):
        if key in table:
            try:
                matrices[key] = np.array(table[key], dtype=float)
            except (TypeError, ValueError):
                raise InputError(f"building.{key}", "expected a matrix of numbers (equal-length rows)") from None
        elif key != "damping_matrix":
            raise InputError(f"building.{key}", "missing")
    if ("damping" in table) == ("damping_matrix" in table):
        raise InputError("building.damping", "give damping ratio(s) or damping_matrix, not both or neither")
    ratios = table.get("damping")
    if isinstance(ratios, list):
        ratios = [float(value) for value in ratios]
    return plan_building_from_matrices(
        matrices["mass"],
        matrices["stiffness"],
        dofs,
        damping=matrices.get("damping_matrix"),
        damping_ratios=ratios,
        plan=None if "plan" not in table else _pair(table["plan"], "building.plan", "m"),
    )


def _element(table: Any, where: str, plan: tuple[float, float] | None) -> PlanElement:
    if not isinstance(table, Mapping):
        raise InputError(where, f"got {table!r}; expected a table {{at = [x, y], kx = ..., ky = ...}}")
    unknown = sorted(set(table) - {"at", "kx", "ky"})
    if unknown:
        raise InputError(f"{where}.{unknown[0]}", "unknown key; expected at, kx, ky")
    if "at" not in table:
        raise InputError(f"{where}.at", "missing; expected the element's plan point [x, y]")
    at = _pair(table["at"], f"{where}.at", "m", positive=False)
    stiffness = {key: to_si(table[key], field=f"{where}.{key}", unit="N/m") for key in ("kx", "ky") if key in table}
    return PlanElement(at=at, **stiffness)


def plan_shakers(tables: Any, building: PlanBuilding, *, single: bool) -> tuple[tuple[Shaker, int], ...]:
    """``[shaker]`` (``single``) or ``[[shakers]]`` on a plan building: each with its ``floor`` (the roof
    by default for ``[shaker]``), ``at`` (default the centre of mass) and ``direction`` (default x)."""
    items = [tables] if single else tables
    if not isinstance(items, list) or not items or not all(isinstance(table, Mapping) for table in items):
        raise InputError("shakers", f"got {tables!r}; expected one or more [[shakers]] tables")
    placements = []
    seen: dict[tuple, int] = {}
    for index, table in enumerate(items):
        section = "shaker" if single else f"shakers[{index}]"
        floor = table.get("floor", building.n_stories if single else None)
        if floor is None:
            raise InputError(f"{section}.floor", "missing; every [[shakers]] table names its floor (1 = bottom)")
        building.floor_index(floor, field_name=f"{section}.floor")
        at = _pair(table["at"], f"{section}.at", "m", positive=False) if "at" in table else (0.0, 0.0)
        building.check_in_plan(at, field_name=f"{section}.at")
        direction = _direction(table.get("direction", [1.0, 0.0]), f"{section}.direction")
        shaker = Shaker.from_mapping({k: v for k, v in table.items() if k not in ("at", "direction")}, section=section)
        key = (int(floor), *np.round(at, 9), *np.round(direction, 12))
        if key in seen:
            raise InputError(
                f"{section}.at",
                f"the same floor, point and direction as shakers[{seen[key]}]; expected one shaker there"
                " (give one shaker with their combined capacity)",
            )
        seen[key] = index
        from dataclasses import replace

        placements.append((replace(shaker, at=at, direction=direction), int(floor)))
    return tuple(placements)


def _direction(value: Any, field_name: str) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise InputError(field_name, f"got {value!r}; expected [cx, cy], a direction in plan")
    for item in value:
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not np.isfinite(item):
            raise InputError(field_name, f"got {value!r}; expected two finite numbers [cx, cy]")
    norm = float(np.hypot(value[0], value[1]))
    if norm == 0.0:
        raise InputError(field_name, f"got {value!r}; expected a non-zero direction [cx, cy]")
    return (float(value[0]) / norm, float(value[1]) / norm)


def record_y(table: Mapping[str, Any], base_dir: Path) -> GroundMotion | None:
    """The y component from ``[ground_motion] file_y`` (None without it), scaled by ``scale_y`` (default
    the x component's ``scale``); its format, unit, time step and columns default to the x component's."""
    if "file_y" not in table:
        extra = [key for key in Y_KEYS if key in table]
        if extra:
            raise InputError(f"ground_motion.{extra[0]}", "given without ground_motion.file_y")
        return None
    file = table["file_y"]
    if not isinstance(file, str):
        raise InputError("ground_motion.file_y", f"got {file!r}; expected a path")
    path = Path(file) if Path(file).is_absolute() else base_dir / file
    if not path.is_file():
        raise InputError("ground_motion.file_y", f"file {str(path)!r} not found")

    def own(key: str) -> Any:
        return table.get(f"{key}_y", table.get(key))

    try:
        record = load_record(
            path,
            format=own("format"),
            unit=own("unit"),
            time_step=own("time_step"),
            columns=own("columns"),
            name=own("name") if "name_y" in table else None,
        )
    except InputError as exc:
        field = "ground_motion.file_y" if exc.field == "ground_motion.file" else f"{exc.field}_y"
        raise InputError(field, exc.message) from None
    scale = own("scale") if own("scale") is not None else 1.0
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not np.isfinite(scale) or scale <= 0:
        raise InputError("ground_motion.scale_y", f"got {scale!r}; expected a positive number")
    return record if scale == 1.0 else record.scaled(float(scale))


def plan_track(value: Any, building: PlanBuilding) -> tuple[tuple[float, float], ...]:
    """The plan points ``[design] track`` names [m]: ``"corners"`` (the default; needs ``plan``),
    ``"centres"`` (the centre of mass) or a list of points, each checked inside the plan."""
    if value is None or value == "corners":
        if building.plan is None:
            raise InputError("design.track", 'tracks the corners by default; give [building] plan or track = "centres"')
        return building.corners()
    if value in ("centres", "centers"):
        return ((0.0, 0.0),)
    if not isinstance(value, list) or not value:
        raise InputError("design.track", f'got {value!r}; expected "corners", "centres" or a list of [x, y] points')
    points = []
    for index, point in enumerate(value):
        at = _pair(point, f"design.track[{index}]", "m", positive=False)
        building.check_in_plan(at, field_name=f"design.track[{index}]")
        points.append(at)
    return tuple(points)


def _list(value: Any, field_name: str) -> list[Any]:
    if not isinstance(value, list):
        raise InputError(field_name, f"got {value!r}; expected a list")
    return value


def _pair(value: Any, field_name: str, unit: str, *, positive: bool = True) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise InputError(field_name, f"got {value!r}; expected two quantities [x, y] in {unit}")
    pair = tuple(to_si(item, field=f"{field_name}[{i}]", unit=unit, default_unit=unit) for i, item in enumerate(value))
    if positive and not all(item > 0 for item in pair):
        raise InputError(field_name, f"got {value!r}; expected two lengths > 0")
    return pair  # type: ignore[return-value]


def on_one_grid(
    record_x: GroundMotion, record_y: GroundMotion, time_step: float, quiet_tail: float
) -> tuple[GroundMotion, GroundMotion]:
    """Both components on the design grid: each resampled to ``time_step`` [s] (linear interpolation), the
    shorter padded with zeros to the longer's length (said in its history), then the quiet tail [s]."""
    from dataclasses import replace

    x, y = record_x.resampled(time_step), record_y.resampled(time_step)
    if record_x.time_step != record_y.time_step:
        note = f"x at {record_x.time_step:g} s and y at {record_y.time_step:g} s: both resampled to {time_step:g} s"
        x = replace(x, history=(*x.history, note))
        y = replace(y, history=(*y.history, note))
    if x.n_samples != y.n_samples:
        longer = max(x.n_samples, y.n_samples)

        def padded(component: GroundMotion, label: str, other: str) -> GroundMotion:
            extra = longer - component.n_samples
            if extra == 0:
                return component
            line = (
                f"{label} component {component.n_samples} samples, {other} {longer}: padded with {extra} zero"
                f" sample(s) to one grid"
            )
            values = np.concatenate([component.acceleration, np.zeros(extra)])
            return replace(component, acceleration=values, history=(*component.history, line))

        x, y = padded(x, "x", "y"), padded(y, "y", "x")
    return x.padded(quiet_tail), y.padded(quiet_tail)


def plan_design(design: Any, building: Any, *, has_y: bool) -> Any:
    """``[design]`` checked for the building: a plan building designs through the coupled model on its
    displacements, tracking ``design.track``'s points; a planar one takes no ``track`` and no y component."""
    from dataclasses import replace

    from ..plan import is_plan

    if not is_plan(building):
        if design.track is not None:
            raise InputError("design.track", 'tracks plan points; it needs [building] model = "plan"')
        if has_y:
            raise InputError("ground_motion.file_y", 'a y component needs a plan building ([building] model = "plan")')
        return design
    if not design.csi or design.objective != "tracking":
        raise InputError("design.csi", "a plan building is designed through the coupled model: set csi = true")
    weights = design.weights
    for key in ("velocity", "acceleration", "drift"):
        if any(getattr(weights, key)):
            raise InputError(f"design.weights.{key}", "not defined in plan yet; a plan design tracks displacements")
    if weights.base_shear:
        raise InputError("design.weights.base_shear", "not defined in plan yet; a plan design tracks displacements")
    return replace(design, track=plan_track(design.track, building))


def check_plan_limits(table: Any, building: Any) -> None:
    """Refuse the building-side limits a plan building does not define yet (a story drift ratio in plan
    would be per corner and direction; a floor acceleration per point and direction)."""
    from ..plan import is_plan

    if is_plan(building) and isinstance(table, Mapping):
        for key in ("story_drift_ratio", "floor_acceleration"):
            if key in table:
                raise InputError(
                    f"limits.{key}",
                    "not defined for a plan building yet (it would be per corner and direction); remove it",
                )
