"""Conversion of quantities with units to SI at the package's edge.

Inside :mod:`lsss_opt` every physical quantity is a plain float in SI units.
Values from users may carry units (``"15 kip"``, ``"90 gpm"``,
``"kip*s**2/in"``); they are converted here with :mod:`pint`.
"""

from __future__ import annotations

import math
import tokenize
from functools import lru_cache
from typing import Any

import pint

from .errors import InputError

__all__ = ["to_si", "unit_factor"]


@lru_cache(maxsize=1)
def _registry() -> pint.UnitRegistry:
    # pint parses its definitions file on every start (half a second, more than a design of the paper's
    # example); with its cache folder (the user's cache directory) a later start reads them parsed. Where that
    # folder cannot be used, the registry is built as before: the units are the same either way.
    try:
        registry = pint.UnitRegistry(cache_folder=":auto:")
    except Exception:
        registry = pint.UnitRegistry()
    # Oil-flow units of hydraulics data sheets; pint has gallon and liter but
    # not these two abbreviations.
    registry.define("gpm = gallon / minute")
    registry.define("lpm = liter / minute")
    return registry


def _close_units(text: str, name: str, target: str | None) -> list[str]:
    """Unit names spelled like ``name`` ("gpm" for "gmp"), those that give ``text`` ``target``'s dimension first.

    Only on the error path (difflib over the registry's names, then a parse of each near one in place).
    """
    import difflib
    import re

    registry = _registry()
    near = difflib.get_close_matches(name, sorted(set(dir(registry))), n=12, cutoff=0.6)
    if target is None:
        return near[:3]
    wanted = registry.Quantity(target).dimensionality
    fitting = []
    for candidate in near:
        try:
            replaced = re.sub(rf"\b{re.escape(name)}\b", candidate, text)
            if registry.Quantity(replaced).dimensionality == wanted:
                fitting.append(candidate)
        except Exception:  # an attribute of the registry that is not a unit, or the text still unreadable
            continue
    return fitting[:3]


def _parse(text: str, field: str, target: str | None = None) -> pint.Quantity:
    # pint's parser also fails with AssertionError ("15 m /", " "), tokenize.TokenError
    # ("((") and ZeroDivisionError ("1/0 m").
    try:
        return _registry().Quantity(text)
    except pint.errors.UndefinedUnitError as exc:
        unknown = ", ".join(repr(name) for name in exc.unit_names)
        close = [name for unit in exc.unit_names for name in _close_units(text, unit, target)]
        hint = f"; did you mean {' or '.join(repr(name) for name in close)}?" if close else ""
        raise InputError(field, f"cannot read {text!r} as a quantity: unknown unit {unknown}{hint}") from None
    except (
        pint.errors.PintError,
        ValueError,
        TypeError,
        AttributeError,
        AssertionError,
        ArithmeticError,
        tokenize.TokenError,
    ) as exc:
        raise InputError(field, f"cannot read {text!r} as a quantity ({exc})") from None


def _float(magnitude: Any, value: Any, field: str) -> float:
    try:
        return float(magnitude)
    except OverflowError:  # an int such as 10**400 has no float
        raise InputError(field, f"got {value!r}; expected a finite quantity") from None


def unit_factor(unit: str, target: str, *, field: str) -> float:
    """Factor that converts a value in ``unit`` to ``target``.

    Parameters
    ----------
    unit
        Unit expression, e.g. ``"kip*s**2/in"``.
    target
        SI unit expression the value is wanted in, e.g. ``"kg"``.
    field
        Name of the input, used in error messages.

    Returns
    -------
    float
        ``value_in_target = factor * value_in_unit``.
    """
    if not isinstance(unit, str) or not unit.strip():
        raise InputError(field, f"got {unit!r}; expected a unit name such as {target!r}")
    quantity = _parse(unit, field, target)
    try:
        return _float(quantity.to(target).magnitude, unit, field)
    except pint.errors.DimensionalityError:
        raise InputError(
            field,
            f"unit {unit!r} has dimension {quantity.dimensionality}; expected a unit of"
            f" {_parse(target, field).dimensionality} such as {target!r}",
        ) from None


def _check_angular(quantity: pint.Quantity, value: Any, unit: str, field: str) -> None:
    # pint treats the radian as dimensionless, so "8 Hz" would pass as 8 rad/s,
    # wrong by 2 pi; a circular frequency must say rad/s.
    target_is_angular = "radian" in str(_registry().Quantity(unit).units)
    if target_is_angular and "radian" not in str(quantity.units):
        raise InputError(
            field,
            f"got {value!r}; expected a circular frequency in rad/s (pint cannot tell Hz from rad/s;"
            f" multiply a frequency in Hz by 2 pi)",
        )


def to_si(value: Any, *, field: str, unit: str, default_unit: str | None = None) -> float:
    """Convert a user quantity to a float in the SI unit ``unit``.

    Parameters
    ----------
    value
        A string with units (``"15 kip"``), a :class:`pint.Quantity`, or a
        bare number. A bare number is read in ``default_unit``; it is rejected
        when ``default_unit`` is None, since its unit would be a guess.
    field
        Name of the input, used in error messages.
    unit
        SI unit the result is expressed in, e.g. ``"N"``, ``"m**3/s"``.
    default_unit
        Unit of a bare number, if bare numbers are accepted.

    Returns
    -------
    float
        Finite magnitude in ``unit``.
    """
    if isinstance(value, bool):
        raise InputError(field, f"got {value!r}; expected a quantity such as '1 {unit}'")
    if isinstance(value, (int, float)):
        if default_unit is None:
            raise InputError(field, f"got the bare number {value!r}; give it with a unit, e.g. '{value} {unit}'")
        magnitude = _float(value, value, field) * unit_factor(default_unit, unit, field=field)
    elif isinstance(value, str):
        quantity = _parse(value, field, unit)
        if isinstance(quantity, (int, float)) or (
            quantity.dimensionless and not _registry().Quantity(unit).dimensionless
        ):
            raise InputError(field, f"got {value!r} with no unit; expected a quantity in {unit!r}")
        _check_angular(quantity, value, unit, field)
        try:
            magnitude = _float(quantity.to(unit).magnitude, value, field)
        except pint.errors.DimensionalityError:
            raise InputError(
                field,
                f"got {value!r} of dimension {quantity.dimensionality}; expected a quantity convertible to {unit!r}",
            ) from None
    elif isinstance(value, pint.Quantity):
        try:
            magnitude = _float(value.to(unit).magnitude, value, field)
        except pint.errors.DimensionalityError:
            raise InputError(field, f"got {value!r}; expected a quantity convertible to {unit!r}") from None
    else:
        raise InputError(field, f"got {value!r} of type {type(value).__name__}; expected a quantity")
    if not math.isfinite(magnitude):
        raise InputError(field, f"got {value!r}; expected a finite quantity")
    return magnitude
