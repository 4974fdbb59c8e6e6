"""``lsss-opt bench``: the solver benchmark on the design-problem family."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..errors import InputError
from ._common import progress_printer

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    """Register ``bench`` on the CLI's subparsers."""
    parser = commands.add_parser("bench", help="solver benchmark on the design-problem family")
    parser.add_argument("--quick", action="store_true", help="two small instances, default profile (under 3 minutes)")
    parser.add_argument(
        "--out",
        default="bench-out",
        metavar="DIR",
        help="folder for results.csv, report.md, runs.jsonl (each finished run), instances.json (record scales),"
        " solve_time_vs_n.png and success_rate.png (default: bench-out)",
    )
    parser.add_argument(
        "--solvers",
        metavar="A,B",
        help="solvers (default: every installed one; --quick: the installed ones the full benchmark runs on every"
        " instance)",
    )
    parser.add_argument("--instances", metavar="A,B", help="instance names, e.g. shear10-n5000-csi-binding")
    parser.add_argument(
        "--time-limit", type=float, default=600.0, help="seconds a run with --instances/--solvers/--quick (default 600)"
    )
    parser.add_argument("--resume", action="store_true", help="continue the benchmark whose runs.jsonl is in --out")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """The handler."""
    from .._atomic import write_atomic
    from .._resources import problems_dir
    from ..bench import (
        DENSE,
        PROFILES,
        QUICK_INSTANCES,
        Run,
        benchmark_figures,
        benchmarked,
        full_plan,
        parse_instance,
        results_csv,
        results_markdown,
        run_benchmark,
        summarize,
    )
    from ..solvers import available_solvers, check_solver

    installed = available_solvers()
    quick = benchmarked("full", installed)
    solvers = args.solvers.split(",") if args.solvers else (quick if args.quick else installed)
    for solver in solvers:
        if solver != DENSE:
            check_solver(solver)
    if args.time_limit <= 0:
        raise InputError("--time-limit", f"got {args.time_limit:g}; expected a positive number of seconds")
    instances = args.instances.split(",") if args.instances else None
    for name in instances or ():
        parse_instance(name)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise InputError("--out", f"{str(out)!r} exists and is not a folder")
    if (out / "runs.jsonl").exists() and not args.resume:
        raise InputError(
            "--out", f"{str(out)!r} holds an earlier benchmark's runs.jsonl; pass --resume or another --out"
        )
    if args.quick or instances or args.solvers:
        profiles = ["default"] if args.quick else list(PROFILES)
        runs = [
            Run(name, solver, profile, args.time_limit)
            for name in instances or QUICK_INSTANCES
            for solver in solvers
            for profile in profiles
            if solver != DENSE or profile == "default"
        ]
    else:
        runs = full_plan(solvers)

    out.mkdir(parents=True, exist_ok=True)
    rows = run_benchmark(runs, problems_dir=problems_dir(), log=out, progress=progress_printer(args))
    summary = summarize(rows, time_limit=args.time_limit)
    command = "lsss-opt bench " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else "lsss-opt bench"
    for name, data in benchmark_figures(rows, summary).items():
        write_atomic(out / name, data)
    write_atomic(out / "results.csv", results_csv(rows))
    scales = json.loads((out / "instances.json").read_text()) if (out / "instances.json").exists() else None
    write_atomic(out / "report.md", results_markdown(rows, summary, command=command, shift=1.0, scales=scales))
    print(f"wrote {out / 'results.csv'} ({len(rows)} runs), {out / 'report.md'} and the plots")
    return 0
