"""The command designer: one front door, :func:`design_command`.

It estimates the QP's memory (refusing a problem that will not fit), builds the
design model and the scaled sparse QP at unit record amplitude, solves it with
the first backend of the chain that confirms an optimum (:mod:`._solve`), adds
inter-sample limit constraints where the solution exceeds a design limit between
samples by more than a tenth of the margin and solves again, then plays the
command through the continuous coupled model (:mod:`.verify`) and returns it
as ``verified`` only if a solver reported an optimum, our own optimality
residuals confirm it, and every verified peak is within its limit. Those steps
are the design pipeline's (:mod:`._pipeline`), which the robust design and the
iteration take too.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..errors import InputError
from ..model import DesignModel, build_design_model, reference_outputs
from ..problem import Problem
from ..solvers import WarmStart
from ._finish import finish as _finish
from ._pipeline import NO_REFINEMENT, Intersample, Scaling, built_line, intersample_tolerance, solve_and_refine
from ._qp import auto_segment, build_qp, build_tracked_outputs, estimate_memory
from ._result import CommandDesign
from ._setup import (
    MEMORY_SHARE,
    available_memory,
    post_roll_steps,
    reference_base_shear,
    shaker_capacities,
    utilization_estimate,
)
from ._solve import (
    DEFAULT_CHAIN,
    FAST_SETTINGS,
    RESCUE_SETTINGS,
    Chain,
    attempts,
    installed_chain,  # noqa: F401 - the CLI's checks before any work import these from here
    polish_round,
    settings_backend,  # noqa: F401
    solver_chain,
)
from .verify import limit_key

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
    intersample_seed: Sequence[tuple[str, int, float]] | None = None,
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

    A verified command is within limits on the model. Its sensitivity table
    (``.sensitivity``, :mod:`._sensitivity`) replays it with a valve delay, the moving
    mass, bulk modulus, stiffness, flow gain and damping changed one at a time; where its
    first-order worst case over that box exceeds a capacity, the design is made again
    (at most twice) with that limit's design limit lowered (``design.plausible_margin``,
    default true), and the message says what the last table finds.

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
        (:mod:`.robust`). None (the default) takes the problem's own table, if any.
        Ignored with ``enforce_limits=False`` (the nominal unconstrained optimum).
    intersample_seed
        Inter-sample points ``(limited output, step k, fraction)`` constrained from the first round, e.g.
        ``previous.intersample_points`` of a design of the same problem at a neighbouring record scale (a
        capacity curve): the command peaks near there again and a refinement round (a whole solve) is
        saved. A point constrained that the design does not need is inactive and changes nothing; one the
        design would have left within its inter-sample tolerance holds it there exactly. Nominal designs
        only (a robust design ignores it).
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
        An unknown solver or setting, a problem
        whose QP would not fit in memory (naming ``design.time_step``, with the
        estimate and the step that would fit), or a problem with hysteretic stories
        (:func:`lsss_opt.design.nonlinear.design_nonlinear` designs those), before any work.
    """
    from ._sensitivity import with_sensitivity

    if getattr(problem, "hysteresis", None) is not None:
        # A linear design of a yielding building would be verified on the elastic model only: a claim
        # about another building. The SCP design starts from this one on the problem without its hysteresis.
        raise InputError(
            "building.hysteresis",
            "given: design_command designs on a linear building; for hysteretic stories use"
            " lsss_opt.design.nonlinear.design_nonlinear (lsss-opt design takes it), or design the elastic"
            " building with dataclasses.replace(problem, hysteresis=None)",
        )

    robust = _uncertainty_of(problem, uncertainty) if enforce_limits else None
    if robust is not None:
        from .robust import design_robust

        design = design_robust(problem, robust, solver=solver, progress=progress, **settings)
        return with_sensitivity(problem, design, say=progress or (lambda _line: None))
    chain_names = solver_chain(solver, settings)
    say = progress or (lambda _line: None)
    seed = list(intersample_seed) if intersample_seed and enforce_limits else None
    design, points = _design_once(problem, chain_names, settings, enforce_limits, warm_start, say, seed=seed)
    if not enforce_limits:
        return design

    def redesign(fractions: dict[str, float]) -> CommandDesign:
        # Seeded with the inter-sample points the design before needed: the command peaks there again,
        # and a refinement round (a whole solve) is saved.
        again, more = _design_once(
            problem, chain_names, settings, True, design.solution, say, fractions=fractions, seed=points
        )
        known = set(points)
        points.extend(point for point in more if point not in known)
        return again

    guard = redesign if problem.design.plausible_margin else None
    final = with_sensitivity(problem, design, guard, say)
    return dataclasses.replace(final, intersample_points=tuple(points))


def _design_once(
    problem: Problem,
    chain_names: list[str],
    settings: dict[str, Any],
    enforce_limits: bool,
    warm_start: WarmStart | None,
    say: Callable[[str], None],
    *,
    fractions: dict[str, float] | None = None,
    seed: list[tuple[str, int, float]] | None = None,
) -> tuple[CommandDesign, list[tuple[str, int, float]]]:
    """One nominal design (:func:`design_command`'s steps) and the inter-sample points it constrained;
    ``fractions`` sets a limit's design limit to that fraction of its capacity [-] (keys as
    ``utilization``) instead of ``1 - margin``, ``seed`` constrains those inter-sample points from the start."""
    start = time.perf_counter()
    model = build_design_model(problem)
    post_steps = post_roll_steps(problem, model, enforce_limits)
    memory = _check_memory(problem, model, post_steps)
    reference = reference_outputs(problem)
    scaling = Scaling.of(problem, model.kind, reference)
    unit, reference = scaling.apply(problem, reference)
    if model.kind == "paper" and scaling.amplitude != 1.0:
        model = build_design_model(unit)  # its state scales come from the record
    tracked = build_tracked_outputs(unit, model, reference)
    capacities = None if model.kind == "paper" or not enforce_limits else shaker_capacities(problem)
    rate = problem.design.command_rate_limit if enforce_limits else None
    design_qp = build_qp(
        unit,
        model,
        tracked,
        building_response=reference,
        post_steps=post_steps,
        smoothing_scale=None if model.kind == "paper" else scaling.smoothing(problem),
        **_limits(problem, capacities, scaling, rate, fractions),
    )
    build_time = time.perf_counter() - start
    qp = design_qp.program(stages=False)  # for its sizes: the chain writes the stage form where a backend needs it
    say(built_line(f"{model.kind} model QP", qp, design_qp.n_steps, build_time, memory))
    chain = Chain(chain_names, settings)
    if getattr(problem.building, "n_stories", 0):  # a plan building (lsss_opt.plan)
        chain.prefer_rescue("hpipm")
    warm = _fitting(warm_start, qp)
    if seed and capacities is not None:
        design_qp.add_intersample(list(seed))
        warm = None  # the seeded rows change the QP's size
    refine = model.continuous is not None and capacities is not None
    refined = solve_and_refine(
        Intersample(design_qp, fine_factor=problem.design.fine_factor, tolerance=intersample_tolerance(problem))
        if refine
        else NO_REFINEMENT,
        solve_round=lambda number, start_from: chain.solve_round(design_qp, number, start_from, say),
        max_refinements=problem.design.max_refinements,
        say=say,
        polish=(lambda result, number, tries: polish_round(design_qp.program(stages=False), result, number, tries, say))
        if refine
        else None,
        warm_start=warm,
    )
    design = _finish(
        problem,
        model,
        design_qp,
        refined,
        scaling,
        reference,
        build_time,
        say,
        extra={"solver_chain": tuple(chain_names), "memory_estimate": memory},
    )
    return design, list(design_qp.intersample)


def _limits(
    problem: Problem,
    capacities: dict[str, float] | None,
    scaling: Scaling,
    rate: float | None,
    fractions: dict[str, float] | None,
) -> dict[str, Any]:
    """:meth:`Scaling.limits <._pipeline.Scaling.limits>`, each limit in ``fractions`` at that fraction
    of its capacity (the rows' scales unchanged, so only the bounds move)."""
    arguments = scaling.limits(problem, capacities, rate)
    if fractions and arguments["limits"] is not None:
        keep = 1.0 - problem.design.margin
        arguments["limits"] = {
            name: value * fractions.get(limit_key(name), keep) / keep for name, value in arguments["limits"].items()
        }
    return arguments


def _uncertainty_of(problem: Problem, uncertainty: Any) -> Any:
    """The uncertainty set to design for: the argument's (parsed if a mapping), else the problem's."""
    if uncertainty is None:
        return problem.design.uncertainty
    from collections.abc import Mapping

    from ..problem import UncertaintySet, parse_uncertainty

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
