"""``lsss-opt iterate``: the next command from a measured run (issue 10)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from ..errors import InputError
from ._common import EXIT_FAILED, check_out, progress_printer

__all__ = ["ITERATE_OUTPUTS", "add_parser", "drive_name", "run"]


def add_parser(commands: Any) -> None:
    """Register the subcommand on ``lsss-opt``'s subparsers."""
    parser = commands.add_parser("iterate", help="the next command from a measured run (trial-run iteration)")
    parser.add_argument("problem", metavar="PROBLEM.toml", help="the design's problem file")
    parser.add_argument("--command", required=True, metavar="RUN_DIR/command.csv", help="the command the run played")
    parser.add_argument(
        "--measured", required=True, metavar="RECORDING", help="the run's recording (CSV, RPC III, MAT)"
    )
    parser.add_argument(
        "--floors", required=True, metavar="CH1,...", help="floor acceleration channels bottom to roof, or 1=CH,3=CH"
    )
    parser.add_argument("--stroke", default="stroke", metavar="CH", help="stroke channel (default: stroke)")
    parser.add_argument("--force", default="force", metavar="CH", help="force channel (default: force)")
    parser.add_argument(
        "--flow",
        metavar="CH",
        help="flow channel (default: the recording's 'flow' channel; estimated from stroke and force without one)",
    )
    parser.add_argument(
        "--target",
        choices=("fitted", "problem"),
        default="fitted",
        help="aim at the base-excited response of the building re-estimated from the run (fitted, default)"
        " or of the problem's model (problem)",
    )
    parser.add_argument(
        "--command-channel",
        metavar="CH",
        help="the recorded command (displacement): align on it instead of on the stroke",
    )
    parser.add_argument(
        "--no-model-update",
        action="store_true",
        help="compute the next command on the problem's model (default: the plant re-estimated from the run)",
    )
    parser.add_argument(
        "--out", required=True, metavar="NEXT_DIR", help="folder for command.csv, iteration.json, report.html, drive"
    )
    parser.add_argument("--run-scale", type=float, default=1.0, help="level the run played the command at (0.25)")
    parser.add_argument("--delay", type=float, metavar="S", help="recorder time of the command's start [s]")
    parser.add_argument("--rate", metavar="HZ", help="recording rate, for a CSV without a time_s column")
    parser.add_argument("--change-penalty", type=float, help="weight of the step penalty (default 1e-4)")
    parser.add_argument("--history", nargs="+", metavar="DIR", help="earlier iterations' folders, for the history")
    parser.add_argument(
        "--solver",
        default=None,
        help="QP solver, tried alone (default: the installed backends of the default chain, each in turn until one"
        " confirms an optimum)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    parser.set_defaults(run=run)


def _floors(text: str) -> list[str] | dict[int, str]:
    items = [item.strip() for item in text.split(",") if item.strip()]
    if not items:
        raise InputError("--floors", f"got {text!r}; expected channel names separated by commas")
    if all("=" in item for item in items):
        mapping: dict[int, str] = {}
        for item in items:
            floor, _, name = item.partition("=")
            try:
                mapping[int(floor)] = name.strip()
            except ValueError:
                raise InputError("--floors", f"got {item!r}; expected FLOOR=CHANNEL, e.g. 3=a3") from None
        return mapping
    if any("=" in item for item in items):
        raise InputError("--floors", f"got {text!r}; expected all names or all FLOOR=CHANNEL pairs")
    return items


#: The files one iteration writes into its --out, committed together.
ITERATE_OUTPUTS = ("command.csv", "iteration.json", "report.html")


def _iteration_file(path: Path, field: str) -> dict[str, Any]:
    """An ``iteration.json`` of ``lsss-opt iterate``, with every field the next run reads checked:
    ``iteration`` a whole number >= 1, ``measured_nrms`` (if present) names to numbers or null."""
    expected = "expected an iteration.json written by lsss-opt iterate"
    try:
        row = json.loads(path.read_text(encoding="utf-8"))
    except UnicodeDecodeError:
        raise InputError(field, f"{str(path)!r} is not UTF-8 text; {expected}") from None
    except json.JSONDecodeError:
        raise InputError(field, f"{str(path)!r} is not valid JSON; {expected}") from None
    if not isinstance(row, dict):
        raise InputError(field, f"{str(path)!r} holds a JSON {type(row).__name__}; {expected} (an object)")
    number = row.get("iteration")
    if isinstance(number, bool) or not isinstance(number, int) or number < 1:
        raise InputError(field, f"{str(path)!r}: 'iteration' is {number!r}; expected a whole number >= 1")
    nrms = row.get("measured_nrms", {})

    def number_or_null(value: object) -> bool:
        return value is None or (isinstance(value, int | float) and not isinstance(value, bool))

    if not (isinstance(nrms, dict) and all(key and number_or_null(value) for key, value in nrms.items())):
        raise InputError(field, f"{str(path)!r}: 'measured_nrms' is {nrms!r:.60}; expected names to numbers or null")
    return row


def _history(folders: list[str] | None) -> list[dict[str, Any]]:
    rows = []
    for folder in folders or []:
        path = Path(folder) / "iteration.json"
        if not path.is_file():
            raise InputError("--history", f"{str(path)!r} not found; expected folders written by lsss-opt iterate")
        rows.append(_iteration_file(path, "--history"))
    return sorted(rows, key=lambda row: row["iteration"])


def run(args: argparse.Namespace) -> int:
    """The handler: every check before any work, nothing written on a refusal."""
    from .._atomic import write_outputs
    from ..design import (
        DEFAULT_CHANGE_PENALTY,
        iterate_command,
        iteration_html,
        iteration_json,
        read_command_samples,
        write_command_csv,
    )
    from ..problem import load_problem
    from ..recording import read_recording
    from ..solvers import check_solver

    if args.solver is not None:
        check_solver(args.solver)
    out = Path(args.out)
    check_out(out)
    floors = _floors(args.floors)
    history = _history(args.history)
    problem = load_problem(args.problem)
    command_path = Path(args.command)
    command = read_command_samples(
        command_path, time_step=problem.design.time_step, n_samples=problem.ground_motion.n_samples
    )
    recording = read_recording(args.measured, rate=args.rate)
    previous = command_path.parent / "iteration.json"  # read after the command: its folder is settled
    iteration = _iteration_file(previous, "--command")["iteration"] + 1 if previous.is_file() else 1

    progress = progress_printer(args)

    result = iterate_command(
        problem,
        command,
        recording,
        floors=floors,
        stroke=args.stroke,
        force=args.force,
        flow=args.flow,
        command_channel=args.command_channel,
        model_update=not args.no_model_update,
        target=args.target,
        run_scale=args.run_scale,
        delay=args.delay,
        change_penalty=DEFAULT_CHANGE_PENALTY if args.change_penalty is None else args.change_penalty,
        iteration=iteration,
        solver=args.solver,
        progress=progress,
    )
    if not result.playable:
        print(f"lsss-opt: refused ({result.status.value}): {result.message}", file=sys.stderr)
        return EXIT_FAILED
    assert result.design is not None
    drive = drive_name(iteration + 1)
    files = {
        "command.csv": write_command_csv(result.design),
        "iteration.json": json.dumps(iteration_json(result, problem), indent=2) + "\n",
        "report.html": iteration_html(result, problem, history),
        drive: _drive_bytes(result.design.command, problem.design.time_step, iteration + 1),
    }
    # An earlier iteration's drive in this folder is another run's: it goes with the rest of that run's files.
    earlier = tuple(path.name for path in out.glob("drive_[0-9][0-9][0-9].drv")) if out.is_dir() else ()
    write_outputs(out, files, owned=(*ITERATE_OUTPUTS, drive, *earlier))
    print(result.message)
    print(f"wrote {out / 'command.csv'}, {out / 'iteration.json'}, {out / 'report.html'} and {out / drive}")
    return 0


def drive_name(run: int) -> str:
    """The drive file of run ``run`` (1 = the design's): ``drive_002.drv`` for the command iteration 1 makes."""
    return f"drive_{run:03d}.drv"


def _drive_bytes(command: Any, time_step: float, run: int) -> bytes:
    """The next command as an RPC III drive (32-bit floats, metres, at the design's rate: the very samples, the
    controller interpolating between them as it was designed to), named by the run it is for."""
    import tempfile

    from ..export import drive_signal, write_drive

    signal = drive_signal(command, time_step, rate=1.0 / time_step, channels=["shaker"])
    with tempfile.TemporaryDirectory(prefix=".lsss-drive-") as folder:
        path = Path(folder) / drive_name(run)
        write_drive(signal, path, format="rpc3", precision="float32")
        return path.read_bytes()
