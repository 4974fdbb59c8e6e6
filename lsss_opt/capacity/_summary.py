"""The capacity report's answers in sentences: can it play, up to what scale,
and which limit (or fidelity) stops it."""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._html import limit_text, limit_unit, split_shaker
from ..design import CommandDesign
from ..limits import LIMIT_KINDS
from ..limits import limit_word as _limit_word
from ..problem import Problem
from ._demand import MethodDemand

if TYPE_CHECKING:
    from ._types import CheckedCommand, CurvePoint

__all__ = ["LIMIT_WORDS", "limit_word", "peak_text", "shaker_demand_lines", "summary_lines"]

#: Report key -> what the capacity report calls it (the table's, :mod:`lsss_opt.limits`).
LIMIT_WORDS = {kind.key: kind.long_word for kind in LIMIT_KINDS}


def limit_word(key: str) -> str:
    """``"stroke"`` for ``"stroke_m"``, ``"shaker 2 stroke"`` for ``"shaker2.stroke_m"``, ``"story 1 drift ratio"``."""
    return _limit_word(key, long=True)


def peak_text(key: str, peak: float, time: float, use: float | None = None) -> str:
    """``"stroke 0.362 m at 5.32 s (0.95 of capacity)"``."""
    share = "" if use is None else f" ({use:.2f} of capacity)"
    return f"{limit_word(key)} {limit_text(key, peak)}{limit_unit(key)} at {time:.2f} s{share}"


def _whose(key: str) -> str:
    return "the " if split_shaker(key)[0] else "the shaker's "


def _words(keys: tuple[str, ...] | list[str]) -> str:
    words = [limit_word(key) for key in keys]
    return ", ".join(words[:-1]) + " and " + words[-1] if len(words) > 1 else (words[0] if words else "no limit")


def _limits(keys: tuple[str, ...] | list[str]) -> str:
    """``"the stroke limit"``, ``"the stroke and force limits"``."""
    return f"the {_words(keys)} limit{'s' if len(keys) > 1 else ''}"


def _stops(best: float, curve: tuple[CurvePoint, ...], threshold: float) -> tuple[str, str]:
    """What stops it just above the largest reproducible scale."""
    above = [p for p in curve if p.scale > best]
    at_best = max((p for p in curve if p.scale == best), key=lambda p: p.scale, default=None)
    binding = at_best.binding if at_best is not None else ()
    where = ""
    if at_best is not None and binding:
        where = "; at {:.4g} {} {} on {} limit{} ({})".format(
            best,
            _words(binding),
            "are" if len(binding) > 1 else "is",
            "their" if len(binding) > 1 else "its",
            "s" if len(binding) > 1 else "",
            ", ".join(peak_text(k, at_best.peaks[k], at_best.peak_times[k]) for k in binding),
        )
    if not above:
        return "", f"Nothing stops it within the scales tried (the largest is {best:.4g}){where}."
    first = min(above, key=lambda p: p.scale)
    if first.status == "verified" and first.nrms_max is not None:
        cause = f", {_limits(first.binding)} holding it back" if first.binding else ""
        return "fidelity", (
            f"Fidelity stops it, not a capacity: at scale {first.scale:.4g} the command is verified within every limit"
            f" but its largest displacement NRMS is {first.nrms_max:.4f} > {threshold}{cause}{where}."
        )
    if first.status == "limits_exceeded" and first.utilization:
        over = [k for k, v in first.utilization.items() if v > 1 + 1e-6]
        return "capacity", (
            f"The {_words(over)} capacit{'ies stop' if len(over) > 1 else 'y stops'} it: above scale {best:.4g}"
            " the command exceeds it"
            f" ({', '.join(f'{first.utilization[k]:.2f} of capacity at {first.scale:.4g}' for k in over)}){where}."
        )
    if first.status == "infeasible":
        return "capacity", (
            f"Capacity stops it: at scale {first.scale:.4g} no command keeps within the limits and starts and"
            f" ends at rest (the QP is infeasible){where}."
        )
    return "solver", f"The solver stops it: at scale {first.scale:.4g} the design ended {first.status}{where}."


def shaker_demand_lines(problem: Problem, checked: CheckedCommand) -> tuple[str, ...]:
    """One sentence a shaker (several shakers only): what the checked command asks of it."""
    verification = checked.verification
    if problem.n_shakers == 1 or verification is None:
        return ()
    lines = []
    for index, floor in enumerate(problem.shaker_floors):
        prefix = f"shaker{index + 1}."
        keys = [key for key in verification.limits if key.startswith(prefix)]
        peaks = ", ".join(
            peak_text(
                key[len(prefix) :], verification.peaks[key], verification.peak_times[key], verification.utilization[key]
            )
            for key in keys
        )
        lines.append(f"Shaker {index + 1} (floor {floor}, {problem.shakers[index].name}): {peaks}.")
    return tuple(lines)


def summary_lines(
    problem: Problem,
    methods: dict[str, MethodDemand],
    checked: CheckedCommand,
    design: CommandDesign | None,
    unconstrained_max: float,
    best: float | None,
    threshold: float,
    curve: tuple[CurvePoint, ...],
) -> tuple[str, tuple[str, ...]]:
    """``(stopped_by, lines)``: what stops it above the largest reproducible scale,
    and the summary's sentences."""
    lines = []
    allowed = 1.0 - problem.design.margin
    within = f"every design limit ({allowed:.3g} of capacity, margin {problem.design.margin:g})"
    least = methods.get("least_squares")  # none in plan: the paper's methods are planar
    if least is not None:
        use = least.verification.utilization[least.binding]
        verdict = "exceeds" if use > 1 else "fits"
        lines.append(
            f"The paper's least-squares command {verdict} {_whose(least.binding)}{limit_word(least.binding)} limit"
            f" at scale {problem.scale:g} ({use:.2f} of capacity); it fits {within} up to scale {least.max_scale:.4g}."
        )
    verification = checked.verification
    if checked.given:
        over = [k for k, v in verification.utilization.items() if v > allowed * (1 + 1e-6)]
        peaks = ", ".join(
            peak_text(k, verification.peaks[k], verification.peak_times[k], verification.utilization[k])
            for k in verification.limits
        )
        fits = f"exceeds {_limits(over)} (the design limit: {allowed:.3g} of capacity)" if over else f"fits {within}"
        lines.append(
            f"The {checked.label} at scale {problem.scale:g} {fits}: {peaks}. Largest displacement NRMS"
            f" {checked.nrms_max:.3f} (unconstrained optimum {unconstrained_max:.3f})."
        )
    elif design is not None and design.verified:
        binding = [k for k, v in design.utilization.items() if v >= 1 - problem.design.margin - 1e-3]
        peaks = ", ".join(peak_text(k, design.peaks[k], design.peak_times[k]) for k in binding)
        lines.append(
            f"The constrained design plays scale {problem.scale:g} within every limit (largest displacement NRMS"
            f" {checked.nrms_max:.3f}, unconstrained optimum {unconstrained_max:.3f}); binding: {_words(binding)}"
            + (f" ({peaks})." if peaks else ".")
        )
    elif design is not None:
        lines.append(f"No verified constrained command at scale {problem.scale:g}: {design.message}.")
    stopped_by = ""
    if checked.given:
        scale_fits = checked.max_scale or problem.scale
        binding = max(verification.utilization, key=verification.utilization.get)
        if best is None:
            stopped_by = "fidelity"
            lines.append(
                f"Fidelity stops it at every scale: scaled with the record, its NRMS stays {checked.nrms_max:.3f}"
                f" > {threshold}; it would fit {within} up to scale {scale_fits:.4g}."
            )
        else:
            stopped_by = "capacity"
            lines.append(
                f"Largest reproducible scale (displacement NRMS <= {threshold}): {best:.4g}, the command scaled with"
                f" the record; the {limit_word(binding)} design limit ({allowed:.3g} of capacity) stops it there (the"
                " response is linear in the scale and its NRMS does not change)."
            )
    elif unconstrained_max > threshold:
        stopped_by = "fidelity"
        lines.append(
            f"Even the unconstrained optimum misses the fidelity threshold ({unconstrained_max:.3f} > {threshold}):"
            " no scale is reproducible with this objective."
        )
    elif best is None:
        lines.append(f"Nothing fits: no scale tried gives a verified command with displacement NRMS <= {threshold}.")
        stopped_by, sentence = _stops(0.0, curve, threshold)
        lines.append(sentence)
    else:
        tried = max(p.scale for p in curve)
        capped = " (the largest tried; it may go further)" if best >= tried else ""
        than = (
            ""
            if least is None
            else f", {best / least.max_scale:.1f}x the least-squares command's {least.max_scale:.4g}"
        )
        lines.append(f"Largest reproducible scale (displacement NRMS <= {threshold}): {best:.4g}{capped}{than}.")
        stopped_by, sentence = _stops(best, curve, threshold)
        lines.append(sentence)
    return stopped_by, tuple(lines)
