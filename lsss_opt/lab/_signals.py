"""What drives a virtual test: ambient noise, a shaker test signal, or a
designed command."""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import ClassVar

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError


def _band(band: tuple[float, float], field: str) -> tuple[float, float]:
    try:
        low, high = (float(value) for value in band)
    except (TypeError, ValueError):
        raise InputError(field, f"got {band!r}; expected (low, high) in Hz") from None
    if not (math.isfinite(low) and math.isfinite(high) and 0 <= low < high):
        raise InputError(field, f"got {band!r} Hz; expected 0 <= low < high")
    return low, high


def _level(value: float, field: str, unit: str, *, zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise InputError(field, f"got {value!r}; expected a number [{unit}]")
    if value < 0 or (value == 0 and not zero):
        raise InputError(field, f"got {value!r} {unit}; expected {'>= 0' if zero else '> 0'}")
    return float(value)


@dataclass(frozen=True)
class Ambient:
    """Ambient excitation: broadband ground noise and/or random floor forces.

    Both are stationary Gaussian noise with a flat spectrum in ``band`` and
    none outside it, scaled to the stated RMS. The building is driven for a
    warm-up before the recorder starts, so the record is stationary.

    Attributes
    ----------
    ground_rms : float
        RMS of the ground acceleration [m/s^2] (0 for none).
    force_rms : float
        RMS of the random force on each loaded floor [N] (0 for none),
        independent from floor to floor.
    band : tuple of float
        (low, high) of both spectra [Hz].
    force_floors : tuple of int or None
        Floors loaded by the forces, 1-based; None for every floor.
    with_shaker : bool
        False: the building alone (ambient records are usually taken before the
        shaker is installed), and only floor accelerations are recorded. True:
        the plant's shaker is mounted and holds a zero command, its moving mass
        loading its floor; stroke, force and flow are recorded too.
    """

    ground_rms: float = 0.0
    force_rms: float = 0.0
    band: tuple[float, float] = (0.2, 30.0)
    force_floors: tuple[int, ...] | None = None
    with_shaker: bool = False

    def __post_init__(self) -> None:
        ground = _level(self.ground_rms, "ambient.ground_rms", "m/s^2", zero=True)
        force = _level(self.force_rms, "ambient.force_rms", "N", zero=True)
        if ground == 0 and force == 0:
            raise InputError("ambient", "ground_rms and force_rms are both zero; expected at least one level > 0")
        object.__setattr__(self, "band", _band(self.band, "ambient.band"))
        if self.force_floors is not None:
            floors = tuple(self.force_floors)
            if not floors or any(isinstance(f, bool) or not isinstance(f, int) or f < 1 for f in floors):
                raise InputError("ambient.force_floors", f"got {self.force_floors!r}; expected floor numbers >= 1")
            if len(set(floors)) != len(floors):
                raise InputError("ambient.force_floors", f"got {self.force_floors!r}; expected each floor once")
            object.__setattr__(self, "force_floors", floors)
        if not isinstance(self.with_shaker, bool):
            raise InputError("ambient.with_shaker", f"got {self.with_shaker!r}; expected True or False")


@dataclass(frozen=True)
class _ShakerSignal:
    """What a shaker-driven test signal has: a level, a band and ramps, checked alike."""

    level: float
    band: tuple[float, float] = (0.5, 30.0)
    ramp: float = 1.0
    _field: ClassVar[str] = "signal"

    def __post_init__(self) -> None:
        _level(self.level, f"{self._field}.level", "m")
        band = _band(self.band, f"{self._field}.band")
        if band[0] <= 0:
            raise InputError(
                f"{self._field}.band", f"got {self.band!r} Hz; expected a lowest frequency > 0 (a shaker cannot drift)"
            )
        object.__setattr__(self, "band", band)
        _level(self.ramp, f"{self._field}.ramp", "s", zero=True)


@dataclass(frozen=True)
class ShakerRandom(_ShakerSignal):
    """Band-limited random shaker command: Gaussian, flat spectrum in ``band``,
    with half-cosine ramps in and out so the shaker starts and ends at rest.

    Attributes
    ----------
    level : float
        RMS of the displacement command between the ramps [m].
    band : tuple of float
        (low, high) [Hz], low > 0.
    ramp : float
        Length of each ramp [s] (at most a tenth of the signal).
    """

    _field: ClassVar[str] = "random"


@dataclass(frozen=True)
class ShakerSweep(_ShakerSignal):
    """Logarithmic sine sweep of the shaker command from ``band[0]`` to
    ``band[1]``, with half-cosine ramps of its amplitude in and out.

    .. math::

        x_c(t) = L\\, w(t) \\sin\\!\\Big(\\frac{2\\pi f_1 T}{\\ln(f_2/f_1)}
        \\big(e^{t \\ln(f_2/f_1)/T} - 1\\big)\\Big)

    Attributes
    ----------
    level : float
        Amplitude L of the displacement command [m].
    band : tuple of float
        (f1, f2) [Hz], 0 < f1 < f2.
    ramp : float
        Length of each ramp [s] (at most a tenth of the signal).
    """

    _field: ClassVar[str] = "sweep"


@dataclass(frozen=True, eq=False)
class Command:
    """A given displacement command, played as the controller plays it:
    linearly interpolated between its samples.

    Attributes
    ----------
    samples : ndarray
        :math:`x_c(k \\Delta t)`, k = 0..N [m].
    time_step : float
        :math:`\\Delta t` [s].
    source : str
        Where it came from.
    """

    samples: NDArray[np.float64]
    time_step: float
    source: str = ""

    def __post_init__(self) -> None:
        samples = np.asarray(self.samples, dtype=float).reshape(-1)
        if samples.size < 2 or not np.all(np.isfinite(samples)):
            raise InputError("command", f"got {samples.size} samples; expected at least two finite samples [m]")
        _level(self.time_step, "command.time_step", "s")
        object.__setattr__(self, "samples", samples)
        object.__setattr__(self, "time_step", float(self.time_step))

    @property
    def duration(self) -> float:
        """Time from the first to the last sample [s]."""
        return (self.samples.size - 1) * self.time_step

    def at_level(self, level: float) -> Command:
        """The command played at ``level`` times its samples, 0 < level <= 1 [-]
        (a trial run below full scale)."""
        from .._level import level_text, parse_level

        level = parse_level(level, field="level")
        if level == 1.0:
            return self
        return Command(self.samples * level, self.time_step, source=f"{self.source} at {level_text(level)}")

    @classmethod
    def from_csv(cls, path: str | Path) -> Command:
        """The ``xc_m`` column of a ``command.csv`` written by ``lsss-opt design``."""
        from ..design import read_command_csv

        table = read_command_csv(path)
        return cls(table.channel("xc"), table.time_step, source=str(path))


Excitation = Ambient | ShakerRandom | ShakerSweep | Command


def band_limited_noise(
    n_samples: int, time_step: float, band: tuple[float, float], rms: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    """Gaussian noise with a flat spectrum in ``band`` [Hz] and none outside,
    scaled to ``rms`` exactly (complex Gaussian Fourier coefficients in the band)."""
    frequencies = np.fft.rfftfreq(n_samples, time_step)
    inside = (frequencies >= band[0]) & (frequencies <= band[1]) & (frequencies > 0)
    if not inside.any():
        raise InputError("band", f"{band} Hz holds no frequency of a {n_samples * time_step:g} s signal")
    spectrum = np.zeros(frequencies.size, dtype=complex)
    spectrum[inside] = rng.standard_normal(inside.sum()) + 1j * rng.standard_normal(inside.sum())
    signal = np.fft.irfft(spectrum, n=n_samples)
    return signal * (rms / np.sqrt(np.mean(signal**2)))


def ramps(time: NDArray[np.float64], length: float, ramp: float) -> NDArray[np.float64]:
    """Half-cosine taper from 0 to 1 over ``ramp`` [s] at the start and back at the end."""
    ramp = min(ramp, 0.1 * length)
    window = np.ones_like(time)
    if ramp <= 0:
        return window
    rise = time < ramp
    window[rise] = 0.5 - 0.5 * np.cos(np.pi * time[rise] / ramp)
    fall = time > length - ramp
    window[fall] = 0.5 - 0.5 * np.cos(np.pi * (length - time[fall]) / ramp)
    return np.clip(window, 0.0, 1.0)


def sweep(time: ArrayLike, length: float, band: tuple[float, float]) -> NDArray[np.float64]:
    """Unit logarithmic sine sweep from band[0] to band[1] over ``length`` [s]."""
    f1, f2 = band
    rate = math.log(f2 / f1) / length
    return np.sin(2 * np.pi * f1 / rate * (np.exp(rate * np.asarray(time)) - 1.0))
