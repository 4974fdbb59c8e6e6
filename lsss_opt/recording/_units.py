"""Channel units of recordings: the CSV name suffixes and the header units of
RPC III files, converted to SI with pint (:mod:`lsss_opt.units`)."""

from __future__ import annotations

from functools import lru_cache

from ..errors import InputError
from ..units import unit_factor

#: CSV (and MAT variable) name suffix -> the unit it stands for, as written in reports.
SUFFIX_UNITS: dict[str, str] = {
    "m_s2": "m/s^2",
    "g": "g",
    "m": "m",
    "mm": "mm",
    "in": "in",
    "n": "N",
    "kn": "kN",
    "kip": "kip",
    "m3_s": "m^3/s",
}

#: SI unit of each kind of channel, and its CSV suffix.
KIND_SI: dict[str, tuple[str, str]] = {
    "acceleration": ("m/s^2", "m_s2"),
    "displacement": ("m", "m"),
    "force": ("N", "n"),
    "flow": ("m^3/s", "m3_s"),
}

# Spellings of the same units in instrument headers -> the canonical text above.
_ALIASES: dict[str, str] = {
    "m/s**2": "m/s^2",
    "m/s²": "m/s^2",
    "m/s/s": "m/s^2",
    "m s^-2": "m/s^2",
    "m/sec^2": "m/s^2",
    "g": "g",
    "gn": "g",
    "g's": "g",
    "n": "N",
    "kn": "kN",
    "kip": "kip",
    "kips": "kip",
    "m**3/s": "m^3/s",
    "m³/s": "m^3/s",
    "in": "in",
    "inch": "in",
    "mm": "mm",
    "m": "m",
}

_TARGETS = {kind: si.replace("^", "**") for kind, (si, _) in KIND_SI.items()}


def canonical_unit(text: str) -> str:
    """The canonical spelling of a channel unit (``"m/s**2"`` -> ``"m/s^2"``)."""
    stripped = text.strip()
    return _ALIASES.get(stripped.lower(), stripped)


def _pint_text(unit: str) -> str:
    # In pint "g" is the gram; on an accelerometer channel it is standard gravity.
    return "standard_gravity" if unit == "g" else unit


def unit_kind(unit: str, *, where: str = "unit") -> tuple[str, float]:
    """The kind of quantity a channel unit measures and its factor to SI.

    Parameters
    ----------
    unit
        Unit text (``"g"`` is standard gravity; ``"m/s**2"``, ``"kip"`` and any
        pint unit of these kinds are accepted).
    where
        ``"recording FILE: channel 'NAME'"``, for the error message.

    Returns
    -------
    tuple
        ``(kind, factor)``: kind one of ``acceleration``, ``displacement``,
        ``force``, ``flow``; ``value_si = factor * value``.
    """
    unit = canonical_unit(unit)
    if not unit:
        raise InputError(where, "has no unit; expected one of acceleration, displacement, force or flow units")
    found = _kind_and_factor(unit)
    if found is not None:
        return found
    raise InputError(
        where,
        f"unit {unit!r} is not an acceleration, displacement, force or flow unit"
        f" (expected e.g. m/s^2, g, m, mm, in, N, kN, kip, m^3/s)",
    )


@lru_cache(maxsize=256)
def _kind_and_factor(unit: str) -> tuple[str, float] | None:
    # Every Recording asks for each channel's kind: a pint parse per kind tried is 3 of the 5 ms a
    # simulated run of the paper's example takes, for a handful of unit texts. None: no kind fits.
    for kind, target in _TARGETS.items():
        try:
            return kind, unit_factor(_pint_text(unit), target, field="unit")
        except InputError:
            continue
    return None


def split_suffix(column: str) -> tuple[str, str] | None:
    """``"a1_m_s2"`` -> ``("a1", "m/s^2")``; None if no known suffix ends the name."""
    lowered = column.lower()
    for suffix in sorted(SUFFIX_UNITS, key=len, reverse=True):
        tail = "_" + suffix
        if lowered.endswith(tail) and len(column) > len(tail):
            return column[: -len(tail)], SUFFIX_UNITS[suffix]
    return None


def suffix_of(unit: str) -> str | None:
    """The CSV suffix of a canonical unit, or None when it has none (e.g. lbf)."""
    for suffix, text in SUFFIX_UNITS.items():
        if text == unit:
            return suffix
    return None


def known_suffixes() -> str:
    """The suffixes, for error messages."""
    return ", ".join("_" + suffix for suffix in SUFFIX_UNITS)
