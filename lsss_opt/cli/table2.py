"""``lsss-opt table2``: the paper's Table II beside the published values."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from .._table2_paper import VARIANTS
from ..errors import InputError
from ._common import progress_printer

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    """Register ``table2`` on the CLI's subparsers."""
    parser = commands.add_parser("table2", help="reproduce the paper's Table II beside the published values")
    parser.add_argument(
        "--problem", metavar="PROBLEM.toml", help="problem file (default: the bundled yu2005_elcentro example)"
    )
    parser.add_argument(
        "--json", metavar="FILE", help="also write errors, the paper's values and the reasons of cells not reproduced"
    )
    parser.add_argument(
        "--variant", choices=VARIANTS, default=VARIANTS[0], help="transfer-function computation (default: %(default)s)"
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """The handler."""
    from .._atomic import write_atomic
    from .._resources import example_problem_path
    from ..problem import load_problem
    from ..table2 import format_table2, reproduce_table2, table2_json

    path = Path(args.problem) if args.problem else example_problem_path("yu2005_elcentro")
    json_path = Path(args.json) if args.json else None
    if json_path is not None and not json_path.parent.is_dir():
        raise InputError("--json", f"folder {str(json_path.parent)!r} does not exist")
    problem = load_problem(path)
    table = reproduce_table2(problem, variant=args.variant, progress=progress_printer(args))
    print(f"problem: {path}")
    print(format_table2(table))
    if json_path is not None:
        write_atomic(json_path, json.dumps(table2_json(table), indent=2) + "\n")
        print(f"\nwrote {json_path}")
    return 0
