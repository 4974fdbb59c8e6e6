"""Exceptions raised by :mod:`lsss_opt`.

Every exception the package raises on purpose derives from :class:`LsssError`.
Errors caused by bad input also derive from :class:`ValueError` and name the
offending field, the value found and what was expected.
"""

from __future__ import annotations

__all__ = ["InputError", "LsssError"]


class LsssError(Exception):
    """Base class of every error raised by :mod:`lsss_opt`."""


class InputError(LsssError, ValueError):
    """Bad input: names the field, the value found and what was expected.

    Parameters
    ----------
    field
        Dotted name of the offending input, e.g. ``"building.frequencies[1]"``.
    message
        What was found and what was expected.
    """

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        self.message = message
        super().__init__(f"{field}: {message}")
