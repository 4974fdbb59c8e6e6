"""Direct KKT solve with SciPy's sparse LU, for problems with equality rows only.

Without inequality limits the optimality conditions are linear,

.. math::

    \\begin{bmatrix} P & A_{eq}^T \\\\ A_{eq} & 0 \\end{bmatrix}
    \\begin{bmatrix} x \\\\ y \\end{bmatrix} =
    \\begin{bmatrix} -q \\\\ b \\end{bmatrix},

whose y already is in OSQP's convention (:math:`P x + q + A^T y = 0`). The
system is factored once by :func:`scipy.sparse.linalg.splu` and the solution
improved by one step of iterative refinement.
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError
from ._common import describe_exception, make_result, merge_settings, split_rows
from ._info import BackendInfo
from ._types import QuadraticProgram, SolverResult, Status, WarmStart

__all__ = ["INFO", "NAME", "PERMC_SPECS", "RESIDUAL_TOLERANCE", "check_installed", "prepare_settings", "solve"]

NAME = "scipy"

#: Not in the design's chain (it takes no inequalities): the design's polish of a point with no limit active.
INFO = BackendInfo(name=NAME, distribution="scipy", benchmark="equality")

#: Column orderings :func:`scipy.sparse.linalg.splu` accepts.
PERMC_SPECS = ("COLAMD", "MMD_AT_PLUS_A", "MMD_ATA", "NATURAL")

#: Largest relative KKT residual, after refinement, still reported as optimal.
RESIDUAL_TOLERANCE = 1e-8

_DEFAULTS: dict[str, Any] = {"permc_spec": "COLAMD"}


def check_installed() -> None:
    """SciPy is a core dependency: nothing to check."""


def prepare_settings(user: Mapping[str, Any]) -> dict[str, Any]:
    """Settings of the direct solve: only ``permc_spec`` (default ``"COLAMD"``), splu's column ordering.

    Raises
    ------
    InputError
        Naming ``settings.<name>`` for any other name or a ``permc_spec`` not in :data:`PERMC_SPECS`.
    """
    merged = merge_settings(NAME, user, _DEFAULTS, _DEFAULTS)
    if merged["permc_spec"] not in PERMC_SPECS:
        raise InputError(
            "settings.permc_spec", f"expected one of {', '.join(PERMC_SPECS)}, got {merged['permc_spec']!r}"
        )
    return merged


def solve(qp: QuadraticProgram, warm_start: WarmStart | None, settings: Mapping[str, Any]) -> SolverResult:
    """Solve an equality-constrained ``qp`` by a sparse LU of its KKT matrix.

    Raises
    ------
    InputError
        Naming ``solver`` if ``qp`` has inequality limits.
    """
    if qp.has_inequalities:
        count = int(np.count_nonzero(~qp.equality_rows & (np.isfinite(qp.l) | np.isfinite(qp.u))))
        raise InputError(
            "solver",
            f"solver 'scipy' solves only problems without inequality limits, and {count} rows have one;"
            " use clarabel, osqp or piqp",
        )
    messages = ["a direct solve takes no warm start, ignored"] if warm_start is not None else []
    rows = split_rows(qp)
    n = qp.n_variables
    start = time.perf_counter()
    equality = qp.A[rows.equality]
    kkt = sp.csc_array(sp.bmat([[qp.full_hessian(), equality.T], [equality, None]], format="csc"))
    rhs = np.concatenate([-qp.q, qp.u[rows.equality]])
    setup_time = time.perf_counter() - start

    def result(status: Status, raw_status: str, solution: np.ndarray | None, note: str = "") -> SolverResult:
        y = None
        if solution is not None:
            y = np.zeros(qp.n_constraints)
            y[rows.equality] = solution[n:]
        return make_result(
            qp,
            solver=NAME,
            status=status,
            raw_status=raw_status,
            x=None if solution is None else solution[:n],
            y=y,
            iterations=None,
            setup_time=setup_time,
            solve_time=time.perf_counter() - start,
            settings=settings,
            messages=[*messages, note],
        )

    start = time.perf_counter()
    try:
        factor = spla.splu(kkt, permc_spec=settings["permc_spec"])
    except RuntimeError as error:
        # splu raises RuntimeError for an exactly singular matrix: dependent equality rows, or a P singular on
        # their null space (an unbounded problem, or one without a unique solution).
        return result(
            Status.NUMERICAL_ERROR,
            "singular KKT matrix",
            None,
            f"the KKT matrix is singular ({describe_exception(error)}): dependent equality rows, or P singular on"
            " their null space",
        )
    solution = factor.solve(rhs)
    solution = solution + factor.solve(rhs - kkt @ solution)
    residual = float(np.linalg.norm(kkt @ solution - rhs))
    scale = float(spla.norm(kkt, np.inf) * np.linalg.norm(solution) + np.linalg.norm(rhs)) or 1.0
    if not np.all(np.isfinite(solution)) or residual > RESIDUAL_TOLERANCE * scale:
        return result(
            Status.NUMERICAL_ERROR,
            "large KKT residual",
            None,
            f"relative KKT residual {residual / scale:.2g} after refinement: the KKT matrix is (nearly) singular",
        )
    return result(Status.OPTIMAL, "solved", solution)
