"""``lsss-opt export``: parser set-up and handler."""

from __future__ import annotations

import argparse
from typing import Any

__all__ = ["add_parser", "run"]


def run(args: argparse.Namespace) -> int:
    from ..export import export_drive

    drive = export_drive(
        args.command,
        args.out,
        format=args.format,
        rate=args.rate,
        unit=args.unit,
        precision=args.precision,
        ramp=args.ramp,
        channels=args.channel,
        level=args.level,
        overwrite=args.force,
    )
    print(f"wrote {drive.describe()}")
    for note in drive.signal.notes:
        print(f"  {note}")
    return 0


def add_parser(commands: Any) -> None:
    """Register ``export`` on the CLI's subparsers."""
    parser = commands.add_parser("export", help="a designed command.csv as a drive file (RPC III, MAT, CSV)")
    parser.add_argument("command", metavar="command.csv", help="command.csv from 'lsss-opt design'")
    parser.add_argument("--format", required=True, help="rpc3 (MTS RPC III time history), mat or csv (either case)")
    parser.add_argument("--rate", required=True, type=float, metavar="HZ", help="controller sample rate [Hz]")
    parser.add_argument("--unit", default="m", help="m (default), cm, mm or in")
    parser.add_argument(
        "--precision", help="rpc3: int16 (default) or float32; mat: float64 (default), float32 or int16"
    )
    parser.add_argument(
        "--ramp",
        type=float,
        default=0.0,
        metavar="S",
        help="cosine ramp [s] to and from rest, added only where the command is not at rest (a design is)",
    )
    parser.add_argument(
        "--channel", action="append", metavar="NAME", help="channel name, one a shaker (default: shaker)"
    )
    parser.add_argument(
        "--level",
        default="100%",
        metavar="FRACTION",
        help="play the command at this fraction of its samples, '50%%' or 0.5 (default 100%%); in the file's header",
    )
    parser.add_argument("--out", required=True, metavar="FILE", help="the drive file (a new one, unless --force)")
    parser.add_argument("--force", action="store_true", help="replace --out if it exists")
    parser.set_defaults(run=run)
