"""The command designer: one front door, :func:`design_command`.

It estimates the QP's memory (refusing a problem that will not fit), builds the
design model and the scaled sparse QP at unit record amplitude, solves it with
the first backend of the chain that confirms an optimum (:mod:`._solve`), adds
inter-sample limit constraints where the solution exceeds a design limit between
samples by more than a tenth of the margin and solves again, then plays the
command through the continuous coupled model (:mod:`.verify`) and returns it
as ``verified`` only if a solver reported an optimum, our own optimality
residuals confirm it, and every verified peak is within its limit.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._signals import shaker_suffix
from ..errors import InputError
from ..metrics import floor_errors
from ..model import DesignModel, base_response, build_design_model, reference_outputs
from ..problem import Problem
from ..solvers import SolverResult, Status, WarmStart, check_solver
from ._content import force_content
from ._qp import DesignQP, auto_segment, build_qp, build_tracked_outputs, estimate_memory
from ._result import CommandDesign, DesignStatus, SolveTry
from ._setup import (
    INTERSAMPLE_SHARE,
    MEMORY_SHARE,
    active_intervals,
    available_memory,
    intersample_violations,
    limit_arguments,
    post_roll_steps,
    record_amplitude,
    reference_base_shear,
    shaker_capacities,
    smoothing_acceleration,
    utilization_estimate,
)
from ._solve import (
    DEFAULT_CHAIN,
    FAST_SETTINGS,
    RESCUE_SETTINGS,
    Chain,
    accurate,
    attempts,
    installed_chain,
    polish_round,
    residuals,
    settings_backend,
)
from .verify import PEAK_TOLERANCE, limit_key, verify_command

__all__ = ["DEFAULT_CHAIN", "design_command", "estimated_utilization"]

# The per-backend settings and tries, under the names the tests patch.
_FAST_SETTINGS = FAST_SETTINGS
_RESCUE_SETTINGS = RESCUE_SETTINGS
_attempts = attempts


def design_command(
    problem: Problem,
    *,
    solver: str | None = None,
    enforce_limits: bool = True,
    warm_start: WarmStart | None = None,
    progress: Callable[[str], None] | None = None,
    uncertainty: Any = None,
    **settings: Any,
) -> CommandDesign:
    """Design the displacement command :math:`x_c(t)` for a problem.

    The QP is solved at unit record amplitude: the record and the limits are
    divided by the same factor :math:`a \\le 1` (:func:`record_amplitude`, an
    estimate of the command's utilisation, proportional to the record's scale),
    so its numbers are of order one at any record scale, and where no limit is
    active the command at scale :math:`s` is :math:`s` times the command at scale 1.

    With k shakers (``[[shakers]]``) there is one command a shaker, each held to
    its own stroke, force and flow limits, and ``.command`` is (N+1, k).

    Parameters
    ----------
    problem
        From :func:`~lsss_opt.load_problem`.
    solver
        A name from :func:`~lsss_opt.solvers.available_solvers`, tried alone; None
        (the default) tries the installed backends of :data:`DEFAULT_CHAIN` in
        order (``hpipm``, ``clarabel``, ``piqp``, ``osqp``), moving to the next
        whenever one stops without a confirmed optimum (``hpipm`` is skipped
        where the QP has no stage-wise form). Every try is in ``.tries``.
    enforce_limits
        False drops the stroke, force and flow constraints: the unconstrained
        optimum of the same objective, for comparison (it is verified like any
        other command, and usually exceeds a limit).
    warm_start
        Start for the first solve, e.g. ``previous.solution`` of a design of the
        same problem at another scale; used by backends that take one (OSQP),
        ignored by the others; dropped if its size does not fit.
    progress
        Called with a line of text at each stage (e.g. ``print``).
    uncertainty
        An uncertainty set (``UncertaintySet``, or a mapping in the problem file's
        ``[design.uncertainty]`` form): one command for every model of the set
        (:mod:`._robust`). None (the default) takes the problem's own table, if any.
        Ignored with ``enforce_limits=False`` (the nominal unconstrained optimum).
    **settings
        Passed to the solver; unknown names are rejected before any work. With
        no ``solver`` they are for the chain's first installed backend that
        takes them all (:func:`~._solve.settings_backend`), which is then tried alone.

    Returns
    -------
    CommandDesign
        Check ``.verified`` before playing ``.command``.

    Raises
    ------
    InputError
        An unknown solver or setting, or a problem
        whose QP would not fit in memory (naming ``design.time_step``, with the
        estimate and the step that would fit), before any work.
    """
    robust = _uncertainty_of(problem, uncertainty) if enforce_limits else None
    if robust is not None:
        from ._robust import design_robust

        return design_robust(problem, robust, solver=solver, progress=progress, **settings)
    if solver is None:
        chain_names = installed_chain()
        if not chain_names:
            raise InputError("solver", f"none of the default solvers ({', '.join(DEFAULT_CHAIN)}) is installed")
        if settings:  # settings are one backend's options: the chain's first that takes them, tried alone
            chain_names = [settings_backend(chain_names, settings)]
    else:
        check_solver(solver, settings)
        chain_names = [solver]
    say = progress or (lambda _line: None)
    start = time.perf_counter()
    model = build_design_model(problem)
    post_steps = post_roll_steps(problem, model, enforce_limits)
    memory = _check_memory(problem, model, post_steps)
    reference = reference_outputs(problem)
    shear = reference_base_shear(problem, reference, model.kind)
    amplitude = record_amplitude(problem, shear)
    unit = problem.scaled(1.0 / amplitude) if amplitude != 1.0 else problem
    if model.kind == "paper" and amplitude != 1.0:
        model = build_design_model(unit)  # its state scales come from the record
    reference = reference / amplitude
    tracked = build_tracked_outputs(unit, model, reference)
    capacities = None if model.kind == "paper" or not enforce_limits else shaker_capacities(problem)
    rate = problem.design.command_rate_limit if enforce_limits else None
    design_qp = build_qp(
        unit,
        model,
        tracked,
        building_response=reference,
        post_steps=post_steps,
        smoothing_scale=None if model.kind == "paper" else smoothing_acceleration(problem, shear, amplitude),
        **limit_arguments(problem, capacities, amplitude, rate),
    )
    build_time = time.perf_counter() - start
    qp = design_qp.program()
    say(
        f"built the {model.kind} model QP: N = {design_qp.n_steps:,} steps, {qp.n_variables:,} variables,"
        f" {qp.n_constraints:,} constraints, {qp.A.nnz:,} non-zeros ({build_time:.2f} s,"
        f" estimated {memory / 2**20:,.0f} MiB)"
    )
    chain = Chain(chain_names, settings)
    tries: list[SolveTry] = []
    refinements = 0
    warm = _fitting(warm_start, qp)
    while True:
        outcome = chain.solve_round(design_qp, refinements + 1, warm, say)
        tries += outcome.tries
        result = outcome.result
        if not outcome.confirmed or result.x is None or model.continuous is None or capacities is None:
            break
        result = polish_round(design_qp.program(), result, refinements + 1, tries, say)
        states, inputs = design_qp.extended(*design_qp.unscale(result.x))
        points = intersample_violations(
            design_qp, states, inputs, problem.design.fine_factor, INTERSAMPLE_SHARE * problem.design.margin
        )
        if not points or refinements >= problem.design.max_refinements:
            break
        refinements += 1
        say(
            f"  a limit is exceeded between samples: constraining {len(points)} inter-sample points"
            " there and solving again"
        )
        design_qp.add_intersample(points)
        warm = WarmStart(x=result.x, y=None if result.y is None else np.concatenate([result.y, np.zeros(len(points))]))
    solve_time = sum(entry.setup_time + entry.solve_time for entry in tries)
    iterations = sum(entry.iterations or 0 for entry in tries)
    return _finish(
        problem,
        model,
        design_qp,
        result,
        reference,
        build_time,
        solve_time,
        iterations,
        refinements,
        say,
        extra={
            "tries": tuple(tries),
            "solver_chain": tuple(chain_names),
            "record_amplitude": amplitude,
            "memory_estimate": memory,
        },
    )


def _uncertainty_of(problem: Problem, uncertainty: Any) -> Any:
    """The uncertainty set to design for: the argument's (parsed if a mapping), else the problem's."""
    if uncertainty is None:
        return problem.design.uncertainty
    from collections.abc import Mapping

    from .._uncertainty import UncertaintySet, parse_uncertainty

    if isinstance(uncertainty, UncertaintySet):
        return uncertainty
    if isinstance(uncertainty, Mapping):
        base = problem.source.parent if problem.source is not None else "."
        return parse_uncertainty(uncertainty, building=problem.building, shaker=problem.shaker, base_dir=base)
    raise InputError("uncertainty", f"got {type(uncertainty).__name__}; expected an UncertaintySet or a table")


def estimated_utilization(problem: Problem) -> float:
    """A cheap estimate of the unconstrained command's largest utilisation [-]:
    :math:`\\hat u` of :func:`record_amplitude` (no QP is solved). Proportional to the
    record's scale; the shaker's capacity is reached near 1."""
    model_kind = "paper" if problem.design.objective == "paper" else "coupled"
    return utilization_estimate(problem, reference_base_shear(problem, reference_outputs(problem), model_kind))


def _check_memory(problem: Problem, model: DesignModel, post_steps: int) -> int:
    """The design's estimated peak memory [bytes]; an InputError if it will not fit."""
    n_steps = problem.ground_motion.n_samples - (0 if model.kind == "paper" else 1)
    nz = model.system.n_states
    segment = problem.design.segment or auto_segment(nz)
    estimate = estimate_memory(n_steps, nz, segment=segment, post_steps=post_steps)
    budget = MEMORY_SHARE * available_memory()
    if estimate <= budget:
        return estimate
    per_step = (estimate - estimate_memory(0, nz, segment=segment)) / max(n_steps, 1)
    fitting = max(1.0, (budget - estimate_memory(0, nz, segment=segment)) / per_step)
    dt = problem.design.time_step
    raise InputError(
        "design.time_step",
        f"got {dt:g} s: the design QP would need about {estimate / 2**30:,.1f} GiB (N = {n_steps:,} steps,"
        f" {nz} states) and {budget / 2**30:,.1f} GiB is available; use a time step of at least"
        f" {dt * n_steps / fitting:.3g} s or a shorter record and quiet_tail",
    )


def _fitting(warm_start: WarmStart | None, qp: Any) -> WarmStart | None:
    if warm_start is None or warm_start.x is None or np.size(warm_start.x) != qp.n_variables:
        return None
    y = warm_start.y if warm_start.y is not None and np.size(warm_start.y) == qp.n_constraints else None
    return WarmStart(x=warm_start.x, y=y)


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


def _finish(
    problem: Problem,
    model: DesignModel,
    design_qp: DesignQP,
    result: SolverResult,
    reference: NDArray[np.float64],
    build_time: float,
    solve_time: float,
    iterations: int,
    refinements: int,
    say: Callable[[str], None],
    *,
    extra: dict[str, Any],
) -> CommandDesign:
    """Unscale, verify and judge the last round's solution (the QP's numbers are at
    unit record amplitude; everything returned is at the problem's own scale)."""
    amplitude = float(extra["record_amplitude"])
    n = problem.building.n_floors
    dt = problem.design.time_step
    capacities = {limit_key(name): value for name, value in shaker_capacities(problem).items()}
    design_limits = {limit_key(name): value * amplitude for name, value in design_qp.design_limits.items()}
    common: dict[str, Any] = {
        "solver": result.solver,
        "solver_status": result.raw_status,
        "solver_result_status": result.status,
        "limits": capacities,
        "design_limits": design_limits,
        "build_time": build_time,
        "solve_time": solve_time,
        "iterations": iterations,
        "refinements": refinements,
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
        status, message = _failure(result)
        say(f"no verified command: {message}")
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
    states, inputs = design_qp.unscale(result.x)
    states, inputs = states * amplitude, inputs * amplitude
    reference = reference * amplitude
    checked = residuals(design_qp.program(), result)
    objective = 2.0 * float(result.objective) + design_qp.objective_constant
    if model.kind == "paper":
        predicted = _paper_command(problem, inputs, states)
        ground = np.concatenate([[0.0], problem.ground_motion.acceleration])
        predicted_x = states[1:, :n]
        predicted_a = states[1:, 2 * n :] / dt**2
        reference_x, reference_a = reference[:, :n], reference[:, 2 * n :] / dt**2
        nrms_predicted = floor_errors(reference_x, predicted_x, reference_a, predicted_a)
    else:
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
        ground = problem.ground_motion.acceleration
        rows_x = [model.output_names.index(f"x{i + 1}") for i in range(n)]
        rows_a = [model.output_names.index(f"a{i + 1}") for i in range(n)]
        nrms_predicted = floor_errors(
            reference[1:, :n], outputs[1:, rows_x], reference[1:, 2 * n :], outputs[1:, rows_a]
        )
    commands = [predicted.pop(f"command{model.shaker_tag(index)}") for index in range(problem.n_shakers)]
    command = commands[0] if problem.n_shakers == 1 else np.column_stack(commands)
    times = np.arange(command.shape[0]) * dt
    say("verifying: playing the command through the continuous coupled model...")
    verify_start = time.perf_counter()
    one = problem.n_shakers == 1
    verification = verify_command(
        problem.building,
        problem.shaker if one else problem.shakers,
        command,
        dt,
        shaker_floor=problem.shaker_floor if one else problem.shaker_floors,
        fine_factor=problem.design.fine_factor,
        post_roll=problem.design.post_roll,
        pade_order=problem.design.pade_order,
    )
    base_states, base_a = base_response(problem, ground)
    base_x = base_states[:, :n]
    verify_time = time.perf_counter() - verify_start
    nrms = floor_errors(base_x[1:], verification.displacement[1:], base_a[1:], verification.acceleration[1:])
    active = active_intervals(design_qp, predicted, times, amplitude) if design_qp.design_limits else ()
    rate = problem.design.command_rate_limit
    rate_used = float(np.max(np.abs(np.diff(command, axis=0)))) / dt if rate is not None and command.size > 1 else 0.0
    if not accurate(checked):
        status = DesignStatus.INACCURATE
        message = (
            f"{result.solver} reported an optimum but its residuals are too large (primal {checked['primal']:.2g},"
            f" stationarity {checked.get('stationarity', float('nan')):.2g}); not passed off as solved"
        )
    elif rate is not None and rate_used > rate * (1 + PEAK_TOLERANCE):
        status = DesignStatus.LIMITS_EXCEEDED
        message = f"the command's rate reaches {rate_used:.4g} m/s, over design.command_rate_limit {rate:.4g} m/s"
    elif not verification.within_limits:
        worst = max(verification.utilization, key=verification.utilization.get)
        status = DesignStatus.LIMITS_EXCEEDED
        message = (
            f"the coupled model shows {worst} at {verification.utilization[worst]:.3f} of its limit"
            f" (at t = {verification.peak_times[worst]:.2f} s); the command must not be played"
        )
    else:
        status = DesignStatus.VERIFIED
        message = (
            "verified: every peak within its limit on the fine grid ("
            + ", ".join(f"{key} {value:.3f}" for key, value in verification.utilization.items())
            + " of capacity)"
        )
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


def _failure(result: SolverResult) -> tuple[DesignStatus, str]:
    if result.status is Status.PRIMAL_INFEASIBLE:
        return DesignStatus.INFEASIBLE, (
            "no command satisfies the shaker's limits with the start and end conditions"
            f" ({result.solver}: {result.raw_status}); lower the record's scale or relax a limit"
        )
    if result.status is Status.OPTIMAL_INACCURATE:
        return DesignStatus.INACCURATE, f"{result.solver} stopped at an inaccurate solution ({result.raw_status})"
    return DesignStatus.SOLVER_FAILED, f"{result.solver} failed: {result.raw_status} {result.message}".strip()
