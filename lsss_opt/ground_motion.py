"""Ground acceleration records: reading, checking and simple processing.

A :class:`GroundMotion` holds a uniformly sampled acceleration record in SI
units. Records are read with :func:`load_record` (PEER ``.AT2``, two-column,
single-column or CSV text files) or built with :func:`from_array`. Every
transformation returns a new record and appends a line to its ``history``,
so a result can always be traced back to the file it came from.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .units import to_si, unit_factor

__all__ = ["GroundMotion", "from_array", "load_record"]

_FORMATS = ("at2", "two-column", "single-column", "csv")
_G = 9.80665  # standard gravity [m/s**2]
_MAX_PEAK = 10 * _G  # [m/s**2]; recorded peaks stay below ~4 g, so more means a unit slip
_FILE = "ground_motion.file"
# pint reads "g" as gram and "gal" as gallon; strong-motion files mean
# standard gravity and the galileo (cm/s**2).
_ALIASES = {"g": "standard_gravity", "G": "standard_gravity", "gal": "cm/s**2", "Gal": "cm/s**2", "GAL": "cm/s**2"}
_NPTS_DT = (
    re.compile(r"NPTS\s*=\s*(\d+)\s*,?\s*DT\s*=\s*([-+0-9.eEdD]+)", re.IGNORECASE),
    re.compile(r"^\s*(\d+)\s+([-+0-9.eEdD]+)\s+NPTS\s*,?\s*DT", re.IGNORECASE),
)
_HEADER_LINES = 10


@dataclass(frozen=True, eq=False)
class GroundMotion:
    """A uniformly sampled ground acceleration record.

    Parameters
    ----------
    time_step : float
        Sample interval [s].
    acceleration : numpy.ndarray
        Ground acceleration at ``t = k * time_step`` [m/s**2]; stored as a
        read-only 1-D float copy.
    name : str
        Short name, e.g. the file stem or the title in the file header.
    source : str
        Path or description of where the record came from.
    unit : str
        Acceleration unit declared in the file or by the user, e.g. ``"g"``.
    history : tuple of str
        Human-readable processing steps, oldest first.
    """

    time_step: float
    acceleration: np.ndarray = field(repr=False)
    name: str
    source: str
    unit: str
    history: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        values = np.array(self.acceleration, dtype=float)
        if values.ndim != 1 or values.size < 2:
            raise InputError(
                "ground_motion.acceleration", f"got shape {values.shape}; expected a 1-D array of at least 2 samples"
            )
        _check_finite(values, "ground_motion.acceleration")
        values.setflags(write=False)
        step = _positive(self.time_step, "ground_motion.time_step")
        object.__setattr__(self, "time_step", step)
        object.__setattr__(self, "acceleration", values)
        object.__setattr__(self, "history", tuple(str(line) for line in self.history))

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.acceleration.size)

    @property
    def duration(self) -> float:
        """Time of the last sample, ``(n_samples - 1) * time_step`` [s]."""
        return (self.n_samples - 1) * self.time_step

    @property
    def time(self) -> np.ndarray:
        """Sample times ``k * time_step`` [s]."""
        return np.arange(self.n_samples) * self.time_step

    @property
    def peak(self) -> float:
        """Largest absolute acceleration [m/s**2]."""
        return float(np.max(np.abs(self.acceleration)))

    @property
    def peak_time(self) -> float:
        """Time of the largest absolute acceleration [s]."""
        return int(np.argmax(np.abs(self.acceleration))) * self.time_step

    def _derived(self, values: np.ndarray, step: str, **changes: Any) -> GroundMotion:
        history = (*self.history, step)
        return dataclasses.replace(self, acceleration=values, history=history, **changes)

    def scaled(self, factor: float) -> GroundMotion:
        """Return the record multiplied by ``factor``.

        Parameters
        ----------
        factor : float
            Scale factor [-]; finite and > 0.
        """
        factor = _positive(factor, "ground_motion.scale")
        return self._derived(self.acceleration * factor, f"scaled by {factor:g}")

    def resampled(self, time_step: float) -> GroundMotion:
        """Return the record linearly interpolated onto a new time step.

        New samples are at ``k * time_step`` for every ``k`` with
        ``k * time_step <= duration`` (to a relative 1e-9, so the last sample
        survives rounding). A step equal to the current one to 1e-12 returns
        ``self``. Coarsening applies no anti-alias filter; the history says so.

        Parameters
        ----------
        time_step : float or str
            New sample interval [s]; a number or a quantity such as ``"5 ms"``.
        """
        new = to_si(time_step, field="design.time_step", unit="s", default_unit="s")
        new = _positive(new, "design.time_step")
        if math.isclose(new, self.time_step, rel_tol=1e-12):
            return self
        n_new = math.floor(self.duration / new * (1 + 1e-9)) + 1
        if n_new < 2:
            raise InputError("design.time_step", f"{new:g} s is longer than the record ({self.duration:g} s)")
        position = np.arange(n_new) * (new / self.time_step)
        # Positions off a whole index by rounding noise only are snapped, so
        # new samples that coincide with old ones copy them exactly.
        whole = np.rint(position)
        noise = np.abs(position - whole) <= 4 * np.finfo(float).eps * np.maximum(whole, 1)
        position = np.minimum(np.where(noise, whole, position), self.n_samples - 1)
        left = position.astype(int)
        right = np.minimum(left + 1, self.n_samples - 1)
        a = self.acceleration
        values = a[left] + (position - left) * (a[right] - a[left])
        step = (
            f"resampled from {self.time_step:g} s to {new:g} s by linear interpolation"
            f" ({self.n_samples} -> {n_new} samples)"
        )
        if new > self.time_step:
            step += "; coarser than the record and not low-pass filtered"
        return self._derived(values, step, time_step=new)

    def padded(self, duration: float) -> GroundMotion:
        """Return the record followed by a quiet tail of zeros.

        Parameters
        ----------
        duration : float
            Length of the tail [s]; ``round(duration / time_step)`` zeros are
            appended. 0 returns ``self``.
        """
        duration = _positive(duration, "ground_motion.quiet_tail", allow_zero=True)
        n_zero = round(duration / self.time_step)
        if duration == 0:
            return self
        if n_zero == 0:
            return self._derived(
                self.acceleration, f"quiet tail of {duration:g} s is under half a time step; no samples added"
            )
        values = np.concatenate([self.acceleration, np.zeros(n_zero)])
        tail = n_zero * self.time_step
        return self._derived(values, f"padded with {tail:.2f} s of quiet tail ({n_zero} zero samples)")


def _positive(value: Any, field_name: str, *, allow_zero: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise InputError(field_name, f"got {value!r}; expected a number")
    if not math.isfinite(value) or value < 0 or (value == 0 and not allow_zero):
        raise InputError(field_name, f"got {value!r}; expected a finite value {'>=' if allow_zero else '>'} 0")
    return float(value)


def _check_finite(values: np.ndarray, field_name: str, lines: list[int] | None = None) -> None:
    bad = np.flatnonzero(~np.isfinite(values))
    if bad.size:
        i = int(bad[0])
        where = f" (line {lines[i]})" if lines else ""
        raise InputError(
            field_name,
            f"sample {i} is {values[i]}{where}; every sample"
            f" must be a finite number ({bad.size} of {values.size} are not)",
        )


def _check_count(n: int, source: str, field_name: str) -> None:
    if n < 2:
        found = "contains no samples" if n == 0 else "has only 1 sample"
        raise InputError(field_name, f"{source} {found}; a record needs at least 2")


def _factor(unit: str) -> float:
    """Factor from ``unit`` to m/s**2, reading g and gal as strong-motion files do."""
    if not isinstance(unit, str):
        raise InputError("ground_motion.unit", f"got {unit!r}; expected a unit such as 'g'")
    return unit_factor(_ALIASES.get(unit.strip(), unit), "m/s**2", field="ground_motion.unit")


def _number(token: str, line: int) -> float:
    try:
        # Fortran writes double-precision exponents with D.
        return float(token.replace("D", "E").replace("d", "e"))
    except ValueError:
        raise InputError(
            _FILE, f"line {line}: cannot read {token!r} as a number (comment lines must start with '#')"
        ) from None


def _rows(lines: list[str], first: int = 1) -> list[tuple[int, list[float]]]:
    """Numbers of each line that is not blank or a '#' comment, with its line number."""
    return [
        (n, [_number(token, n) for token in text.replace(",", " ").split()])
        for n, text in enumerate(lines, start=first)
        if text.strip() and not text.lstrip().startswith("#")
    ]


def _flat(rows: list[tuple[int, list[float]]]) -> tuple[np.ndarray, list[int]]:
    where = [n for n, row in rows for _ in row]
    return np.array([x for _, row in rows for x in row], dtype=float), where


def _read_lines(path: Path) -> list[str]:
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(_FILE, f"cannot read {str(path)!r}: {exc.strerror or exc}") from None
    try:
        return data.decode("utf-8").splitlines()
    except UnicodeDecodeError:
        return data.decode("latin-1").splitlines()  # station names in old files


def _read_at2(lines: list[str], path: Path, unit: str | None) -> tuple[Any, ...]:
    header = [
        (index, match)
        for index, text in enumerate(lines[:_HEADER_LINES])
        for match in (p.search(text) for p in _NPTS_DT)
        if match
    ]
    if not header:
        raise InputError(
            _FILE,
            f"{path} has no 'NPTS=..., DT=...' or '... NPTS, DT' line"
            f" in its first {_HEADER_LINES} lines; is it a PEER .AT2 file?",
        )
    index, match = header[0]
    npts, step = int(match.group(1)), _number(match.group(2), index + 1)
    if not (math.isfinite(step) and step > 0):
        raise InputError(
            _FILE, f"the header of {path} (line {index + 1}) gives DT={match.group(2)}; expected a positive step [s]"
        )
    found = re.search(r"UNITS\s+OF\s+(\S+)", " ".join(lines[:index]), re.IGNORECASE)
    word = found[1].rstrip(".,;:") if found else ""
    declared = "g" if word.upper() == "G" else word.lower().replace("^", "**")
    if unit is None:
        if not declared:
            raise InputError("ground_motion.unit", f"the header of {path} names no unit; give one")
        unit = declared
    elif declared and not math.isclose(_factor(unit), _factor(declared), rel_tol=1e-9):
        raise InputError("ground_motion.unit", f"got {unit!r} but the header of {path} says UNITS OF {word}")
    values, where = _flat(_rows(lines[index + 1 :], index + 2))
    if values.size != npts:
        hint = "is it truncated?" if values.size < npts else "there are more values than that"
        raise InputError(_FILE, f"{path} has {values.size} values but its header says NPTS={npts}; {hint}")
    title = lines[1].strip() if index > 1 else ""
    return values, where, step, unit, title or path.stem


def _step_from_times(times: np.ndarray, where: list[int], source: str) -> float:
    _check_count(times.size, source, _FILE)
    _check_finite(times, _FILE, where)
    diffs = np.diff(times)
    if np.any(diffs <= 0):
        i = int(np.flatnonzero(diffs <= 0)[0]) + 1
        raise InputError(
            _FILE,
            f"time must increase: sample {i} (line {where[i]}) is at {times[i]:g} s, not after {times[i - 1]:g} s",
        )
    median = float(np.median(diffs))
    deviation = np.abs(diffs - median)
    tolerance = 1e-6 * median + 1e-9
    if deviation.max() > tolerance:
        i = int(np.argmax(deviation)) + 1
        raise InputError(
            _FILE,
            f"time step is not uniform: the interval of {diffs[i - 1]:.9g}"
            f" s ending at sample {i} (line {where[i]}) is off the median"
            f" {median:.9g} s by more than {tolerance:.2g} s; resample it first",
        )
    # Time columns are printed with few decimals; the mean step rounded to 12
    # digits is free of that printing noise.
    return float(f"{(times[-1] - times[0]) / (times.size - 1):.12g}")


def _read_csv(lines: list[str], columns: Any, step_given: bool) -> tuple[Any, Any, list[int]]:
    if not isinstance(columns, Mapping) or "acceleration" not in columns:
        raise InputError(
            "ground_motion.columns",
            f"got {columns!r}; expected a mapping like {{'time': 'Time (s)', 'acceleration': 'Accel (g)'}}",
        )
    if set(columns) - {"time", "acceleration"}:
        raise InputError("ground_motion.columns", f"got keys {sorted(columns)}; expected 'time' and 'acceleration'")
    if "time" not in columns and not step_given:
        raise InputError("ground_motion.time_step", "give time_step or columns['time']")
    kept = [(n, text) for n, text in enumerate(lines, 1) if not text.lstrip().startswith("#")]
    reader = csv.reader([text for _, text in kept], skipinitialspace=True)
    header = [name.strip() for name in next(reader, [])]
    for key, column in columns.items():
        if column not in header:
            raise InputError("ground_motion.columns", f"no column {column!r} for {key!r}; available: {header}")
    keys = [key for key in ("acceleration", "time") if key in columns]
    index = [header.index(columns[key]) for key in keys]
    rows = []
    for (n, _), row in zip(kept[1:], reader, strict=False):
        if any(cell.strip() for cell in row):
            rows.append((n, [_number(row[i] if i < len(row) else "", n) for i in index]))
    where = [n for n, _ in rows]
    table = np.array([row for _, row in rows], dtype=float).reshape(len(rows), -1)
    return table[:, 0], (table[:, 1] if "time" in columns else None), where


def load_record(
    path: str | PathLike[str],
    *,
    format: str,
    unit: str | None = None,
    time_step: float | str | None = None,
    columns: Mapping[str, str] | None = None,
    name: str | None = None,
) -> GroundMotion:
    """Read a ground acceleration record from a text file.

    Parameters
    ----------
    path : str or os.PathLike
        File to read.
    format : {"at2", "two-column", "single-column", "csv"} (either case: "AT2")
        ``"at2"``: PEER NGA file, either NPTS/DT header form; ``"two-column"``:
        time and acceleration, whitespace or comma separated;
        ``"single-column"``: accelerations in order, any number a line;
        ``"csv"``: a header row, columns picked by ``columns``. Lines
        starting with ``#`` are skipped.
    unit : str, optional
        Acceleration unit of the values, e.g. ``"g"``, ``"cm/s**2"``, ``"gal"``.
        Required except for AT2, whose header declares it.
    time_step : float or str, optional
        Sample interval [s]; a number or a quantity such as ``"0.005 s"``.
        Required for single-column and for csv without a time column;
        otherwise it must agree with the file.
    columns : mapping, optional
        For csv: ``{"time": <column>, "acceleration": <column>}``.
    name : str, optional
        Record name; defaults to the AT2 title line or the file stem.

    Returns
    -------
    GroundMotion
        The record, in m/s**2.
    """
    given_format, format = format, format.lower() if isinstance(format, str) else format  # "AT2" is at2
    if format not in _FORMATS:
        raise InputError(
            "ground_motion.format", f"got {given_format!r}; expected one of {', '.join(map(repr, _FORMATS))}"
        )
    path = Path(path)
    given = (
        None
        if time_step is None
        else _positive(
            to_si(time_step, field="ground_motion.time_step", unit="s", default_unit="s"), "ground_motion.time_step"
        )
    )
    if format != "at2" and unit is None:
        raise InputError("ground_motion.unit", f"give the acceleration unit of {path}, e.g. 'g' or 'cm/s**2'")
    lines = _read_lines(path)
    title, times, notes = path.stem, None, []
    if format == "at2":
        values, where, step, unit, title = _read_at2(lines, path, unit)
    elif format == "single-column":
        if given is None:
            raise InputError("ground_motion.time_step", "a single-column record needs one")
        values, where = _flat(_rows(lines))
        step = given
    elif format == "csv":
        values, times, where = _read_csv(lines, columns, given is not None)
    else:
        rows = _rows(lines)
        for n, row in rows:
            if len(row) != 2:
                raise InputError(_FILE, f"line {n}: expected 2 columns, found {len(row)}")
        where = [n for n, _ in rows]
        table = np.array([row for _, row in rows], dtype=float).reshape(-1, 2)
        times, values = table[:, 0], table[:, 1]
    if times is not None:
        step = _step_from_times(times, where, str(path))
        if times[0] != 0:
            notes.append(f"time column starts at {times[0]:g} s; shifted to start at 0")
    elif format == "csv":
        step = given
    if given is not None and not math.isclose(step, given, rel_tol=1e-6):
        raise InputError("ground_motion.time_step", f"got {given:g} s but {path} has a step of {step:g} s")
    record = _build(values, step, unit, name or title, str(path), where)
    return dataclasses.replace(record, history=record.history + tuple(notes))


def _build(
    values: np.ndarray, step: float, unit: str, name: str, source: str, where: list[int] | None = None
) -> GroundMotion:
    field_name = "ground_motion.acceleration" if where is None else _FILE
    _check_count(values.size, source, field_name)
    _check_finite(values, field_name, where)
    factor = _factor(unit)
    peak = float(np.max(np.abs(values)))
    if peak == 0.0:
        raise InputError(
            field_name, f"every one of the {values.size} samples of {source} is zero; a record needs motion"
        )
    if peak * factor > _MAX_PEAK:
        raise InputError(
            "ground_motion.unit",
            f"peak {peak:g} {unit} = {peak * factor / _G:.1f}"
            " g is implausible for a ground motion; is the unit right (e.g."
            " 'cm/s**2' rather than 'g')?",
        )
    loaded = f"loaded {values.size} samples at {step:g} s from {source} (in {unit}, times {factor:g} to m/s**2)"
    return GroundMotion(step, values * factor, name, source, unit, (loaded,))


def from_array(
    acceleration: Any, *, time_step: float | str, unit: str, name: str = "array", source: str = "array"
) -> GroundMotion:
    """Build a record from an array of accelerations.

    Parameters
    ----------
    acceleration : array_like
        Accelerations at ``t = k * time_step``, in ``unit``.
    time_step : float or str
        Sample interval [s]; a number or a quantity such as ``"0.01 s"``.
    unit : str
        Acceleration unit of the values, e.g. ``"g"`` or ``"m/s**2"``.
    name, source : str
        Record name and description of its origin.

    Returns
    -------
    GroundMotion
        The record, in m/s**2.
    """
    try:
        values = np.array(acceleration, dtype=float)
    except (TypeError, ValueError):
        raise InputError("ground_motion.acceleration", f"cannot read {acceleration!r} as numbers") from None
    if values.ndim != 1:
        raise InputError("ground_motion.acceleration", f"got shape {values.shape}; expected a 1-D array")
    step = to_si(time_step, field="ground_motion.time_step", unit="s", default_unit="s")
    step = _positive(step, "ground_motion.time_step")
    return _build(values, step, unit, name, source)
