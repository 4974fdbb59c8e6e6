"""``check`` on a yielding building: the SCP design at a row of record scales, the largest whose
command is verified and reproduces the record, and the limit that binds beyond it.

The coupled model is not linear, so nothing scales with the record (no shortcut through the
unconstrained optimum as the linear check takes): every point is a design of its own.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from ...errors import InputError
from ...problem import Problem
from ._design import design_nonlinear

__all__ = ["NonlinearCapacity", "nonlinear_capacity"]

_DEFAULT_FACTORS = (0.25, 0.5, 1.0, 1.5, 2.0)


@dataclass(frozen=True)
class NonlinearCapacity:
    """The capacity check of a yielding building.

    Attributes
    ----------
    points : tuple of dict
        One a scale: ``scale`` [-], ``status``, ``nrms_max`` [-], ``utilization`` (peak over capacity, by limit
        key), ``ductility`` (by hysteretic story), ``scp_steps``.
    max_reproducible_scale : float or None
        The largest scale whose design is verified with every floor NRMS within the threshold [-].
    binding_limit : str or None
        The limit (``stroke_m``, ...) with the largest utilisation at the first scale beyond it (or at the
        largest scale checked when every point reproduces).
    summary : tuple of str
        The answers, in words.
    """

    points: tuple[dict[str, Any], ...]
    max_reproducible_scale: float | None
    binding_limit: str | None
    nrms_threshold: float
    summary: tuple[str, ...] = field(default=())

    def to_json(self) -> dict[str, Any]:
        """``capacity.json`` for a yielding building."""
        return {
            "model": "nonlinear (hysteretic stories), SCP designs",
            "nrms_threshold": self.nrms_threshold,
            "max_reproducible_scale": self.max_reproducible_scale,
            "binding_limit": self.binding_limit,
            "points": list(self.points),
            "summary": list(self.summary),
        }


def nonlinear_capacity(
    problem: Problem,
    *,
    scales: Sequence[float] | None = None,
    nrms_threshold: float = 0.15,
    solver: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> NonlinearCapacity:
    """The SCP design at each scale (default the problem's times 0.25, 0.5, 1, 1.5, 2), ascending.

    Raises
    ------
    InputError
        A scale that is not positive, a threshold that is not, a problem the nonlinear design refuses.
    """
    from ._setup import check_problem

    check_problem(problem)
    if not nrms_threshold > 0:
        raise InputError("--threshold", f"got {nrms_threshold!r}; expected a positive NRMS")
    chosen = sorted(float(scale) for scale in (scales or [problem.scale * f for f in _DEFAULT_FACTORS]))
    if any(not scale > 0 for scale in chosen):
        raise InputError("--scales", f"got {chosen}; expected positive record scales")
    say = progress or (lambda _line: None)
    points = []
    for scale in chosen:
        say(f"scale {scale:g}: the SCP design...")
        design = design_nonlinear(problem.at_scale(scale), solver=solver)
        nrms = max(design.nrms.values())
        points.append(
            {
                "scale": scale,
                "status": design.status,
                "nrms_max": nrms,
                "reproduces": bool(design.verified and nrms <= nrms_threshold),
                "utilization": {key: design.peaks[key] / design.limits[key] for key in design.peaks},
                "ductility": design.ductility,
                "scp_steps": design.n_steps,
            }
        )
    passing = [point["scale"] for point in points if point["reproduces"]]
    best = max(passing) if passing else None
    beyond = next((point for point in points if best is None or point["scale"] > best), points[-1])
    binding = max(beyond["utilization"], key=beyond["utilization"].get) if beyond["utilization"] else None
    summary = (
        f"largest reproducible scale: {best:g} (of those checked: {', '.join(f'{s:g}' for s in chosen)})"
        if best is not None
        else f"no scale checked reproduces the record within NRMS {nrms_threshold:g}",
        f"binding limit beyond it: {binding} ({beyond['utilization'].get(binding, 0):.0%} of capacity at scale"
        f" {beyond['scale']:g}, status {beyond['status']}, largest floor NRMS {beyond['nrms_max']:.3f})",
    )
    return NonlinearCapacity(tuple(points), best, binding, nrms_threshold, summary)
