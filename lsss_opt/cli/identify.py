"""``lsss-opt identify``: parser set-up and handler."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from ..errors import InputError
from ._common import EXIT_FAILED, check_out

__all__ = ["add_parser", "run"]


def _list(text: str, option: str) -> list[str]:
    parts = [part.strip() for part in text.split(",")]
    if not all(parts):
        raise InputError(option, f"got {text!r}; expected names separated by commas")
    return parts


def _masses(text: str) -> list[float]:
    from ..units import to_si  # pint: only when the option is given

    return [to_si(part.strip(), field="--masses", unit="kg") for part in text.split(",")]


def _band(text: str) -> tuple[float, float]:
    parts = text.split(",")
    if len(parts) != 2:
        raise InputError("--band", f"got {text!r}; expected 'LOW Hz,HIGH Hz', e.g. '0.5 Hz,30 Hz'")
    from ..units import to_si

    low, high = (to_si(part.strip(), field="--band", unit="Hz", default_unit="Hz") for part in parts)
    return low, high


#: Keys of a --channels file.
LAYOUT_KEYS = ("channels", "masses", "inertias", "plan", "shaker")


def _layout(path: str, args: argparse.Namespace):
    """The plan layout of a --channels file (TOML), checked; the planar options are refused beside it."""
    from ..identify import plan_layout
    from ..problem import read_toml

    for option, value in (("--floors", args.floors), ("--masses", args.masses), ("--shaker-floor", args.shaker_floor)):
        if value is not None:
            raise InputError(option, "given with --channels; the channels file holds the floors, masses and shaker")
    data = read_toml(path, field="--channels")
    unknown = sorted(set(data) - set(LAYOUT_KEYS))
    if unknown:
        raise InputError(f"--channels: {unknown[0]}", f"unknown key; expected {', '.join(LAYOUT_KEYS)}")
    if "channels" not in data:
        raise InputError("--channels: channels", "missing; expected [[channels]] tables (name, floor, at, direction)")
    return plan_layout(data["channels"], **{key: data[key] for key in LAYOUT_KEYS[1:] if key in data})


def run(args: argparse.Namespace) -> int:
    """The handler: every check before any work."""
    import warnings
    from dataclasses import replace
    from pathlib import Path

    from ..identify import identify, write_identification
    from ..recording import read_recording

    layout = _layout(args.channels, args) if args.channels else None
    if layout is None and args.floors is None:
        raise InputError("--floors", "missing; expected the floor channels CH1,CH2,... (or a plan --channels file)")
    floors = list(layout.names) if layout is not None else _list(args.floors, "--floors")
    force = args.force.strip() if args.force else None
    masses = _masses(args.masses) if args.masses else None
    if masses is not None and len(masses) != len(floors):
        raise InputError(
            "--masses", f"got {len(masses)} masses for {len(floors)} floors in --floors; expected one a floor"
        )
    band = _band(args.band) if args.band else None
    if args.modes is not None and args.modes < 1:
        raise InputError("--modes", f"got {args.modes}; expected a whole number >= 1")
    out = Path(args.out)
    check_out(out)
    channels = floors + ([force] if force else [])
    recording = read_recording(args.recording, rate=args.rate, channels=channels)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        result = identify(
            recording,
            kind=args.kind,
            floors=None if layout is not None else floors,
            force=force,
            masses=masses,
            n_modes=args.modes,
            band=band,
            shaker_floor=args.shaker_floor,
            layout=layout,
        )
    numerical = sorted({str(warning.message) for warning in caught if issubclass(warning.category, RuntimeWarning)})
    if numerical:  # the package's own words: what the numbers met, not numpy's line and file
        result = replace(
            result,
            notes=(
                *result.notes,
                f"the numerics met {'; '.join(numerical)}: a channel may be nearly constant or the record too short;"
                " check the results against the spectrum in report.html",
            ),
        )
    written = write_identification(result, out, source=str(args.recording))
    print(result.message)
    for note in result.notes:
        print(f"note: {note}")
    print("wrote " + ", ".join(str(path) for path in written))
    if result.missing:
        print(f"lsss-opt: failed: fewer modes than asked: missing {'; '.join(result.missing)}", file=sys.stderr)
        return EXIT_FAILED
    return 0


def add_parser(commands: Any) -> None:
    """Register ``identify`` on the CLI's sub-command parsers."""
    parser = commands.add_parser("identify", help="identify the building's modes from an ambient or forced test")
    parser.add_argument("recording", metavar="RECORDING", help="CSV, RPC III (.rsp/.tim/.drv) or MAT recording")
    parser.add_argument(
        "--kind", required=True, choices=("ambient", "forced"), help="output only, or shaker force known"
    )
    parser.add_argument("--floors", metavar="CH1,CH2,...", help="floor acceleration channels, bottom to roof")
    parser.add_argument(
        "--channels",
        metavar="FILE",
        help="plan test: TOML with [[channels]] (name, floor, at = [x, y], direction), masses, inertias or plan,"
        " [shaker] (floor, at, direction); instead of --floors, --masses, --shaker-floor",
    )
    parser.add_argument(
        "--force", metavar="CH", help="force channel (forced): m_s times the moving mass's acceleration"
    )
    parser.add_argument(
        "--shaker-floor", type=int, metavar="N", help="floor of the shaker, 1 = first (default the roof)"
    )
    parser.add_argument("--masses", metavar='"30 t,30 t,..."', help="floor masses (ambient: mass-normalise the shapes)")
    parser.add_argument("--modes", type=int, metavar="K", help="modes expected (exit 3 if fewer are found)")
    parser.add_argument("--band", metavar='"0.5 Hz,30 Hz"', help="frequencies searched")
    parser.add_argument("--rate", metavar="HZ", help="sampling rate of a CSV without a time_s column")
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="folder for building.toml, identification.json, report.html"
    )
    parser.set_defaults(run=run)
