"""Judging a solved design: the QP's solution unscaled, the command played through the
continuous coupled model (:mod:`.verify`) and the verdict (:func:`finish`), shared by the
nominal design (:mod:`.designer`) and the robust design (:mod:`.robust`)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._signals import shaker_suffix
from ..metrics import floor_errors
from ..model import DesignModel, plan_nrms
from ..plan import is_plan
from ..problem import Problem
from ..solvers import SolverResult, Status, WarmStart, confirms
from ._content import force_content
from ._pipeline import Refined, Scaling, replay, replay_nrms, verdict
from ._qp import DesignQP
from ._result import CommandDesign, DesignStatus
from ._setup import active_intervals, shaker_capacities
from .verify import PEAK_TOLERANCE, limit_key

__all__ = ["failure", "finish", "inaccurate"]


def _paper_command(
    problem: Problem, inputs: NDArray[np.float64], states: NDArray[np.float64]
) -> dict[str, NDArray[np.float64]]:
    """Moving-mass motion under the paper's Newmark kinematics (Eq. 14), shaker by shaker."""
    dt = problem.design.time_step
    n = problem.building.n_floors
    k_shakers = problem.n_shakers
    columns = inputs.reshape(inputs.shape[0], -1)
    predicted: dict[str, NDArray[np.float64]] = {}
    for index, (shaker, floor) in enumerate(zip(problem.shakers, problem.shaker_floors, strict=True)):
        tag = shaker_suffix(index, k_shakers)
        p = floor - 1
        accel = columns[:, index]
        position = np.zeros_like(accel)
        velocity = np.zeros_like(accel)
        for k in range(accel.size - 1):
            position[k + 1] = position[k] + dt * velocity[k] + 0.5 * dt**2 * accel[k]
            velocity[k + 1] = velocity[k] + 0.5 * dt * (accel[k] + accel[k + 1])
        floor_velocity = states[:, n + p] / dt
        stroke = position - states[:, p]
        predicted.update(
            {
                f"x_sa{tag}": position,
                f"stroke{tag}": stroke,
                f"force{tag}": shaker.moving_mass * accel,
                f"flow{tag}": shaker.piston_area * (velocity - floor_velocity),
                f"command{tag}": stroke,
            }
        )
    return predicted


def finish(
    problem: Problem,
    model: DesignModel,
    design_qp: DesignQP,
    refined: Refined,
    scaling: Scaling,
    reference: NDArray[np.float64],
    build_time: float,
    say: Callable[[str], None],
    *,
    extra: dict[str, Any],
    result: SolverResult | None = None,
) -> CommandDesign:
    """Unscale (:meth:`~._pipeline.Scaling.invert`), verify (:func:`~._pipeline.replay`) and judge
    the last round's solution (``refined.result``, or ``result`` on ``design_qp`` where that is
    one part of a larger program, as the robust design's nominal scenario is). The QP's numbers,
    ``reference`` among them, are at unit record amplitude; everything returned is at the
    problem's own scale."""
    result = refined.result if result is None else result
    amplitude = scaling.amplitude
    n = problem.building.n_floors
    dt = problem.design.time_step
    capacities = {limit_key(name): value for name, value in shaker_capacities(problem).items()}
    common: dict[str, Any] = {
        "solver": result.solver,
        "solver_status": result.raw_status,
        "solver_result_status": result.status,
        "limits": capacities,
        "design_limits": scaling.design_limits(design_qp),
        "build_time": build_time,
        "solve_time": refined.solve_time,
        "iterations": refined.iterations,
        "refinements": refined.refinements,
        "tries": refined.tries,
        "record_amplitude": amplitude,
        "intersample_constraints": len(design_qp.intersample),
        "solver_settings": dict(result.settings),
        "solution": None
        if result.x is None
        else WarmStart(x=result.x, y=None if result.y is None else result.y[: design_qp.base_rows.shape[0]]),
        "model": model.kind,
        "notes": model.notes,
        **extra,
    }
    if result.x is None or result.status is not Status.OPTIMAL:
        status, message = failure(result)
        say(f"no verified command: {message}")
        return _without_command(status, message, n, common)
    states, inputs = scaling.invert(design_qp, result.x)
    reference = scaling.to_full(reference)
    checked = verdict(result, design_qp.program)
    objective = 2.0 * float(result.objective) + design_qp.objective_constant
    predicted, nrms_predicted, ground = _predicted(problem, model, states, inputs, reference)
    commands = [predicted.pop(f"command{model.shaker_tag(index)}") for index in range(problem.n_shakers)]
    command = commands[0] if problem.n_shakers == 1 else np.column_stack(commands)
    times = np.arange(command.shape[0]) * dt
    say("verifying: playing the command through the continuous coupled model...")
    verify_start = time.perf_counter()
    verification = replay(problem, command)
    nrms, base_x, base_a = replay_nrms(problem, verification, ground)
    verify_time = time.perf_counter() - verify_start
    limited = {**predicted, **_limited_outputs(model, states, inputs, predicted)}
    active = active_intervals(design_qp, limited, times, amplitude) if design_qp.design_limits else ()
    status, message = _verdict(problem, result, checked, command, verification)
    say(message)
    return CommandDesign(
        status=status,
        message=message,
        time=times,
        command=command,
        predicted=predicted,
        displacement=verification.displacement,
        acceleration=verification.acceleration,
        reference_displacement=base_x,
        reference_acceleration=base_a,
        nrms=nrms,
        nrms_predicted=nrms_predicted,
        peaks=verification.peaks,
        peak_times=verification.peak_times,
        utilization=verification.utilization,
        active=active,
        objective=objective,
        verify_time=verify_time,
        residuals=checked,
        verification=verification,
        force_content=force_content(verification.force, dt)
        if verification.force.ndim == 1
        else {f"shaker{i + 1}": force_content(column, dt) for i, column in enumerate(verification.force.T)},
        **common,
    )


def _without_command(status: DesignStatus, message: str, n: int, common: dict[str, Any]) -> CommandDesign:
    """A design that returns no command (the solver stopped short): every trace empty."""
    empty = np.zeros(0)
    return CommandDesign(
        status=status,
        message=message,
        time=empty,
        command=empty,
        predicted={},
        displacement=np.zeros((0, n)),
        acceleration=np.zeros((0, n)),
        reference_displacement=np.zeros((0, n)),
        reference_acceleration=np.zeros((0, n)),
        nrms={},
        nrms_predicted={},
        peaks={},
        peak_times={},
        utilization={},
        active=(),
        objective=float("nan"),
        verify_time=0.0,
        residuals={},
        **common,
    )


def _predicted(
    problem: Problem,
    model: DesignModel,
    states: NDArray[np.float64],
    inputs: NDArray[np.float64],
    reference: NDArray[np.float64],
) -> tuple[dict[str, NDArray[np.float64]], dict[str, float], NDArray[np.float64]]:
    """The design model's shaker outputs (``command`` among them) and NRMS, and the ground
    acceleration the base-excitation response is computed from."""
    n = problem.building.n_floors
    dt = problem.design.time_step
    if model.kind == "paper":
        predicted = _paper_command(problem, inputs, states)
        ground = np.concatenate([[0.0], problem.ground_motion.acceleration])
        predicted_x = states[1:, :n]
        predicted_a = states[1:, 2 * n :] / dt**2
        reference_x, reference_a = reference[:, :n], reference[:, 2 * n :] / dt**2
        return predicted, floor_errors(reference_x, predicted_x, reference_a, predicted_a), ground
    if inputs.ndim == 1:
        outputs = states @ model.output_matrix.T + inputs[:, None] * model.feedthrough[:, 0][None, :]
    else:
        outputs = states @ model.output_matrix.T + inputs @ model.feedthrough.T
    shaker_outputs = [
        f"{name}{model.shaker_tag(index)}"
        for index in range(model.n_shakers)
        for name in ("x_sa", "stroke", "force", "flow", "command")
    ]
    predicted = {name: outputs[:, model.outputs[name]] for name in shaker_outputs}
    rows_x = [model.output_names.index(f"x{i + 1}") for i in range(n)]
    rows_a = [model.output_names.index(f"a{i + 1}") for i in range(n)]
    if is_plan(problem.building):
        floors = plan_nrms(problem, reference[1:, :n], outputs[1:, rows_x], reference[1:, 2 * n :], outputs[1:, rows_a])
        return predicted, floors[0], problem.ground_motion.acceleration
    nrms = floor_errors(reference[1:, :n], outputs[1:, rows_x], reference[1:, 2 * n :], outputs[1:, rows_a])
    return predicted, nrms, problem.ground_motion.acceleration


def _limited_outputs(
    model: DesignModel,
    states: NDArray[np.float64],
    inputs: NDArray[np.float64],
    predicted: dict[str, NDArray[np.float64]],
) -> dict[str, NDArray[np.float64]]:
    """The design model's limited outputs not among ``predicted`` (the building's) at the samples [SI]."""
    values = {}
    for name in model.limit_outputs:
        if name not in predicted:
            row, d = model.rows(name)
            values[name] = states @ row + (inputs * d[0] if inputs.ndim == 1 else inputs @ d)
    return values


def _verdict(
    problem: Problem, result: SolverResult, checked: dict[str, float], command: NDArray[np.float64], verification: Any
) -> tuple[DesignStatus, str]:
    """The status and the sentence that says why: the claim, and what it was checked on."""
    dt = problem.design.time_step
    rate = problem.design.command_rate_limit
    rate_used = float(np.max(np.abs(np.diff(command, axis=0)))) / dt if rate is not None and command.size > 1 else 0.0
    if not confirms(checked):
        return DesignStatus.INACCURATE, inaccurate(result, checked)
    if rate is not None and rate_used > rate * (1 + PEAK_TOLERANCE):
        return DesignStatus.LIMITS_EXCEEDED, (
            f"the command's rate reaches {rate_used:.4g} m/s, over design.command_rate_limit {rate:.4g} m/s"
        )
    if not verification.within_limits:
        worst = max(verification.utilization, key=verification.utilization.get)
        return DesignStatus.LIMITS_EXCEEDED, (
            f"the coupled model shows {worst} at {verification.utilization[worst]:.3f} of its limit"
            f" (at t = {verification.peak_times[worst]:.2f} s); the command must not be played"
        )
    return DesignStatus.VERIFIED, (
        "verified within limits on the model: every peak within its limit on the coupled model's fine grid ("
        + ", ".join(f"{key} {value:.3f}" for key, value in verification.utilization.items())
        + " of capacity)"
    )


def inaccurate(result: SolverResult, checked: dict[str, float], of: str = "") -> str:
    """Why a reported optimum is not passed off as solved: our residuals ``checked`` (``of`` names
    the program, e.g. " of the robust QP")."""
    return (
        f"{result.solver} reported an optimum{of} but its residuals are too large (primal {checked['primal']:.2g},"
        f" stationarity {checked.get('stationarity', float('nan')):.2g}); not passed off as solved"
    )


def failure(result: SolverResult) -> tuple[DesignStatus, str]:
    """The status and the sentence of a solve that gave no optimum (infeasible, inaccurate, failed)."""
    if result.status is Status.PRIMAL_INFEASIBLE:
        return DesignStatus.INFEASIBLE, (
            "no command satisfies the shaker's limits with the start and end conditions"
            f" ({result.solver}: {result.raw_status}); lower the record's scale or relax a limit"
        )
    if result.status is Status.OPTIMAL_INACCURATE:
        return DesignStatus.INACCURATE, f"{result.solver} stopped at an inaccurate solution ({result.raw_status})"
    return DesignStatus.SOLVER_FAILED, f"{result.solver} failed: {result.raw_status} {result.message}".strip()
