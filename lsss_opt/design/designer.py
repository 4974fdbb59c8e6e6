"""The command designer: one front door, :func:`design_command`.

It builds the design model and the scaled sparse QP, solves it with the chosen
backend, adds inter-sample limit constraints where the solution exceeds a
limit between samples and solves again, then plays the command through the
continuous coupled model (:mod:`.verify`) and returns it as ``verified`` only
if the solver reported an optimum, our own optimality residuals confirm it,
and every verified peak is within its limit.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..metrics import floor_errors
from ..problem import Problem
from ..solvers import SolverResult, Status, WarmStart, check_solver, solve_qp
from ._models import LIMIT_OUTPUTS, DesignModel, base_response, build_design_model, reference_outputs
from ._qp import DesignQP, build_qp, build_tracked_outputs
from ._result import ActiveInterval, CommandDesign, DesignStatus
from .verify import LIMIT_KEYS, verify_command

__all__ = ["design_command"]

#: Largest scaled equality residual and relative stationarity residual accepted
#: as an optimum, whatever the solver says.
PRIMAL_TOLERANCE = 1e-5
STATIONARITY_TOLERANCE = 1e-4
#: A sample counts as on its limit within this fraction of the design limit.
ACTIVE_FRACTION = 1e-3
#: Settings the designer tries first, where the user has not set them; a solve the
#: residual check below does not confirm is repeated with the solver's own
#: defaults. Clarabel's iterative refinement took about 40 % of its time on these
#: problems without changing the optimum (3e-8). PIQP's Ruiz scaling of the cost
#: as well as the constraints: its defaults stopped at 250 iterations on the
#: paper's example and on tall buildings with CSI off, where this takes 20-40.
_FAST_SETTINGS: dict[str, dict[str, Any]] = {
    "clarabel": {"iterative_refinement_enable": False},
    "piqp": {"preconditioner_scale_cost": True},
}
#: Settings the designer tries last, where the user has not set them, when the
#: solver's defaults give no confirmed optimum either: Clarabel stopped at
#: AlmostSolved on a 40-story building, which a larger static regularisation
#: solved in 29 iterations.
_RESCUE_SETTINGS: dict[str, dict[str, Any]] = {"clarabel": {"static_regularization_constant": 1e-7}}
#: Steps either side of an inter-sample violation constrained with it.
_NEIGHBOURS = 3


def design_command(
    problem: Problem,
    *,
    solver: str = "clarabel",
    enforce_limits: bool = True,
    warm_start: WarmStart | None = None,
    progress: Callable[[str], None] | None = None,
    **settings: Any,
) -> CommandDesign:
    """Design the displacement command :math:`x_c(t)` for a problem.

    Parameters
    ----------
    problem
        From :func:`~lsss_opt.load_problem`.
    solver
        A name from :func:`~lsss_opt.solvers.available_solvers`.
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
    **settings
        Passed to the solver; unknown names are rejected before any work.

    Returns
    -------
    CommandDesign
        Check ``.verified`` before playing ``.command``.
    """
    check_solver(solver, settings)
    say = progress or (lambda _line: None)
    start = time.perf_counter()
    model = build_design_model(problem)
    reference = reference_outputs(problem)
    tracked = build_tracked_outputs(problem, model, reference)
    limits = None if model.kind == "paper" or not enforce_limits else _capacities(problem)
    design_qp = build_qp(problem, model, tracked, limits=limits, building_response=reference)
    build_time = time.perf_counter() - start
    qp = design_qp.program()
    say(
        f"built the {model.kind} model QP: N = {design_qp.n_steps:,} steps, {qp.n_variables:,} variables,"
        f" {qp.n_constraints:,} constraints, {qp.A.nnz:,} non-zeros ({build_time:.2f} s)"
    )
    solve_time = 0.0
    iterations = 0
    refinements = 0
    warm = _fitting(warm_start, qp)
    attempts = _attempts(solver, settings)
    while True:
        say(f"solving with {solver} (round {refinements + 1})...")
        fast_failed = False
        for index, extra in enumerate(attempts):
            result = solve_qp(qp, solver=solver, warm_start=warm, **settings, **extra)
            solve_time += result.setup_time + result.solve_time
            iterations += result.iterations or 0
            say(
                f"  {result.raw_status} after {result.iterations} iterations,"
                f" {result.setup_time + result.solve_time:.2f} s"
            )
            confirmed = result.status is Status.OPTIMAL and _accurate(_residuals(design_qp, result))
            if confirmed or index == len(attempts) - 1:
                break
            fast_failed = fast_failed or (index == 0 and extra is not _DEFAULTS)
            following = attempts[index + 1]
            say(f"  not confirmed with {extra or 'its defaults'}: solving again with {following or 'its defaults'}")
        if fast_failed:
            attempts = attempts[1:]  # the fast try failed once: not tried again in later rounds
        if result.status is not Status.OPTIMAL or result.x is None or model.continuous is None or limits is None:
            break
        states, inputs = design_qp.unscale(result.x)
        points = _intersample_violations(design_qp, states, inputs, problem.design.fine_factor)
        if not points or refinements >= problem.design.max_refinements:
            break
        refinements += 1
        say(
            f"  a limit is exceeded between samples: constraining {len(points)} inter-sample points"
            " there and solving again"
        )
        design_qp.add_intersample(points)
        qp = design_qp.program()
        warm = WarmStart(x=result.x, y=None if result.y is None else np.concatenate([result.y, np.zeros(len(points))]))
    return _finish(problem, model, design_qp, result, reference, build_time, solve_time, iterations, refinements, say)


_DEFAULTS: dict[str, Any] = {}


def _attempts(solver: str, settings: dict[str, Any]) -> list[dict[str, Any]]:
    """Extra settings for each try of a round: the fast one, the solver's defaults, the rescue."""
    fast = {key: value for key, value in _FAST_SETTINGS.get(solver, {}).items() if key not in settings}
    rescue = {key: value for key, value in _RESCUE_SETTINGS.get(solver, {}).items() if key not in settings}
    return [attempt for attempt in (fast, _DEFAULTS, rescue) if attempt or attempt is _DEFAULTS]


def _fitting(warm_start: WarmStart | None, qp: Any) -> WarmStart | None:
    if warm_start is None or warm_start.x is None or np.size(warm_start.x) != qp.n_variables:
        return None
    y = warm_start.y if warm_start.y is not None and np.size(warm_start.y) == qp.n_constraints else None
    return WarmStart(x=warm_start.x, y=y)


def _capacities(problem: Problem) -> dict[str, float]:
    shaker = problem.shaker
    return {"stroke": shaker.stroke, "force": shaker.force, "flow": shaker.flow}


def _intersample_violations(
    design_qp: DesignQP, states: NDArray[np.float64], inputs: NDArray[np.float64], fine_factor: int
) -> list[tuple[str, int, float]]:
    """Inter-sample points to constrain next: every fraction of the steps where
    an output exceeds its design limit between samples, and of the steps where
    it sits on the limit at a sample (a peak there may move between samples
    once constrained), each with its neighbours. Empty when nothing between
    samples exceeds a limit."""
    points = []
    known = set(design_qp.intersample)
    fractions = [j / fine_factor for j in range(1, fine_factor)]
    any_over = False
    for name in LIMIT_OUTPUTS:
        limit = design_qp.design_limits[name]
        over = np.zeros(design_qp.n_steps, dtype=bool)
        for fraction in fractions:
            over |= np.abs(design_qp.intersample_outputs(states, inputs, name, fraction)) > limit * (1 + 1e-7)
        any_over |= bool(over.any())
        row, d = design_qp.model.row(name)
        at_samples = np.abs(states @ row + d * inputs)
        # Step k's interval ends at sample k; a sample on the limit touches the intervals either side.
        on_limit = at_samples[1:] >= limit * (1 - ACTIVE_FRACTION)
        steps = set()
        for step in np.flatnonzero(over | on_limit) + 1:
            steps.update(range(max(1, step - _NEIGHBOURS), min(design_qp.n_steps, step + _NEIGHBOURS) + 1))
        for step in sorted(steps):
            for fraction in fractions:
                point = (name, step, fraction)
                if point not in known:
                    points.append(point)
    return points if any_over else []


def _accurate(residuals: dict[str, float]) -> bool:
    return residuals["primal"] <= PRIMAL_TOLERANCE and residuals.get("stationarity", 0.0) <= STATIONARITY_TOLERANCE


def _residuals(design_qp: DesignQP, result: SolverResult) -> dict[str, float]:
    """Our own check of the solver's point: largest scaled constraint violation
    and relative KKT stationarity residual (when duals are given)."""
    qp = design_qp.program()
    x = result.x
    if x is None:
        return {"primal": float("inf")}
    activity = qp.A @ x
    primal = float(np.max(np.concatenate([activity - qp.u, qp.l - activity, [0.0]])))
    residuals = {"primal": primal}
    if result.y is not None:
        hessian_x = qp.P @ x + qp.P.T @ x - qp.P.diagonal() * x
        gradient = hessian_x + qp.q
        stationarity = gradient + qp.A.T @ result.y
        scale = max(float(np.max(np.abs(gradient))), float(np.max(np.abs(qp.q))), 1e-12)
        residuals["stationarity"] = float(np.max(np.abs(stationarity))) / scale
    return residuals


def _active_intervals(
    design_qp: DesignQP, values: dict[str, NDArray[np.float64]], times: NDArray[np.float64]
) -> tuple[ActiveInterval, ...]:
    intervals = []
    for name, limit in design_qp.design_limits.items():
        trace = values[name]
        for side, sign in (("upper", 1.0), ("lower", -1.0)):
            on = sign * trace >= limit * (1 - ACTIVE_FRACTION)
            edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
            for first, past in zip(edges[::2], edges[1::2], strict=True):
                intervals.append(ActiveInterval(LIMIT_KEYS[name], float(times[first]), float(times[past - 1]), side))
    return tuple(sorted(intervals, key=lambda interval: interval.start))


def _paper_command(
    problem: Problem, inputs: NDArray[np.float64], states: NDArray[np.float64]
) -> dict[str, NDArray[np.float64]]:
    """Moving-mass motion under the paper's Newmark kinematics (Eq. 14)."""
    dt = problem.design.time_step
    n = problem.building.n_floors
    p = problem.shaker_floor - 1
    shaker = problem.shaker
    position = np.zeros_like(inputs)
    velocity = np.zeros_like(inputs)
    for k in range(inputs.size - 1):
        position[k + 1] = position[k] + dt * velocity[k] + 0.5 * dt**2 * inputs[k]
        velocity[k + 1] = velocity[k] + 0.5 * dt * (inputs[k] + inputs[k + 1])
    floor_velocity = states[:, n + p] / dt
    stroke = position - states[:, p]
    return {
        "x_sa": position,
        "stroke": stroke,
        "force": shaker.moving_mass * inputs,
        "flow": shaker.piston_area * (velocity - floor_velocity),
        "command": stroke,
    }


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
) -> CommandDesign:
    n = problem.building.n_floors
    dt = problem.design.time_step
    capacities = {
        "stroke_m": problem.shaker.stroke,
        "force_n": problem.shaker.force,
        "flow_m3_s": problem.shaker.flow,
    }
    design_limits = {LIMIT_KEYS[name]: value for name, value in design_qp.design_limits.items()}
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
    residuals = _residuals(design_qp, result)
    objective = 2.0 * float(result.objective) + design_qp.objective_constant
    if model.kind == "paper":
        predicted = _paper_command(problem, inputs, states)
        ground = np.concatenate([[0.0], problem.ground_motion.acceleration])
        predicted_x = states[1:, :n]
        predicted_a = states[1:, 2 * n :] / dt**2
        reference_x, reference_a = reference[:, :n], reference[:, 2 * n :] / dt**2
        nrms_predicted = floor_errors(reference_x, predicted_x, reference_a, predicted_a)
    else:
        outputs = states @ model.output_matrix.T + inputs[:, None] * model.feedthrough[:, 0][None, :]
        predicted = {name: outputs[:, model.output_names.index(name)] for name in ("x_sa", *LIMIT_OUTPUTS, "command")}
        ground = problem.ground_motion.acceleration
        rows_x = [model.output_names.index(f"x{i + 1}") for i in range(n)]
        rows_a = [model.output_names.index(f"a{i + 1}") for i in range(n)]
        nrms_predicted = floor_errors(
            reference[1:, :n], outputs[1:, rows_x], reference[1:, 2 * n :], outputs[1:, rows_a]
        )
    command = predicted.pop("command")
    times = np.arange(command.size) * dt
    say("verifying: playing the command through the continuous coupled model...")
    verify_start = time.perf_counter()
    verification = verify_command(
        problem.building,
        problem.shaker,
        command,
        dt,
        shaker_floor=problem.shaker_floor,
        fine_factor=problem.design.fine_factor,
        post_roll=problem.design.post_roll,
        pade_order=problem.design.pade_order,
    )
    base_states, base_a = base_response(problem, ground)
    base_x = base_states[:, :n]
    verify_time = time.perf_counter() - verify_start
    nrms = floor_errors(base_x[1:], verification.displacement[1:], base_a[1:], verification.acceleration[1:])
    active = _active_intervals(design_qp, predicted, times) if design_qp.design_limits else ()
    if not _accurate(residuals):
        status = DesignStatus.INACCURATE
        message = (
            f"{result.solver} reported an optimum but its residuals are too large (primal {residuals['primal']:.2g},"
            f" stationarity {residuals.get('stationarity', float('nan')):.2g}); not passed off as solved"
        )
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
        residuals=residuals,
        verification=verification,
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
