"""Speed of a plan design (issue 20): the three-shaker design of ``problems/plan4_eccentric.toml``
(12 building DOFs + 3 x 5 actuator states; 39 states with the velocities) against planar five-story
single-shaker designs on the same number of design samples, side by side in one run, medians of
``--repeat`` designs each (default solver, single thread; one untimed warm-up design first): the stiff
five-story building of ``problems/shear5_stiff_elcentro.toml`` (on its limits, designed twice by its
plausible-plant margin) and the five-story building of ``problems/shear5_two_shakers.toml`` with one
shaker on the roof (x 0.05).

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/plan_speed.py [--repeat 3] [--samples 4300]
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import time
from pathlib import Path

import numpy as np

import lsss_opt
from lsss_opt.design import design_command

ROOT = Path(__file__).resolve().parents[1]


def _on_samples(problem, samples: int):
    """The problem's design grid cut (or padded with zeros) to ``samples`` samples, both components."""

    def fit(motion):
        values = motion.acceleration[:samples]
        values = np.concatenate([values, np.zeros(samples - values.size)])
        return dataclasses.replace(motion, acceleration=values)

    changes = {"ground_motion": fit(problem.ground_motion)}
    if problem.ground_motion_y is not None:
        changes["ground_motion_y"] = fit(problem.ground_motion_y)
    return dataclasses.replace(problem, **changes)


def _roof_only(problem):
    return problem.with_shakers(problem.shaker, (problem.building.n_floors,))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--samples", type=int, default=4300)
    parser.add_argument("--with-stiff", action="store_true", help="add shear5_stiff_elcentro (slow: on its limits)")
    args = parser.parse_args()
    cases = {
        "plan, 3 shakers": _on_samples(lsss_opt.load_problem(ROOT / "problems/plan4_eccentric.toml"), args.samples),
        "planar 5-story, roof": _on_samples(
            _roof_only(lsss_opt.load_problem(ROOT / "problems/shear5_two_shakers.toml")), args.samples
        ),
    }
    if args.with_stiff:
        stiff = lsss_opt.load_problem(ROOT / "problems/shear5_stiff_elcentro.toml")
        cases["planar 5-story stiff"] = _on_samples(stiff, args.samples)
    design_command(_on_samples(cases["plan, 3 shakers"], 300), progress=None)  # warm-up: imports, libraries
    times: dict[str, list[float]] = {name: [] for name in cases}
    parts: dict[str, list[tuple[float, float, float]]] = {name: [] for name in cases}
    states: dict[str, int] = {}
    verified: dict[str, bool] = {}
    for _ in range(args.repeat):  # interleaved, so both see the same machine load
        for name, problem in cases.items():
            start = time.perf_counter()
            design = design_command(problem, progress=None)
            times[name].append(time.perf_counter() - start)
            parts[name].append((design.build_time, design.solve_time, design.verify_time))
            verified[name] = design.verified
            states[name] = len(lsss_opt.model.build_design_model(problem).state_names)
    print(f"machine: {platform.machine()} {platform.processor() or ''} python {platform.python_version()}")
    print(f"N = {args.samples} design samples, medians of {args.repeat}")
    print(f"{'case':<22} {'states':>6} {'median [s]':>10} {'build/solve/verify [s]':>23}  {'all [s]':<22} verified")
    for name in cases:
        runs = ", ".join(f"{value:.2f}" for value in times[name])
        split = "/".join(f"{statistics.median(p[i] for p in parts[name]):.2f}" for i in range(3))
        median = statistics.median(times[name])
        print(f"{name:<22} {states[name]:>6} {median:>10.2f} {split:>23}  {runs:<22} {verified[name]}")
    plan, *planar = (statistics.median(times[name]) for name in cases)
    for name, value in zip(list(cases)[1:], planar, strict=True):
        print(f"ratio plan / {name}: {plan / value:.2f} (target <= 3)")


if __name__ == "__main__":
    main()
