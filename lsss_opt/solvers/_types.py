"""Data types shared by every solver backend: the problem, the warm start, the result."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError, LsssError
from ._stages import StageStructure

__all__ = [
    "PRIMAL_TOLERANCE",
    "STATIONARITY_TOLERANCE",
    "QuadraticProgram",
    "SolverNotInstalledError",
    "SolverResult",
    "StageStructure",
    "Status",
    "WarmStart",
    "confirms",
]

#: Largest scaled constraint violation and relative stationarity (dual) residual accepted
#: as an optimum, whatever the solver says (:meth:`SolverResult.residuals`).
PRIMAL_TOLERANCE = 1e-5
STATIONARITY_TOLERANCE = 1e-4


class SolverNotInstalledError(LsssError):
    """The requested solver's Python package cannot be imported.

    The message names the package and the ``pip install`` command that provides it.
    """


class Status(str, Enum):
    """Outcome of a solve, the same for every backend.

    Each backend maps its own status codes onto these; the solver's own text is
    kept in :attr:`SolverResult.raw_status`.
    """

    OPTIMAL = "optimal"
    OPTIMAL_INACCURATE = "optimal_inaccurate"
    PRIMAL_INFEASIBLE = "primal_infeasible"
    DUAL_INFEASIBLE = "dual_infeasible"
    MAX_ITERATIONS = "max_iterations"
    TIME_LIMIT = "time_limit"
    NUMERICAL_ERROR = "numerical_error"
    SOLVER_ERROR = "solver_error"


def _vector(value: ArrayLike, name: str) -> NDArray[np.float64]:
    try:
        vector = np.array(value, dtype=np.float64).reshape(-1) if np.ndim(value) <= 1 else None
    except (TypeError, ValueError) as error:
        raise InputError(name, f"expected a vector of numbers, got {type(value).__name__} ({error})") from None
    if vector is None:
        raise InputError(name, f"expected a vector, got an array of shape {np.shape(value)}")
    vector.flags.writeable = False
    return vector


def _matrix(value: Any, name: str) -> sp.csc_array:
    try:
        matrix = sp.csc_array(value, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise InputError(name, f"expected a 2-D matrix, got {type(value).__name__} ({error})") from None
    if matrix.ndim != 2:
        raise InputError(name, f"expected a 2-D matrix, got {matrix.ndim} dimensions")
    matrix.sum_duplicates()
    matrix.sort_indices()
    if not np.all(np.isfinite(matrix.data)):
        raise InputError(name, "holds a non-finite entry (nan or inf)")
    return matrix


@dataclass(frozen=True)
class QuadraticProgram:
    """A convex quadratic program in OSQP form.

    .. math::

        \\min_x \\tfrac12 x^T P x + q^T x \\quad \\text{subject to} \\quad l \\le A x \\le u,

    rows with :math:`l_i = u_i` being equalities and infinite bounds absent limits.

    Parameters
    ----------
    P : scipy.sparse.csc_array
        Hessian, shape (n, n), symmetric positive semidefinite. Give the full
        symmetric matrix or its upper triangle; the upper triangle is stored.
    q : ndarray
        Linear cost, shape (n,).
    A : scipy.sparse.csc_array
        Constraint matrix, shape (m, n); m may be 0.
    l : ndarray
        Lower bounds, shape (m,); ``-inf`` where a row has none.
    u : ndarray
        Upper bounds, shape (m,); ``+inf`` where a row has none.
    stages : StageStructure or None
        Optionally, the same problem written stage-wise (an optimal-control
        problem), for structure-exploiting backends (``hpipm``); the others ignore it.

    Raises
    ------
    InputError
        Naming ``qp.<field>`` for a shape mismatch, a non-finite entry in P, q or
        A, a P that is neither symmetric nor upper triangular, a nan bound, an
        equality at infinity or a row with :math:`l_i > u_i`; ``qp.stages`` for a
        stage-wise description that does not cover every variable and row.
    """

    P: sp.csc_array
    q: NDArray[np.float64]
    A: sp.csc_array
    l: NDArray[np.float64]  # noqa: E741 - OSQP's name for the lower bounds, kept so the form reads as OSQP's
    u: NDArray[np.float64]
    stages: StageStructure | None = None

    def __post_init__(self) -> None:
        hessian = _matrix(self.P, "qp.P")
        cost = _vector(self.q, "qp.q")
        constraints = _matrix(self.A, "qp.A")
        lower = _vector(self.l, "qp.l")
        upper = _vector(self.u, "qp.u")
        if hessian.shape[0] != hessian.shape[1]:
            raise InputError("qp.P", f"expected a square matrix, got shape {hessian.shape}")
        n = hessian.shape[0]
        if cost.shape != (n,):
            raise InputError("qp.q", f"expected shape ({n},) to match P of shape {hessian.shape}, got {cost.shape}")
        if not np.all(np.isfinite(cost)):
            raise InputError("qp.q", "holds a non-finite entry (nan or inf)")
        if constraints.shape[1] != n:
            raise InputError(
                "qp.A", f"expected {n} columns to match P of shape {hessian.shape}, got {constraints.shape}"
            )
        m = constraints.shape[0]
        for name, bound in (("qp.l", lower), ("qp.u", upper)):
            if bound.shape != (m,):
                raise InputError(
                    name, f"expected shape ({m},) to match A of shape {constraints.shape}, got {bound.shape}"
                )
            if np.any(np.isnan(bound)):
                raise InputError(name, f"holds nan at rows {np.flatnonzero(np.isnan(bound)).tolist()}")
        if np.any(lower == np.inf):
            raise InputError("qp.l", f"is +inf at rows {np.flatnonzero(lower == np.inf).tolist()}")
        if np.any(upper == -np.inf):
            raise InputError("qp.u", f"is -inf at rows {np.flatnonzero(upper == -np.inf).tolist()}")
        if np.any(lower > upper):
            rows = np.flatnonzero(lower > upper)
            raise InputError(
                "qp.l", f"exceeds qp.u at rows {rows[:10].tolist()} (e.g. {lower[rows[0]]} > {upper[rows[0]]})"
            )
        if sp.tril(hessian, k=-1).nnz:
            # Below-diagonal entries mean a full matrix was given: it must be symmetric for its upper triangle to
            # stand for it.
            asymmetry = abs(hessian - hessian.T).max()
            scale = abs(hessian).max()
            if asymmetry > 1e-12 * scale:
                raise InputError(
                    "qp.P", f"is not symmetric (max |P - P^T| = {asymmetry:.3g}); give it in full or its upper triangle"
                )
            hessian = sp.csc_array(sp.triu(hessian, format="csc"))
        object.__setattr__(self, "P", hessian)
        object.__setattr__(self, "q", cost)
        object.__setattr__(self, "A", constraints)
        object.__setattr__(self, "l", lower)
        object.__setattr__(self, "u", upper)
        if self.stages is not None:
            if not isinstance(self.stages, StageStructure):
                raise InputError("qp.stages", f"expected a StageStructure or None, got {type(self.stages).__name__}")
            self.stages.check_rows(n, m)

    @property
    def n_variables(self) -> int:
        """Number of variables n."""
        return int(self.P.shape[0])

    @property
    def n_constraints(self) -> int:
        """Number of rows m of A."""
        return int(self.A.shape[0])

    @property
    def equality_rows(self) -> NDArray[np.bool_]:
        """Mask of the rows with :math:`l_i = u_i`, shape (m,)."""
        return self.l == self.u

    @property
    def has_inequalities(self) -> bool:
        """Whether any row other than an equality has a finite bound."""
        inequality = ~self.equality_rows
        return bool(np.any(inequality & (np.isfinite(self.l) | np.isfinite(self.u))))

    def full_hessian(self) -> sp.csc_array:
        """The symmetric P (both triangles) rebuilt from the stored upper triangle."""
        return sp.csc_array(self.P + self.P.T - sp.diags_array(self.P.diagonal(), format="csc"))

    def hessian_times(self, x: ArrayLike) -> NDArray[np.float64]:
        """:math:`P x` with the symmetric P, from the stored upper triangle (no full copy of P)."""
        point = np.asarray(x, dtype=np.float64)
        return self.P @ point + self.P.T @ point - self.P.diagonal() * point

    def gradient(self, x: ArrayLike) -> NDArray[np.float64]:
        """:math:`P x + q`, the objective's gradient at ``x``."""
        return self.hessian_times(x) + self.q

    def objective(self, x: ArrayLike) -> float:
        """:math:`\\tfrac12 x^T P x + q^T x` at ``x``."""
        point = np.asarray(x, dtype=np.float64)
        return float(0.5 * point @ self.hessian_times(point) + self.q @ point)


@dataclass(frozen=True)
class WarmStart:
    """Starting point for solvers that take one.

    Attributes
    ----------
    x : ndarray or None
        Primal guess, shape (n,).
    y : ndarray or None
        Dual guess for the rows of A, shape (m,), in the sign convention of
        :attr:`SolverResult.y`.
    """

    x: NDArray[np.float64] | None = None
    y: NDArray[np.float64] | None = None

    def checked(self, qp: QuadraticProgram) -> WarmStart:
        """This warm start as float vectors, checked against the shapes of ``qp``.

        Raises
        ------
        InputError
            Naming ``warm_start.x`` or ``warm_start.y`` for a wrong shape or a non-finite entry.
        """
        vectors = {}
        for name, value, size in (("x", self.x, qp.n_variables), ("y", self.y, qp.n_constraints)):
            if value is None:
                vectors[name] = None
                continue
            vector = _vector(value, f"warm_start.{name}")
            if vector.shape != (size,):
                raise InputError(f"warm_start.{name}", f"expected shape ({size},), got {vector.shape}")
            if not np.all(np.isfinite(vector)):
                raise InputError(f"warm_start.{name}", "holds a non-finite entry (nan or inf)")
            vectors[name] = vector
        return WarmStart(**vectors)


@dataclass(frozen=True)
class SolverResult:
    """What one solve returned, in the same form for every backend.

    Attributes
    ----------
    solver : str
        Registry name of the backend, e.g. ``"clarabel"`` or ``"cvxpy:SCS"``.
    status : Status
        Outcome, mapped from the solver's own status.
    raw_status : str
        The solver's own status text, unchanged.
    x : ndarray or None
        Primal solution, shape (n,): the solution, or the last iterate when the
        solver stopped at an iteration or time limit; None when there is none
        (infeasible, unbounded, failed).
    y : ndarray or None
        Duals of the rows of A, shape (m,), in OSQP's sign convention
        (:math:`P x + q + A^T y = 0`): :math:`y_i > 0` where the upper bound
        :math:`A_i x = u_i` is active, :math:`y_i < 0` where the lower bound is,
        0 on inactive rows; free in sign on equality rows. None alongside x.
    objective : float or None
        :math:`\\tfrac12 x^T P x + q^T x` recomputed from x (not the solver's figure).
    iterations : int or None
        Iterations the solver reports; None if it reports none.
    setup_time : float
        Wall-clock time of the set-up (data conversion, factorisation set-up,
        modelling) measured around the solver's set-up call [s].
    solve_time : float
        Wall-clock time of the solve call [s].
    settings : dict
        The settings passed to the solver: the backend's defaults merged with the user's.
    message : str
        Anything worth telling, e.g. that a warm start was ignored or the text of a solver exception.
    """

    solver: str
    status: Status
    raw_status: str
    x: NDArray[np.float64] | None
    y: NDArray[np.float64] | None
    objective: float | None
    iterations: int | None
    setup_time: float
    solve_time: float
    settings: dict[str, Any]
    message: str = ""
    verdict: dict[str, float] | None = field(default=None, compare=False, repr=False)

    def residuals(self, qp: QuadraticProgram) -> dict[str, float]:
        """Our own check of this point on ``qp``, as qpsolvers' ``Solution`` has it (never the
        backend's own figures): ``primal``, the largest constraint violation
        :math:`\\max(\\max(Ax - u, l - Ax), 0)` (relative to a bound where the rows are scaled by
        it, as the design's are); with duals, ``stationarity``, the dual residual
        :math:`\\|P x + q + A^T y\\|_\\infty / \\max(\\|P x + q\\|_\\infty, \\|q\\|_\\infty)`, and
        ``gap``, the relative duality gap
        :math:`|x^T P x + q^T x + u^T y^+ + l^T y^-| / \\max(|x^T P x|, |q^T x|, |u^T y^+|, |l^T y^-|)`
        (reported; :func:`confirms` decides on the first two). ``primal`` is inf without a point."""
        x = self.x
        if x is None:
            return {"primal": float("inf")}
        activity = qp.A @ x
        primal = float(np.max(np.concatenate([activity - qp.u, qp.l - activity, [0.0]])))
        values = {"primal": primal}
        if self.y is not None:
            gradient = qp.gradient(x)
            stationarity = gradient + qp.A.T @ self.y
            scale = max(float(np.max(np.abs(gradient))), float(np.max(np.abs(qp.q))), 1e-12)
            values["stationarity"] = float(np.max(np.abs(stationarity))) / scale
            values["gap"] = _duality_gap(qp, x, self.y)
        return values

    def checked(self, qp: QuadraticProgram) -> SolverResult:
        """This result with its verdict on ``qp`` (:meth:`residuals`) computed once and stored."""
        return replace(self, verdict=self.residuals(qp))

    @property
    def accurate(self) -> bool:
        """Whether the stored verdict (:meth:`checked`) confirms an optimum (:func:`confirms`);
        False when none was computed."""
        return self.verdict is not None and confirms(self.verdict)


def confirms(residuals: dict[str, float]) -> bool:
    """Whether residuals (:meth:`SolverResult.residuals`) confirm an optimum: the point within
    :data:`PRIMAL_TOLERANCE` of every row and, with duals, stationary within
    :data:`STATIONARITY_TOLERANCE`."""
    return residuals["primal"] <= PRIMAL_TOLERANCE and residuals.get("stationarity", 0.0) <= STATIONARITY_TOLERANCE


def _duality_gap(qp: QuadraticProgram, x: NDArray[np.float64], y: NDArray[np.float64]) -> float:
    """The relative duality gap of (x, y) (see :meth:`SolverResult.residuals`); rows without the
    bound a multiplier's sign points at count zero (their multiplier should be)."""
    upper = np.where((y > 0) & np.isfinite(qp.u), qp.u, 0.0) @ np.maximum(y, 0.0)
    lower = np.where((y < 0) & np.isfinite(qp.l), qp.l, 0.0) @ np.minimum(y, 0.0)
    curvature = float(x @ qp.hessian_times(x))
    linear = float(qp.q @ x)
    scale = max(abs(curvature), abs(linear), abs(float(upper)), abs(float(lower)), 1e-12)
    return abs(curvature + linear + float(upper) + float(lower)) / scale
