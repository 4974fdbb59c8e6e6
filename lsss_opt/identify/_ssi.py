"""Covariance-driven stochastic subspace identification (SSI-cov), output only.

With output correlations :math:`R_k = E[y_{t+k} y_t^T]` the block Toeplitz
matrix of lags 1..2p-1 factors as observability times controllability,

.. math::

    T_{p} = \\begin{bmatrix} R_p & \\cdots & R_1 \\\\ \\vdots & & \\vdots \\\\
    R_{2p-1} & \\cdots & R_p \\end{bmatrix} = O_p \\, \\Gamma_p ,
    \\qquad O_p = U_n S_n^{1/2},

so that for model order n, :math:`C = O_p[1{:}l]` and
:math:`A = O_p[1{:}(p-1)l]^{+} \\, O_p[l{+}1{:}pl]`. The eigenvalues
:math:`\\mu` of A give the poles :math:`\\lambda = \\ln(\\mu)/\\Delta t`,
frequencies :math:`|\\lambda|/2\\pi` [Hz], damping ratios
:math:`-\\mathrm{Re}\\,\\lambda/|\\lambda|`, and :math:`C\\psi` the shapes
(Peeters and De Roeck 1999).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["output_correlations", "ssi_cov_poles"]


def output_correlations(outputs: NDArray[np.float64], max_lag: int) -> NDArray[np.float64]:
    """Unbiased correlations :math:`R_k`, k = 0..max_lag, of zero-mean outputs (FFT).

    Parameters
    ----------
    outputs
        Samples x channels.
    max_lag
        Largest lag [samples].

    Returns
    -------
    ndarray
        (max_lag + 1, channels, channels), ``R[k, i, j] = mean(y_i[t + k] y_j[t])``.
    """
    n_samples, n_channels = outputs.shape
    size = 1 << int(np.ceil(np.log2(2 * n_samples)))
    spectra = np.fft.rfft(outputs, n=size, axis=0)
    correlations = np.empty((max_lag + 1, n_channels, n_channels))
    for i in range(n_channels):
        # y_i[t + k] y_j[t] summed over t is the inverse transform of Y_i conj(Y_j).
        lagged = np.fft.irfft(spectra[:, i : i + 1] * np.conj(spectra), n=size, axis=0)[: max_lag + 1]
        correlations[:, i, :] = lagged
    return correlations / (n_samples - np.arange(max_lag + 1))[:, None, None]


def _leading_singular(matrix: NDArray[np.float64], count: int) -> tuple[NDArray, NDArray]:
    """The leading left singular vectors and values (all of them for a small matrix)."""
    if count >= matrix.shape[0] // 4:
        left, values, _ = np.linalg.svd(matrix, full_matrices=False)
        return left, values
    from scipy.sparse.linalg import svds

    # Only the leading `count` are used; a Krylov solver finds them in a fraction of a full SVD.
    left, values, _ = svds(matrix, k=count + 1, v0=np.ones(matrix.shape[1]), solver="arpack")
    order = np.argsort(values)[::-1]
    return left[:, order], values[order]


def ssi_cov_poles(
    correlations: NDArray[np.float64],
    time_step: float,
    *,
    orders: NDArray[np.int64],
    block_rows: int,
    band: tuple[float, float],
    max_damping: float,
) -> list[tuple[int, NDArray[np.float64], NDArray[np.float64], NDArray[np.complex128]]]:
    """Poles and shapes at each model order, physical ones in the band only.

    Parameters
    ----------
    correlations
        :func:`output_correlations` up to lag 2 * block_rows or more.
    time_step
        Sampling step [s].
    orders
        Model orders, ascending, even.
    block_rows
        p, lags of the Toeplitz matrix (p * channels >= the largest order).
    band
        Frequencies kept [Hz].
    max_damping
        Poles more damped are dropped [-].
    """
    n_channels = correlations.shape[1]
    p = block_rows
    toeplitz = np.empty((p * n_channels, p * n_channels))
    for row in range(p):
        for col in range(p):
            toeplitz[row * n_channels : (row + 1) * n_channels, col * n_channels : (col + 1) * n_channels] = (
                correlations[p + row - col]
            )
    left, values = _leading_singular(toeplitz, int(max(orders)))
    poles = []
    for order in orders:
        observability = left[:, :order] * np.sqrt(values[:order])
        output_matrix = observability[:n_channels]
        state_matrix = np.linalg.lstsq(observability[:-n_channels], observability[n_channels:], rcond=None)[0]
        eigenvalues, vectors = np.linalg.eig(state_matrix)
        with np.errstate(divide="ignore", invalid="ignore"):
            continuous = np.log(eigenvalues.astype(complex)) / time_step
        frequency = np.abs(continuous) / (2.0 * np.pi)
        damping = -np.real(continuous) / np.abs(continuous)
        keep = (
            (np.imag(continuous) > 0)
            & np.isfinite(frequency)
            & (frequency >= band[0])
            & (frequency <= band[1])
            & (damping > 0)
            & (damping < max_damping)
        )
        order_index = np.argsort(frequency[keep])
        shapes = (output_matrix @ vectors[:, keep])[:, order_index]
        poles.append((int(order), frequency[keep][order_index], damping[keep][order_index], shapes))
    return poles
