"""``lsss-opt campaign``: parser set-up and handler."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

from ._common import progress_printer

__all__ = ["add_parser", "run"]


def run(args: argparse.Namespace) -> int:
    from ..campaign import load_campaign, run_campaign

    campaign = load_campaign(args.campaign)

    progress = progress_printer(args)  # run_campaign says its first line only once the inputs are accepted

    try:
        result = run_campaign(
            campaign,
            args.out,
            scheduler=args.scheduler,
            workers=args.workers,
            resume=args.resume,
            retries=args.retries,
            progress=progress,
        )
    except (KeyboardInterrupt, SystemExit) as stop:  # Ctrl-C, SIGTERM, SIGHUP (cli._main makes them SystemExit)
        if isinstance(stop, KeyboardInterrupt) or stop.code in (129, 143):
            csv = Path(args.out) / "campaign.csv"
            if csv.is_file():  # the rows are appended as cases finish: none finished is lost
                print(f"lsss-opt: stopped; the finished cases are in {csv}: run again with --resume", file=sys.stderr)
        raise
    print(
        f"{len(result.rows)} cases ({result.ran} run now), {result.failed} failed;"
        f" wrote {result.csv_path}, {result.html_path} and cases/*/capacity.json, report.html"
    )
    return 0


def add_parser(commands: Any) -> None:
    """Register ``campaign`` on the CLI's subparsers."""
    parser = commands.add_parser(
        "campaign", help="capacity checks of buildings x records x placements on a Dask cluster"
    )
    parser.add_argument("campaign", metavar="CAMPAIGN.toml", help="campaign file")
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="folder for campaign.csv, campaign.html, cases/*/capacity.json and report.html",
    )
    parser.add_argument(
        "--scheduler", metavar="ADDRESS", help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: local)"
    )
    parser.add_argument(
        "--workers", type=int, metavar="N", help="worker processes of the local cluster (default: the cores)"
    )
    parser.add_argument("--resume", action="store_true", help="keep the rows in DIR/campaign.csv, run the rest")
    parser.add_argument(
        "--retries", type=int, default=2, help="Dask retries of a case whose task raised unexpectedly (default 2)"
    )
    parser.set_defaults(run=run)
