"""The :class:`Recording` dataclass: what a data acquisition system recorded (data only, the bottom layer of
:mod:`lsss_opt.recording`: the format readers and writers build on it, :mod:`._io` dispatches over them)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ._units import KIND_SI, canonical_unit, unit_kind

#: Largest relative deviation of a time step from the mean step still called uniform.
UNIFORM_TOLERANCE = 1e-3


@dataclass(frozen=True, eq=False, init=False)
class Recording:
    """A multi-channel recording at a uniform rate, in SI units.

    Attributes
    ----------
    time_step : float
        Sampling interval [s].
    channels : tuple of str
        Channel names without their unit suffix (``"a1"``, ``"force"``); ``names`` is
        the old spelling, kept as a deprecated alias (argument and attribute).
    units : tuple of str
        The unit each channel was recorded in (``"g"``, ``"m/s^2"``, ``"kip"``);
        :attr:`data` is already converted from it to SI.
    data : ndarray
        Samples (n_samples, n_channels) in SI: m/s^2, m, N or m^3/s by the
        channel's kind.
    start_time : float
        Time of the first sample [s].
    source : str
        The file it was read from, or a description.
    """

    time_step: float
    channels: tuple[str, ...]
    units: tuple[str, ...]
    data: NDArray[np.float64]
    start_time: float = 0.0
    source: str = ""
    kinds: tuple[str, ...] = field(init=False, repr=False, default=())

    def __init__(
        self,
        time_step: float,
        channels: Sequence[str] | None = None,
        units: Sequence[str] = (),
        data: NDArray[np.float64] | Sequence[Sequence[float]] = (),
        start_time: float = 0.0,
        source: str = "",
        *,
        names: Sequence[str] | None = None,
    ) -> None:
        if names is not None:
            import warnings

            if channels is not None:
                raise TypeError("Recording: give channels, not channels and names (its old spelling) together")
            warnings.warn("Recording(names=...) is now Recording(channels=...)", DeprecationWarning, stacklevel=2)
            channels = names
        if channels is None:
            raise TypeError("Recording: missing the channel names (channels=...)")
        for name, value in (("time_step", time_step), ("channels", tuple(channels)), ("units", units)):
            object.__setattr__(self, name, value)
        for name, value in (("data", data), ("start_time", start_time), ("source", source)):
            object.__setattr__(self, name, value)
        self.__post_init__()

    @property
    def names(self) -> tuple[str, ...]:
        """Deprecated: :attr:`channels`."""
        import warnings

        warnings.warn("Recording.names is now Recording.channels", DeprecationWarning, stacklevel=2)
        return self.channels

    def __post_init__(self) -> None:
        where = f"recording {self.source}" if self.source else "recording"
        names = tuple(str(name) for name in self.channels)
        units = tuple(canonical_unit(str(unit)) for unit in self.units)
        data = np.array(self.data, dtype=float, copy=True)
        if data.ndim == 1:
            data = data[:, None]
        if data.ndim != 2:
            raise InputError(where, f"data has {data.ndim} dimensions; expected (n_samples, n_channels)")
        if len(names) != data.shape[1] or len(units) != data.shape[1]:
            raise InputError(
                where,
                f"{len(names)} names and {len(units)} units for {data.shape[1]} data columns; expected one each",
            )
        if data.shape[0] < 2:
            raise InputError(where, f"has {data.shape[0]} samples; expected at least 2")
        if not (np.isfinite(self.time_step) and self.time_step > 0):
            raise InputError(f"{where}: time_step", f"got {self.time_step!r} s; expected > 0")
        if not np.isfinite(self.start_time):
            raise InputError(f"{where}: start_time", f"got {self.start_time!r} s; expected a finite time")
        seen: set[str] = set()
        for name in names:
            if not name:
                raise InputError(where, "a channel has an empty name")
            if name in seen:
                raise InputError(f"{where}: channel {name!r}", "appears twice; expected unique channel names")
            seen.add(name)
        kinds = tuple(
            unit_kind(unit, where=f"{where}: channel {name!r}")[0] for name, unit in zip(names, units, strict=True)
        )
        check_finite(data, names, where)
        data.setflags(write=False)
        object.__setattr__(self, "channels", names)
        object.__setattr__(self, "units", units)
        object.__setattr__(self, "data", data)
        object.__setattr__(self, "time_step", float(self.time_step))
        object.__setattr__(self, "start_time", float(self.start_time))
        object.__setattr__(self, "kinds", kinds)

    # ------------------------------------------------------------ properties
    @property
    def n_samples(self) -> int:
        """Number of samples a channel."""
        return int(self.data.shape[0])

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return int(self.data.shape[1])

    @property
    def rate(self) -> float:
        """Sampling rate [Hz]."""
        return 1.0 / self.time_step

    @property
    def duration(self) -> float:
        """Time from the first sample to one step after the last [s]."""
        return self.n_samples * self.time_step

    @property
    def time(self) -> NDArray[np.float64]:
        """Sample times [s]: ``start_time + k * time_step``."""
        return self.start_time + np.arange(self.n_samples) * self.time_step

    @property
    def si_units(self) -> tuple[str, ...]:
        """The SI unit of each column of :attr:`data` (``"m/s^2"``, ``"m"``, ``"N"``, ``"m^3/s"``)."""
        return tuple(KIND_SI[kind][0] for kind in self.kinds)

    # --------------------------------------------------------------- methods
    def index(self, name: str) -> int:
        """Column of a channel by name."""
        try:
            return self.channels.index(name)
        except ValueError:
            where = f"recording {self.source}" if self.source else "recording"
            raise InputError(
                f"{where}: channel {name!r}", f"not recorded; expected one of {', '.join(self.channels)}"
            ) from None

    def channel(self, name: str) -> NDArray[np.float64]:
        """One channel's samples in SI (n_samples,)."""
        return self.data[:, self.index(name)]

    def kind(self, name: str) -> str:
        """``"acceleration"``, ``"displacement"``, ``"force"`` or ``"flow"``."""
        return self.kinds[self.index(name)]

    def select(self, names: Sequence[str]) -> Recording:
        """A recording of only these channels, in this order."""
        names = check_selection(names, self.channels, f"recording {self.source}" if self.source else "recording")
        columns = [self.index(name) for name in names]
        return Recording(
            time_step=self.time_step,
            channels=tuple(names),
            units=tuple(self.units[i] for i in columns),
            data=self.data[:, columns],
            start_time=self.start_time,
            source=self.source,
        )


def check_finite(data: NDArray[np.float64], names: Sequence[str], where: str) -> None:
    """One-line error naming the first channel with a NaN or infinite sample."""
    bad = ~np.isfinite(data)
    if bad.any():
        row, column = np.argwhere(bad)[0]
        raise InputError(
            f"{where}: channel {names[column]!r}",
            f"sample {int(row)} is {float(data[row, column])!r}; expected finite samples",
        )


def check_selection(names: Sequence[str], available: Sequence[str], where: str) -> list[str]:
    """The channels asked for, checked: each present once in the file and asked once."""
    if isinstance(names, str):
        names = [part.strip() for part in names.split(",")]
    asked = [str(name) for name in names]
    if not asked:
        raise InputError(f"{where}: channels", "empty selection; expected at least one channel name")
    seen: set[str] = set()
    for name in asked:
        if name in seen:
            raise InputError(f"{where}: channel {name!r}", "asked for twice; expected each channel once")
        seen.add(name)
        count = list(available).count(name)
        if count == 0:
            raise InputError(f"{where}: channel {name!r}", f"not in the file; expected one of {', '.join(available)}")
        if count > 1:
            raise InputError(f"{where}: channel {name!r}", f"appears {count} times in the file; expected once")
    return asked


def uniform_time_step(time: NDArray[np.float64], where: str) -> float:
    """The step of a uniformly sampled time column [s], or a one-line error
    naming the first sample where it is not uniform."""
    if time.size < 2:
        raise InputError(f"{where}: channel 'time_s'", f"has {time.size} samples; expected at least 2")
    step = float(time[-1] - time[0]) / (time.size - 1)
    steps = np.diff(time)
    if not step > 0:
        raise InputError(f"{where}: channel 'time_s'", "does not increase; expected uniform steps")
    deviation = np.abs(steps - step)
    worst = int(np.argmax(deviation))
    if deviation[worst] > UNIFORM_TOLERANCE * step:
        raise InputError(
            f"{where}: channel 'time_s'",
            f"step {steps[worst]:.6g} s at t = {time[worst]:.6g} s differs from the mean step {step:.6g} s;"
            " expected a uniform rate",
        )
    return step
