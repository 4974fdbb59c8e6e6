"""The problem: a building, a record, its shakers, limits and design settings, read from a TOML file.

Walk: :func:`load_problem` (``_toml``: the file's keys, units through pint at the edge) builds a
:class:`Problem` (``_problem``: data only); its ``[design.uncertainty]`` table is an
:class:`UncertaintySet` (``_uncertainty``), whose models are :class:`Scenario` objects (``_scenarios``).
"""

from ._floors import check_one_shaker_a_floor
from ._plan import plan_shakers
from ._problem import DesignSettings, Problem, TrackingWeights
from ._scenarios import Scenario, build_scenarios, describe, perturbed_building, perturbed_shaker
from ._toml import building_and_limits, building_from_mapping, load_problem, problem_from_mapping, read_toml
from ._uncertainty import DEFAULT_SAMPLES, MAX_VERTEX_PARAMETERS, ParameterRange, UncertaintySet, parse_uncertainty

__all__ = [
    "DEFAULT_SAMPLES",
    "MAX_VERTEX_PARAMETERS",
    "DesignSettings",
    "ParameterRange",
    "Problem",
    "Scenario",
    "TrackingWeights",
    "UncertaintySet",
    "build_scenarios",
    "building_and_limits",
    "building_from_mapping",
    "check_one_shaker_a_floor",
    "describe",
    "load_problem",
    "parse_uncertainty",
    "perturbed_building",
    "perturbed_shaker",
    "plan_shakers",
    "problem_from_mapping",
    "read_toml",
]
