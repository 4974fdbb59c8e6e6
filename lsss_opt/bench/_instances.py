"""The benchmark's problem family, each instance reproducible from its name.

Names read ``<building>-n<N>-<csi|nocsi>-<loose|binding|weak>[-dt<ms>ms]``:

- building: ``paper`` (the seed paper's three-story frame) or ``shear<n>`` (a
  uniform shear building of n stories, 50 t and a stiffness giving
  :math:`T_1 = 0.1\\,n` s, 5 % damping);
- N: design steps at 0.01 s (or the ``-dt`` suffix's step, e.g. ``-dt5ms``,
  0.005-0.02 s as the fuzz family of :mod:`._fuzz` has them); El Centro 1940 N-S
  is repeated to fill them, the last 5 s (or a tenth of the horizon, if
  shorter) quiet;
- csi / nocsi: the coupled model or perfect actuation;
- loose: the record scaled so that the unconstrained optimum uses a tenth of
  its most-used limit over the whole horizon (the limits are in the QP,
  inactive; :func:`loose_scale`); binding: scaled until two limits bind in the
  *constrained* design (:func:`binding_scale`), found on the family's first
  1,000 steps, so every horizon of a binding family plays the same record;
  weak: a thousandth of the loose scale (a record the shaker reproduces with
  a 1e-4 of its limits: the small scales on which the designer once gave up).
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..building import Building
from ..errors import InputError, LsssError
from ..ground_motion import from_array
from ..problem import Problem, TrackingWeights, load_problem

__all__ = [
    "BINDING_HORIZON",
    "Instance",
    "binding_limits",
    "binding_scale",
    "build_instance",
    "family_key",
    "instance_scale",
    "loose_scale",
    "parse_instance",
    "shear_building",
]

_PATTERN = re.compile(r"^(paper|shear(\d+))-n(\d+)-(csi|nocsi)-(loose|binding|weak)(?:-dt(\d+(?:\.\d+)?)ms)?$")
_TIME_STEP = 0.01
#: A weak instance's record scale over its loose scale.
WEAK_FACTOR = 1e-3
#: Steps of the horizon on which the binding scale is found (the record's first 10 s, its strongest part).
BINDING_HORIZON = 1000
#: A limit binds when the verified design uses at least this fraction of it (the design margin keeps it at 0.98).
BINDING_FRACTION = 0.97
#: Loose limits: the record scaled so that the unconstrained optimum uses this fraction of its most-used limit.
LOOSE_FRACTION = 0.1


@dataclass(frozen=True)
class Instance:
    """A parsed instance name."""

    name: str
    building: str
    n_stories: int
    n_steps: int
    csi: bool
    limits: str
    time_step: float = _TIME_STEP


def parse_instance(name: str) -> Instance:
    """Check and read an instance name."""
    match = _PATTERN.match(name)
    if not match:
        raise InputError(
            "--instances",
            f"got {name!r}; expected <paper|shear<n>>-n<N>-<csi|nocsi>-<loose|binding|weak>[-dt<ms>ms],"
            " e.g. shear10-n5000-csi-binding or shear6-n2000-csi-weak-dt5ms",
        )
    building, stories, steps, csi, limits, step_ms = match.groups()
    n_stories = 3 if building == "paper" else int(stories)
    n_steps = int(steps)
    time_step = _TIME_STEP if step_ms is None else float(step_ms) / 1000.0
    if n_stories < 1 or n_steps < 100 or not 0.001 <= time_step <= 0.05:
        raise InputError("--instances", f"got {name!r}; expected at least one story, 100 steps and a step of 1-50 ms")
    kind = "paper" if building == "paper" else "shear"
    return Instance(name, kind, n_stories, n_steps, csi == "csi", limits, time_step)


def _suffix(name: str) -> tuple[list[str], str]:
    """The four dash-separated parts of a name, and its ``-dt..ms`` suffix (or "")."""
    parts = name.split("-")
    return parts[:4], ("-" + parts[4] if len(parts) > 4 else "")


def shear_building(n_stories: int) -> Building:
    """Uniform shear building: 50 t a floor, 5 % damping, stiffness for T1 = 0.1 n s."""
    mass = 50e3
    omega = 2 * math.pi / (0.1 * n_stories)
    # omega_1 = 2 sqrt(k/m) sin(pi / (2 (2n + 1))) for a uniform shear building.
    stiffness = mass * (omega / (2 * math.sin(math.pi / (2 * (2 * n_stories + 1))))) ** 2
    return Building.from_shear([mass] * n_stories, [stiffness] * n_stories, 0.05)


def family_key(name: str) -> str:
    """The part of an instance name its record scale depends on: the whole name
    for loose limits (found at the instance's own horizon); building and CSI for
    binding ones (found on the family's first 1,000 steps)."""
    (building, _steps, csi, limits), suffix = _suffix(name)
    if parse_instance(name).limits in ("loose", "weak"):
        return name
    return f"{building}-{csi}-{limits}{suffix}"


def _reference(name: str) -> Instance:
    (building, _steps, csi, limits), suffix = _suffix(name)
    return parse_instance(f"{building}-n{BINDING_HORIZON}-{csi}-{limits}{suffix}")


def _problem(instance: Instance, problems_dir: Path) -> Problem:
    """The instance at the file's scale (0.15), the preset's limits, before its record scale factor."""
    paper = load_problem(problems_dir / "yu2005_elcentro.toml")
    base = paper
    if instance.building == "shear":
        base = dataclasses.replace(paper, building=shear_building(instance.n_stories), shaker_floor=instance.n_stories)
    dt = instance.time_step
    record = paper.record.resampled(dt).acceleration
    quiet = min(int(5.0 / dt), instance.n_steps // 10)
    active = instance.n_steps + 1 - quiet
    samples = np.concatenate([np.tile(record, int(np.ceil(active / record.size)))[:active], np.zeros(quiet)])
    motion = from_array(
        samples, time_step=dt, unit="m/s**2", name=f"El Centro 1940 N-S x 0.15, {instance.n_steps} steps"
    )
    n = instance.n_stories
    weights = TrackingWeights(displacement=(1.0,) * n, velocity=(0.0,) * n, acceleration=(0.0,) * n, drift=(0.0,) * n)
    design = dataclasses.replace(base.design, time_step=dt, quiet_tail=quiet * dt, csi=instance.csi, weights=weights)
    return dataclasses.replace(base, title=instance.name, ground_motion=motion, design=design, scale=0.15)


def loose_scale(name: str, problems_dir: Path) -> float:
    """Factor on the record (over the file's 0.15) at which the unconstrained
    optimum uses :data:`LOOSE_FRACTION` of its most-used limit over the
    instance's whole horizon: the limits are in the QP but inactive. (Over a
    long repeated record the stroke drifts: 0.1 of the force on the first
    1,000 steps of the 10-story building became twice the stroke at 20,000.)"""
    from ..design import design_command
    from ._check import judge

    problem = _problem(parse_instance(name), problems_dir)
    unconstrained = design_command(problem, solver="scipy", enforce_limits=False)
    return LOOSE_FRACTION / max(judge(problem, unconstrained)[1].values())


def binding_scale(name: str, problems_dir: Path, *, progress: Callable[[str], None] | None = None) -> float:
    """Factor on the record (over the file's 0.15) at which two limits bind.

    Found on the instance's family (building, CSI) over its first
    :data:`BINDING_HORIZON` steps: start where the unconstrained optimum uses
    1.25 of its second-most-used limit, then design *with* the limits and raise
    the scale by :math:`(0.98/u_2)^{1.5}` until the second-most-used limit
    :math:`u_2` of the verified design (Clarabel's, or PIQP's where Clarabel
    stops short) reaches :data:`BINDING_FRACTION`
    (at most six designs; if it never does, the last scale is kept and the
    benchmark's ``binding_limits`` column shows what binds).
    """
    from ..design import design_command
    from ..solvers import available_solvers
    from ._backends import benchmarked
    from ._check import judge

    say = progress or (lambda _line: None)
    solvers = benchmarked("full", available_solvers())
    family = family_key(name)
    problem = _problem(_reference(name), problems_dir)
    unconstrained = design_command(problem, solver="scipy", enforce_limits=False)
    factor = 1.25 / sorted(judge(problem, unconstrained)[1].values())[-2]
    for attempt in range(6):
        scaled = problem.scaled(factor)
        # Any verified design defines the instance; PIQP steps in where Clarabel stops short.
        for solver in solvers:
            design = design_command(scaled, solver=solver)
            verified, utilization = judge(scaled, design)
            if verified:
                break
        if not verified:
            raise LsssError(f"binding scale of {family}: the design at x{factor:.3f} is {design.status.value}")
        second = sorted(utilization.values())[-2]
        say(f"binding scale of {family}: x{factor:.4g} -> second limit at {second:.3f} ({attempt + 1}/6)")
        if second >= BINDING_FRACTION:
            break
        factor *= min(4.0, (0.98 / second) ** 1.5)
    return factor


def instance_scale(name: str, problems_dir: Path, *, progress: Callable[[str], None] | None = None) -> float:
    """:func:`loose_scale`, :data:`WEAK_FACTOR` times it, or :func:`binding_scale`, as the name asks."""
    limits = parse_instance(name).limits
    if limits == "weak":
        _parts, suffix = _suffix(name)
        building, steps, csi, _limits = name.split("-")[:4]
        return WEAK_FACTOR * loose_scale(f"{building}-{steps}-{csi}-loose{suffix}", problems_dir)
    if limits == "loose":
        return loose_scale(name, problems_dir)
    return binding_scale(name, problems_dir, progress=progress)


def binding_limits(utilization: dict[str, float]) -> str:
    """The limits a verified design binds, joined by ``+`` (e.g. ``stroke+force``)."""
    names = [key.split("_")[0] for key, value in utilization.items() if value >= BINDING_FRACTION]
    return "+".join(names)


def build_instance(name: str, problems_dir: Path, *, scale_factor: float | None = None) -> Problem:
    """The :class:`~lsss_opt.Problem` an instance name stands for.

    Parameters
    ----------
    name
        Instance name.
    problems_dir
        The project's ``problems/`` folder (for the paper's file and the record).
    scale_factor
        :func:`instance_scale` of its family if already known [-] (found here otherwise).
    """
    problem = _problem(parse_instance(name), problems_dir)
    if scale_factor is None:
        scale_factor = instance_scale(name, problems_dir)
    return problem.scaled(scale_factor)
