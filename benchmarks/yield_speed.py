"""The SCP design of a yielding building beside the linear design of the same problem, in one run.

The paper-sized problem: three stories (30/30/25 t, 45/40/30 MN/m, 3 %), the first story Bouc-Wen
(yield drift 0.7 mm, post-yield ratio 0.1, exponent 2), the NEES@UCLA shaker on the roof, El Centro
1940 N-S x 0.1 at 0.01 s with a quiet tail to N = 4,000 steps. Each design is timed ``--repeats``
times in this process (single-threaded BLAS) and the medians are printed as a Markdown table:

    python benchmarks/yield_speed.py --repeats 3 --out /work/helpers/bench_yield.md
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import statistics
import sys
import time
from pathlib import Path

for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

from lsss_opt.design import design_command  # noqa: E402
from lsss_opt.design.nonlinear import design_nonlinear  # noqa: E402
from lsss_opt.problem import problem_from_mapping  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
PROBLEM = {
    "title": "yield speed: three stories, first story Bouc-Wen, El Centro x 0.1",
    "building": {
        "model": "shear",
        "story_masses": [30, 30, 25],
        "mass_unit": "t",
        "story_stiffnesses": [45, 40, 30],
        "stiffness_unit": "MN/m",
        "damping": 0.03,
        "hysteresis": {"stories": [1], "yield_drift": "0.7 mm", "post_yield_ratio": 0.1, "exponent": 2},
    },
    "ground_motion": {"file": "data/elcentro_1940_ns_g_dt0.02.txt", "format": "two-column", "unit": "g", "scale": 0.1},
    "shaker": {"preset": "nees-ucla", "floor": 3},
    "design": {"time_step": "0.01 s", "quiet_tail": "8.82 s"},
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=None, help="also write the table to this Markdown file")
    args = parser.parse_args()
    problem = problem_from_mapping(PROBLEM, base_dir=ROOT / "problems")
    n_steps = problem.ground_motion.n_samples - 1
    linear_times, scp_times, designs = [], [], []
    for repeat in range(args.repeats):
        tick = time.perf_counter()
        design_command(dataclasses.replace(problem, hysteresis=None))  # the elastic building
        linear_times.append(time.perf_counter() - tick)
        tick = time.perf_counter()
        design = design_nonlinear(problem)
        scp_times.append(time.perf_counter() - tick)
        designs.append(design)
        print(f"repeat {repeat + 1}: linear {linear_times[-1]:.2f} s, SCP {scp_times[-1]:.2f} s", file=sys.stderr)
    last = designs[-1]
    linear_median, scp_median = statistics.median(linear_times), statistics.median(scp_times)
    loop = [sum(step.qp_time + step.simulate_time for step in design.steps) for design in designs]
    rest = [design.design_time - design.linear_time - spent for design, spent in zip(designs, loop, strict=True)]
    lines = [
        f"# yield speed ({platform.node()}, {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs,"
        f" load {os.getloadavg()[0]:.1f})",
        "",
        f"`python benchmarks/yield_speed.py --repeats {args.repeats}`: N = {n_steps} steps, three stories, first story"
        " Bouc-Wen, El Centro x 0.1; medians of the repeats, both in this process.",
        "",
        "| design | median [s] | runs [s] | ratio |",
        "|---|---|---|---|",
        f"| linear (`design_command`) | {linear_median:.2f} | {', '.join(f'{t:.2f}' for t in linear_times)} | 1 |",
        f"| SCP (`design_nonlinear`, its own linear design, target and solve_ivp verifications included) |"
        f" {scp_median:.2f} | {', '.join(f'{t:.2f}' for t in scp_times)} | {scp_median / linear_median:.1f} |",
        f"| of which the SCP steps (linearise, QP, play) | {statistics.median(loop):.2f} |"
        f" {', '.join(f'{t:.2f}' for t in loop)} | {statistics.median(loop) / linear_median:.1f} |",
        f"| of which the target and the solve_ivp verification | {statistics.median(rest):.2f} |"
        f" {', '.join(f'{t:.2f}' for t in rest)} | {statistics.median(rest) / linear_median:.1f} |",
        "",
        f"SCP: {last.n_steps} steps taken of {len(last.steps)} tried, converged {last.converged}; status {last.status};"
        f" ductility {', '.join(f'{k} {v:.2f}' for k, v in last.ductility.items())};"
        f" NRMS {', '.join(f'{k} {v:.3f}' for k, v in last.nrms.items())}"
        f" (linear design on the yielding building {', '.join(f'{k} {v:.3f}' for k, v in last.nrms_linear.items())}).",
        "Step times (QP, simulation) [s]: "
        + ", ".join(f"({step.qp_time:.1f}, {step.simulate_time:.1f})" for step in last.steps)
        + ".",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out is not None:
        args.out.write_text(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
