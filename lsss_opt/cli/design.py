"""``lsss-opt design``: a verified shaker command for a problem."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ._common import EXIT_FAILED, check_out, check_threshold, parse_setting, progress_printer

__all__ = ["DESIGN_OUTPUTS", "add_parser", "run"]

#: Every file ``design`` writes in --out; a run removes those it does not write.
DESIGN_OUTPUTS = ("design.json", "command.csv", "report.html")


def add_parser(commands: Any) -> None:
    """Register ``design`` on the CLI's subparsers."""
    parser = commands.add_parser("design", help="design a verified shaker command for a problem")
    parser.add_argument("problem", metavar="PROBLEM.toml", help="problem file")
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="folder for command.csv, design.json (and report.html)"
    )
    parser.add_argument(
        "--solver",
        default=None,
        help="QP solver, tried alone (default: the installed backends of the default chain, each in turn until one"
        " confirms an optimum; with --setting: the first of them that takes every setting, alone)",
    )
    parser.add_argument(
        "--setting", action="append", metavar="NAME=VALUE", help="solver setting, repeatable (e.g. max_iter=500)"
    )
    parser.add_argument("--report", action="store_true", help="also write report.html (figures embedded)")
    parser.add_argument(
        "--threshold", type=float, default=0.15, help="largest displacement NRMS that reproduces the record (0.15)"
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """The handler: every check before any work, nothing written on a refusal."""
    from .._atomic import write_outputs
    from ..design import (
        beyond_capacity,
        claim_line,
        design_command,
        design_report,
        design_report_html,
        fidelity_line,
        installed_chain,
        settings_backend,
        write_command_csv,
    )
    from ..problem import load_problem
    from ..solvers import check_solver

    settings = dict(parse_setting(text) for text in args.setting or [])
    if args.solver is not None:
        check_solver(args.solver, settings)
    elif settings:
        settings_backend(installed_chain(), settings)
    check_threshold(args.threshold)
    out = Path(args.out)
    check_out(out)
    problem = load_problem(args.problem)
    progress = progress_printer(args)
    if problem.hysteresis is not None:  # [building.hysteresis]: the SCP design (lsss_opt.design.nonlinear)
        return _run_nonlinear(args, problem, progress, out)
    design = design_command(problem, solver=args.solver, progress=progress, **settings)
    files: dict[str, str | bytes] = {
        "design.json": json.dumps(design_report(design, problem, nrms_threshold=args.threshold), indent=2) + "\n"
    }
    if design.verified:
        files["command.csv"] = write_command_csv(design)
    if args.report:
        progress("drawing the design report...")
        files["report.html"] = design_report_html(design, problem, nrms_threshold=args.threshold)
    # An earlier run's command or report left beside this run's design.json would be read as this run's.
    written = write_outputs(out, files, owned=DESIGN_OUTPUTS)
    print(design.message if design.verified else f"{design.status.value}: {design.message}")
    print("wrote " + ", ".join(str(path) for path in written))
    print(fidelity_line(design, args.threshold))  # safe to play is not the same as reproducing the record
    print(claim_line(design))  # last: what "safe" was checked on (the model, plausible plants)
    if beyond_capacity(design, args.threshold):  # within limits, yet not the record: the job asked is not done
        print(f"lsss-opt: {fidelity_line(design, args.threshold).removeprefix('fidelity: ')}", file=sys.stderr)
        return EXIT_FAILED
    return 0 if design.verified else EXIT_FAILED


def _run_nonlinear(args: argparse.Namespace, problem: Any, progress: Any, out: Path) -> int:
    """``design`` of a building with hysteretic stories: the SCP command, its design.json and report."""
    from .._atomic import write_outputs
    from ..design.nonlinear import (
        check_nonlinear,
        design_nonlinear,
        nonlinear_command_csv,
        nonlinear_json,
        nonlinear_report_html,
    )

    check_nonlinear(problem)
    design = design_nonlinear(problem, solver=args.solver, progress=progress)
    report = nonlinear_json(design, problem, nrms_threshold=args.threshold)
    files: dict[str, str | bytes] = {"design.json": json.dumps(report, indent=2) + "\n"}
    if design.verified:
        files["command.csv"] = nonlinear_command_csv(design)
    if args.report:
        progress("drawing the design report...")
        files["report.html"] = nonlinear_report_html(design, problem)
    written = write_outputs(out, files, owned=DESIGN_OUTPUTS)
    print(design.message if design.verified else f"{design.status}: {design.message}")
    print("wrote " + ", ".join(str(path) for path in written))
    return 0 if design.verified and report["reproduces_record"] else EXIT_FAILED
