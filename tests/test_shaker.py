"""Tests of :mod:`lsss_opt.shaker`: the NEES@UCLA preset, overrides and input checks.

The paper's numbers (p. 745, Table III, footnote on p. 754) are converted to SI
here with exact factors written out, independently of the package's units code.
"""

from __future__ import annotations

import math
import re

import pytest

from lsss_opt.errors import InputError
from lsss_opt.shaker import SHAKER_PRESETS, Shaker

INCH = 0.0254  # m
KIP = 1000.0 * 0.45359237 * 9.80665  # N (4448.2216152605)
GALLON = 3.785411784e-3  # m^3
G = 9.80665  # m/s^2

# The paper's values, in SI.
PAPER = {
    "stroke": 0.381,  # +/-38.1 cm
    "force": 66750.0,  # 66.75 kN
    "flow": 90 * GALLON / 60,  # 90 gpm
    "moving_mass": 22250.0 / G,  # weight 22.25 kN
    "volume": 2965.24e-6,  # 2965.24 cm^3
    "piston_area": 33.35e-4,  # 33.35 cm^2
    "bulk_modulus": 1.585e9,  # 1.585e6 kPa
    "flow_gain": 9832.2e-6,  # 9832.2 cm^3/s/V
    "proportional_gain": 47.2,  # 0.472 V/cm
    "derivative_gain": 59.1,  # 0.591 V/cm
    "pressure_gain": 3.231e-8,  # 3.231e-2 V/MPa
    "controller_pole": 50.0,  # 1/0.02 rad/s
    "pressure_pole": 1 / 0.07,  # rad/s
    "delay": 0.0,
    "leakage": 0.0,
}


def _raises(field: str):
    """pytest.raises for an InputError whose message starts with the field name."""
    return pytest.raises(InputError, match=rf"^{re.escape(field)}: ")


def _check_error(info, field: str) -> None:
    assert isinstance(info.value, ValueError)
    assert info.value.field == field


@pytest.fixture
def paper_shaker() -> Shaker:
    return Shaker.preset("nees-ucla")


# ------------------------------------------------------------------ preset
@pytest.mark.parametrize("name", sorted(PAPER))
def test_preset_matches_the_paper(paper_shaker, name):
    expected = PAPER[name]
    if expected == 0.0:
        assert getattr(paper_shaker, name) == 0.0
    else:
        assert getattr(paper_shaker, name) == pytest.approx(expected, rel=1e-12)


def test_preset_covers_every_physical_field(paper_shaker):
    assert set(SHAKER_PRESETS["nees-ucla"]) == set(PAPER)
    assert paper_shaker.name == "nees-ucla"
    assert paper_shaker.floor is None


def test_preset_derived_numbers(paper_shaker):
    assert paper_shaker.moving_mass == pytest.approx(2268.9, abs=0.05)
    assert paper_shaker.flow * 60e3 == pytest.approx(340.7, abs=0.05)  # lpm
    assert paper_shaker.stroke == pytest.approx(15 * INCH, rel=1e-12)
    assert paper_shaker.force / KIP == pytest.approx(15.0, rel=2e-3)  # 66.75 kN is 15.006 kip


def test_oil_column_frequency_eq29(paper_shaker):
    beta, area, volume, mass = (PAPER[k] for k in ("bulk_modulus", "piston_area", "volume", "moving_mass"))
    expected = math.sqrt(4 * beta * area**2 / (volume * mass)) / (2 * math.pi)
    assert paper_shaker.oil_column_frequency == pytest.approx(expected, rel=1e-12)
    assert abs(paper_shaker.oil_column_frequency - 16.3) < 0.1


def test_preset_equals_from_mapping(paper_shaker):
    assert Shaker.from_mapping({"preset": "nees-ucla"}) == paper_shaker
    assert Shaker.from_mapping({"preset": "nees-ucla", "floor": 3}) == Shaker.preset("nees-ucla").with_values(floor=3)


# ------------------------------------------------------------------ overrides
def test_overrides_with_units(paper_shaker):
    shaker = Shaker.from_mapping({"preset": "nees-ucla", "stroke": "15 in", "force": "15 kip", "flow": "340.7 lpm"})
    assert shaker.stroke == pytest.approx(15 * INCH, rel=1e-12)
    assert shaker.force == pytest.approx(15 * KIP, rel=1e-12)
    assert shaker.force != pytest.approx(PAPER["force"], rel=1e-4)  # 66723 N, not 66750 N
    assert shaker.flow == pytest.approx(340.7e-3 / 60, rel=1e-12)
    for name in PAPER:
        if name not in {"stroke", "force", "flow"}:
            assert getattr(shaker, name) == getattr(paper_shaker, name), name
    assert shaker.name.startswith("nees-ucla")
    for name in ("stroke", "force", "flow"):
        assert name in shaker.name
    assert "volume" not in shaker.name


def test_overrides_do_not_change_the_preset():
    Shaker.from_mapping({"preset": "nees-ucla", "force": "1 kN"})
    assert SHAKER_PRESETS["nees-ucla"]["force"] == "66.75 kN"
    assert Shaker.preset("nees-ucla").force == pytest.approx(66750.0, rel=1e-12)


def test_floor_is_kept():
    assert Shaker.from_mapping({"preset": "nees-ucla", "floor": 2}).floor == 2


def test_custom_shaker_from_every_field():
    values = {name: f"{value!r} {unit}" for name, (value, unit) in _si_fields().items()}
    shaker = Shaker.from_mapping(values)
    for name, (value, _) in _si_fields().items():
        assert getattr(shaker, name) == pytest.approx(value, rel=1e-12, abs=0.0), name
    assert shaker.name.startswith("custom")


def _si_fields() -> dict[str, tuple[float, str]]:
    units = {
        "moving_mass": "kg",
        "stroke": "m",
        "force": "N",
        "flow": "m**3/s",
        "volume": "m**3",
        "piston_area": "m**2",
        "bulk_modulus": "Pa",
        "flow_gain": "m**3/s/V",
        "leakage": "m**3/s/N",
        "delay": "s",
        "proportional_gain": "V/m",
        "derivative_gain": "V/m",
        "pressure_gain": "V/Pa",
        "controller_pole": "rad/s",
        "pressure_pole": "rad/s",
    }
    return {name: (PAPER[name], unit) for name, unit in units.items()}


def test_with_values_checks_again(paper_shaker):
    assert paper_shaker.with_values(stroke=0.2).stroke == 0.2
    with _raises("shaker.stroke") as info:
        paper_shaker.with_values(stroke=-0.2)
    _check_error(info, "shaker.stroke")
    with _raises("shaker.strokes") as info:
        paper_shaker.with_values(strokes=0.2)
    _check_error(info, "shaker.strokes")


# ------------------------------------------------------------------ rejections
def test_unknown_key():
    with _raises("shaker.strok") as info:
        Shaker.from_mapping({"preset": "nees-ucla", "strok": "15 in"})
    _check_error(info, "shaker.strok")


def test_unknown_key_uses_the_section_name():
    with _raises("rig.mass") as info:
        Shaker.from_mapping({"preset": "nees-ucla", "mass": "1 kg"}, section="rig")
    _check_error(info, "rig.mass")


@pytest.mark.parametrize("preset", ["nees", "NEES-UCLA", 3, ["nees-ucla"], {"name": "nees-ucla"}])
def test_unknown_preset(preset):
    with _raises("shaker.preset") as info:
        Shaker.from_mapping({"preset": preset})
    _check_error(info, "shaker.preset")
    with _raises("shaker.preset"):
        Shaker.preset(preset)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("stroke", 15),  # bare number: the unit would be a guess
        ("stroke", 0.381),
        ("stroke", "15"),
        ("stroke", "15 kip"),  # wrong dimension
        ("force", "15 in"),
        ("flow", "90 gallon"),
        ("bulk_modulus", "1.585e6 kN"),
        ("stroke", "0 m"),
        ("force", "-1 kN"),
        ("force", "0 kip"),
        ("flow", "-90 gpm"),
        ("stroke", "inf m"),
        ("stroke", "nan m"),
        ("moving_mass", "0 kg"),
        ("proportional_gain", "0 V/m"),
        ("controller_pole", "-50 rad/s"),
        ("leakage", "-1e-12 m**3/s/N"),
        ("delay", "-1 ms"),
        ("derivative_gain", "-0.1 V/cm"),
        ("pressure_gain", "-1 V/MPa"),
        ("stroke", True),
        ("stroke", "fifteen inches"),
    ],
)
def test_rejected_values_name_the_field(field, value):
    with _raises(f"shaker.{field}") as info:
        Shaker.from_mapping({"preset": "nees-ucla", field: value})
    _check_error(info, f"shaker.{field}")


def test_infinite_stroke_is_rejected_by_to_si_as_not_finite():
    with _raises("shaker.stroke") as info:
        Shaker.from_mapping({"preset": "nees-ucla", "stroke": "inf m"})
    assert "finite" in str(info.value)


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("leakage", "0 m**3/s/N"),
        ("leakage", "0 in**3/s/lbf"),
        ("delay", "0 s"),
        ("derivative_gain", "0 V/m"),
        ("pressure_gain", "0 V/Pa"),
    ],
)
def test_zero_allowed_where_it_means_absent(field, value):
    assert getattr(Shaker.from_mapping({"preset": "nees-ucla", field: value}), field) == 0.0


def test_positive_leakage_and_delay_are_accepted():
    shaker = Shaker.from_mapping({"preset": "nees-ucla", "leakage": "1e-9 m**3/s/N", "delay": "5 ms"})
    assert shaker.leakage == pytest.approx(1e-9, rel=1e-12)
    assert shaker.delay == pytest.approx(0.005, rel=1e-12)


@pytest.mark.parametrize("floor", [0, -1, True, False, 3.0, "3", 2.5])
def test_bad_floor(floor):
    with _raises("shaker.floor") as info:
        Shaker.from_mapping({"preset": "nees-ucla", "floor": floor})
    _check_error(info, "shaker.floor")


@pytest.mark.parametrize("missing", sorted(PAPER))
def test_custom_shaker_missing_a_field(missing):
    values = {name: f"{value!r} {unit}" for name, (value, unit) in _si_fields().items() if name != missing}
    with _raises(f"shaker.{missing}") as info:
        Shaker.from_mapping(values)
    _check_error(info, f"shaker.{missing}")
    assert "missing" in str(info.value)


@pytest.mark.parametrize("value", ["0.381", None, math.nan, -0.0])
def test_direct_construction_checks_types(paper_shaker, value):
    with _raises("shaker.stroke"):
        paper_shaker.with_values(stroke=value)
