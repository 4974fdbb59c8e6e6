"""Comparing shaker placements: the capacity curve and the largest reproducible
scale of each set of floors (``lsss-opt check --placements "3;5;3,5"``)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from ..errors import InputError
from ..problem import Problem
from ._types import CapacityReport

__all__ = ["Placement", "PlacementComparison", "compare_placements", "parse_placements", "placements_json"]


@dataclass(frozen=True)
class Placement:
    """One placement's capacity check.

    Attributes
    ----------
    floors : tuple of int
        The shakers' floors, 1-based, in command order.
    report : CapacityReport
        Its capacity check (curve, largest reproducible scale, what stops it).
    """

    floors: tuple[int, ...]
    report: CapacityReport

    @property
    def label(self) -> str:
        """``"3,5"``."""
        return ",".join(str(floor) for floor in self.floors)

    @property
    def nrms_max(self) -> float | None:
        """Largest floor-displacement NRMS of the verified design at the problem's scale [-]."""
        design = self.report.design
        if design is None or not design.verified:
            return None
        return max(value for key, value in design.nrms.items() if key.startswith("x"))


@dataclass(frozen=True)
class PlacementComparison:
    """Every placement's check, in the order asked.

    Attributes
    ----------
    scale : float
        The problem's record scale [-] (the designs compared at it).
    nrms_threshold : float
        The fidelity threshold [-].
    placements : tuple of Placement
    """

    scale: float
    nrms_threshold: float
    placements: tuple[Placement, ...]

    def best(self) -> Placement | None:
        """The placement with the largest reproducible scale (None if none has one)."""
        ranked = [p for p in self.placements if p.report.max_reproducible_scale is not None]
        return max(ranked, key=lambda p: p.report.max_reproducible_scale) if ranked else None

    def table(self) -> str:
        """A plain-text table, one row a placement."""
        header = f"{'floors':<12} {'NRMS at ' + format(self.scale, 'g'):>14} {'largest scale':>14}  stopped by"
        lines = [header, "-" * len(header)]
        for placement in self.placements:
            nrms = "-" if placement.nrms_max is None else f"{placement.nrms_max:.4f}"
            best = placement.report.max_reproducible_scale
            scale = "none" if best is None else f"{best:.4g}"
            lines.append(f"{placement.label:<12} {nrms:>14} {scale:>14}  {placement.report.stopped_by or '-'}")
        return "\n".join(lines)


def parse_placements(text: str, *, field: str = "--placements") -> list[tuple[int, ...]]:
    """``"3;5;3,5"`` -> ``[(3,), (5,), (3, 5)]``: placements separated by ``;``, floors by ``,``."""
    placements = []
    for part in str(text).split(";"):
        if not part.strip():
            raise InputError(field, f"got {text!r}; expected floors such as '3;5;3,5' (';' between placements)")
        try:
            floors = tuple(int(item) for item in part.split(","))
        except ValueError:
            raise InputError(field, f"got {part.strip()!r} in {text!r}; expected whole floor numbers") from None
        placements.append(floors)
    return placements


def compare_placements(
    problem: Problem,
    placements: Sequence[Sequence[int]],
    *,
    scales: Sequence[float] | None = None,
    nrms_threshold: float = 0.15,
    solver: str | None = None,
    progress: Callable[[str], None] | None = None,
) -> PlacementComparison:
    """The capacity check (:func:`~lsss_opt.capacity.check_capacity`) of each placement.

    Every shaker of a placement is the problem's first shaker (same preset and
    fields), on the floors given; everything else is the problem's.

    Parameters
    ----------
    problem
        The problem; its record scale is where the designs are compared.
    placements
        One tuple of floors (1-based) a placement, e.g. ``[(3,), (5,), (3, 5)]``.
    scales, nrms_threshold, solver, progress
        As :func:`~lsss_opt.capacity.check_capacity`.

    Raises
    ------
    InputError
        A floor the building does not have (naming ``--placements``), before any work.
    """
    from ._check import check_capacity

    if not placements:
        raise InputError("--placements", "got no placements; expected floors such as '3;5;3,5'")
    variants = []
    for floors in placements:
        for floor in floors:
            problem.building.floor_index(floor, field_name="--placements")
        variants.append((tuple(int(f) for f in floors), problem.with_shakers(problem.shaker, tuple(floors))))
    say = progress or (lambda _line: None)
    results = []
    hint = None  # the last placement's answer: on the same building and record, the next search starts there
    for floors, variant in variants:
        label = ",".join(map(str, floors))
        say(f"placement {label}: capacity check...")
        report = check_capacity(
            variant, scales=scales, nrms_threshold=nrms_threshold, solver=solver, progress=None, scale_hint=hint
        )
        results.append(Placement(floors, report))
        best = report.max_reproducible_scale
        hint = best if best is not None else hint
        say(f"placement {label}: largest reproducible scale {'none' if best is None else format(best, '.4g')}")
    return PlacementComparison(problem.scale, nrms_threshold, tuple(results))


def placements_json(comparison: PlacementComparison) -> dict[str, Any]:
    """``placements.json`` as plain JSON types: each placement's curve and largest reproducible scale."""
    from ._check import capacity_json

    best = comparison.best()
    return {
        "scale": comparison.scale,
        "nrms_threshold": comparison.nrms_threshold,
        "best": None if best is None else list(best.floors),
        "placements": [
            {
                "floors": list(p.floors),
                "nrms_max": p.nrms_max,
                "max_reproducible_scale": p.report.max_reproducible_scale,
                "stopped_by": p.report.stopped_by,
                "capacity_curve": capacity_json(p.report)["capacity_curve"],
                "summary": list(p.report.summary),
            }
            for p in comparison.placements
        ],
    }
