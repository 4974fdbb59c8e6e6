"""The designer on a seeded random family of valid problems (issue 12): how often it gives up.

Usage::

    python benchmarks/fuzz_design.py [--seed 12] [--count 300] [--start 0] [--solvers chain,clarabel,piqp,osqp]
                                     [--out FILE.md] [--csv FILE.csv]

The family is :func:`lsss_opt.bench.fuzz_family` (shear buildings of 1-12
stories, the repository's records and synthetic filtered-noise records, steps
0.005-0.02 s, scales 1e-3 to about 3x the shaker's capacity). Each problem is
designed with the default chain (``chain``) and, for the per-backend give-up
counts, with each backend alone. A run is a give-up when no command is returned
(solver failed, inaccurate, infeasible); ``unsafe`` counts returned (verified)
commands whose independent check finds a limit exceeded, which must stay 0.
Run single-threaded::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 RAYON_NUM_THREADS=1 python benchmarks/fuzz_design.py
"""

from __future__ import annotations

import argparse
import collections
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _unsafe(case, design) -> bool:
    """A verified command the verification itself, run again here, finds over a limit."""
    from lsss_opt.design import verify_command

    if not design.verified:
        return False
    problem = case.problem
    check = verify_command(
        problem.building,
        problem.shaker,
        design.command,
        problem.design.time_step,
        shaker_floor=problem.shaker_floor,
        fine_factor=problem.design.fine_factor,
        post_roll=problem.design.post_roll,
        pade_order=problem.design.pade_order,
    )
    return not check.within_limits


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=12)
    parser.add_argument("--count", type=int, default=300)
    parser.add_argument("--start", type=int, default=0)
    parser.add_argument("--solvers", default="chain,clarabel,piqp,osqp")
    parser.add_argument("--out", type=Path)
    parser.add_argument("--csv", type=Path)
    args = parser.parse_args()

    from lsss_opt.bench import fuzz_case
    from lsss_opt.design import DesignStatus, design_command
    from lsss_opt.solvers import available_solvers

    installed = available_solvers()
    solvers = [s for s in args.solvers.split(",") if s == "chain" or s in installed]
    cache: dict = {}
    counts = {solver: collections.Counter() for solver in solvers}
    within: dict[str, collections.Counter] = collections.defaultdict(collections.Counter)
    rows = ["case,stories,record,time_step_s,scale,capacity_scale,n_steps,solver,status,final_solver,tries,seconds"]
    started = time.perf_counter()
    for index in range(args.start, args.start + args.count):
        case = fuzz_case(args.seed, index, ROOT / "problems", _cache=cache)
        for solver in solvers:
            begin = time.perf_counter()
            design = design_command(case.problem, solver=None if solver == "chain" else solver)
            seconds = time.perf_counter() - begin
            outcome = design.status
            gave_up = outcome in (DesignStatus.SOLVER_FAILED, DesignStatus.INACCURATE, DesignStatus.INFEASIBLE)
            counts[solver]["problems"] += 1
            counts[solver]["verified"] += design.verified
            counts[solver]["gave_up"] += gave_up
            counts[solver]["limits_exceeded"] += outcome is DesignStatus.LIMITS_EXCEEDED
            counts[solver]["unsafe"] += _unsafe(case, design)
            counts[solver]["seconds"] += seconds
            if gave_up:
                counts[solver][f"gave_up:{design.solver_status}"] += 1
            if solver == "chain":  # each backend's own give-ups inside the chain, from the recorded tries
                for backend in {entry.solver for entry in design.tries}:
                    rounds = {entry.round for entry in design.tries if entry.solver == backend}
                    failed = [
                        r
                        for r in rounds
                        if not any(e.confirmed for e in design.tries if e.solver == backend and e.round == r)
                    ]
                    within[backend]["tried"] += 1
                    within[backend]["gave_up"] += bool(failed)
                    for entry in design.tries:
                        if entry.solver == backend and entry.round in failed:
                            within[backend][f"status:{entry.raw_status}"] += 1
            rows.append(
                f"{case.name},{case.n_stories},{case.record},{case.time_step:.5f},{case.scale:.4g},"
                f"{case.capacity_scale:.4g},{design.command.size - 1},{solver},{outcome.value},{design.solver},"
                f"{len(design.tries)},{seconds:.2f}"
            )
            if not design.verified:
                print(f"{case.name} {solver}: {outcome.value}: {design.message}", file=sys.stderr, flush=True)
        if (index + 1 - args.start) % 10 == 0:
            print(
                f"{index + 1 - args.start}/{args.count} done, {time.perf_counter() - started:.0f} s; "
                + "; ".join(f"{s}: {counts[s]['gave_up']} give-ups" for s in solvers),
                file=sys.stderr,
                flush=True,
            )
    lines = [
        f"Command: python benchmarks/fuzz_design.py --seed {args.seed} --count {args.count} --start {args.start}"
        f" --solvers {args.solvers}",
        "",
        "| solver | problems | verified | give-ups | limits exceeded | unsafe | total time [s]"
        " | give-ups by raw status |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for solver in solvers:
        c = counts[solver]
        reasons = ", ".join(f"{key.split(':', 1)[1]} {value}" for key, value in c.items() if key.startswith("gave_up:"))
        lines.append(
            f"| {solver} | {c['problems']} | {c['verified']} | {c['gave_up']} | {c['limits_exceeded']} |"
            f" {c['unsafe']} | {c['seconds']:.0f} | {reasons or '-'} |"
        )
    if within:
        lines += [
            "",
            "Inside the default chain: problems each backend was tried on, and on how many it gave up"
            " (no confirmed optimum in a round; the next backend then took over):",
            "",
            "| backend | tried on | gave up on | raw statuses of the failed tries |",
            "|---|---:|---:|---|",
        ]
        for backend, c in within.items():
            statuses = ", ".join(f"{k.split(':', 1)[1]} {v}" for k, v in c.items() if k.startswith("status:"))
            lines.append(f"| {backend} | {c['tried']} | {c['gave_up']} | {statuses or '-'} |")
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n", encoding="utf-8")
    if args.csv:
        args.csv.write_text("\n".join(rows) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
