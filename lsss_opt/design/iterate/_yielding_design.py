"""A yielding iteration's command as a :class:`~.._result.CommandDesign` (for ``command.csv`` and the
report), its verification the nonlinear prediction: the re-fitted model's playback plus the carried error."""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...limits import SHAKER_KINDS
from ...problem import Problem
from ...solvers import Status
from .._result import CommandDesign, DesignStatus
from ..verify import Verification

__all__ = ["yielding_design"]


def yielding_design(
    problem: Problem,
    command: NDArray[np.float64],
    outputs: dict[str, NDArray[np.float64]],
    limit_offset: dict[str, NDArray[np.float64]],
    prediction: dict[str, Any],
    *,
    message: str,
    times: tuple[float, float],
    notes: tuple[str, ...],
) -> CommandDesign:
    """The command with its prediction.

    Parameters
    ----------
    outputs
        The re-fitted nonlinear model's outputs for ``command`` at the samples (no carried error) [SI].
    limit_offset
        The carried error of ``stroke``, ``force``, ``flow`` at the samples [SI].
    prediction
        ``displacement``, ``acceleration`` (N+1, n) predicted; ``target_displacement``,
        ``target_acceleration``; ``nrms``; ``peaks`` (by report key, the fine grid's); ``objective``.
    times
        Build and solve time [s].
    """
    n = problem.building.n_floors
    sample_time = np.arange(command.size) * problem.design.time_step
    traces = {name: outputs[name] + limit_offset[name] for name in ("stroke", "force", "flow")}
    capacity = {kind.key: getattr(problem.shaker, kind.source) for kind in SHAKER_KINDS}
    peaks = prediction["peaks"]
    keys = {kind.key: kind.name for kind in SHAKER_KINDS}
    peak_times = {key: float(sample_time[int(np.argmax(np.abs(traces[keys[key]])))]) for key in capacity}
    utilization = {key: peaks[key] / capacity[key] for key in capacity}
    verification = Verification(
        limits=capacity,
        peaks=dict(peaks),
        peak_times=peak_times,
        utilization=utilization,
        within_limits=all(value <= 1.0 for value in utilization.values()),
        fine_time_step=problem.design.time_step / 8,
        time=sample_time,
        displacement=np.column_stack([outputs[f"x{i + 1}"] for i in range(n)]),
        acceleration=np.column_stack([outputs[f"a{i + 1}"] for i in range(n)]),
        shaker_displacement=outputs["x_sa"],
        stroke=traces["stroke"],
        force=traces["force"],
        flow=traces["flow"],
        residual_motion={},
        traces={key: traces[keys[key]] for key in capacity},
    )
    margin = problem.design.margin
    return CommandDesign(
        status=DesignStatus.VERIFIED,
        message=message,
        solver="scp",
        solver_status="scp",
        solver_result_status=Status.OPTIMAL,
        time=sample_time,
        command=command,
        predicted={"x_sa": outputs["x_sa"], **traces},
        displacement=prediction["displacement"],
        acceleration=prediction["acceleration"],
        reference_displacement=prediction["target_displacement"],
        reference_acceleration=prediction["target_acceleration"],
        nrms=prediction["nrms"],
        nrms_predicted=prediction["nrms"],
        limits=capacity,
        design_limits={key: (1.0 - margin) * value for key, value in capacity.items()},
        peaks=dict(peaks),
        peak_times=peak_times,
        utilization=utilization,
        active=(),
        objective=float(prediction["objective"]),
        build_time=times[0],
        solve_time=times[1],
        verify_time=0.0,
        iterations=None,
        refinements=0,
        intersample_constraints=0,
        residuals={},
        solver_settings={},
        solution=None,
        model="coupled",
        notes=(
            "iterated on a measured run of a yielding building: predictions are the re-fitted nonlinear model"
            " plus the run's carried error",
            *notes,
        ),
        verification=verification,
    )
