"""The update QP's solve (:mod:`.iterate`): the designer's fallback chain with
inter-sample rows on the predicted plant, and the new command as a design."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from ...limits import capacities, limit_key, output_of_key
from ...model import DesignModel
from ...problem import Problem
from ...scorecard import score_problem
from ...solvers import SolverResult
from .._pipeline import Intersample, Refined, Scaling, solve_and_refine, verdict
from .._qp import DesignQP
from .._result import CommandDesign, DesignStatus, SolveTry
from .._setup import active_intervals
from .._solve import Chain, polish_round
from ..verify import Verification

__all__ = ["as_design", "solve_update"]


def solve_update(
    design_qp: DesignQP,
    error: dict[str, NDArray[np.float64]],
    problem: Problem,
    chain: Chain,
    say: Callable[[str], None],
) -> Refined:
    """The designer's solve (:func:`~._pipeline.solve_and_refine`: its fallback chain over
    backends and settings, our residual check), with inter-sample rows where the predicted
    plant (model plus carried error ``error``, both at unit record amplitude) exceeds a limit
    between samples."""
    return solve_and_refine(
        Intersample(design_qp, fine_factor=problem.design.fine_factor, tolerance=1e-7, error=error, predicted=True),
        solve_round=lambda number, warm: chain.solve_round(design_qp, number, warm, say),
        max_refinements=problem.design.max_refinements,
        say=say,
        # as design_command: the exact optimum where no limit is active
        polish=lambda result, number, tries: polish_round(design_qp.program(stages=False), result, number, tries, say),
    )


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
    scaling: Scaling,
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
        design_limits=scaling.design_limits(design_qp),
        peaks=dict(verification.peaks),
        peak_times=dict(verification.peak_times),
        utilization=dict(verification.utilization),
        active=active_intervals(
            design_qp,
            {**predicted, **{output_of_key(key): trace for key, trace in verification.traces.items()}},
            verification.time,
            scaling.amplitude,
        ),
        objective=objective,
        build_time=build_time,
        solve_time=solve_time,
        verify_time=0.0,
        iterations=result.iterations,
        refinements=0,
        intersample_constraints=len(design_qp.intersample),
        residuals=verdict(result, design_qp.program),
        tries=tries,
        solver_chain=chain,
        record_amplitude=scaling.amplitude,
        solver_settings=dict(result.settings),
        solution=None,
        model=model.kind,
        notes=(
            *model.notes,
            "iterated on a measured run: predictions are the model plus the run's carried error",
            *notes,
        ),
        verification=verification,
        scorecard=score_problem(
            problem,
            target_displacement=target_x,
            target_acceleration=target_a,
            ground_acceleration=problem.ground_motion.acceleration,
            displacement=predicted_x,
            acceleration=predicted_a,
        ),
    )
