"""What every ``lsss-opt`` subcommand shares: exit codes, progress lines, option parsers.

Only the standard library and :mod:`lsss_opt.errors` at import: ``lsss-opt --help`` must not pay for numpy,
scipy, pint or matplotlib.
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from ..errors import InputError

__all__ = [
    "CHECK_OUTPUTS",
    "EXIT_FAILED",
    "EXIT_INPUT",
    "EXIT_WRITE",
    "WRITES",
    "check_out",
    "check_threshold",
    "parse_scales",
    "parse_setting",
    "progress_printer",
]

EXIT_WRITE = 1
EXIT_INPUT = 2
EXIT_FAILED = 3
#: Every file ``check`` (and ``check --placements``) writes in --out besides its figures
#: (capacity.FIGURE_TITLES); a run removes those it does not write.
CHECK_OUTPUTS = ("report.html", "capacity.json", "placements.json", "placements.txt", "placements.html")
#: The figures ``check`` draws (capacity.FIGURE_TITLES, named here so that --help needs no numpy; a test holds
#: the two alike); with several shakers command.png is command1.png, command2.png, ...
CHECK_FIGURES = (
    "envelope.png", "command.png", "responses.png", "responses_displacement.png", "responses_acceleration.png",
    "nrms.png", "capacity_curve.png", "h_csi.png", "filters.png",
)  # fmt: skip

#: What each subcommand writes, the end of its --help (one place: every parser's epilog is made from it).
WRITES = {
    "table2": "the table on stdout; with --json FILE, that file",
    "design": "in --out: design.json; command.csv (a verified command only); report.html (with --report)",
    "check": "in --out: report.html, capacity.json and the figures (those the run draws): "
    + ", ".join(CHECK_FIGURES)
    + "; with --placements instead: placements.html, placements.json and placements.txt",
    "bench": "in --out: results.csv, report.md, runs.jsonl, instances.json, solve_time_vs_n.png, success_rate.png",
    "simulate": "the recording --out (CSV, RPC III or MAT by its extension), its folder made if missing",
    "iterate": "in --out: command.csv, iteration.json, report.html and drive_NNN.drv (the next command as an RPC III"
    " drive at the design's rate, NNN the run it is for: drive_002.drv after run 1)",
    "identify": "in --out: building.toml, identification.json, report.html",
    "campaign": "in --out: campaign.json, campaign.csv, campaign.html and cases/<case>/capacity.json",
    "export": "the drive file --out (refused if it exists, unless --force)",
}


def progress_printer(args: argparse.Namespace) -> Callable[[str], None]:
    """Progress lines on stderr, none with --quiet."""

    def progress(line: str) -> None:
        if not getattr(args, "quiet", False):
            print(f"lsss-opt: {line}", file=sys.stderr, flush=True)

    return progress


def parse_setting(text: str) -> tuple[str, Any]:
    """``--setting NAME=VALUE``: the value as a bool, int or float where it reads as one."""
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


def parse_scales(text: str | None) -> list[float] | None:
    """``--scales S1,S2,...``: record scales [-], or None when not given."""
    if not text:
        return None
    try:
        return [float(item) for item in text.split(",")]
    except ValueError:
        raise InputError("--scales", f"got {text!r}; expected numbers separated by commas") from None


def check_threshold(value: float, field: str = "--threshold") -> None:
    """A displacement NRMS threshold [-] must be a positive finite number."""
    if not (math.isfinite(value) and value > 0):
        raise InputError(field, f"got {value:g}; expected a positive NRMS, e.g. 0.15")


def check_out(out: Path, field: str = "--out") -> None:
    """Refuse a folder that cannot be created or written, before any work (see check_out_folder)."""
    from .._atomic import check_out_folder

    check_out_folder(out, field)
