"""The independent integrator: :func:`scipy.integrate.solve_ivp` (adaptive, tight tolerances) on the
continuous nonlinear model, the input linearly interpolated between samples. Shares no step with
:mod:`._integrate`; the designs' verification and the tests play through it."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ._model import NonlinearModel

__all__ = ["play_reference"]


def play_reference(
    model: NonlinearModel,
    inputs: ArrayLike,
    time_step: float,
    *,
    fine_factor: int = 4,
    rtol: float = 1e-9,
    method: str = "DOP853",
) -> tuple[NDArray[np.float64], dict[str, NDArray[np.float64]]]:
    """Play an input through the model with ``solve_ivp``, piece by piece between samples (the input's
    slope changes there), and return the fine grid's times [s] and every output on it.

    Parameters
    ----------
    model
        The nonlinear model.
    inputs
        Samples (K+1,) or (K+1, nu), ``time_step`` [s] apart.
    fine_factor
        Output points a sample interval (the grid is the samples and ``fine_factor - 1`` between).
    rtol
        solve_ivp's relative tolerance; the absolute one is ``rtol`` x 1e-3 x each state's scale.
    method
        solve_ivp's method (``"DOP853"``, ``"Radau"``, ``"LSODA"``).

    Returns
    -------
    tuple
        ``(time (K m + 1,), {output name: (K m + 1,)})``.
    """
    from scipy.integrate import solve_ivp

    u = np.asarray(inputs, dtype=float).reshape(np.shape(inputs)[0], -1)
    if u.shape[1] != model.n_inputs:
        raise InputError("inputs", f"got shape {u.shape}; expected (K+1, {model.n_inputs})")
    steps = u.shape[0] - 1
    a, b = model.a, model.b
    z = np.asarray(model.hysteretic_states)
    velocity, law = model.drift_velocity, model.hysteresis
    slopes = np.diff(u, axis=0) / time_step

    def rhs(t: float, w: NDArray[np.float64], k: int) -> NDArray[np.float64]:
        current = u[k] + slopes[k] * (t - k * time_step)
        dw = a @ w + b @ current
        dw[z] += law.rate(w[z], velocity @ w)
        return dw

    atol = rtol * 1e-3 * model.state_scales
    w = np.zeros(model.n_states)
    fine = np.empty((steps * fine_factor + 1, model.n_states))
    fine[0] = w
    times = np.arange(steps * fine_factor + 1) * (time_step / fine_factor)
    # One solve a run of steps where the input's slope is unchanged (the quiet tail and held command
    # are one piece), else one a step.
    k = 0
    while k < steps:
        end = k + 1
        while end < steps and np.array_equal(slopes[end], slopes[k]):
            end += 1
        grid = times[k * fine_factor : end * fine_factor + 1]
        solution = solve_ivp(
            rhs,
            (grid[0], grid[-1]),
            w,
            method=method,
            t_eval=grid,
            rtol=rtol,
            atol=atol,
            args=(k,),
            first_step=min(time_step / fine_factor, 0.5 * (grid[-1] - grid[0])),  # no search at every sample
        )
        if not solution.success:
            raise RuntimeError(f"solve_ivp failed at t = {grid[0]:g} s: {solution.message}")
        fine[k * fine_factor + 1 : end * fine_factor + 1] = solution.y.T[1:]
        w = solution.y[:, -1]
        k = end
    sample_times = np.arange(steps + 1) * time_step
    fine_u = np.column_stack([np.interp(times, sample_times, u[:, i]) for i in range(model.n_inputs)])
    outputs = model.outputs_of(fine, fine_u)
    return times, {name: outputs[:, i] for i, name in enumerate(model.output_names)}
