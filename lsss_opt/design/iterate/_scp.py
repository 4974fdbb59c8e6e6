"""Commands on a yielding building by sequential convex programming (Gauss-Newton with a line search),
for the iteration on yielding plants (:mod:`._yielding`). The design's own SCP
(:func:`lsss_opt.design.nonlinear.design_nonlinear`) aims at the model alone; an iteration's step
carries the run's error into every tracked output and every limit (time-varying offsets), which is
what this one adds, on the same trajectory linearisation.

Each step linearises the coupled nonlinear model along the current command's trajectory
(:func:`lsss_opt.nonlinear.linearise_trajectory`: the shaker's equations exact, the hysteresis
linearised, a time-varying system :math:`w_{k+1} = \\Phi_k w_k + \\Gamma^0_k u_k + \\Gamma^1_k u_{k+1} + c_k`)
and solves the convex QP on it (lifted and sparse, the states as variables, solved by PIQP or Clarabel):

.. math::

    \\min_u \\sum_t \\omega_t \\sum_{k=1}^N (y_{t,k}(u) + e_{t,k} - r_{t,k})^2
    + \\frac{\\rho}{N} \\sum_k \\left(\\frac{u_k - u^{old}_k}{L_s}\\right)^2
    + \\frac{\\lambda}{N} \\sum_k \\left(\\frac{\\Delta^2 u_k}{L_s}\\right)^2
    \\quad \\text{s.t.} \\quad |y_{\\ell,k}(u) + e_{\\ell,k}| \\le \\bar L_\\ell,\\; u_0 = u_N = 0,

with :math:`\\omega_t = 1 / \\sum_k r_{t,k}^2` (Eq. 28's normalisation), :math:`e` a carried model error
(the iteration's; zero for a design) and :math:`\\bar L_\\ell` the design limits. The step to the QP's
command is accepted where the nonlinear misfit (played through :func:`~lsss_opt.nonlinear.play_nonlinear`)
falls, else halved (a line search on the true nonlinear misfit). Limits are held at the samples and,
where the nonlinear prediction exceeds one between them, at those points too (rows from the
linearisation's inter-sample maps, kept for every later step).
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ...nonlinear import (
    NonlinearModel,
    NonlinearResponse,
    TrajectoryLinearisation,
    linearise_trajectory,
    play_nonlinear,
)
from ...solvers import QuadraticProgram, Status, available_solvers, solve_qp

__all__ = ["ScpProblem", "ScpResult", "fine_peaks", "misfit", "scp_command"]

#: Relative decrease of the misfit below which the steps stop [-].
SCP_TOLERANCE = 0.01
#: Halvings of a step in the line search.
MAX_HALVINGS = 3
#: Re-solves of one step with inter-sample rows added where the prediction exceeds a limit.
MAX_INTERSAMPLE_ROUNDS = 2
#: Integrator steps a design step of the final check of the limits.
VERIFY_SUBSTEPS = 8
#: A predicted peak counts as over its design limit beyond this fraction of it [-].
LIMIT_SLACK = 1e-3


@dataclass(frozen=True)
class ScpProblem:
    """What an SCP command tracks and holds.

    Attributes
    ----------
    model : NonlinearModel
        The coupled nonlinear model (input the command [m]).
    time_step : float
        The design step [s].
    tracked : tuple of str
        The tracked outputs (``x1``, ``x2``, ...) [m].
    reference : ndarray
        Their target, (N+1, n_t) [m].
    offset : ndarray
        The carried model error of each tracked output, (N+1, n_t) [m] (zero for a design).
    limits : dict
        Limited output -> design limit :math:`(1 - m) L` [SI].
    limit_offset : dict
        Limited output -> carried error at the samples (N+1,) [SI].
    input_scale : float
        :math:`L_s`, the stroke capacity [m].
    previous : ndarray
        :math:`u^{old}` (N+1,) [m], the command the change is penalised from.
    change_penalty, smoothing : float
        :math:`\\rho`, :math:`\\lambda` [-].
    substeps : int
        The integrator's steps a design step.
    post_steps : int
        Steps after the record, the command at rest, whose limits are held too (the verification's post-roll).
    """

    model: NonlinearModel
    time_step: float
    tracked: tuple[str, ...]
    reference: NDArray[np.float64]
    offset: NDArray[np.float64]
    limits: dict[str, float]
    limit_offset: dict[str, NDArray[np.float64]]
    input_scale: float
    previous: NDArray[np.float64]
    change_penalty: float = 1e-4
    smoothing: float = 1e-2
    substeps: int = 4
    post_steps: int = 0

    @property
    def n_steps(self) -> int:
        """N, the record's steps (the post-roll after them)."""
        return int(self.reference.shape[0] - 1)

    def padded(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """Samples 0..N followed by the post-roll's zeros (the command held at rest, no carried error)."""
        return np.concatenate([values, np.zeros((self.post_steps, *values.shape[1:]))])

    @property
    def weights(self) -> NDArray[np.float64]:
        """:math:`\\omega_t` [m^-2]."""
        return 1.0 / np.sum(self.reference[1:] ** 2, axis=0)


@dataclass(frozen=True)
class ScpResult:
    """An SCP command and its nonlinear prediction (model plus carried error).

    Attributes
    ----------
    command : ndarray
        (N+1,) [m].
    outputs : dict
        Every model output at the samples for the command (no carried error) [SI].
    peaks : dict
        Limited output -> predicted peak on the integrator's fine grid, carried error included [SI].
    within_limits : bool
        Every peak within its design limit (to :data:`LIMIT_SLACK`).
    objective : float
        The tracking misfit of the prediction (the QP's first sum) [-].
    history : tuple of float
        The misfit at the start and after each accepted step.
    steps : int
        Accepted steps.
    intersample : int
        Inter-sample limit rows.
    elapsed : float
        [s].
    """

    command: NDArray[np.float64]
    outputs: dict[str, NDArray[np.float64]] = field(repr=False)
    peaks: dict[str, float]
    within_limits: bool
    objective: float
    history: tuple[float, ...]
    steps: int
    intersample: int
    elapsed: float


def misfit(problem: ScpProblem, outputs: dict[str, NDArray[np.float64]]) -> float:
    """:math:`\\sum_t \\omega_t \\sum_{k \\ge 1} (y_t + e_t - r_t)^2` [-]."""
    values = np.column_stack([outputs[name][: problem.n_steps + 1] for name in problem.tracked])
    error = values + problem.offset - problem.reference
    return float(np.sum(problem.weights * np.sum(error[1:] ** 2, axis=0)))


def fine_peaks(
    problem: ScpProblem, fine_time: NDArray[np.float64], fine_outputs: dict[str, NDArray[np.float64]]
) -> tuple[dict[str, float], dict[str, NDArray[np.float64]]]:
    """Each limited output's peak on the fine grid with its carried error (linear between samples), and
    that trace over its design limit (>1 where it exceeds it)."""
    times = np.arange(problem.n_steps + 1 + problem.post_steps) * problem.time_step
    peaks, ratios = {}, {}
    for name, bound in problem.limits.items():
        trace = fine_outputs[name] + np.interp(fine_time, times, problem.padded(problem.limit_offset[name]))
        peaks[name] = float(np.max(np.abs(trace)))
        ratios[name] = np.abs(trace) / bound
    return peaks, ratios


def _play(problem: ScpProblem, command: NDArray[np.float64]) -> tuple[NonlinearResponse, float]:
    """The command (N+1,) played with its post-roll, and its misfit."""
    extended = problem.padded(command)
    response = play_nonlinear(problem.model, extended, problem.time_step, substeps=problem.substeps)
    return response, misfit(problem, response.outputs)


def scp_command(
    problem: ScpProblem,
    start: NDArray[np.float64],
    *,
    max_steps: int = 6,
    tolerance: float = SCP_TOLERANCE,
    say: Callable[[str], None] | None = None,
) -> ScpResult:
    """The command of :class:`ScpProblem` by sequential convex programming from ``start`` (N+1,) [m]
    (see the module); the start is returned when no step lowers the misfit."""
    say = say or (lambda _line: None)
    began = time.perf_counter()
    command = np.asarray(start, dtype=float).copy()
    response, value = _play(problem, command)
    history = [value]
    flagged: set[tuple[int, int]] = set()
    steps = 0
    for _ in range(max_steps):
        lin = linearise_trajectory(problem.model, problem.padded(command), problem.time_step, substeps=problem.substeps)
        candidate = None
        for _round in range(MAX_INTERSAMPLE_ROUNDS + 1):
            proposal = _solve(problem, lin, flagged)
            if proposal is None:
                break
            accepted = _line_search(problem, command, proposal, value)
            if accepted is None:
                break
            new_command, new_response, new_value = accepted
            _, ratios = fine_peaks(problem, new_response.fine_time, new_response.fine_outputs)
            over = _over_points(ratios, problem.substeps)
            if not over - flagged:
                candidate = accepted
                break
            flagged |= over
            say(f"    SCP: {len(over)} inter-sample points over a limit, re-solved with their rows")
        if candidate is None:
            break
        new_command, response, new_value = candidate
        steps += 1
        decrease = (value - new_value) / value
        command, value = new_command, new_value
        history.append(value)
        say(f"    SCP step {steps}: misfit {value:.5g} ({decrease:.1%} lower)")
        if decrease < tolerance:
            break
    # The verdict on a grid of VERIFY_SUBSTEPS a step: a force spike just after a command sample (a kink of
    # the interpolated command) falls between the coarser grid's points.
    check = play_nonlinear(problem.model, problem.padded(command), problem.time_step, substeps=VERIFY_SUBSTEPS)
    peaks, ratios = fine_peaks(problem, check.fine_time, check.fine_outputs)
    within = all(float(np.max(values)) <= 1.0 + LIMIT_SLACK for values in ratios.values())
    return ScpResult(
        command=command,
        outputs={name: values[: problem.n_steps + 1] for name, values in response.outputs.items()},
        peaks=peaks,
        within_limits=within,
        objective=value,
        history=tuple(history),
        steps=steps,
        intersample=len(flagged),
        elapsed=time.perf_counter() - began,
    )


def _over_points(ratios: dict[str, NDArray[np.float64]], substeps: int) -> set[tuple[int, int]]:
    """(step k, inter-sample point j = 1..m-1) of every fine point over a limit."""
    points = set()
    for values in ratios.values():
        for index in np.flatnonzero(values > 1.0 + LIMIT_SLACK / 2):
            k, j = divmod(int(index), substeps)
            if j:
                points.add((k, j))
    return points


def _line_search(
    problem: ScpProblem, command: NDArray[np.float64], proposal: NDArray[np.float64], value: float
) -> tuple[NDArray[np.float64], NonlinearResponse, float] | None:
    step = 1.0
    for _ in range(MAX_HALVINGS + 1):
        trial = command + step * (proposal - command)
        response, trial_value = _play(problem, trial)
        if trial_value < value:
            return trial, response, trial_value
        step /= 2.0
    return None


@functools.cache
def _backend() -> str:
    """PIQP where installed (2.7 times Clarabel's speed on these QPs: 0.49 s against 1.34 s at N = 500),
    else Clarabel."""
    return "piqp" if "piqp" in available_solvers() else "clarabel"


def _solve(
    problem: ScpProblem, lin: TrajectoryLinearisation, flagged: set[tuple[int, int]]
) -> NDArray[np.float64] | None:
    """The QP's command on the linearisation (None when the solver gives no optimum)."""
    qp, unscale = _lifted_qp(problem, lin, flagged)
    result = solve_qp(qp, solver=_backend())
    if result.x is None or result.status is not Status.OPTIMAL:
        return None
    return unscale(result.x)


def _lifted_qp(
    problem: ScpProblem, lin: TrajectoryLinearisation, flagged: set[tuple[int, int]]
) -> tuple[QuadraticProgram, Callable[[NDArray[np.float64]], NDArray[np.float64]]]:
    """The QP in x = [u~_0..u~_N, w~_1..w~_N] (u~ = u / L_s, w~ = w / s_w with s_w each state's peak on the
    trajectory, or the model's scale where it is zero); w_0 = 0 (from rest)."""
    model = problem.model
    n_steps, nw = lin.phi.shape[0], model.n_states
    n_u = n_steps + 1
    peak = np.max(np.abs(lin.states), axis=0)
    scale_w = np.where(peak > 1e-9 * model.state_scales, peak, model.state_scales)
    scale_u = problem.input_scale
    phi = lin.phi * scale_w[None, None, :] / scale_w[None, :, None]
    g0 = lin.gamma_start[..., 0] * scale_u / scale_w[None, :]
    g1 = lin.gamma_end[..., 0] * scale_u / scale_w[None, :]
    offset = lin.offset / scale_w[None, :]

    def w_col(k: int) -> int:  # first column of w~_k, k >= 1
        return n_u + (k - 1) * nw

    rows, cols, vals = [], [], []
    eye_rows = np.arange(n_steps * nw)
    rows.append(eye_rows)
    cols.append(n_u + eye_rows)
    vals.append(np.ones(eye_rows.size))
    for k in range(1, n_steps):  # -Phi_k w_k
        r, c = np.meshgrid(np.arange(nw) + k * nw, np.arange(nw) + w_col(k), indexing="ij")
        rows.append(r.ravel())
        cols.append(c.ravel())
        vals.append(-phi[k].ravel())
    step_rows = (np.arange(n_steps)[:, None] * nw + np.arange(nw)[None, :]).ravel()
    rows += [step_rows, step_rows]
    cols += [np.repeat(np.arange(n_steps), nw), np.repeat(np.arange(1, n_u), nw)]
    vals += [-g0.ravel(), -g1.ravel()]
    n_var = n_u + n_steps * nw
    equality = sp.csc_array(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n_steps * nw, n_var)
    )
    blocks = [equality]
    lower, upper = [offset.ravel()], [offset.ravel()]
    at_rest = np.r_[0, np.arange(problem.n_steps, n_u)]  # u_0 = 0, u_k = 0 from k = N (the post-roll)
    ends = sp.csc_array((np.ones(at_rest.size), (np.arange(at_rest.size), at_rest)), shape=(at_rest.size, n_var))
    blocks.append(ends)
    lower.append(np.zeros(at_rest.size))
    upper.append(np.zeros(at_rest.size))
    limit_block, limit_low, limit_high = _limit_rows(problem, lin, flagged, scale_w, w_col, n_var)
    blocks.append(limit_block)
    lower.append(limit_low)
    upper.append(limit_high)
    hessian, cost = _objective(problem, scale_w, n_steps, n_var)
    qp = QuadraticProgram(hessian, cost, sp.vstack(blocks, format="csc"), np.concatenate(lower), np.concatenate(upper))
    return qp, lambda x: x[: problem.n_steps + 1] * scale_u


def _limit_rows(
    problem: ScpProblem,
    lin: TrajectoryLinearisation,
    flagged: set[tuple[int, int]],
    scale_w: NDArray[np.float64],
    w_col: Callable[[int], int],
    n_var: int,
) -> tuple[sp.csc_array, NDArray[np.float64], NDArray[np.float64]]:
    """|C w + D u + e| <= L at samples 1..N and at the flagged inter-sample points."""
    model = problem.model
    n_steps, nw = lin.phi.shape[0], model.n_states
    times = np.arange(n_steps + 1) * problem.time_step
    limit_offset = {name: problem.padded(values) for name, values in problem.limit_offset.items()}
    rows, cols, vals, low, high = [], [], [], [], []
    row = 0
    for name, bound in problem.limits.items():
        c_row, d_row = model.rows(name)
        c_scaled, d_scaled = c_row * scale_w, float(d_row[0]) * problem.input_scale
        for k in range(1, n_steps + 1):
            rows.append(np.full(nw + 1, row))
            cols.append(np.r_[np.arange(nw) + w_col(k), k])
            vals.append(np.r_[c_scaled, d_scaled])
            e = limit_offset[name][k]
            low.append(-bound - e)
            high.append(bound - e)
            row += 1
        for k, j in sorted(flagged):
            theta = lin.fractions[j - 1]
            # w(theta) = Phi_j w_k + G0_j u_k + G1_j u_{k+1} + c_j; u(theta) linear between the samples.
            w_part = (c_row @ lin.fine_phi[k, j - 1]) * scale_w if k >= 1 else np.zeros(0)
            u_start = float(c_row @ lin.fine_gamma_start[k, j - 1][:, 0]) + (1 - theta) * float(d_row[0])
            u_end = float(c_row @ lin.fine_gamma_end[k, j - 1][:, 0]) + theta * float(d_row[0])
            constant = float(c_row @ lin.fine_offset[k, j - 1])
            e = float(np.interp(times[k] + theta * problem.time_step, times, limit_offset[name]))
            w_cols = np.arange(nw) + w_col(k) if k >= 1 else np.zeros(0, dtype=int)
            rows.append(np.full(w_cols.size + 2, row))
            cols.append(np.r_[w_cols, k, k + 1])
            vals.append(np.r_[w_part, u_start * problem.input_scale, u_end * problem.input_scale])
            low.append(-bound - e - constant)
            high.append(bound - e - constant)
            row += 1
    matrix = sp.csc_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(row, n_var))
    return matrix, np.array(low), np.array(high)


def _objective(
    problem: ScpProblem, scale_w: NDArray[np.float64], n_steps: int, n_var: int
) -> tuple[sp.csc_array, NDArray[np.float64]]:
    """P and q of the tracking sum, the change penalty and the smoothness penalty."""
    model = problem.model
    n_u = n_steps + 1
    weights = problem.weights
    rows_c = np.array([model.rows(name)[0] * scale_w for name in problem.tracked])  # (n_t, nw)
    block = 2.0 * (rows_c.T * weights) @ rows_c
    tracked_steps = sp.diags((np.arange(1, n_steps + 1) <= problem.n_steps).astype(float))  # not the post-roll
    tracking = sp.kron(tracked_steps, sp.csc_array(block))
    target = problem.padded(problem.offset - problem.reference)[1:]  # (N + post, n_t), zero in the post-roll
    cost_w = 2.0 * (target * weights) @ rows_c  # (N, nw)
    second = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(n_u - 2, n_u))
    u_hessian = (2.0 * problem.change_penalty / n_steps) * sp.eye(n_u) + (2.0 * problem.smoothing / n_steps) * (
        second.T @ second
    )
    hessian = sp.block_diag([u_hessian, tracking], format="csc")
    cost = np.concatenate(
        [
            -(2.0 * problem.change_penalty / n_steps) * problem.padded(problem.previous) / problem.input_scale,
            cost_w.ravel(),
        ]
    )
    assert hessian.shape == (n_var, n_var)
    return hessian, cost
