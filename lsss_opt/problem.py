"""Problem files: a building, a record, a shaker and design settings, in TOML.

Keys and their meanings (paths are relative to the file)::

    title = "..."
    [building]
    model = "modal" | "matrices" | "shear"
    # modal:    frequencies [Hz], mode_shapes (row a floor, bottom to roof),
    #           damping, and mass_normalized_unit = "kip*s**2/in"
    #           or masses = [...] with mass_unit = "t" (normalize = true to scale shapes)
    # shear:    story_masses, mass_unit, story_stiffnesses, stiffness_unit, damping
    # matrices: mass, mass_unit, stiffness, stiffness_unit, and damping (ratio(s))
    #           or damping_matrix with damping_unit
    [ground_motion]
    file, format = "at2" | "two-column" | "single-column" | "csv", unit, scale,
    time_step (single-column), columns (csv), name
    [shaker]
    preset = "nees-ucla", floor = 3, and any field as a quantity ("15 in")
    [design]
    time_step = "0.01 s", quiet_tail = "0 s"
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .building import Building
from .errors import InputError
from .ground_motion import GroundMotion, load_record
from .shaker import Shaker
from .units import to_si, unit_factor

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["DesignSettings", "Problem", "load_problem", "problem_from_mapping"]


@dataclass(frozen=True)
class DesignSettings:
    """The ``[design]`` table.

    Attributes
    ----------
    time_step : float
        Design time step [s]; the record is resampled to it.
    quiet_tail : float
        Zeros appended to the record so the building comes to rest [s].
    """

    time_step: float
    quiet_tail: float = 0.0


@dataclass(frozen=True)
class Problem:
    """A command-design problem.

    Attributes
    ----------
    title : str
        Free text.
    building : Building
        The structure.
    record : GroundMotion
        The ground motion as recorded, scaled (its own time step).
    ground_motion : GroundMotion
        The record scaled, resampled to the design time step and padded with
        the quiet tail: the one every design works on.
    shaker : Shaker
        The shaker.
    shaker_floor : int
        Floor the shaker stands on, 1-based (the roof unless set).
    design : DesignSettings
        Design settings.
    source : Path or None
        The problem file.
    """

    title: str
    building: Building
    record: GroundMotion
    ground_motion: GroundMotion
    shaker: Shaker
    shaker_floor: int
    design: DesignSettings
    source: Path | None = None


def load_problem(path: str | Path) -> Problem:
    """Read and check a TOML problem file.

    Every error names the offending key (``building.frequencies[1]: ...``) and
    is raised before any work is done.
    """
    file = Path(path)
    if not file.is_file():
        raise InputError("problem", f"file {str(file)!r} not found")
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError("problem", f"{file} is not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise InputError("problem", f"{file} is not UTF-8 text") from None
    return problem_from_mapping(data, base_dir=file.parent, source=file)


def problem_from_mapping(data: Mapping[str, Any], *, base_dir: Path, source: Path | None = None) -> Problem:
    """A :class:`Problem` from an already-parsed mapping (see :func:`load_problem`)."""
    _known(data, "", {"title", "building", "ground_motion", "shaker", "design"})
    for section in ("building", "ground_motion", "shaker", "design"):
        if not isinstance(data.get(section), Mapping):
            raise InputError(section, f"missing [{section}] table")
    design = _design(data["design"])
    building = _building(data["building"])
    shaker = Shaker.from_mapping(data["shaker"])
    floor = building.n_floors if shaker.floor is None else shaker.floor
    building.floor_index(floor, field_name="shaker.floor")
    record = _record(data["ground_motion"], base_dir)
    ground_motion = record.resampled(design.time_step).padded(design.quiet_tail)
    return Problem(
        title=str(data.get("title", source.stem if source else "problem")),
        building=building,
        record=record,
        ground_motion=ground_motion,
        shaker=shaker,
        shaker_floor=floor,
        design=design,
        source=source,
    )


def _known(table: Mapping[str, Any], section: str, allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        name = f"{section}.{unknown[0]}" if section else unknown[0]
        raise InputError(name, f"unknown key; expected one of {', '.join(sorted(allowed))}")


def _required(table: Mapping[str, Any], section: str, key: str) -> Any:
    if key not in table:
        raise InputError(f"{section}.{key}", "missing")
    return table[key]


def _design(table: Mapping[str, Any]) -> DesignSettings:
    _known(table, "design", {"time_step", "quiet_tail"})
    time_step = to_si(_required(table, "design", "time_step"), field="design.time_step", unit="s", default_unit="s")
    if time_step <= 0:
        raise InputError("design.time_step", f"got {time_step!r} s; expected > 0")
    quiet_tail = to_si(table.get("quiet_tail", 0.0), field="design.quiet_tail", unit="s", default_unit="s")
    if quiet_tail < 0:
        raise InputError("design.quiet_tail", f"got {quiet_tail!r} s; expected >= 0")
    return DesignSettings(time_step=time_step, quiet_tail=quiet_tail)


def _unit(table: Mapping[str, Any], section: str, key: str, target: str) -> float:
    return unit_factor(_required(table, section, key), target, field=f"{section}.{key}")


def _building(table: Mapping[str, Any]) -> Building:
    model = _required(table, "building", "model")
    common = {"model", "damping"}
    if model == "modal":
        _known(
            table,
            "building",
            common | {"frequencies", "mode_shapes", "mass_normalized_unit", "masses", "mass_unit", "normalize"},
        )
        masses = None
        if "masses" in table:
            masses = np.asarray(_numbers(table["masses"], "building.masses")) * _unit(
                table, "building", "mass_unit", "kg"
            )
        unit_mass = None
        if "mass_normalized_unit" in table:
            unit_mass = unit_factor(table["mass_normalized_unit"], "kg", field="building.mass_normalized_unit")
        normalize = table.get("normalize", False)
        if not isinstance(normalize, bool):
            raise InputError("building.normalize", f"got {normalize!r}; expected true or false")
        return Building.from_modal(
            _numbers(_required(table, "building", "frequencies"), "building.frequencies"),
            _required(table, "building", "mode_shapes"),
            _damping(table),
            mass_normalized_unit=unit_mass,
            masses=masses,
            normalize=normalize,
        )
    if model == "shear":
        _known(table, "building", common | {"story_masses", "mass_unit", "story_stiffnesses", "stiffness_unit"})
        masses = np.asarray(_numbers(_required(table, "building", "story_masses"), "building.story_masses"))
        stiffnesses = np.asarray(
            _numbers(_required(table, "building", "story_stiffnesses"), "building.story_stiffnesses")
        )
        return Building.from_shear(
            masses * _unit(table, "building", "mass_unit", "kg"),
            stiffnesses * _unit(table, "building", "stiffness_unit", "N/m"),
            _damping(table),
        )
    if model == "matrices":
        _known(
            table,
            "building",
            common | {"mass", "mass_unit", "stiffness", "stiffness_unit", "damping_matrix", "damping_unit"},
        )
        mass = _matrix(_required(table, "building", "mass"), "building.mass") * _unit(
            table, "building", "mass_unit", "kg"
        )
        stiffness = _matrix(_required(table, "building", "stiffness"), "building.stiffness") * _unit(
            table, "building", "stiffness_unit", "N/m"
        )
        if "damping_matrix" in table:
            if "damping" in table:
                raise InputError("building.damping", "give damping ratio(s) or damping_matrix, not both")
            damping_matrix = _matrix(table["damping_matrix"], "building.damping_matrix") * _unit(
                table, "building", "damping_unit", "N*s/m"
            )
            return Building.from_matrices(mass, stiffness, damping=damping_matrix)
        return Building.from_matrices(mass, stiffness, damping_ratios=_damping(table))
    raise InputError("building.model", f"got {model!r}; expected 'modal', 'matrices' or 'shear'")


def _damping(table: Mapping[str, Any]) -> float | list[float]:
    value = _required(table, "building", "damping")
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    return _numbers(value, "building.damping")


def _numbers(value: Any, field_name: str) -> list[float]:
    if not isinstance(value, list) or not value:
        raise InputError(field_name, f"got {value!r}; expected a non-empty list of numbers")
    for index, item in enumerate(value):
        if isinstance(item, bool) or not isinstance(item, (int, float)):
            raise InputError(f"{field_name}[{index}]", f"got {item!r}; expected a number")
    return [float(item) for item in value]


def _matrix(value: Any, field_name: str) -> np.ndarray:
    if not isinstance(value, list) or not value:
        raise InputError(field_name, f"got {value!r}; expected a list of rows")
    rows = [_numbers(row, f"{field_name}[{index}]") for index, row in enumerate(value)]
    if len({len(row) for row in rows}) != 1:
        raise InputError(field_name, "rows have different lengths; expected a rectangular matrix")
    return np.array(rows)


def _record(table: Mapping[str, Any], base_dir: Path) -> GroundMotion:
    _known(table, "ground_motion", {"file", "format", "unit", "scale", "time_step", "columns", "name"})
    file = _required(table, "ground_motion", "file")
    if not isinstance(file, str):
        raise InputError("ground_motion.file", f"got {file!r}; expected a path")
    path = Path(file) if Path(file).is_absolute() else base_dir / file
    scale = table.get("scale", 1.0)
    if isinstance(scale, bool) or not isinstance(scale, (int, float)) or not np.isfinite(scale) or scale <= 0:
        raise InputError("ground_motion.scale", f"got {scale!r}; expected a positive number")
    record = load_record(
        path,
        format=_required(table, "ground_motion", "format"),
        unit=table.get("unit"),
        time_step=table.get("time_step"),
        columns=table.get("columns"),
        name=table.get("name"),
    )
    return record if scale == 1.0 else record.scaled(float(scale))
