"""Discrete-time models of the building: the paper's Newmark explicit scheme
(Eqs. 14-17) and exact discretisations with zero- and first-order hold.

Every discrete system here has the form

.. math::

    z(k+1) = A z(k) + B_0 u(k) + B_1 u(k+1),

which covers the Newmark scheme (:math:`B_0 = 0`: the load at the end of the
step), a zero-order hold (:math:`B_1 = 0`) and a first-order hold (inputs
linearly interpolated between samples, as a controller plays a command).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import expm

from .building import Building
from .errors import InputError

__all__ = [
    "DiscreteSystem",
    "exact_discretization",
    "hold_matrices",
    "newmark_explicit",
    "play_foh",
    "play_foh_between",
    "simulate",
    "structural_state_space",
]


@dataclass(frozen=True)
class DiscreteSystem:
    """A linear discrete-time system :math:`z(k+1) = A z(k) + B_0 u(k) + B_1 u(k+1)`.

    Attributes
    ----------
    state_matrix : ndarray
        :math:`A`, (nz, nz).
    input_matrix_start : ndarray
        :math:`B_0`, weight of the input at the start of the step, (nz, nu).
    input_matrix_end : ndarray
        :math:`B_1`, weight of the input at the end of the step, (nz, nu).
    time_step : float
        Step :math:`\\Delta t` [s].
    method : str
        ``"newmark-explicit"``, ``"zoh"`` or ``"foh"``.
    """

    state_matrix: NDArray[np.float64]
    input_matrix_start: NDArray[np.float64]
    input_matrix_end: NDArray[np.float64]
    time_step: float
    method: str

    @property
    def n_states(self) -> int:
        """Number of states."""
        return int(self.state_matrix.shape[0])

    @property
    def n_inputs(self) -> int:
        """Number of inputs."""
        return int(self.input_matrix_end.shape[1])


def structural_state_space(building: Building, load: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Continuous state space of Eq. 2 with state :math:`[x; \\dot x]`.

    .. math::

        \\frac{d}{dt}\\begin{bmatrix} x \\\\ \\dot x \\end{bmatrix} =
        \\begin{bmatrix} 0 & I \\\\ -M^{-1}K & -M^{-1}C \\end{bmatrix}
        \\begin{bmatrix} x \\\\ \\dot x \\end{bmatrix} +
        \\begin{bmatrix} 0 \\\\ M^{-1} b \\end{bmatrix} u

    Parameters
    ----------
    building
        The building model.
    load
        Force on each floor per unit input, :math:`f = b u`, shape (n,) or
        (n, m) [N per input unit]; e.g. :math:`-M 1` for a ground acceleration
        (Eq. 1) or :math:`-m_s e_n` for a roof shaker's absolute acceleration.

    Returns
    -------
    tuple of ndarray
        ``(a, b)`` with shapes (2n, 2n) and (2n, m).
    """
    n = building.n_floors
    load_matrix = _load_matrix(load, n)
    mass_inverse_stiffness = np.linalg.solve(building.mass, building.stiffness)
    mass_inverse_damping = np.linalg.solve(building.mass, building.damping)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-mass_inverse_stiffness, -mass_inverse_damping]])
    b = np.vstack([np.zeros_like(load_matrix), np.linalg.solve(building.mass, load_matrix)])
    return a, b


def newmark_explicit(building: Building, load: ArrayLike, time_step: float) -> DiscreteSystem:
    """The paper's Newmark explicit scheme (Eqs. 14-17, :math:`\\gamma = 1/2, \\beta = 0`).

    With the state :math:`z(k) = [x(k); \\Delta t\\, \\dot x(k); \\Delta t^2 \\ddot x(k)]`
    (Eq. 16a), Eq. 14 gives

    .. math::

        x(k+1) &= x(k) + \\Delta t \\dot x(k) + \\tfrac12 \\Delta t^2 \\ddot x(k), \\\\
        \\bar M \\ddot x(k+1) &= b\\,u(k+1) - C[\\dot x(k) + \\tfrac12 \\Delta t \\ddot x(k)]
            - K x(k+1), \\qquad \\bar M = M + \\tfrac12 C \\Delta t \\;\\text{(Eq. 16d)}, \\\\
        \\dot x(k+1) &= \\dot x(k) + \\tfrac12 \\Delta t [\\ddot x(k) + \\ddot x(k+1)],

    which is :math:`z(k+1) = A z(k) + L u(k+1)` (Eqs. 15 and 17). A and L are
    derived here from Eq. 2 rather than copied from the printed Eq. 16b.

    Parameters
    ----------
    building
        The building model.
    load
        Force per unit input [N per input unit], as in :func:`structural_state_space`.
    time_step
        :math:`\\Delta t` [s]; must satisfy :math:`\\omega_{max} \\Delta t < 2`.

    Raises
    ------
    InputError
        If the scheme is unstable at ``time_step``; the message gives the
        largest stable step.
    """
    _check_time_step(time_step)
    n = building.n_floors
    omega_max = building.max_circular_frequency()
    if omega_max * time_step >= 2.0:
        raise InputError(
            "design.time_step",
            f"got {time_step:g} s, but the Newmark explicit scheme is unstable for"
            f" omega_max * dt = {omega_max:.4g} rad/s * {time_step:g} s = {omega_max * time_step:.3f} >= 2;"
            f" the largest stable time step is {2.0 / omega_max:.6g} s",
        )
    load_matrix = _load_matrix(load, n)
    dt = time_step
    identity = np.eye(n)
    zero = np.zeros((n, n))
    mass_bar = building.mass + 0.5 * dt * building.damping
    damping, stiffness = building.damping, building.stiffness
    # Rows acting on z = [x, dt*v, dt^2*a]: displacement update of Eq. 14a.
    displacement_row = np.hstack([identity, identity, 0.5 * identity])
    # dt^2 * a(k+1) from Eq. 2 at k+1 with Eq. 14a substituted for x(k+1).
    force_row = -np.hstack([zero, dt * damping, 0.5 * dt * damping]) - dt**2 * stiffness @ displacement_row
    acceleration_row = np.linalg.solve(mass_bar, force_row)
    acceleration_load = dt**2 * np.linalg.solve(mass_bar, load_matrix)
    # dt*v(k+1) = dt*v(k) + (dt^2 a(k) + dt^2 a(k+1)) / 2 (Eq. 14b).
    velocity_row = np.hstack([zero, identity, 0.5 * identity]) + 0.5 * acceleration_row
    state = np.vstack([displacement_row, velocity_row, acceleration_row])
    input_end = np.vstack([np.zeros_like(load_matrix), 0.5 * acceleration_load, acceleration_load])
    return DiscreteSystem(state, np.zeros_like(input_end), input_end, float(dt), "newmark-explicit")


def exact_discretization(
    a: ArrayLike, b: ArrayLike, time_step: float, *, hold: Literal["zoh", "foh"] = "zoh"
) -> DiscreteSystem:
    """Exact discretisation of :math:`\\dot x = a x + b u` by the matrix exponential.

    With :math:`\\Gamma_0 = \\int_0^{\\Delta t} e^{a\\sigma} d\\sigma\\, b` and
    :math:`\\Gamma_1 = \\int_0^{\\Delta t} e^{a(\\Delta t - \\sigma)} (\\sigma/\\Delta t)\\, d\\sigma\\, b`,

    - zero-order hold (input held over each step): :math:`B_0 = \\Gamma_0, B_1 = 0`;
    - first-order hold (input linearly interpolated): :math:`B_0 = \\Gamma_0 - \\Gamma_1, B_1 = \\Gamma_1`.

    Both are exact for inputs of their kind. They come from one exponential of
    the augmented matrix :math:`[[a, b, 0], [0, 0, I/\\Delta t], [0, 0, 0]]\\Delta t`.

    Parameters
    ----------
    a, b
        Continuous state and input matrices (state units per second).
    time_step
        :math:`\\Delta t` [s].
    hold
        ``"zoh"`` or ``"foh"``.
    """
    _check_time_step(time_step)
    if hold not in ("zoh", "foh"):
        raise InputError("hold", f"got {hold!r}; expected 'zoh' or 'foh'")
    a = np.atleast_2d(np.asarray(a, dtype=float))
    b = np.asarray(b, dtype=float)
    b = b.reshape(a.shape[0], -1)
    state, gamma0, gamma1 = hold_matrices(a, b, time_step)
    if hold == "zoh":
        return DiscreteSystem(state, gamma0, np.zeros_like(gamma0), float(time_step), "zoh")
    return DiscreteSystem(state, gamma0 - gamma1, gamma1, float(time_step), "foh")


def hold_matrices(
    a: NDArray[np.float64], b: NDArray[np.float64], time_step: float, fraction: float = 1.0
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """The first-order hold, a fraction :math:`\\theta` into a step (one implementation,
    for the discretisation and the design's inter-sample points).

    .. math::

        z(k + \\theta) = \\Phi_\\theta z(k) + \\Gamma_{0\\theta} u(k) + \\Gamma_{1\\theta} (u(k+1) - u(k))

    from one exponential of :math:`\\theta [[a, b, 0], [0, 0, I], [0, 0, 0]] \\Delta t`
    (the input ramps by :math:`u(k+1) - u(k)` over the whole step). At
    :math:`\\theta = 1`, :math:`\\Gamma_0` and :math:`\\Gamma_1` are those of
    :func:`exact_discretization`.

    Parameters
    ----------
    a, b
        Continuous state (nx, nx) and input (nx, nu) matrices.
    time_step
        :math:`\\Delta t` [s].
    fraction
        :math:`\\theta` in [0, 1].

    Returns
    -------
    tuple of ndarray
        :math:`(\\Phi_\\theta, \\Gamma_{0\\theta}, \\Gamma_{1\\theta})`.
    """
    nx, nu = b.shape
    augmented = np.zeros((nx + 2 * nu, nx + 2 * nu))
    augmented[:nx, :nx] = a * time_step
    augmented[:nx, nx : nx + nu] = b * time_step
    augmented[nx : nx + nu, nx + nu :] = np.eye(nu)
    exponential = expm(augmented if fraction == 1.0 else fraction * augmented)
    return exponential[:nx, :nx], exponential[:nx, nx : nx + nu], exponential[:nx, nx + nu :]


def simulate(system: DiscreteSystem, inputs: ArrayLike) -> NDArray[np.float64]:
    """States of a discrete system from rest, :math:`z(0) = 0`.

    Parameters
    ----------
    system
        The discrete system.
    inputs
        Input samples :math:`u(0), \\dots, u(N)`, shape (N+1,) or (N+1, nu).

    Returns
    -------
    ndarray
        States :math:`z(0), \\dots, z(N)`, shape (N+1, nz).
    """
    u = np.asarray(inputs, dtype=float)
    u = u.reshape(u.shape[0], -1)
    # Fold both input terms into one forcing sequence, then run the recursion.
    forcing = u[:-1] @ system.input_matrix_start.T + u[1:] @ system.input_matrix_end.T
    nz = system.n_states
    length = min(_BLOCK_WIDTH // max(nz, 1), 16)
    if length >= 2 and forcing.shape[0] >= 4 * length:
        return _simulate_blocked(system.state_matrix, forcing, length)
    states = np.zeros((u.shape[0], nz))
    a_transpose = system.state_matrix.T
    for k in range(u.shape[0] - 1):
        states[k + 1] = states[k] @ a_transpose + forcing[k]
    return states


#: Steps a block x states: the blocked recursion's Toeplitz matrix is about this wide (fastest here for 11
#: states, 16 steps a block, 8x the step-by-step loop; for 45 states, 4 steps, 2x).
_BLOCK_WIDTH = 200


def _simulate_blocked(
    state_matrix: NDArray[np.float64], forcing: NDArray[np.float64], length: int
) -> NDArray[np.float64]:
    """:math:`z_{k+1} = A z_k + f_k` from :math:`z_0 = 0`, L steps at a time: the same sums as the loop.

    Within block b (steps bL..bL+L), :math:`z_{bL+j} = A^j z_{bL} + \\sum_{i<j} A^{j-1-i} f_{bL+i}`: the
    forced part of every block is one product with a block-Toeplitz matrix of :math:`A^0..A^{L-1}`, the
    block starts a loop over N/L blocks, then :math:`A^j z_{bL}` one more product. Rounding differs from
    the step-by-step loop's at the 1e-14 level of the states (``tests/test_discretize.py``).
    """
    n, nz = forcing.shape
    blocks = -(-n // length)
    padded = np.zeros((blocks * length, nz))
    padded[:n] = forcing
    padded = padded.reshape(blocks, length * nz)
    a_transpose = state_matrix.T  # row vectors: z_{k+1}^T = z_k^T A^T + f_k^T
    powers = [np.eye(nz)]
    for _ in range(length):
        powers.append(powers[-1] @ a_transpose)
    toeplitz = np.zeros((length * nz, length * nz))
    for i in range(length):
        for j in range(i, length):
            toeplitz[i * nz : (i + 1) * nz, j * nz : (j + 1) * nz] = powers[j - i]
    forced = padded @ toeplitz  # (blocks, L nz): z_{bL+1..bL+L} from z_{bL} = 0
    ends = forced[:, (length - 1) * nz :]
    starts = np.empty((blocks, nz))
    state = np.zeros(nz)
    jump = powers[length]
    for block in range(blocks):
        starts[block] = state
        state = state @ jump + ends[block]
    states = np.empty((n + 1, nz))
    states[0] = 0.0
    states[1:] = (starts @ np.hstack(powers[1:]) + forced).reshape(blocks * length, nz)[:n]
    return states


def play_foh(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    d: NDArray[np.float64],
    inputs: ArrayLike,
    time_step: float,
) -> NDArray[np.float64]:
    """Outputs of :math:`\\dot x = a x + b u,\\ y = c x + d u` from rest, the input linearly
    interpolated between its samples: the exact first-order-hold solution on the samples' grid.

    What :func:`scipy.signal.lsim` with ``interp=True`` computes, by lsim's own formula: one
    exponential of :math:`[[a \\Delta t, b \\Delta t, 0], [0, 0, I], [0, 0, 0]]` gives
    :math:`A_d` and :math:`B_1` (its last block column), :math:`B_0` = its middle block minus
    :math:`B_1`; the recursion then runs in blocks (:func:`simulate`) rather than one Python step a
    sample. The exponential is taken here, not by :func:`hold_matrices`, so that the verification
    does not share the design's discretisation. Equal to lsim to rounding
    (``tests/test_discretize.py``).

    Parameters
    ----------
    a, b, c, d
        Continuous state-space matrices, (nx, nx), (nx, nu), (ny, nx), (ny, nu).
    inputs
        Input samples, (n,) or (n, nu), a step ``time_step`` apart.
    time_step
        The samples' spacing [s].

    Returns
    -------
    ndarray
        Outputs (n, ny).
    """
    _check_time_step(time_step)
    u = np.asarray(inputs, dtype=float)
    u = u.reshape(u.shape[0], -1)
    state_matrix, start, end = _lsim_hold(a, b, u.shape[1], time_step)
    states = simulate(DiscreteSystem(state_matrix, start, end, float(time_step), "foh"), u)
    return states @ np.asarray(c, dtype=float).T + u @ np.asarray(d, dtype=float).reshape(-1, u.shape[1]).T


def _lsim_hold(
    a: ArrayLike, b: ArrayLike, n_inputs: int, time_step: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """:math:`(A_d, B_0, B_1)` of a linearly interpolated input by lsim's formula: one exponential of
    :math:`[[a \\Delta t, b \\Delta t, 0], [0, 0, I], [0, 0, 0]]`, :math:`B_1` its last block column,
    :math:`B_0` its middle block minus :math:`B_1` (not :func:`hold_matrices`: the verification keeps
    its own discretisation)."""
    a = np.atleast_2d(np.asarray(a, dtype=float))
    nx, nu = a.shape[0], n_inputs
    augmented = np.zeros((nx + 2 * nu, nx + 2 * nu))
    augmented[:nx, :nx] = a * time_step
    augmented[:nx, nx : nx + nu] = np.asarray(b, dtype=float).reshape(nx, nu) * time_step
    augmented[nx : nx + nu, nx + nu :] = np.eye(nu)
    exponential = expm(augmented)
    end = exponential[:nx, nx + nu :]
    return exponential[:nx, :nx], exponential[:nx, nx : nx + nu] - end, end


def play_foh_between(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    d: NDArray[np.float64],
    inputs: ArrayLike,
    time_step: float,
    *,
    fine_factor: int,
) -> NDArray[np.float64]:
    """:func:`play_foh` of the samples linearly interpolated onto ``fine_factor`` points a step, without
    running the recursion on the fine grid: the same outputs to rounding, at the fine grid's
    :math:`t_k + j h`, :math:`h` = ``time_step`` / ``fine_factor``.

    One exponential (lsim's augmented matrix, as :func:`play_foh`, at the fine step :math:`h`) gives
    :math:`A_h, B_{0,h}, B_{1,h}`. Within step k the input is
    :math:`u_k + (j / F)(u_{k+1} - u_k)`, so the fine recursion's states are
    :math:`z(t_k + j h) = A_h^j z_k + P_j u_k + Q_j u_{k+1}` with

    .. math::

        P_{j+1} = A_h P_j + (1 - j/F) B_{0,h} + (1 - (j+1)/F) B_{1,h}, \\qquad
        Q_{j+1} = A_h Q_j + (j/F) B_{0,h} + ((j+1)/F) B_{1,h},

    the recursion runs on the samples (:math:`z_{k+1} = A_h^F z_k + P_F u_k + Q_F u_{k+1}`), and every
    fine output is one product of the sampled states with :math:`[C A_h^j]_j`: the cost of the
    recursion drops by F and the outputs cost :math:`n_y n_z` a fine point (the verification's
    independent playback at the samples' price; ``tests/test_discretize.py`` against :func:`play_foh`).

    Parameters
    ----------
    a, b, c, d
        Continuous state-space matrices, (nx, nx), (nx, nu), (ny, nx), (ny, nu).
    inputs
        Input samples, (n,) or (n, nu), a step ``time_step`` [s] apart.
    time_step
        The samples' spacing [s].
    fine_factor
        Fine points a step F (>= 1).

    Returns
    -------
    ndarray
        Outputs ((n - 1) F + 1, ny) on the fine grid.
    """
    _check_time_step(time_step)
    if isinstance(fine_factor, bool) or not isinstance(fine_factor, (int, np.integer)) or fine_factor < 1:
        raise InputError("fine_factor", f"got {fine_factor!r}; expected a whole number >= 1")
    factor = int(fine_factor)
    a = np.atleast_2d(np.asarray(a, dtype=float))
    nx = a.shape[0]
    u = np.asarray(inputs, dtype=float)
    u = u.reshape(u.shape[0], -1)
    nu = u.shape[1]
    b = np.asarray(b, dtype=float).reshape(nx, nu)
    c = np.asarray(c, dtype=float).reshape(-1, nx)
    d = np.asarray(d, dtype=float).reshape(c.shape[0], nu)
    a_fine, b0, b1 = _lsim_hold(a, b, nu, time_step / factor)
    power, start, end = np.eye(nx), np.zeros((nx, nu)), np.zeros((nx, nu))
    state_maps, start_maps, end_maps = [], [], []  # C A^j, C P_j + D (1 - j/F), C Q_j + D j/F, j = 0..F-1
    for j in range(factor):
        weight = j / factor
        state_maps.append(c @ power)
        start_maps.append(c @ start + d * (1.0 - weight))
        end_maps.append(c @ end + d * weight)
        following = (j + 1) / factor
        start = a_fine @ start + b0 * (1.0 - weight) + b1 * (1.0 - following)
        end = a_fine @ end + b0 * weight + b1 * following
        power = a_fine @ power
    states = simulate(DiscreteSystem(power, start, end, float(time_step), "foh"), u)
    ny, n = c.shape[0], u.shape[0]
    outputs = np.empty(((n - 1) * factor + 1, ny))
    # Column j ny + i of each product is output i at t_k + j h: rows k, then j, then i, in time order.
    inner = states[:-1] @ np.vstack(state_maps).T + u[:-1] @ np.vstack(start_maps).T + u[1:] @ np.vstack(end_maps).T
    outputs[:-1] = inner.reshape((n - 1) * factor, ny)
    outputs[-1] = c @ states[-1] + d @ u[-1]
    return outputs


def _check_time_step(time_step: float) -> None:
    if not (isinstance(time_step, (int, float)) and np.isfinite(time_step) and time_step > 0):
        raise InputError("design.time_step", f"got {time_step!r}; expected a positive time step [s]")


def _load_matrix(load: ArrayLike, n: int) -> NDArray[np.float64]:
    matrix = np.asarray(load, dtype=float)
    matrix = matrix.reshape(n, -1) if matrix.size % n == 0 and matrix.ndim <= 2 else matrix
    if matrix.ndim != 2 or matrix.shape[0] != n:
        raise InputError("load", f"got shape {np.shape(load)}; expected ({n},) or ({n}, m)")
    return matrix
