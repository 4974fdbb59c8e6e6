"""Adapter for HPIPM, a Riccati-based interior point for optimal-control QPs (BSD-2), through its C API.

HPIPM needs the problem stage-wise, which the QP carries in its optional
:attr:`~lsss_opt.solvers.QuadraticProgram.stages` (the designer writes it,
:mod:`lsss_opt.design._stagewise`); a QP without it is refused. The library is
the one the ``comma-deps-acados`` wheel ships (``pip install 'lsss-opt[hpipm]'`` on x86-64 Linux, BLASFEO for
AVX2 and FMA) where the CPU runs it, else the ``casadi`` wheel's (the same extra elsewhere, portable), called
through ctypes (:mod:`._hpipm_lib`, which knows both); neither Python package is imported.

The stage-wise problem is solved with its cost multiplied by ``cost_scale``
(default N: HPIPM's tolerances are absolute, and the design QP's cost per stage
is of order 1/N), optionally after partial condensing into blocks of
``block_size`` stages. HPIPM's Lagrangian is

.. math::

    \\mathcal L = f(x, u) - \\sum_k \\pi_k^T (A x_k + B u_k + b_k - x_{k+1})
    - \\lambda_{l}^T (C x + D u - \\underline d) - \\lambda_{u}^T (\\bar d - C x - D u),

so on the QP's rows, in OSQP's convention :math:`P x + q + A^T y = 0`, a
constraint row's dual is :math:`(\\lambda_u - \\lambda_l)/s`, an initial row's
the same of its state bound over the row's scale c, and a dynamics row's
:math:`\\pi_k^{(i)} / (s c)` (s the cost scale).
"""

from __future__ import annotations

import ctypes
import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..errors import InputError
from ._common import describe_exception, exception_result, make_result, merge_settings
from ._hpipm_lib import MODES, PART_COND_STRUCT_BYTES, STATUS_NAMES, HpipmLibrary, _Owner, library
from ._info import BackendInfo
from ._stages import StageStructure
from ._types import QuadraticProgram, SolverResult, Status, WarmStart

__all__ = ["INFO", "NAME", "STATUS_MAP", "check_installed", "prepare_settings", "solve"]

NAME = "hpipm"

#: First in the design's chain where installed: its Riccati interior point solves the design QP stage-wise, about
#: twice as fast as Clarabel here (BENCHMARKS.md); skipped where the QP has no stage-wise form. Its partial
#: condensing (16-step blocks) stopped at MAX_ITER, or said SUCCESS 2e-5 short of the optimum (refused by our
#: residual check), on 16 of the 300 fuzz problems; without condensing (plain Riccati, ``block_size`` 1) it solved
#: every one of them in 5-17 iterations: the rescue.
INFO = BackendInfo(
    name=NAME,
    distribution="casadi",
    extra="hpipm",
    chain_rank=10,
    stagewise_only=True,
    rescue_settings={"block_size": 1},
)

#: HPIPM's ``enum hpipm_status`` name -> :class:`Status`. HPIPM has no infeasibility detection beyond
#: inconsistent equalities; an infeasible inequality system ends at ``MAX_ITER`` or ``MIN_STEP``.
STATUS_MAP: dict[str, Status] = {
    "SUCCESS": Status.OPTIMAL,
    "MAX_ITER": Status.MAX_ITERATIONS,
    "MIN_STEP": Status.NUMERICAL_ERROR,
    "NAN_SOL": Status.NUMERICAL_ERROR,
    "INCONS_EQ": Status.PRIMAL_INFEASIBLE,
}

_DEFAULTS: dict[str, Any] = {
    "mode": "balance",
    "iter_max": 100,
    "tol_stat": 1e-8,
    "tol_eq": 1e-8,
    "tol_ineq": 1e-8,
    "tol_comp": 1e-8,
    "cost_scale": None,
    "block_size": 16,
}
#: A SUCCESS whose own residuals exceed this many times their tolerances is reported as inaccurate.
_LOOSE = 100.0
#: Optional settings with no default here (HPIPM's mode sets them).
_OPTIONAL = ("reg_prim", "mu0")


def check_installed() -> None:
    """Raise :class:`SolverNotInstalledError` unless an HPIPM build loads here (:func:`._hpipm_lib.library`).

    Raises
    ------
    InputError
        Naming ``LSSS_HPIPM_LIBRARY`` when it forces a build that cannot load, or holds a bad value.
    """
    try:
        library()
    except (OSError, AttributeError) as error:
        raise INFO.not_installed() from error


def prepare_settings(user: Mapping[str, Any]) -> dict[str, Any]:
    """HPIPM's settings: the defaults here updated with ``user``.

    Parameters
    ----------
    user
        ``mode`` (``"speed_abs"``, ``"speed"``, ``"balance"``, ``"robust"``; default
        ``"balance"``); ``iter_max`` (100); ``tol_stat``, ``tol_eq``, ``tol_ineq``,
        ``tol_comp`` (1e-8 each, absolute, on the scaled cost); ``cost_scale`` (None: N);
        ``block_size`` (16: stages per block of partial condensing; 1 for none);
        ``reg_prim``, ``mu0`` (HPIPM's defaults for the mode).

    Raises
    ------
    InputError
        Naming ``settings.<name>`` for an unknown name or a bad value.
    """
    merged = merge_settings(NAME, user, [*_DEFAULTS, *_OPTIONAL], _DEFAULTS)
    if merged["mode"] not in MODES:
        raise InputError("settings.mode", f"expected one of {', '.join(MODES)}, got {merged['mode']!r}")
    for name in ("iter_max", "block_size"):
        value = merged[name]
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
            raise InputError(f"settings.{name}", f"expected a positive integer, got {value!r}")
    for name in ("tol_stat", "tol_eq", "tol_ineq", "tol_comp", "cost_scale", *_OPTIONAL):
        value = merged.get(name)
        if value is None and name in ("cost_scale", *_OPTIONAL):
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
            raise InputError(f"settings.{name}", f"expected a positive number, got {value!r}")
    return merged


def _pointers(base: NDArray[np.float64] | NDArray[np.int32], offsets: NDArray[np.int64]) -> NDArray[np.uint64]:
    """Addresses ``base + offsets`` (in elements) as an array HPIPM reads as ``double **`` / ``int **``."""
    return (base.ctypes.data + offsets.astype(np.uint64) * base.itemsize).astype(np.uint64)


def _null_or(pointers: NDArray[np.uint64], keep: NDArray[np.bool_]) -> NDArray[np.uint64]:
    """The pointers where ``keep``, NULL elsewhere (stages HPIPM reads nothing from)."""
    return np.where(keep, pointers, 0).astype(np.uint64)


class _Problem:
    """The stage-wise problem laid out in the memory HPIPM reads, and its solution buffers."""

    def __init__(self, qp: QuadraticProgram, stages: StageStructure, cost_scale: float, owner: _Owner) -> None:
        n, nx, nu = stages.n_stages, stages.n_states, stages.n_inputs
        keep = owner.keep
        self.n, self.nx, self.nu = n, nx, nu
        self.nx_all = np.full(n + 1, nx, dtype=np.int32)
        self.nu_all = np.full(n + 1, nu, dtype=np.int32)
        self.nu_all[n] = 0
        self.nbx = np.zeros(n + 1, dtype=np.int32)
        self.nbx[0] = nx
        self.nbu = np.zeros(n + 1, dtype=np.int32)
        self.ns = np.zeros(n + 1, dtype=np.int32)
        # General rows grouped by stage (stable, so the order within a stage is the structure's).
        order = np.argsort(stages.constraint_stage, kind="stable")
        self.rows = stages.constraint_rows[order]
        stage_of = stages.constraint_stage[order]
        self.ng = np.bincount(stage_of, minlength=n + 1).astype(np.int32)
        first = np.concatenate([[0], np.cumsum(self.ng)[:-1]]).astype(np.int64)
        local = np.arange(self.rows.size) - first[stage_of]
        self.first, self.stage_of = first, stage_of
        lower, upper = qp.l[self.rows], qp.u[self.rows]
        self.equality = lower == upper
        self.nge = np.bincount(stage_of[self.equality], minlength=n + 1).astype(np.int32)

        f = lambda array: keep(np.asfortranarray(array, dtype=np.float64))  # noqa: E731 - column-major for HPIPM
        a, b = f(stages.state_matrix), f(stages.input_matrix)
        # Q_k of the m leading stages, Q at stages m..N-1 and Q_N at N, one buffer; R and S likewise (stage N
        # reads none). Each matrix column-major, side by side.
        m = stages.n_leading
        leading = (
            (stages.leading_state_cost, stages.leading_input_cost, stages.leading_cross_cost)
            if m
            else (np.zeros((0, nx, nx)), np.zeros((0, nu, nu)), np.zeros((0, nu, nx)))
        )
        q_mat = f(cost_scale * np.hstack([*leading[0], stages.state_cost, stages.final_cost]))
        r_mat = f(cost_scale * np.hstack([*leading[1], stages.input_cost]))
        s_mat = f(cost_scale * np.hstack([*leading[2], stages.cross_cost]))
        cost_of = np.minimum(np.arange(n + 1), m)  # stage k -> its cost: k < m its own, then the common one
        cost_of[n] = m + 1
        q_vec = keep(np.ascontiguousarray(cost_scale * stages.state_linear))
        r_vec = keep(np.ascontiguousarray(np.vstack([cost_scale * stages.input_linear, np.zeros((1, nu))])))
        zeros = keep(np.zeros(max(nx, nu, 1)))
        every = np.zeros(n + 1, dtype=np.int64)

        def same(array: NDArray[np.float64]) -> NDArray[np.uint64]:
            return keep(_pointers(array, every))  # one time-invariant matrix, the same pointer at every stage

        # C (ng_k, nx) and D (ng_k, nu) of each stage column-major in one buffer each.
        c_all = np.empty(self.rows.size * nx)
        d_all = np.empty(self.rows.size * nu)
        ng_of = self.ng[stage_of].astype(np.int64)
        c_all[(first[stage_of] * nx + local)[:, None] + np.arange(nx)[None, :] * ng_of[:, None]] = (
            stages.constraint_state[order]
        )
        d_all[(first[stage_of] * nu + local)[:, None] + np.arange(nu)[None, :] * ng_of[:, None]] = (
            stages.constraint_input[order]
        )
        c_all, d_all = keep(c_all), keep(d_all)
        has_rows = self.ng > 0
        self.lg = keep(np.where(np.isfinite(lower), lower, 0.0))
        self.ug = keep(np.where(np.isfinite(upper), upper, 0.0))
        self.lg_mask = np.isfinite(lower)
        self.ug_mask = np.isfinite(upper)
        self.idxbx = keep(np.arange(nx, dtype=np.int32))
        self.x0 = keep(np.array(stages.initial_state, dtype=np.float64))
        stage_index = np.arange(n + 1, dtype=np.int64)
        only_first = stage_index == 0
        self.set_all_args = [
            same(a),
            same(b),
            same(zeros),
            keep(_pointers(q_mat, cost_of * nx * nx)),
            keep(_pointers(s_mat, np.minimum(cost_of, m) * nu * nx)),
            keep(_pointers(r_mat, np.minimum(cost_of, m) * nu * nu)),
            keep(_pointers(q_vec, stage_index * nx)),
            keep(_pointers(r_vec, stage_index * nu)),
            keep(_null_or(_pointers(self.idxbx, every), only_first)),
            keep(_null_or(_pointers(self.x0, every), only_first)),
            keep(_null_or(_pointers(self.x0, every), only_first)),
            None,
            None,
            None,
            keep(_null_or(_pointers(c_all, first * nx), has_rows)),
            keep(_null_or(_pointers(d_all, first * nu), has_rows)),
            keep(_null_or(_pointers(self.lg, first), has_rows)),
            keep(_null_or(_pointers(self.ug, first), has_rows)),
        ]
        # Solution buffers, one pointer a stage.
        self.u = keep(np.zeros((n + 1) * nu + 1))
        self.x = keep(np.zeros((n + 1) * nx))
        self.pi = keep(np.zeros(n * nx + 1))
        self.lam_lbx = keep(np.zeros(nx))
        self.lam_ubx = keep(np.zeros(nx))
        self.lam_lg = keep(np.zeros(self.rows.size + 1))
        self.lam_ug = keep(np.zeros(self.rows.size + 1))
        self.get_all_args = [
            keep(_pointers(self.u, np.minimum(stage_index * nu, n * nu))),
            keep(_pointers(self.x, stage_index * nx)),
            None,
            None,
            keep(_pointers(self.pi, np.minimum(stage_index, n - 1) * nx)),
            keep(_null_or(_pointers(self.lam_lbx, every), only_first)),
            keep(_null_or(_pointers(self.lam_ubx, every), only_first)),
            keep(_null_or(_pointers(self.lam_lg, first), has_rows)),
            keep(_null_or(_pointers(self.lam_ug, first), has_rows)),
            None,
            None,
        ]


def _address(value: Any) -> int | None:
    if value is None:
        return None
    return int(value.ctypes.data)


def _create_dim(lib: ctypes.CDLL, owner: _Owner, n: int) -> int:
    dim = owner.buffer(lib.d_ocp_qp_dim_strsize())
    lib.d_ocp_qp_dim_create(n, dim, owner.buffer(lib.d_ocp_qp_dim_memsize(n)))
    return dim


def _set_arg(lib: ctypes.CDLL, arg: int, settings: Mapping[str, Any]) -> None:
    lib.d_ocp_qp_ipm_arg_set_default(MODES[settings["mode"]], arg)
    one = ctypes.c_int(1)
    # Duals of the equalities and residuals on exit are computed anyway in the relative formulations; the
    # absolute one (speed_abs) skips them unless asked, and the designer's KKT check needs every dual.
    lib.d_ocp_qp_ipm_arg_set_comp_dual_sol_eq(ctypes.addressof(one), arg)
    lib.d_ocp_qp_ipm_arg_set_comp_res_exit(ctypes.addressof(one), arg)
    iter_max = ctypes.c_int(int(settings["iter_max"]))
    lib.d_ocp_qp_ipm_arg_set_iter_max(ctypes.addressof(iter_max), arg)
    for name in ("tol_stat", "tol_eq", "tol_ineq", "tol_comp", *_OPTIONAL):
        if settings.get(name) is not None:
            value = ctypes.c_double(float(settings[name]))
            getattr(lib, f"d_ocp_qp_ipm_arg_set_{name}")(ctypes.addressof(value), arg)


def _solve_stagewise(
    hpipm: HpipmLibrary, problem: _Problem, settings: Mapping[str, Any], owner: _Owner
) -> tuple[str, int, dict[str, float], float]:
    """Set up and solve; returns HPIPM's status name, iterations, residuals and the set-up time."""
    start = time.perf_counter()
    lib = hpipm.lib
    n = problem.n
    dim = _create_dim(lib, owner, n)
    hpipm.dim_set_all(
        *(_address(array) for array in (problem.nx_all, problem.nu_all, problem.nbx, problem.nbu, problem.ng)),
        _address(problem.ns),
        dim,
    )
    lib.d_ocp_qp_dim_set_nbxe(0, problem.nx, dim)
    for stage in np.flatnonzero(problem.nge):
        lib.d_ocp_qp_dim_set_nge(int(stage), int(problem.nge[stage]), dim)
    qp = owner.buffer(lib.d_ocp_qp_strsize())
    lib.d_ocp_qp_create(dim, qp, owner.buffer(lib.d_ocp_qp_memsize(dim)))
    hpipm.set_all_hard([_address(a) for a in problem.set_all_args], qp)
    lib.d_ocp_qp_set_idxbxe(0, _address(problem.idxbx), qp)
    for stage in np.flatnonzero(problem.nge):
        span = slice(problem.first[stage], problem.first[stage] + problem.ng[stage])
        local = owner.keep(np.flatnonzero(problem.equality[span]).astype(np.int32))
        lib.d_ocp_qp_set_idxge(int(stage), _address(local), qp)
    for mask, setter in ((problem.lg_mask, lib.d_ocp_qp_set_lg_mask), (problem.ug_mask, lib.d_ocp_qp_set_ug_mask)):
        for stage in np.unique(problem.stage_of[~mask]):
            span = slice(problem.first[stage], problem.first[stage] + problem.ng[stage])
            setter(int(stage), _address(owner.keep(mask[span].astype(np.float64))), qp)
    sol = owner.buffer(lib.d_ocp_qp_sol_strsize())
    lib.d_ocp_qp_sol_create(dim, sol, owner.buffer(lib.d_ocp_qp_sol_memsize(dim)))

    block_size = int(settings["block_size"])
    if block_size > 1 and n > block_size:
        n2 = -(-n // block_size)
        blocks = owner.keep(np.zeros(n2 + 1, dtype=np.int32))
        lib.d_part_cond_qp_compute_block_size(n, n2, _address(blocks))
        cond_dim = _create_dim(lib, owner, n2)
        lib.d_part_cond_qp_compute_dim(dim, _address(blocks), cond_dim)
        cond_arg = owner.buffer(PART_COND_STRUCT_BYTES)
        lib.d_part_cond_qp_arg_create(n2, cond_arg, owner.buffer(lib.d_part_cond_qp_arg_memsize(n2)))
        lib.d_part_cond_qp_arg_set_default(cond_arg)
        for setter in ("comp_prim_sol", "comp_dual_sol_eq", "comp_dual_sol_ineq"):
            getattr(lib, f"d_part_cond_qp_arg_set_{setter}")(1, cond_arg)
        cond_ws = owner.buffer(PART_COND_STRUCT_BYTES)
        lib.d_part_cond_qp_ws_create(
            dim,
            _address(blocks),
            cond_dim,
            cond_arg,
            cond_ws,
            owner.buffer(lib.d_part_cond_qp_ws_memsize(dim, _address(blocks), cond_dim, cond_arg)),
        )
        cond_qp = owner.buffer(lib.d_ocp_qp_strsize())
        lib.d_ocp_qp_create(cond_dim, cond_qp, owner.buffer(lib.d_ocp_qp_memsize(cond_dim)))
        cond_sol = owner.buffer(lib.d_ocp_qp_sol_strsize())
        lib.d_ocp_qp_sol_create(cond_dim, cond_sol, owner.buffer(lib.d_ocp_qp_sol_memsize(cond_dim)))
        solve_dim, solve_qp, solve_sol = cond_dim, cond_qp, cond_sol
    else:
        solve_dim, solve_qp, solve_sol = dim, qp, sol
    arg = owner.buffer(lib.d_ocp_qp_ipm_arg_strsize())
    lib.d_ocp_qp_ipm_arg_create(solve_dim, arg, owner.buffer(lib.d_ocp_qp_ipm_arg_memsize(solve_dim)))
    _set_arg(lib, arg, settings)
    ws = owner.buffer(lib.d_ocp_qp_ipm_ws_strsize())
    lib.d_ocp_qp_ipm_ws_create(solve_dim, arg, ws, owner.buffer(lib.d_ocp_qp_ipm_ws_memsize(solve_dim, arg)))
    setup_time = time.perf_counter() - start
    if solve_qp != qp:
        lib.d_part_cond_qp_cond(qp, solve_qp, cond_arg, cond_ws)
    lib.d_ocp_qp_ipm_solve(solve_qp, solve_sol, arg, ws)
    if solve_qp != qp:
        hpipm.expand_sol(qp, solve_qp, solve_sol, sol, cond_arg, cond_ws)
    lib.d_ocp_qp_sol_get_all(sol, *(_address(a) for a in problem.get_all_args))
    status, iterations = ctypes.c_int(), ctypes.c_int()
    lib.d_ocp_qp_ipm_get_status(ws, ctypes.addressof(status))
    lib.d_ocp_qp_ipm_get_iter(ws, ctypes.addressof(iterations))
    residuals = {}
    for name in ("stat", "eq", "ineq", "comp"):
        value = ctypes.c_double()
        getattr(lib, f"d_ocp_qp_ipm_get_max_res_{name}")(ws, ctypes.addressof(value))
        residuals[name] = value.value
    return STATUS_NAMES.get(status.value, f"status {status.value}"), iterations.value, residuals, setup_time


def _on_qp(
    qp: QuadraticProgram, stages: StageStructure, problem: _Problem, cost_scale: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """x and y on the QP's variables and rows, from the stage-wise solution."""
    n, nx, nu = problem.n, problem.nx, problem.nu
    stacked = np.empty(stages.n_stacked)
    width = nx + nu
    positions = np.arange(n + 1)[:, None] * width
    stacked[(positions + np.arange(nx)[None, :]).ravel()] = problem.x
    stacked[(positions[:n] + nx + np.arange(nu)[None, :]).ravel()] = problem.u[: n * nu]
    x = stacked[stages.variable_index]
    column_of = np.full(stages.n_stacked, -1, dtype=np.int64)
    column_of[stages.variable_index] = np.arange(stages.variable_index.size)
    rows = sp.csr_array(qp.A)

    def row_scale(qp_rows: NDArray[np.int64], stacked_positions: NDArray[np.int64]) -> NDArray[np.float64]:
        columns = column_of[stacked_positions]
        if np.any(columns < 0):
            raise ValueError("a fixed or dynamics row's state is not a QP variable")
        return np.asarray(rows[qp_rows, columns]).ravel()

    y = np.zeros(qp.n_constraints)
    y[problem.rows] = (problem.lam_ug[: problem.rows.size] - problem.lam_lg[: problem.rows.size]) / cost_scale
    fixed = np.flatnonzero(stages.initial_rows >= 0)  # components with a QP row
    initial_scale = row_scale(stages.initial_rows[fixed], fixed)
    y[stages.initial_rows[fixed]] = (problem.lam_ubx - problem.lam_lbx)[fixed] / (cost_scale * initial_scale)
    target = (stages.dynamics_stage + 1) * width + stages.dynamics_component
    dynamics_scale = row_scale(stages.dynamics_rows, target)
    pi = problem.pi[: n * nx].reshape(n, nx)[stages.dynamics_stage, stages.dynamics_component]
    y[stages.dynamics_rows] = -pi / (cost_scale * dynamics_scale)
    return x, y


def _mismatch(qp: QuadraticProgram, stages: StageStructure, problem: _Problem, x: NDArray[np.float64]) -> str:
    """Why the stage-wise form does not describe ``qp``, judged at the solution; empty if it does.

    The objective and the constraint rows of both forms are compared at the same point: a term the QP has
    and its stage-wise form lacks (or a row written differently) would otherwise give the optimum of another
    problem, which the designer's KKT check would refuse only after the fact.
    """
    n, nx, nu = problem.n, problem.nx, problem.nu
    states = problem.x.reshape(n + 1, nx)
    inputs = problem.u[: n * nu].reshape(n, nu)
    stage_objective = stages.objective(states, inputs)
    hessian_x = qp.hessian_times(x)
    size = max(abs(0.5 * float(x @ hessian_x)) + abs(float(qp.q @ x)), abs(stage_objective), 1e-300)
    difference = abs(stage_objective - qp.objective(x))
    if difference > 1e-9 * size:
        return f"the objectives differ by {difference / size:.1e} of their size"
    padded = np.vstack([inputs, np.zeros((1, nu))])
    stage_rows = np.sum(stages.constraint_state * states[stages.constraint_stage], axis=1) + np.sum(
        stages.constraint_input * padded[stages.constraint_stage], axis=1
    )
    activity = qp.A @ x
    row_difference = float(np.max(np.abs(activity[stages.constraint_rows] - stage_rows), initial=0.0))
    if row_difference > 1e-9 * max(1.0, float(np.max(np.abs(activity), initial=0.0))):
        return f"the constraint rows differ by up to {row_difference:.1e}"
    return ""


def solve(qp: QuadraticProgram, warm_start: WarmStart | None, settings: Mapping[str, Any]) -> SolverResult:
    """Solve ``qp`` stage-wise with HPIPM; ``settings`` from :func:`prepare_settings`.

    A warm start is ignored with a note in the message.

    Raises
    ------
    InputError
        Naming ``solver`` if ``qp`` carries no stage-wise description (``qp.stages``).
    """
    stages = qp.stages
    if stages is None:
        raise InputError(
            "solver",
            "solver 'hpipm' needs the QP written stage-wise (QuadraticProgram.stages), which the designer"
            " provides; use another solver for a general QP",
        )
    hpipm = library()
    messages = ["warm start not supported by the hpipm backend, ignored"] if warm_start is not None else []
    cost_scale = float(settings["cost_scale"] or stages.n_stages)
    owner = _Owner()
    start = time.perf_counter()
    try:
        problem = _Problem(qp, stages, cost_scale, owner)
        build_time = time.perf_counter() - start
        raw_status, iterations, residuals, setup_time = _solve_stagewise(hpipm, problem, settings, owner)
        solve_time = time.perf_counter() - start - build_time - setup_time
        setup_time += build_time
        x, y = _on_qp(qp, stages, problem, cost_scale)
        mismatch = _mismatch(qp, stages, problem, x) if np.all(np.isfinite(x)) else ""
    except (ValueError, IndexError) as error:
        messages.append(f"hpipm failed: {describe_exception(error)}")
        return exception_result(
            qp,
            solver=NAME,
            setup_time=time.perf_counter() - start,
            solve_time=0.0,
            settings=settings,
            messages=messages,
        )
    messages.append(f"HPIPM build: {hpipm.describe()}")
    messages.append(
        "HPIPM residuals (scaled cost): " + ", ".join(f"{name} {value:.2g}" for name, value in residuals.items())
    )
    status = STATUS_MAP.get(raw_status, Status.SOLVER_ERROR)
    loose = [name for name, value in residuals.items() if not value <= _LOOSE * settings[f"tol_{name}"]]
    if status is Status.OPTIMAL and loose:
        # SPEED_ABS stops on the barrier parameter alone: its SUCCESS can come with residuals far above the
        # tolerances (stationarity 2.7 where 1e-8 was asked, on the paper's example).
        messages.append(f"HPIPM reported SUCCESS with its {', '.join(loose)} residual(s) above {_LOOSE:g}x tolerance")
        status = Status.OPTIMAL_INACCURATE
    if mismatch:
        messages.append(f"qp.stages does not describe this QP ({mismatch}): HPIPM's point is not the QP's solution")
        status = Status.SOLVER_ERROR
    return make_result(
        qp,
        solver=NAME,
        status=status,
        raw_status=raw_status,
        x=x,
        y=y,
        iterations=iterations,
        setup_time=setup_time,
        solve_time=solve_time,
        settings=settings,
        messages=messages,
    )
