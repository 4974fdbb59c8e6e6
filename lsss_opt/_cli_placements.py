"""``lsss-opt check PROBLEM --placements "3;5;3,5"``: compare shaker placements."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from .errors import InputError

__all__ = ["run_placements"]


def run_placements(args: argparse.Namespace) -> int:
    """Capacity check of every placement; writes ``placements.json`` and ``placements.txt`` to ``--out``."""
    from ._atomic import write_outputs
    from .capacity import FIGURE_TITLES, compare_placements, parse_placements, placements_json
    from .cli import CHECK_OUTPUTS, _check_out, _progress
    from .problem import load_problem

    placements = parse_placements(args.placements)
    if args.command:
        raise InputError("--placements", "given with --command; a given command is for one placement, not several")
    scales = None
    if args.scales:
        try:
            scales = [float(text) for text in args.scales.split(",")]
        except ValueError:
            raise InputError("--scales", f"got {args.scales!r}; expected numbers separated by commas") from None
    if not (math.isfinite(args.threshold) and args.threshold > 0):
        raise InputError("--threshold", f"got {args.threshold:g}; expected a positive NRMS")
    out = Path(args.out)
    _check_out(out)
    problem = load_problem(args.problem)
    for floors in placements:  # before any work
        for floor in floors:
            problem.building.floor_index(floor, field_name="--placements")
    comparison = compare_placements(
        problem, placements, scales=scales, nrms_threshold=args.threshold, solver=args.solver, progress=_progress(args)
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
