"""Command line: ``lsss-opt <command> ...``.

Exit codes: 0 success; 1 the outputs could not be written (a full disk, a
place that became unwritable: one line naming the path and the space needed,
nothing partial left); 2 bad input (one line on stderr naming the field,
nothing written); 3 the job ran but could not produce what was asked;
130 interrupted (SIGINT; SIGTERM and SIGHUP exit 143 and 129 after the same
clean-up).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

# Only light imports here: `lsss-opt --help` must not pay for numpy, scipy, pint or matplotlib. Each handler
# imports what its job needs.
from . import __version__, _campaign_cli, _export_cli  # light: they import their subpackages when run
from ._atomic import OutputError, write_outputs
from ._atomic import write_atomic as _write_atomic
from ._cli_iterate import add_iterate_parser
from ._resources import example_problem
from ._table2_paper import VARIANTS
from .errors import InputError, LsssError
from .identify.cli import add_parser as add_identify_parser
from .lab.cli import add_parser as add_simulate_parser

__all__ = ["main"]

EXIT_WRITE = 1
EXIT_INPUT = 2
EXIT_FAILED = 3
#: Every file ``design`` writes in --out; a run removes those it does not write.
DESIGN_OUTPUTS = ("design.json", "command.csv", "report.html")
#: Every file ``check`` (and ``check --placements``) writes in --out besides its figures
#: (capacity.FIGURE_TITLES); likewise.
CHECK_OUTPUTS = ("report.html", "capacity.json", "placements.json", "placements.txt")


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # One line, like every other input error; argparse's default prints usage too.
        self.exit(EXIT_INPUT, f"lsss-opt: error: {message} (see lsss-opt --help)\n")


def _progress(args: argparse.Namespace) -> Callable[[str], None]:
    """Progress lines on stderr, none with --quiet."""

    def progress(line: str) -> None:
        if not getattr(args, "quiet", False):
            print(f"lsss-opt: {line}", file=sys.stderr, flush=True)

    return progress


def _table2(args: argparse.Namespace) -> int:
    from .problem import load_problem
    from .table2 import format_table2, reproduce_table2, table2_json

    path = Path(args.problem) if args.problem else example_problem("yu2005_elcentro")
    json_path = Path(args.json) if args.json else None
    if json_path is not None and not json_path.parent.is_dir():
        raise InputError("--json", f"folder {str(json_path.parent)!r} does not exist")
    problem = load_problem(path)
    table = reproduce_table2(problem, variant=args.variant, progress=_progress(args))
    print(f"problem: {path}")
    print(format_table2(table))
    if json_path is not None:
        _write_atomic(json_path, json.dumps(table2_json(table), indent=2) + "\n")
        print(f"\nwrote {json_path}")
    return 0


def _setting(text: str) -> tuple[str, Any]:
    name, sep, raw = text.partition("=")
    if not sep or not name:
        raise InputError("--setting", f"got {text!r}; expected NAME=VALUE, e.g. max_iter=500")
    value: Any = raw
    lowered = raw.lower()
    if lowered in ("true", "false"):
        value = lowered == "true"
    else:
        for kind in (int, float):
            try:
                value = kind(raw)
                break
            except ValueError:
                continue
    return name, value


def _check_out(out: Path, field: str = "--out") -> None:
    """Refuse a folder that cannot be created or written, before any work (see check_out_folder)."""
    from ._atomic import check_out_folder

    check_out_folder(out, field)


def _design(args: argparse.Namespace) -> int:
    from .design import claim_line, design_command, design_report, design_report_html, fidelity_line, write_command_csv
    from .design._html import beyond_capacity
    from .design.designer import installed_chain, settings_backend
    from .problem import load_problem
    from .solvers import check_solver

    settings = dict(_setting(text) for text in args.setting or [])
    if args.solver is not None:
        check_solver(args.solver, settings)
    elif settings:
        settings_backend(installed_chain(), settings)
    if not (math.isfinite(args.threshold) and args.threshold > 0):
        raise InputError("--threshold", f"got {args.threshold:g}; expected a positive NRMS, e.g. 0.15")
    out = Path(args.out)
    _check_out(out)
    problem = load_problem(args.problem)
    progress = _progress(args)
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


def _check(args: argparse.Namespace) -> int:
    if args.placements:
        from ._cli_placements import run_placements

        return run_placements(args)
    from .capacity import FIGURE_TITLES, capacity_json, check_capacity, report_figures, report_html
    from .design import read_command_samples
    from .problem import load_problem

    scales = None
    if args.scales:
        try:
            scales = [float(text) for text in args.scales.split(",")]
        except ValueError:
            raise InputError("--scales", f"got {args.scales!r}; expected numbers separated by commas") from None
    out = Path(args.out)
    _check_out(out)
    problem = load_problem(args.problem)
    step = problem.design.time_step
    command = read_command_samples(args.command, time_step=step, n_shakers=problem.n_shakers) if args.command else None
    expected = problem.ground_motion.n_samples
    if command is not None and len(command) != expected:
        raise InputError(
            "--command",
            f"{args.command} has {len(command)} samples ({(len(command) - 1) * step:g} s); the problem's design has"
            f" {expected} ({(expected - 1) * step:g} s at {step:g} s)",
        )

    progress = _progress(args)
    report = check_capacity(
        problem,
        command=command,
        command_label=f"given command ({Path(args.command).name})" if args.command else "given command",
        scales=scales,
        nrms_threshold=args.threshold,
        solver=args.solver,
        progress=progress,
    )
    progress("drawing the figures...")
    figures = report_figures(report)
    page = report_html(report, figures)
    files = {**figures, "capacity.json": json.dumps(capacity_json(report), indent=2) + "\n", "report.html": page}
    write_outputs(out, files, owned=(*CHECK_OUTPUTS, *FIGURE_TITLES))
    print("\n".join(report.summary))
    print(f"wrote {out / 'report.html'}, {out / 'capacity.json'} and {len(figures)} figures")
    return 0


def _bench(args: argparse.Namespace) -> int:
    from ._resources import problems_dir
    from .bench import (
        DENSE,
        PROFILES,
        QUICK_INSTANCES,
        Run,
        benchmark_figures,
        full_plan,
        parse_instance,
        results_csv,
        results_markdown,
        run_benchmark,
        summarize,
    )
    from .solvers import available_solvers, check_solver

    installed = available_solvers()
    quick = [solver for solver in ("clarabel", "piqp") if solver in installed]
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
    rows = run_benchmark(runs, problems_dir=problems_dir(), log=out, progress=_progress(args))
    summary = summarize(rows, time_limit=args.time_limit)
    command = "lsss-opt bench " + " ".join(sys.argv[2:]) if len(sys.argv) > 2 else "lsss-opt bench"
    for name, data in benchmark_figures(rows, summary).items():
        _write_atomic(out / name, data)
    _write_atomic(out / "results.csv", results_csv(rows))
    scales = json.loads((out / "instances.json").read_text()) if (out / "instances.json").exists() else None
    _write_atomic(out / "report.md", results_markdown(rows, summary, command=command, shift=1.0, scales=scales))
    print(f"wrote {out / 'results.csv'} ({len(rows)} runs), {out / 'report.md'} and the plots")
    return 0


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="lsss-opt", description="Shaker commands for LSSS testing (Yu et al. 2005).")
    parser.add_argument("--version", action="version", version=f"lsss-opt {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    table2 = commands.add_parser("table2", help="reproduce the paper's Table II beside the published values")
    table2.add_argument(
        "--problem", metavar="PROBLEM.toml", help="problem file (default: the bundled yu2005_elcentro example)"
    )
    table2.add_argument(
        "--json", metavar="FILE", help="also write errors, the paper's values and the reasons of cells not reproduced"
    )
    table2.add_argument(
        "--variant", choices=VARIANTS, default=VARIANTS[0], help="transfer-function computation (default: %(default)s)"
    )
    table2.set_defaults(run=_table2)
    design = commands.add_parser("design", help="design a verified shaker command for a problem")
    design.add_argument("problem", metavar="PROBLEM.toml", help="problem file")
    design.add_argument(
        "--out", required=True, metavar="DIR", help="folder for command.csv, design.json (and report.html)"
    )
    design.add_argument(
        "--solver",
        default=None,
        help="QP solver, tried alone (default: clarabel, then piqp, then osqp if one gives up;"
        " with --setting: clarabel alone)",
    )
    design.add_argument(
        "--setting", action="append", metavar="NAME=VALUE", help="solver setting, repeatable (e.g. max_iter=500)"
    )
    design.add_argument("--report", action="store_true", help="also write report.html (figures embedded)")
    design.add_argument(
        "--threshold", type=float, default=0.15, help="largest displacement NRMS that reproduces the record (0.15)"
    )
    design.set_defaults(run=_design)
    check = commands.add_parser(
        "check",
        help="capacity check: what fits, up to what scale, which limit stops it",
        description="Capacity check: can this shaker play this record on this building, up to what scale, and"
        " which limit stops it? Writes, in --out: report.html (the answers, tables and figures on one page),"
        " capacity.json (every number), and the figures as PNG files: envelope.png, h_csi.png, filters.png,"
        " capacity_curve.png, and, when the design is verified, responses.png and command.png.",
    )
    check.add_argument("problem", metavar="PROBLEM.toml", help="problem file")
    check.add_argument(
        "--out", required=True, metavar="DIR", help="folder for report.html, capacity.json and the PNG figures"
    )
    check.add_argument("--command", metavar="command.csv", help="check this command instead of designing one")
    check.add_argument("--scales", metavar="S1,S2,...", help="record scales for the capacity curve")
    check.add_argument("--threshold", type=float, default=0.15, help="largest displacement NRMS (default 0.15)")
    check.add_argument("--solver", default="clarabel", help="QP solver (default: clarabel)")
    check.add_argument("--placements", metavar="3;5;3,5", help="compare shaker placements: floors, ';' between them")
    check.set_defaults(run=_check)
    bench = commands.add_parser("bench", help="solver benchmark on the design-problem family")
    bench.add_argument("--quick", action="store_true", help="two small instances, default profile (under 3 minutes)")
    bench.add_argument(
        "--out",
        default="bench-out",
        metavar="DIR",
        help="folder for results.csv, report.md, runs.jsonl (each finished run), instances.json (record scales),"
        " solve_time_vs_n.png and success_rate.png (default: bench-out)",
    )
    bench.add_argument(
        "--solvers",
        metavar="A,B",
        help="solvers (default: every installed one; --quick: clarabel and, if installed, piqp)",
    )
    bench.add_argument("--instances", metavar="A,B", help="instance names, e.g. shear10-n5000-csi-binding")
    bench.add_argument(
        "--time-limit", type=float, default=600.0, help="seconds a run with --instances/--solvers/--quick (default 600)"
    )
    bench.add_argument("--resume", action="store_true", help="continue the benchmark whose runs.jsonl is in --out")
    bench.set_defaults(run=_bench)
    add_simulate_parser(commands)
    add_iterate_parser(commands)
    add_identify_parser(commands)
    _campaign_cli.add_parser(commands)
    _export_cli.add_parser(commands)
    for subcommand in commands.choices.values():  # every subcommand, also ones registered above by others
        if "--quiet" not in subcommand._option_string_actions:
            subcommand.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    return parser


def _on_signal(signum: int, _frame: object) -> NoReturn:
    # SIGTERM and SIGHUP unwind like SIGINT does, so every temporary is removed on the way out.
    raise SystemExit(128 + signum)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    import signal
    import threading

    args = _build_parser().parse_args(argv)
    kept = {}
    if threading.current_thread() is threading.main_thread():
        for name in ("SIGTERM", "SIGHUP"):
            if hasattr(signal, name):
                kept[getattr(signal, name)] = signal.signal(getattr(signal, name), _on_signal)
    try:
        return int(args.run(args))
    except InputError as exc:
        print(f"lsss-opt: error: {exc}", file=sys.stderr)
        return EXIT_INPUT
    except OutputError as exc:
        print(f"lsss-opt: error: {exc}", file=sys.stderr)
        return EXIT_WRITE
    except LsssError as exc:
        print(f"lsss-opt: failed: {exc}", file=sys.stderr)
        return EXIT_FAILED
    except OSError as exc:  # a file the package reads or writes outside _atomic: one line, not a traceback
        where = f" {exc.filename!r}" if getattr(exc, "filename", None) else ""
        print(f"lsss-opt: error: cannot access{where}: {exc.strerror or exc}", file=sys.stderr)
        return EXIT_WRITE
    except MemoryError:
        print(
            "lsss-opt: error: out of memory; make the problem smaller (a shorter record, a coarser step, a lower rate)",
            file=sys.stderr,
        )
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("lsss-opt: interrupted", file=sys.stderr)
        return 130
    finally:
        for number, handler in kept.items():
            signal.signal(number, handler)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
