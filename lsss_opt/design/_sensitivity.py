"""What a design's claim is worth on a plant that is not the model: its sensitivity table.

A design is verified on its own model. The building and the shaker in the lab differ from it
by amounts a test engineer can name: an unmodelled servovalve delay, a moving mass weighed to a
couple of per cent, the oil's bulk modulus (entrained air), the stories' stiffness, the valve's
flow gain, the damping. The command is replayed on the model with one of them changed at a
time, to each end of its plausible range (:data:`PLAUSIBLE_CHANGES`), through the continuous
coupled model as the verification plays it (:func:`~.verify.held_samples`, :func:`lsss_opt.discretize.play_foh_between`;
a delay by its Padé model), the model itself and every changed plant.
Per limited quantity (stroke, force, flow), with :math:`y_0(t)` its trace on the model
and :math:`\\Delta y_{p,e}(t)` the change with parameter p at end e, the first-order worst case over
the box (every parameter at its worse end, or left at the model's, at each instant):

.. math::

    \\hat u = \\max_{t,\\, s = \\pm 1} \\Big[ s\\, y_0(t)
    + \\sum_p \\max(0, \\max_e s\\, \\Delta y_{p,e}(t)) \\Big] / L,

the first-order peak on a plausible plant over the capacity L. Peaks of the one-at-a-time changes
occur at different instants, so :math:`\\hat u - u_0` is at most the sum of each parameter's worst
peak increase, and usually well under it. The margin that covers it, for a design limit of
:math:`f` times the capacity,

.. math::

    m_{cover} = 1 - f + k (\\hat u - 1) \\quad (\\hat u > 1), \\qquad
    m_{cover} = \\max(0, \\hat u - f) \\quad (\\hat u \\le 1),

is the margin the redesign takes (:func:`design_fractions`, :math:`k` = :data:`FIRST_STEP`: the
increase grows as the limit drops), and where nothing is exceeded the smallest margin that still
covers the increase as it is.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from ..limits import capacities as limit_capacities
from ..limits import limit_row, oversample
from ..problem import perturbed_building, perturbed_shaker
from ._claims import sensitivity_claim
from ._sensitivity_result import PlantChange, Sensitivity
from .verify import held_samples, limit_key

if TYPE_CHECKING:
    from ..problem import Problem
    from ._result import CommandDesign

__all__ = ["PLAUSIBLE_CHANGES", "PlantChange", "Sensitivity", "design_fractions", "plausible_sensitivity"]

#: One parameter at a time, to each end of its plausible range: (parameter, value), a factor [-] on the
#: model's value, or for ``delay`` a servovalve delay added to the model's [s]; ``damping`` is a factor
#: on every mode's damping ratio (3-6 % at 5 %).
PLAUSIBLE_CHANGES: tuple[tuple[str, float], ...] = (
    ("delay", 0.002),
    ("moving_mass", 0.98),
    ("moving_mass", 1.02),
    ("bulk_modulus", 0.8),
    ("bulk_modulus", 1.1),
    ("stiffness", 0.95),
    ("stiffness", 1.05),
    ("flow_gain", 0.93),
    ("flow_gain", 1.07),
    ("damping", 0.6),
    ("damping", 1.2),
)
_WORDS = {
    "delay": "valve delay",
    "moving_mass": "moving mass",
    "bulk_modulus": "bulk modulus",
    "stiffness": "stiffness",
    "flow_gain": "flow gain",
    "damping": "damping",
}


def _label(parameter: str, value: float) -> str:
    if parameter == "delay":
        return f"valve delay +{value * 1e3:g} ms"
    return f"{_WORDS[parameter]} x{value:g}"


def _changed_plant(problem: Problem, parameter: str, value: float) -> tuple[Any, tuple[Any, ...]]:
    """The building and shakers with one parameter changed (every shaker alike)."""
    building = problem.building
    shakers = problem.shakers
    if parameter == "stiffness":
        return perturbed_building(building, {"stiffness": value}), shakers
    if parameter == "damping":
        ratios = building.modal_properties().damping_ratios
        return perturbed_building(building, {f"damping{i + 1}": value * r for i, r in enumerate(ratios)}), shakers
    if parameter == "delay":
        return building, tuple(one.with_values(delay=one.delay + value) for one in shakers)
    return building, tuple(perturbed_shaker(one, {parameter: value}) for one in shakers)


def replay_traces(
    problem: Problem, command: np.ndarray, plants: list[tuple[Any, tuple[Any, ...]]]
) -> tuple[np.ndarray, list[str]]:
    """Every limited quantity over its capacity [-] when ``command`` [m] is played on each plant
    (building, shakers), through its continuous coupled model on the verification's grid, every
    plant by :func:`lsss_opt.discretize.play_foh_between`, lsim's exact first-order hold: (grid points,
    plants, limits), signed, NaN for a plant whose control loop is unstable; and the limits' keys (as
    ``utilization``)."""
    from ..csi import coupled_model
    from ..discretize import play_foh_between

    count = problem.n_shakers
    capacity = limit_capacities(problem.shakers, problem.limits, problem.building.n_floors)
    names = list(capacity)
    capacities = np.array(list(capacity.values()))
    settings = problem.design
    models = []
    for building, shakers in plants:
        model = coupled_model(
            building,
            shakers[0] if count == 1 else shakers,
            shaker_floor=problem.shaker_floor if count == 1 else problem.shaker_floors,
            pade_order=settings.pade_order,
        )
        stable = float(np.max(np.linalg.eigvals(model.a).real)) < 0
        models.append(model if stable else None)
    samples = np.asarray(command, dtype=float)
    fine_factor = settings.fine_factor * oversample(problem.limits)  # the verification's grid
    held = held_samples(samples, settings.time_step, post_roll=settings.post_roll)
    traces = np.full(((held.shape[0] - 1) * fine_factor + 1, len(models), len(names)), np.nan)
    for index, model in enumerate(models):
        if model is None:
            continue
        rows = [_row(model, name, problem) for name in names]
        c = np.array([row[0] for row in rows])
        d = np.array([row[1] for row in rows]).reshape(len(names), -1)
        outputs = play_foh_between(model.a, model.b, c, d, held, settings.time_step, fine_factor=fine_factor)
        traces[:, index, :] = outputs / capacities[None, :]
    return traces, [limit_key(name) for name in names]


def _row(model: Any, name: str, problem: Problem) -> tuple[np.ndarray, np.ndarray]:
    """A limited output's ``(C_row, D_row)`` in a coupled model (:func:`lsss_opt.limits.limit_row`)."""

    def row_of(output: str) -> tuple[np.ndarray, np.ndarray]:
        return model.c[model.output(output)], model.d[model.output(output)]

    return limit_row(name, row_of, problem.limits)


def plausible_sensitivity(problem: Problem, design: CommandDesign, *, guarded: bool = False) -> Sensitivity:
    """The sensitivity table of a verified design's command (see the module docstring)."""
    plants = [(problem.building, problem.shakers)]
    plants += [_changed_plant(problem, parameter, value) for parameter, value in PLAUSIBLE_CHANGES]
    traces, keys = replay_traces(problem, design.command, plants)
    with np.errstate(invalid="ignore"):
        peaks = np.max(np.abs(traces), axis=0)  # (plants, limits), NaN where unstable
    peaks = np.where(np.isnan(peaks), np.inf, peaks)
    nominal = {key: float(peaks[0, j]) for j, key in enumerate(keys)}
    changes = tuple(
        PlantChange(
            parameter,
            value,
            _label(parameter, value),
            {key: float(peaks[i + 1, j]) for j, key in enumerate(keys)},
            {key: float(peaks[i + 1, j] - peaks[0, j]) for j, key in enumerate(keys)},
        )
        for i, (parameter, value) in enumerate(PLAUSIBLE_CHANGES)
    )
    projected = _first_order_peaks(traces, keys)
    combined = {key: projected[key] - nominal[key] for key in keys}
    fraction = {key: design.design_limits[key] / design.limits[key] for key in design.design_limits}
    covering = {}
    for key in keys:
        limit = fraction.get(key, 1.0)
        excess = projected[key] - 1.0
        covering[key] = 1.0 - limit + FIRST_STEP * excess if excess > 0 else max(0.0, projected[key] - limit)
    return Sensitivity(changes, nominal, combined, projected, covering, fraction, guarded)


def _first_order_peaks(traces: np.ndarray, keys: list[str]) -> dict[str, float]:
    r"""The first-order worst case over the box: at each grid point t and sign s,
    :math:`s\, y_0(t) + \sum_p \max(0, \max_{e} s\, \Delta y_{p,e}(t))` (each parameter at its worse
    end or left at the model's), the largest over t and s, by limit [-]; inf if a changed plant is unstable."""
    if np.isnan(traces).any():
        return dict.fromkeys(keys, math.inf)
    nominal = traces[:, 0, :]
    parameters = sorted({parameter for parameter, _ in PLAUSIBLE_CHANGES}, key=[p for p, _ in PLAUSIBLE_CHANGES].index)
    worst = np.zeros(len(keys))
    for sign in (1.0, -1.0):
        total = sign * nominal
        for parameter in parameters:
            ends = [i + 1 for i, (name, _) in enumerate(PLAUSIBLE_CHANGES) if name == parameter]
            rise = sign * (traces[:, ends, :] - nominal[:, None, :])
            total = total + np.maximum(0.0, np.max(rise, axis=1))
        worst = np.maximum(worst, np.max(total, axis=0))
    return {key: float(worst[j]) for j, key in enumerate(keys)}


#: The first redesign lowers a limit by this many times its first-order excess (see :func:`design_fractions`).
FIRST_STEP = 1.5


def design_fractions(
    problem: Problem, sensitivity: Sensitivity, previous: Sensitivity | None = None
) -> dict[str, float]:
    """Each limit's design limit / capacity for a redesign that covers the table [-], never above
    ``1 - margin`` nor below half the present one (keys as ``utilization``).

    Where the first-order plausible peak exceeds the capacity by :math:`e` at a design limit
    :math:`f`: the first redesign lowers the limit by :data:`FIRST_STEP` times the excess. The
    increase grows as the limit drops, so lowering it by the excess alone falls short: the limits
    that covered it were lower by 1.23 e (force) and 1.38 e (flow) on a stiff five-story building,
    1.47 e (force) on the paper's example at x 0.4 of El Centro. With a ``previous`` table (the
    design before, at :math:`f_0 > f` with excess :math:`e_0 > e`) the secant step
    :math:`f - e (f_0 - f) / (e_0 - e)`.
    """
    ceiling = 1.0 - problem.design.margin
    fractions = {}
    for key, fraction in sensitivity.design_fraction.items():
        excess = max(0.0, sensitivity.projected[key] - 1.0)
        step = FIRST_STEP * excess
        if previous is not None and excess > 0:
            before = previous.design_fraction[key]
            excess_before = previous.projected[key] - 1.0
            if before > fraction and excess_before > excess:
                step = excess * (before - fraction) / (excess_before - excess)
        fractions[key] = min(ceiling, max(fraction - max(step, excess), 0.5 * fraction))
    return fractions


#: Redesigns at most, where a design's table projects a capacity exceeded on a plausible plant.
MAX_REDESIGNS = 2


def with_sensitivity(
    problem: Problem,
    design: CommandDesign,
    redesign: Callable[[dict[str, float]], CommandDesign] | None = None,
    say: Callable[[str], None] = lambda _line: None,
) -> CommandDesign:
    """The design with its sensitivity table and its claim on plausible plants.

    With ``redesign`` (the nominal design at given design-limit fractions), a design whose
    first-order plausible peak exceeds a capacity is designed again with each limit's margin
    sized by the table (:func:`design_fractions`), up to :data:`MAX_REDESIGNS` times, and the
    last design's own table is reported (its claim says whether it covers the box).
    """
    if not design.verified or design.verification is None:
        return design
    say("replaying the command on plausible plants, one parameter at a time...")
    table = plausible_sensitivity(problem, design)
    previous = None
    rounds = 0
    if not design.design_limits:
        redesign = None  # no limits in the QP (the paper's objective): nothing to size
    while redesign is not None and rounds < MAX_REDESIGNS and not table.within:
        if not all(map(math.isfinite, table.projected.values())):
            break  # an unstable changed plant: no margin covers it, the claim says so
        fractions = design_fractions(problem, table, previous)
        say(
            f"a plausible plant may exceed a capacity ({sensitivity_claim(table)}); designing again with design limits "
            + ", ".join(f"{key} {value:.3f}" for key, value in fractions.items())
            + " of capacity"
        )
        again = redesign(fractions)
        if not again.verified or again.verification is None:
            break
        rounds += 1
        design = dataclasses.replace(
            again,
            build_time=design.build_time + again.build_time,
            solve_time=design.solve_time + again.solve_time,
            verify_time=design.verify_time + again.verify_time,
            tries=design.tries + again.tries,
            iterations=(design.iterations or 0) + (again.iterations or 0),
            notes=(
                *again.notes,
                f"designed {rounds + 1} times: the sensitivity table projected a capacity exceeded on a plausible"
                " plant, so each limit's margin was sized by it (design.plausible_margin); times, iterations and"
                " tries are every design's",
            ),
        )
        previous, table = table, plausible_sensitivity(problem, design, guarded=True)
    message = design.message + "; " + sensitivity_claim(table)
    say(message)
    return dataclasses.replace(design, message=message, sensitivity=table)
