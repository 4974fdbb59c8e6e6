"""The drive signal: a designed command at the controller's rate, in its unit.

The design assumes the controller plays the command samples with linear
interpolation between them (:mod:`lsss_opt.design.verify` plays them so). A
controller running at its own rate therefore gets that same piecewise-linear
function sampled at its rate: ``x(j / rate) = interp(j / rate, t_k, x_k)``,
holding the last value past the end, as the verification does.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError

__all__ = ["UNITS", "DriveSignal", "drive_signal", "read_command_csv"]

#: Units a drive file may carry, as metres per unit.
UNITS = {"m": 1.0, "cm": 1e-2, "mm": 1e-3, "in": 0.0254}

#: A command end within this of zero [m] is at rest (the design ends at zero to solver precision).
REST_TOLERANCE = 1e-9


@dataclass(frozen=True)
class DriveSignal:
    """A command as a controller plays it.

    Attributes
    ----------
    channels : tuple of str
        Channel names, one a shaker.
    unit : str
        Unit of :attr:`samples` (``m``, ``mm`` or ``in``).
    rate : float
        Sample rate [Hz].
    samples : ndarray
        (n, channels) command at ``j / rate`` [unit].
    design_time_step : float
        Time step of the designed command [s].
    ramp_in, ramp_out : float
        Cosine ramps added before and after the designed command [s]; zero
        where the command is at rest there (by design it is at both ends).
    level : float
        Fraction of the designed command the samples are, 0 < level <= 1 [-]
        (1: the design itself; 0.5: a 50 % trial run).
    notes : tuple of str
        What was done, in sentences.
    """

    channels: tuple[str, ...]
    unit: str
    rate: float
    samples: NDArray[np.float64]
    design_time_step: float
    ramp_in: float
    ramp_out: float
    notes: tuple[str, ...]
    level: float = 1.0

    @property
    def time(self) -> NDArray[np.float64]:
        """Sample times [s], the designed command's start at ``ramp_in``."""
        return np.arange(self.samples.shape[0]) / self.rate

    @property
    def metres(self) -> NDArray[np.float64]:
        """:attr:`samples` in metres [m]."""
        return self.samples * UNITS[self.unit]


def read_command_csv(path: str | Path) -> tuple[float, dict[str, NDArray[np.float64]]]:
    """The design time step [s] and the command columns [m] of a ``command.csv``
    (read by :func:`lsss_opt.design.read_command_table`, the one reader).

    The shaker columns are ``xc_m`` (one shaker, channel ``shaker``),
    ``xc<i>_m`` (several shakers, channels ``shaker1``, ``shaker2``, ...) or
    ``xc_<name>_m`` (channel ``<name>``).
    """
    from .._atomic import settle
    from ..design import read_command_table

    settle(Path(path).parent)  # a design's files cut by a SIGKILL mid-commit: completed before one is read
    times, channels = read_command_table(path, field="command")
    file = Path(path)
    steps = np.diff(times)
    step = float(times[-1] - times[0]) / (times.size - 1)
    if step <= 0 or np.max(np.abs(steps - step)) > 1e-6 * step:
        raise InputError("command", f"{file}: time_s is not evenly spaced; expected the design's uniform time step")
    return step, channels


def _check_size(columns: NDArray, end: float, rate: float, ramp: float) -> None:
    """Refuse a drive that would not fit in memory, before it is built: a --rate or a --ramp too large."""
    from .._memory import check_samples, sample_budget

    ends = int(np.any(np.abs(columns[0]) > REST_TOLERANCE)) + int(np.any(np.abs(columns[-1]) > REST_TOLERANCE))
    ramps = ramp * ends if ramp > 0 else 0.0
    count = (end + ramps) * rate + 1 + ends
    if count <= sample_budget(columns.shape[1]):
        return
    most = sample_budget(columns.shape[1])
    if ramps * rate > end * rate:
        field, value = "--ramp", f"{ramp:g} s"
        advice = f"a --ramp of at most {max((most / rate - end) / ends, 0):.3g} s at {rate:g} Hz"
    else:
        field, value = "--rate", f"{rate:g} Hz"
        advice = f"a --rate of at most {most / (end + ramps):.3g} Hz for this {end + ramps:g} s drive"
    check_samples(count, columns.shape[1], field=field, value=value, advice=advice)


def _rounding_note(
    columns: NDArray, played: NDArray, design_times: NDArray, times: NDArray, rate: float, step: float, unit: str
) -> list[str]:
    """What a rate that is not a whole multiple of the design's does to its samples (none where it is)."""
    ratio = rate * step
    if abs(ratio - round(ratio)) <= 1e-9 * ratio:
        return []
    # Between whole-multiple samples the two piecewise-linear functions are one; otherwise the
    # design's knots (where the command's slope changes) fall between samples and are cut.
    cut = max(
        float(np.max(np.abs(np.interp(design_times, times, played[:, i]) - columns[:, i])))
        for i in range(columns.shape[1])
    )
    return [
        f"{rate:g} Hz is not a whole multiple of the design's {1.0 / step:g} Hz: the design's samples fall"
        f" between the drive's, which round them off by up to {cut / UNITS[unit]:.3g} {unit}; the force, which"
        " follows the command's changes of slope, can differ by several per cent: prefer a whole multiple"
    ]


def _ramp(duration: float, rate: float) -> NDArray[np.float64]:
    # 0 -> 1 as (1 - cos(pi t / T)) / 2: zero slope at both ends.
    count = max(1, math.ceil(duration * rate - 1e-9))
    return 0.5 * (1.0 - np.cos(np.pi * np.arange(count) / count))


def drive_signal(
    commands: Mapping[str, ArrayLike] | ArrayLike,
    design_time_step: float,
    *,
    rate: float,
    unit: str = "m",
    ramp: float = 0.0,
    channels: Sequence[str] | None = None,
    level: float | str = 1.0,
) -> DriveSignal:
    """Resample designed commands to a controller's rate, as the design plays them.

    Parameters
    ----------
    commands
        Command samples at ``k * design_time_step`` [m]: a mapping channel name
        -> samples, or an array (one column a shaker).
    design_time_step
        Time step of the designed command [s].
    rate
        Controller sample rate [Hz], at least the design's ``1 / design_time_step``.
    unit
        ``m``, ``cm``, ``mm`` or ``in`` (either case).
    ramp
        Length of a cosine ramp [s] from rest to the command's first value and
        from its last value back to rest, added only at an end where the command
        is not at rest (a design with ``end_at_rest`` starts and ends there, so
        it gets none).
    channels
        Channel names (default: the mapping's keys, or ``shaker``, ``shaker2``...).
    level
        Fraction of the designed command to play, 0 < level <= 1 [-]
        (``"50%"`` or 0.5 for a trial run at half scale): every sample times it.

    Notes
    -----
    ``x(t_j) = x_k + (x_{k+1} - x_k) (t_j - t_k) / dt`` for ``t_k <= t_j <= t_{k+1}``,
    ``t_j = j / rate`` up to the first ``t_j >= t_N`` (held past ``t_N``).
    """
    if isinstance(commands, Mapping):
        names = list(commands)
        columns = np.column_stack([np.asarray(commands[name], dtype=float) for name in names])
    else:
        columns = np.asarray(commands, dtype=float)
        columns = columns[:, None] if columns.ndim == 1 else columns
        names = ["shaker"] + [f"shaker{i + 2}" for i in range(columns.shape[1] - 1)]
    if channels is not None:
        if len(channels) != columns.shape[1] or any(not isinstance(c, str) or not c.strip() for c in channels):
            raise InputError("--channel", f"got {list(channels)!r}; expected {columns.shape[1]} non-empty name(s)")
        names = list(channels)
    if columns.ndim != 2 or columns.shape[0] < 2 or not np.all(np.isfinite(columns)):
        raise InputError("command", "expected at least two finite samples a channel [m]")
    given, unit = unit, unit.lower() if isinstance(unit, str) else unit  # "MM" is mm: no drive unit is upper-case
    if unit not in UNITS:
        raise InputError("--unit", f"got {given!r}; expected one of {', '.join(UNITS)}")
    if not (isinstance(design_time_step, (int, float)) and design_time_step > 0):
        raise InputError("design_time_step", f"got {design_time_step!r}; expected a positive step [s]")
    design_rate = 1.0 / design_time_step
    if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not math.isfinite(rate) or rate <= 0:
        raise InputError("--rate", f"got {rate!r}; expected a positive sample rate in Hz")
    if rate < design_rate * (1 - 1e-9):
        raise InputError(
            "--rate",
            f"got {rate:g} Hz; the command was designed at {design_rate:g} Hz (time step {design_time_step:g} s):"
            " a slower controller cannot play it as designed; expected at least that rate",
        )
    if not (isinstance(ramp, (int, float)) and math.isfinite(ramp) and ramp >= 0):
        raise InputError("--ramp", f"got {ramp!r}; expected a ramp length >= 0 s")
    from .._level import level_text, parse_level

    level = parse_level(level)
    columns = columns * level
    end = design_time_step * (columns.shape[0] - 1)
    _check_size(columns, end, rate, ramp)
    count = math.ceil(end * rate - 1e-9) + 1
    times = np.arange(count) / rate
    design_times = np.arange(columns.shape[0]) * design_time_step
    played = np.column_stack([np.interp(times, design_times, columns[:, i]) for i in range(columns.shape[1])])
    notes = [
        f"resampled from {design_rate:g} Hz to {rate:g} Hz by linear interpolation between the design's samples,"
        " as the design assumes the controller plays them"
    ]
    if level != 1.0:
        notes.append(f"played at {level_text(level)} of the designed command (every sample times {level:g})")
    notes.extend(_rounding_note(columns, played, design_times, times, rate, design_time_step, unit))
    first, last = played[0], played[-1]
    ramp_in = ramp_out = 0.0
    if ramp > 0:
        up = _ramp(ramp, rate)
        if np.any(np.abs(first) > REST_TOLERANCE):
            played = np.vstack([np.outer(up, first), played])
            ramp_in = up.size / rate
            notes.append(f"the command starts off rest: a {ramp_in:g} s cosine ramp leads to its first value")
        if np.any(np.abs(last) > REST_TOLERANCE):
            played = np.vstack([played, np.outer(up[::-1], last)])  # ends on exactly zero
            ramp_out = up.size / rate
            notes.append(f"the command ends off rest: a {ramp_out:g} s cosine ramp brings it back to zero")
        if not ramp_in and not ramp_out:
            notes.append("no ramp added: the command already starts and ends at rest (the design holds it there)")
    return DriveSignal(
        channels=tuple(names),
        unit=unit,
        rate=float(rate),
        samples=played / UNITS[unit],
        design_time_step=float(design_time_step),
        ramp_in=ramp_in,
        ramp_out=ramp_out,
        notes=tuple(notes),
        level=level,
    )
