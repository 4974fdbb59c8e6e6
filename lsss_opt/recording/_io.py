"""One front door for recordings: :func:`read_recording` and :func:`write_recording`."""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

from .._atomic import replace_into, settle, write_atomic
from ..errors import InputError
from ._csv import format_csv, read_csv
from ._mat import read_mat, write_mat
from ._recording import Recording
from ._rpc import RPC_SUFFIXES, read_rpc, write_rpc

#: Formats and the extensions that select them.
FORMATS = {"csv": (".csv",), "rpc": RPC_SUFFIXES, "mat": (".mat",)}

_MAT_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]*")


def _format(path: Path, format: str | None, field: str) -> str:
    if format is not None:
        if format not in FORMATS:
            raise InputError(field, f"unknown format {format!r}; expected one of {', '.join(FORMATS)}")
        return format
    suffix = path.suffix.lower()
    for name, suffixes in FORMATS.items():
        if suffix in suffixes:
            return name
    known = ", ".join(s for suffixes in FORMATS.values() for s in suffixes)
    found = suffix or "no extension"
    raise InputError(field, f"cannot tell the format from {found!r}; expected {known} (or give the format)")


def _check_rpc_text(name: str, file: Path, text: str) -> None:
    # RPC III header values are 96 Latin-1 bytes.
    try:
        size = len(text.encode("latin-1"))
    except UnicodeEncodeError:
        size = -1
    if not 0 <= size <= 96:
        raise InputError(
            f"recording {file}: channel {name!r}", f"{text!r} is not up to 96 Latin-1 characters, as RPC III needs"
        )


def read_recording(
    path: str | Path,
    *,
    rate: float | str | None = None,
    channels: Sequence[str] | str | None = None,
    format: str | None = None,
) -> Recording:
    """Read a multi-channel recording: CSV, RPC III or MAT.

    Every check is done before the data is converted, each failure a one-line
    :class:`~lsss_opt.InputError` naming the file and the channel: channels
    asked for present and not duplicated, known units, equal lengths, finite
    samples, a uniform rate.

    Parameters
    ----------
    path
        ``.csv`` (header row of names with unit suffixes, e.g.
        ``time_s,a1_m_s2,a2_g,force_kn``; a ``time_s`` column with uniform steps,
        or ``rate``), ``.rsp``/``.tim``/``.drv``/``.rpc`` (RPC III: names and
        units from the header) or ``.mat`` (one variable a channel, named as a
        CSV column, with ``time_s`` or ``rate_hz``).
    rate
        Sampling rate [Hz] (a number or ``"200 Hz"``), for files without a time
        column; if the file states its rate the two must agree.
    channels
        Names (without unit suffix) to keep, in this order (a list or
        ``"a1,a2,force"``); default all.
    format
        ``"csv"``, ``"rpc"`` or ``"mat"``; default from the extension.

    Returns
    -------
    Recording
        Samples in SI units (m/s^2, m, N, m^3/s); ``units`` says what each
        channel was recorded in.
    """
    file = Path(path)
    where = f"recording {file}"
    kind = _format(file, format, where)
    if not file.is_file():
        raise InputError(where, "file not found")
    settle(file.parent)  # a run's files cut by a SIGKILL mid-commit: completed before one of them is read
    reader = {"csv": read_csv, "rpc": read_rpc, "mat": read_mat}[kind]
    return reader(file, where).checked(rate=rate, channels=channels)


def write_recording(recording: Recording, path: str | Path, *, format: str | None = None, in_si: bool = False) -> Path:
    """Write a recording as CSV, RPC III or MAT (by extension or ``format``).

    Each channel is written in the unit it was recorded in when the format can
    name it (CSV and MAT: a known suffix; RPC III: any unit), else in SI;
    ``in_si=True`` writes every channel in SI. CSV and MAT carry a ``time_s``
    column (the start time kept); RPC III is written as 32-bit floats with
    ``DELTA_T`` and, for ``.drv``, ``TIME_TYPE = DRIVE``. The file appears
    complete or not at all.

    Returns
    -------
    Path
        The file written.
    """
    if not isinstance(recording, Recording):
        raise InputError("recording", f"got {type(recording).__name__}; expected a Recording")
    file = Path(path)
    kind = _format(file, format, f"recording {file}")
    if not file.parent.is_dir():
        raise InputError(f"recording {file}", f"folder {str(file.parent)!r} does not exist")
    for name in recording.channels:
        if kind == "mat" and not _MAT_NAME.fullmatch(name):
            raise InputError(
                f"recording {file}: channel {name!r}", "is not a MATLAB variable name; expected letters, digits and _"
            )
        if kind == "rpc":
            _check_rpc_text(name, file, name)
            _check_rpc_text(name, file, recording.units[recording.channels.index(name)])
        if kind == "csv" and any(character in name for character in ',"\n\r'):
            raise InputError(f"recording {file}: channel {name!r}", "holds a comma, quote or line break")
    if kind == "rpc":
        write_rpc(recording, file, in_si=in_si)
        return file
    if kind == "csv":
        return write_atomic(file, format_csv(recording, in_si=in_si))
    return replace_into(
        file,
        lambda temporary: write_mat(recording, temporary, in_si=in_si),
        needed=recording.data.size * 8 + 8192 + 256 * recording.n_channels,
    )
