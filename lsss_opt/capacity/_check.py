"""Capacity check: can this shaker reproduce this record on this building, up
to what scale, and which limit stops it?"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._signals import nest_per_shaker
from ..design import ActiveInterval, CommandDesign, DesignStatus, Verification, design_command, replay_nrms
from ..errors import InputError
from ..limits import capacities, limit_key
from ..problem import Problem
from ..scorecard import score_problem
from ..solvers import check_solver
from ._demand import MethodDemand, _play, paper_method_demands
from ._search import largest_scale
from ._summary import shaker_demand_lines, summary_lines
from ._types import CapacityReport, CheckedCommand, CurvePoint

__all__ = ["capacity_json", "check_capacity"]

#: Relative width the bracket of the largest reproducible scale is shrunk to (:mod:`._search`).
BISECTION_TOLERANCE = 0.01
#: A given command counts as on a limit from this fraction of the capacity.
ON_LIMIT_FRACTION = 0.999
#: Label of the constrained design in tables and figures.
DESIGN_LABEL = "constrained design (QP, verified)"


def _on_limit(verification: Verification) -> tuple[ActiveInterval, ...]:
    traces = verification.traces
    intervals = []
    for key, trace in traces.items():
        for side, sign in (("upper", 1.0), ("lower", -1.0)):
            on = sign * trace >= ON_LIMIT_FRACTION * verification.limits[key]
            edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
            for first, past in zip(edges[::2], edges[1::2], strict=True):
                times = verification.time
                intervals.append(ActiveInterval(key, float(times[first]), float(times[past - 1]), side))
    return tuple(sorted(intervals, key=lambda interval: interval.start))


def _rounded(scale: float) -> float:
    # 0.3 and 0.30000000000000004 are one design.
    return float(f"{scale:.12g}")


def _scale_below(scale: float) -> float:
    """The largest 4-significant-digit scale at or below ``scale`` [-] (the free scale as a person reads it)."""
    step = 10.0 ** (np.floor(np.log10(scale)) - 3)
    return _rounded(np.floor(scale / step * (1 + 1e-12)) * step)


def _nrms_max(design: CommandDesign) -> float | None:
    values = [value for key, value in design.nrms.items() if key.startswith("x")]
    return max(values) if values and design.verified else None


def _design_point(scale: float, design: CommandDesign, margin: float) -> CurvePoint:
    binding = tuple(k for k, v in design.utilization.items() if v >= 1 - margin - 1e-3) if design.verified else ()
    return CurvePoint(
        scale,
        _nrms_max(design),
        design.status.value,
        binding,
        dict(design.peaks),
        dict(design.peak_times),
        dict(design.utilization),
    )


def _scaled_point(
    scale: float, reference: float, verification: Verification, nrms_max: float, margin: float
) -> CurvePoint:
    """A command's point at another scale: the coupled model is linear, so the command scaled with the record
    scales every peak; the NRMS is unchanged."""
    factor = scale / reference
    utilization = {key: value * factor for key, value in verification.utilization.items()}
    # Held to the design limit, capacity x (1 - margin), as the constrained design's curve is.
    fits = all(value <= (1 - margin) * (1 + 1e-6) for value in utilization.values())
    return CurvePoint(
        scale,
        nrms_max,
        (DesignStatus.VERIFIED if fits else DesignStatus.LIMITS_EXCEEDED).value,
        (max(utilization, key=utilization.get),),
        {key: value * factor for key, value in verification.peaks.items()},
        dict(verification.peak_times),
        utilization,
        source="command scaled",
    )


def _checked_inputs(
    problem: Problem, command: Sequence[float] | None, scales: Sequence[float] | None, nrms_threshold: float
) -> tuple[NDArray | None, list[float] | None]:
    """The threshold, the scales and a given command checked before any work: the command's samples [m]
    (None without one) and the scales as floats [-]; a yielding building refused (its linear designs would
    be another building's)."""
    if getattr(problem, "hysteresis", None) is not None:
        raise InputError(
            "building.hysteresis",
            "given: check_capacity checks linear buildings; for hysteretic stories use"
            " lsss_opt.design.nonlinear.nonlinear_capacity (lsss-opt check takes it)",
        )
    if not (np.isfinite(nrms_threshold) and nrms_threshold > 0):
        raise InputError("--threshold", f"got {nrms_threshold:g}; expected a positive NRMS")
    if scales is not None:
        scales = [float(s) for s in scales]
        if not scales or any(not (np.isfinite(s) and s > 0) for s in scales):
            raise InputError("--scales", f"got {', '.join(f'{s:g}' for s in scales)}; expected positive scales")
    samples = None
    if command is not None:
        samples = np.asarray(command, dtype=float)
        expected = problem.ground_motion.n_samples
        shape = (expected,) if problem.n_shakers == 1 else (expected, problem.n_shakers)
        if samples.shape != shape or not np.all(np.isfinite(samples)):
            raise InputError(
                "command",
                f"got {samples.shape[0] if samples.ndim else 0} samples of {samples.shape[1:] or 1} command(s);"
                f" expected {expected} finite samples of {problem.n_shakers} command(s) at the design steps [m]",
            )
    return samples, scales


def check_capacity(
    problem: Problem,
    *,
    command: Sequence[float] | None = None,
    command_label: str = "given command",
    scales: Sequence[float] | None = None,
    nrms_threshold: float = 0.15,
    solver: str | None = None,
    progress: Callable[[str], None] | None = None,
    scale_hint: float | None = None,
) -> CapacityReport:
    """Check what the shaker can reproduce of the problem's record.

    Parameters
    ----------
    problem
        The problem; its scale is the starting point.
    command
        A command to check instead of designing one [m], at the design samples
        (k = 0..N, one design step apart): (N+1,), or (N+1, k) for a problem with
        k shakers (a column a shaker). Every part of the report is then about
        it; nothing is designed but the unconstrained optimum, the reference of
        the fidelity table.
    command_label
        How the report names the given command (e.g. its file).
    scales
        Record scales for the capacity curve [-], designed at those scales only (the
        largest reproducible scale is then the largest of them that passes). Default:
        the scales a bracketing search of the fidelity-vs-scale curve designs
        (:mod:`._search`, to 1 %), and the unconstrained optimum scaled below the free
        scale (a given command: 10 scales up to twice the scale at which it fits every
        design limit).
    nrms_threshold
        Largest acceptable per-floor displacement NRMS [-], > 0.
    solver
        QP solver for the designs; None (default) for the designer's chain (:data:`lsss_opt.design.DEFAULT_CHAIN`:
        hpipm where installed, then clarabel, ...).
    progress
        Called with a line of text at each stage.
    scale_hint
        A guess of the largest reproducible scale [-] (another placement's, :func:`compare_placements`): the
        search tries just below and above it first. The answer is the search's either way (to 1 %).
    """
    samples, scales = _checked_inputs(problem, command, scales, nrms_threshold)
    if solver is not None:
        check_solver(solver)
    say = progress or (lambda _line: None)
    say("demand of the paper's least-squares and transfer-function commands...")
    # the paper's methods are planar (a roof DOF, one component): a plan problem is checked by its designs
    methods = {} if hasattr(problem.building, "n_stories") else paper_method_demands(problem)
    say("unconstrained optimum (the fidelity reference)...")
    unconstrained = design_command(problem, solver="scipy", enforce_limits=False)
    unconstrained_max = max(v for k, v in unconstrained.nrms.items() if k.startswith("x"))
    if samples is not None:
        say(f"playing the {command_label} through the coupled model...")
        demand = _play(problem, "given", samples, (command_label,), linear=True)
        methods["given"] = demand
        # against the record's base-excited response, as a design's NRMS is (the command has N + 1 samples)
        nrms, reference_x, reference_a = replay_nrms(problem, demand.verification, problem.ground_motion.acceleration)
        checked = CheckedCommand(
            command_label,
            True,
            demand.verification.time,
            samples,
            demand.verification,
            nrms,
            _on_limit(demand.verification),
            reference_x,
            reference_a,
            demand.max_scale,
            _given_scorecard(problem, demand, reference_x, reference_a),
        )
        design = None
        curve, best = _given_curve(problem, demand, checked.nrms_max, scales, nrms_threshold)
    else:
        say("constrained design at the problem's scale...")
        design = design_command(problem, solver=solver)
        if design.verification is not None:
            methods["qp"] = MethodDemand(
                "qp",
                design.command,
                design.verification,
                max(design.utilization, key=design.utilization.get),
                None,
                ("constrained design (the QP)",),
            )
        checked = _design_checked(design)
        free = _free_scale(problem, unconstrained)
        curve, best = _design_curve(
            problem, design, unconstrained_max, scales, nrms_threshold, solver, say, free=free, hint=scale_hint
        )
    limits = _limits(problem)
    stopped_by, summary = summary_lines(
        problem, methods, checked, design, unconstrained_max, best, nrms_threshold, curve
    )
    summary = (*summary, *shaker_demand_lines(problem, checked))
    for line in summary:
        say(line)
    return CapacityReport(
        problem=problem,
        limits=limits,
        methods=methods,
        checked=checked,
        design=design,
        unconstrained_nrms=unconstrained.nrms,
        command_nrms=checked.nrms,
        capacity_curve=curve,
        max_reproducible_scale=best,
        nrms_threshold=nrms_threshold,
        stopped_by=stopped_by,
        summary=summary,
    )


def _design_checked(design: CommandDesign) -> CheckedCommand:
    """The problem's own constrained design, as the command the report is about."""
    return CheckedCommand(
        DESIGN_LABEL,
        False,
        design.time,
        design.command,
        design.verification,  # type: ignore[arg-type]  # None only when not verified
        design.nrms,
        design.active,
        design.reference_displacement,
        design.reference_acceleration,
        scorecard=design.scorecard,
    )


def _given_scorecard(problem: Problem, demand: MethodDemand, reference_x: np.ndarray, reference_a: np.ndarray):
    """The scorecard of a given command's verified responses against the base-excited target."""
    return score_problem(
        problem,
        target_displacement=reference_x,
        target_acceleration=reference_a,
        ground_acceleration=problem.ground_motion.acceleration,
        displacement=demand.verification.displacement,
        acceleration=demand.verification.acceleration,
    )


def _limits(problem: Problem) -> dict[str, float]:
    """Capacities by report key: ``stroke_m``, ... (one shaker), ``shaker1.stroke_m``, ... (several), then
    the building's (``story1.drift_ratio``, ...) where ``[limits]`` sets them (:mod:`lsss_opt.limits`)."""
    values = capacities(problem.shakers, problem.limits, problem.building.n_floors)
    return {limit_key(name): value for name, value in values.items()}


def _free_scale(problem: Problem, unconstrained: CommandDesign) -> tuple[float, CommandDesign] | None:
    """The largest scale [-] at which the unconstrained optimum, scaled with the record, reaches no design
    limit (capacity x (1 - margin), on the verification's fine grid) and no plausible plant's first-order
    peak exceeds a capacity: below it the constrained design is that optimum (the coupled model is linear, every
    peak and projection scales with the record, the NRMS does not), so the capacity curve needs no design there.

    None where that does not hold: a robust design (its objective is another), a command rate limit (not in
    the unconstrained optimum's peaks), or no verification of the optimum. 0.1 % below the bound, so that a
    design the QP's tolerance would put on a limit is designed."""
    settings = problem.design
    if settings.uncertainty is not None or settings.command_rate_limit is not None:
        return None
    verification = unconstrained.verification
    if verification is None or not verification.utilization:
        return None
    from ..design import plausible_sensitivity

    keep = 1.0 - settings.margin
    ratios = [keep / value for value in verification.utilization.values() if value > 0]
    if settings.plausible_margin:
        projected = plausible_sensitivity(problem, unconstrained).projected.values()
        if not all(np.isfinite(value) for value in projected):
            return None
        ratios += [1.0 / value for value in projected if value > 0]
    if not ratios:
        return None
    return problem.scale * min(ratios) * (1.0 - 1e-3), unconstrained


def _free_point(
    scale: float, reference: float, unconstrained: CommandDesign, nrms_max: float, margin: float
) -> CurvePoint:
    """The capacity curve at a scale where no limit is reached: the unconstrained optimum scaled, on no limit."""
    assert unconstrained.verification is not None
    point = _scaled_point(scale, reference, unconstrained.verification, nrms_max, margin)
    return dataclasses.replace(point, binding=(), source="unconstrained optimum scaled")


def _given_curve(
    problem: Problem, demand: MethodDemand, nrms_max: float, scales: Sequence[float] | None, threshold: float
) -> tuple[tuple[CurvePoint, ...], float | None]:
    fits = demand.max_scale or problem.scale
    grid = set(scales) if scales is not None else {_rounded(s) for s in np.linspace(0.2 * fits, 2 * fits, 10)}
    grid |= {_rounded(problem.scale), _rounded(fits)}
    margin = problem.design.margin
    curve = tuple(_scaled_point(s, problem.scale, demand.verification, nrms_max, margin) for s in sorted(grid))
    return curve, (fits if nrms_max <= threshold else None)


def _design_curve(
    problem: Problem,
    design: CommandDesign,
    unconstrained_max: float,
    scales: Sequence[float] | None,
    threshold: float,
    solver: str | None,
    say: Callable[[str], None],
    *,
    free: tuple[float, CommandDesign] | None = None,
    hint: float | None = None,
) -> tuple[tuple[CurvePoint, ...], float | None]:
    margin = problem.design.margin
    cache: dict[float, CurvePoint] = {_rounded(problem.scale): _design_point(_rounded(problem.scale), design, margin)}
    # Each design of the curve starts from the last one's point where the backend takes a warm start, with
    # the inter-sample points of the designed scale nearest to it constrained from its first round (its
    # command peaks near there again: a refinement round saved, the design the same to 1e-5 of its peak).
    warm = [design.solution]
    seeds: dict[float, tuple[tuple[str, int, float], ...]] = {_rounded(problem.scale): design.intersample_points}

    def point(scale: float) -> CurvePoint:
        scale = _rounded(scale)
        if scale not in cache and free is not None and scale <= free[0]:
            cache[scale] = _free_point(scale, problem.scale, free[1], unconstrained_max, margin)
            say(f"  scale {scale:.4g}: below {free[0]:.4g}, no limit reached: the unconstrained optimum scaled")
        if scale not in cache:
            nearest = min(seeds, key=lambda known: abs(np.log(known / scale)))
            result = design_command(
                problem.at_scale(scale), solver=solver, warm_start=warm[0], intersample_seed=seeds[nearest]
            )
            warm[0] = result.solution or warm[0]
            if result.verified:
                seeds[scale] = result.intersample_points
            cache[scale] = _design_point(scale, result, margin)
            shown = "none" if cache[scale].nrms_max is None else f"{cache[scale].nrms_max:.3f}"
            say(f"  scale {scale:.4g}: {result.status.value}, largest displacement NRMS {shown}")
        return cache[scale]

    best: float | None = None
    if unconstrained_max > threshold:
        say(f"the unconstrained optimum already misses the threshold ({unconstrained_max:.3f} > {threshold})")
        for scale in scales or [problem.scale]:
            point(scale)
    elif scales is not None:
        say("capacity curve at the scales asked...")
        grid = sorted(_rounded(s) for s in scales)
        passing = [s for s in grid if point(s).reproducible(threshold)]
        best = max(passing) if passing else None
    else:
        say("capacity curve: bracketing the largest reproducible scale...")

        def nrms_at(scale: float) -> float | None:
            found = point(scale)
            return found.nrms_max if found.status == DesignStatus.VERIFIED.value else None

        known = {scale: (p.nrms_max if p.status == DesignStatus.VERIFIED.value else None) for scale, p in cache.items()}
        if free is not None:
            # The search's lower end where nothing else passes: 1 % below the free scale, clear of every limit.
            below = _scale_below(0.99 * free[0])
            known[below] = nrms_at(below)
        best = largest_scale(
            nrms_at, known, threshold=threshold, flat=unconstrained_max, tolerance=BISECTION_TOLERANCE, hint=hint
        )
        if free is not None:
            # The curve's left part at no cost: the optimum scaled, at a tenth of the searched range's steps.
            for scale in np.linspace(max(known) / 10, max(known), 10):
                if _rounded(scale) <= free[0]:
                    point(scale)
    if scales is not None:
        # The problem's own scale was designed first; on a user's grid it is shown only if asked for.
        asked = {_rounded(s) for s in scales}
        keep = {scale: p for scale, p in cache.items() if scale in asked or scale != _rounded(problem.scale)}
    else:
        keep = cache
    return tuple(sorted(keep.values(), key=lambda p: p.scale)), best


def capacity_json(report: CapacityReport) -> dict[str, Any]:
    """``capacity.json`` as plain JSON types."""

    def method(demand: MethodDemand) -> dict[str, Any]:
        verification = demand.verification
        return {
            "peaks": nest_per_shaker(verification.peaks),
            "utilization": nest_per_shaker(verification.utilization),
            "peak_times_s": nest_per_shaker(verification.peak_times),
            "binding": demand.binding,
            **({"max_scale": demand.max_scale} if demand.max_scale is not None else {}),
            "notes": list(demand.notes),
        }

    checked = report.checked
    return {
        "problem": report.problem.title,
        "scale": report.problem.scale,
        "shakers": [
            {"name": shaker.name, "floor": floor}
            for shaker, floor in zip(report.problem.shakers, report.problem.shaker_floors, strict=True)
        ],
        "limits": nest_per_shaker(report.limits),
        "checked_command": checked.label,
        "given_command": checked.given,
        "methods": {name: method(demand) for name, demand in report.methods.items()},
        "active_limits": [
            {"limit": a.limit, "start_s": a.start, "end_s": a.end, "side": a.side} for a in checked.active
        ],
        "command_nrms": report.command_nrms,
        "scorecard": None if checked.scorecard is None else checked.scorecard.to_dict(),
        "unconstrained_nrms": report.unconstrained_nrms,
        "capacity_curve": [
            {
                "scale": p.scale,
                "nrms_max": p.nrms_max,
                "status": p.status,
                "binding": list(p.binding),
                "peaks": nest_per_shaker(p.peaks),
                "peak_times_s": nest_per_shaker(p.peak_times),
                "utilization": nest_per_shaker(p.utilization),
                "source": p.source,
            }
            for p in report.capacity_curve
        ],
        "max_reproducible_scale": report.max_reproducible_scale,
        "stopped_by": report.stopped_by,
        "nrms_threshold": report.nrms_threshold,
        "summary": list(report.summary),
    }
