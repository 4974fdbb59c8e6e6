"""``lsss-opt check``: what fits, up to what scale, which limit stops it; ``--placements`` compares floors."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

from ..errors import InputError
from ._common import CHECK_OUTPUTS, check_out, check_threshold, parse_scales, progress_printer

__all__ = ["add_parser", "run"]


def add_parser(commands: Any) -> None:
    """Register ``check`` on the CLI's subparsers."""
    parser = commands.add_parser(
        "check",
        help="capacity check: what fits, up to what scale, which limit stops it",
        description="Capacity check: can this shaker play this record on this building, up to what scale, and"
        " which limit stops it? Writes, in --out: report.html (the answers, tables and figures on one page),"
        " capacity.json (every number), and the figures as PNG files: envelope.png, h_csi.png, filters.png,"
        " capacity_curve.png, and, when the design is verified, responses.png and command.png.",
    )
    parser.add_argument("problem", metavar="PROBLEM.toml", help="problem file")
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="folder for report.html, capacity.json and the PNG figures"
    )
    parser.add_argument("--command", metavar="command.csv", help="check this command instead of designing one")
    parser.add_argument("--scales", metavar="S1,S2,...", help="record scales for the capacity curve")
    parser.add_argument("--threshold", type=float, default=0.15, help="largest displacement NRMS (default 0.15)")
    parser.add_argument("--solver", default=None, help="QP solver (default: the design chain, hpipm first)")
    parser.add_argument("--placements", metavar="3;5;3,5", help="compare shaker placements: floors, ';' between them")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """The handler: one placement's capacity check, or ``--placements``' comparison."""
    if args.placements:
        return _placements(args)
    from .._atomic import write_outputs
    from ..capacity import FIGURE_TITLES, capacity_json, check_capacity, report_figures, report_html
    from ..design import read_command_samples
    from ..problem import load_problem

    scales = parse_scales(args.scales)
    check_threshold(args.threshold)
    out = Path(args.out)
    check_out(out)
    problem = load_problem(args.problem)
    if problem.hysteresis is not None:  # [building.hysteresis]: a row of SCP designs (lsss_opt.design.nonlinear)
        return _nonlinear(args, problem, scales, out)
    step = problem.design.time_step
    command = read_command_samples(args.command, time_step=step, n_shakers=problem.n_shakers) if args.command else None
    expected = problem.ground_motion.n_samples
    if command is not None and len(command) != expected:
        raise InputError(
            "--command",
            f"{args.command} has {len(command)} samples ({(len(command) - 1) * step:g} s); the problem's design has"
            f" {expected} ({(expected - 1) * step:g} s at {step:g} s)",
        )

    progress = progress_printer(args)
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


def _nonlinear(args: argparse.Namespace, problem: Any, scales: Any, out: Path) -> int:
    """``check`` of a yielding building: ``capacity.json`` from SCP designs at the scales."""
    from .._atomic import write_outputs
    from ..capacity import FIGURE_TITLES
    from ..design.nonlinear import check_nonlinear, nonlinear_capacity

    if args.command:
        raise InputError("--command", "a given command on a yielding building is not checked yet; design one instead")
    check_nonlinear(problem)
    report = nonlinear_capacity(
        problem, scales=scales, nrms_threshold=args.threshold, solver=args.solver, progress=progress_printer(args)
    )
    files = {"capacity.json": json.dumps(report.to_json(), indent=2) + "\n"}
    write_outputs(out, files, owned=(*CHECK_OUTPUTS, *FIGURE_TITLES))
    print("\n".join(report.summary))
    print(f"wrote {out / 'capacity.json'}")
    return 0


def _placements(args: argparse.Namespace) -> int:
    """Capacity check of every placement; writes ``placements.json`` and ``placements.txt`` to ``--out``."""
    from .._atomic import write_outputs
    from ..capacity import FIGURE_TITLES, compare_placements, parse_placements, placements_json
    from ..problem import load_problem

    placements = parse_placements(args.placements)
    if args.command:
        raise InputError("--placements", "given with --command; a given command is for one placement, not several")
    scales = parse_scales(args.scales)
    check_threshold(args.threshold)
    out = Path(args.out)
    check_out(out)
    problem = load_problem(args.problem)
    for floors in placements:  # before any work
        for floor in floors:
            problem.building.floor_index(floor, field_name="--placements")
    comparison = compare_placements(
        problem,
        placements,
        scales=scales,
        nrms_threshold=args.threshold,
        solver=args.solver,
        progress=progress_printer(args),
    )
    table = comparison.table()
    files = {
        "placements.json": json.dumps(placements_json(comparison), indent=2) + "\n",
        "placements.txt": table + "\n",
    }
    # A single check's report in the same folder would be read as this comparison's.
    write_outputs(out, files, owned=(*CHECK_OUTPUTS, *FIGURE_TITLES))
    print(table)
    best = comparison.best()
    if best is not None:
        print(f"largest reproducible scale: floors {best.label} ({best.report.max_reproducible_scale:.4g})")
    print(f"wrote {out / 'placements.json'} and {out / 'placements.txt'}")
    return 0
