"""RPC III time-history files (``.rsp``, ``.tim``, ``.drv``), the MTS format,
through the ``rpc3-file`` package: channel names from ``DESC.CHAN_i``, units
from ``UNITS.CHAN_i``, the rate from ``DELTA_T``."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from .._atomic import replace_into
from ..errors import InputError
from ._raw import RawRecording
from ._recording import Recording

#: Extensions read and written as RPC III.
RPC_SUFFIXES = (".rsp", ".tim", ".drv", ".rpc")

# Our own header key: the recorder's start time (RPC III has no field for it).
_START_KEY = "LSSS_START_TIME_S"


def _rpc3():
    import rpc3.rpc3 as module

    module.progressbar = False  # the package draws a tqdm bar on stderr by default
    return module


def read_rpc(path: Path, where: str) -> RawRecording:
    """The channels of an RPC III file, unchecked."""
    rpc3 = _rpc3()
    try:
        with warnings.catch_warnings():
            # Duplicate names are reported by our own checks, with the file and channel.
            warnings.simplefilter("ignore")
            channels, params = rpc3.read(str(path))
    except (
        OSError,
        KeyError,
        IndexError,
        ValueError,
        TypeError,
        AssertionError,
    ) as exc:  # FileFormatError is an OSError
        raise InputError(where, f"is not a readable RPC III time history ({exc})") from None
    raw = RawRecording(where=where)
    raw.time_step = float(params["DELTA_T"])
    try:
        raw.start_time = float(params.get(_START_KEY, 0.0))
    except (TypeError, ValueError):
        raise InputError(f"{where}: {_START_KEY}", f"got {params[_START_KEY]!r}; expected seconds") from None
    for channel in channels:
        raw.add(str(channel.name).strip(), str(channel.unit).strip(), np.asarray(channel.data, dtype=float))
    return raw


def write_rpc(recording: Recording, path: Path, *, in_si: bool) -> None:
    """Write 32-bit floating-point RPC III (``.drv`` as a drive file, else a response)."""
    from ._units import KIND_SI, unit_kind

    rpc3 = _rpc3()
    channels = []
    for name, unit, kind, values in zip(
        recording.channels, recording.units, recording.kinds, recording.data.T, strict=True
    ):
        if in_si:
            text, scaled = KIND_SI[kind][0], values
        else:
            text, scaled = unit, values / unit_kind(unit, where=name)[1]
        channels.append(rpc3.Channel(name=name, unit=text, dt=recording.time_step, data=scaled.astype(np.float32)))
    extra = {"TIME_TYPE": "DRIVE" if path.suffix.lower() == ".drv" else "RESPONSE"}
    if recording.start_time != 0.0:
        extra[_START_KEY] = repr(recording.start_time)
    # rpc3 appends ".rpc" to other extensions: write a temporary .rsp beside the target and rename it.
    replace_into(
        path,
        lambda temporary: rpc3.write(str(temporary), channels, datatype=float, overwrite=True, extra_params=extra),
        suffix=".rsp",
        needed=recording.data.size * 4 + 8192 + 512 * recording.n_channels,
    )
