"""Drive files a controller loads: RPC III (MTS), MAT, CSV."""

from __future__ import annotations

import io
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._atomic import check_out_file, replace_into
from .._level import level_text, parse_level
from ..errors import InputError
from ._signal import DriveSignal, drive_signal, read_command_csv

__all__ = ["FORMATS", "INT16_FULL_SCALE", "DriveFile", "export_drive", "write_drive"]

#: Formats and the precisions each takes, the default first.
FORMATS = {"rpc3": ("int16", "float32"), "mat": ("float64", "float32", "int16"), "csv": ("float64",)}

#: Largest count of a 16-bit channel, as RPC III files write it (``INT_FULL_SCALE``).
INT16_FULL_SCALE = 2**15 - 16
#: RPC III header key of the play level, a fraction of the designed command (keys are at most 32 characters).
RPC_LEVEL_KEY = "LSSS.LEVEL"
#: Longest RPC III header value (a channel's name), in Latin-1 characters.
RPC_TEXT = 96


@dataclass(frozen=True)
class DriveFile:
    """A written drive file.

    Attributes
    ----------
    path : Path
        The file.
    format : str
        ``rpc3``, ``mat`` or ``csv``.
    precision : str
        ``int16``, ``float32`` or ``float64``.
    signal : DriveSignal
        What it holds (before quantisation).
    count_size : tuple of float or None
        For int16, one count of each channel [signal unit] (the file's
        resolution; samples are within half of it); None for floating point.
    """

    path: Path
    format: str
    precision: str
    signal: DriveSignal
    count_size: tuple[float, ...] | None

    def describe(self) -> str:
        """One sentence for the command line."""
        signal = self.signal
        names = ", ".join(repr(name) for name in signal.channels)
        resolution = (
            "16-bit counts of " + ", ".join(f"{c:.3g}" for c in self.count_size) + f" {signal.unit}"
            if self.count_size
            else self.precision
        )
        return (
            f"{self.path}: {self.format} drive, {len(signal.channels)} channel(s) {names} in {signal.unit},"
            f" {signal.samples.shape[0]} samples at {signal.rate:g} Hz ({resolution}),"
            f" level {level_text(signal.level)} of the designed command"
        )


def _count_sizes(signal: DriveSignal) -> tuple[float, ...]:
    # As rpc3-file and RPC III do: the channel's largest magnitude is the full-scale count.
    peaks = np.max(np.abs(signal.samples), axis=0)
    return tuple(float(p / INT16_FULL_SCALE) if p > 0 else 1.0 for p in peaks)


def _rpc3(signal: DriveSignal, path: Path, precision: str) -> None:
    try:
        import rpc3
        import rpc3.rpc3 as rpc3_module
    except ImportError:
        raise InputError(
            "--format", "rpc3 needs the rpc3-file package (a dependency of lsss-opt): pip install rpc3-file"
        ) from None
    channels = [
        rpc3.Channel(name=name, unit=signal.unit, dt=1.0 / signal.rate, data=signal.samples[:, i])
        for i, name in enumerate(signal.channels)
    ]
    rpc3_module.progressbar = False  # its tqdm bar would write to our stderr
    # A drive, not a response (rpc3-file's default): a controller loads it to play it.
    header = {"TIME_TYPE": "DRIVE", RPC_LEVEL_KEY: repr(signal.level)}
    replace_into(
        path,
        needed=_file_size(signal, precision),
        write=lambda temporary: rpc3.write(
            str(temporary),
            channels,
            datatype=int if precision == "int16" else float,
            overwrite=True,
            extra_params=header,
        ),
        suffix=".rpc",
    )


def _mat(signal: DriveSignal, path: Path, precision: str, count_size: tuple[float, ...] | None) -> None:
    import scipy.io

    if precision == "int16":
        scales = np.asarray(count_size)
        drive = np.clip(np.round(signal.samples / scales), -INT16_FULL_SCALE, INT16_FULL_SCALE).astype(np.int16)
    else:
        scales = np.ones(len(signal.channels))
        drive = signal.samples.astype(precision)
    content = {
        "drive": drive,
        "scale": scales,
        "channels": np.array(signal.channels, dtype=object),
        "unit": signal.unit,
        "units": np.array([signal.unit] * len(signal.channels), dtype=object),
        "rate_hz": float(signal.rate),
        "time_step_s": 1.0 / signal.rate,
        "level": float(signal.level),
        "description": "drive = command (one column a channel) at t = k / rate_hz; value = drive * scale [unit]",
    }
    replace_into(
        path,
        lambda temporary: scipy.io.savemat(str(temporary), content, oned_as="column"),
        suffix=".mat",
        needed=_file_size(signal, precision),
    )


def _csv(signal: DriveSignal, path: Path) -> None:
    buffer = io.StringIO()
    buffer.write(f"# level {signal.level!r}: {level_text(signal.level)} of the designed command\n")
    buffer.write(",".join(["time_s", *(f"{name}_{signal.unit}" for name in signal.channels)]) + "\n")
    np.savetxt(buffer, np.column_stack([signal.time, signal.samples]), delimiter=",", fmt="%.10g")
    text = buffer.getvalue().encode("utf-8")
    replace_into(path, lambda temporary: temporary.write_bytes(text), suffix=".csv", needed=len(text))


def _file_size(signal: DriveSignal, precision: str) -> int:
    """Bytes of a binary drive file: the samples and a header's worth [B]."""
    width = {"int16": 2, "float32": 4, "float64": 8}[precision]
    return int(signal.samples.size * width + 8192 + 256 * len(signal.channels))


def _check_channels(format: str, channels: Sequence[str]) -> None:
    """Channel names the format can hold whole: RPC III 96 Latin-1 characters, CSV no separators."""
    for name in channels:
        if format == "rpc3":
            try:
                size = len(name.encode("latin-1"))
            except UnicodeEncodeError:
                size = -1
            if not 0 <= size <= RPC_TEXT:
                shown = name if len(name) <= 40 else f"{name[:37]}..."
                raise InputError(
                    "--channel",
                    f"got {shown!r} ({len(name)} characters); RPC III holds a channel name of at most {RPC_TEXT}"
                    " Latin-1 characters: expected a shorter name",
                )
        elif format == "csv" and any(character in name for character in ',"\n\r'):
            raise InputError("--channel", f"got {name!r}; a CSV column name holds no comma, quote or line break")


def _check_format(format: str, precision: str | None) -> tuple[str, str]:
    """The format and precision as FORMATS spells them (either case is taken: "RPC3", "Float32")."""
    name = format.lower() if isinstance(format, str) else format
    if name not in FORMATS:
        raise InputError("--format", f"got {format!r}; expected one of {', '.join(FORMATS)}")
    chosen = (precision or FORMATS[name][0]).lower()
    if chosen not in FORMATS[name]:
        raise InputError("--precision", f"got {precision!r} for {name}; expected one of {', '.join(FORMATS[name])}")
    return name, chosen


def _check_new(out: Path, overwrite: bool) -> None:
    """A drive file on disk is a test's input: replaced only when asked (``--force``)."""
    if out.exists() and not out.is_dir() and not overwrite:
        raise InputError("--out", f"{str(out)!r} exists; expected a new file name, or --force to replace it")


def write_drive(signal: DriveSignal, path: str | Path, *, format: str, precision: str | None = None) -> DriveFile:
    """Write a drive signal as an RPC III, MAT or CSV file.

    Parameters
    ----------
    signal
        From :func:`drive_signal`.
    path
        The file (replaced if it exists; written whole or not at all).
    format
        ``rpc3`` (MTS time history: channel names in ``DESC.CHAN_i``, units in
        ``UNITS.CHAN_i``, ``DELTA_T`` = 1 / rate, ``TIME_TYPE = DRIVE``, the level
        in ``LSSS.LEVEL``), ``mat`` (variables ``drive``, ``scale``, ``channels``,
        ``unit``, ``rate_hz``, ``level``) or ``csv`` (a ``# level`` comment line,
        then ``time_s`` and one column a channel, named ``<channel>_<unit>``).
    precision
        rpc3: ``int16`` (default, RPC III's 16-bit counts, one count = the
        channel's peak / 32752) or ``float32``; mat: ``float64`` (default),
        ``float32`` or ``int16`` (counts, times ``scale``); csv: ``float64``.
    """
    format, precision = _check_format(format, precision)
    path = Path(path)
    check_out_file(path)
    _check_channels(format, signal.channels)
    count_size = _count_sizes(signal) if precision == "int16" else None
    if format == "rpc3":
        _rpc3(signal, path, precision)
    elif format == "mat":
        _mat(signal, path, precision, count_size)
    else:
        _csv(signal, path)
    return DriveFile(path=path, format=format, precision=precision, signal=signal, count_size=count_size)


def export_drive(
    command_csv: str | Path,
    out: str | Path,
    *,
    format: str,
    rate: float,
    unit: str = "m",
    precision: str | None = None,
    ramp: float = 0.0,
    channels: Sequence[str] | None = None,
    level: float | str = 1.0,
    overwrite: bool = False,
) -> DriveFile:
    """A designed ``command.csv`` as a drive file at a controller's rate.

    See :func:`drive_signal` (resampling, unit, ramp, level) and :func:`write_drive`
    (formats, precisions; either case is taken). Every input is checked before the
    file is written; an existing ``out`` is refused unless ``overwrite``.
    """
    format, precision = _check_format(format, precision)
    parse_level(level)  # before the file is read
    check_out_file(out)
    if channels is not None:
        _check_channels(format, channels)
    time_step, commands = read_command_csv(command_csv)
    signal = drive_signal(commands, time_step, rate=rate, unit=unit, ramp=ramp, channels=channels, level=level)
    _check_new(Path(out), overwrite)  # after every other input: a bad rate is said as such, not as this
    return write_drive(signal, out, format=format, precision=precision)
