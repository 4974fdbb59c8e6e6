"""Command line: ``lsss-opt <command> ...`` (one module a subcommand; see :data:`SUBCOMMANDS`).

Exit codes: 0 success; 1 the outputs could not be written (a full disk, a place that became unwritable: one
line naming the path and the space needed, nothing partial left); 2 bad input (one line on stderr naming the
field, nothing written); 3 the job ran but could not produce what was asked; 130 interrupted (SIGINT; SIGTERM
and SIGHUP exit 143 and 129 after the same clean-up).
"""

from ._main import SUBCOMMANDS, main

__all__ = ["SUBCOMMANDS", "main"]
