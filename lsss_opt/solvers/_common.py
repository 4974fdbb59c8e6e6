"""Helpers shared by the backend adapters: settings checks, row splitting, result assembly."""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ._types import QuadraticProgram, SolverNotInstalledError, SolverResult, Status

__all__ = [
    "SOLUTION_STATUSES",
    "RowSplit",
    "describe_exception",
    "exception_result",
    "make_result",
    "merge_settings",
    "not_installed",
    "split_rows",
]

#: Statuses whose x is worth returning: a solution, or the last iterate at a limit.
SOLUTION_STATUSES = frozenset({Status.OPTIMAL, Status.OPTIMAL_INACCURATE, Status.MAX_ITERATIONS, Status.TIME_LIMIT})


@dataclass(frozen=True)
class RowSplit:
    """Indices of the rows of A by kind: equalities, finite upper bounds, finite lower bounds.

    A two-sided row appears in both ``upper`` and ``lower``; a row with no finite
    bound appears in none.
    """

    equality: NDArray[np.intp]
    upper: NDArray[np.intp]
    lower: NDArray[np.intp]


def split_rows(qp: QuadraticProgram) -> RowSplit:
    """Split the rows of ``qp.A`` into equalities and finite one-sided limits."""
    equality = qp.equality_rows
    return RowSplit(
        equality=np.flatnonzero(equality),
        upper=np.flatnonzero(~equality & np.isfinite(qp.u)),
        lower=np.flatnonzero(~equality & np.isfinite(qp.l)),
    )


def merge_settings(
    solver: str, user: Mapping[str, Any], allowed: Iterable[str], defaults: Mapping[str, Any]
) -> dict[str, Any]:
    """The defaults updated with the user's settings, after checking every name.

    Raises
    ------
    InputError
        Naming ``settings.<name>`` for the first name not in ``allowed``.
    """
    allowed = sorted(set(allowed))
    for name in user:
        if name not in allowed:
            raise InputError(f"settings.{name}", f"unknown setting for {solver}; expected one of {', '.join(allowed)}")
    return {**defaults, **user}


def not_installed(solver: str, package: str, command: str) -> SolverNotInstalledError:
    """The error for a solver whose package does not import."""
    return SolverNotInstalledError(f"solver '{solver}' needs the {package} package: {command}")


def describe_exception(error: BaseException) -> str:
    """One line naming an exception's type and text, for :attr:`SolverResult.message`."""
    text = str(error).strip()
    return f"{type(error).__name__}: {text}" if text else type(error).__name__


def _finite_or_none(vector: ArrayLike | None, size: int) -> NDArray[np.float64] | None:
    if vector is None:
        return None
    array = np.array(vector, dtype=np.float64).reshape(-1)
    if array.shape != (size,) or not np.all(np.isfinite(array)):
        return None
    return array


def make_result(
    qp: QuadraticProgram,
    *,
    solver: str,
    status: Status,
    raw_status: str,
    x: ArrayLike | None,
    y: ArrayLike | None,
    iterations: int | None,
    setup_time: float,
    solve_time: float,
    settings: Mapping[str, Any],
    messages: Iterable[str] = (),
) -> SolverResult:
    """Assemble a :class:`SolverResult`, keeping x and y only where they mean a solution.

    Infeasibility and unboundedness certificates, which some solvers leave in
    their x and y, are dropped with every status outside :data:`SOLUTION_STATUSES`;
    so are non-finite vectors. The objective is recomputed from x.
    """
    notes = [message for message in messages if message]
    if status in SOLUTION_STATUSES:
        primal = _finite_or_none(x, qp.n_variables)
        dual = _finite_or_none(y, qp.n_constraints) if primal is not None else None
        if primal is None and x is not None:
            notes.append("the solver's x is not a finite vector of the right size; dropped")
    else:
        primal = dual = None
    return SolverResult(
        solver=solver,
        status=status,
        raw_status=raw_status,
        x=primal,
        y=dual,
        objective=None if primal is None else qp.objective(primal),
        iterations=None if iterations is None else int(iterations),
        setup_time=float(setup_time),
        solve_time=float(solve_time),
        settings=dict(settings),
        message="; ".join(notes),
    )


def exception_result(
    qp: QuadraticProgram,
    *,
    solver: str,
    setup_time: float,
    solve_time: float,
    settings: Mapping[str, Any],
    messages: Iterable[str],
    status: Status = Status.SOLVER_ERROR,
    raw_status: str = "exception",
) -> SolverResult:
    """The result of a solver that raised: no x or y, the text kept (``SOLVER_ERROR`` unless told)."""
    return make_result(
        qp,
        solver=solver,
        status=status,
        raw_status=raw_status,
        x=None,
        y=None,
        iterations=None,
        setup_time=setup_time,
        solve_time=solve_time,
        settings=settings,
        messages=messages,
    )
