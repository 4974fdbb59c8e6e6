"""Exceptions raised by :mod:`lsss_opt`.

Every exception the package raises on purpose derives from :class:`LsssError`.
Errors caused by bad input also derive from :class:`ValueError` and name the
offending field, the value found and what was expected; :class:`OutputError`
is an output that could not be written (a full disk), naming the path.
"""

from __future__ import annotations

import re

__all__ = ["InputError", "LsssError", "OutputError"]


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
        self.message = _plain(message)
        super().__init__(f"{field}: {self.message}")


class OutputError(LsssError):
    """An output could not be written (a full disk, an unwritable place); nothing partial is left.

    Parameters
    ----------
    path
        The file or folder that could not be written.
    message
        Why, and the space needed where it is known.
    """

    def __init__(self, path: str, message: str) -> None:
        self.path = str(path)
        super().__init__(f"cannot write {self.path!r}: {message}")


# numpy >= 2 writes a scalar's repr as np.float64(0.0); a message shows the number.
_NUMPY_SCALAR = re.compile(r"np\.(?:float|int|uint|complex)(?:16|32|64|128)?\(([^()]*)\)")


def _plain(message: str) -> str:
    return _NUMPY_SCALAR.sub(r"\1", message)
