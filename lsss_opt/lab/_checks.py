"""Checks of a virtual test's inputs, and its size before anything is allocated."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError, LsssError
from ..limits import SHAKER_KINDS, LimitSettings, building_traces, capacities, kind_of_output, limit_key, limit_word
from ._plant import Plant
from ._signals import Command, Excitation, ShakerRandom, ShakerSweep
from ._signals import _level as _positive  # one check of a level, for signals and tests alike

_KIND_OF_UNIT = {"m/s^2": "acceleration", "m": "displacement", "N": "force", "m^3/s": "flow"}
#: Longest ambient warm-up before the recorder starts [s].
MAX_WARM_UP = 120.0
#: Recording after a command ends, unless a duration is given [s].
COMMAND_TAIL = 2.0
#: The recorder's usual rate, the CLI's default [Hz].
DEFAULT_RATE = 200.0


def _duration(excitation: Excitation, duration: float | None, start_delay: float) -> float:
    """The recording's length [s]: as given, or a command's own and COMMAND_TAIL; long enough for the test."""
    if isinstance(excitation, Command):
        needed = start_delay + excitation.duration
        if duration is None:
            duration = needed + COMMAND_TAIL
        elif _positive(duration, "duration", "s") < needed:
            raise InputError(
                "duration", f"got {duration:g} s; expected at least {needed:g} s (start delay + the command)"
            )
    elif duration is None:
        raise InputError("duration", "missing; expected the length of the recording [s]")
    duration = _positive(duration, "duration", "s")
    if start_delay >= duration:
        raise InputError("start_delay", f"got {start_delay:g} s; expected less than the duration {duration:g} s")
    if isinstance(excitation, (ShakerRandom, ShakerSweep)):
        length = duration - start_delay
        if length * excitation.band[0] < 5:
            raise InputError(
                "duration",
                f"leaves {length:g} s of signal, under 5 periods of {excitation.band[0]:g} Hz; expected a longer test",
            )
    return duration


def _check_size(n_fine: float, n_columns: int, duration: float, rate: float) -> None:
    """Refuse a test whose fine grid would not fit in memory: ``n_fine`` points of ``n_columns`` signals
    (inputs, states, outputs), at ``duration`` [s] and ``rate`` [Hz]."""
    from .._memory import check_samples, sample_budget

    most = sample_budget(n_columns)
    if n_fine <= most:
        return
    per_second = n_fine / duration
    if n_fine * DEFAULT_RATE / rate <= most:  # the record's length would do at an ordinary rate: the rate is off
        field, value = "rate", f"{rate:g} Hz for {duration:g} s"
        advice = f"a rate of at most {rate * most / n_fine:.3g} Hz for {duration:g} s, or a shorter duration"
    else:
        field, value = "duration", f"{duration:g} s at {rate:g} Hz"
        advice = f"a duration of at most {most / per_second:.3g} s at {rate:g} Hz, or a lower rate"
    check_samples(n_fine, n_columns, field=field, value=value, advice=advice)


def _warm_up(plant: Plant) -> float:
    # Four time constants of the slowest-decaying mode: its start transient is under 2 %.
    modes = plant.building.modal_properties()
    decay = float(np.min(modes.damping_ratios * modes.circular_frequencies))
    return MAX_WARM_UP if decay <= 0 else min(4.0 / decay, MAX_WARM_UP)


def _noise_floor(
    noise_floor: Mapping[str, float] | None, names: tuple[str, ...], units: list[str]
) -> NDArray[np.float64]:
    floors = np.zeros(len(names))
    if noise_floor is None:
        return floors
    if not isinstance(noise_floor, Mapping):
        raise InputError("noise_floor", f"got {noise_floor!r}; expected a mapping of kind or channel -> RMS [SI]")
    kinds = [_KIND_OF_UNIT[unit] for unit in units]
    for key, value in noise_floor.items():
        level = _positive(value, f"noise_floor[{key!r}]", "SI", zero=True)
        matched = [i for i, (name, kind) in enumerate(zip(names, kinds, strict=True)) if key in (name, kind)]
        if not matched:
            raise InputError(
                f"noise_floor[{key!r}]",
                f"matches no recorded channel; expected a kind ({', '.join(sorted(set(kinds)))}) or a channel"
                f" ({', '.join(names)})",
            )
        floors[matched] = level
    return floors


class CapacityExceeded(LsssError):
    """The test would take the shaker past its stroke, force or flow capacity, or the building past
    a limit of the plant's ``[limits]`` (a real controller would trip its interlocks)."""


class OverloadWarning(UserWarning):
    """A test recorded with ``check_limits=False`` went past a capacity or limit: what it would have raised."""


def _check_capacities(
    outputs: NDArray[np.float64],
    time: NDArray[np.float64],
    names: tuple[str, ...],
    shaker,
    limits: LimitSettings | None = None,
    *,
    allow: bool = False,
) -> None:
    """The shaker's capacities on the fine grid, then the building's ``limits`` when given: the first overload
    raised as :class:`CapacityExceeded`, or with ``allow`` every one warned as an :class:`OverloadWarning`."""
    import warnings

    found = _overloads(outputs, time, names, shaker, limits)
    if found and not allow:
        raise CapacityExceeded(f"{found[0]}; lower the level (or allow the overload)")
    for message in found:
        warnings.warn(OverloadWarning(f"{message} (recorded as allowed)"), stacklevel=3)


def _overloads(
    outputs: NDArray[np.float64],
    time: NDArray[np.float64],
    names: tuple[str, ...],
    shaker,
    limits: LimitSettings | None,
) -> list[str]:
    """One sentence for each of the shaker's limits, then each building limit, that the test exceeds."""
    found = []
    for kind in SHAKER_KINDS:  # the table's (lsss_opt.limits): stroke, force, flow
        name, capacity, unit = kind.name, getattr(shaker, kind.source), kind.unit.replace("**", "^")
        trace = np.abs(outputs[:, names.index(name)])
        index = int(np.argmax(trace))
        if trace[index] > capacity:
            found.append(
                f"the test takes the shaker's {name} to {trace[index]:.4g} {unit} at t = {time[index]:.3f} s,"
                f" over its capacity {capacity:.4g} {unit}"
            )
    if limits is not None:
        found.extend(_building_overloads(outputs, time, names, limits))
    return found


def _building_overloads(
    outputs: NDArray[np.float64], time: NDArray[np.float64], names: tuple[str, ...], limits: LimitSettings
) -> list[str]:
    """The building-side limits on the fine grid (:func:`lsss_opt.limits.building_traces`): each story's
    drift ratio from the floor displacements, each floor's absolute acceleration."""
    n = sum(1 for name in names if name[0] == "a" and name[1:].isdigit())
    acceleration = outputs[:, [names.index(f"a{i + 1}") for i in range(n)]]
    has_x = "x1" in names
    displacement = outputs[:, [names.index(f"x{i + 1}") for i in range(n)]] if has_x else np.zeros_like(acceleration)
    capacity = capacities((), limits, n)
    found = []
    for name, trace in building_traces(displacement, acceleration, limits).items():
        index = int(np.argmax(np.abs(trace)))
        peak = float(abs(trace[index]))
        if peak > capacity[name]:
            kind = kind_of_output(name)
            found.append(
                f"the test takes the {limit_word(limit_key(name))} to {peak:.4g} {kind.unit or '(ratio)'}"
                f" at t = {time[index]:.3f} s, over its limit {capacity[name]:.4g}"
            )
    return found
