"""Channels as a file holds them, before the checks and the conversion to SI."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError
from ..units import to_si
from ._recording import Recording, check_finite, check_selection, uniform_time_step
from ._units import canonical_unit, unit_kind

#: The time column of a CSV or MAT file [s]: every format reader's, so they need not import each other.
TIME_COLUMN = "time_s"


@dataclass
class RawRecording:
    """What a reader found: names, units and samples per channel, a time
    column or a time step, in the file's own units."""

    where: str
    names: list[str] = field(default_factory=list)
    units: list[str] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)
    samples: list[NDArray[np.float64]] = field(default_factory=list)
    time: NDArray[np.float64] | None = None
    time_step: float | None = None
    start_time: float = 0.0

    def add(self, name: str, unit: str, values: NDArray[np.float64], *, label: str | None = None) -> None:
        """Append a channel (``label``: its name in the file, for messages)."""
        self.names.append(name)
        self.units.append(canonical_unit(unit))
        self.labels.append(label if label is not None else name)
        self.samples.append(np.asarray(values, dtype=float).reshape(-1))

    def checked(self, *, rate: float | str | None, channels: list[str] | str | None) -> Recording:
        """The :class:`Recording`, after every check, in SI.

        Checks, each a one-line :class:`InputError` naming the file and channel:
        channels asked for present and not duplicated, known units, equal
        lengths, finite samples, a uniform time column (or a rate) agreeing
        with any rate given.
        """
        where = self.where
        if not self.names:
            raise InputError(where, "has no data channels; expected columns such as a1_m_s2, force_n")
        if channels is None:
            selected = list(range(len(self.names)))
            for index, name in enumerate(self.names):
                if self.names.index(name) != index:
                    raise InputError(
                        f"{where}: channel {self.labels[index]!r}",
                        f"duplicates channel {self.labels[self.names.index(name)]!r}; expected unique names"
                        " (or ask for the channels you need)",
                    )
        else:
            asked = check_selection(channels, self.names, where)
            selected = [self.names.index(name) for name in asked]
        factors = [unit_kind(self.units[i], where=f"{where}: channel {self.labels[i]!r}")[1] for i in selected]
        if self.time is not None:
            reference, reference_size = "time_s", self.time.size
        else:
            reference, reference_size = self.labels[selected[0]], self.samples[selected[0]].size
        for i in selected:
            if self.samples[i].size != reference_size:
                raise InputError(
                    f"{where}: channel {self.labels[i]!r}",
                    f"has {self.samples[i].size} samples, {reference!r} {reference_size}; expected equal lengths",
                )
        data = np.column_stack([self.samples[i] for i in selected])
        check_finite(data, [self.labels[i] for i in selected], where)
        time_step, start_time = self._time_step(rate)
        return Recording(
            time_step=time_step,
            channels=tuple(self.names[i] for i in selected),
            units=tuple(self.units[i] for i in selected),
            data=data * np.array(factors),
            start_time=start_time,
            source=where.removeprefix("recording "),
        )

    def _time_step(self, rate: float | str | None) -> tuple[float, float]:
        where = self.where
        given = None
        if rate is not None:
            hertz = to_si(rate, field=f"{where}: rate", unit="Hz", default_unit="Hz")
            if not hertz > 0:
                raise InputError(f"{where}: rate", f"got {rate!r}; expected a rate > 0 Hz")
            given = 1.0 / hertz
        if self.time is not None:
            if not np.all(np.isfinite(self.time)):
                check_finite(self.time[:, None], ["time_s"], where)
            step = uniform_time_step(self.time, where)
            if given is not None and abs(step - given) > 1e-3 * given:
                raise InputError(
                    f"{where}: rate",
                    f"{1 / given:.6g} Hz disagrees with the file's time_s column ({1 / step:.6g} Hz);"
                    " expected the same rate or no rate",
                )
            if self.time_step is not None and abs(step - self.time_step) > 1e-3 * self.time_step:
                raise InputError(
                    f"{where}: channel 'time_s'",
                    f"steps of {step:.6g} s disagree with the file's own rate ({1 / self.time_step:.6g} Hz)",
                )
            return step, float(self.time[0])
        if self.time_step is not None:
            if given is not None and abs(self.time_step - given) > 1e-3 * given:
                raise InputError(
                    f"{where}: rate",
                    f"{1 / given:.6g} Hz disagrees with the file's own rate ({1 / self.time_step:.6g} Hz);"
                    " expected the same rate or no rate",
                )
            return self.time_step, self.start_time
        if given is None:
            raise InputError(
                f"{where}: channel 'time_s'", "missing and no rate given; expected a time_s column or a rate [Hz]"
            )
        return given, self.start_time
