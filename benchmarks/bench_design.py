"""The command designer against the paper's dense Eq. 23 baseline, side by side.

Usage::

    python benchmarks/bench_design.py [--repeats 3] [--solvers clarabel,piqp] [--skip-large] [--out FILE.md]
                                      [--baseline DIR] [--no-dense]

``--solvers`` takes backend names and ``chain`` (the designer's default,
``solver=None``). ``--baseline DIR`` also runs each solver with the package
from another source tree (e.g. ``git worktree add /tmp/before <commit>``),
alternating with this one in every repetition, and reports the ratio: before
and after, side by side in one run.

Cases, each run in its own subprocess (peak memory is the subprocess's own):

- ``paper``: the paper's example, CSI and the preset's limits on, 0.01 s
  (N = 3,618 steps with the 5 s quiet tail), and the dense Eq. 23 least
  squares of the paper (perfect actuation, no limits) at the same N; runs
  alternate within each repetition;
- ``paper-50k``: the same building, shaker and limits with El Centro repeated
  to N = 50,000 steps;
- ``shear20``: ``problems/shear20_elcentro.toml``, 20 stories, N = 5,000.

Times are wall clock of ``design_command`` (build, every solve round,
verification) and of the dense solve (build G, lstsq); medians over repeats.
"""

from __future__ import annotations

import argparse
import json
import resource
import statistics
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_least_squares import _machine  # noqa: E402


def _problem(case: str):
    from lsss_opt import load_problem

    if case == "shear20":
        return load_problem(ROOT / "problems" / "shear20_elcentro.toml")
    problem = load_problem(ROOT / "problems" / "yu2005_elcentro.toml")
    if case == "paper-50k":
        motion = problem.ground_motion
        repeats = int(np.ceil(50_001 / motion.n_samples))
        samples = np.tile(motion.acceleration, repeats)[:50_001]
        history = (*motion.history, f"repeated {repeats} times and cut to 50,001 samples (benchmark)")
        problem = replace(problem, ground_motion=replace(motion, acceleration=samples, history=history))
    return problem


def _worker(case: str, method: str) -> None:
    from lsss_opt import newmark_explicit, simulate, solve_dense
    from lsss_opt.design import design_command

    method = method.split(":", 1)[1] if method.startswith("before:") else method

    problem = _problem(case)
    start = time.perf_counter()
    if method == "dense":
        building, dt = problem.building, problem.design.time_step
        base = newmark_explicit(building, -building.mass @ np.ones(building.n_floors), dt)
        load = np.zeros(building.n_floors)
        load[problem.shaker_floor - 1] = -problem.shaker.moving_mass
        top = newmark_explicit(building, load, dt)
        n_steps = problem.ground_motion.n_samples - 1  # the designer's N
        reference = simulate(base, np.concatenate([[0.0], problem.ground_motion.acceleration[:n_steps]]))[1:]
        solve_dense(top, reference, max_bytes=16 * 2**30)
        summary = {"status": "solved", "n_steps": n_steps}
    else:
        design = design_command(problem, solver=None if method == "chain" else method)
        summary = {
            "status": design.status.value,
            "n_steps": int(design.command.size - 1),
            "rounds": design.refinements + 1,
            "solve_s": design.solve_time,
            "utilization": design.utilization,
            "nrms_x_max": max(v for k, v in design.nrms.items() if k.startswith("x")) if design.nrms else None,
        }
    summary["total_s"] = time.perf_counter() - start
    summary["peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    print(json.dumps(summary))


def _run(case: str, method: str, baseline: Path | None = None) -> dict:
    import os

    command = [sys.executable, __file__, "--worker", case, method]
    tree = baseline if method.startswith("before:") else ROOT
    environment = {**os.environ, "PYTHONPATH": str(tree)}
    output = subprocess.run(command, capture_output=True, text=True, env=environment)
    if output.returncode != 0:
        return {"status": f"crashed ({output.stderr.strip().splitlines()[-1] if output.stderr else output.returncode})"}
    return json.loads(output.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--solvers", default="clarabel,piqp")
    parser.add_argument("--skip-large", action="store_true", help="only the paper's example")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--baseline", type=Path, help="source tree of the 'before' package")
    parser.add_argument("--no-dense", action="store_true", help="leave out the dense Eq. 23 baseline")
    parser.add_argument("--cases", help="only these cases, e.g. paper-50k (default: all)")
    parser.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        _worker(*args.worker)
        return
    solvers = args.solvers.split(",")
    before = [f"before:{s}" for s in solvers if s != "chain"] if args.baseline else []
    methods = []
    for solver in solvers:
        if before and solver != "chain":
            methods.append(f"before:{solver}")
        methods.append(solver)
    cases = [("paper", [*methods, *([] if args.no_dense else ["dense"])], args.repeats)]
    if not args.skip_large:
        cases += [("shear20", methods, args.repeats), ("paper-50k", methods, 1)]
    if args.cases:
        cases = [case for case in cases if case[0] in args.cases.split(",")]
    lines = [
        f"Machine: {_machine()}",
        f"Command: python benchmarks/bench_design.py --repeats {args.repeats} --solvers {args.solvers}"
        + (" --skip-large" if args.skip_large else "")
        + (f" --baseline {args.baseline}" if args.baseline else "")
        + (" --no-dense" if args.no_dense else "")
        + (f" --cases {args.cases}" if args.cases else ""),
        "",
        "| case | method | N | status | rounds | median total [s] | peak RSS [MiB]"
        " | utilisation (stroke, force, flow) |",
        "|---|---|---:|---|---:|---:|---:|---|",
    ]
    medians: dict[tuple[str, str], float] = {}
    for case, methods, repeats in cases:
        runs: dict[str, list[dict]] = {method: [] for method in methods}
        for repeat in range(repeats):
            for method in methods:
                result = _run(case, method, args.baseline)
                runs[method].append(result)
                print(f"{case} {method} run {repeat + 1}/{repeats}: {result}", file=sys.stderr, flush=True)
        for method in methods:
            done = [r for r in runs[method] if "total_s" in r]
            if not done:
                lines.append(f"| {case} | {method} | | {runs[method][0]['status']} | | | | |")
                continue
            median = statistics.median(r["total_s"] for r in done)
            medians[(case, method)] = median
            first = done[0]
            use = first.get("utilization")
            use_text = ", ".join(f"{v:.3f}" for v in use.values()) if use else "(no limits)"
            lines.append(
                f"| {case} | {method} | {first['n_steps']:,} | {first['status']} | {first.get('rounds', '')} |"
                f" {median:.2f} | {max(r['peak_rss_bytes'] for r in done) / 2**20:,.0f} | {use_text} |"
            )
    if ("paper", "dense") in medians:
        lines.append("")
        for solver in solvers:
            if ("paper", solver) in medians:
                ratio = medians[("paper", "dense")] / medians[("paper", solver)]
                lines.append(f"Speed-up of {solver} over the dense Eq. 23 baseline at the same N: {ratio:.1f}x")
    if before:
        lines += ["", "| case | solver | before [s] | after [s] | after / before |", "|---|---|---:|---:|---:|"]
        for case, _methods, _repeats in cases:
            for solver in solvers:
                old, new = medians.get((case, f"before:{solver}")), medians.get((case, solver))
                if old and new:
                    lines.append(f"| {case} | {solver} | {old:.2f} | {new:.2f} | {new / old:.2f} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
