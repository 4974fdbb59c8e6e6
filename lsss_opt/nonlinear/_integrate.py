"""The package's own integrator of a :class:`~._model.NonlinearModel`: exponential time differencing,
fourth order (ETDRK4, Cox and Matthews 2002), on substeps of the design step.

The input is played as the controller plays it, linearly interpolated between samples, so the
input and its slope join the state, :math:`q = [w; u; \\dot u]`, and within a design step

.. math::

    \\dot q = L q + N(q), \\qquad
    L = \\begin{bmatrix} a & b & 0 \\\\ 0 & 0 & I \\\\ 0 & 0 & 0 \\end{bmatrix}, \\qquad
    N(q) = E\\, \\dot z(z, T_v w):

the linear part, the shaker's equations and the command's ramp with it, is integrated exactly
(:math:`e^{Lh}` and :math:`\\varphi_k(Lh)` from one exponential of a block matrix); only the
hysteretic rate is approximated, to fourth order. :func:`linearise_trajectory` differentiates the
same steps, so its maps are the exact Jacobians of this integrator along the trajectory.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from ..errors import InputError
from ._model import NonlinearModel

__all__ = [
    "NonlinearResponse",
    "TrajectoryLinearisation",
    "linearise_trajectory",
    "play_nonlinear",
]


@dataclass(frozen=True)
class NonlinearResponse:
    """A nonlinear model's response to an input played linearly interpolated from rest.

    Attributes
    ----------
    time : ndarray
        The samples' times [s], (K+1,).
    states : ndarray
        The states w at the samples, (K+1, nw) (``model.state_names``).
    outputs : dict of str to ndarray
        Every output at the samples, (K+1,), by ``model.output_names``: ``x1`` [m], ``stroke`` [m],
        ``drift1`` [m], ``story_force1`` [N], ``z1`` [m], ...
    fine_time : ndarray
        The substep grid's times [s], (K substeps + 1,).
    fine_outputs : dict of str to ndarray
        Every output on that grid.
    hysteretic : ndarray
        z [m] of the hysteretic stories at the samples, (K+1, nh).
    """

    time: NDArray[np.float64]
    states: NDArray[np.float64]
    outputs: dict[str, NDArray[np.float64]]
    fine_time: NDArray[np.float64]
    fine_outputs: dict[str, NDArray[np.float64]] = field(repr=False)
    hysteretic: NDArray[np.float64] = field(repr=False)


@dataclass(frozen=True)
class TrajectoryLinearisation:
    """The nonlinear model linearised along a trajectory: a time-varying linear system on the design
    samples, exact in the shaker's equations, the hysteresis linearised (the integrator's Jacobians),

    .. math::

        w_{k+1} = \\Phi_k w_k + \\Gamma^0_k u_k + \\Gamma^1_k u_{k+1} + c_k,

    with :math:`c_k` so that the trajectory itself satisfies it; the states a fraction
    :math:`\\theta_j` into step k the same way (``fine_*``), for limits between samples.

    Attributes
    ----------
    states, inputs : ndarray
        The trajectory: w at samples 0..K (K+1, nw) and u (K+1, nu).
    phi, gamma_start, gamma_end, offset : ndarray
        (K, nw, nw), (K, nw, nu), (K, nw, nu), (K, nw).
    fractions : ndarray
        :math:`\\theta_j = j / m`, j = 1..m-1 (m substeps a step).
    fine_phi, fine_gamma_start, fine_gamma_end, fine_offset : ndarray
        The same maps to the points inside each step, (K, m-1, nw, nw), ... (K, m-1, nw).
    fine_states : ndarray
        The trajectory's states there, (K, m-1, nw).
    """

    states: NDArray[np.float64]
    inputs: NDArray[np.float64]
    phi: NDArray[np.float64] = field(repr=False)
    gamma_start: NDArray[np.float64] = field(repr=False)
    gamma_end: NDArray[np.float64] = field(repr=False)
    offset: NDArray[np.float64] = field(repr=False)
    fractions: NDArray[np.float64]
    fine_phi: NDArray[np.float64] = field(repr=False)
    fine_gamma_start: NDArray[np.float64] = field(repr=False)
    fine_gamma_end: NDArray[np.float64] = field(repr=False)
    fine_offset: NDArray[np.float64] = field(repr=False)
    fine_states: NDArray[np.float64] = field(repr=False)


class _Stepper:
    """ETDRK4's matrices for one model and substep h."""

    def __init__(self, model: NonlinearModel, substep: float) -> None:
        nw, nu, nh = model.n_states, model.n_inputs, model.hysteresis.n_hysteretic
        nq = nw + 2 * nu
        lin = np.zeros((nq, nq))
        lin[:nw, :nw] = model.a
        lin[:nw, nw : nw + nu] = model.b
        # z' = d' below yield: that part is linear and goes into L, exact; N is the rest.
        lin[model.hysteretic_states, :nw] += model.drift_velocity
        lin[nw : nw + nu, nw + nu :] = np.eye(nu)
        select = np.zeros((nq, nh))
        select[model.hysteretic_states, np.arange(nh)] = 1.0
        full = _phi(lin * substep)
        half = _phi(lin * substep / 2.0)
        self.e_full, self.e_half = full[0], half[0]
        self.q_half = (substep / 2.0) * half[1] @ select
        f1 = full[1] - 3.0 * full[2] + 4.0 * full[3]
        f2 = full[2] - 2.0 * full[3]
        f3 = 4.0 * full[3] - full[2]
        self.f1, self.f2, self.f3 = (substep * f @ select for f in (f1, f2, f3))
        self.z = np.asarray(model.hysteretic_states)
        self.velocity = np.hstack([model.drift_velocity, np.zeros((nh, 2 * nu))])
        self.law = model.hysteresis
        self.nq, self.nw, self.nu = nq, nw, nu

    def rate(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        drift_velocity = self.velocity @ q
        return self.law.rate(q[self.z], drift_velocity) - drift_velocity

    def jacobian(self, q: NDArray[np.float64]) -> NDArray[np.float64]:
        """(nh, nq): the rate's derivative."""
        by_z, by_velocity = self.law.rate_jacobian(q[self.z], self.velocity @ q)
        rows = (by_velocity - 1.0)[:, None] * self.velocity
        rows[np.arange(self.z.size), self.z] += by_z
        return rows

    def step(self, q: NDArray[np.float64]) -> tuple[NDArray[np.float64], tuple[NDArray[np.float64], ...]]:
        n0 = self.rate(q)
        base = self.e_half @ q
        qa = base + self.q_half @ n0
        na = self.rate(qa)
        qb = base + self.q_half @ na
        nb = self.rate(qb)
        qc = self.e_half @ qa + self.q_half @ (2.0 * nb - n0)
        nc = self.rate(qc)
        new = self.e_full @ q + self.f1 @ n0 + 2.0 * self.f2 @ (na + nb) + self.f3 @ nc
        return new, (q, qa, qb, qc)

    def tangent(self, stages: tuple[NDArray[np.float64], ...]) -> NDArray[np.float64]:
        """d(new)/d(q) of :meth:`step` at its stages."""
        j0, ja, jb, jc = (self.jacobian(stage) for stage in stages)
        da = self.e_half + self.q_half @ j0
        ja_da = ja @ da
        db = self.e_half + self.q_half @ ja_da
        jb_db = jb @ db
        dc = self.e_half @ da + self.q_half @ (2.0 * jb_db - j0)
        return self.e_full + self.f1 @ j0 + 2.0 * self.f2 @ (ja_da + jb_db) + self.f3 @ (jc @ dc)


def _phi(matrix: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """:math:`e^M, \\varphi_1(M), \\varphi_2(M), \\varphi_3(M)` from the first block row of the
    exponential of :math:`[[M, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]]`."""
    n = matrix.shape[0]
    big = np.zeros((4 * n, 4 * n))
    big[:n, :n] = matrix
    for block in range(3):
        big[block * n : (block + 1) * n, (block + 1) * n : (block + 2) * n] = np.eye(n)
    exponential = expm(big)
    return [exponential[:n, block * n : (block + 1) * n] for block in range(4)]


def _inputs(model: NonlinearModel, inputs: ArrayLike, time_step: float, substeps: int) -> NDArray[np.float64]:
    if not (np.isfinite(time_step) and time_step > 0):
        raise InputError("time_step", f"got {time_step!r} s; expected > 0")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise InputError("substeps", f"got {substeps!r}; expected a whole number >= 1")
    u = np.asarray(inputs, dtype=float)
    u = u.reshape(u.shape[0], -1) if u.ndim else u.reshape(1, 1)
    if u.shape[1] != model.n_inputs or u.shape[0] < 2 or not np.all(np.isfinite(u)):
        raise InputError("inputs", f"got shape {u.shape}; expected (K+1, {model.n_inputs}) finite samples, K >= 1")
    return u


def _run(
    model: NonlinearModel, u: NDArray[np.float64], time_step: float, substeps: int, *, tangents: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Substep states q (K m + 1, nq) and, with ``tangents``, each substep's map from its step's
    start state, (K, m, nq, nq)."""
    stepper = _Stepper(model, time_step / substeps)
    steps = u.shape[0] - 1
    nw, nu = stepper.nw, stepper.nu
    fine = np.empty((steps * substeps + 1, stepper.nq))
    maps = np.empty((steps, substeps, stepper.nq, stepper.nq)) if tangents else None
    q = np.zeros(stepper.nq)
    q[nw : nw + nu] = u[0]
    fine[0] = q
    for k in range(steps):
        q = q.copy()
        q[nw : nw + nu] = u[k]  # the ramp starts exactly at the sample
        q[nw + nu :] = (u[k + 1] - u[k]) / time_step
        total = np.eye(stepper.nq) if tangents else None
        for j in range(substeps):
            q, stages = stepper.step(q)
            if maps is not None:
                total = stepper.tangent(stages) @ total
                maps[k, j] = total
            fine[k * substeps + j + 1] = q
    return fine, maps


def play_nonlinear(
    model: NonlinearModel, inputs: ArrayLike, time_step: float, *, substeps: int = 4
) -> NonlinearResponse:
    """Play an input through a nonlinear model from rest (ETDRK4, see the module).

    Parameters
    ----------
    model
        The coupled model (input the command :math:`x_c` [m]) or the building alone (input the ground
        acceleration [m/s^2]).
    inputs
        Input samples, (K+1,) or (K+1, nu), ``time_step`` apart, linearly interpolated between.
    time_step
        The samples' spacing [s].
    substeps
        Integration steps a sample interval (the fine grid's points a step).
    """
    u = _inputs(model, inputs, time_step, substeps)
    fine, _ = _run(model, u, time_step, substeps, tangents=False)
    nw, nu = model.n_states, model.n_inputs
    fine_u = fine[:, nw : nw + nu]
    fine_y = model.outputs_of(fine[:, :nw], fine_u)
    coarse = slice(None, None, substeps)
    names = model.output_names
    steps = u.shape[0] - 1
    return NonlinearResponse(
        time=np.arange(steps + 1) * time_step,
        states=fine[coarse, :nw].copy(),
        outputs={name: fine_y[coarse, i].copy() for i, name in enumerate(names)},
        fine_time=np.arange(steps * substeps + 1) * (time_step / substeps),
        fine_outputs={name: fine_y[:, i] for i, name in enumerate(names)},
        hysteretic=fine[coarse][:, model.hysteretic_states].copy(),
    )


def linearise_trajectory(
    model: NonlinearModel, inputs: ArrayLike, time_step: float, *, substeps: int = 4
) -> TrajectoryLinearisation:
    """The time-varying linear system of ``model`` along the trajectory ``inputs`` makes
    (:class:`TrajectoryLinearisation`): the exact Jacobians of :func:`play_nonlinear`'s steps.

    Parameters are :func:`play_nonlinear`'s.
    """
    u = _inputs(model, inputs, time_step, substeps)
    fine, maps = _run(model, u, time_step, substeps, tangents=True)
    assert maps is not None
    nw, nu = model.n_states, model.n_inputs
    steps = u.shape[0] - 1
    rows = maps[:, :, :nw, :]
    phi = rows[..., :nw]
    slope = rows[..., nw + nu :] / time_step
    gamma_end = slope
    gamma_start = rows[..., nw : nw + nu] - slope
    states = fine[::substeps, :nw]
    at = fine[1:, :nw].reshape(steps, substeps, nw)
    start = states[:-1]
    offset = (
        at
        - np.einsum("kjab,kb->kja", phi, start)
        - np.einsum("kjab,kb->kja", gamma_start, u[:-1])
        - np.einsum("kjab,kb->kja", gamma_end, u[1:])
    )
    return TrajectoryLinearisation(
        states=states.copy(),
        inputs=u,
        phi=phi[:, -1].copy(),
        gamma_start=gamma_start[:, -1].copy(),
        gamma_end=gamma_end[:, -1].copy(),
        offset=offset[:, -1].copy(),
        fractions=np.arange(1, substeps) / substeps,
        fine_phi=phi[:, :-1].copy(),
        fine_gamma_start=gamma_start[:, :-1].copy(),
        fine_gamma_end=gamma_end[:, :-1].copy(),
        fine_offset=offset[:, :-1].copy(),
        fine_states=at[:, :-1].copy(),
    )
