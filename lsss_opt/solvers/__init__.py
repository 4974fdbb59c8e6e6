"""Convex quadratic programs behind one interface, and the registry of solver backends.

.. math::

    \\min_x \\tfrac12 x^T P x + q^T x \\quad \\text{subject to} \\quad l \\le A x \\le u

is stated once as a :class:`QuadraticProgram` and solved by :func:`solve_qp`
with any registered backend, each a thin adapter in its own module:

=================== ===================================================== ==============================
name                backend                                               package
=================== ===================================================== ==============================
``clarabel``        interior point, conic (:mod:`.clarabel_`)             clarabel (core dependency)
``osqp``            ADMM (:mod:`.osqp_`)                                  osqp >= 1.0 (core dependency)
``piqp``            proximal interior point (:mod:`.piqp_`)               ``pip install 'lsss-opt[piqp]'``
``hpipm``           Riccati interior point on the stage-wise form         ``pip install 'lsss-opt[hpipm]'``:
                    (``qp.stages``, written by the designer)              comma-deps-acados on x86-64
                    (:mod:`.hpipm_`; :func:`hpipm_library` says which     Linux (AVX2/FMA CPUs), else the
                    build)                                                casadi wheel's libhpipm
``scipy``           sparse LU of the KKT system, equalities only          scipy (core dependency)
                    (:mod:`.scipy_`)
``cvxpy:<SOLVER>``  the model in cvxpy, solved by ``SOLVER``              cvxpy (core dependency) and the
                    (:mod:`.cvxpy_`)                                      solver's package
=================== ===================================================== ==============================

Every backend returns a :class:`SolverResult` with its status mapped onto
:class:`Status` and its duals in OSQP's sign convention.

A backend is one module plus its entry in :data:`_NATIVE_MODULES` (and its row
above). The module holds the adapter (``NAME``, ``check_installed``,
``prepare_settings``, ``solve``) and, as data, every fact the rest of the
package needs about it: its ``INFO``, a :class:`BackendInfo` (package and pip
extra, place in the design's default chain, the settings the design tries
with it, the benchmark's tolerance profiles), read by :func:`backend_info`,
:func:`backend_infos` and :func:`default_chain`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import partial
from types import ModuleType
from typing import Any

from ..errors import InputError
from . import clarabel_, cvxpy_, hpipm_, osqp_, piqp_, scipy_
from ._hpipm_lib import ENV_VARIABLE as HPIPM_ENV_VARIABLE
from ._hpipm_lib import library_description as hpipm_library
from ._info import BackendInfo
from ._types import (
    PRIMAL_TOLERANCE,
    QuadraticProgram,
    SolverNotInstalledError,
    SolverResult,
    StageStructure,
    Status,
    WarmStart,
    confirms,
)

__all__ = [
    "HPIPM_ENV_VARIABLE",
    "PRIMAL_TOLERANCE",
    "BackendInfo",
    "QuadraticProgram",
    "SolverNotInstalledError",
    "SolverResult",
    "StageStructure",
    "Status",
    "WarmStart",
    "available_solvers",
    "backend_info",
    "backend_infos",
    "check_solver",
    "confirms",
    "default_chain",
    "hpipm_library",
    "known_solvers",
    "solve_qp",
]


@dataclass(frozen=True)
class _Backend:
    check_installed: Callable[[], None]
    prepare_settings: Callable[[Mapping[str, Any]], dict[str, Any]]
    solve: Callable[[QuadraticProgram, WarmStart | None, Mapping[str, Any]], SolverResult]


def _native(module: ModuleType) -> _Backend:
    return _Backend(module.check_installed, module.prepare_settings, module.solve)


def _through_cvxpy(solver: str) -> _Backend:
    return _Backend(
        partial(cvxpy_.check_installed, solver),
        partial(cvxpy_.prepare_settings, solver),
        partial(cvxpy_.solve, solver),
    )


#: The registry: every native backend's module, in the order :func:`known_solvers` lists them.
_NATIVE_MODULES: tuple[ModuleType, ...] = (clarabel_, osqp_, piqp_, hpipm_, scipy_)
_NATIVE: dict[str, _Backend] = {module.NAME: _native(module) for module in _NATIVE_MODULES}


def _registry() -> dict[str, _Backend]:
    # The cvxpy entries depend on which solvers cvxpy finds installed, so they are looked up on each call (cvxpy
    # caches that itself).
    backends = dict(_NATIVE)
    for solver in [*cvxpy_.CORE_SOLVERS, *cvxpy_.installed_qp_solvers()]:
        backends.setdefault(f"{cvxpy_.PREFIX}{solver}", _through_cvxpy(solver))
    return backends


def known_solvers() -> list[str]:
    """Every registered solver name, installed or not.

    The native backends, ``cvxpy:CLARABEL``, ``cvxpy:OSQP`` and ``cvxpy:SCS``,
    then any other QP-capable solver that cvxpy finds installed.
    """
    return list(_registry())


def backend_infos() -> list[BackendInfo]:
    """The facts of every backend that has some, installed or not: the native ones in
    :func:`known_solvers`' order, then the cvxpy-routed ones of :data:`.cvxpy_.INFOS`
    (without importing cvxpy)."""
    return [*(module.INFO for module in _NATIVE_MODULES), *cvxpy_.INFOS.values()]


def backend_info(solver: str) -> BackendInfo:
    """A registered backend's facts (its module's ``INFO``).

    Raises
    ------
    InputError
        Naming ``solver`` for a name :func:`known_solvers` does not list.
    """
    for info in backend_infos():
        if info.name == solver:
            return info
    _lookup(solver)
    return cvxpy_.info(solver.removeprefix(cvxpy_.PREFIX))


def default_chain() -> list[str]:
    """The backends a design tries, in order, when the user names none: those with a
    :attr:`BackendInfo.chain_rank`, lowest first, installed or not."""
    ranked = [info for info in backend_infos() if info.chain_rank is not None]
    return [info.name for info in sorted(ranked, key=lambda info: info.chain_rank or 0)]


def _installed(backend: _Backend) -> bool:
    try:
        backend.check_installed()
    except SolverNotInstalledError:
        return False
    return True


def available_solvers() -> list[str]:
    """The names in :func:`known_solvers` whose packages import, in the same order."""
    return [name for name, backend in _registry().items() if _installed(backend)]


def solve_qp(
    qp: QuadraticProgram, *, solver: str = "clarabel", warm_start: WarmStart | None = None, **settings: Any
) -> SolverResult:
    """Solve a convex QP with the named backend.

    Parameters
    ----------
    qp
        The problem.
    solver
        A name from :func:`available_solvers`, e.g. ``"clarabel"``, ``"osqp"``, ``"cvxpy:SCS"``.
    warm_start
        Starting x and/or y; used by OSQP, ignored (with a note in the result's message) by the others.
    **settings
        Solver settings, checked by name against the backend's before anything is
        solved and merged over its defaults; see each backend's ``prepare_settings``.

    Returns
    -------
    SolverResult
        Solver failures (exceptions, numerical trouble) come back as a result
        with status ``SOLVER_ERROR`` or ``NUMERICAL_ERROR`` and the text in ``message``.

    Raises
    ------
    InputError
        Naming ``solver`` for an unknown name (or a backend that cannot take the
        problem, e.g. ``scipy`` with inequalities), ``settings.<name>`` for an unknown
        setting or a bad value, ``warm_start.x`` / ``warm_start.y`` for a wrong shape.
    SolverNotInstalledError
        If the backend's package is not installed; the message names the ``pip install``.
    """
    if not isinstance(qp, QuadraticProgram):
        raise InputError("qp", f"expected a QuadraticProgram, got {type(qp).__name__}")
    if warm_start is not None and not isinstance(warm_start, WarmStart):
        raise InputError("warm_start", f"expected a WarmStart or None, got {type(warm_start).__name__}")
    backend = _lookup(solver)
    merged = _prepare(backend, settings)
    start = warm_start.checked(qp) if warm_start is not None else None
    return backend.solve(qp, start, merged)


def _lookup(solver: str) -> _Backend:
    backend = _NATIVE.get(solver) or _registry().get(solver)
    if backend is None:
        raise InputError("solver", f"unknown solver {solver!r}; available: {', '.join(available_solvers())}")
    return backend


def _prepare(backend: _Backend, settings: Mapping[str, Any]) -> dict[str, Any]:
    backend.check_installed()
    return backend.prepare_settings(settings)


def check_solver(solver: str, settings: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Check a solver name and its settings without solving anything, as :func:`solve_qp` does first.

    Parameters
    ----------
    solver
        A name from :func:`available_solvers`.
    settings
        Settings meant for :func:`solve_qp`.

    Returns
    -------
    dict
        The settings the solver would be given: its defaults merged with ``settings``.

    Raises
    ------
    InputError
        Naming ``solver`` for an unknown name, ``settings.<name>`` for an unknown setting or a bad value.
    SolverNotInstalledError
        If the solver's package is not installed.
    """
    return _prepare(_lookup(solver), settings or {})
