"""``[building.hysteresis]`` in a problem file: read beside the building (:mod:`lsss_opt.hysteresis`)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from ..building import Building
from ..hysteresis import Hysteresis, parse_hysteresis, story_stiffnesses

__all__ = ["hysteresis_of"]


def hysteresis_of(building_table: Mapping[str, Any], building: Building) -> Hysteresis | None:
    """The building's hysteresis (None without the table), checked against its stories."""
    if "hysteresis" not in building_table:
        return None
    model = building_table.get("model", "from" if "from" in building_table else None)
    hysteresis = parse_hysteresis(building_table["hysteresis"], n_stories=building.n_floors, building_model=model)
    story_stiffnesses(building)
    return hysteresis
