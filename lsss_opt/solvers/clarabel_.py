"""Adapter for Clarabel, an interior-point conic solver (``clarabel.DefaultSolver``).

Clarabel takes :math:`A x + s = b,\\ s \\in K` with duals :math:`z \\in K^*` and
:math:`P x + q + A^T z = 0`. The rows :math:`l \\le A x \\le u` become: equality
rows :math:`A_i x + s_i = u_i,\\ s_i = 0` (zero cone); finite upper bounds
:math:`A_i x + s_i = u_i,\\ s_i \\ge 0`; finite lower bounds
:math:`-A_i x + s_i = -l_i,\\ s_i \\ge 0` (non-negative cone). So the OSQP-convention
dual of row i is its upper-bound z minus its lower-bound z.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from types import ModuleType
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ._common import (
    RowSplit,
    describe_exception,
    exception_result,
    make_result,
    merge_settings,
    split_rows,
)
from ._info import BackendInfo
from ._types import QuadraticProgram, SolverResult, Status, WarmStart

__all__ = ["INFO", "NAME", "STATUS_MAP", "check_installed", "prepare_settings", "setting_names", "solve"]

NAME = "clarabel"

#: Second in the design's chain (a core dependency; after ``hpipm`` where that is installed): the fastest of the
#: core backends on these QPs. Its iterative refinement took about 40 % of its time on them without changing the
#: optimum (3e-8), so the design tries without it first. It stopped at AlmostSolved on a 40-story building, which a
#: larger static regularisation solved in 29 iterations: the rescue.
INFO = BackendInfo(
    name=NAME,
    distribution="clarabel",
    chain_rank=20,
    fast_settings={"iterative_refinement_enable": False},
    rescue_settings={"static_regularization_constant": 1e-7},
    profiles={
        "high": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
        "low": {"tol_gap_abs": 1e-5, "tol_gap_rel": 1e-5, "tol_feas": 1e-6},
    },
    benchmark="full",
)

#: ``clarabel.SolverStatus`` member name -> :class:`Status`; a name not listed maps to ``SOLVER_ERROR``.
STATUS_MAP: dict[str, Status] = {
    "Solved": Status.OPTIMAL,
    "AlmostSolved": Status.OPTIMAL_INACCURATE,
    "PrimalInfeasible": Status.PRIMAL_INFEASIBLE,
    "AlmostPrimalInfeasible": Status.PRIMAL_INFEASIBLE,
    "DualInfeasible": Status.DUAL_INFEASIBLE,
    "AlmostDualInfeasible": Status.DUAL_INFEASIBLE,
    "MaxIterations": Status.MAX_ITERATIONS,
    "MaxTime": Status.TIME_LIMIT,
    "NumericalError": Status.NUMERICAL_ERROR,
    "InsufficientProgress": Status.NUMERICAL_ERROR,
    "Unsolved": Status.SOLVER_ERROR,
    "CallbackTerminated": Status.SOLVER_ERROR,
}

_DEFAULTS: dict[str, Any] = {"verbose": False}


def _import() -> ModuleType:
    try:
        import clarabel
    except ImportError as error:
        raise INFO.not_installed() from error
    return clarabel


def check_installed() -> None:
    """Raise :class:`SolverNotInstalledError` unless clarabel imports."""
    _import()


def setting_names() -> list[str]:
    """Names of the installed clarabel's settings (the data attributes of ``clarabel.DefaultSettings()``)."""
    settings = _import().DefaultSettings()
    return [name for name in dir(settings) if not name.startswith("_") and not callable(getattr(settings, name))]


def _settings_object(clarabel: ModuleType, settings: Mapping[str, Any]) -> Any:
    target = clarabel.DefaultSettings()
    for name, value in settings.items():
        try:
            setattr(target, name, value)
        except (TypeError, ValueError, OverflowError) as error:
            raise InputError(f"settings.{name}", f"clarabel rejects {value!r}: {error}") from None
    return target


def prepare_settings(user: Mapping[str, Any]) -> dict[str, Any]:
    """Clarabel's settings: ``verbose=False`` over clarabel's defaults, updated with ``user``.

    Parameters
    ----------
    user
        Any attribute of ``clarabel.DefaultSettings()``.

    Raises
    ------
    InputError
        Naming ``settings.<name>`` for an unknown name or a value clarabel rejects.
    """
    clarabel = _import()
    merged = merge_settings(NAME, user, setting_names(), _DEFAULTS)
    target = _settings_object(clarabel, merged)
    # Clarabel checks some values (e.g. direct_solve_method) only when a solver is built: build a one-variable one
    # so that a bad value fails here, before any real work, rather than as a solver error.
    try:
        clarabel.DefaultSolver(sp.csc_matrix((1, 1)), np.zeros(1), sp.csc_matrix((0, 1)), np.zeros(0), [], target)
    except Exception as error:
        raise InputError("settings", f"clarabel rejects the settings: {error}") from None
    return merged


def _cone_data(qp: QuadraticProgram) -> tuple[sp.csc_matrix, np.ndarray, RowSplit]:
    rows = split_rows(qp)
    matrix = sp.vstack([qp.A[rows.equality], qp.A[rows.upper], -qp.A[rows.lower]], format="csc")
    vector = np.concatenate([qp.u[rows.equality], qp.u[rows.upper], -qp.l[rows.lower]])
    return sp.csc_matrix(matrix), vector, rows


def solve(qp: QuadraticProgram, warm_start: WarmStart | None, settings: Mapping[str, Any]) -> SolverResult:
    """Solve ``qp`` with clarabel; ``settings`` from :func:`prepare_settings`.

    Clarabel has no warm start; one given is ignored with a note in the message.
    """
    clarabel = _import()
    messages = ["warm start not supported by clarabel, ignored"] if warm_start is not None else []
    start = time.perf_counter()
    matrix, vector, rows = _cone_data(qp)
    n_equality = rows.equality.size
    n_limits = rows.upper.size + rows.lower.size
    cones = []
    if n_equality:
        cones.append(clarabel.ZeroConeT(n_equality))
    if n_limits:
        cones.append(clarabel.NonnegativeConeT(n_limits))
    try:
        solver = clarabel.DefaultSolver(
            sp.csc_matrix(qp.P), qp.q, matrix, vector, cones, _settings_object(clarabel, settings)
        )
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as error:
        # BaseException because a Rust panic inside clarabel surfaces as pyo3's PanicException, which is not an
        # Exception; it is the solver failing, not the caller.
        setup_time = time.perf_counter() - start
        return _failure(qp, settings, setup_time, 0.0, error, messages)
    setup_time = time.perf_counter() - start
    start = time.perf_counter()
    try:
        solution = solver.solve()
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as error:
        return _failure(qp, settings, setup_time, time.perf_counter() - start, error, messages)
    solve_time = time.perf_counter() - start
    raw_status = str(solution.status)
    z = np.asarray(solution.z, dtype=np.float64)
    y = np.zeros(qp.n_constraints)
    y[rows.equality] = z[:n_equality]
    y[rows.upper] += z[n_equality : n_equality + rows.upper.size]
    y[rows.lower] -= z[n_equality + rows.upper.size :]
    return make_result(
        qp,
        solver=NAME,
        status=STATUS_MAP.get(raw_status, Status.SOLVER_ERROR),
        raw_status=raw_status,
        x=solution.x,
        y=y,
        iterations=solution.iterations,
        setup_time=setup_time,
        solve_time=solve_time,
        settings=settings,
        messages=messages,
    )


def _failure(
    qp: QuadraticProgram,
    settings: Mapping[str, Any],
    setup_time: float,
    solve_time: float,
    error: BaseException,
    messages: list[str],
) -> SolverResult:
    return exception_result(
        qp,
        solver=NAME,
        setup_time=setup_time,
        solve_time=solve_time,
        settings=settings,
        messages=[*messages, f"clarabel raised {describe_exception(error)}"],
    )
