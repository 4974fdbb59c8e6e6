"""Lazy public names for a package (PEP 562), so that importing it imports none of its modules.

``lsss-opt --help`` and ``import lsss_opt`` must not pay for numpy, scipy, pint, cvxpy or matplotlib: each
package's ``__init__`` names where its public names live and this imports them on first use.
"""

from __future__ import annotations

import importlib

TYPE_CHECKING = False  # not typing's: importing typing costs more than this whole module
if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping
    from typing import Any

__all__ = ["lazy_attributes"]


def lazy_attributes(
    package: str, exports: Mapping[str, str], modules: Iterable[str] = ()
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """``__getattr__`` and ``__dir__`` for ``package``.

    Parameters
    ----------
    package
        The package's ``__name__``.
    exports
        Public name -> the module (relative to the package) that defines it.
    modules
        Submodules reachable as attributes (``lsss_opt.design``) without importing them first.
    """
    submodules = frozenset(modules)

    def __getattr__(name: str) -> Any:
        if name in exports:
            value = getattr(importlib.import_module(f".{exports[name]}", package), name)
            vars(importlib.import_module(package))[name] = value  # later look-ups skip this hook
            return value
        if name in submodules:
            return importlib.import_module(f".{name}", package)
        raise AttributeError(f"module {package!r} has no attribute {name!r}")

    def __dir__() -> list[str]:
        return sorted({*vars(importlib.import_module(package)), *exports, *submodules})

    return __getattr__, __dir__
