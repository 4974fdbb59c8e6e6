"""Where the bundled example problems are, installed or in a checkout."""

from __future__ import annotations

from pathlib import Path

from .errors import InputError

_PACKAGE = Path(__file__).resolve().parent


def problems_dir() -> Path:
    """The ``problems/`` folder: in the wheel (``lsss_opt/_problems``) or beside
    the package in a source checkout (editable install)."""
    for candidate in (_PACKAGE / "_problems", _PACKAGE.parent / "problems"):
        if candidate.is_dir():
            return candidate
    raise InputError("problem", "the bundled problems/ folder is missing from this installation")


def example_problem(name: str = "yu2005_elcentro") -> Path:
    """Path of a bundled example problem file, e.g. the paper's ``yu2005_elcentro``."""
    path = problems_dir() / f"{name}.toml"
    if not path.is_file():
        available = sorted(p.stem for p in problems_dir().glob("*.toml"))
        raise InputError("problem", f"no bundled example {name!r}; available: {', '.join(available)}")
    return path
