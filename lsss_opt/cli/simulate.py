"""``lsss-opt simulate``: the virtual test lab on the command line."""

from __future__ import annotations

import argparse
import re
import sys
import warnings
from pathlib import Path
from typing import Any

from ..errors import InputError

__all__ = ["add_parser", "run"]

_EPILOG = """\
excitation (exactly one):
  --ambient                 ambient test; give --ground-rms and/or --force-rms
  --random LEVEL            band-limited random shaker command, RMS LEVEL (e.g. "2 mm")
  --sweep LEVEL             logarithmic sine sweep of the command, amplitude LEVEL
  --command command.csv     play a designed command (lsss-opt design's command.csv)

recorded channels: a1..an (absolute floor accelerations, m/s^2) and, with the
shaker, stroke (m), force (N, m_s times the moving mass's absolute
acceleration) and flow (m^3/s); --out's extension picks CSV, RPC III
(.rsp/.tim/.drv) or MAT. Quantities take units: "0.5 mm", "0.001 g", "200 N".

examples:
  lsss-opt simulate plant.toml --ambient --ground-rms "0.002 g" --duration 600 --noise 0.03 --out ambient.csv
  lsss-opt simulate plant.toml --random "0.2 mm" --band "0.5 Hz,25 Hz" --duration 180 --out forced.rsp
  lsss-opt simulate plant.toml --command design/command.csv --start-delay 1.5 --rate 256 --out trial1.csv
"""


def add_parser(commands: Any) -> None:
    """Register ``simulate`` on the CLI's subparsers."""
    parser = commands.add_parser(
        "simulate",
        help="virtual test lab: record a plant under ambient noise, a shaker signal or a command",
        description="Run a virtual test on a plant (a TOML file's [building] and [shaker], the truth) and write"
        " what the data acquisition records.",
        epilog=_EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("plant", metavar="PLANT.toml", help="the plant: [building] and [shaker] (problem schema)")
    parser.add_argument("--out", required=True, metavar="FILE", help="recording to write: .csv, .rsp, .tim, .drv, .mat")
    kind = parser.add_mutually_exclusive_group(required=True)
    kind.add_argument("--ambient", action="store_true", help="ambient test (see --ground-rms, --force-rms)")
    kind.add_argument("--random", metavar="LEVEL", help="band-limited random command, RMS [m] (e.g. '2 mm')")
    kind.add_argument("--sweep", metavar="LEVEL", help="log sine sweep of the command, amplitude [m]")
    kind.add_argument("--command", metavar="command.csv", help="play this command (from lsss-opt design)")
    parser.add_argument(
        "--level",
        metavar="FRACTION",
        help="with --command: play it at this fraction of its samples, '50%%' or 0.5 (default 100 %%)",
    )
    parser.add_argument(
        "--band",
        metavar="LOW,HIGH",
        help="excitation band, e.g. '0.5 Hz,30 Hz' (default 0.2-30 Hz ambient, 0.5-30 shaker)",
    )
    parser.add_argument("--ground-rms", metavar="Q", help="ambient ground acceleration RMS (e.g. '0.002 g')")
    parser.add_argument("--force-rms", metavar="Q", help="ambient random force RMS on each floor (e.g. '200 N')")
    parser.add_argument("--force-floors", metavar="1,2,...", help="floors the ambient forces load (default all)")
    parser.add_argument(
        "--with-shaker", action="store_true", help="ambient test with the shaker mounted, holding a zero command"
    )
    parser.add_argument("--duration", metavar="S", help="recording length [s] (default with --command: it + 2 s)")
    parser.add_argument("--rate", default="200", metavar="HZ", help="the recorder's sampling rate (default 200 Hz)")
    parser.add_argument(
        "--noise", type=float, default=0.0, metavar="FRACTION", help="sensor noise RMS / channel RMS (e.g. 0.03)"
    )
    parser.add_argument(
        "--noise-floor",
        action="append",
        metavar="Q",
        help="sensor noise floor RMS for channels of the quantity's kind, repeatable ('1e-5 g', '0.01 mm', '5 N')",
    )
    parser.add_argument("--start-delay", default="0", metavar="S", help="recorder starts S before the excitation")
    parser.add_argument("--seed", type=int, metavar="N", help="seed of the excitation and the noise")
    parser.add_argument("--record-command", action="store_true", help="also record the command channel (m)")
    parser.add_argument(
        "--allow-overload",
        action="store_true",
        help="record even past the shaker's stroke, force or flow capacity (each overload warned on stderr)",
    )
    parser.set_defaults(run=run)


_NUMBER = re.compile(r"\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*)")


def _quantity(text: str, kind: str, field: str) -> float:
    """A channel quantity in SI ("0.002 g" is standard gravity, as on accelerometers)."""
    from ..recording import unit_kind

    match = _NUMBER.fullmatch(text)
    if match is None:
        raise InputError(field, f"got {text!r}; expected a number and a unit, e.g. '2 mm'")
    value, unit = float(match.group(1)), match.group(2).strip()
    if not unit:
        return value
    found, factor = unit_kind(unit, where=field)
    if kind != "any" and found != kind:
        raise InputError(field, f"got {text!r}, a {found}; expected a {kind}")
    return value * factor


def _si(text: str, field: str, unit: str) -> float:
    """A number in ``unit`` or a quantity with its own unit ("10 min")."""
    from ..units import to_si  # pint: only when a quantity is given

    try:
        return float(text)
    except ValueError:
        return to_si(text, field=field, unit=unit)


def _band(text: str | None, default: tuple[float, float]) -> tuple[float, float]:
    if text is None:
        return default
    parts = [part for part in re.split(r"[,;]", text) if part.strip()]
    if len(parts) != 2:
        raise InputError("--band", f"got {text!r}; expected LOW,HIGH such as '0.5 Hz,30 Hz'")
    return tuple(_si(part.strip(), "--band", "Hz") for part in parts)


def run(args: argparse.Namespace) -> int:
    """The ``simulate`` handler: every check, then the test, then the file."""
    from .._atomic import check_out_file
    from ..lab import Ambient, Command, OverloadWarning, ShakerRandom, ShakerSweep, load_plant, simulate_test
    from ..recording import FORMATS, write_recording

    out = Path(args.out)
    suffixes = [suffix for values in FORMATS.values() for suffix in values]
    if out.suffix.lower() not in suffixes:
        raise InputError("--out", f"got {str(out)!r}; expected a file ending in {', '.join(suffixes)}")
    check_out_file(out, create=True)  # as design and iterate do, a missing folder is made (when the file is written)
    if not args.ambient:
        for option in ("ground_rms", "force_rms", "force_floors"):
            if getattr(args, option) is not None:
                raise InputError(f"--{option.replace('_', '-')}", "is for --ambient tests")
        if args.with_shaker:
            raise InputError("--with-shaker", "is for --ambient tests (shaker tests always have the shaker)")
    level = None
    if args.level is not None:
        from .._level import parse_level

        if not args.command:
            raise InputError("--level", "is for --command (a fraction of a designed command)")
        level = parse_level(args.level)
    if args.command and args.band:
        raise InputError("--band", "a --command has no band of its own; leave --band out")
    if args.duration is None and not args.command:
        raise InputError("--duration", "missing; expected the recording's length [s]")
    plant = load_plant(args.plant)
    if args.ambient:
        if args.ground_rms is None and args.force_rms is None:
            raise InputError("--ambient", "needs --ground-rms and/or --force-rms")
        floors = None
        if args.force_floors:
            try:
                floors = tuple(int(part) for part in args.force_floors.split(","))
            except ValueError:
                raise InputError(
                    "--force-floors", f"got {args.force_floors!r}; expected floor numbers 1,2,..."
                ) from None
        excitation = Ambient(
            ground_rms=_quantity(args.ground_rms, "acceleration", "--ground-rms") if args.ground_rms else 0.0,
            force_rms=_quantity(args.force_rms, "force", "--force-rms") if args.force_rms else 0.0,
            band=_band(args.band, (0.2, 30.0)),
            force_floors=floors,
            with_shaker=args.with_shaker,
        )
    elif args.random is not None:
        excitation = ShakerRandom(_quantity(args.random, "displacement", "--random"), _band(args.band, (0.5, 30.0)))
    elif args.sweep is not None:
        excitation = ShakerSweep(_quantity(args.sweep, "displacement", "--sweep"), _band(args.band, (0.5, 30.0)))
    else:
        excitation = Command.from_csv(args.command)
        if level is not None:
            excitation = excitation.at_level(level)
    noise_floor: dict[str, float] = {}
    for text in args.noise_floor or []:
        from ..recording import unit_kind

        match = _NUMBER.fullmatch(text)
        if match is None or not match.group(2).strip():
            raise InputError("--noise-floor", f"got {text!r}; expected a quantity with a unit, e.g. '1e-5 g'")
        kind, factor = unit_kind(match.group(2).strip(), where="--noise-floor")
        noise_floor[kind] = float(match.group(1)) * factor
    duration = _si(args.duration, "--duration", "s") if args.duration else None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RuntimeWarning)
        warnings.simplefilter("always", OverloadWarning)
        try:
            recording = simulate_test(
                plant,
                excitation,
                duration=duration,
                rate=_si(args.rate, "--rate", "Hz"),
                noise=args.noise,
                noise_floor=noise_floor or None,
                start_delay=_si(args.start_delay, "--start-delay", "s"),
                seed=args.seed,
                record_command=args.record_command,
                check_limits=not args.allow_overload,
            )
        except InputError:
            if _numeric(caught):  # the numbers ran out of range: say which input does that, not numpy's line
                raise InputError(
                    "excitation",
                    f"the test's signals overflow floating point ({caught[0].message}); expected a level a test"
                    " can have (the --ground-rms, --force-rms, --random or --sweep level, or the command)",
                ) from None
            raise
    out.parent.mkdir(parents=True, exist_ok=True)
    write_recording(recording, out)
    numeric = _numeric(caught)
    for warning in caught:  # an allowed overload is said even with --quiet: the recording is not a safe test's
        if issubclass(warning.category, OverloadWarning):
            print(f"lsss-opt: warning: {warning.message}", file=sys.stderr)
    if numeric and not args.quiet:
        print(f"lsss-opt: note: the simulation met {numeric[0].message}; check the recording", file=sys.stderr)
    if not args.quiet:  # --quiet: nothing but warnings and errors
        print(f"lsss-opt: {recording.source}", file=sys.stderr)
        print(
            f"recorded {recording.n_channels} channels ({', '.join(recording.channels)}), {recording.duration:g} s"
            f" at {recording.rate:g} Hz"
        )
        print(f"wrote {out}")
    return 0


def _numeric(caught: list[warnings.WarningMessage]) -> list[warnings.WarningMessage]:
    """numpy's floating-point warnings among those a simulation met (not the overloads it was allowed)."""
    return [warning for warning in caught if issubclass(warning.category, RuntimeWarning)]
