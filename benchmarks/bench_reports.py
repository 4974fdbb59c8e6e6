"""How long the report figures take to draw, by building height.

Usage::

    OPENBLAS_NUM_THREADS=1 python benchmarks/bench_reports.py [--floors 3,20,40] [--repeats 3]

Draws the response figures of a design or capacity report (every floor's
displacement and acceleration, 50 s at 0.01 s) for synthetic responses of
n floors, with each panel's samples thinned to its buckets' minima and maxima
(as the reports draw them) and, side by side in the same repetition, every
sample drawn; and the third-octave band demand of the envelope figure for one
command. Medians of the repetitions, one process, one thread.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

import numpy as np


def _responses(floors: int, seed: int) -> tuple[np.ndarray, dict, dict, dict]:
    time_axis = np.arange(0.0, 50.0, 0.01)
    rng = np.random.default_rng(seed)
    shape = (time_axis.size, floors)
    response = {"x": np.cumsum(rng.normal(size=shape), axis=0) * 1e-4, "a": rng.normal(size=shape)}
    reference = {"x": 1.1 * response["x"], "a": 0.9 * response["a"]}
    nrms = {f"{kind}{i + 1}": 0.1 for kind in "xa" for i in range(floors)}
    return time_axis, response, reference, nrms


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--floors", default="3,20,40")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    from lsss_opt import _figures

    print(f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print("| floors | figures | thinned [s] | every sample [s] | ratio |\n|---|---|---|---|---|")
    for floors in (int(text) for text in args.floors.split(",")):
        data = _responses(floors, floors)
        thinned, full = [], []
        for _ in range(args.repeats):
            start = time.perf_counter()
            figures = _figures.response_figures(*data, label="a command")
            thinned.append(time.perf_counter() - start)
            original = _figures.thin
            _figures.thin = lambda t, v, buckets: (t, v)  # every sample, for comparison
            try:
                start = time.perf_counter()
                _figures.response_figures(*data, label="a command")
                full.append(time.perf_counter() - start)
            finally:
                _figures.thin = original
        a, b = statistics.median(thinned), statistics.median(full)
        print(f"| {floors} | {len(figures)} | {a:.2f} | {b:.2f} | {b / a:.1f}x |")

    from lsss_opt import load_problem
    from lsss_opt._resources import example_problem_path
    from lsss_opt.capacity import envelope_demand, paper_method_demands

    problem = load_problem(example_problem_path("yu2005_elcentro"))
    least = paper_method_demands(problem)["least_squares"]
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        demand = envelope_demand(least.verification, problem.shaker, problem.design.time_step, label="ls")
        times.append(time.perf_counter() - start)
    print(
        f"\nenvelope bands of the paper's least-squares command ({demand.band_frequencies.size} third-octave bands,"
        f" {least.command.size} samples): {statistics.median(times):.3f} s"
    )


if __name__ == "__main__":
    main()
