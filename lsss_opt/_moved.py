"""Old module paths that users may hold, kept working with a :class:`DeprecationWarning`.

The house issue (19) moved modules into the ``cli``, ``problem``, ``design.iterate`` and ``design.robust``
packages and folded two re-export modules away. An import of an old path finds the module at its new place,
warns, and is the same module object (``lsss_opt.design._robust is lsss_opt.design.robust._design``), so
names patched or read on one are those of the other. The package's own code never uses these paths
(``tests/test_layout.py`` checks).
"""

from __future__ import annotations

import importlib
import sys
from importlib.machinery import ModuleSpec  # loaded at start-up already; importlib.abc and .util are not

TYPE_CHECKING = False  # not typing's: importing typing costs more than this whole module
if TYPE_CHECKING:
    from collections.abc import Sequence
    from types import ModuleType

__all__ = ["MOVED", "install"]

#: Old module path -> where it lives now.
MOVED: dict[str, str] = {
    "lsss_opt._uncertainty": "lsss_opt.problem",
    "lsss_opt._floors": "lsss_opt.problem",
    "lsss_opt._cli_iterate": "lsss_opt.cli.iterate",
    "lsss_opt._cli_placements": "lsss_opt.cli.check",
    "lsss_opt._campaign_cli": "lsss_opt.cli.campaign",
    "lsss_opt._export_cli": "lsss_opt.cli.export",
    "lsss_opt.identify.cli": "lsss_opt.cli.identify",
    "lsss_opt.lab.cli": "lsss_opt.cli.simulate",
    "lsss_opt.design._iterate_errors": "lsss_opt.design.iterate._errors",
    "lsss_opt.design._iterate_peaks": "lsss_opt.design.iterate._peaks",
    "lsss_opt.design._iterate_report": "lsss_opt.design.iterate._report",
    "lsss_opt.design._iterate_result": "lsss_opt.design.iterate._result",
    "lsss_opt.design._iterate_run": "lsss_opt.design.iterate._run",
    "lsss_opt.design._iterate_solve": "lsss_opt.design.iterate._solve",
    "lsss_opt.design._iterate_steps": "lsss_opt.design.iterate._steps",
    "lsss_opt.design._iterate_target": "lsss_opt.design.iterate._target",
    "lsss_opt.design._iterate_update": "lsss_opt.design.iterate._update",
    "lsss_opt.design._measured": "lsss_opt.design.iterate._measured",
    "lsss_opt.design._plant_fit": "lsss_opt.design.iterate._plant_fit",
    "lsss_opt.design._playback": "lsss_opt.design.iterate._playback",
    "lsss_opt.design._models": "lsss_opt.model",
    "lsss_opt.design._lifting": "lsss_opt.lifted",
    "lsss_opt.design._robust": "lsss_opt.design.robust._design",
    "lsss_opt.design._robust_reduced": "lsss_opt.design.robust._reduced",
    "lsss_opt.design._robust_socp": "lsss_opt.design.robust._socp",
    "lsss_opt.design._robust_stacked": "lsss_opt.design.robust._stacked",
    "lsss_opt.design._robust_result": "lsss_opt.design.robust._result",
}


class _Loader:
    # The loader protocol (create_module, exec_module); not importlib.abc's class, for the import time.

    def __init__(self, new: str) -> None:
        self.new = new

    def create_module(self, spec: ModuleSpec) -> ModuleType:
        import warnings

        warnings.warn(
            f"{spec.name} moved to {self.new}; import it from there (the old path will be removed)",
            DeprecationWarning,
            stacklevel=2,
        )
        module = importlib.import_module(self.new)
        sys.modules[spec.name] = module
        return module

    def exec_module(self, module: ModuleType) -> None:
        pass  # already executed at its new place


class _Finder:
    # Last on sys.meta_path: asked only about names no other finder found.

    def find_spec(
        self, fullname: str, path: Sequence[str] | None, target: ModuleType | None = None
    ) -> ModuleSpec | None:
        if fullname not in MOVED:
            return None
        return ModuleSpec(fullname, _Loader(MOVED[fullname]))


def install() -> None:
    """Put the finder for the old paths on ``sys.meta_path`` (once)."""
    if not any(isinstance(finder, _Finder) for finder in sys.meta_path):
        sys.meta_path.append(_Finder())
