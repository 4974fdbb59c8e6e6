"""The update QP's solve (:mod:`.iterate`): the designer's fallback chain with
inter-sample rows on the predicted plant, and the new command as a design."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ...limits import capacities, limit_key, output_of_key
from ...problem import Problem
from ...solvers import SolverResult, WarmStart
from .._models import DesignModel
from .._qp import DesignQP
from .._result import CommandDesign, DesignStatus, SolveTry
from .._setup import active_intervals, carried_error, intersample_violations
from .._solve import Chain, polish_round, residuals
from ..verify import Verification

__all__ = ["as_design", "solve_update"]


def solve_update(
    design_qp: DesignQP,
    error: dict[str, NDArray[np.float64]],
    problem: Problem,
    chain: Chain,
    say: Callable[[str], None],
) -> tuple[SolverResult, float, list[SolveTry]]:
    """The designer's solve (its fallback chain over backends and settings, our
    residual check), with inter-sample rows where the predicted plant (model
    plus carried error, both at unit record amplitude) exceeds a limit between
    samples."""
    tries: list[SolveTry] = []
    refinements = 0
    warm: WarmStart | None = None
    while True:
        outcome = chain.solve_round(design_qp, refinements + 1, warm, say)
        tries += outcome.tries
        result = outcome.result
        if not outcome.confirmed or result.x is None:
            return result, _seconds(tries), tries
        # as design_command: the exact optimum where no limit is active
        result = polish_round(design_qp.program(), result, refinements + 1, tries, say)
        states, inputs = design_qp.extended(*design_qp.unscale(result.x))
        points, offsets = _violations(design_qp, states, inputs, error, problem.design.fine_factor)
        if not points or refinements >= problem.design.max_refinements:
            return result, _seconds(tries), tries
        refinements += 1
        say(f"  a predicted limit is exceeded between samples: constraining {len(points)} inter-sample points")
        design_qp.add_intersample(points, offsets)
        warm = WarmStart(x=result.x, y=None if result.y is None else np.concatenate([result.y, np.zeros(len(points))]))


def _seconds(tries: list[SolveTry]) -> float:
    """Set-up and solve time of every try so far [s]."""
    return sum(entry.setup_time + entry.solve_time for entry in tries)


def _violations(
    design_qp: DesignQP,
    states: NDArray[np.float64],
    inputs: NDArray[np.float64],
    error: dict[str, NDArray[np.float64]],
    fine_factor: int,
) -> tuple[list[tuple[str, int, float]], NDArray[np.float64]]:
    """Inter-sample points to constrain next, as the designer chooses them
    (:func:`~._setup.intersample_violations`) on the predicted plant (the model's
    output plus the carried error), and each point's carried error [SI]."""
    points = intersample_violations(design_qp, states, inputs, fine_factor, error=error)
    total = states.shape[0] - 1  # N + P
    n_steps = design_qp.n_steps
    offsets = {name: carried_error(error, name, n_steps, total) for name in design_qp.model.limit_outputs}
    values = [
        (1.0 - fraction) * offsets[name][step - 1] + fraction * offsets[name][step] if step <= n_steps else 0.0
        for name, step, fraction in points
    ]
    return points, np.array(values)


def as_design(
    problem: Problem,
    model: DesignModel,
    design_qp: DesignQP,
    result: SolverResult,
    verification: Verification,
    command: NDArray[np.float64],
    predicted_x: NDArray[np.float64],
    predicted_a: NDArray[np.float64],
    target_x: NDArray[np.float64],
    target_a: NDArray[np.float64],
    predicted_nrms: dict[str, float],
    objective: float,
    build_time: float,
    solve_time: float,
    message: str,
    *,
    amplitude: float,
    tries: tuple[SolveTry, ...],
    chain: tuple[str, ...],
    notes: tuple[str, ...] = (),
) -> CommandDesign:
    """The new command as a :class:`CommandDesign` whose verification traces
    are the predicted plant's (the model's playback plus the carried error)."""
    predicted = {
        "x_sa": verification.shaker_displacement,
        "stroke": verification.stroke,
        "force": verification.force,
        "flow": verification.flow,
    }
    capacity = capacities(problem.shakers, problem.limits, problem.building.n_floors)
    limits = {limit_key(name): value for name, value in capacity.items()}
    return CommandDesign(
        status=DesignStatus.VERIFIED,
        message=message,
        solver=result.solver,
        solver_status=result.raw_status,
        solver_result_status=result.status,
        time=verification.time,
        command=command,
        predicted=predicted,
        displacement=predicted_x,
        acceleration=predicted_a,
        reference_displacement=target_x,
        reference_acceleration=target_a,
        nrms=predicted_nrms,
        nrms_predicted=predicted_nrms,
        limits=limits,
        design_limits={limit_key(name): value * amplitude for name, value in design_qp.design_limits.items()},
        peaks=dict(verification.peaks),
        peak_times=dict(verification.peak_times),
        utilization=dict(verification.utilization),
        active=active_intervals(
            design_qp,
            {**predicted, **{output_of_key(key): trace for key, trace in verification.traces.items()}},
            verification.time,
            amplitude,
        ),
        objective=objective,
        build_time=build_time,
        solve_time=solve_time,
        verify_time=0.0,
        iterations=result.iterations,
        refinements=0,
        intersample_constraints=len(design_qp.intersample),
        residuals=residuals(design_qp.program(), result),
        tries=tries,
        solver_chain=chain,
        record_amplitude=amplitude,
        solver_settings=dict(result.settings),
        solution=None,
        model=model.kind,
        notes=(
            *model.notes,
            "iterated on a measured run: predictions are the model plus the run's carried error",
            *notes,
        ),
        verification=verification,
    )
