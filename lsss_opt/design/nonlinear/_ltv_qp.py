"""One SCP step's QP: the design objective and limits on the time-varying linear system of a
trajectory (:func:`lsss_opt.nonlinear.linearise_trajectory`), sparse, every state a variable.

Variables :math:`w_0..w_K` (K = N + P, the post-roll with the command held) and :math:`u_0..u_N`,
each divided by a typical magnitude. Subject to :math:`w_0 = 0`, :math:`u_0 = 0`,

.. math::

    w_{k+1} = \\Phi_k w_k + \\Gamma^0_k u_k + \\Gamma^1_k u_{k+1} + c_k \\quad (u_k = u_N,\\ k > N),

the shaker at rest at the end when asked, and :math:`|y_\\ell| \\le L_\\ell` (the design limits) at
every sample 1..K and at the points between samples a step's refinement names; minimise

.. math::

    \\sum_j \\frac{w_j}{N \\sigma_j^2} \\sum_{k=1}^{N} (y_j(k) - r_j(k))^2
    + \\frac{\\varepsilon}{N} \\sum_k \\hat u_k^2 + w_s \\sum_k (\\hat u_{k+1} - 2 \\hat u_k + \\hat u_{k-1})^2
    + \\mu \\sum_k (\\hat u_k - \\hat u^{(i)}_k)^2,

the linear design's objective (:mod:`lsss_opt.design._qp`) on the nonlinear target, plus the trust
region's proximal term around the current command :math:`u^{(i)}` (weight :math:`\\mu`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ...nonlinear import NonlinearModel, TrajectoryLinearisation
from ...solvers import QuadraticProgram
from .._qp import command_penalty

__all__ = ["LimitRow", "Objective", "build_step_qp"]


@dataclass(frozen=True)
class Objective:
    """The tracked outputs and the command's penalties.

    Attributes
    ----------
    rows, feedthrough : ndarray
        (n_t, nw), (n_t, nu): each tracked output on the nonlinear model.
    reference : ndarray
        (N, n_t) at samples 1..N [SI].
    weights : ndarray
        :math:`w_j / (N \\sigma_j^2)`.
    input_scale : float
        :math:`\\hat u = u / s` [m].
    regularization, smoothing : float
        :math:`\\varepsilon` and :math:`w_s` on :math:`\\hat u`.
    """

    rows: NDArray[np.float64]
    feedthrough: NDArray[np.float64]
    reference: NDArray[np.float64]
    weights: NDArray[np.float64]
    input_scale: float
    regularization: float
    smoothing: float

    def value(self, outputs: NDArray[np.float64], inputs: NDArray[np.float64]) -> float:
        """The objective of outputs (N, n_t) at samples 1..N and inputs u_0..u_N (N+1, nu)."""
        misfit = float(np.sum(self.weights * np.sum((outputs - self.reference) ** 2, axis=0)))
        scaled = inputs / self.input_scale
        n = scaled.shape[0] - 1
        penalty = self.regularization / n * float(np.sum(scaled[1:] ** 2))
        if self.smoothing > 0:
            padded = np.vstack([np.zeros((1, scaled.shape[1])), scaled, scaled[-1:]])
            penalty += self.smoothing * float(np.sum(np.diff(padded, 2, axis=0) ** 2))
        return misfit + penalty


@dataclass(frozen=True)
class LimitRow:
    """A limited output: its row on the model, feedthrough and design limit [SI]."""

    name: str
    row: NDArray[np.float64]
    feedthrough: NDArray[np.float64]
    limit: float


class _Triplets:
    def __init__(self) -> None:
        self.rows: list[NDArray[np.int64]] = []
        self.cols: list[NDArray[np.int64]] = []
        self.vals: list[NDArray[np.float64]] = []

    def add(self, rows: NDArray[np.int64], cols: NDArray[np.int64], vals: NDArray[np.float64]) -> None:
        self.rows.append(np.ravel(rows))
        self.cols.append(np.ravel(cols))
        self.vals.append(np.ravel(vals))

    def matrix(self, shape: tuple[int, int]) -> sp.csc_array:
        if not self.rows:
            return sp.csc_array(shape)
        return sp.csc_array(
            sp.coo_array((np.concatenate(self.vals), (np.concatenate(self.rows), np.concatenate(self.cols))), shape)
        )


def build_step_qp(
    model: NonlinearModel,
    lin: TrajectoryLinearisation,
    objective: Objective,
    limits: list[LimitRow],
    *,
    n_steps: int,
    state_scale: NDArray[np.float64],
    end_at_rest: bool,
    points: list[tuple[int, int, int]],
    proximal: float,
    trust: float | None = None,
) -> tuple[QuadraticProgram, NDArray[np.float64]]:
    """The step's scaled QP and its variables' scales (x = scale * x_hat).

    Parameters
    ----------
    n_steps
        N: the command's last sample (the post-roll holds it to K).
    points
        Inter-sample rows: (limit index, step k in 0..K-1, substep j in 1..m-1).
    proximal
        :math:`\\mu`.
    trust
        The trust region's radius [m]: :math:`|u_k - u^{(i)}_k| \\le` it, k = 1..N; None for none.
    """
    nw, nu = model.n_states, model.n_inputs
    steps = lin.phi.shape[0]  # K
    n_w, n_u = (steps + 1) * nw, (n_steps + 1) * nu
    scale = np.concatenate([np.tile(state_scale, steps + 1), np.full(n_u, objective.input_scale)])
    n_var = n_w + n_u

    def w_col(k: NDArray[np.int64] | int) -> NDArray[np.int64]:
        return np.asarray(k)[..., None] * nw + np.arange(nw)

    def u_col(k: NDArray[np.int64] | int) -> NDArray[np.int64]:
        return n_w + np.minimum(np.asarray(k), n_steps)[..., None] * nu + np.arange(nu)

    eq = _Triplets()
    rhs: list[NDArray[np.float64]] = []
    count = 0
    # At rest at the start.
    eq.add(np.arange(nw), w_col(0), np.ones(nw))
    eq.add(nw + np.arange(nu), u_col(0), np.ones(nu))
    rhs.append(np.zeros(nw + nu))
    count = nw + nu
    k = np.arange(steps)
    rows = count + k[:, None] * nw + np.arange(nw)  # (K, nw)
    eq.add(rows, w_col(k + 1), np.ones((steps, nw)))
    eq.add(np.repeat(rows[:, :, None], nw, 2), np.repeat(w_col(k)[:, None, :], nw, 1), -lin.phi)
    eq.add(np.repeat(rows[:, :, None], nu, 2), np.repeat(u_col(k)[:, None, :], nw, 1), -lin.gamma_start)
    eq.add(np.repeat(rows[:, :, None], nu, 2), np.repeat(u_col(k + 1)[:, None, :], nw, 1), -lin.gamma_end)
    rhs.append(lin.offset.ravel())
    row_scale = [np.ones(nw + nu), np.tile(1.0 / state_scale, steps)]
    count += steps * nw
    if end_at_rest:
        rest = _rest_rows(model)
        for combination in rest:
            columns = w_col(n_steps)
            nonzero = np.flatnonzero(combination)
            eq.add(np.full(nonzero.size, count), columns[nonzero], combination[nonzero])
            count += 1
        eq.add(count + np.arange(nu), u_col(n_steps), np.ones(nu))
        count += nu
        rhs.append(np.zeros(len(rest) + nu))
        row_scale.append(np.concatenate([[1.0 / _rest_scale(c, state_scale) for c in rest], np.ones(nu)]))
    equality = eq.matrix((count, n_var))
    row_scale_all = np.concatenate(row_scale)
    equality = sp.csc_array(sp.diags(row_scale_all) @ equality @ sp.diags(scale))
    eq_rhs = np.concatenate(rhs) * row_scale_all

    ineq, lower, upper = _limit_rows(model, lin, limits, points, w_col, u_col, steps, n_var)
    ineq = sp.csc_array(ineq @ sp.diags(scale))
    if trust is not None:
        columns = u_col(np.arange(1, n_steps + 1)).ravel()
        box = sp.csc_array(
            sp.coo_array((np.ones(columns.size), (np.arange(columns.size), columns)), (columns.size, n_var))
        )
        current = lin.inputs[1 : n_steps + 1].ravel() / objective.input_scale
        radius = trust / objective.input_scale
        ineq = sp.csc_array(sp.vstack([ineq, box], format="csc"))
        lower = np.concatenate([lower, current - radius])
        upper = np.concatenate([upper, current + radius])
    hessian, gradient = _objective_terms(lin, objective, n_steps, w_col, u_col, n_var, scale, nu)
    if proximal > 0:
        columns = u_col(np.arange(1, n_steps + 1)).ravel()
        current = (lin.inputs[1 : n_steps + 1] / objective.input_scale).ravel()
        hessian = hessian + sp.coo_array((np.full(columns.size, proximal), (columns, columns)), (n_var, n_var))
        gradient[columns] -= proximal * current
    qp = QuadraticProgram(
        P=sp.csc_array(sp.triu(2.0 * hessian, format="csc")),
        q=2.0 * gradient,
        A=sp.csc_array(sp.vstack([equality, ineq], format="csc")),
        l=np.concatenate([eq_rhs, lower]),
        u=np.concatenate([eq_rhs, upper]),
    )
    return qp, scale


def _rest_rows(model: NonlinearModel) -> list[NDArray[np.float64]]:
    """State combinations zero with the shaker at rest: stroke and its velocity, force, controller
    and delay states."""
    names = model.state_names
    combos = []
    for index, name in enumerate(names):
        base = name.rstrip("0123456789_")
        if base.startswith(("force", "lead_state", "pressure_state", "delay")):
            row = np.zeros(len(names))
            row[index] = 1.0
            combos.append(row)
    for shaker, floor in enumerate(model.shaker_floors):
        tag = "" if len(model.shaker_floors) == 1 else str(shaker + 1)
        for moving, building in ((f"x_sa{tag}", f"x{floor}"), (f"v_sa{tag}", f"v{floor}")):
            row = np.zeros(len(names))
            row[names.index(moving)] = 1.0
            row[names.index(building)] = -1.0
            combos.append(row)
    return combos


def _rest_scale(combination: NDArray[np.float64], state_scale: NDArray[np.float64]) -> float:
    return float(np.max(np.abs(combination) * state_scale))


def _limit_rows(model, lin, limits, points, w_col, u_col, steps, n_var):
    """|y| <= L at samples 1..K and at ``points``, each row divided by its limit."""
    triplets = _Triplets()
    lower, upper = [], []
    count = 0
    k = np.arange(1, steps + 1)
    for limit in limits:
        rows = count + np.arange(steps)
        triplets.add(
            np.repeat(rows[:, None], model.n_states, 1), w_col(k), np.tile(limit.row / limit.limit, (steps, 1))
        )
        triplets.add(
            np.repeat(rows[:, None], model.n_inputs, 1), u_col(k), np.tile(limit.feedthrough / limit.limit, (steps, 1))
        )
        lower.append(np.full(steps, -1.0))
        upper.append(np.full(steps, 1.0))
        count += steps
    if points:
        which = np.array(points)
        for index, limit in enumerate(limits):
            chosen = which[which[:, 0] == index]
            if not chosen.size:
                continue
            step, sub = chosen[:, 1], chosen[:, 2] - 1
            theta = lin.fractions[sub]
            rows = count + np.arange(step.size)
            on_w = lin.fine_phi[step, sub].transpose(0, 2, 1) @ limit.row  # (P, nw)
            on_u0 = np.einsum("a,paj->pj", limit.row, lin.fine_gamma_start[step, sub]) + np.outer(
                1 - theta, limit.feedthrough
            )
            on_u1 = np.einsum("a,paj->pj", limit.row, lin.fine_gamma_end[step, sub]) + np.outer(
                theta, limit.feedthrough
            )
            constant = lin.fine_offset[step, sub] @ limit.row
            triplets.add(np.repeat(rows[:, None], model.n_states, 1), w_col(step), on_w / limit.limit)
            triplets.add(np.repeat(rows[:, None], model.n_inputs, 1), u_col(step), on_u0 / limit.limit)
            triplets.add(np.repeat(rows[:, None], model.n_inputs, 1), u_col(step + 1), on_u1 / limit.limit)
            lower.append(-1.0 - constant / limit.limit)
            upper.append(1.0 - constant / limit.limit)
            count += step.size
    matrix = triplets.matrix((count, n_var))
    return matrix, np.concatenate(lower) if lower else np.zeros(0), np.concatenate(upper) if upper else np.zeros(0)


def _objective_terms(lin, objective, n_steps, w_col, u_col, n_var, scale, nu):
    """The scaled Hessian (full, sparse) and gradient of the tracking terms and the command penalty."""
    c, d, wt = objective.rows, objective.feedthrough, objective.weights
    nw = c.shape[1]
    joint = np.hstack([c, d])  # on [w_k; u_k]
    block = joint.T @ (wt[:, None] * joint)  # (nw + nu)^2
    k = np.arange(1, n_steps + 1)
    columns = np.hstack([w_col(k), u_col(k)])  # (N, nw + nu)
    size = nw + nu
    rows_idx = np.repeat(columns[:, :, None], size, 2)
    cols_idx = np.repeat(columns[:, None, :], size, 1)
    values = np.broadcast_to(block, (n_steps, size, size))
    hessian = sp.coo_array((values.ravel(), (rows_idx.ravel(), cols_idx.ravel())), (n_var, n_var))
    gradient = np.zeros(n_var)
    weighted = (objective.reference * wt) @ joint  # (N, nw + nu)
    np.add.at(gradient, columns.ravel(), -weighted.ravel())
    hessian = sp.csc_array(sp.diags(scale) @ hessian @ sp.diags(scale))
    gradient = gradient * scale
    penalty = command_penalty(n_steps, objective.regularization, objective.smoothing)
    for j in range(nu):
        inputs = u_col(np.arange(n_steps + 1))[:, j]
        upper = sp.coo_array((penalty.data, (inputs[penalty.row], inputs[penalty.col])), (n_var, n_var))
        hessian = hessian + upper + sp.triu(upper, 1).T  # command_penalty gives the upper triangle
    return sp.csc_array(hessian), gradient
