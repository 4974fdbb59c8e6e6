"""Cost of an iteration's solve against a design's, on the same problem.

Usage::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 RAYON_NUM_THREADS=1 python benchmarks/bench_iterate.py [--repeats 3]

The paper's example (El Centro x 0.15 and x 0.3, 3,619 samples at 0.01 s):
``design_command`` is timed, its command is played on the virtual lab's
true plant (story stiffnesses -8 %, damping x 1.5, bulk modulus -25 %, flow
gain -10 %, a 2 ms valve delay, 2 % noise, recorder 0.3 s early, 200 Hz),
and ``iterate_command`` is timed on that recording. Reported: the solver time
(setup + solve, every refinement round) of each, the whole call of each, and
their ratios; medians of the repeats, measured side by side in one run.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lsss_opt import Building, load_problem  # noqa: E402
from lsss_opt.design import design_command, iterate_command  # noqa: E402
from lsss_opt.lab import Command, Plant, simulate_test  # noqa: E402


def _plant(problem):
    b, s = problem.building, problem.shaker
    return Plant(
        Building(b.mass, b.damping * 1.5, b.stiffness * 0.92, "true plant"),
        s.with_values(bulk_modulus=0.75 * s.bulk_modulus, flow_gain=0.9 * s.flow_gain, delay=0.002),
        problem.shaker_floor,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    base = load_problem(ROOT / "problems" / "yu2005_elcentro.toml")
    print(
        f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()},"
        f" numpy {np.__version__}, scipy {scipy.__version__}"
    )
    print(
        "| record scale | design solve [s] | iterate solve [s] | ratio | design call [s] | iterate call [s] | ratio |"
    )
    print("|---|---|---|---|---|---|---|")
    for scale in (0.15, 0.3):
        problem = base.at_scale(scale)
        plant = _plant(problem)
        design_solve, iterate_solve, design_call, iterate_call = [], [], [], []
        for repeat in range(args.repeats):
            start = time.perf_counter()
            design = design_command(problem)
            design_call.append(time.perf_counter() - start)
            design_solve.append(design.solve_time)
            level = 1.0 if scale < 0.2 else 0.5  # x 0.3 exceeds the true plant's force at full level
            recording = simulate_test(
                plant,
                Command(level * design.command, problem.design.time_step),
                noise=0.02,
                start_delay=0.3,
                seed=repeat,
            )
            start = time.perf_counter()
            result = iterate_command(problem, design.command, recording, floors=["a1", "a2", "a3"], run_scale=level)
            iterate_call.append(time.perf_counter() - start)
            iterate_solve.append(result.solve_time)
            assert result.updated, result.message
        ds, it = statistics.median(design_solve), statistics.median(iterate_solve)
        dc, ic = statistics.median(design_call), statistics.median(iterate_call)
        print(f"| {scale} | {ds:.2f} | {it:.2f} | {it / ds:.2f} | {dc:.2f} | {ic:.2f} | {ic / dc:.2f} |")


if __name__ == "__main__":
    main()
