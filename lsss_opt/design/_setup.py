"""What every design sets up before and around its QP: the record's amplitude, the shaker's
capacities, the post-roll, the memory budget and the inter-sample refinement's points.

Shared by the nominal design (:mod:`.designer`), the robust design
(:mod:`.robust`) and the iteration on measured runs (:mod:`.iterate`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._memory import MEMORY_SHARE, available_memory
from ..limits import capacities, kind_of_output
from ..model import DesignModel, plan_ground
from ..plan import is_plan
from ..problem import Problem
from ._qp import DesignQP
from ._result import ActiveInterval
from .verify import limit_key

__all__ = [
    "ACTIVE_FRACTION",
    "INTERSAMPLE_SHARE",
    "MEMORY_SHARE",
    "NEIGHBOURS",
    "active_intervals",
    "available_memory",
    "carried_error",
    "intersample_violations",
    "limit_arguments",
    "post_roll_steps",
    "record_amplitude",
    "reference_base_shear",
    "shaker_capacities",
    "smoothing_acceleration",
    "utilization_estimate",
]

#: A sample counts as on its limit within this fraction of the design limit.
ACTIVE_FRACTION = 1e-3
#: Steps either side of an inter-sample violation constrained with it.
NEIGHBOURS = 3
#: A round's inter-sample excess over a design limit accepted without another round, as a share of the
#: margin (0.1: 0.2 % of the capacity with the default 2 % margin, still inside it). The paper's example
#: exceeded its stroke limit between samples by 5e-5 of it after the first round, which cost a second
#: interior-point solve as long as the first; constraining every step's mid-point up front (a prediction)
#: also saved the second round at 0.3 of El Centro but made the one round and the build slower.
INTERSAMPLE_SHARE = 0.1


def post_roll_steps(problem: Problem, model: DesignModel, enforce_limits: bool) -> int:
    """Post-roll samples whose limits the QP holds: the verification's, with the coupled model."""
    if model.kind != "coupled" or not enforce_limits:
        return 0
    return int(np.ceil(problem.design.post_roll / problem.design.time_step))  # as verify_command


def reference_base_shear(problem: Problem, reference: NDArray[np.float64], kind: str) -> NDArray[np.float64]:
    """:math:`V_{ref} = 1^T M (\\ddot x + 1 \\ddot x_g)` [N] of the base-excitation response, one a sample."""
    building = problem.building
    n = building.n_floors
    relative = reference[:, 2 * n :]
    if kind == "paper":  # Newmark states [x; dt v; dt^2 a]
        relative = relative / problem.design.time_step**2
    ground = problem.ground_motion.acceleration[: relative.shape[0]]
    if is_plan(building):  # |V| of the x and y base shears, r^T M (u'' + r_x x_g'' + r_y y_g'')
        influence = building.ground_influence()
        values = plan_ground(problem, ground)[1]
        values = values[:, None] if values.ndim == 1 else values
        shears = (relative + values @ influence[:, : values.shape[1]].T) @ building.mass @ influence
        return np.hypot(shears[:, 0], shears[:, 1])
    return (relative + ground[:, None]) @ (building.mass @ np.ones(n))


def utilization_estimate(problem: Problem, shear: NDArray[np.float64]) -> float:
    peak = float(np.max(np.abs(shear))) if shear.size else 0.0
    from scipy.linalg import eigh

    building = problem.building
    lowest = eigh(building.stiffness, building.mass, eigvals_only=True, subset_by_index=[0, 0])
    omega = float(np.sqrt(max(float(lowest[0]), 1e-12)))
    if problem.n_shakers == 1:
        shaker = problem.shaker
        return max(
            peak / shaker.force,
            peak / (shaker.moving_mass * omega**2 * shaker.stroke),
            peak * shaker.piston_area / (shaker.moving_mass * omega * shaker.flow),
        )
    # Several shakers share the base shear: their capacities add.
    shakers = problem.shakers
    return max(
        peak / sum(one.force for one in shakers),
        peak / sum(one.moving_mass * omega**2 * one.stroke for one in shakers),
        peak / sum(one.moving_mass * omega * one.flow / one.piston_area for one in shakers),
    )


def record_amplitude(problem: Problem, shear: NDArray[np.float64]) -> float:
    """The factor :math:`a` the record and the limits are divided by for the QP.

    .. math::

        a = \\min(\\hat u, 1), \\qquad \\hat u = \\max\\left(\\frac{\\hat V}{F_{max}},
        \\frac{\\hat V}{m_s \\omega_1^2 x_{s,max}}, \\frac{\\hat V A}{m_s \\omega_1 Q_{max}}\\right)

    :math:`\\hat u` estimates the unconstrained command's largest utilisation: the
    moving mass carrying the peak base shear :math:`\\hat V` at the first mode's
    frequency :math:`\\omega_1` (within a factor of 2 of the optimum's on the paper's
    example and 1-20-story shear buildings). The QP's variables are scaled for a
    command near the limits; a weaker record is brought there, exactly in
    proportion. A stronger one is solved as it is: its command is set by the
    limits, not by the record.
    """
    estimate = utilization_estimate(problem, shear)
    if not np.isfinite(estimate) or estimate <= 0.0:
        return 1.0
    return min(estimate, 1.0)


def smoothing_acceleration(problem: Problem, shear: NDArray[np.float64], amplitude: float) -> float | None:
    """:math:`a_{ref} = \\mathrm{RMS}(V_{ref}) / m_s` [m/s^2] at unit record amplitude."""
    moving_mass = sum(shaker.moving_mass for shaker in problem.shakers)  # one shaker: its own
    value = float(np.sqrt(np.mean(shear**2))) / moving_mass / amplitude if shear.size else 0.0
    return value if value > 0 and np.isfinite(value) else None


def shaker_capacities(problem: Problem) -> dict[str, float]:
    """Capacity of each limited output [SI] (``stroke``, ``force``, ``flow``; ``stroke1``, ... with several
    shakers; then ``drift_ratio<i>``, ``a<i>`` where ``[limits]`` sets them): :func:`lsss_opt.limits.capacities`."""
    return capacities(problem.shakers, problem.limits, problem.building.n_floors)


def limit_arguments(
    problem: Problem, capacities: dict[str, float] | None, amplitude: float, rate: float | None
) -> dict[str, Any]:
    """:func:`~._qp.build_qp`'s limit keywords at unit record amplitude: the capacities [SI] and the
    command's rate bound [input unit/s] divided by the amplitude ``a``, the rows divided by the
    design limits at a = 1 (so the matrices do not depend on the record's scale); None for none."""
    margin = problem.design.margin
    return {
        "limits": None if capacities is None else {key: value / amplitude for key, value in capacities.items()},
        "limit_scales": None
        if capacities is None
        else {key: value * (1 - margin) for key, value in capacities.items()},
        "rate_limit": None if rate is None else rate / amplitude,
        "rate_scale": None if rate is None else rate * (1 - margin),
    }


def intersample_violations(
    design_qp: DesignQP,
    states: NDArray[np.float64],
    inputs: NDArray[np.float64],
    fine_factor: int,
    tolerance: float = 1e-7,
    error: dict[str, NDArray[np.float64]] | None = None,
) -> list[tuple[str, int, float]]:
    """Inter-sample points to constrain next: every fraction of the steps where
    an output exceeds its design limit between samples, and of the steps where
    it sits on the limit at a sample (a peak there may move between samples
    once constrained), each with its neighbours. Empty when nothing between
    samples exceeds a limit by more than ``tolerance`` (a fraction of it).

    ``states`` and ``inputs`` run over samples 0..N+P (:meth:`~._qp.DesignQP.extended`).
    ``error``, per limited output, is a carried model error at samples 0..N [SI] added to
    the model's output, linearly between samples and zero after sample N (the iteration's
    predicted plant, as :func:`~.verify.verify_command` takes its offsets)."""
    points = []
    known = set(design_qp.intersample)
    any_over = False
    total = states.shape[0] - 1  # N, or N + P with the post-roll (see DesignQP.extended)
    n_steps = design_qp.n_steps
    for name in design_qp.model.limit_outputs:
        points_a_step = fine_factor * kind_of_output(name).oversample  # as the verification checks it
        fractions = [j / points_a_step for j in range(1, points_a_step)]
        limit = design_qp.design_limits[name]
        offset = carried_error(error, name, n_steps, total)
        over = np.zeros(total, dtype=bool)
        for fraction in fractions:
            between = (1.0 - fraction) * offset[:-1] + fraction * offset[1:]
            between[n_steps:] = 0.0
            values = np.abs(design_qp.intersample_outputs(states, inputs, name, fraction) + between)
            over |= values > limit * (1 + 1e-7)
            any_over |= bool(np.any(values > limit * (1 + tolerance)))
        row, d = design_qp.model.rows(name)
        at_samples = np.abs(states @ row + (d[0] * inputs if inputs.ndim == 1 else inputs @ d) + offset)
        # Step k's interval ends at sample k; a sample on the limit touches the intervals either side.
        on_limit = at_samples[1:] >= limit * (1 - ACTIVE_FRACTION)
        steps = set()
        for step in np.flatnonzero(over | on_limit) + 1:
            steps.update(range(max(1, step - NEIGHBOURS), min(total, step + NEIGHBOURS) + 1))
        for step in sorted(steps):
            for fraction in fractions:
                point = (name, step, fraction)
                if point not in known:
                    points.append(point)
    return points if any_over else []


def carried_error(
    error: dict[str, NDArray[np.float64]] | None, name: str, n_steps: int, total: int
) -> NDArray[np.float64]:
    """An output's carried model error at samples 0..N+P [SI]: ``error[name]`` (0..N), zero after
    (and everywhere without one)."""
    if error is None or name not in error:  # a building-side limit: no carried error
        return np.zeros(total + 1)
    return np.concatenate([error[name], np.zeros(total - n_steps)])


def active_intervals(
    design_qp: DesignQP, values: dict[str, NDArray[np.float64]], times: NDArray[np.float64], amplitude: float
) -> tuple[ActiveInterval, ...]:
    intervals = []
    for name, unit_limit in design_qp.design_limits.items():
        limit = unit_limit * amplitude
        trace = values[name]
        for side, sign in (("upper", 1.0), ("lower", -1.0)):
            on = sign * trace >= limit * (1 - ACTIVE_FRACTION)
            edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
            for first, past in zip(edges[::2], edges[1::2], strict=True):
                intervals.append(ActiveInterval(limit_key(name), float(times[first]), float(times[past - 1]), side))
    return tuple(sorted(intervals, key=lambda interval: interval.start))
