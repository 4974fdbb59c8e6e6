"""Adapter for CVXPY: the QP is modelled in cvxpy and solved by any QP-capable solver cvxpy drives.

Registry names are ``cvxpy:<SOLVER>`` with cvxpy's solver name, e.g. ``cvxpy:SCS``.
The model is

.. math::

    \\min_x \\tfrac12 x^T P x + q^T x \\quad \\text{s.t.} \\quad
    A_{eq} x = b, \\quad A_{up} x \\le u_{up}, \\quad A_{lo} x \\ge l_{lo},

over the equality rows and the rows with a finite upper / lower bound. cvxpy's
duals make :math:`P x + q + A_{eq}^T \\lambda + A_{up}^T \\mu_{up} - A_{lo}^T \\mu_{lo} = 0`
with :math:`\\mu \\ge 0`, so the OSQP-convention dual of a row is :math:`\\lambda` on
an equality and :math:`\\mu_{up} - \\mu_{lo}` otherwise.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from types import ModuleType
from typing import Any

import numpy as np

from . import clarabel_, osqp_
from ._common import (
    RowSplit,
    describe_exception,
    exception_result,
    make_result,
    merge_settings,
    not_installed,
    split_rows,
)
from ._info import BackendInfo
from ._types import QuadraticProgram, SolverNotInstalledError, SolverResult, Status, WarmStart

__all__ = [
    "CORE_SOLVERS",
    "DISTRIBUTIONS",
    "INFOS",
    "PREFIX",
    "STATUS_MAP",
    "check_installed",
    "info",
    "installed_qp_solvers",
    "prepare_settings",
    "solve",
]

PREFIX = "cvxpy:"

#: cvxpy solvers always listed (by :func:`lsss_opt.solvers.known_solvers`), with the package that provides each.
CORE_SOLVERS: dict[str, str] = {"CLARABEL": "clarabel", "OSQP": "osqp", "SCS": "scs"}

#: The cvxpy-routed solvers the package has facts on (:class:`~lsss_opt.solvers._info.BackendInfo`): the
#: core ones at the benchmark's tolerance profiles (cvxpy passes the settings through, so Clarabel's and OSQP's are
#: the native backends'), HiGHS at its defaults (no profile mapping). None is in the design's chain; the benchmark
#: runs them on its small instances only.
INFOS: dict[str, BackendInfo] = {
    f"{PREFIX}CLARABEL": BackendInfo(
        name=f"{PREFIX}CLARABEL", distribution="clarabel", profiles=clarabel_.INFO.profiles, benchmark="small"
    ),
    f"{PREFIX}OSQP": BackendInfo(
        name=f"{PREFIX}OSQP", distribution="osqp", profiles=osqp_.INFO.profiles, benchmark="small"
    ),
    f"{PREFIX}SCS": BackendInfo(
        name=f"{PREFIX}SCS",
        distribution="scs",
        profiles={"high": {"eps_abs": 1e-8, "eps_rel": 1e-8}, "low": {"eps_abs": 1e-4, "eps_rel": 1e-4}},
        benchmark="small",
    ),
    f"{PREFIX}HIGHS": BackendInfo(name=f"{PREFIX}HIGHS", distribution="highspy", benchmark="small"),
}
#: Distributions whose versions the benchmark reports for the cvxpy-routed solvers, cvxpy's own first.
DISTRIBUTIONS = ("cvxpy", *dict.fromkeys(info.distribution for info in INFOS.values()))


def info(solver: str) -> BackendInfo:
    """The facts on ``cvxpy:<solver>``: those of :data:`INFOS`, else its name and package alone."""
    name = f"{PREFIX}{solver}"
    return INFOS.get(name) or BackendInfo(name=name, distribution=CORE_SOLVERS.get(solver, solver.lower()))


#: cvxpy status -> :class:`Status`. ``user_limit`` is split by :func:`_status`; anything else is ``SOLVER_ERROR``.
STATUS_MAP: dict[str, Status] = {
    "optimal": Status.OPTIMAL,
    "optimal_inaccurate": Status.OPTIMAL_INACCURATE,
    "infeasible": Status.PRIMAL_INFEASIBLE,
    "infeasible_inaccurate": Status.PRIMAL_INFEASIBLE,
    "unbounded": Status.DUAL_INFEASIBLE,
    "unbounded_inaccurate": Status.DUAL_INFEASIBLE,
    "user_limit": Status.MAX_ITERATIONS,
    "infeasible_or_unbounded": Status.SOLVER_ERROR,
    "solver_error": Status.SOLVER_ERROR,
}

_SCS_SETTINGS = (
    "eps_abs",
    "eps_rel",
    "eps_infeas",
    "max_iters",
    "time_limit_secs",
    "normalize",
    "scale",
    "adaptive_scale",
    "rho_x",
    "acceleration_lookback",
    "acceleration_interval",
    "alpha",
    "warm_start",
    "verbose",
)

_DEFAULTS: dict[str, Any] = {"verbose": False}


def _import(solver: str = "*") -> ModuleType:
    try:
        import cvxpy
    except ImportError as error:
        raise not_installed(f"{PREFIX}{solver}", "cvxpy", "pip install lsss-opt (or pip install cvxpy)") from error
    return cvxpy


def installed_qp_solvers() -> list[str]:
    """cvxpy's installed solvers that take a QP: its QP solvers and the conic ones with SOC or quadratic objectives.

    Empty if cvxpy does not import.
    """
    try:
        cvxpy = _import()
    except SolverNotInstalledError:
        return []
    installed = cvxpy.installed_solvers()
    try:
        from cvxpy.constraints import SOC
        from cvxpy.reductions.solvers.defines import SOLVER_MAP_CONIC, SOLVER_MAP_QP
    except ImportError:
        # cvxpy moved its internals: fall back on the solvers known to take QPs.
        return [name for name in CORE_SOLVERS if name in installed]
    capable = []
    for name in installed:
        conic = SOLVER_MAP_CONIC.get(name)
        takes_quadratic = conic is not None and (
            SOC in conic.SUPPORTED_CONSTRAINTS or getattr(conic, "supports_quad_obj", lambda: False)()
        )
        if name in SOLVER_MAP_QP or takes_quadratic:
            capable.append(name)
    return sorted(capable)


def check_installed(solver: str) -> None:
    """Raise :class:`SolverNotInstalledError` unless cvxpy imports and has ``solver`` installed."""
    cvxpy = _import(solver)
    if solver not in cvxpy.installed_solvers():
        package = CORE_SOLVERS.get(solver, solver.lower())
        raise not_installed(f"{PREFIX}{solver}", package, f"pip install {package}")


def _allowed(solver: str) -> list[str] | None:
    if solver == "CLARABEL":
        return clarabel_.setting_names()
    if solver == "OSQP":
        return osqp_.setting_names()
    if solver == "SCS":
        return list(_SCS_SETTINGS)
    return None


def prepare_settings(solver: str, user: Mapping[str, Any]) -> dict[str, Any]:
    """Keyword arguments for ``problem.solve(solver=solver, ...)``: ``verbose=False`` updated with ``user``.

    Names are checked for CLARABEL (attributes of ``clarabel.DefaultSettings``),
    OSQP (the installed osqp's settings) and SCS (``eps_abs, eps_rel, eps_infeas,
    max_iters, time_limit_secs, normalize, scale, adaptive_scale, rho_x,
    acceleration_lookback, acceleration_interval, alpha, warm_start, verbose``);
    for any other cvxpy solver they are passed through unchecked, and one the
    solver does not know shows as a ``SOLVER_ERROR`` result.

    Raises
    ------
    InputError
        Naming ``settings.<name>`` for an unknown name (CLARABEL, OSQP, SCS).
    """
    allowed = _allowed(solver)
    if allowed is None:
        return {**_DEFAULTS, **user}
    return merge_settings(f"{PREFIX}{solver}", user, [*allowed, "verbose"], _DEFAULTS)


def _lookup(source: Any, *path: str) -> Any:
    for key in path:
        if source is None:
            return None
        source = source.get(key) if isinstance(source, Mapping) else getattr(source, key, None)
    return source


def _solver_status(problem: Any) -> str:
    # cvxpy keeps the solver's raw output in extra_stats, in a shape of each solver's own: OSQP a namespace with
    # .info.status, SCS a dict with ["info"]["status"], others nothing usable.
    extra = getattr(problem.solver_stats, "extra_stats", None) if problem.solver_stats is not None else None
    for path in (("info", "status"), ("status",), ("solution", "info", "status")):
        found = _lookup(extra, *path)
        if found is not None:
            return str(getattr(found, "name", found))
    return ""


def _status(cvxpy_status: str | None, solver_status: str) -> Status:
    if cvxpy_status == "user_limit" and "time" in solver_status.lower():
        return Status.TIME_LIMIT
    return STATUS_MAP.get(cvxpy_status or "", Status.SOLVER_ERROR)


def solve(solver: str, qp: QuadraticProgram, warm_start: WarmStart | None, settings: Mapping[str, Any]) -> SolverResult:
    """Solve ``qp`` through cvxpy with ``solver``; ``settings`` from :func:`prepare_settings`.

    ``setup_time`` is the time to build the cvxpy model plus cvxpy's compilation
    (``problem.compilation_time``); ``solve_time`` the rest of ``problem.solve``.
    A warm start is ignored (cvxpy warm-starts only from its own previous solve of the same problem).
    ``user_limit`` maps to ``TIME_LIMIT`` when the solver's own status mentions time, else ``MAX_ITERATIONS``.
    """
    cp = _import(solver)
    name = f"{PREFIX}{solver}"
    messages = [f"warm start not supported through cvxpy ({solver}), ignored"] if warm_start is not None else []
    rows = split_rows(qp)
    start = time.perf_counter()
    x = cp.Variable(qp.n_variables)
    objective = qp.q @ x
    if qp.P.nnz:
        # psd_wrap: P is PSD by contract; cvxpy's own eigenvalue check is slow and fails on PSD P with round-off.
        objective = 0.5 * cp.quad_form(x, cp.psd_wrap(qp.full_hessian())) + objective
    constraints = {}
    if rows.equality.size:
        constraints["equality"] = qp.A[rows.equality] @ x == qp.u[rows.equality]
    if rows.upper.size:
        constraints["upper"] = qp.A[rows.upper] @ x <= qp.u[rows.upper]
    if rows.lower.size:
        constraints["lower"] = qp.A[rows.lower] @ x >= qp.l[rows.lower]
    problem = cp.Problem(cp.Minimize(objective), list(constraints.values()))
    build_time = time.perf_counter() - start
    start = time.perf_counter()
    try:
        problem.solve(solver=solver, **settings)
    except (cp.error.SolverError, ValueError, RuntimeError, ArithmeticError) as error:
        elapsed = time.perf_counter() - start
        compilation = problem.compilation_time or 0.0
        return exception_result(
            qp,
            solver=name,
            raw_status="solver_error",
            setup_time=build_time + compilation,
            solve_time=max(elapsed - compilation, 0.0),
            settings=settings,
            messages=[*messages, f"cvxpy raised {describe_exception(error)}"],
        )
    elapsed = time.perf_counter() - start
    compilation = problem.compilation_time or 0.0
    solver_status = _solver_status(problem)
    raw_status = f"{problem.status} ({solver}: {solver_status})" if solver_status else str(problem.status)
    y = _duals(qp, rows, constraints)
    if y is None and x.value is not None:
        messages.append("cvxpy returned no duals")
    return make_result(
        qp,
        solver=name,
        status=_status(problem.status, solver_status),
        raw_status=raw_status,
        x=x.value,
        y=y,
        iterations=problem.solver_stats.num_iters if problem.solver_stats is not None else None,
        setup_time=build_time + compilation,
        solve_time=max(elapsed - compilation, 0.0),
        settings=settings,
        messages=messages,
    )


def _duals(qp: QuadraticProgram, rows: RowSplit, constraints: Mapping[str, Any]) -> np.ndarray | None:
    y = np.zeros(qp.n_constraints)
    for kind, sign, index in (
        ("equality", 1.0, rows.equality),
        ("upper", 1.0, rows.upper),
        ("lower", -1.0, rows.lower),
    ):
        if kind not in constraints:
            continue
        dual = constraints[kind].dual_value
        if dual is None:
            return None
        y[index] += sign * np.asarray(dual, dtype=np.float64).reshape(-1)
    return y
