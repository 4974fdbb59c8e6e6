"""Sequential convex programming: the command for a yielding building.

Start from the linear design's command :math:`u^{(0)}`. Step i linearises the coupled nonlinear model
along the trajectory :math:`u^{(i)}` makes (:func:`lsss_opt.nonlinear.linearise_trajectory`: the
shaker's equations exact, the hysteresis linearised), solves the design QP on that time-varying
system (:mod:`._ltv_qp`: the same objective and limits as the linear design, at the samples and
between them) within a trust region :math:`|u_k - u^{(i)}_k| \\le \\Delta`, and plays the solution
through the nonlinear model. The step is taken when the true merit (objective plus
:data:`PENALTY` times the largest relative excess over a design limit) falls by at least
:data:`ACCEPT` of what the QP predicted; then :math:`\\mu` shrinks, else it grows and the step is
solved again. It stops when a taken step, or the QP's prediction, lowers the merit by less than
``tolerance`` of it (converged), or after ``max_steps`` steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ...nonlinear import NonlinearModel, TrajectoryLinearisation, linearise_trajectory
from ...solvers import Status, solve_qp
from ._ltv_qp import LimitRow, Objective, build_step_qp
from ._result import ScpStep

__all__ = ["ACCEPT", "PENALTY", "Plant", "ScpOutcome", "run_scp"]

#: Weight of the largest relative excess over a design limit in the merit [-].
PENALTY = 10.0
#: Share of the predicted decrease a step must achieve to be taken [-].
ACCEPT = 0.1
_RADIUS_START = 0.1  # of the largest command sample
_RADIUS_MIN = 1e-4
_SHRINK, _GROW, _GOOD = 0.3, 2.0, 0.75
_ROUNDS = 3


@dataclass(frozen=True)
class ScpOutcome:
    """The SCP loop's command u_0..u_N (N+1, nu), its steps and whether it converged."""

    command: NDArray[np.float64]
    steps: tuple[ScpStep, ...]
    converged: bool
    failure: str = ""


class Plant:
    """The nonlinear model, its horizon and its limits: plays commands and scores them."""

    def __init__(
        self,
        model: NonlinearModel,
        objective: Objective,
        limits: list[LimitRow],
        *,
        time_step: float,
        n_steps: int,
        post_steps: int,
        substeps: int,
        allowance: float = 0.0,
    ) -> None:
        self.model, self.objective, self.limits = model, objective, limits
        self.allowance = allowance  # excess over a design limit the merit does not count (the linear design's)
        self.time_step, self.n_steps, self.post_steps, self.substeps = time_step, n_steps, post_steps, substeps

    def extended(self, command: NDArray[np.float64]) -> NDArray[np.float64]:
        """u_0..u_K: the command held over the post-roll."""
        return np.vstack([command, np.repeat(command[-1:], self.post_steps, axis=0)])

    def linearised(self, command: NDArray[np.float64]) -> TrajectoryLinearisation:
        """The trajectory of a command and its linearisation (one pass of the integrator)."""
        return linearise_trajectory(self.model, self.extended(command), self.time_step, substeps=self.substeps)

    def merit(self, lin: TrajectoryLinearisation) -> tuple[float, float, float]:
        """(merit, objective, largest relative excess over a design limit) of a linearised trajectory."""
        command = lin.inputs[: self.n_steps + 1]
        value = self.objective.value(self.tracked(lin.states[1 : self.n_steps + 1], command[1:]), command)
        theta = lin.fractions[None, :, None]
        ramp = lin.inputs[:-1, None, :] * (1 - theta) + lin.inputs[1:, None, :] * theta
        excess = -1.0
        for limit in self.limits:
            at_samples = lin.states @ limit.row + lin.inputs @ limit.feedthrough
            between = lin.fine_states @ limit.row + ramp @ limit.feedthrough
            peak = max(float(np.max(np.abs(at_samples))), float(np.max(np.abs(between))) if between.size else 0.0)
            excess = max(excess, peak / (limit.limit * (1.0 + self.allowance)) - 1.0)
        return value + PENALTY * max(excess, 0.0), value, excess

    def tracked(self, states: NDArray[np.float64], inputs: NDArray[np.float64]) -> NDArray[np.float64]:
        return states @ self.objective.rows.T + inputs @ self.objective.feedthrough.T


def run_scp(
    plant: Plant,
    start: NDArray[np.float64],
    *,
    state_scale: NDArray[np.float64],
    end_at_rest: bool,
    tolerance: float,
    max_steps: int,
    solver: str,
    say: Callable[[str], None],
) -> ScpOutcome:
    """The SCP loop (see the module)."""
    command = np.array(start, dtype=float)
    tick = time.perf_counter()
    lin = plant.linearised(command)
    simulate_time = time.perf_counter() - tick
    merit, value, excess = plant.merit(lin)
    say(f"SCP start (the linear design) on the nonlinear model: objective {value:.5g}, largest excess {excess:+.2%}")
    size = float(np.max(np.abs(command))) or plant.objective.input_scale
    radius = _RADIUS_START * size
    steps: list[ScpStep] = []
    taken = 0
    while taken < max_steps:
        tick = time.perf_counter()
        solved = _solve_step(plant, lin, state_scale, end_at_rest, radius, solver)
        qp_time = time.perf_counter() - tick
        if solved is None:
            return ScpOutcome(command, tuple(steps), False, "the step's QP could not be solved")
        candidate, predicted = solved
        if merit - predicted <= tolerance * merit:
            steps.append(ScpStep(merit, predicted, merit, radius, False, qp_time, simulate_time))
            say(
                f"SCP converged: the QP predicts a decrease of {merit - predicted:.3g} (< {tolerance:g} of {merit:.5g})"
            )
            return ScpOutcome(command, tuple(steps), True)
        tick = time.perf_counter()
        new_lin = plant.linearised(candidate)
        simulate_time = time.perf_counter() - tick
        new_merit, _, new_excess = plant.merit(new_lin)
        ratio = (merit - new_merit) / (merit - predicted)
        accepted = ratio >= ACCEPT
        steps.append(ScpStep(merit, predicted, new_merit, radius, accepted, qp_time, simulate_time))
        say(
            f"SCP step {len(steps)}: merit {merit:.5g} -> {new_merit:.5g} (predicted {predicted:.5g}, trust radius"
            f" {radius * 1e3:.3g} mm), {'taken' if accepted else 'refused'}; largest excess {new_excess:+.2%}"
        )
        if not accepted:
            radius = _SHRINK * min(radius, float(np.max(np.abs(candidate - command))))
            if radius < _RADIUS_MIN * size:
                return ScpOutcome(command, tuple(steps), False, "the trust region shrank to nothing")
            continue
        taken += 1
        decrease = merit - new_merit
        command, lin, merit = candidate, new_lin, new_merit
        if ratio > _GOOD:
            radius *= _GROW
        if decrease <= tolerance * (merit + decrease):
            return ScpOutcome(command, tuple(steps), True)
    return ScpOutcome(command, tuple(steps), False, f"stopped after {max_steps} steps")


def _solve_step(plant, lin, state_scale, end_at_rest, radius, solver):
    """The step's QP, refined with inter-sample rows where its solution exceeds a limit between samples;
    (command u_0..u_N, the linearised objective there) or None."""
    model, objective = plant.model, plant.objective
    n_steps, nw, nu = plant.n_steps, model.n_states, model.n_inputs
    points = _points(plant, lin, lin.fine_states, lin.inputs, 0.5)
    for _ in range(_ROUNDS):
        qp, scale = build_step_qp(
            model, lin, objective, plant.limits,
            n_steps=n_steps, state_scale=state_scale, end_at_rest=end_at_rest,
            points=points, proximal=0.0, trust=radius,
        )  # fmt: skip
        for name in dict.fromkeys((solver, "clarabel")):  # the step's backend, then clarabel if it fails
            result = solve_qp(qp, solver=name)
            if result.status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE) and result.x is not None:
                break
        else:
            return None
        x = result.x * scale
        steps = lin.phi.shape[0]
        states = x[: (steps + 1) * nw].reshape(steps + 1, nw)
        command = x[(steps + 1) * nw :].reshape(n_steps + 1, nu)
        command[0] = 0.0
        if end_at_rest:
            command[-1] = 0.0
        inputs = plant.extended(command)
        fine = (
            np.einsum("kjab,kb->kja", lin.fine_phi, states[:-1])
            + np.einsum("kjab,kb->kja", lin.fine_gamma_start, inputs[:-1])
            + np.einsum("kjab,kb->kja", lin.fine_gamma_end, inputs[1:])
            + lin.fine_offset
        )
        more = [point for point in _points(plant, lin, fine, inputs, 1.0) if point not in set(points)]
        if not more:
            break
        points = points + more
    predicted = objective.value(plant.tracked(states[1 : n_steps + 1], command[1:]), command)
    return command, predicted


def _points(plant, lin, fine_states, inputs, share):
    """Inter-sample points (limit, step, substep) where a limited output exceeds ``share`` of its limit."""
    found = []
    theta = lin.fractions
    for index, limit in enumerate(plant.limits):
        values = fine_states @ limit.row
        ramp = inputs[:-1, None, :] * (1 - theta)[None, :, None] + inputs[1:, None, :] * theta[None, :, None]
        values = values + ramp @ limit.feedthrough
        over = np.argwhere(np.abs(values) > share * limit.limit)
        found += [(index, int(k), int(j) + 1) for k, j in over]
    return found
