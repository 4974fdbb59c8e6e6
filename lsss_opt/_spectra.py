"""Exact pseudo-acceleration response spectra (:mod:`lsss_opt.scorecard`'s): every 5 %-damped
oscillator driven by a motion linear between its samples, stepped exactly (first-order hold, Nigam and
Jennings' 1969 recursion written as a state-space step), numpy only."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError

__all__ = ["DEFAULT_PERIODS", "SPECTRUM_DAMPING", "pseudo_acceleration_spectrum"]

#: Oscillator periods of the spectra [s]: 0.05-10 s, 60 log-spaced.
DEFAULT_PERIODS = np.geomspace(0.05, 10.0, 60)
#: Damping ratio of the spectra's oscillators [-].
SPECTRUM_DAMPING = 0.05


def _oscillator_steps(
    periods: NDArray[np.float64], damping: float, time_step: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Exact one-step maps of ``u'' + 2 z w u' + w^2 u = -a(t)`` for ``a`` linear over the step.

    Returns ``(A, B0, B1)``, shapes (P, 2, 2), (P, 2), (P, 2): ``s_{k+1} = A s_k + B0 a_k + B1 a_{k+1}``
    with ``s = (u, u')``, from the matrix exponential of the augmented system (first-order hold).
    """
    from scipy.linalg import expm

    a_matrices = np.empty((periods.size, 2, 2))
    b0 = np.empty((periods.size, 2))
    b1 = np.empty((periods.size, 2))
    for index, period in enumerate(periods):
        omega = 2.0 * np.pi / period
        system = np.array([[0.0, 1.0], [-(omega**2), -2.0 * damping * omega]])
        # States (u, u', a, a'): a' is the step's constant slope, so a(t) = a_k + t (a_{k+1} - a_k) / dt.
        augmented = np.zeros((4, 4))
        augmented[:2, :2] = system
        augmented[1, 2] = -1.0
        augmented[2, 3] = 1.0
        step = expm(augmented * time_step)
        a_matrices[index] = step[:2, :2]
        from_value, from_slope = step[:2, 2], step[:2, 3]
        # a_k enters as the value, (a_{k+1} - a_k) / dt as the slope.
        b0[index] = from_value - from_slope / time_step
        b1[index] = from_slope / time_step
    return a_matrices, b0, b1


def _free_response(
    step: NDArray[np.float64], start: NDArray[np.float64], steps: NDArray[np.int_]
) -> NDArray[np.float64]:
    """First component of ``step**k @ start`` for every k in ``steps``, in closed form from the
    eigenvalues of the 2 x 2 ``step`` (real arithmetic for a complex pair: ``|l|^k`` and ``cos``/``sin``
    of ``k arg l``, much faster than complex powers)."""
    eigenvalues, vectors = np.linalg.eig(step)
    weights = np.linalg.solve(vectors, start.astype(complex))
    coefficients = vectors[0] * weights
    if abs(eigenvalues[0].imag) > 0:  # a conjugate pair: twice the real part of one term
        radius, angle = np.abs(eigenvalues[0]), np.angle(eigenvalues[0])
        c = 2.0 * coefficients[0]
        decay = np.exp(steps * np.log(radius))
        return decay * (c.real * np.cos(steps * angle) - c.imag * np.sin(steps * angle))
    return np.real(coefficients[None, :] * eigenvalues[None, :] ** steps[:, None]).sum(axis=1)


#: Samples x oscillators x histories of the forcing terms held at once [-] (32 MB of float64).
_CHUNK_ELEMENTS = 4_000_000


def _filtered_peaks(
    numerators: NDArray[np.float64],
    denominators: NDArray[np.float64],
    values: NDArray[np.float64],
    free: NDArray[np.float64] | None,
) -> NDArray[np.float64]:
    """max_k |y_k| of every second-order recursive filter (P, 3 coefficients each, from rest) on every
    history (N, m), ``free[p, k] * values[0]`` added to each output where given: (P, m).

    ``y_k = n_0 x_k + n_1 x_{k-1} + n_2 x_{k-2} - d_1 y_{k-1} - d_2 y_{k-2}``, every oscillator and history
    a step at once: numpy only (scipy.signal would cost a design a second of import; its ``lfilter`` is
    1.4-1.8x faster here, 0.1-0.2 s on a 5-story design, tests/test_imports.py).
    """
    n_steps, m = values.shape
    count = numerators.shape[0]
    n0, n1, n2 = (numerators[:, i, None] for i in range(3))
    d1, d2 = denominators[:, 1, None], denominators[:, 2, None]
    padded = np.vstack([np.zeros((2, m)), values])
    start = values[0][None, :]
    peak = np.zeros((count, m))
    previous, before = np.zeros((count, m)), np.zeros((count, m))
    scratch = np.empty((count, m))
    chunk = max(1, _CHUNK_ELEMENTS // (count * m))
    for first in range(0, n_steps, chunk):
        last = min(n_steps, first + chunk)
        forcing = (
            n0[None] * padded[first + 2 : last + 2, None, :]
            + n1[None] * padded[first + 1 : last + 1, None, :]
            + n2[None] * padded[first:last, None, :]
        )
        for offset in range(last - first):
            output = forcing[offset]
            np.multiply(d1, previous, out=scratch)
            output -= scratch
            np.multiply(d2, before, out=scratch)
            output -= scratch
            if free is None:
                np.abs(output, out=scratch)
            else:
                np.multiply(free[:, first + offset, None], start, out=scratch)
                scratch += output
                np.abs(scratch, out=scratch)
            np.maximum(peak, scratch, out=peak)
            before, previous = previous, output
    return peak


def pseudo_acceleration_spectrum(
    acceleration: ArrayLike,
    time_step: float,
    *,
    periods: ArrayLike | None = None,
    damping: float = SPECTRUM_DAMPING,
) -> NDArray[np.float64]:
    """Pseudo-acceleration response spectrum of an acceleration history.

    .. math::

        S_a(T) = \\omega^2 \\max_t |u(t)|, \\qquad
        \\ddot u + 2 \\zeta \\omega \\dot u + \\omega^2 u = -a(t), \\quad \\omega = 2 \\pi / T,

    the oscillator starting at rest and ``a`` linear between its samples (exact).

    Parameters
    ----------
    acceleration
        Base (or floor) absolute acceleration at ``k * time_step``, (N,) or (N, m) for m histories [m/s^2].
    time_step
        Sample spacing [s].
    periods
        Oscillator periods [s] (default :data:`DEFAULT_PERIODS`, 0.05-10 s).
    damping
        Oscillator damping ratio [-] (default 0.05).

    Returns
    -------
    ndarray
        (P,) or (P, m) spectral pseudo-accelerations [m/s^2].
    """
    values = np.asarray(acceleration, dtype=float)
    single = values.ndim == 1
    values = values[:, None] if single else values
    chosen = DEFAULT_PERIODS if periods is None else np.asarray(periods, dtype=float).reshape(-1)
    if values.ndim != 2 or values.shape[0] < 2 or not np.all(np.isfinite(values)):
        raise InputError("acceleration", f"got shape {np.shape(acceleration)}; expected (N,) or (N, m) finite samples")
    if not (np.isfinite(time_step) and time_step > 0):
        raise InputError("time_step", f"got {time_step!r}; expected a positive step [s]")
    if chosen.size == 0 or not np.all(np.isfinite(chosen) & (chosen > 0)):
        raise InputError("periods", "expected positive finite oscillator periods [s]")
    if not (np.isfinite(damping) and 0 <= damping < 1):
        raise InputError("damping", f"got {damping!r}; expected a damping ratio in [0, 1)")
    a_matrices, b0, b1 = _oscillator_steps(chosen, damping, time_step)
    steps = np.arange(values.shape[0])
    numerators = np.empty((chosen.size, 3))
    denominators = np.empty((chosen.size, 3))
    free = np.zeros((chosen.size, values.shape[0])) if np.any(values[0] != 0.0) else None
    for index in range(chosen.size):
        a_step, first, second = a_matrices[index], b0[index], b1[index]
        # s_{k+1} = A s_k + B0 a_k + B1 a_{k+1} with r_k = s_k - B1 a_k becomes a standard
        # r_{k+1} = A r_k + (A B1 + B0) a_k, u_k = r_k[0] + B1[0] a_k: a recursive filter
        # from rest plus the free response of r_0 = -B1 a_0 (the oscillator itself starts at rest).
        # Its transfer function in closed form (2 x 2): d + c adj(zI - A) b / det(zI - A), c = (1, 0).
        gain = a_step @ second + first
        denominators[index] = [1.0, -np.trace(a_step), np.linalg.det(a_step)]
        numerators[index] = second[0] * denominators[index] + np.array(
            [0.0, gain[0], a_step[0, 1] * gain[1] - a_step[1, 1] * gain[0]]
        )
        if free is not None:
            free[index] = _free_response(a_step, -second, steps)
    peak = _filtered_peaks(numerators, denominators, values, free)
    spectrum = (2.0 * np.pi / chosen)[:, None] ** 2 * peak
    return spectrum[:, 0] if single else spectrum
