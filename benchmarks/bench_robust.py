"""The robust design (issue 11): its time, and its command on plants drawn from the set.

Usage::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 RAYON_NUM_THREADS=1 \\
        python benchmarks/bench_robust.py [--problem problems/yu2005_robust.toml] [--plants 50] [--seed 2005]
                                          [--scenarios 8] [--solver NAME] [--repeats 3] [--stacked]
                                          [--out FILE.md]

Designs the problem's command twice, side by side in one run: nominal (its
``[design.uncertainty]`` dropped) and robust (over the set's scenarios), and
plays both on ``--plants`` plants drawn uniformly from the set with their own
seed (not the design's scenarios) through the virtual lab
(:func:`lsss_opt.lab.simulate_test`: its own coupled model, scipy.signal,
recorded at 4 points a design step). Reports each design's wall-clock time,
its nominal NRMS, and how many plants have a stroke, force or flow peak over
the shaker's capacity, and by how much.

By default the robust QP is solved in the command alone (``design/_robust_reduced.py``);
``--repeats`` times the robust design that many times (the median is reported), and
``--stacked`` also times the stacked QP through Clarabel (``solver="clarabel"``) in the
same run, for the ratio.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lsss_opt import load_problem  # noqa: E402
from lsss_opt.design import design_command  # noqa: E402
from lsss_opt.lab import Command, Plant, simulate_test  # noqa: E402
from lsss_opt.problem import perturbed_building, perturbed_shaker  # noqa: E402


def lab_utilization(problem, command, values) -> dict[str, float]:
    """Peak / capacity of stroke, force and flow when ``command`` is played on the plant ``values``."""
    plant = Plant(
        building=perturbed_building(problem.building, values),
        shaker=perturbed_shaker(problem.shaker, values),
        shaker_floor=problem.shaker_floor,
    )
    step = problem.design.time_step
    recording = simulate_test(plant, Command(command, step), rate=4.0 / step, check_limits=False)
    shaker = plant.shaker
    return {
        name: float(np.max(np.abs(recording.channel(name)))) / capacity
        for name, capacity in (("stroke", shaker.stroke), ("force", shaker.force), ("flow", shaker.flow))
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problem", default=str(ROOT / "problems" / "yu2005_robust.toml"))
    parser.add_argument("--plants", type=int, default=50)
    parser.add_argument("--seed", type=int, default=2005)
    parser.add_argument("--scenarios", type=int, default=None)
    parser.add_argument("--solver", default=None, help="default: the QP in the command alone, then the chain")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--stacked", action="store_true", help="also time the stacked QP through clarabel")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    problem = load_problem(args.problem)
    uncertainty = problem.design.uncertainty
    if args.scenarios is not None:
        uncertainty = dataclasses.replace(uncertainty, scenarios=args.scenarios)
    nominal_problem = dataclasses.replace(problem, design=dataclasses.replace(problem.design, uncertainty=None))
    start = time.perf_counter()
    nominal = design_command(nominal_problem, solver=args.solver)
    nominal_time = time.perf_counter() - start
    times = []
    for repeat in range(max(1, args.repeats)):
        start = time.perf_counter()
        robust = design_command(
            problem, solver=args.solver, uncertainty=uncertainty, progress=print if not repeat else None
        )
        times.append(time.perf_counter() - start)
    robust_time = float(np.median(times))
    designs = [("nominal", nominal, nominal_time), ("robust", robust, robust_time)]
    if args.stacked:
        start = time.perf_counter()
        stacked = design_command(problem, solver="clarabel", uncertainty=uncertainty)
        designs.append(("robust, stacked QP (clarabel)", stacked, time.perf_counter() - start))
    plants = uncertainty.sample_uniform(args.plants, seed=args.seed)
    lines = [
        f"problem {args.problem}, margin {problem.design.margin}, {uncertainty.n_scenarios} scenarios"
        f" ({uncertainty.sampling}, seed {uncertainty.seed}, {uncertainty.robust}"
        f", nominal weight {uncertainty.scenario_weights()[0]:.3g}), solver {args.solver or 'default'}",
        f"robust design wall clock, {len(times)} run(s): " + ", ".join(f"{t:.2f}" for t in times) + " s",
        "",
        "| design | status | wall clock [s] | build / solve / verify [s] | rounds | nominal NRMS x1, x2, x3"
        f" | plants over a capacity (of {args.plants}) | worst peak / capacity |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, design, seconds in designs:
        used = [lab_utilization(problem, design.command, values) for values in plants]
        worst = np.array([max(u.values()) for u in used])
        over = int(np.sum(worst > 1.0))
        which = max(used[int(np.argmax(worst))], key=used[int(np.argmax(worst))].get)
        lines.append(
            f"| {name} | {design.status.value} | {seconds:.1f} | {design.build_time:.1f} / {design.solve_time:.1f}"
            f" / {design.verify_time:.1f} | {design.refinements + 1} | "
            + ", ".join(f"{design.nrms[f'x{i}']:.4f}" for i in (1, 2, 3))
            + f" | {over} | {worst.max():.4f} ({which}) |"
        )
    nrms_gap = max(abs(robust.nrms[f"x{i}"] - nominal.nrms[f"x{i}"]) for i in (1, 2, 3))
    lines += ["", f"largest nominal displacement-NRMS difference robust - nominal: {nrms_gap:.4f}"]
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
