"""Command line: ``lsss-opt <command> ...``.

Exit codes: 0 success; 2 bad input (one line on stderr naming the field,
nothing written); 3 the job ran but could not produce what was asked.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from ._resources import example_problem
from .errors import InputError, LsssError
from .problem import load_problem
from .table2 import PAPER_TABLE2, format_table2, reproduce_table2

__all__ = ["main"]

EXIT_INPUT = 2
EXIT_FAILED = 3


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # One line, like every other input error; argparse's default prints usage too.
        self.exit(EXIT_INPUT, f"lsss-opt: error: {message} (see lsss-opt --help)\n")


def _table2(args: argparse.Namespace) -> int:
    path = Path(args.problem) if args.problem else example_problem("yu2005_elcentro")
    json_path = Path(args.json) if args.json else None
    if json_path is not None and not json_path.parent.is_dir():
        raise InputError("--json", f"folder {str(json_path.parent)!r} does not exist")
    problem = load_problem(path)
    table = reproduce_table2(problem)
    print(f"problem: {path}")
    print(format_table2(table, paper=PAPER_TABLE2))
    if json_path is not None:
        json_path.write_text(json.dumps(table.as_dict(), indent=2) + "\n", encoding="utf-8")
        print(f"\nwrote {json_path}")
    return 0


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="lsss-opt", description="Shaker commands for LSSS testing (Yu et al. 2005).")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    table2 = commands.add_parser("table2", help="reproduce the paper's Table II beside the published values")
    table2.add_argument(
        "--problem", metavar="PROBLEM.toml", help="problem file (default: the bundled yu2005_elcentro example)"
    )
    table2.add_argument("--json", metavar="FILE", help="also write the computed errors as JSON")
    table2.set_defaults(run=_table2)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    args = _build_parser().parse_args(argv)
    try:
        return int(args.run(args))
    except InputError as exc:
        print(f"lsss-opt: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except LsssError as exc:
        print(f"lsss-opt: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("lsss-opt: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
