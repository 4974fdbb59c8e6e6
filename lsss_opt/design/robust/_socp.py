"""The worst-case robust design as a second-order-cone program, solved by Clarabel.

.. math::

    \\min_{x, t}\\; t + x^T R x \\quad\\text{s.t.}\\quad \\|F_s E_s x - g_s\\|_2^2 \\le t \\;\\; (s = 1..S),
    \\qquad l \\le A x \\le u,

with :math:`\\|F_s x_s - g_s\\|^2 = E_s` scenario s's weighted squared normalised tracking
errors (one row a tracked output and step: :math:`\\sqrt{w_j}\\,(y_j(k) - r_j(k))`), :math:`R`
the command-only regularisation and smoothing of the design QP, :math:`A` the
stacked scenarios' rows (:class:`~._stacked.StackedQP`). Each epigraph constraint is
the second-order cone :math:`\\|(2 (F_s x_s - g_s),\\ t - 1)\\|_2 \\le t + 1`, which
Clarabel takes directly (``SecondOrderConeT``); the QP backends cannot, so
``robust = "worst"`` is solved by Clarabel alone. Like every backend's answer,
Clarabel's is checked by our own residuals (:meth:`WorstCaseProgram._check`, stored as the
result's ``verdict``).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ...solvers import SolverResult, Status, check_solver
from ...solvers.clarabel_ import STATUS_MAP
from .._result import SolveTry
from .._solve import RESCUE_SETTINGS, RoundOutcome

if TYPE_CHECKING:
    from .._qp import DesignQP, TrackedOutputs
    from ._stacked import StackedQP

__all__ = ["WorstCaseProgram", "tracking_factor"]


def tracking_factor(part: DesignQP, tracked: TrackedOutputs) -> tuple[sp.csr_array, NDArray[np.float64]]:
    """:math:`F, g` with :math:`\\|F x - g\\|^2` the scenario's weighted squared tracking errors on its
    scaled variables x: one row :math:`\\sqrt{w_j}\\,(C_j z_k + D_j u_k - r_j(k))` a term j and step k = 1..N
    (:math:`u_k` every shaker's command, :math:`D_j` a row of k feedthroughs)."""
    lifting = part.lifting
    scale = part.variable_scale
    roots = np.sqrt(tracked.weights)
    n_terms = roots.size
    n_commands = lifting.n_inputs
    feedthrough = np.reshape(tracked.feedthrough, (n_terms, n_commands))
    rows, columns, values = [], [], []
    for step in range(1, part.n_steps + 1):
        state_columns, state_map = lifting.state(step)
        coefficients = (tracked.rows @ state_map) * scale[state_columns][None, :] * roots[:, None]
        base = (step - 1) * n_terms
        rows.append(np.repeat(base + np.arange(n_terms), state_columns.size))
        columns.append(np.tile(state_columns, n_terms))
        values.append(coefficients.ravel())
        input_columns = lifting.input_columns(step)
        rows.append(np.repeat(base + np.arange(n_terms), n_commands))
        columns.append(np.tile(input_columns, n_terms))
        values.append((feedthrough * scale[input_columns][None, :] * roots[:, None]).ravel())
    shape = (part.n_steps * n_terms, lifting.n_variables)
    factor = sp.csr_array((np.concatenate(values), (np.concatenate(rows), np.concatenate(columns))), shape=shape)
    target = (tracked.reference * roots[None, :]).ravel()
    return factor, target


class WorstCaseProgram:
    """The epigraph SOCP of a :class:`~._stacked.StackedQP` (see the module docstring)."""

    def __init__(self, stacked: StackedQP, tracked: list[TrackedOutputs]) -> None:
        from ._stacked import _symmetric

        self.stacked = stacked
        self.factors = []
        for part, terms, selector in zip(stacked.parts, tracked, stacked.selectors, strict=True):
            factor, target = tracking_factor(part, terms)
            self.factors.append((sp.csr_array(factor @ selector), target))
        first = stacked.parts[0]
        local_factor, _ = tracking_factor(first, tracked[0])
        command_only = _symmetric(first.hessian) - local_factor.T @ local_factor
        selector = stacked.selectors[0]
        self.command_cost = sp.csc_array(selector.T @ command_only @ selector)
        stray = np.abs(self.command_cost[stacked.n_inputs :, :]).max() if self.command_cost.nnz else 0.0
        if stray > 1e-8 * max(float(np.abs(self.command_cost).max()), 1e-300):
            raise ValueError("the design QP's objective has terms beyond tracking, regularisation and smoothing")
        self.n_variables = stacked.n_variables + 1  # and t

    def _data(self) -> tuple[Any, ...]:
        rows, lower, upper, _ = self.stacked.rows()
        n = self.stacked.n_variables
        equal = lower == upper
        finite_upper = ~equal & np.isfinite(upper)
        finite_lower = ~equal & np.isfinite(lower)
        pad = sp.csr_array((0, 1))
        blocks = [
            sp.hstack([rows[equal], sp.csr_array((int(equal.sum()), 1))]),
            sp.hstack([rows[finite_upper], sp.csr_array((int(finite_upper.sum()), 1))]),
            sp.hstack([-rows[finite_lower], sp.csr_array((int(finite_lower.sum()), 1))]),
        ]
        vector = [upper[equal], upper[finite_upper], -lower[finite_lower]]
        from clarabel import NonnegativeConeT, SecondOrderConeT, ZeroConeT

        cones = [ZeroConeT(int(equal.sum())), NonnegativeConeT(int(finite_upper.sum() + finite_lower.sum()))]
        t_column = sp.csr_array(([-1.0], ([0], [0])), shape=(1, 1))
        for factor, target in self.factors:
            m = factor.shape[0]
            blocks += [sp.hstack([sp.csr_array((1, n)), t_column]), sp.hstack([-factor, sp.csr_array((m, 1))])]
            vector += [np.zeros(1), -target]
            cones.append(SecondOrderConeT(m + 1))
        del pad
        matrix = sp.csc_matrix(sp.vstack(blocks, format="csc"))
        tau = sp.csc_array(([2.0], ([0], [0])), shape=(1, 1))
        hessian = sp.block_diag([2.0 * self.command_cost, tau], format="csc")
        linear = np.zeros(n + 1)
        return sp.csc_matrix(sp.triu(hessian, format="csc")), linear, matrix, np.concatenate(vector), cones

    def solve_round(self, round_number: int, say: Callable[[str], None], settings: dict[str, Any]) -> RoundOutcome:
        """Clarabel on the SOCP as it stands (inter-sample rows included): with the given settings,
        then, where our residuals do not confirm its point, once more with the design's rescue
        settings (a larger static regularisation, unless set): two shakers' worst case on the
        paper's building stopped at NumericalError with the defaults and solved with it."""
        check_solver("clarabel", settings)
        first = self._solve_once(round_number, say, settings)
        rescue = {key: value for key, value in RESCUE_SETTINGS["clarabel"].items() if key not in settings}
        if first.confirmed or not rescue:
            return first
        say(f"  not confirmed: solving again with {rescue}")
        second = self._solve_once(round_number, say, {**settings, **rescue})
        return RoundOutcome(second.result, second.confirmed, [*first.tries, *second.tries])

    def _solve_once(self, round_number: int, say: Callable[[str], None], settings: dict[str, Any]) -> RoundOutcome:
        import clarabel

        say(f"solving the worst-case SOCP with clarabel (round {round_number})...")
        start = time.perf_counter()
        hessian, linear, matrix, vector, cones = self._data()
        options = clarabel.DefaultSettings()
        options.verbose = False
        for name, value in settings.items():
            setattr(options, name, value)
        solver = clarabel.DefaultSolver(hessian, linear, matrix, vector, cones, options)
        setup = time.perf_counter() - start
        solution = solver.solve()
        solve_time = time.perf_counter() - start - setup
        raw = str(solution.status).split(".")[-1]
        status = STATUS_MAP.get(raw, Status.SOLVER_ERROR)
        x = np.asarray(solution.x, dtype=float) if status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE) else None
        result = SolverResult(
            solver="clarabel",
            status=status,
            raw_status=raw,
            x=x,
            y=None,
            objective=float(solution.obj_val) if x is not None else float("nan"),
            iterations=int(solution.iterations),
            setup_time=setup,
            solve_time=solve_time,
            settings=dict(settings),
            message="worst-case epigraph SOCP",
        )
        checked = self._check(result, hessian, linear, matrix, np.asarray(solution.z, dtype=float))
        result = dataclasses.replace(result, verdict=checked)  # the SOCP's, not a QP's: stored with its point
        # AlmostSolved counts where our own residuals confirm the point (see _robust._solve_round).
        confirmed = status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE) and result.accurate
        say(f"  {raw} after {result.iterations} iterations, {setup + solve_time:.2f} s")
        if confirmed and status is not Status.OPTIMAL:
            say(f"  {raw}: our residuals confirm the point (primal {checked['primal']:.1e})")
            result = dataclasses.replace(result, status=Status.OPTIMAL)
        entry = SolveTry(
            round=round_number,
            solver="clarabel",
            settings={"cones": "second-order", **settings},
            raw_status=raw,
            status=status,
            iterations=result.iterations,
            setup_time=setup,
            solve_time=solve_time,
            confirmed=bool(confirmed),
            residuals=checked,
        )
        return RoundOutcome(result, bool(confirmed), [entry])

    def _check(
        self,
        result: SolverResult,
        hessian: sp.csc_matrix,
        linear: NDArray[np.float64],
        matrix: sp.csc_matrix,
        duals: NDArray[np.float64],
    ) -> dict[str, float]:
        """Our own residuals: the stacked rows' largest violation, the epigraph cones' (relative),
        and the relative stationarity :math:`\\|P x + q + A^T z\\|_\\infty` of Clarabel's point."""
        x = result.x
        if x is None:
            return {"primal": float("inf")}
        rows, lower, upper, _ = self.stacked.rows()
        activity = rows @ x[:-1]
        primal = float(np.max(np.concatenate([activity - upper, lower - activity, [0.0]])))
        tau = float(x[-1])
        for factor, target in self.factors:
            error = float(np.linalg.norm(factor @ x[:-1] - target))
            primal = max(primal, (error - tau) / max(error, 1e-12))
        full = hessian + hessian.T - sp.diags(hessian.diagonal())
        gradient = full @ x + linear
        stationarity = gradient + matrix.T @ duals
        scale = max(float(np.max(np.abs(gradient))), 1.0)
        return {"primal": primal, "stationarity": float(np.max(np.abs(stationarity))) / scale}

    def residuals(self, result: SolverResult) -> dict[str, float]:
        """The residuals stored with a round's result (see :meth:`_check`)."""
        return result.verdict if result.verdict is not None else {"primal": float("inf")}
