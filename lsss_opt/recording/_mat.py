"""MAT recordings (:mod:`scipy.io`, MATLAB v4-v7): one variable a channel,
named as a CSV column (``a1_m_s2``), and a ``time_s`` vector or a scalar
``rate_hz``."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import InputError
from ._raw import TIME_COLUMN, RawRecording
from ._recording import Recording
from ._units import KIND_SI, known_suffixes, split_suffix, suffix_of, unit_kind

RATE_VARIABLE = "rate_hz"


def read_mat(path: Path, where: str) -> RawRecording:
    """The channels of a MAT file, unchecked (text variables are skipped)."""
    import scipy.io

    try:
        variables = scipy.io.loadmat(str(path), squeeze_me=False)
    except NotImplementedError:
        raise InputError(where, "is a MATLAB v7.3 (HDF5) file; expected v7 or older (save with -v7)") from None
    except (ValueError, TypeError, OSError) as exc:
        raise InputError(where, f"is not a readable MAT file ({exc})") from None
    raw = RawRecording(where=where)
    for key, value in variables.items():
        if key.startswith("__") or not isinstance(value, np.ndarray) or value.dtype.kind in "USO":
            continue
        if value.dtype.kind not in "biuf":
            raise InputError(f"{where}: channel {key!r}", f"holds {value.dtype} values; expected real numbers")
        if key == RATE_VARIABLE:
            if value.size != 1:
                raise InputError(f"{where}: {key}", f"has {value.size} values; expected one rate [Hz]")
            rate = float(value.reshape(-1)[0])
            if not rate > 0:
                raise InputError(f"{where}: {key}", f"got {rate!r}; expected a rate > 0 Hz")
            raw.time_step = 1.0 / rate
            continue
        if min(value.shape, default=0) > 1:
            raise InputError(f"{where}: channel {key!r}", f"has shape {value.shape}; expected a vector")
        if key.lower() == TIME_COLUMN:
            raw.time = value.reshape(-1).astype(float)
            continue
        split = split_suffix(key)
        if split is None:
            raise InputError(
                f"{where}: channel {key!r}",
                f"has no unit suffix; expected the name to end with one of {known_suffixes()}",
            )
        raw.add(split[0], split[1], value.reshape(-1), label=key)
    return raw


def write_mat(recording: Recording, path: Path, *, in_si: bool) -> None:
    """Write a MAT v5 file: ``time_s``, ``rate_hz`` and one variable a channel."""
    import scipy.io

    variables: dict[str, np.ndarray] = {TIME_COLUMN: recording.time[:, None], RATE_VARIABLE: np.array(recording.rate)}
    for name, unit, kind, values in zip(
        recording.channels, recording.units, recording.kinds, recording.data.T, strict=True
    ):
        suffix = None if in_si else suffix_of(unit)
        if suffix is None:
            variables[f"{name}_{KIND_SI[kind][1]}"] = values[:, None]
        else:
            variables[f"{name}_{suffix}"] = (values / unit_kind(unit, where=name)[1])[:, None]
    with path.open("wb") as stream:
        scipy.io.savemat(stream, variables, do_compression=True)
