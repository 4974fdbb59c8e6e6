"""The level a command is played at: a fraction of the designed command."""

from __future__ import annotations

import math

from .errors import InputError

__all__ = ["level_text", "parse_level"]


def parse_level(value: str | float, *, field: str = "--level") -> float:
    """A play level as a fraction in (0, 1] [-]: ``"50%"``, ``"50 %"`` or ``0.5``.

    A level above 1 is refused: the command was verified at its own amplitude,
    and the coupled model's peaks grow with the level, so more than the design
    is never within its limits' margin.
    """
    text = str(value).strip()
    percent = text.endswith("%")
    number = text[:-1].strip() if percent else text
    try:
        level = float(number) / (100.0 if percent else 1.0)
    except ValueError:
        raise InputError(field, f"got {value!r}; expected a fraction of the command such as '50%' or 0.5") from None
    if isinstance(value, bool) or not math.isfinite(level) or not 0.0 < level <= 1.0:
        raise InputError(
            field,
            f"got {value!r}; expected a level above 0 and at most 100 % (the design's own amplitude, the most it was"
            " verified for)",
        )
    return level


def level_text(level: float) -> str:
    """``0.5`` -> ``"50 %"``."""
    return f"{100.0 * level:.4g} %"
