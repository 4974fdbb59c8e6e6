"""The scenarios of an uncertainty set: the nominal plant, then the box's vertices or samples, each a
perturbed building and shaker (:func:`build_scenarios`); read by the robust design and the sensitivity
table."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ..building import Building
from ..errors import InputError
from ..shaker import Shaker
from ._uncertainty import _FIELD, _SHAKER_FACTORS, ParameterRange, UncertaintySet

__all__ = ["Scenario", "build_scenarios", "describe", "perturbed_building", "perturbed_shaker"]


@dataclass(frozen=True)
class Scenario:
    """One model of an uncertainty set.

    Attributes
    ----------
    index : int
        0 for the nominal.
    label : str
        ``nominal``, ``vertex <k>`` or ``sample <k>``.
    values : dict
        The parameter values (see :class:`ParameterRange`).
    building : Building
        The building of this scenario.
    shaker : Shaker
        The (first) shaker of this scenario.
    shakers : tuple of Shaker
        Every shaker of this scenario, in the problem's order (``(shaker,)`` for one).
    """

    index: int
    label: str
    values: dict[str, float]
    building: Building
    shaker: Shaker = field(repr=False)
    shakers: tuple[Shaker, ...] = field(default=(), repr=False)

    def __post_init__(self) -> None:
        if not self.shakers:
            object.__setattr__(self, "shakers", (self.shaker,))


def perturbed_building(building: Building, values: Mapping[str, float]) -> Building:
    """The building with a scenario's ``stiffness``, ``damping``, ``frequency<i>``, ``damping<i>``.

    With a stiffness factor f alone, :math:`K' = f K` and :math:`C' = \\sqrt{f} C`
    (every mode's frequency times :math:`\\sqrt f`, its shape and damping ratio
    unchanged). Otherwise through the modes:
    :math:`K' = M \\Phi \\,\\mathrm{diag}(\\omega_i'^2)\\, \\Phi^T M`,
    :math:`C' = M \\Phi \\,\\mathrm{diag}(2 \\zeta_i' \\omega_i')\\, \\Phi^T M` with
    :math:`\\omega_i' = \\sqrt f\\, g_i\\, \\omega_i` (g_i the ``frequency<i>`` factor) and
    :math:`\\zeta_i'` the ``damping`` (every mode) or ``damping<i>`` value, else the nominal ratio.
    """
    n = building.n_floors
    stiffness = float(values.get("stiffness", 1.0))
    modal = "damping" in values or any(f"frequency{i + 1}" in values or f"damping{i + 1}" in values for i in range(n))
    if not modal:
        if stiffness == 1.0:
            return building
        return replace(
            building,
            stiffness=building.stiffness * stiffness,
            damping=building.damping * math.sqrt(stiffness),
            description=f"{building.description} (stiffness x {stiffness:.4g})",
        )
    modes = building.modal_properties()
    omega = modes.circular_frequencies * math.sqrt(stiffness)
    omega = omega * np.array([values.get(f"frequency{i + 1}", 1.0) for i in range(n)])
    ratios = np.array(
        [values.get(f"damping{i + 1}", values.get("damping", modes.damping_ratios[i])) for i in range(n)], dtype=float
    )
    forces = building.mass @ modes.shapes
    stiffness_matrix = forces @ np.diag(omega**2) @ forces.T
    damping_matrix = forces @ np.diag(2.0 * ratios * omega) @ forces.T
    return replace(
        building,
        stiffness=0.5 * (stiffness_matrix + stiffness_matrix.T),
        damping=0.5 * (damping_matrix + damping_matrix.T),
        description=f"{building.description} (a scenario of the uncertainty set)",
    )


def perturbed_shaker(shaker: Shaker, values: Mapping[str, float]) -> Shaker:
    """The shaker with a scenario's factors on ``bulk_modulus``, ``flow_gain``, ``moving_mass``, and ``delay`` [s]."""
    changes = {key: getattr(shaker, key) * float(values[key]) for key in _SHAKER_FACTORS if key in values}
    if "delay" in values:
        changes["delay"] = float(values["delay"])
    return shaker.with_values(**changes) if changes else shaker


def build_scenarios(
    building: Building,
    shaker: Shaker | Sequence[Shaker],
    uncertainty: UncertaintySet,
    *,
    shaker_floor: int | Sequence[int],
    pade_order: int = 4,
) -> tuple[Scenario, ...]:
    """Every model of the set, the nominal first, each checked for a stable control loop.

    Parameters
    ----------
    building, shaker
        The nominal building and shaker (a sequence of shakers for several: each
        scenario perturbs every one of them alike, see the module docstring).
    uncertainty
        The set.
    shaker_floor
        Floor of the shaker, 1-based (one a shaker for several).
    pade_order
        Of the Padé approximation of a servovalve delay.

    Raises
    ------
    InputError
        On ``design.uncertainty``, naming the scenario and its parameters, where
        the shakers' loops on the building (every shaker on its floor) are unstable
        (a servovalve delay too long for the controller): no command can be designed
        for that model.
    """
    from ..csi import coupled_model

    shakers = (shaker,) if isinstance(shaker, Shaker) else tuple(shaker)
    floors = (shaker_floor,) if isinstance(shaker_floor, (int, np.integer)) else tuple(shaker_floor)
    scenarios = []
    for index, values in enumerate(uncertainty.points()):
        label = "nominal" if index == 0 else f"{'vertex' if uncertainty.sampling == 'vertices' else 'sample'} {index}"
        # The nominal is the problem's own model, exactly (a damping range's nominal is the modes' mean).
        own = shakers if index == 0 else tuple(perturbed_shaker(one, values) for one in shakers)
        scenario = Scenario(
            index=index,
            label=label,
            values=values,
            building=building if index == 0 else perturbed_building(building, values),
            shaker=own[0],
            shakers=own,
        )
        model = coupled_model(
            scenario.building,
            own[0] if len(own) == 1 else own,
            shaker_floor=floors[0] if len(own) == 1 else floors,
            pade_order=pade_order,
        )
        growth = float(np.max(np.linalg.eigvals(model.a).real))
        if growth >= 0:
            described = ", ".join(f"{key} {value:.4g}" for key, value in values.items())
            # Name the parameter that unsettles the loop: the delay where it varies, else the only one.
            varied = "delay" if "delay" in values else (next(iter(values)) if len(values) == 1 else None)
            raise InputError(
                f"{_FIELD}.{varied}" if varied else _FIELD,
                f"the shaker's control loop is unstable on scenario {label} ({described}: a mode grows at"
                f" {growth:.3g} 1/s); expected a set of stable models (a shorter delay range?)",
            )
        scenarios.append(scenario)
    return tuple(scenarios)


def describe(values: Mapping[str, float], ranges: tuple[ParameterRange, ...]) -> str:
    """``stiffness x0.9, delay 5 ms``: a scenario in a few words."""
    parts = []
    for r in ranges:
        value = values[r.name]
        if r.unit == "s":
            parts.append(f"{r.name} {value * 1e3:.3g} ms")
        elif r.kind == "factor":
            parts.append(f"{r.name} x{value:.4g}")
        else:
            parts.append(f"{r.name} {value:.4g}")
    return ", ".join(parts)
