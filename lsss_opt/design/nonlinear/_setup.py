"""What an SCP design needs before its first step: the checks, the nonlinear target, the objective
(the linear design's, on the nonlinear target) and the limit rows."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError
from ...limits import limit_key
from ...nonlinear import NonlinearModel, NonlinearResponse, nonlinear_building_model, play_nonlinear
from ...problem import Problem
from .._result import CommandDesign
from .._setup import record_amplitude, shaker_capacities
from ._ltv_qp import LimitRow, Objective

__all__ = ["check_problem", "limit_rows", "objective_of", "state_scale", "target_response"]


def check_problem(problem: Problem) -> None:
    """Refuse, before any work, what the nonlinear design does not do."""
    if problem.hysteresis is None:
        raise InputError("building.hysteresis", "missing: the nonlinear design needs hysteretic stories")
    settings = problem.design
    if not settings.csi:
        raise InputError("design.csi", "got false; the nonlinear design plays the coupled model: set csi = true")
    if settings.objective != "tracking":
        raise InputError("design.objective", f"got {settings.objective!r}; expected 'tracking' with hysteresis")
    if settings.uncertainty is not None:
        raise InputError("design.uncertainty", "a robust design of a yielding building is not supported; remove it")
    if settings.weights is not None and settings.weights.base_shear > 0:
        raise InputError("design.weights.base_shear", "not tracked with hysteresis; track drifts or displacements")
    if settings.command_rate_limit is not None:
        raise InputError("design.command_rate_limit", "not held by the nonlinear design; remove it")


def target_response(problem: Problem, *, substeps: int) -> NonlinearResponse:
    """The yielding building's own response to the record (base excitation), samples 0..N."""
    assert problem.hysteresis is not None
    model = nonlinear_building_model(problem.building, problem.hysteresis)
    return play_nonlinear(model, problem.ground_motion.acceleration, problem.design.time_step, substeps=substeps)


def _tracked(problem: Problem, n: int) -> list[tuple[str, float]]:
    weights = problem.design.weights
    if weights is None:
        return [(f"x{i + 1}", 1.0) for i in range(n)]
    terms = []
    for i in range(n):
        for kind, values in (("x", weights.displacement), ("v", weights.velocity), ("a", weights.acceleration)):
            if values[i] > 0:
                terms.append((f"{kind}{i + 1}", float(values[i])))
    terms += [(f"drift{i + 1}", float(weights.drift[i])) for i in range(n) if weights.drift[i] > 0]
    return terms


def objective_of(problem: Problem, model: NonlinearModel, target: NonlinearResponse) -> Objective:
    """The linear design's objective (weights, Eq. 28's normalisers, regularisation, smoothing) on the
    nonlinear target's responses."""
    building = problem.building
    n = building.n_floors
    terms = _tracked(problem, n)
    reference = np.column_stack([target.outputs[name][1:] for name, _ in terms])
    n_steps = reference.shape[0]
    mean_square = np.mean(reference**2, axis=0)
    if np.any(mean_square == 0):
        raise InputError("design.weights", "a tracked base-excitation response is zero: it cannot be normalised")
    rows = np.array([model.rows(name)[0] for name, _ in terms])
    feedthrough = np.array([model.rows(name)[1] for name, _ in terms])
    weights = np.array([weight for _, weight in terms]) / (n_steps * mean_square)
    absolute = np.column_stack([target.outputs[f"a{i + 1}"] for i in range(n)])
    shear = (absolute + problem.ground_motion.acceleration[:, None]) @ (building.mass @ np.ones(n))
    amplitude = record_amplitude(problem, shear)
    input_scale = amplitude * max(shaker.stroke for shaker in problem.shakers)
    moving_mass = sum(shaker.moving_mass for shaker in problem.shakers)
    reference_acceleration = float(np.sqrt(np.mean(shear**2))) / moving_mass
    settings = problem.design
    smoothing = 0.0
    if settings.smoothing > 0 and reference_acceleration > 0 and n_steps >= 2:
        smoothing = (
            settings.smoothing / (n_steps + 1) * (input_scale / (settings.time_step**2 * reference_acceleration)) ** 2
        )
    return Objective(rows, feedthrough, reference, weights, input_scale, settings.regularization, smoothing)


def limit_rows(
    problem: Problem, model: NonlinearModel, linear: CommandDesign
) -> tuple[list[LimitRow], dict[str, float]]:
    """The limit rows at the linear design's design limits (its margins, the plausible plant's included),
    and the capacities [SI] by output name."""
    capacities = shaker_capacities(problem)
    heights = problem.limits.story_heights
    rows = []
    for name, capacity in capacities.items():
        limit = linear.design_limits.get(limit_key(name), capacity * (1.0 - problem.design.margin))
        if name.startswith("drift_ratio"):
            story = int(name[len("drift_ratio") :])
            row, feed = model.rows(f"drift{story}")
            row, feed = row / heights[story - 1], feed / heights[story - 1]
        else:
            row, feed = model.rows(name)
        rows.append(LimitRow(name, row, feed, float(limit)))
    return rows, capacities


def state_scale(model: NonlinearModel, target: NonlinearResponse) -> NDArray[np.float64]:
    """The model's state scales, the building's lowered to the target's peaks (as the linear QP's)."""
    scales = np.array(model.state_scales, dtype=float)
    n = model.n_floors
    names = model.state_names
    for i in range(n):
        for kind in ("x", "v"):
            index = names.index(f"{kind}{i + 1}")
            peak = float(np.max(np.abs(target.outputs[f"{kind}{i + 1}"])))
            scales[index] = np.clip(peak, 1e-6 * scales[index], scales[index])
    return scales
