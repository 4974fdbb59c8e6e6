"""CSV recordings: a header row of channel names with unit suffixes, a
``time_s`` column or a stated rate."""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ._raw import TIME_COLUMN, RawRecording
from ._recording import Recording
from ._units import KIND_SI, known_suffixes, split_suffix, suffix_of, unit_kind


def read_table(path: Path, where: str) -> tuple[list[str], NDArray[np.float64]]:
    """Header and samples of a CSV file; '#' lines before the header are comments."""
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        raise InputError(where, "is not UTF-8 text; expected a CSV file") from None
    lines = text.splitlines()
    first = 0
    while first < len(lines) and (not lines[first].strip() or lines[first].lstrip().startswith("#")):
        first += 1
    if first == len(lines):
        raise InputError(where, "is empty; expected a header row naming the channels")
    header = [name.strip() for name in next(csv.reader([lines[first]]))]
    body = [line for line in lines[first + 1 :] if line.strip()]
    if not body:
        raise InputError(where, "has a header but no samples")
    try:
        data = np.loadtxt(io.StringIO("\n".join(body)), delimiter=",", ndmin=2, dtype=float)
    except ValueError:
        data = _slow_parse(body, header, where)
    if data.shape[1] != len(header):
        data = _slow_parse(body, header, where)
    return header, data


def _slow_parse(body: list[str], header: list[str], where: str) -> NDArray[np.float64]:
    # Only on a malformed file: find the first bad row and name its channel.
    rows = []
    for number, row in enumerate(csv.reader(body), start=2):
        if len(row) != len(header):
            missing = header[len(row)] if len(row) < len(header) else f"extra field {len(header) + 1}"
            raise InputError(
                f"{where}: channel {missing!r}",
                f"row {number} has {len(row)} fields, the header {len(header)}; expected channels of equal length",
            )
        values = []
        for name, cell in zip(header, row, strict=True):
            try:
                values.append(float(cell))
            except ValueError:
                raise InputError(
                    f"{where}: channel {name!r}", f"row {number} holds {cell.strip()!r}; expected a number"
                ) from None
        rows.append(values)
    return np.array(rows, dtype=float)


def read_csv(path: Path, where: str) -> RawRecording:
    """The channels of a CSV file, unchecked (see :func:`lsss_opt.recording.read_recording`)."""
    header, data = read_table(path, where)
    raw = RawRecording(where=where)
    for index, column in enumerate(header):
        if column.lower() == TIME_COLUMN:
            if raw.time is not None:
                raise InputError(f"{where}: channel {column!r}", "appears twice; expected one time column")
            raw.time = data[:, index]
            continue
        split = split_suffix(column)
        if split is None:
            raise InputError(
                f"{where}: channel {column!r}",
                f"has no unit suffix; expected the name to end with one of {known_suffixes()}",
            )
        raw.add(split[0], split[1], data[:, index], label=column)
    return raw


def format_csv(recording: Recording, *, in_si: bool) -> str:
    """CSV text of a recording: a ``time_s`` column, then each channel in its
    own unit when it has a suffix (else in SI)."""
    header = [TIME_COLUMN]
    columns = [recording.time]
    for name, unit, kind, values in zip(
        recording.channels, recording.units, recording.kinds, recording.data.T, strict=True
    ):
        suffix = None if in_si else suffix_of(unit)
        if suffix is None:
            suffix = KIND_SI[kind][1]
            columns.append(values)
        else:
            columns.append(values / unit_kind(unit, where=name)[1])
        header.append(f"{name}_{suffix}")
    buffer = io.StringIO()
    buffer.write(",".join(header) + "\n")
    np.savetxt(buffer, np.column_stack(columns), delimiter=",", fmt="%.12g")
    return buffer.getvalue()
