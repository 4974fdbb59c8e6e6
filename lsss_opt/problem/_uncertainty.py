"""Uncertainty sets of a problem (``[design.uncertainty]``); their scenarios are :mod:`._scenarios`'.

A set is a box of parameter ranges, each a factor on a nominal value or an
absolute value::

    [design.uncertainty]
    stiffness = [0.9, 1.1]        # factor on K: every story (shear), every omega_i^2 (modal)
    damping = [0.03, 0.08]        # every modal damping ratio [-]
    bulk_modulus = [0.75, 1.25]   # factor on the shaker's bulk_modulus
    flow_gain = [0.9, 1.1]        # factor on flow_gain
    moving_mass = [0.98, 1.02]    # factor on moving_mass
    delay = ["0 ms", "5 ms"]      # the servovalve delay [s], units through pint
    scenarios = "vertices"        # or a count; default: the vertices up to 4 parameters, else 8
    seed = 0                      # of the quasi-random samples
    robust = "mean"               # or "worst": the objective over the scenarios
    nominal_weight = 0.5          # optional, "mean": the nominal's share of the mean (default 1 / scenarios)

or, for the building's part, the modes an identification found::

    from_identification = "identified/identification.json"
    sigmas = 2                    # each frequency and damping ratio within +/- sigmas std

A scenario is one model of the set: the nominal first, then the box's vertices
(``"vertices"``) or ``scenarios - 1`` scrambled Halton points (:mod:`scipy.stats.qmc`,
seeded). Parameters outside a scenario's table keep their nominal values.

With several shakers (``[[shakers]]``) a scenario perturbs every shaker alike: the
same factor on each one's bulk modulus, flow gain and moving mass, and the same
servovalve delay [s] on each. One lab's shakers share their oil supply and valve
type, so their errors move together, and the set keeps its dimension (and its
vertex count) whatever the number of shakers.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..building import Building
from ..errors import InputError
from ..shaker import Shaker
from ..units import to_si

__all__ = ["DEFAULT_SAMPLES", "MAX_VERTEX_PARAMETERS", "ParameterRange", "UncertaintySet", "parse_uncertainty"]

#: With more parameters than this the default is quasi-random samples, not vertices (2^4 + 1 = 17 models).
MAX_VERTEX_PARAMETERS = 4
#: Scenarios (the nominal included) when the box has too many vertices and no count is given.
DEFAULT_SAMPLES = 8
#: An identified frequency further than sigmas x std plus this share of it from the
#: building's is taken as another building's identification.
IDENTIFICATION_TOLERANCE = 0.05

_SHAKER_FACTORS = ("bulk_modulus", "flow_gain", "moving_mass")
_KEYS = {
    "stiffness", "damping", *_SHAKER_FACTORS, "delay", "scenarios", "seed", "robust",
    "from_identification", "sigmas", "nominal_weight",
}  # fmt: skip
_FIELD = "design.uncertainty"


@dataclass(frozen=True)
class ParameterRange:
    """One uncertain parameter.

    Attributes
    ----------
    name : str
        ``stiffness``, ``damping``, ``bulk_modulus``, ``flow_gain``, ``moving_mass``,
        ``delay``, or per identified mode ``frequency<i>``, ``damping<i>``.
    low, high : float
        The range, low < high: a factor [-] on the nominal value (``kind`` "factor"),
        or the value itself (``kind`` "value": damping ratios [-], delay [s]).
    kind : str
        ``"factor"`` or ``"value"``.
    nominal : float
        The nominal model's value (1 for a factor).
    unit : str
        ``"-"`` or ``"s"``.
    """

    name: str
    low: float
    high: float
    kind: str
    nominal: float
    unit: str = "-"

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types."""
        return {
            "name": self.name,
            "low": self.low,
            "high": self.high,
            "kind": self.kind,
            "nominal": self.nominal,
            "unit": self.unit,
        }


@dataclass(frozen=True)
class UncertaintySet:
    """The ``[design.uncertainty]`` table: a box of parameter ranges and how to sample it.

    Attributes
    ----------
    ranges : tuple of ParameterRange
        The box, in file order (shaker and building parameters).
    scenarios : int or str
        ``"vertices"`` or the number of scenarios, the nominal included (>= 2).
    seed : int
        Seed of the quasi-random samples.
    robust : str
        ``"mean"``: minimise the mean of the scenarios' tracking errors;
        ``"worst"``: the largest of them (an epigraph, a second-order-cone program).
    nominal_weight : float or None
        With ``"mean"``, the nominal scenario's weight in the mean, the others sharing the rest
        equally [-]; None: every scenario alike (1 / scenarios).
    from_identification : str or None
        The identification file the building's ranges came from.
    sigmas : float or None
        Standard deviations either side of each identified value.
    """

    ranges: tuple[ParameterRange, ...]
    scenarios: int | str = "vertices"
    seed: int = 0
    robust: str = "mean"
    nominal_weight: float | None = None
    from_identification: str | None = None
    sigmas: float | None = None

    @property
    def n_parameters(self) -> int:
        """Parameters of the box."""
        return len(self.ranges)

    @property
    def sampling(self) -> str:
        """``"vertices"`` or ``"halton"``."""
        return "vertices" if self.scenarios == "vertices" else "halton"

    @property
    def n_scenarios(self) -> int:
        """Models in the set, the nominal included."""
        if self.scenarios == "vertices":
            return 1 + 2**self.n_parameters
        return int(self.scenarios)

    def scenario_weights(self) -> np.ndarray:
        """Each scenario's weight in the mean objective [-], the nominal first; they sum to 1."""
        count = self.n_scenarios
        if self.nominal_weight is None:
            return np.full(count, 1.0 / count)
        return np.concatenate([[self.nominal_weight], np.full(count - 1, (1.0 - self.nominal_weight) / (count - 1))])

    def points(self) -> list[dict[str, float]]:
        """Every scenario's parameter values, the nominal first (values as :class:`ParameterRange` states them)."""
        nominal = {r.name: r.nominal for r in self.ranges}
        points = [dict(nominal)]
        if self.scenarios == "vertices":
            for corner in itertools.product((0, 1), repeat=self.n_parameters):
                points.append({r.name: (r.high if c else r.low) for r, c in zip(self.ranges, corner, strict=True)})
            return points
        from scipy.stats import qmc

        count = int(self.scenarios) - 1
        unit = qmc.Halton(d=self.n_parameters, scramble=True, seed=self.seed).random(count)
        lows = np.array([r.low for r in self.ranges])
        highs = np.array([r.high for r in self.ranges])
        for row in qmc.scale(unit, lows, highs):
            points.append({r.name: float(v) for r, v in zip(self.ranges, row, strict=True)})
        return points

    def sample_uniform(self, count: int, *, seed: int) -> list[dict[str, float]]:
        """``count`` points drawn uniformly and independently from the box (pseudo-random,
        for checking a design on plants it was not designed for)."""
        rng = np.random.default_rng(seed)
        return [{r.name: float(rng.uniform(r.low, r.high)) for r in self.ranges} for _ in range(count)]

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types."""
        return {
            "sampling": self.sampling,
            "count": self.n_scenarios,
            "seed": self.seed,
            "robust": self.robust,
            "weights": self.scenario_weights().tolist() if self.robust == "mean" else None,
            "parameters": [r.to_dict() for r in self.ranges],
            "from_identification": self.from_identification,
            "sigmas": self.sigmas,
        }


def parse_uncertainty(table: Any, *, building: Building, shaker: Shaker, base_dir: Path | str = ".") -> UncertaintySet:
    """Read and check a ``[design.uncertainty]`` table (keys in the module docstring).

    Every error names its key and is raised before any work: an empty, inverted or
    zero-width range, a factor <= 0, a damping ratio outside [0, 1), a negative
    delay, a bad count or mode, and an identification file for another building
    (its mode count or frequencies do not match the building's).
    """
    if not isinstance(table, Mapping):
        raise InputError(_FIELD, f"got {table!r}; expected a table")
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise InputError(f"{_FIELD}.{unknown[0]}", f"unknown key; expected one of {', '.join(sorted(_KEYS))}")
    ranges: list[ParameterRange] = []
    identification = table.get("from_identification")
    if identification is not None:
        for key in ("stiffness", "damping"):
            if key in table:
                raise InputError(
                    f"{_FIELD}.{key}",
                    "given with from_identification; the building's ranges come from the identification, expected"
                    " one or the other",
                )
        sigmas = _positive_number(table.get("sigmas", 2.0), f"{_FIELD}.sigmas")
        ranges += _identified_ranges(identification, sigmas, building, base_dir)
    else:
        sigmas = None
        if "sigmas" in table:
            raise InputError(f"{_FIELD}.sigmas", "given without from_identification; expected both or neither")
    modes = building.modal_properties()
    for key in ("stiffness", "damping", *_SHAKER_FACTORS, "delay"):
        if key not in table:
            continue
        field_name = f"{_FIELD}.{key}"
        if key == "delay":
            low, high = _pair(table[key], field_name, unit="s")
            if low < 0:
                raise InputError(field_name, f"got a delay of {low:g} s; expected delays >= 0")
            ranges.append(ParameterRange(key, low, high, "value", shaker.delay, "s"))
        elif key == "damping":
            low, high = _pair(table[key], field_name)
            if low < 0 or high >= 1:
                raise InputError(field_name, f"got [{low:g}, {high:g}]; expected damping ratios in [0, 1)")
            nominal = float(np.mean(modes.damping_ratios))
            ranges.append(ParameterRange(key, low, high, "value", nominal))
        else:
            low, high = _pair(table[key], field_name)
            if low <= 0:
                raise InputError(field_name, f"got a factor of {low:g}; expected factors > 0")
            ranges.append(ParameterRange(key, low, high, "factor", 1.0))
    if not ranges:
        raise InputError(
            _FIELD,
            "no uncertain parameter; expected at least one of stiffness, damping, bulk_modulus, flow_gain,"
            " moving_mass, delay or from_identification",
        )
    count = table.get("scenarios")
    if count is None:
        count = "vertices" if len(ranges) <= MAX_VERTEX_PARAMETERS else DEFAULT_SAMPLES
    elif count != "vertices" and (isinstance(count, bool) or not isinstance(count, int) or count < 2):
        raise InputError(
            f"{_FIELD}.scenarios", f'got {count!r}; expected "vertices" or a whole number >= 2 (the nominal included)'
        )
    if count == "vertices" and len(ranges) > 12:
        raise InputError(
            f"{_FIELD}.scenarios",
            f'"vertices" of {len(ranges)} parameters is {2 ** len(ranges):,} models; expected a number of samples',
        )
    seed = table.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"{_FIELD}.seed", f"got {seed!r}; expected a whole number >= 0")
    robust = table.get("robust", "mean")
    if robust not in ("mean", "worst"):
        raise InputError(f"{_FIELD}.robust", f'got {robust!r}; expected "mean" or "worst"')
    nominal_weight = table.get("nominal_weight")
    if nominal_weight is not None:
        value = nominal_weight
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0 < value <= 1:
            raise InputError(f"{_FIELD}.nominal_weight", f"got {value!r}; expected a share in (0, 1]")
        if robust != "mean":
            raise InputError(f"{_FIELD}.nominal_weight", 'given with robust = "worst"; it weights the mean')
        nominal_weight = float(value)
    return UncertaintySet(
        ranges=tuple(ranges),
        nominal_weight=nominal_weight,
        scenarios=count,
        seed=seed,
        robust=robust,
        from_identification=None if identification is None else str(identification),
        sigmas=sigmas,
    )


def _pair(value: Any, field_name: str, *, unit: str | None = None) -> tuple[float, float]:
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        what = '["0 ms", "5 ms"]' if unit else "[0.9, 1.1]"
        raise InputError(field_name, f"got {value!r}; expected a range of two values [low, high] such as {what}")
    if unit is None:
        for index, item in enumerate(value):
            if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
                raise InputError(f"{field_name}[{index}]", f"got {item!r}; expected a finite number")
        low, high = float(value[0]), float(value[1])
    else:
        low, high = (to_si(item, field=f"{field_name}[{index}]", unit=unit) for index, item in enumerate(value))
    if low > high:
        raise InputError(field_name, f"got [{low:g}, {high:g}]: an inverted range; expected low < high")
    if low == high:
        raise InputError(
            field_name,
            f"got [{low:g}, {high:g}]: an empty range; expected low < high (a known value belongs in the model)",
        )
    return low, high


def _positive_number(value: Any, field_name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InputError(field_name, f"got {value!r}; expected a number > 0")
    return float(value)


def _identified_ranges(reference: Any, sigmas: float, building: Building, base_dir: Path | str) -> list[ParameterRange]:
    """Per mode: a factor range on its frequency and a range of its damping ratio."""
    field_name = f"{_FIELD}.from_identification"
    if not isinstance(reference, str) or not reference.strip():
        raise InputError(field_name, f"got {reference!r}; expected the path of an identification.json")
    path = Path(reference) if Path(reference).is_absolute() else Path(base_dir) / reference
    if not path.is_file():
        raise InputError(field_name, f"file {str(path)!r} not found")
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        frequencies = np.asarray(data["frequencies_hz"], dtype=float)
        frequency_std = np.asarray(data["frequency_std_hz"], dtype=float)
        damping = np.asarray(data["damping_ratios"], dtype=float)
        damping_std = np.asarray(data["damping_std"], dtype=float)
        floors = list(data.get("dofs") or data.get("floors", []))  # in plan the shapes' rows are the DOFs
    except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError, ValueError) as error:
        raise InputError(
            field_name, f"{path} is not an identification.json from 'lsss-opt identify' ({error})"
        ) from None
    sizes = {frequencies.size, frequency_std.size, damping.size, damping_std.size}
    finite = all(np.all(np.isfinite(v)) for v in (frequencies, frequency_std, damping, damping_std))
    if len(sizes) != 1 or not finite:
        raise InputError(field_name, f"{path} has modes of unequal lengths or non-finite values")
    n = building.n_floors
    if floors and len(floors) != n:
        raise InputError(
            field_name,
            f"{path} identifies a building of {len(floors)} floors; the problem's building has {n}:"
            " expected the identification of this building",
        )
    if frequencies.size != n:
        raise InputError(
            field_name,
            f"{path} has {frequencies.size} mode(s); the problem's {n}-floor building needs one a floor",
        )
    model = building.modal_properties().frequencies
    spread = sigmas * frequency_std + IDENTIFICATION_TOLERANCE * frequencies
    far = np.abs(model - frequencies) > spread
    if np.any(far):
        mode = int(np.argmax(far))
        raise InputError(
            field_name,
            f"{path} identifies mode {mode + 1} at {frequencies[mode]:.4g} Hz (std {frequency_std[mode]:.2g} Hz);"
            f" the problem's building has it at {model[mode]:.4g} Hz: expected the identification of this building",
        )
    ranges = []
    for mode in range(n):
        half = sigmas * frequency_std[mode] / frequencies[mode]
        if not half > 0:
            raise InputError(field_name, f"{path} gives mode {mode + 1} no frequency uncertainty; expected std > 0")
        if half >= 1:
            raise InputError(
                field_name, f"{path}: mode {mode + 1}'s frequency minus {sigmas:g} std is <= 0; expected fewer sigmas"
            )
        ranges.append(ParameterRange(f"frequency{mode + 1}", 1 - half, 1 + half, "factor", 1.0))
    nominal_damping = building.modal_properties().damping_ratios
    for mode in range(n):
        low = max(0.0, damping[mode] - sigmas * damping_std[mode])
        high = min(0.99, damping[mode] + sigmas * damping_std[mode])
        if not high > low:
            raise InputError(field_name, f"{path} gives mode {mode + 1} no damping uncertainty; expected std > 0")
        ranges.append(ParameterRange(f"damping{mode + 1}", low, high, "value", float(nominal_damping[mode])))
    return ranges
