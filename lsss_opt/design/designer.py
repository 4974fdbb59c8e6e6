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

import os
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
from ._result import ActiveInterval, CommandDesign, DesignStatus, SolveTry
from ._solve import (
    DEFAULT_CHAIN,
    FAST_SETTINGS,
    RESCUE_SETTINGS,
    Chain,
    accurate,
    attempts,
    installed_chain,
    polish_inactive,
    residuals,
    settings_backend,
)
from .verify import PEAK_TOLERANCE, limit_key, verify_command

__all__ = ["DEFAULT_CHAIN", "design_command", "estimated_utilization"]

#: A sample counts as on its limit within this fraction of the design limit.
ACTIVE_FRACTION = 1e-3
# The per-backend settings and tries, under the names the tests patch.
_FAST_SETTINGS = FAST_SETTINGS
_RESCUE_SETTINGS = RESCUE_SETTINGS
_attempts = attempts
#: Steps either side of an inter-sample violation constrained with it.
_NEIGHBOURS = 3
#: A round's inter-sample excess over a design limit accepted without another round, as a share of the
#: margin (0.1: 0.2 % of the capacity with the default 2 % margin, still inside it). The paper's example
#: exceeded its stroke limit between samples by 5e-5 of it after the first round, which cost a second
#: interior-point solve as long as the first; constraining every step's mid-point up front (a prediction)
#: also saved the second round at 0.3 of El Centro but made the one round and the build slower.
INTERSAMPLE_SHARE = 0.1
#: Share of the available memory a design may be estimated to take.
MEMORY_SHARE = 0.8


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
    divided by the same factor :math:`a \\le 1` (:func:`_record_amplitude`, an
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
    post_steps = _post_steps(problem, model, enforce_limits)
    memory = _check_memory(problem, model, post_steps)
    reference = reference_outputs(problem)
    shear = _base_shear(problem, reference, model.kind)
    amplitude = _record_amplitude(problem, shear)
    unit = problem.scaled(1.0 / amplitude) if amplitude != 1.0 else problem
    if model.kind == "paper" and amplitude != 1.0:
        model = build_design_model(unit)  # its state scales come from the record
    reference = reference / amplitude
    tracked = build_tracked_outputs(unit, model, reference)
    capacities = None if model.kind == "paper" or not enforce_limits else _capacities(problem)
    rate = problem.design.command_rate_limit if enforce_limits else None
    design_qp = build_qp(
        unit,
        model,
        tracked,
        limits=None if capacities is None else {key: value / amplitude for key, value in capacities.items()},
        building_response=reference,
        limit_scales=None
        if capacities is None
        else {key: value * (1 - problem.design.margin) for key, value in capacities.items()},
        post_steps=post_steps,
        smoothing_scale=None if model.kind == "paper" else _smoothing_scale(problem, shear, amplitude),
        rate_limit=None if rate is None else rate / amplitude,
        rate_scale=None if rate is None else rate * (1 - problem.design.margin),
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
        polished = polish_inactive(design_qp.program(), result, refinements + 1)
        if polished is not None:
            better, entry = polished
            tries.append(entry)
            if better is not None:
                say("  no limit active: polished to the exact equality-constrained optimum")
                result = better
        states, inputs = design_qp.extended(*design_qp.unscale(result.x))
        points = _intersample_violations(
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


def _post_steps(problem: Problem, model: DesignModel, enforce_limits: bool) -> int:
    """Post-roll samples whose limits the QP holds: the verification's, with the coupled model."""
    if model.kind != "coupled" or not enforce_limits:
        return 0
    return int(np.ceil(problem.design.post_roll / problem.design.time_step))  # as verify_command


def _base_shear(problem: Problem, reference: NDArray[np.float64], kind: str) -> NDArray[np.float64]:
    """:math:`V_{ref} = 1^T M (\\ddot x + 1 \\ddot x_g)` [N] of the base-excitation response, one a sample."""
    building = problem.building
    n = building.n_floors
    relative = reference[:, 2 * n :]
    if kind == "paper":  # Newmark states [x; dt v; dt^2 a]
        relative = relative / problem.design.time_step**2
    ground = problem.ground_motion.acceleration[: relative.shape[0]]
    return (relative + ground[:, None]) @ (building.mass @ np.ones(n))


def estimated_utilization(problem: Problem) -> float:
    """A cheap estimate of the unconstrained command's largest utilisation [-]:
    :math:`\\hat u` of :func:`_record_amplitude` (no QP is solved). Proportional to the
    record's scale; the shaker's capacity is reached near 1."""
    model_kind = "paper" if problem.design.objective == "paper" else "coupled"
    return _utilization_estimate(problem, _base_shear(problem, reference_outputs(problem), model_kind))


def _utilization_estimate(problem: Problem, shear: NDArray[np.float64]) -> float:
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


def _record_amplitude(problem: Problem, shear: NDArray[np.float64]) -> float:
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
    estimate = _utilization_estimate(problem, shear)
    if not np.isfinite(estimate) or estimate <= 0.0:
        return 1.0
    return min(estimate, 1.0)


def _smoothing_scale(problem: Problem, shear: NDArray[np.float64], amplitude: float) -> float | None:
    """:math:`a_{ref} = \\mathrm{RMS}(V_{ref}) / m_s` [m/s^2] at unit record amplitude."""
    moving_mass = sum(shaker.moving_mass for shaker in problem.shakers)  # one shaker: its own
    value = float(np.sqrt(np.mean(shear**2))) / moving_mass / amplitude if shear.size else 0.0
    return value if value > 0 and np.isfinite(value) else None


def _available_memory() -> int:
    try:
        with open("/proc/meminfo", encoding="ascii") as stream:
            for line in stream:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 2**62


def _check_memory(problem: Problem, model: DesignModel, post_steps: int) -> int:
    """The design's estimated peak memory [bytes]; an InputError if it will not fit."""
    n_steps = problem.ground_motion.n_samples - (0 if model.kind == "paper" else 1)
    nz = model.system.n_states
    segment = problem.design.segment or auto_segment(nz)
    estimate = estimate_memory(n_steps, nz, segment=segment, post_steps=post_steps)
    budget = MEMORY_SHARE * _available_memory()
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


def _capacities(problem: Problem) -> dict[str, float]:
    """Capacity of each limited output (``stroke``, ``force``, ``flow``; ``stroke1``, ... with several shakers)."""
    capacities = {}
    for index, shaker in enumerate(problem.shakers):
        tag = shaker_suffix(index, problem.n_shakers)
        capacities.update({f"stroke{tag}": shaker.stroke, f"force{tag}": shaker.force, f"flow{tag}": shaker.flow})
    return capacities


def _intersample_violations(
    design_qp: DesignQP,
    states: NDArray[np.float64],
    inputs: NDArray[np.float64],
    fine_factor: int,
    tolerance: float = 1e-7,
) -> list[tuple[str, int, float]]:
    """Inter-sample points to constrain next: every fraction of the steps where
    an output exceeds its design limit between samples, and of the steps where
    it sits on the limit at a sample (a peak there may move between samples
    once constrained), each with its neighbours. Empty when nothing between
    samples exceeds a limit by more than ``tolerance`` (a fraction of it)."""
    points = []
    known = set(design_qp.intersample)
    fractions = [j / fine_factor for j in range(1, fine_factor)]
    any_over = False
    total = states.shape[0] - 1  # N, or N + P with the post-roll (see DesignQP.extended)
    for name in design_qp.model.limit_outputs:
        limit = design_qp.design_limits[name]
        over = np.zeros(total, dtype=bool)
        for fraction in fractions:
            values = np.abs(design_qp.intersample_outputs(states, inputs, name, fraction))
            over |= values > limit * (1 + 1e-7)
            any_over |= bool(np.any(values > limit * (1 + tolerance)))
        row, d = design_qp.model.rows(name)
        at_samples = np.abs(states @ row + (d[0] * inputs if inputs.ndim == 1 else inputs @ d))
        # Step k's interval ends at sample k; a sample on the limit touches the intervals either side.
        on_limit = at_samples[1:] >= limit * (1 - ACTIVE_FRACTION)
        steps = set()
        for step in np.flatnonzero(over | on_limit) + 1:
            steps.update(range(max(1, step - _NEIGHBOURS), min(total, step + _NEIGHBOURS) + 1))
        for step in sorted(steps):
            for fraction in fractions:
                point = (name, step, fraction)
                if point not in known:
                    points.append(point)
    return points if any_over else []


def _active_intervals(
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
    capacities = {limit_key(name): value for name, value in _capacities(problem).items()}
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
    active = _active_intervals(design_qp, predicted, times, amplitude) if design_qp.design_limits else ()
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
