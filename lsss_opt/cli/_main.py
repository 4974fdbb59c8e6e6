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
import sys
from collections.abc import Sequence
from typing import NoReturn

# Only light imports here: `lsss-opt --help` must not pay for numpy, scipy, pint or matplotlib. Each
# subcommand's module imports only the standard library at its top; its handler imports what the job needs.
from .. import __version__
from .._atomic import OutputError
from ..errors import InputError, LsssError
from . import bench, campaign, check, design, export, identify, iterate, simulate, table2
from ._common import EXIT_FAILED, EXIT_INPUT, EXIT_WRITE, WRITES

__all__ = ["SUBCOMMANDS", "main"]

#: The subcommands, in ``--help`` order: each a module of this package with ``add_parser(commands)`` (registers
#: its options and ``set_defaults(run=run)``) and ``run(args) -> exit code``. A new subcommand is one module and
#: one entry here.
SUBCOMMANDS = (table2, design, check, bench, simulate, iterate, identify, campaign, export)


def version_text() -> str:
    """``--version``'s text: the package, the native backends installed here, and the HPIPM build in use.

    The cvxpy-routed backends are not listed: finding them imports cvxpy (seconds), for a line nobody needs.
    """
    from ..solvers import SolverNotInstalledError, backend_infos, check_solver, hpipm_library

    installed = []
    hpipm = hpipm_library() or "none (the default chain starts at clarabel)"
    for info in backend_infos():
        if info.name.startswith("cvxpy:"):
            continue
        try:
            check_solver(info.name)
        except SolverNotInstalledError:
            continue
        except InputError as error:  # LSSS_HPIPM_LIBRARY naming a build that cannot load, or no build
            hpipm = f"none: {error}" if info.name == "hpipm" else hpipm
            continue
        installed.append(info.name)
    return "\n".join(
        [
            f"lsss-opt {__version__}",
            f"backends: {', '.join(installed)} (and cvxpy:<SOLVER> through cvxpy)",
            f"hpipm library: {hpipm}",
        ]
    )


class _Version(argparse.Action):
    # argparse's own version action formats its text when the parser is built; this one looks the backends up
    # only when --version is asked, so that no other command pays for loading them.
    def __init__(self, option_strings: Sequence[str], dest: str = argparse.SUPPRESS, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, help="print versions and exit")

    def __call__(self, parser: argparse.ArgumentParser, *args: object) -> NoReturn:
        print(version_text())  # on stdout, as argparse's own version action prints (exit's message goes to stderr)
        parser.exit(0)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        # One line, like every other input error; argparse's default prints usage too.
        self.exit(EXIT_INPUT, f"lsss-opt: error: {message} (see lsss-opt --help)\n")


def _build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="lsss-opt", description="Shaker commands for LSSS testing (Yu et al. 2005).")
    parser.add_argument("--version", action=_Version)
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    for module in SUBCOMMANDS:
        module.add_parser(commands)
    for name, subcommand in commands.choices.items():
        if "--quiet" not in subcommand._option_string_actions:
            subcommand.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
        _add_writes(subcommand, WRITES[name])
    return parser


def _add_writes(parser: argparse.ArgumentParser, writes: str) -> None:
    """End ``parser``'s --help with the files the subcommand writes (wrapped here: some epilogs are raw text)."""
    import textwrap

    text = textwrap.fill(f"writes {writes}.", width=100)
    parser.epilog = f"{parser.epilog.rstrip()}\n\n{text}" if parser.epilog else text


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
