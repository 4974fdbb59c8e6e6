"""Tests of :mod:`lsss_opt.units`: quantities with units converted to SI floats.

Reference factors are exact definitions written out here, not taken from pint:
1 in = 0.0254 m, 1 lbf = 0.45359237 kg * 9.80665 m/s^2, 1 US gal = 3.785411784e-3 m^3.
"""

from __future__ import annotations

import math
import re

import pint
import pytest

from lsss_opt.errors import InputError
from lsss_opt.units import to_si, unit_factor

INCH = 0.0254  # m
LBF = 0.45359237 * 9.80665  # N
KIP = 1000.0 * LBF  # N
GALLON = 3.785411784e-3  # m^3
LITRE = 1e-3  # m^3


def _raises(field: str):
    """pytest.raises for an InputError whose message starts with the field name."""
    return pytest.raises(InputError, match=rf"^{re.escape(field)}: ")


def _check_error(info, field: str) -> None:
    assert isinstance(info.value, ValueError)
    assert info.value.field == field


def test_reference_constants_are_the_published_ones():
    # Guards the factors the rest of this file relies on.
    assert KIP == pytest.approx(4448.2216152605, rel=1e-15)
    assert KIP / INCH == pytest.approx(175126.835, abs=5e-4)


# ------------------------------------------------------------------ unit_factor
@pytest.mark.parametrize(
    ("unit", "target", "expected"),
    [
        ("kip", "N", 4448.2216152605),
        ("lbf", "N", LBF),
        ("kN", "N", 1e3),
        ("in", "m", INCH),
        ("cm", "m", 1e-2),
        ("gpm", "m**3/s", GALLON / 60.0),
        ("lpm", "m**3/s", LITRE / 60.0),
        ("gpm", "lpm", GALLON / LITRE),
        ("kip*s**2/in", "kg", KIP / INCH),
        ("kip/in", "N/m", KIP / INCH),
        ("kip*s/in", "N*s/m", KIP / INCH),
        ("MN/m", "N/m", 1e6),
        ("t", "kg", 1e3),
        ("kPa", "Pa", 1e3),
        ("V/cm", "V/m", 1e2),
        ("V/MPa", "V/Pa", 1e-6),
        ("cm**3/s/V", "m**3/s/V", 1e-6),
        ("standard_gravity", "m/s**2", 9.80665),
    ],
)
def test_unit_factor_matches_exact_definitions(unit, target, expected):
    assert unit_factor(unit, target, field="f") == pytest.approx(expected, rel=1e-13)


def test_mass_unit_of_the_paper_is_175126_835_kg():
    assert unit_factor("kip*s**2/in", "kg", field="building.mass_normalized_unit") == pytest.approx(
        4448.2216152605 / 0.0254, rel=1e-14
    )
    assert unit_factor("kip*s**2/in", "kg", field="x") == pytest.approx(175126.835, abs=5e-4)


def test_ninety_gpm_is_340_7_lpm():
    assert 90.0 * unit_factor("gpm", "lpm", field="shaker.flow") == pytest.approx(340.7, abs=0.05)
    assert 90.0 * unit_factor("gpm", "m**3/s", field="shaker.flow") == pytest.approx(90 * GALLON / 60, rel=1e-14)


@pytest.mark.parametrize(
    ("unit", "target"),
    [("m", "kg"), ("kip", "kg"), ("gpm", "m**3"), ("MN/m", "N"), ("s", "m")],
)
def test_unit_factor_rejects_wrong_dimension(unit, target):
    with _raises("building.mass_unit") as info:
        unit_factor(unit, target, field="building.mass_unit")
    _check_error(info, "building.mass_unit")
    assert "dimension" in str(info.value)


@pytest.mark.parametrize("unit", ["furlongz", "((", "", "   ", "kip /", None, 3, 1.5])
def test_unit_factor_rejects_unreadable_units(unit):
    with _raises("building.stiffness_unit") as info:
        unit_factor(unit, "N/m", field="building.stiffness_unit")
    _check_error(info, "building.stiffness_unit")


# ------------------------------------------------------------------ to_si
@pytest.mark.parametrize(
    ("value", "unit", "expected"),
    [
        ("15 kip", "N", 15 * KIP),
        ("66.75 kN", "N", 66750.0),
        ("15 in", "m", 15 * INCH),
        ("38.1 cm", "m", 0.381),
        ("90 gpm", "m**3/s", 90 * GALLON / 60),
        ("340.7 lpm", "m**3/s", 340.7 * LITRE / 60),
        ("0.15 kip*s**2/in", "kg", 0.15 * KIP / INCH),
        ("150 MN/m", "N/m", 150e6),
        ("26.27 t", "kg", 26270.0),
        ("1.585e6 kPa", "Pa", 1.585e9),
        ("0.01 s", "s", 0.01),
        ("5 ms", "s", 0.005),
        ("-2 kN", "N", -2000.0),
        ("0 m", "m", 0.0),
    ],
)
def test_to_si_converts_strings(value, unit, expected):
    assert to_si(value, field="f", unit=unit) == pytest.approx(expected, rel=1e-13, abs=0.0)


def test_to_si_returns_a_plain_float():
    result = to_si("15 kip", field="f", unit="N")
    assert type(result) is float


def test_to_si_accepts_pint_quantities_from_any_registry():
    other = pint.UnitRegistry()
    assert to_si(other.Quantity(15, "kip"), field="f", unit="N") == pytest.approx(15 * KIP, rel=1e-13)
    with _raises("shaker.force") as info:
        to_si(other.Quantity(15, "m"), field="shaker.force", unit="N")
    _check_error(info, "shaker.force")


@pytest.mark.parametrize(
    ("value", "unit"),
    [("15 kip", "m"), ("15 in", "N"), ("90 gpm", "m**3"), ("1 kg", "N"), ("15 s", "m")],
)
def test_to_si_rejects_wrong_dimension(value, unit):
    with _raises("shaker.stroke") as info:
        to_si(value, field="shaker.stroke", unit=unit)
    _check_error(info, "shaker.stroke")
    assert value in str(info.value)


@pytest.mark.parametrize(
    "value",
    ["fifteen inches", "15 blargs", "((", "15 kip (", "15 m /", "   ", "", "1/0 m", "m**", "--"],
)
def test_to_si_rejects_unparseable_text(value):
    with _raises("shaker.stroke") as info:
        to_si(value, field="shaker.stroke", unit="m")
    _check_error(info, "shaker.stroke")


@pytest.mark.parametrize("value", ["15", "2.5", "1e3"])
def test_to_si_rejects_string_without_unit(value):
    with _raises("shaker.stroke") as info:
        to_si(value, field="shaker.stroke", unit="m")
    _check_error(info, "shaker.stroke")
    assert "no unit" in str(info.value)


@pytest.mark.parametrize("value", [15, 2.5, 0, -1.0])
def test_to_si_rejects_bare_numbers_without_default_unit(value):
    with _raises("shaker.stroke") as info:
        to_si(value, field="shaker.stroke", unit="m")
    _check_error(info, "shaker.stroke")
    assert "unit" in str(info.value)


def test_to_si_reads_bare_numbers_in_the_default_unit():
    assert to_si(0.01, field="design.time_step", unit="s", default_unit="s") == 0.01
    assert to_si(15, field="f", unit="m", default_unit="in") == pytest.approx(0.381, rel=1e-14)
    assert to_si(2, field="f", unit="N", default_unit="kip") == pytest.approx(2 * KIP, rel=1e-14)
    assert to_si(340.7, field="f", unit="m**3/s", default_unit="lpm") == pytest.approx(340.7e-3 / 60, rel=1e-14)
    # A string with a unit still wins over the default unit.
    assert to_si("3 ms", field="f", unit="s", default_unit="s") == pytest.approx(0.003, rel=1e-14)


def test_to_si_rejects_a_default_unit_of_the_wrong_dimension():
    with _raises("design.time_step") as info:
        to_si(1.0, field="design.time_step", unit="s", default_unit="m")
    _check_error(info, "design.time_step")


@pytest.mark.parametrize("value", [True, False])
def test_to_si_rejects_bools(value):
    with _raises("design.quiet_tail") as info:
        to_si(value, field="design.quiet_tail", unit="s", default_unit="s")
    _check_error(info, "design.quiet_tail")


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan, "inf m", "-inf m", "nan m", "1e400 m", "10**400 m"])
def test_to_si_rejects_non_finite_values(value):
    with _raises("shaker.stroke") as info:
        to_si(value, field="shaker.stroke", unit="m", default_unit="m")
    _check_error(info, "shaker.stroke")
    assert "finite" in str(info.value)


def test_to_si_rejects_huge_integers():
    with _raises("shaker.stroke") as info:
        to_si(10**400, field="shaker.stroke", unit="m", default_unit="m")
    _check_error(info, "shaker.stroke")


@pytest.mark.parametrize("value", [None, [1.0], {"value": 1}, (1, "m")])
def test_to_si_rejects_other_types(value):
    with _raises("shaker.force") as info:
        to_si(value, field="shaker.force", unit="N", default_unit="N")
    _check_error(info, "shaker.force")


@pytest.mark.parametrize("text", ["8 Hz", "50 1/s", "50 / second"])
def test_circular_frequency_must_say_rad_per_s(text):
    # pint would take these as rad/s (the radian is dimensionless): off by 2 pi for Hz.
    with pytest.raises(InputError, match="shaker.controller_pole") as info:
        to_si(text, field="shaker.controller_pole", unit="rad/s")
    assert "rad/s" in str(info.value)
    assert to_si("8 rad/s", field="shaker.controller_pole", unit="rad/s") == 8.0


@pytest.mark.parametrize(
    ("value", "unit", "hint"),
    [("90 gmp", "m**3/s", "did you mean 'gpm'?"), ("15 kipp", "N", "did you mean 'kip'?"), ("3 inn", "m", "'in'")],
)
def test_a_misspelt_unit_gets_the_close_names_of_its_dimension(value, unit, hint):
    """Issue 24: pint's "not defined" becomes one line naming the unknown unit and the near names that fit."""
    with pytest.raises(InputError, match="^shaker.flow: ") as info:
        to_si(value, field="shaker.flow", unit=unit)
    message = str(info.value)
    assert "unknown unit" in message and hint in message and "\n" not in message
    with pytest.raises(InputError) as info:  # near in spelling, but not a volume flow: no suggestion
        to_si("90 gmp", field="shaker.flow", unit="m")
    assert "did you mean" not in str(info.value)
