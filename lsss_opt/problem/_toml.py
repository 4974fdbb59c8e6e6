"""Problem files: a building, a record, a shaker and design settings, in TOML.

Keys and their meanings (paths are relative to the file)::

    title = "..."
    [building]
    model = "modal" | "matrices" | "shear"
    # or, alone:  from = "identified/building.toml"   (a file holding a complete
    #             [building] table, e.g. written by identification)
    # modal:    frequencies [Hz], mode_shapes (row a floor, bottom to roof),
    #           damping, and mass_normalized_unit = "kip*s**2/in"
    #           or masses = [...] with mass_unit = "t" (normalize = true to scale shapes)
    # shear:    story_masses, mass_unit, story_stiffnesses, stiffness_unit, damping
    # matrices: mass, mass_unit, stiffness, stiffness_unit, and damping (ratio(s))
    #           or damping_matrix with damping_unit
    # shear:    [building.hysteresis] model = "bouc-wen", yield_drift, post_yield_ratio, exponent, ...
    #           (lsss_opt.hysteresis; a design then plays the yielding building)
    # any model (or beside from): story_heights = "3.5 m" or ["4 m", "3.5 m", ...] (one a story,
    #           bottom first), needed by [limits] story_drift_ratio
    [ground_motion]
    file, format = "at2" | "two-column" | "single-column" | "csv", unit, scale,
    time_step (single-column), columns (csv), name
    [shaker]
    preset = "nees-ucla", floor = 3, and any field as a quantity ("15 in")
    # or several shakers, one [[shakers]] table each (floor required), in command order:
    #   [[shakers]]  preset = "nees-ucla", floor = 3
    #   [[shakers]]  preset = "nees-ucla", floor = 5
    [design]
    time_step = "0.01 s"          # the record is resampled to it (linear interpolation, reported)
    quiet_tail = "5 s"            # zeros appended so the building comes to rest
    csi = true                    # design through the coupled shaker-building model
    objective = "tracking"        # or "paper": Newmark explicit + Eq. 19 (needs csi = false)
    margin = 0.02                 # design limits = capacities x (1 - margin)
    regularization = 1e-6         # weight of mean (x_c / (a * stroke))^2 [-], a <= 1 the record's
                                  # amplitude factor (see DesignSettings.regularization)
    smoothing = 0.01              # weight of mean (command acceleration / a_ref)^2 [-]: keeps the
                                  # command smooth (see DesignSettings.smoothing); 0 = off
    command_rate_limit = "none"   # optional hard bound on |x_c(k) - x_c(k-1)| / time_step ("0.5 m/s")
    fine_factor = 4               # verification grid points a design step (>= 4)
    end_at_rest = true            # shaker at rest at the end: command, stroke, actuator states zero
    pade_order = 4                # Padé order for a servovalve delay
    max_refinements = 10          # rounds of inter-sample constraints
    post_roll = "2 s"             # verification keeps simulating after the end; the QP holds the limits there
    segment = "auto"              # steps a multiple-shooting segment of the QP (speed only)
    plausible_margin = true       # size each limit's margin by the sensitivity table where a plausible
                                  # plant (2 ms valve delay, moving mass +/-2 %, ...) would exceed it
    [design.weights]              # dimensionless, one value or one a floor
    displacement = 1.0, velocity = 0.0, acceleration = 0.0, drift = 0.0, base_shear = 0.0
    [limits]                      # optional building-side limits, held like the shaker's (lsss_opt.limits)
    story_drift_ratio = 0.002     # |x_i - x_{i-1}| / h_i of every story [-] (or a list, one a story)
    floor_acceleration = "0.3 g"  # absolute floor acceleration of every floor (or a list, one a floor)
    [design.uncertainty]          # optional: a robust design over a set of models (lsss_opt.problem._uncertainty)
    stiffness = [0.9, 1.1], damping = [0.03, 0.08], bulk_modulus = [0.75, 1.25], flow_gain = [0.9, 1.1],
    moving_mass = [0.98, 1.02], delay = ["0 ms", "5 ms"], scenarios = "vertices" | 8, seed = 0,
    robust = "mean" | "worst"; or from_identification = "identification.json" with sigmas = 2
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..building import Building
from ..errors import InputError
from ..ground_motion import GroundMotion, load_record
from ..limits import LimitSettings, parse_limits, parse_story_heights
from ..shaker import Shaker
from ..units import to_si, unit_factor
from ._floors import check_one_shaker_a_floor
from ._hysteresis import hysteresis_of
from ._problem import DesignSettings, Problem, TrackingWeights
from ._uncertainty import parse_uncertainty

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = [
    "building_and_limits",
    "building_from_mapping",
    "load_problem",
    "problem_from_mapping",
    "read_toml",
]


def load_problem(path: str | Path) -> Problem:
    """Read and check a TOML problem file.

    Every error names the offending key (``building.frequencies[1]: ...``) and
    is raised before any work is done.
    """
    file = Path(path)
    return problem_from_mapping(read_toml(file, field="problem"), base_dir=file.parent, source=file)


def read_toml(path: str | Path, *, field: str) -> dict[str, Any]:
    """A TOML file as a dict; a missing, non-UTF-8 or invalid file is an
    :class:`InputError` on ``field``."""
    file = Path(path)
    if not file.is_file():
        raise InputError(field, f"file {str(file)!r} not found")
    try:
        return tomllib.loads(file.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(field, f"{file} is not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise InputError(field, f"{file} is not UTF-8 text") from None


def problem_from_mapping(data: Mapping[str, Any], *, base_dir: Path, source: Path | None = None) -> Problem:
    """A :class:`Problem` from an already-parsed mapping (see :func:`load_problem`)."""
    _known(data, "", {"title", "building", "ground_motion", "shaker", "shakers", "design", "limits"})
    if "shaker" in data and "shakers" in data:
        raise InputError("shakers", "given together with [shaker]; expected [shaker] for one shaker or [[shakers]]")
    for section in ("building", "ground_motion", "shaker" if "shakers" not in data else "shakers", "design"):
        if section == "shakers" or isinstance(data.get(section), Mapping):
            continue
        raise InputError(section, f"missing [{section}] table" + (" (or [[shakers]])" if section == "shaker" else ""))
    building, limits = building_and_limits(data, base_dir=base_dir)
    hysteresis = hysteresis_of(data["building"], building)
    design = _design(data["design"], building.n_floors)
    if "shakers" in data:
        placements = _shakers(data["shakers"], building)
    else:
        shaker = Shaker.from_mapping(data["shaker"])
        floor = building.n_floors if shaker.floor is None else shaker.floor
        building.floor_index(floor, field_name="shaker.floor")
        placements = ((shaker, floor),)
    (shaker, floor), others = placements[0], placements[1:]
    if "uncertainty" in data["design"]:
        design = _with_uncertainty(design, data["design"]["uncertainty"], building, shaker, base_dir)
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
        scale=float(data["ground_motion"].get("scale", 1.0)),
        other_shakers=others,
        limits=limits,
        hysteresis=hysteresis,
    )


def building_and_limits(data: Mapping[str, Any], *, base_dir: str | Path = ".") -> tuple[Building, LimitSettings]:
    """The ``[building]`` table's :class:`Building` and the building-side limits: ``[limits]`` and
    ``[building] story_heights`` (:func:`lsss_opt.limits.parse_limits`), checked against its floors."""
    table = data["building"]
    if not isinstance(table, Mapping):
        raise InputError("building", f"got {table!r}; expected a [building] table")
    building_table = dict(table)
    heights_value = building_table.pop("story_heights", None)
    building_table.pop("hysteresis", None)  # [building.hysteresis]: read by problem/_hysteresis.py
    building = building_from_mapping(building_table, base_dir=base_dir)
    heights = () if heights_value is None else parse_story_heights(heights_value, building.n_floors)
    return building, parse_limits(data.get("limits", {}), heights, building.n_floors)


def _with_uncertainty(
    design: DesignSettings, table: Any, building: Building, shaker: Shaker, base_dir: Path
) -> DesignSettings:

    if not design.csi:
        raise InputError("design.uncertainty", "a robust design plays every model's coupled dynamics; set csi = true")
    return replace(design, uncertainty=parse_uncertainty(table, building=building, shaker=shaker, base_dir=base_dir))


def _shakers(tables: Any, building: Building) -> tuple[tuple[Shaker, int], ...]:
    """``[[shakers]]``: one table a shaker, each with its ``floor``."""
    if not isinstance(tables, list) or not tables or not all(isinstance(table, Mapping) for table in tables):
        raise InputError("shakers", f"got {tables!r}; expected one or more [[shakers]] tables")
    placements = []
    for index, table in enumerate(tables):
        section = f"shakers[{index}]"
        if "floor" not in table:
            raise InputError(f"{section}.floor", "missing; every [[shakers]] table names its floor (1 = bottom)")
        building.floor_index(table["floor"], field_name=f"{section}.floor")
        shaker = Shaker.from_mapping(table, section=section)
        placements.append((shaker, int(table["floor"])))
    check_one_shaker_a_floor([floor for _, floor in placements])
    return tuple(placements)


def _known(table: Mapping[str, Any], section: str, allowed: set[str]) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        name = f"{section}.{unknown[0]}" if section else unknown[0]
        raise InputError(name, f"unknown key; expected one of {', '.join(sorted(allowed))}")


def _required(table: Mapping[str, Any], section: str, key: str) -> Any:
    if key not in table:
        raise InputError(f"{section}.{key}", "missing")
    return table[key]


_DESIGN_KEYS = {
    "time_step", "quiet_tail", "csi", "objective", "margin", "weights", "regularization",
    "fine_factor", "end_at_rest", "pade_order", "max_refinements", "post_roll", "segment",
    "smoothing", "command_rate_limit", "uncertainty", "plausible_margin",
}  # fmt: skip


def _design(table: Mapping[str, Any], n_floors: int) -> DesignSettings:
    _known(table, "design", _DESIGN_KEYS)
    defaults = DesignSettings(time_step=1.0)
    time_step = to_si(_required(table, "design", "time_step"), field="design.time_step", unit="s", default_unit="s")
    if time_step <= 0:
        raise InputError("design.time_step", f"got {time_step!r} s; expected > 0")
    durations = {}
    for key in ("quiet_tail", "post_roll"):
        durations[key] = to_si(
            table.get(key, getattr(defaults, key)), field=f"design.{key}", unit="s", default_unit="s"
        )
        if durations[key] < 0:
            raise InputError(f"design.{key}", f"got {durations[key]!r} s; expected >= 0")
    flags = {}
    for key in ("csi", "end_at_rest", "plausible_margin"):
        flags[key] = table.get(key, getattr(defaults, key))
        if not isinstance(flags[key], bool):
            raise InputError(f"design.{key}", f"got {flags[key]!r}; expected true or false")
    objective = table.get("objective", defaults.objective)
    if objective not in ("tracking", "paper"):
        raise InputError("design.objective", f"got {objective!r}; expected 'tracking' or 'paper'")
    if objective == "paper" and flags["csi"]:
        raise InputError(
            "design.csi",
            "the paper's objective uses its perfect-actuation Newmark model (Eq. 17); set csi = false",
        )
    margin = _number(table.get("margin", defaults.margin), "design.margin")
    if not 0.0 <= margin < 1.0:
        raise InputError("design.margin", f"got {margin!r}; expected a fraction in [0, 1)")
    regularization = _number(table.get("regularization", defaults.regularization), "design.regularization")
    if regularization < 0:
        raise InputError("design.regularization", f"got {regularization!r}; expected >= 0")
    smoothing = _number(table.get("smoothing", defaults.smoothing), "design.smoothing")
    if smoothing < 0:
        raise InputError("design.smoothing", f"got {smoothing!r}; expected a weight >= 0")
    rate = table.get("command_rate_limit", "none")
    command_rate_limit = None
    if rate != "none":
        command_rate_limit = to_si(rate, field="design.command_rate_limit", unit="m/s")
        if not command_rate_limit > 0:
            raise InputError("design.command_rate_limit", f"got {rate!r}; expected a rate > 0 such as '0.5 m/s'")
        if not flags["csi"]:
            raise InputError(
                "design.command_rate_limit",
                f"got {rate!r} with csi = false; the rate bound needs the coupled model (csi = true)",
            )
    integers = {}
    for key, smallest in (("fine_factor", 4), ("pade_order", 1), ("max_refinements", 0), ("segment", 1)):
        value = table.get(key, getattr(defaults, key))
        if key == "segment" and value in (None, "auto"):
            integers[key] = None
            continue
        if isinstance(value, bool) or not isinstance(value, int) or value < smallest:
            raise InputError(f"design.{key}", f"got {value!r}; expected a whole number >= {smallest}")
        integers[key] = value
    return DesignSettings(
        time_step=time_step,
        objective=objective,
        margin=margin,
        weights=_weights(table.get("weights", {}), n_floors),
        regularization=regularization,
        smoothing=smoothing,
        command_rate_limit=command_rate_limit,
        **durations,
        **flags,
        **integers,
    )


def _number(value: Any, field_name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise InputError(field_name, f"got {value!r}; expected a finite number")
    return float(value)


def _weights(table: Any, n_floors: int) -> TrackingWeights:
    if not isinstance(table, Mapping):
        raise InputError("design.weights", f"got {table!r}; expected a table of weights")
    _known(table, "design.weights", {"displacement", "velocity", "acceleration", "drift", "base_shear"})
    per_floor = {}
    for key, default in (("displacement", 1.0), ("velocity", 0.0), ("acceleration", 0.0), ("drift", 0.0)):
        value = table.get(key, default)
        field_name = f"design.weights.{key}"
        values = [_number(value, field_name)] * n_floors if not isinstance(value, list) else _numbers(value, field_name)
        if len(values) != n_floors:
            raise InputError(field_name, f"got {len(values)} weights; expected 1 or {n_floors}, one a floor")
        if any(v < 0 for v in values):
            raise InputError(field_name, f"got {values}; expected weights >= 0")
        per_floor[key] = tuple(values)
    base_shear = _number(table.get("base_shear", 0.0), "design.weights.base_shear")
    if base_shear < 0:
        raise InputError("design.weights.base_shear", f"got {base_shear!r}; expected >= 0")
    weights = TrackingWeights(**per_floor, base_shear=base_shear)
    if (
        not any(sum(getattr(weights, key)) for key in ("displacement", "velocity", "acceleration", "drift"))
        and not base_shear
    ):
        raise InputError("design.weights", "every weight is zero; expected at least one positive weight")
    return weights


def _unit(table: Mapping[str, Any], section: str, key: str, target: str) -> float:
    return unit_factor(_required(table, section, key), target, field=f"{section}.{key}")


def building_from_mapping(table: Mapping[str, Any], *, base_dir: str | Path = ".") -> Building:
    """A :class:`Building` from a ``[building]`` table (keys in the module docstring).

    ``from = "PATH"``, alone in the table, takes the table from the ``[building]``
    table of another TOML file (PATH relative to ``base_dir``, the problem
    file's folder), e.g. the ``building.toml`` that identification writes.
    Errors inside that file name it: ``building.from (identified/building.toml):
    building.frequencies[1]: ...``.
    """
    if not isinstance(table, Mapping):
        raise InputError("building", f"got {table!r}; expected a [building] table")
    if "from" not in table:
        return _building(table)
    reference = table["from"]
    others = sorted(key for key in table if key != "from")
    if others:
        raise InputError(
            "building.from",
            f'given together with {", ".join(others)}; expected either from = "FILE" alone'
            " or a complete [building] table",
        )
    if not isinstance(reference, str) or not reference.strip():
        raise InputError("building.from", f"got {reference!r}; expected the path of a TOML file")
    path = Path(reference) if Path(reference).is_absolute() else Path(base_dir) / reference
    data = read_toml(path, field="building.from")
    inner = data.get("building")
    if not isinstance(inner, Mapping):
        raise InputError("building.from", f"{path} has no [building] table; expected one, as identification writes")
    if "from" in inner:
        raise InputError(
            "building.from", f"{path}'s [building] table uses 'from' itself; expected a complete [building] table"
        )
    try:
        building = _building(inner)
    except InputError as exc:
        raise InputError(f"building.from ({reference}): {exc.field}", exc.message) from None
    return replace(building, description=f"{building.description} (from {path})".strip())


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
