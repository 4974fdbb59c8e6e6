"""The hpipm backend against Clarabel and PIQP: whole designs, side by side, single-threaded.

Usage::

    python benchmarks/bench_hpipm.py [--repeats 3] [--solvers hpipm,clarabel,piqp] [--cases paper,shear20,paper-50k]
                                     [--out FILE.md]
    python benchmarks/bench_hpipm.py --agreement [--cases ...] [--out FILE.md]

Cases (as in ``bench_design.py``):

- ``paper``: the paper's example (``problems/yu2005_elcentro.toml``), CSI and the
  preset's limits, N = 3,618 steps of 0.01 s;
- ``shear20``: ``problems/shear20_elcentro.toml``, 20 stories (46 states), N = 5,000;
- ``paper-50k``: the paper's building, shaker and limits with El Centro repeated to N = 50,000.

Each run is ``design_command`` (build, every solve round, verification) in its own
subprocess with BLAS, OpenMP and Rayon on one thread; peak memory is that
subprocess's. Runs are interleaved (each repetition runs every case and solver
once) so that a noisy machine slows all alike; medians over repetitions, ratios
to hpipm. The objective of each design is compared with Clarabel's (a design's
second round depends on the first round's answer, so these differ by more than
the solvers do). ``--agreement`` compares the solvers on identical QPs instead:
each case's first-round QP and its second round with the inter-sample points
Clarabel's first answer calls for, Clarabel at tolerances 1e-10 against hpipm's
defaults, hpipm's point judged by the designer's own residual check.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

SINGLE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "RAYON_NUM_THREADS": "1"}
os.environ.update(SINGLE_THREAD)  # before numpy loads BLAS, in this process as in the workers


ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_design import _problem  # noqa: E402  (the cases, defined once)
from bench_least_squares import _machine  # noqa: E402


def _worker(case: str, solver: str) -> None:
    from lsss_opt.design import design_command

    problem = _problem(case)
    start = time.perf_counter()
    design = design_command(problem, solver=solver)
    total = time.perf_counter() - start
    summary = {
        "status": design.status.value,
        "n_steps": int(design.command.size - 1),
        "rounds": design.refinements + 1,
        "iterations": design.iterations,
        "build_s": design.build_time,
        "solve_s": design.solve_time,
        "verify_s": design.verify_time,
        "total_s": total,
        "objective": design.objective,
        "stationarity": design.residuals.get("stationarity"),
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }
    print(json.dumps(summary))


def designer_qp(problem):
    """The DesignQP ``design_command`` builds for ``problem`` (unit record amplitude, smoothing,
    post-roll and rate rows as the designer sets them), captured before its first solve."""
    from lsss_opt.design import design_command
    from lsss_opt.design._solve import Chain

    class _Built(Exception):
        pass

    def stop(self, design_qp, *args, **kwargs):
        raise _Built(design_qp)

    real = Chain.solve_round
    Chain.solve_round = stop
    try:
        design_command(problem, solver="clarabel")
    except _Built as built:
        return built.args[0]
    finally:
        Chain.solve_round = real
    raise RuntimeError("the designer built no QP")


def _agreement(case: str) -> list[str]:
    """The designer's own QPs of one case (both rounds), solved by Clarabel at tight tolerances and by hpipm."""
    from lsss_opt.design._setup import intersample_violations as _intersample_violations
    from lsss_opt.design._solve import accurate, residuals
    from lsss_opt.solvers import solve_qp

    problem = _problem(case)
    design_qp = designer_qp(problem)
    lines = []
    for round_ in (1, 2):
        qp = design_qp.program()
        tight = solve_qp(qp, solver="clarabel", tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10)
        result = solve_qp(qp, solver="hpipm")
        checked = residuals(qp, result)
        gap = abs(result.objective - tight.objective) / abs(tight.objective)
        lines.append(
            f"| {case} | {round_} | {qp.n_variables:,} | {qp.n_constraints:,} | {tight.raw_status}"
            f" | {result.raw_status} | {gap:.1e} | {checked['primal']:.1e} | {checked['stationarity']:.1e} |"
            f" {'yes' if accurate(checked) else 'no'} |"
        )
        # Round 2: every inter-sample excess of Clarabel's answer constrained (the designer accepts small ones).
        states, inputs = design_qp.extended(*design_qp.unscale(tight.x))
        points = _intersample_violations(design_qp, states, inputs, problem.design.fine_factor)
        if not points:
            break
        design_qp.add_intersample(points)
    return lines


def _run(case: str, solver: str) -> dict:
    command = [sys.executable, __file__, "--worker", case, solver]
    output = subprocess.run(command, capture_output=True, text=True, env={**os.environ, **SINGLE_THREAD})
    if output.returncode != 0:
        last = output.stderr.strip().splitlines()[-1] if output.stderr.strip() else output.returncode
        return {"status": f"crashed ({last})"}
    return json.loads(output.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--solvers", default="hpipm,clarabel,piqp")
    parser.add_argument("--cases", default="paper,shear20,paper-50k")
    parser.add_argument("--out", type=Path)
    parser.add_argument(
        "--agreement",
        action="store_true",
        help="instead of timing: hpipm against Clarabel at tight tolerances on each case's own QPs (both rounds)",
    )
    parser.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        _worker(*args.worker)
        return
    if args.agreement:
        lines = [
            f"Command: `python benchmarks/bench_hpipm.py --agreement --cases {args.cases}`",
            "",
            "| case | round | variables | rows | Clarabel (tol 1e-10) | hpipm | objective rel. difference"
            " | designer's primal residual | designer's stationarity | confirmed |",
            "|---|---:|---:|---:|---|---|---:|---:|---:|---|",
        ]
        for case in args.cases.split(","):
            lines += _agreement(case)
            print(lines[-1], file=sys.stderr, flush=True)
        text = "\n".join(lines)
        print(text)
        if args.out:
            args.out.write_text(text + "\n", encoding="utf-8")
        return
    solvers = args.solvers.split(",")
    cases = args.cases.split(",")
    runs: dict[tuple[str, str], list[dict]] = {(case, solver): [] for case in cases for solver in solvers}
    for repeat in range(args.repeats):
        for case in cases:
            for solver in solvers:
                result = _run(case, solver)
                runs[(case, solver)].append(result)
                print(f"{case} {solver} run {repeat + 1}/{args.repeats}: {result}", file=sys.stderr, flush=True)
    lines = [
        f"Machine: {_machine()} (shared with other jobs while measured)",
        f"Command: `python benchmarks/bench_hpipm.py --repeats {args.repeats} --solvers {args.solvers}"
        f" --cases {args.cases}` (each run single-threaded: {', '.join(f'{k}=1' for k in SINGLE_THREAD)})",
        "",
        "| case | solver | N | status | rounds | iterations | median build [s] | median solve [s]"
        " | median verify [s] | median total [s] | total / hpipm's | objective vs Clarabel's | peak RSS [MiB] |",
        "|---|---|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for case in cases:
        reference = next((r for r in runs.get((case, "clarabel"), []) if "objective" in r), None)
        base = runs.get((case, "hpipm"), [])
        base_total = statistics.median(r["total_s"] for r in base if "total_s" in r) if base else None
        for solver in solvers:
            done = [r for r in runs[(case, solver)] if "total_s" in r]
            if not done:
                lines.append(f"| {case} | {solver} | | {runs[(case, solver)][0]['status']} |" + " |" * 9)
                continue
            first = done[0]
            median = {key: statistics.median(r[key] for r in done) for key in ("build_s", "solve_s", "verify_s")}
            total = statistics.median(r["total_s"] for r in done)
            ratio = f"{total / base_total:.2f}" if base_total else ""
            gap = (
                f"{abs(first['objective'] - reference['objective']) / abs(reference['objective']):.1e}"
                if reference
                else ""
            )
            lines.append(
                f"| {case} | {solver} | {first['n_steps']:,} | {first['status']} | {first['rounds']} |"
                f" {first['iterations']} | {median['build_s']:.2f} | {median['solve_s']:.2f} |"
                f" {median['verify_s']:.2f} | {total:.2f} | {ratio} | {gap} |"
                f" {max(r['peak_rss_bytes'] for r in done) / 2**20:,.0f} |"
            )
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
