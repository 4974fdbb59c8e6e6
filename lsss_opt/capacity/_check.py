"""Capacity check: can this shaker reproduce this record on this building, up
to what scale, and which limit stops it?"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..design import CommandDesign, DesignStatus, design_command
from ..design._models import base_response
from ..errors import InputError
from ..metrics import floor_errors
from ..problem import Problem
from ..solvers import check_solver
from ._demand import MethodDemand, _play, paper_method_demands

__all__ = ["CapacityReport", "CurvePoint", "check_capacity"]

#: Relative width the largest reproducible scale is bisected to.
BISECTION_TOLERANCE = 0.01
#: Doublings of the scale tried when looking for where fidelity passes the threshold.
MAX_DOUBLINGS = 8


@dataclass(frozen=True)
class CurvePoint:
    """One constrained design on the capacity curve.

    Attributes
    ----------
    scale : float
        Record scale [-].
    nrms_max : float or None
        Largest per-floor displacement NRMS (Eq. 28) of the verified command [-];
        None when no verified command was made.
    status : str
        The design's status.
    """

    scale: float
    nrms_max: float | None
    status: str

    def reproducible(self, threshold: float) -> bool:
        """Verified and within the fidelity threshold."""
        return self.status == DesignStatus.VERIFIED.value and self.nrms_max is not None and self.nrms_max <= threshold


@dataclass(frozen=True)
class CapacityReport:
    """Everything the capacity check found.

    Attributes
    ----------
    problem : Problem
        What was checked.
    limits : dict
        ``stroke_m`` [m], ``force_n`` [N], ``flow_m3_s`` [m^3/s].
    methods : dict of MethodDemand
        ``least_squares``, ``least_squares_csi``, ``tfm``, ``tfm_csi`` and ``qp``.
    design : CommandDesign
        The constrained design at the problem's scale (or the given command's check).
    unconstrained_nrms : dict
        Normalised RMS errors of the unconstrained optimum of the same objective.
    command_nrms : dict
        Normalised RMS errors of the checked command: the constrained design's,
        or those of the given command played through the coupled model.
    capacity_curve : tuple of CurvePoint
        Constrained designs over a grid of scales, then the bisection's.
    max_reproducible_scale : float or None
        Largest scale whose verified command keeps every floor's displacement
        NRMS at or below the threshold, to 1 %; None when none does.
    nrms_threshold : float
        The threshold [-].
    summary : tuple of str
        The answers in sentences, first the three questions.
    """

    problem: Problem
    limits: dict[str, float]
    methods: dict[str, MethodDemand]
    design: CommandDesign
    unconstrained_nrms: dict[str, float]
    command_nrms: dict[str, float]
    capacity_curve: tuple[CurvePoint, ...]
    max_reproducible_scale: float | None
    nrms_threshold: float
    summary: tuple[str, ...]


def _command_nrms(problem: Problem, demand: MethodDemand) -> dict[str, float]:
    states, acceleration = base_response(problem, problem.ground_motion.acceleration)
    n = problem.building.n_floors
    steps = min(states.shape[0], demand.verification.displacement.shape[0])
    return floor_errors(
        states[1:steps, :n],
        demand.verification.displacement[1:steps],
        acceleration[1:steps],
        demand.verification.acceleration[1:steps],
    )


def _rounded(scale: float) -> float:
    # 0.3 and 0.30000000000000004 are one design.
    return float(f"{scale:.12g}")


def _nrms_max(design: CommandDesign) -> float | None:
    values = [value for key, value in design.nrms.items() if key.startswith("x")]
    return max(values) if values and design.verified else None


def check_capacity(
    problem: Problem,
    *,
    command: Sequence[float] | None = None,
    scales: Sequence[float] | None = None,
    nrms_threshold: float = 0.15,
    solver: str = "clarabel",
    progress: Callable[[str], None] | None = None,
) -> CapacityReport:
    """Check what the shaker can reproduce of the problem's record.

    Parameters
    ----------
    problem
        The problem; its scale is the starting point.
    command
        A command to check instead of designing one [m], at the design samples.
    scales
        Record scales for the capacity curve [-]; default: 10 scales up to where
        the constrained design's fidelity passes ``nrms_threshold``.
    nrms_threshold
        Largest acceptable per-floor displacement NRMS [-], > 0.
    solver
        QP solver for the designs.
    progress
        Called with a line of text at each stage.
    """
    if not (np.isfinite(nrms_threshold) and nrms_threshold > 0):
        raise InputError("--threshold", f"got {nrms_threshold!r}; expected a positive NRMS")
    if scales is not None:
        scales = [float(s) for s in scales]
        if not scales or any(not (np.isfinite(s) and s > 0) for s in scales):
            raise InputError("--scales", f"got {scales!r}; expected positive scales")
    check_solver(solver)
    say = progress or (lambda _line: None)
    say("demand of the paper's least-squares and transfer-function commands...")
    methods = paper_method_demands(problem)
    say("constrained design at the problem's scale...")
    design = design_command(problem, solver=solver)
    command_nrms = design.nrms
    if command is not None:
        samples = np.asarray(command, dtype=float)
        methods["qp"] = _play(problem, "qp", samples, ("the given command",), linear=False)
        command_nrms = _command_nrms(problem, methods["qp"])
    elif design.verification is not None:
        methods["qp"] = MethodDemand(
            "qp",
            design.command,
            design.verification,
            max(design.utilization, key=design.utilization.get),
            None,
            ("constrained design (the QP)",),
        )
    unconstrained = design_command(problem, solver="scipy", enforce_limits=False)
    cache: dict[float, CurvePoint] = {}
    # Each design of the curve starts from the last one's point where the backend takes a warm start.
    warm = [design.solution]

    def point(scale: float) -> CurvePoint:
        scale = _rounded(scale)
        if scale not in cache:
            result = design_command(problem.at_scale(scale), solver=solver, warm_start=warm[0])
            warm[0] = result.solution or warm[0]
            cache[scale] = CurvePoint(scale, _nrms_max(result), result.status.value)
            shown = "none" if cache[scale].nrms_max is None else f"{cache[scale].nrms_max:.3f}"
            say(f"  scale {scale:.4g}: {result.status.value}, largest displacement NRMS {shown}")
        return cache[scale]

    unconstrained_max = max(v for k, v in unconstrained.nrms.items() if k.startswith("x"))
    best: float | None = None
    if unconstrained_max > nrms_threshold:
        say(f"the unconstrained optimum already misses the threshold ({unconstrained_max:.3f} > {nrms_threshold})")
        grid = scales or [problem.scale]
        for scale in grid:
            point(scale)
    else:
        say("capacity curve...")
        if scales is None:
            top = problem.scale
            for _ in range(MAX_DOUBLINGS):
                if not point(top).reproducible(nrms_threshold):
                    break
                top *= 2.0
            grid = [_rounded(s) for s in np.linspace(top / 10, top, 10)]
        else:
            grid = sorted(_rounded(s) for s in scales)
        for scale in grid:
            point(scale)
        passing = [s for s in grid if point(s).reproducible(nrms_threshold)]
        failing = [s for s in grid if not point(s).reproducible(nrms_threshold) and (not passing or s > max(passing))]
        if passing:
            low = max(passing)
            high = min(failing) if failing else None
            if high is not None:
                while (high - low) > BISECTION_TOLERANCE * low:
                    middle = _rounded(0.5 * (low + high))
                    if point(middle).reproducible(nrms_threshold):
                        low = middle
                    else:
                        high = middle
            best = low
    curve = tuple(sorted(cache.values(), key=lambda p: p.scale))
    limits = {"stroke_m": problem.shaker.stroke, "force_n": problem.shaker.force, "flow_m3_s": problem.shaker.flow}
    summary = _summary(problem, methods, design, unconstrained_max, best, nrms_threshold, curve)
    for line in summary:
        say(line)
    return CapacityReport(
        problem=problem,
        limits=limits,
        methods=methods,
        design=design,
        unconstrained_nrms=unconstrained.nrms,
        command_nrms=command_nrms,
        capacity_curve=curve,
        max_reproducible_scale=best,
        nrms_threshold=nrms_threshold,
        summary=summary,
    )


_LIMIT_WORDS = {"stroke_m": "stroke", "force_n": "force", "flow_m3_s": "oil flow"}


def _summary(
    problem: Problem,
    methods: dict[str, MethodDemand],
    design: CommandDesign,
    unconstrained_max: float,
    best: float | None,
    threshold: float,
    curve: tuple[CurvePoint, ...],
) -> tuple[str, ...]:
    lines = []
    least = methods["least_squares"]
    use = least.verification.utilization[least.binding]
    verdict = "exceeds" if use > 1 else "fits"
    lines.append(
        f"The paper's least-squares command {verdict} the shaker's {_LIMIT_WORDS[least.binding]} limit at scale"
        f" {problem.scale:g} ({use:.2f} of capacity); it fits every limit up to scale {least.max_scale:.4g}."
    )
    if design.verified:
        binding = [k for k, v in design.utilization.items() if v >= 1 - problem.design.margin - 1e-3]
        stops = ", ".join(_LIMIT_WORDS[k] for k in binding) or "no limit"
        nrms = _nrms_max(design)
        lines.append(
            f"The constrained design plays scale {problem.scale:g} within every limit (largest displacement NRMS"
            f" {nrms:.3f}, unconstrained optimum {unconstrained_max:.3f}); binding: {stops}."
        )
    else:
        lines.append(f"No verified constrained command at scale {problem.scale:g}: {design.message}.")
    if unconstrained_max > threshold:
        lines.append(
            f"Even the unconstrained optimum misses the fidelity threshold ({unconstrained_max:.3f} > {threshold}):"
            " no scale is reproducible with this objective."
        )
    elif best is None:
        lines.append(f"Nothing fits: no scale tried gives a verified command with displacement NRMS <= {threshold}.")
    else:
        tried = max(p.scale for p in curve)
        capped = " (the largest tried; it may go further)" if best >= tried else ""
        lines.append(
            f"Largest reproducible scale (displacement NRMS <= {threshold}): {best:.4g}{capped},"
            f" {best / least.max_scale:.1f}x the least-squares command's {least.max_scale:.4g}."
        )
    return tuple(lines)


def capacity_json(report: CapacityReport) -> dict[str, Any]:
    """``capacity.json`` as plain JSON types."""

    def method(demand: MethodDemand) -> dict[str, Any]:
        verification = demand.verification
        return {
            "peaks": verification.peaks,
            "utilization": verification.utilization,
            "peak_times_s": verification.peak_times,
            "binding": demand.binding,
            **({"max_scale": demand.max_scale} if demand.max_scale is not None else {}),
            "notes": list(demand.notes),
        }

    return {
        "problem": report.problem.title,
        "scale": report.problem.scale,
        "limits": report.limits,
        "methods": {name: method(demand) for name, demand in report.methods.items()},
        "qp_active_limits": [
            {"limit": a.limit, "start_s": a.start, "end_s": a.end, "side": a.side} for a in report.design.active
        ],
        "qp_nrms": report.command_nrms,
        "unconstrained_nrms": report.unconstrained_nrms,
        "capacity_curve": [
            {"scale": p.scale, "nrms_max": p.nrms_max, "status": p.status} for p in report.capacity_curve
        ],
        "max_reproducible_scale": report.max_reproducible_scale,
        "nrms_threshold": report.nrms_threshold,
        "summary": list(report.summary),
    }
