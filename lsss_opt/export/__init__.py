"""Drive files: a designed command at the controller's rate, as RPC III, MAT or CSV."""

from __future__ import annotations

from ._files import FORMATS, DriveFile, export_drive, write_drive
from ._signal import UNITS, DriveSignal, drive_signal, read_command_csv

__all__ = [
    "FORMATS",
    "UNITS",
    "DriveFile",
    "DriveSignal",
    "drive_signal",
    "export_drive",
    "read_command_csv",
    "write_drive",
]
