"""One rule for shakers on floors, for every command: at most one shaker a floor."""

from __future__ import annotations

from collections.abc import Sequence

from ..errors import InputError

__all__ = ["check_one_shaker_a_floor"]


def check_one_shaker_a_floor(floors: Sequence[int], *, section: str = "shakers") -> None:
    """Refuse two shakers on one floor, naming the second (``shakers[i].floor``).

    Two shakers on one floor push the same degree of freedom: their command
    columns in the least-squares system are alike, so which one does what is not
    determined (``check`` met a singular KKT system, ``design`` picked one split).
    One shaker of their combined capacity describes them.
    """
    first: dict[int, int] = {}
    for index, floor in enumerate(floors):
        if int(floor) in first:
            raise InputError(
                f"{section}[{index}].floor",
                f"got {int(floor)}, the floor of {section}[{first[int(floor)]}]; expected one shaker a floor (two on"
                " one floor act as one: give one shaker with their combined stroke, force and flow)",
            )
        first[int(floor)] = index
