"""A seeded random family of valid design problems, as a new user would try them.

Each problem: a shear building of 1-12 stories (story masses 20-200 t, a first
period of 0.05-0.25 s a story, 2-7 % damping, each story's mass and stiffness
varied by up to 30 %), the NEES@UCLA shaker on an upper floor, a record (one of
the repository's ``problems/data`` records cut to 4-10 s at a random start, or
a synthetic record: white noise through a Kanai-Tajimi filter of random
frequency and damping, under a build-up/decay envelope, peak 0.3 g at scale
1), a design step of 0.005-0.02 s, a 2 s quiet tail, and a record scale
log-uniform from 1e-3 to about 3x the scale at which the shaker's capacity is
reached (estimated as the designer does, :func:`capacity_scale`). Every
other setting is the default. The zero command is always feasible, so every
problem has a playable answer.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..building import Building
from ..ground_motion import GroundMotion, from_array, load_record
from ..problem import Problem, TrackingWeights, load_problem

__all__ = ["FuzzCase", "capacity_scale", "fuzz_case", "fuzz_family"]

_G = 9.80665
#: Largest record scale over the capacity scale.
_ABOVE_CAPACITY = 3.0
_SMALLEST_SCALE = 1e-3


@dataclass(frozen=True)
class FuzzCase:
    """One problem of the family and how it was drawn.

    Attributes
    ----------
    name : str
        ``fuzz<seed>-<index>``.
    problem : Problem
        Ready for :func:`~lsss_opt.design.design_command`.
    n_stories : int
        Stories.
    record : str
        Which record (file name or ``synthetic``).
    time_step : float
        Design step [s].
    scale : float
        Record scale [-] (1 = as recorded; synthetic records peak at 0.3 g).
    capacity_scale : float
        Estimated scale at which the shaker's capacity is reached [-].
    """

    name: str
    problem: Problem
    n_stories: int
    record: str
    time_step: float
    scale: float
    capacity_scale: float


def _building(rng: np.random.Generator, n: int) -> Building:
    mass = rng.uniform(20e3, 200e3)
    masses = mass * rng.uniform(0.7, 1.3, n)
    period = rng.uniform(0.05, 0.25) * n
    omega = 2 * math.pi / period
    # omega_1 = 2 sqrt(k/m) sin(pi / (2 (2n + 1))) for a uniform shear building.
    stiffness = mass * (omega / (2 * math.sin(math.pi / (2 * (2 * n + 1))))) ** 2
    return Building.from_shear(masses, stiffness * rng.uniform(0.7, 1.3, n), float(rng.uniform(0.02, 0.07)))


def _synthetic(rng: np.random.Generator, duration: float) -> GroundMotion:
    dt = 0.005
    n = int(duration / dt) + 1
    t = np.arange(n) * dt
    omega, zeta = 2 * math.pi * rng.uniform(1.0, 8.0), rng.uniform(0.3, 0.7)
    # Kanai-Tajimi: ground acceleration = 2 zeta omega x' + omega^2 x of a filtered white noise.
    noise = rng.standard_normal(n) / math.sqrt(dt)
    x = np.zeros(n)
    v = np.zeros(n)
    for k in range(n - 1):  # semi-implicit Euler, stable for omega dt << 1
        v[k + 1] = v[k] + dt * (noise[k] - 2 * zeta * omega * v[k] - omega**2 * x[k])
        x[k + 1] = x[k] + dt * v[k + 1]
    acceleration = 2 * zeta * omega * v + omega**2 * x
    rise = rng.uniform(0.1, 0.3) * duration
    envelope = np.minimum(t / rise, 1.0) ** 2 * np.exp(-np.maximum(t - 2 * rise, 0.0) / (0.3 * duration))
    acceleration *= envelope
    acceleration *= 0.3 * _G / np.max(np.abs(acceleration))
    return from_array(acceleration, time_step=dt, unit="m/s**2", name="synthetic Kanai-Tajimi")


def _records(problems_dir: Path) -> dict[str, GroundMotion]:
    data = problems_dir / "data"
    return {
        "elcentro": load_record(data / "elcentro_1940_ns_g_dt0.02.txt", format="two-column", unit="g"),
        "rsn808": load_record(data / "RSN808_LOMAP_TRI000.AT2", format="at2"),
    }


def capacity_scale(problem: Problem) -> float:
    """Record scale at which the unconstrained command is estimated to reach the
    shaker's capacity (:func:`~lsss_opt.design.estimated_utilization`) [-]."""
    from ..design import estimated_utilization

    return 1.0 / estimated_utilization(problem.at_scale(1.0))


def fuzz_case(seed: int, index: int, problems_dir: Path, *, _cache: dict | None = None) -> FuzzCase:
    """Problem ``index`` of the family ``seed`` (the same on every machine)."""
    cache = _cache if _cache is not None else {}
    if "paper" not in cache:
        cache["paper"] = load_problem(problems_dir / "yu2005_elcentro.toml")
        cache["records"] = _records(problems_dir)
    rng = np.random.default_rng([seed, index])
    n = int(rng.integers(1, 13))
    building = _building(rng, n)
    floor = int(rng.integers(max(1, (n + 1) // 2), n + 1))
    kind = str(rng.choice(["elcentro", "rsn808", "synthetic"]))
    duration = float(rng.uniform(4.0, 10.0))
    if kind == "synthetic":
        record = _synthetic(rng, duration)
    else:
        full = cache["records"][kind]
        start = float(rng.uniform(0.0, max(0.0, full.duration - duration - 1.0)))
        first = int(start / full.time_step)
        samples = full.acceleration[first : first + int(duration / full.time_step) + 1]
        record = from_array(samples, time_step=full.time_step, unit="m/s**2", name=f"{full.name} from {start:.1f} s")
    time_step = float(rng.uniform(0.005, 0.02))
    quiet = 2.0
    paper = cache["paper"]
    weights = TrackingWeights(displacement=(1.0,) * n, velocity=(0.0,) * n, acceleration=(0.0,) * n, drift=(0.0,) * n)
    design = dataclasses.replace(paper.design, time_step=time_step, quiet_tail=quiet, weights=weights)
    base = dataclasses.replace(
        paper,
        title=f"fuzz{seed}-{index}",
        building=building,
        record=record,
        ground_motion=record.resampled(time_step).padded(quiet),
        shaker_floor=floor,
        design=design,
        source=None,
        scale=1.0,
    )
    at_capacity = capacity_scale(base)
    high = _ABOVE_CAPACITY * at_capacity
    scale = float(math.exp(rng.uniform(math.log(_SMALLEST_SCALE), math.log(max(high, 2 * _SMALLEST_SCALE)))))
    return FuzzCase(
        name=f"fuzz{seed}-{index}",
        problem=base.at_scale(scale),
        n_stories=n,
        record=kind,
        time_step=time_step,
        scale=scale,
        capacity_scale=at_capacity,
    )


def fuzz_family(seed: int, count: int, problems_dir: Path) -> list[FuzzCase]:
    """Problems 0..count-1 of the family ``seed``."""
    cache: dict = {}
    return [fuzz_case(seed, index, problems_dir, _cache=cache) for index in range(count)]
