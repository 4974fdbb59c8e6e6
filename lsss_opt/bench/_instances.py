"""The benchmark's problem family, each instance reproducible from its name.

Names read ``<building>-n<N>-<csi|nocsi>-<loose|binding>``:

- building: ``paper`` (the seed paper's three-story frame) or ``shear<n>`` (a
  uniform shear building of n stories, 50 t and a stiffness giving
  :math:`T_1 = 0.1\\,n` s, 5 % damping);
- N: design steps at 0.01 s; El Centro 1940 N-S is repeated to fill them, the
  last 5 s (or a tenth of the horizon, if shorter) quiet;
- csi / nocsi: the coupled model or perfect actuation;
- loose: the preset's limits times 100 (inactive); binding: the record scaled so
  that the unconstrained optimum uses 1.25 of the second-most-used limit, so at
  least two limits bind.
"""

from __future__ import annotations

import dataclasses
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..building import Building
from ..errors import InputError
from ..ground_motion import from_array
from ..problem import Problem, TrackingWeights, load_problem

__all__ = ["Instance", "build_instance", "parse_instance", "shear_building"]

_PATTERN = re.compile(r"^(paper|shear(\d+))-n(\d+)-(csi|nocsi)-(loose|binding)$")
_TIME_STEP = 0.01


@dataclass(frozen=True)
class Instance:
    """A parsed instance name."""

    name: str
    building: str
    n_stories: int
    n_steps: int
    csi: bool
    limits: str


def parse_instance(name: str) -> Instance:
    """Check and read an instance name."""
    match = _PATTERN.match(name)
    if not match:
        raise InputError(
            "--instances",
            f"got {name!r}; expected <paper|shear<n>>-n<N>-<csi|nocsi>-<loose|binding>, e.g. shear10-n5000-csi-binding",
        )
    building, stories, steps, csi, limits = match.groups()
    n_stories = 3 if building == "paper" else int(stories)
    n_steps = int(steps)
    if n_stories < 1 or n_steps < 100:
        raise InputError("--instances", f"got {name!r}; expected at least one story and 100 steps")
    return Instance(name, "paper" if building == "paper" else "shear", n_stories, n_steps, csi == "csi", limits)


def shear_building(n_stories: int) -> Building:
    """Uniform shear building: 50 t a floor, 5 % damping, stiffness for T1 = 0.1 n s."""
    mass = 50e3
    omega = 2 * math.pi / (0.1 * n_stories)
    # omega_1 = 2 sqrt(k/m) sin(pi / (2 (2n + 1))) for a uniform shear building.
    stiffness = mass * (omega / (2 * math.sin(math.pi / (2 * (2 * n_stories + 1))))) ** 2
    return Building.from_shear([mass] * n_stories, [stiffness] * n_stories, 0.05)


def build_instance(name: str, problems_dir: Path) -> Problem:
    """The :class:`~lsss_opt.Problem` an instance name stands for.

    Parameters
    ----------
    name
        Instance name.
    problems_dir
        The project's ``problems/`` folder (for the paper's file and the record).
    """
    from ..design import design_command

    instance = parse_instance(name)
    paper = load_problem(problems_dir / "yu2005_elcentro.toml")
    base = paper
    if instance.building == "shear":
        base = dataclasses.replace(paper, building=shear_building(instance.n_stories), shaker_floor=instance.n_stories)
    record = paper.record.resampled(_TIME_STEP).acceleration
    quiet = min(int(5.0 / _TIME_STEP), instance.n_steps // 10)
    active = instance.n_steps + 1 - quiet
    samples = np.concatenate([np.tile(record, int(np.ceil(active / record.size)))[:active], np.zeros(quiet)])
    motion = from_array(
        samples, time_step=_TIME_STEP, unit="m/s**2", name=f"El Centro 1940 N-S x 0.15, {instance.n_steps} steps"
    )
    n = instance.n_stories
    weights = TrackingWeights(displacement=(1.0,) * n, velocity=(0.0,) * n, acceleration=(0.0,) * n, drift=(0.0,) * n)
    design = dataclasses.replace(
        base.design, time_step=_TIME_STEP, quiet_tail=quiet * _TIME_STEP, csi=instance.csi, weights=weights
    )
    problem = dataclasses.replace(base, title=name, ground_motion=motion, design=design, scale=0.15)
    if instance.limits == "loose":
        shaker = problem.shaker.with_values(
            stroke=100 * problem.shaker.stroke, force=100 * problem.shaker.force, flow=100 * problem.shaker.flow
        )
        return dataclasses.replace(problem, shaker=shaker)
    unconstrained = design_command(problem, solver="scipy", enforce_limits=False)
    second = sorted(unconstrained.utilization.values())[-2]
    return problem.scaled(1.25 / second)
