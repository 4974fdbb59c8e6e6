"""Servo-hydraulic linear shaker: capacities, hydraulics and controller.

The model follows the paper's Eqs. 29-36 (see :mod:`lsss_opt` docs). Every
field is a plain float in SI units; :meth:`Shaker.from_mapping` accepts
quantities with units (``"15 kip"``, ``"90 gpm"``) and a preset to start from.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields, replace
from typing import Any

from .errors import InputError
from .units import to_si

__all__ = ["SHAKER_PRESETS", "Shaker"]

#: The paper's values for the NEES@UCLA linear shaker (capacities p. 745,
#: Table III, and the controller footnote on p. 754), as printed, with units.
SHAKER_PRESETS: dict[str, dict[str, str]] = {
    "nees-ucla": {
        "moving_mass": "22.25 kN / standard_gravity",
        "stroke": "38.1 cm",
        "force": "66.75 kN",
        "flow": "90 gpm",
        "volume": "2965.24 cm**3",
        "piston_area": "33.35 cm**2",
        "bulk_modulus": "1.585e6 kPa",
        "flow_gain": "9832.2 cm**3/s/V",
        "leakage": "0 in**3/s/lbf",
        "delay": "0 s",
        "proportional_gain": "0.472 V/cm",
        "derivative_gain": "0.591 V/cm",
        "pressure_gain": "3.231e-2 V/MPa",
        "controller_pole": "50 rad/s",
        "pressure_pole": "14.285714285714286 rad/s",
    }
}

# SI unit of each physical field, and whether zero is allowed.
_UNITS: dict[str, tuple[str, bool]] = {
    "moving_mass": ("kg", False),
    "stroke": ("m", False),
    "force": ("N", False),
    "flow": ("m**3/s", False),
    "volume": ("m**3", False),
    "piston_area": ("m**2", False),
    "bulk_modulus": ("Pa", False),
    "flow_gain": ("m**3/s/V", False),
    "leakage": ("m**3/s/N", True),
    "delay": ("s", True),
    "proportional_gain": ("V/m", False),
    "derivative_gain": ("V/m", True),
    "pressure_gain": ("V/Pa", True),
    "controller_pole": ("rad/s", False),
    "pressure_pole": ("rad/s", False),
}


@dataclass(frozen=True)
class Shaker:
    """A servo-hydraulic linear shaker.

    Attributes
    ----------
    moving_mass : float
        Moving mass :math:`m_s` [kg].
    stroke : float
        Stroke limit, :math:`|x_s| \\le` stroke [m] (half the total travel).
    force : float
        Force capacity, :math:`|F| \\le` force [N].
    flow : float
        Peak oil-flow capacity of the servovalve, :math:`|Q| \\le` flow [m^3/s].
    volume : float
        Effective volume of both actuator chambers V [m^3].
    piston_area : float
        Effective piston area A [m^2].
    bulk_modulus : float
        Bulk modulus of the oil :math:`\\beta` [Pa].
    flow_gain : float
        Servovalve flow gain :math:`k_q` [m^3/s/V].
    leakage : float
        Leakage coefficient :math:`k_{le}` [m^3/s/N].
    delay : float
        Servovalve delay :math:`\\tau` [s].
    proportional_gain : float
        :math:`K_p` [V/m].
    derivative_gain : float
        :math:`K_d` [V/m] of the lead compensator :math:`K_p + K_d s/(s + p_1)` (Eq. 31a).
    pressure_gain : float
        Delta-pressure gain :math:`K_{dp}` [V/Pa] of :math:`K_{dp} s/(s + p_2)` (Eq. 31b).
    controller_pole : float
        :math:`p_1` [rad/s].
    pressure_pole : float
        :math:`p_2` [rad/s].
    floor : int or None
        Floor the shaker stands on, 1-based from the bottom; None for the roof.
    name : str
        Preset or description.
    at : tuple of float or None
        Plan position (px, py) [m] from its floor's centre of mass, plan buildings only (None: the centre).
    direction : tuple of float or None
        Unit direction (cx, cy) [-] it pushes along, plan buildings only (None: x).
    """

    moving_mass: float
    stroke: float
    force: float
    flow: float
    volume: float
    piston_area: float
    bulk_modulus: float
    flow_gain: float
    leakage: float
    delay: float
    proportional_gain: float
    derivative_gain: float
    pressure_gain: float
    controller_pole: float
    pressure_pole: float
    floor: int | None = None
    name: str = "custom"
    at: tuple[float, float] | None = None
    direction: tuple[float, float] | None = None

    def __post_init__(self) -> None:
        for name, (unit, zero_allowed) in _UNITS.items():
            value = getattr(self, name)
            ok = (
                isinstance(value, (int, float))
                and math.isfinite(value)
                and (value > 0 or (zero_allowed and value == 0))
            )
            if not ok:
                bound = ">= 0" if zero_allowed else "> 0"
                raise InputError(f"shaker.{name}", f"got {value!r} {unit}; expected a finite value {bound}")
        if self.floor is not None and (
            isinstance(self.floor, bool) or not isinstance(self.floor, int) or self.floor < 1
        ):
            raise InputError("shaker.floor", f"got {self.floor!r}; expected a floor number >= 1 (1 = bottom)")

    @classmethod
    def preset(cls, name: str) -> Shaker:
        """A shaker from :data:`SHAKER_PRESETS`, e.g. ``"nees-ucla"``."""
        return cls.from_mapping({"preset": name})

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any], *, section: str = "shaker") -> Shaker:
        """A shaker from a problem file's ``[shaker]`` table.

        ``preset`` names a starting point; any field may then be overridden by a
        quantity with units (``stroke = "15 in"``). Without a preset every field
        must be given. ``floor`` is a bare integer.
        """
        unknown = sorted(set(values) - set(_UNITS) - {"preset", "floor"})
        if unknown:
            raise InputError(
                f"{section}.{unknown[0]}",
                f"unknown key; expected 'preset', 'floor' or one of {', '.join(sorted(_UNITS))}",
            )
        preset_name = values.get("preset")
        raw: dict[str, Any] = {}
        if preset_name is not None:
            if not isinstance(preset_name, str) or preset_name not in SHAKER_PRESETS:
                raise InputError(
                    f"{section}.preset", f"got {preset_name!r}; expected one of {', '.join(sorted(SHAKER_PRESETS))}"
                )
            raw.update(SHAKER_PRESETS[preset_name])
        raw.update({key: value for key, value in values.items() if key in _UNITS})
        missing = [name for name in _UNITS if name not in raw]
        if missing:
            raise InputError(f"{section}.{missing[0]}", "missing; give it with a unit or start from a preset")
        converted = {name: to_si(raw[name], field=f"{section}.{name}", unit=unit) for name, (unit, _) in _UNITS.items()}
        overridden = sorted(set(values) & set(_UNITS))
        label = str(preset_name or "custom") + (f" (overrides: {', '.join(overridden)})" if overridden else "")
        return cls(**converted, floor=values.get("floor"), name=label)

    def with_values(self, **changes: Any) -> Shaker:
        """A copy with some fields changed (SI values), checked again."""
        known = {f.name for f in fields(self)}
        for key in changes:
            if key not in known:
                raise InputError(f"shaker.{key}", "unknown field")
        return replace(self, **changes)

    @property
    def oil_column_frequency(self) -> float:
        """Oil-column natural frequency (Eq. 29) [Hz].

        .. math::

            \\omega_{oil} = \\sqrt{\\frac{4 \\beta A^2}{V m_s}}, \\qquad f_{oil} = \\omega_{oil} / 2\\pi
        """
        omega = math.sqrt(4.0 * self.bulk_modulus * self.piston_area**2 / (self.volume * self.moving_mass))
        return omega / (2.0 * math.pi)
