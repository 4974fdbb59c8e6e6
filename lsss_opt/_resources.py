"""Where the bundled example problems are, installed or in a checkout."""

from __future__ import annotations

from pathlib import Path

from .errors import InputError

TYPE_CHECKING = False  # typing costs import time (lsss-opt bench --help imports this module)
if TYPE_CHECKING:
    from .problem import Problem

_PACKAGE = Path(__file__).resolve().parent


def problems_dir() -> Path:
    """The ``problems/`` folder: in the wheel (``lsss_opt/_problems``) or beside
    the package in a source checkout (editable install)."""
    for candidate in (_PACKAGE / "_problems", _PACKAGE.parent / "problems"):
        if candidate.is_dir():
            return candidate
    raise InputError("problem", "the bundled problems/ folder is missing from this installation")


def example_problem_path(name: str = "yu2005_elcentro") -> Path:
    """Path of a bundled example problem file, e.g. the paper's ``yu2005_elcentro``."""
    path = problems_dir() / f"{name}.toml"
    if not path.is_file():
        available = sorted(p.stem for p in problems_dir().glob("*.toml"))
        raise InputError("problem", f"no bundled example {name!r}; available: {', '.join(available)}")
    return path


def example_problem(name: str = "yu2005_elcentro") -> Problem:
    """A bundled example problem, loaded: ``example_problem()`` is the paper's (``yu2005_elcentro``).

    Its file is :func:`example_problem_path` (this returned the path until issue 24; ``load_problem`` of the
    returned problem still works, with a DeprecationWarning).
    """
    from .problem import load_problem

    return load_problem(example_problem_path(name))
