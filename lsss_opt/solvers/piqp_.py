"""Adapter for PIQP, a proximal interior-point QP solver (``piqp.SparseSolver``).

PIQP takes :math:`A x = b` and inequalities :math:`G x` with their own duals.
Since piqp 0.6 the inequalities are two-sided, :math:`h_l \\le G x \\le h_u`, with
duals :math:`z_l, z_u \\ge 0` and :math:`P x + c + A^T y + G^T (z_u - z_l) = 0`;
before, they were one-sided, :math:`G x \\le h`, with :math:`P x + c + A^T y + G^T z = 0`.
Equality rows go to A, rows with a finite bound to G; the OSQP-convention dual of
an inequality row is :math:`z_u - z_l` (one-sided: its upper z minus its lower z).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from types import ModuleType
from typing import Any

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from ._common import describe_exception, exception_result, make_result, merge_settings, split_rows
from ._info import BackendInfo
from ._types import QuadraticProgram, SolverResult, Status, WarmStart

__all__ = ["INFO", "NAME", "STATUS_MAP", "check_installed", "prepare_settings", "solve"]

NAME = "piqp"

#: Third in the design's chain: it solved every problem Clarabel gave up on in the fuzz family
#: (benchmarks/fuzz_design.py). The design tries first with its Ruiz scaling of the cost as well as the
#: constraints: its defaults stopped at 250 iterations on the paper's example and on tall buildings with CSI off,
#: where this takes 20-40.
INFO = BackendInfo(
    name=NAME,
    distribution="piqp",
    extra="piqp",
    chain_rank=30,
    fast_settings={"preconditioner_scale_cost": True},
    profiles={"high": {"eps_abs": 1e-10, "eps_rel": 1e-10}, "low": {"eps_abs": 1e-5, "eps_rel": 1e-5}},
    benchmark="full",
)

#: ``piqp.Status`` member name -> :class:`Status`; a name not listed maps to ``SOLVER_ERROR``.
STATUS_MAP: dict[str, Status] = {
    "PIQP_SOLVED": Status.OPTIMAL,
    "PIQP_MAX_ITER_REACHED": Status.MAX_ITERATIONS,
    "PIQP_PRIMAL_INFEASIBLE": Status.PRIMAL_INFEASIBLE,
    "PIQP_DUAL_INFEASIBLE": Status.DUAL_INFEASIBLE,
    "PIQP_NUMERICS": Status.NUMERICAL_ERROR,
    "PIQP_UNSOLVED": Status.SOLVER_ERROR,
    "PIQP_INVALID_SETTINGS": Status.SOLVER_ERROR,
}

_DEFAULTS: dict[str, Any] = {"verbose": False}


def _import() -> ModuleType:
    try:
        import piqp
    except ImportError as error:
        raise INFO.not_installed() from error
    return piqp


def check_installed() -> None:
    """Raise :class:`SolverNotInstalledError` unless piqp imports."""
    _import()


def _two_sided(piqp: ModuleType) -> bool:
    # piqp 0.6 replaced setup(..., G, h, x_lb, x_ub) by setup(..., G, h_l, h_u, x_l, x_u); the bindings expose no
    # version flag, only the signature in the docstring.
    return "h_l" in (piqp.SparseSolver.setup.__doc__ or "")


def _apply(solver: Any, settings: Mapping[str, Any]) -> None:
    for name, value in settings.items():
        try:
            setattr(solver.settings, name, value)
        except (TypeError, ValueError, OverflowError) as error:
            raise InputError(f"settings.{name}", f"piqp rejects {value!r}: {error}") from None


def prepare_settings(user: Mapping[str, Any]) -> dict[str, Any]:
    """PIQP's settings: ``verbose=False`` over piqp's defaults, updated with ``user``.

    Parameters
    ----------
    user
        Any attribute of ``piqp.SparseSolver().settings`` (e.g. ``eps_abs``, ``max_iter``).

    Raises
    ------
    InputError
        Naming ``settings.<name>`` for an unknown name or a value of the wrong
        type; naming ``settings`` when piqp's own validation rejects a value.
    """
    piqp = _import()
    probe = piqp.SparseSolver()
    names = [name for name in dir(probe.settings) if not name.startswith("_")]
    names = [name for name in names if not callable(getattr(probe.settings, name))]
    merged = merge_settings(NAME, user, names, _DEFAULTS)
    _apply(probe, merged)
    probe.settings.verbose = False
    # piqp checks ranges only when solving: solve a one-variable problem (quietly) so that a bad value fails here.
    probe.setup(sp.csc_matrix(np.ones((1, 1))), np.zeros(1))
    status = probe.solve()
    if status.name == "PIQP_INVALID_SETTINGS":
        raise InputError("settings", "piqp rejects the settings (PIQP_INVALID_SETTINGS)")
    return merged


def solve(qp: QuadraticProgram, warm_start: WarmStart | None, settings: Mapping[str, Any]) -> SolverResult:
    """Solve ``qp`` with PIQP; ``settings`` from :func:`prepare_settings`.

    PIQP's Python interface has no warm start; one given is ignored with a note in the message.
    """
    piqp = _import()
    messages = ["warm start not supported by piqp, ignored"] if warm_start is not None else []
    rows = split_rows(qp)
    two_sided = _two_sided(piqp)
    start = time.perf_counter()
    equality = (sp.csc_matrix(qp.A[rows.equality]), qp.u[rows.equality]) if rows.equality.size else (None, None)
    if two_sided:
        limited = np.union1d(rows.upper, rows.lower)
        inequality: tuple[Any, ...] = (
            (sp.csc_matrix(qp.A[limited]), qp.l[limited], qp.u[limited]) if limited.size else (None, None, None)
        )
    else:
        limited = np.concatenate([rows.upper, rows.lower])
        matrix = sp.vstack([qp.A[rows.upper], -qp.A[rows.lower]], format="csc")
        bound = np.concatenate([qp.u[rows.upper], -qp.l[rows.lower]])
        inequality = (sp.csc_matrix(matrix), bound) if limited.size else (None, None)
    solver = piqp.SparseSolver()
    _apply(solver, settings)
    try:
        solver.setup(sp.csc_matrix(qp.P), qp.q, *equality, *inequality)
    except (ValueError, TypeError, RuntimeError) as error:
        messages.append(f"piqp setup failed: {describe_exception(error)}")
        return _failure(qp, settings, time.perf_counter() - start, 0.0, messages)
    setup_time = time.perf_counter() - start
    start = time.perf_counter()
    try:
        status = solver.solve()
    except (ValueError, RuntimeError) as error:
        messages.append(f"piqp solve failed: {describe_exception(error)}")
        return _failure(qp, settings, setup_time, time.perf_counter() - start, messages)
    solve_time = time.perf_counter() - start
    result = solver.result
    y = np.zeros(qp.n_constraints)
    y[rows.equality] = result.y
    if two_sided:
        y[limited] = np.asarray(result.z_u) - np.asarray(result.z_l)
    else:
        z = np.asarray(result.z)
        y[rows.upper] += z[: rows.upper.size]
        y[rows.lower] -= z[rows.upper.size :]
    return make_result(
        qp,
        solver=NAME,
        status=STATUS_MAP.get(status.name, Status.SOLVER_ERROR),
        raw_status=status.name,
        x=result.x,
        y=y,
        iterations=result.info.iter,
        setup_time=setup_time,
        solve_time=solve_time,
        settings=settings,
        messages=messages,
    )


def _failure(
    qp: QuadraticProgram, settings: Mapping[str, Any], setup_time: float, solve_time: float, messages: list[str]
) -> SolverResult:
    return exception_result(
        qp,
        solver=NAME,
        setup_time=setup_time,
        solve_time=solve_time,
        settings=settings,
        messages=messages,
    )
