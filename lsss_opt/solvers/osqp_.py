"""Adapter for OSQP 1.x, an ADMM first-order QP solver (``osqp.OSQP``).

OSQP takes the problem in the form :class:`~lsss_opt.solvers.QuadraticProgram`
uses, and its duals define the package's sign convention, so the adapter only
clips infinite bounds to OSQP's infinity and maps the status.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from types import ModuleType
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ._common import describe_exception, exception_result, make_result, merge_settings, not_installed
from ._info import BackendInfo
from ._types import QuadraticProgram, SolverResult, Status, WarmStart

__all__ = ["INFO", "NAME", "STATUS_MAP", "check_installed", "prepare_settings", "setting_names", "solve"]

NAME = "osqp"

#: Last in the design's chain: like PIQP it solved every problem Clarabel gave up on in the fuzz family, more
#: slowly. A first-order method, too slow for the benchmark's large horizons.
INFO = BackendInfo(
    name=NAME,
    distribution="osqp",
    requirement="osqp>=1",
    chain_rank=40,
    profiles={"high": {"eps_abs": 1e-8, "eps_rel": 1e-8}, "low": {"eps_abs": 1e-4, "eps_rel": 1e-4}},
    benchmark="small",
)

#: ``osqp.SolverStatus`` member name -> :class:`Status`; a name not listed maps to ``SOLVER_ERROR``.
STATUS_MAP: dict[str, Status] = {
    "OSQP_SOLVED": Status.OPTIMAL,
    "OSQP_SOLVED_INACCURATE": Status.OPTIMAL_INACCURATE,
    "OSQP_PRIMAL_INFEASIBLE": Status.PRIMAL_INFEASIBLE,
    "OSQP_PRIMAL_INFEASIBLE_INACCURATE": Status.PRIMAL_INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE": Status.DUAL_INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE_INACCURATE": Status.DUAL_INFEASIBLE,
    "OSQP_MAX_ITER_REACHED": Status.MAX_ITERATIONS,
    "OSQP_TIME_LIMIT_REACHED": Status.TIME_LIMIT,
    # OSQP calls a problem non-convex when the KKT factorisation meets a pivot of the wrong sign: with a P that
    # should be PSD this is numerical trouble, or a P that is not PSD.
    "OSQP_NON_CVX": Status.NUMERICAL_ERROR,
    "OSQP_SIGINT": Status.SOLVER_ERROR,
    "OSQP_UNSOLVED": Status.SOLVER_ERROR,
}

# Tighter than OSQP's 1e-3 defaults so that its answers compare with the interior-point solvers'; polishing refines
# the active set to near machine precision when it succeeds.
_DEFAULTS: dict[str, Any] = {
    "verbose": False,
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "max_iter": 200_000,
    "polishing": True,
}

# Handled by osqp's Python wrapper rather than stored on OSQPSettings: name -> accepted values.
_WRAPPER_SETTINGS: dict[str, tuple[Any, ...]] = {
    "solver_type": ("direct", "indirect"),
    "cg_preconditioner": (None, "diagonal"),
}


def _import() -> ModuleType:
    try:
        import osqp
    except ImportError as error:
        raise INFO.not_installed() from error
    if not hasattr(osqp, "SolverStatus"):
        # osqp 0.6 has other setting names (polish, warm_start) and status codes; this adapter speaks 1.x only.
        version = getattr(osqp, "__version__", "< 1.0")
        raise not_installed(NAME, "osqp>=1.0", f"found osqp {version}; pip install 'osqp>=1'")
    return osqp


def check_installed() -> None:
    """Raise :class:`SolverNotInstalledError` unless osqp 1.x imports."""
    _import()


def _settings_class(osqp: ModuleType) -> type:
    return osqp.OSQP().ext.OSQPSettings


def setting_names() -> list[str]:
    """Names of the installed osqp's settings: the fields of its ``OSQPSettings`` and the wrapper's own."""
    names = [name for name in vars(_settings_class(_import())) if not name.startswith("_")]
    return [*names, *_WRAPPER_SETTINGS]


def prepare_settings(user: Mapping[str, Any]) -> dict[str, Any]:
    """OSQP's settings: this adapter's defaults updated with ``user``.

    Defaults: ``verbose=False, eps_abs=1e-6, eps_rel=1e-6, max_iter=200000,
    polishing=True``, otherwise OSQP's own.

    Parameters
    ----------
    user
        Any field of the installed osqp's settings (e.g. ``rho``, ``time_limit``,
        ``adaptive_rho``), or ``solver_type`` / ``cg_preconditioner``.

    Raises
    ------
    InputError
        Naming ``settings.<name>`` for an unknown name or a value of the wrong
        type; naming ``settings`` when OSQP's own validation rejects a value.
    """
    osqp = _import()
    settings_class = _settings_class(osqp)
    merged = merge_settings(NAME, user, setting_names(), _DEFAULTS)
    probe = settings_class()
    for name, value in merged.items():
        if name in _WRAPPER_SETTINGS:
            if value not in _WRAPPER_SETTINGS[name]:
                raise InputError(f"settings.{name}", f"expected one of {_WRAPPER_SETTINGS[name]}, got {value!r}")
            continue
        try:
            setattr(probe, name, value)
        except (TypeError, ValueError) as error:
            raise InputError(f"settings.{name}", f"osqp rejects {value!r}: {error}") from None
    # OSQP checks ranges (e.g. max_iter > 0) only in its setup: run it on a one-variable problem so that a bad value
    # fails here rather than as a solver error (quietly: verbose would print a banner).
    try:
        osqp.OSQP().setup(
            sp.csc_matrix(np.ones((1, 1))),
            np.zeros(1),
            sp.csc_matrix(np.ones((1, 1))),
            np.zeros(1),
            np.ones(1),
            **{**merged, "verbose": False},
        )
    except osqp.OSQPException as error:
        raise InputError("settings", f"osqp rejects the settings ({_error_name(osqp, error)})") from None
    return merged


def _error_name(osqp: ModuleType, error: Exception) -> str:
    code = error.args[0] if error.args else None
    try:
        return osqp.OSQP().ext.osqp_error_type(code).name
    except (TypeError, ValueError):
        return describe_exception(error)


def solve(qp: QuadraticProgram, warm_start: WarmStart | None, settings: Mapping[str, Any]) -> SolverResult:
    """Solve ``qp`` with OSQP; ``settings`` from :func:`prepare_settings`.

    A warm start's x and/or y are passed to ``OSQP.warm_start``.
    """
    osqp = _import()
    messages: list[str] = []
    infinity = osqp.constant("OSQP_INFTY")
    start = time.perf_counter()
    solver = osqp.OSQP()
    try:
        # csc_matrix, not csc_array: osqp's wrapper tests isspmatrix_csc and otherwise warns and converts.
        solver.setup(
            sp.csc_matrix(qp.P),
            qp.q,
            sp.csc_matrix(qp.A),
            np.maximum(qp.l, -infinity),
            np.minimum(qp.u, infinity),
            **settings,
        )
        if warm_start is not None and (warm_start.x is not None or warm_start.y is not None):
            solver.warm_start(x=warm_start.x, y=warm_start.y)
            given = " and ".join(name for name in ("x", "y") if getattr(warm_start, name) is not None)
            messages.append(f"warm started from the given {given}")
            if not settings.get("warm_starting", True):
                messages.append("warm_starting=False: osqp may ignore it")
    except osqp.OSQPException as error:
        name = _error_name(osqp, error)
        status = Status.NUMERICAL_ERROR if name == "OSQP_NONCVX_ERROR" else Status.SOLVER_ERROR
        messages.append(f"osqp setup failed: {name}")
        return exception_result(
            qp,
            solver=NAME,
            status=status,
            raw_status=name,
            setup_time=time.perf_counter() - start,
            solve_time=0.0,
            settings=settings,
            messages=messages,
        )
    setup_time = time.perf_counter() - start
    start = time.perf_counter()
    try:
        result = solver.solve(raise_error=False)
    except (osqp.OSQPException, ValueError, RuntimeError) as error:
        return exception_result(
            qp,
            solver=NAME,
            setup_time=setup_time,
            solve_time=time.perf_counter() - start,
            settings=settings,
            messages=[*messages, f"osqp solve failed: {describe_exception(error)}"],
        )
    solve_time = time.perf_counter() - start
    try:
        status_name = osqp.SolverStatus(result.info.status_val).name
    except ValueError:
        status_name = ""
    return make_result(
        qp,
        solver=NAME,
        status=STATUS_MAP.get(status_name, Status.SOLVER_ERROR),
        raw_status=str(result.info.status),
        x=result.x,
        y=result.y,
        iterations=result.info.iter,
        setup_time=setup_time,
        solve_time=solve_time,
        settings=settings,
        messages=messages,
    )
