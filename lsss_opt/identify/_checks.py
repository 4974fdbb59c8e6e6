"""Checks of an identification's inputs, and of the record's length against the modes found."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

#: A record must hold this many periods of the lowest mode.
MIN_PERIODS = 200
#: The band's top must stay below this fraction of the sampling rate (anti-alias margin).
MAX_BAND_FRACTION = 0.4


def _accelerations(accelerations: ArrayLike, floors: Sequence[str] | None) -> tuple[NDArray, tuple[str, ...]]:
    data = np.asarray(accelerations, dtype=float)
    if data.ndim == 1:
        data = data[:, None]
    if data.ndim != 2 or data.shape[0] < 2:
        raise InputError("accelerations", f"got shape {data.shape}; expected (n_samples, n_floors)")
    names = tuple(floors) if floors is not None else tuple(f"a{i + 1}" for i in range(data.shape[1]))
    if len(names) != data.shape[1]:
        raise InputError("floors", f"got {len(names)} names for {data.shape[1]} acceleration columns")
    if len(set(names)) != len(names):
        twice = next(name for name in names if names.count(name) > 1)
        raise InputError(f"floors: channel {twice!r}", "listed twice; expected each floor once")
    bad = ~np.isfinite(data)
    if bad.any():
        row, column = np.argwhere(bad)[0]
        raise InputError(f"channel {names[column]!r}", f"sample {int(row)} is {data[row, column]!r}; expected finite")
    flat = np.flatnonzero(np.ptp(data, axis=0) == 0)
    if flat.size:
        raise InputError(f"channel {names[flat[0]]!r}", "is constant; expected a measured acceleration")
    return data, names


def _time_step(time_step: float) -> float:
    if isinstance(time_step, bool) or not isinstance(time_step, (int, float)) or not np.isfinite(time_step):
        raise InputError("time_step", f"got {time_step!r}; expected a positive number of seconds")
    if time_step <= 0:
        raise InputError("time_step", f"got {time_step!r} s; expected > 0")
    return float(time_step)


def _band(band: tuple[float, float] | None, time_step: float, n_samples: int) -> tuple[float, float]:
    rate = 1.0 / time_step
    if band is None:
        # Down to a quarter of what the record supports: a mode below MIN_PERIODS periods is
        # then found and named by the length check rather than silently missed.
        return (0.25 * MIN_PERIODS / (n_samples * time_step), MAX_BAND_FRACTION * rate)
    try:
        low, high = (float(value) for value in band)
    except (TypeError, ValueError):
        raise InputError("band", f"got {band!r}; expected (low, high) in Hz") from None
    if not (np.isfinite(low) and np.isfinite(high) and 0 <= low < high):
        raise InputError("band", f"got {low:g} Hz to {high:g} Hz; expected 0 <= low < high")
    if high > MAX_BAND_FRACTION * rate:
        raise InputError(
            "band",
            f"top {high:g} Hz needs a sampling rate of at least {high / MAX_BAND_FRACTION:g} Hz;"
            f" the recording has {rate:g} Hz (lower the band or record faster)",
        )
    return low, high


def _masses(masses: ArrayLike | None, n_floors: int) -> NDArray | None:
    if masses is None:
        return None
    values = np.asarray(masses, dtype=float).ravel()
    if values.size != n_floors:
        raise InputError("masses", f"got {values.size} masses for {n_floors} floors; expected one a floor")
    bad = np.flatnonzero(~(np.isfinite(values) & (values > 0)))
    if bad.size:
        raise InputError(f"masses[{bad[0]}]", f"got {values[bad[0]]!r} kg; expected a positive mass")
    return values


def _n_modes(n_modes: int | None) -> int | None:
    if n_modes is None:
        return None
    if isinstance(n_modes, bool) or not isinstance(n_modes, (int, np.integer)) or n_modes < 1:
        raise InputError("modes", f"got {n_modes!r}; expected a whole number >= 1")
    return int(n_modes)


def _check_length(frequencies: NDArray, duration: float, lowest: float | None) -> None:
    """A record must hold MIN_PERIODS periods of the lowest mode (checked on what was found)."""
    if lowest is not None and (not frequencies.size or lowest < frequencies[0]):
        frequencies = np.concatenate([[lowest], frequencies])
    if frequencies.size and duration * frequencies[0] < MIN_PERIODS:
        raise InputError(
            "recording",
            f"lasts {duration:g} s, {duration * frequencies[0]:.0f} periods of the lowest mode"
            f" ({frequencies[0]:.3g} Hz); expected at least {MIN_PERIODS} periods"
            f" ({MIN_PERIODS / frequencies[0]:.0f} s)",
        )
