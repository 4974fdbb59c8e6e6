"""The HPIPM functions' arity as a build's own C headers declare them, checked before its library is bound.

ctypes trusts the argument lists it is given: a wheel whose HPIPM changed a signature would be called wrongly
and crash or compute garbage, not fail. Both wheels ship their headers (the casadi one in ``casadi/include``,
the acados one in ``acados/install/include/hpipm/include``), so a build whose headers declare a bound function
with another number of arguments is refused (the next build is tried) with the reason.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from functools import cache
from pathlib import Path

__all__ = ["header_mismatch", "include_directory"]

_COMMENTS = re.compile(r"//[^\n]*|/\*.*?\*/", re.S)


def include_directory(build: str, library_directory: Path) -> Path:
    """Where ``build`` keeps HPIPM's headers, from the directory of its libhpipm."""
    if build == "acados":
        return library_directory.parent / "include" / "hpipm" / "include"
    return library_directory / "include"


_DECLARATION = re.compile(r"\b(d_\w+)\s*\(([^)]*)\)\s*;")


@cache
def _arities(directory: Path) -> dict[str, int]:
    """Every ``d_*`` function the headers declare -> its number of arguments (one pass: 53 searches of the
    text took a tenth of a second, at every process's first solve)."""
    text = _COMMENTS.sub(
        "", "\n".join(path.read_text(errors="replace") for path in sorted(directory.glob("hpipm_d_*.h")))
    )
    arities = {}
    for name, arguments in _DECLARATION.findall(text):
        arguments = arguments.strip()
        arities.setdefault(name, 0 if arguments in ("", "void") else arguments.count(",") + 1)
    return arities


def header_mismatch(directory: Path, signatures: Mapping[str, tuple[object, list[object]]]) -> str:
    """Why the headers in ``directory`` disagree with ``signatures`` (name -> (restype, argtypes)); empty if they
    agree, or if the directory has no HPIPM headers to judge by (a build without them is taken on trust)."""
    arities = _arities(directory)
    if not arities:
        return ""
    for name, (_, argtypes) in signatures.items():
        declared = arities.get(name)
        if declared is None:
            return f"its headers do not declare {name}"
        if declared != len(argtypes):
            return f"its headers declare {name} with {declared} arguments, this package binds {len(argtypes)}"
    return ""
