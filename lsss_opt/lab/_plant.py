"""The plant of the virtual lab: the true building and shaker."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..building import Building
from ..errors import InputError
from ..hysteresis import Hysteresis, parse_hysteresis, story_stiffnesses
from ..limits import LimitSettings
from ..problem import Problem, building_and_limits, plan_shakers, read_toml
from ..shaker import Shaker


@dataclass(frozen=True)
class Plant:
    """The truth a virtual test is run on.

    Attributes
    ----------
    building : Building
        The building as it really is (it may differ from any design model).
    shaker : Shaker or None
        The shaker on it; None for a building without one (ambient tests only).
    shaker_floor : int
        Floor the shaker stands on, 1-based (the roof unless set).
    source : str
        Where it came from.
    limits : LimitSettings
        The building-side limits the lab's overload stop holds besides the shaker's capacities
        (``[limits]`` and ``[building] story_heights`` [m], :mod:`lsss_opt.limits`).
    hysteresis : Hysteresis or None
        ``[building.hysteresis]``: the plant's stories yield (:mod:`lsss_opt.hysteresis`) and the lab
        plays it through the nonlinear coupled model (:mod:`lsss_opt.lab._yielding`); None: linear.
    """

    building: Building
    shaker: Shaker | None = None
    shaker_floor: int | None = None
    source: str = ""
    limits: LimitSettings = field(default_factory=LimitSettings)
    hysteresis: Hysteresis | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.building, Building):
            raise InputError("plant.building", f"got {type(self.building).__name__}; expected a Building")
        if self.hysteresis is not None:
            if not isinstance(self.hysteresis, Hysteresis):
                raise InputError(
                    "plant.hysteresis", f"got {type(self.hysteresis).__name__}; expected a Hysteresis or None"
                )
            story_stiffnesses(self.building, field="plant.hysteresis")  # a building with stories
        if self.shaker is not None and not isinstance(self.shaker, Shaker):
            raise InputError("plant.shaker", f"got {type(self.shaker).__name__}; expected a Shaker or None")
        floor = self.shaker_floor
        if self.shaker is not None:
            if floor is None:
                roof = getattr(self.building, "n_stories", 0) or self.building.n_floors  # a plan building's floors
                floor = self.shaker.floor if self.shaker.floor is not None else roof
            self.building.floor_index(floor, field_name="shaker.floor")
        object.__setattr__(self, "shaker_floor", floor)

    @classmethod
    def from_problem(cls, problem: Problem) -> Plant:
        """The plant a :class:`~lsss_opt.Problem` describes (its building, shaker and shaker floor)."""
        if problem.n_shakers > 1:
            raise InputError(
                "shakers", f"got {problem.n_shakers} shakers; the virtual lab plays one shaker (give one [shaker])"
            )
        return cls(
            building=problem.building,
            shaker=problem.shaker,
            shaker_floor=problem.shaker_floor,
            source=str(problem.source) if problem.source else problem.title,
            limits=problem.limits,
            hysteresis=problem.hysteresis,
        )

    @property
    def ground_influence(self) -> np.ndarray:
        """How the ground moves each DOF: 1 on every floor; in plan along x, 1 on the ``ux`` DOFs
        (:meth:`lsss_opt.plan.PlanBuilding.ground_influence`)."""
        if hasattr(self.building, "ground_influence"):
            return self.building.ground_influence()[:, 0]
        return np.ones(self.building.n_floors)

    def require_shaker(self, what: str) -> Shaker:
        """The shaker, or an error saying that ``what`` needs one."""
        if self.shaker is None:
            raise InputError("plant", f"{self.source or 'the plant'} has no [shaker] table; {what} needs one")
        return self.shaker


def load_plant(path: str | Path) -> Plant:
    """A plant from a TOML file's ``[building]`` and ``[shaker]`` tables.

    The file is in the problem schema (:mod:`lsss_opt.problem`), so any problem
    file is a plant; ``[ground_motion]`` and ``[design]`` are not needed and,
    when present, not read. ``[shaker]`` may be left out for ambient tests of
    the building alone. ``[building] from = "..."`` works as in problems, and so does
    ``[building.hysteresis]`` (a yielding plant).
    """
    file = Path(path)
    data = read_toml(file, field="plant")
    table = data.get("building")
    if not isinstance(table, Mapping):
        raise InputError("building", f"{file} has no [building] table; expected the plant's building")
    building, limits = building_and_limits(data, base_dir=file.parent)
    shaker = None
    if "shaker" in data:
        if not isinstance(data["shaker"], Mapping):
            raise InputError("shaker", f"got {data['shaker']!r}; expected a [shaker] table")
        if hasattr(building, "n_stories"):  # in plan: the shaker's floor, point and direction
            ((shaker, floor),) = plan_shakers(data["shaker"], building, single=True)
            return Plant(building=building, shaker=shaker, shaker_floor=floor, source=str(file), limits=limits)
        shaker = Shaker.from_mapping(data["shaker"])
    hysteresis = None
    if "hysteresis" in table:
        model = table.get("model", "from" if "from" in table else None)
        hysteresis = parse_hysteresis(table["hysteresis"], n_stories=building.n_floors, building_model=model)
    return Plant(building=building, shaker=shaker, source=str(file), limits=limits, hysteresis=hysteresis)
