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

from ..errors import InputError
from ._model import NonlinearModel
from ._stepper import Stepper, integrate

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
    fine_states, fine_inputs : ndarray or None
        The states and the (interpolated) inputs on the substep grid.
    """

    time: NDArray[np.float64]
    states: NDArray[np.float64]
    outputs: dict[str, NDArray[np.float64]]
    fine_time: NDArray[np.float64]
    fine_outputs: dict[str, NDArray[np.float64]] = field(repr=False)
    hysteretic: NDArray[np.float64] = field(repr=False)
    fine_states: NDArray[np.float64] | None = field(default=None, repr=False)
    fine_inputs: NDArray[np.float64] | None = field(default=None, repr=False)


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
    return integrate(Stepper(model, time_step / substeps), u, time_step, substeps, tangents=tangents)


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
        fine_states=fine[:, :nw],
        fine_inputs=fine_u,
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
