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
    floors : tuple of int or of (int, (x, y), (cx, cy))
        The shakers' floors, 1-based, in command order; on a plan building each a site: floor, plan
        point [m] and direction (``lsss_opt.plan``).
    report : CapacityReport
        Its capacity check (curve, largest reproducible scale, what stops it).
    """

    floors: tuple[int, ...]
    report: CapacityReport

    @property
    def label(self) -> str:
        """``"3,5"`` (a plan placement ``"4@0,5@1,0+4@0,0@0,1"``)."""
        if self.floors and not isinstance(self.floors[0], int):
            return "+".join(f"{f}@{at[0]:g},{at[1]:g}@{d[0]:g},{d[1]:g}" for f, at, d in self.floors)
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

    def ranked(self) -> list[Placement]:
        """Best first: by the largest reproducible scale, then (none reproducible, or tied) by the smallest
        largest displacement NRMS at the problem's scale; placements without a verified design last."""

        def key(placement: Placement) -> tuple:
            scale, nrms = placement.report.max_reproducible_scale, placement.nrms_max
            return (scale is not None, scale or 0.0, nrms is not None, -(nrms if nrms is not None else 0.0))

        return sorted(self.placements, key=key, reverse=True)

    def table(self) -> str:
        """A plain-text table, one row a placement, then the ranking."""
        header = f"{'floors':<12} {'NRMS at ' + format(self.scale, 'g'):>14} {'largest scale':>14}  stopped by"
        lines = [header, "-" * len(header)]
        for placement in self.placements:
            nrms = "-" if placement.nrms_max is None else f"{placement.nrms_max:.4f}"
            best = placement.report.max_reproducible_scale
            scale = "none" if best is None else f"{best:.4g}"
            lines.append(f"{placement.label:<12} {nrms:>14} {scale:>14}  {placement.report.stopped_by or '-'}")
        lines.append("ranked, best first: " + "; ".join(placement.label for placement in self.ranked()))
        return "\n".join(lines)


def parse_placements(text: str, *, field: str = "--placements") -> list[tuple[int, ...]]:
    """``"3;5;3,5"`` -> ``[(3,), (5,), (3, 5)]``: placements separated by ``;``, floors by ``,``."""
    if "@" in str(text):
        return _plan_placements(str(text), field)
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
        if floors and not isinstance(floors[0], int):  # plan sites: (floor, at, direction)
            variants.append((tuple(floors), _plan_variant(problem, floors)))
            continue
        for floor in floors:
            problem.building.floor_index(floor, field_name="--placements")
        variants.append((tuple(int(f) for f in floors), problem.with_shakers(problem.shaker, tuple(floors))))
    say = progress or (lambda _line: None)
    results = []
    hint = None  # the last placement's answer: on the same building and record, the next search starts there
    for floors, variant in variants:
        label = Placement(floors, None).label  # type: ignore[arg-type]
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
        "ranking": [p.label for p in comparison.ranked()],  # largest reproducible scale, then smallest NRMS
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


def _plan_placements(text: str, field: str) -> list[tuple]:
    """``"4@0,5@1,0+4@0,-5@1,0;4@0,0@1,0"``: placements by ``;``, shakers by ``+``, each
    ``floor@x,y@cx,cy`` (plan point [m] from the centre of mass, direction)."""
    placements = []
    for part in text.split(";"):
        sites = []
        for item in part.split("+"):
            pieces = item.strip().split("@")
            try:
                floor = int(pieces[0])
                at = tuple(float(value) for value in pieces[1].split(","))
                direction = tuple(float(value) for value in pieces[2].split(",")) if len(pieces) > 2 else (1.0, 0.0)
            except (ValueError, IndexError):
                raise InputError(field, f"got {item.strip()!r}; expected floor@x,y@cx,cy such as 4@0,5@1,0") from None
            if len(pieces) > 3 or len(at) != 2 or len(direction) != 2 or (direction[0] == 0 and direction[1] == 0):
                raise InputError(field, f"got {item.strip()!r}; expected floor@x,y@cx,cy with a non-zero direction")
            sites.append((floor, at, direction))
        placements.append(tuple(sites))
    return placements


def _plan_variant(problem: Problem, sites: Sequence[tuple]) -> Problem:
    """The problem with its first shaker at every plan site (checked inside the plan)."""
    import dataclasses
    import math

    if not hasattr(problem.building, "check_in_plan"):
        raise InputError("--placements", "plan sites (floor@x,y@cx,cy) need a plan building; give floors ('3;5;3,5')")
    shakers = []
    for floor, at, direction in sites:
        problem.building.floor_index(floor, field_name="--placements")
        problem.building.check_in_plan(at, field_name="--placements")
        norm = math.hypot(*direction)
        unit = (direction[0] / norm, direction[1] / norm)
        shakers.append((dataclasses.replace(problem.shaker, at=tuple(at), direction=unit), int(floor)))
    (first, floor), others = shakers[0], tuple(shakers[1:])
    return dataclasses.replace(problem, shaker=first, shaker_floor=floor, other_shakers=others)
