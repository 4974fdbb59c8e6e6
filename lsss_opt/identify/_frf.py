"""Forced-vibration modal analysis: H1 FRFs and the modal fit to the measured load and response.

The shaker's floor feels the reaction of the moving mass, :math:`-m_s \\ddot x_m`,
so with the recorded force channel :math:`F = m_s \\ddot x_m` [N] the load on
the building is :math:`u = -F` and its accelerances are

.. math::

    H_{js}(\\omega) = \\sum_r A_{jr} \\, g_r(\\omega) + L_j + U_j \\omega^2 , \\qquad
    g_r(\\omega) = \\frac{-\\omega^2}{\\omega_r^2 - \\omega^2 + 2 i \\zeta_r \\omega_r \\omega},

with real modal constants :math:`A_{jr} = \\phi_{jr}\\phi_{sr}` of the
mass-normalised modes [kg^-1/2] and residual terms for the modes below (L) and
above (U) the band. The driving point gives :math:`\\phi_{sr} = \\sqrt{A_{sr}}`,
then :math:`\\phi_{jr} = A_{jr}/\\phi_{sr}`: mass-normalised shapes with no
masses given.

The H1 estimate :math:`S_{uy}/S_{uu}` (Welch, Hann, half overlap) with its
coherence is what the report shows. The fit itself is made on the DFT of the
whole record, :math:`Y_j(\\omega_k) = H_{js}(\\omega_k) U(\\omega_k) + T_j(\\omega_k)`,
with the transient term :math:`T_j = \\sum_r c_{jr}/(i\\omega - \\lambda_r) + \\bar c_{jr}/(i\\omega - \\bar\\lambda_r)`
(same poles) that absorbs the record's start and end: a frequency-domain
output-error fit (Pintelon and Schoukens 2012) whose resolution is the record
length, free of the window bias of Welch segments that inflated the damping of
lightly damped low modes. Poles are nonlinear (Levenberg-Marquardt from the
SSI-cov start), everything else linear and solved at every step (LSFD by
variable projection).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

#: Largest damping ratio a fitted pole may reach [-]; one that ends there is no mode.
MAX_FIT_DAMPING = 0.5
#: Sensor noise is measured between these multiples of the band's top and of the rate.
NOISE_BAND = (1.25, 0.45)
#: Away from the resonances the fit keeps one DFT bin in this many.
SPARSE_STRIDE = 4

__all__ = ["ForcedFit", "FrequencyResponse", "fit_forced", "h1_estimate", "synthesize"]


@dataclass(frozen=True)
class FrequencyResponse:
    """H1 accelerances from the floor load to each floor, with coherence.

    Attributes
    ----------
    frequencies : ndarray
        [Hz].
    accelerance : ndarray
        Complex, frequencies x floors [(m/s^2)/N].
    coherence : ndarray
        Ordinary coherence of load and each floor [-].
    averages : int
        Welch segments averaged.
    """

    frequencies: NDArray[np.float64]
    accelerance: NDArray[np.complex128]
    coherence: NDArray[np.float64]
    averages: int


@dataclass(frozen=True)
class ForcedFit:
    """Result of :func:`fit_forced`.

    Attributes
    ----------
    frequencies : ndarray
        [Hz].
    damping_ratios : ndarray
        [-].
    constants : ndarray
        Modal constants :math:`A_{jr}`, floors x modes [kg^-1].
    residuals : ndarray
        L and U of each floor, 2 x floors (U per :math:`(\\omega/\\omega_{top})^2`).
    top : float
        :math:`\\omega_{top}` [rad/s] that scales U.
    frequency_std, damping_std : ndarray
        Standard errors from the fit's Jacobian, :math:`s^2 (J^T J)^{-1}` [Hz], [-].
    constant_std : ndarray
        Standard errors of the modal constants, floors x modes [kg^-1].
    """

    frequencies: NDArray[np.float64]
    damping_ratios: NDArray[np.float64]
    constants: NDArray[np.float64]
    residuals: NDArray[np.float64]
    top: float
    frequency_std: NDArray[np.float64]
    damping_std: NDArray[np.float64]
    constant_std: NDArray[np.float64]


def h1_estimate(
    accelerations: NDArray[np.float64], load: NDArray[np.float64], time_step: float, *, segment: int
) -> FrequencyResponse:
    """H1 estimator :math:`S_{uy}/S_{uu}` with Hann-windowed, half-overlapping Welch segments."""
    from scipy import signal

    fs = 1.0 / time_step
    options = {"fs": fs, "nperseg": segment, "noverlap": segment // 2, "window": "hann", "detrend": "constant"}
    frequencies, auto_load = signal.welch(load, **options)
    _, cross = signal.csd(load[:, None], accelerations, axis=0, **options)
    _, auto_out = signal.welch(accelerations, axis=0, **options)
    with np.errstate(divide="ignore", invalid="ignore"):
        accelerance = cross / auto_load[:, None]
        coherence = np.abs(cross) ** 2 / (auto_load[:, None] * auto_out)
    averages = 1 + (load.size - segment) // (segment - segment // 2)
    return FrequencyResponse(frequencies, np.nan_to_num(accelerance), np.nan_to_num(coherence), int(averages))


def _modal_columns(omega: NDArray[np.float64], natural: NDArray[np.float64], damping: NDArray[np.float64]) -> NDArray:
    w = omega[:, None]
    return -(w**2) / (natural[None, :] ** 2 - w**2 + 2j * damping[None, :] * natural[None, :] * w)


def _design(
    omega: NDArray[np.float64], load: NDArray[np.complex128], natural: NDArray[np.float64], damping: NDArray[np.float64]
) -> NDArray[np.complex128]:
    """Columns: each mode's response to the load, the residuals, the transient terms."""
    top = float(omega[-1])
    modes = _modal_columns(omega, natural, damping) * load[:, None]
    residual = np.column_stack([load, load * (omega / top) ** 2])
    pole = -damping * natural + 1j * natural * np.sqrt(1.0 - damping**2)
    s = 1j * omega[:, None]
    first = 1.0 / (s - pole[None, :])
    second = 1.0 / (s - np.conj(pole)[None, :])
    transient = np.column_stack([first + second, 1j * (first - second)]) * top
    return np.column_stack([modes, residual, transient])


def _solve(design: NDArray[np.complex128], response: NDArray[np.complex128]) -> tuple[NDArray, NDArray]:
    """Real coefficients (columns x floors) and the real-stacked residuals."""
    matrix = np.vstack([design.real, design.imag])
    target = np.vstack([response.real, response.imag])
    scale = np.linalg.norm(matrix, axis=0)
    scale[scale == 0] = 1.0
    coefficients = np.linalg.lstsq(matrix / scale, target, rcond=None)[0] / scale[:, None]
    return coefficients, target - matrix @ coefficients


def _compensated(
    design: NDArray[np.complex128],
    load: NDArray[np.complex128],
    response: NDArray[np.complex128],
    load_noise: float,
    n_modes: int,
) -> NDArray[np.float64]:
    """Bias-compensated least squares for the linear coefficients (poles held).

    The columns that multiply the measured load carry its sensor noise
    :math:`N_u` (power :math:`\\sigma_u^2` a bin), so the normal matrix is
    biased by :math:`\\sigma_u^2 \\mathrm{Re}\\sum_k \\psi_k^H \\psi_k`, with
    :math:`\\psi_k` the columns divided by the load. Subtracting it makes the
    modal constants consistent where the load's own level is low (below the
    first mode of a displacement-driven shaker, whose force grows as
    :math:`\\omega^2`), which plain least squares (like H1) underestimates.
    """
    columns = n_modes + 2
    shapes = np.zeros_like(design)
    shapes[:, :columns] = design[:, :columns] / load[:, None]
    normal = np.real(design.conj().T @ design) - load_noise * np.real(shapes.conj().T @ shapes)
    right = np.real(design.conj().T @ response)
    scale = np.sqrt(np.clip(np.diag(np.real(design.conj().T @ design)), 1e-300, None))
    return np.linalg.solve(normal / np.outer(scale, scale), right / scale[:, None]) / scale[:, None]


def _noise_levels(
    response: NDArray[np.complex128], load: NDArray[np.complex128], bins: NDArray[np.float64], band, rate: float
) -> tuple[float, NDArray[np.float64]] | None:
    """Sensor-noise power a DFT bin of the load and of each floor, from the bins above the band.

    The test excites only the band, so above it the records hold the sensors'
    (white) noise; None where the rate leaves no such bins.
    """
    above = (bins > NOISE_BAND[0] * band[1]) & (bins < NOISE_BAND[1] * rate)
    if np.count_nonzero(above) < 50:
        return None
    return float(np.mean(np.abs(load[above]) ** 2)), np.mean(np.abs(response[above]) ** 2, axis=0)


def fit_forced(
    accelerations: NDArray[np.float64],
    load: NDArray[np.float64],
    time_step: float,
    *,
    frequencies: NDArray[np.float64],
    damping_ratios: NDArray[np.float64],
    band: tuple[float, float],
) -> ForcedFit:
    """Fit poles, modal constants and residuals to the whole record's DFT.

    Parameters
    ----------
    accelerations
        Samples x floors [m/s^2].
    load
        Force on the shaker's floor [N] (minus the force channel).
    time_step
        [s].
    frequencies, damping_ratios
        Starting poles [Hz], [-].
    band
        DFT bins fitted [Hz].
    """
    from scipy.optimize import least_squares

    response = np.fft.rfft(accelerations - accelerations.mean(axis=0), axis=0)
    load_spectrum = np.fft.rfft(load - load.mean())
    bins = np.fft.rfftfreq(load.size, time_step)
    noise = _noise_levels(response, load_spectrum, bins, band, 1.0 / time_step)
    keep = (bins >= band[0]) & (bins <= band[1])
    # Every bin near a resonance, one in SPARSE_STRIDE elsewhere: the poles are decided
    # near the peaks, and the fit's cost scales with the bins.
    width = np.maximum(10.0 * np.clip(damping_ratios, 0.005, 0.2) * frequencies, 5.0 * bins[1])
    near = np.any(np.abs(bins[:, None] - frequencies[None, :]) < width[None, :], axis=1)
    inside = np.flatnonzero(keep)
    keep[inside] = near[inside] | (np.arange(inside.size) % SPARSE_STRIDE == 0)
    keep[inside[-1]] = True
    omega = 2.0 * np.pi * bins[keep]
    response = response[keep]
    load_spectrum = load_spectrum[keep]
    norm = float(np.sqrt(np.mean(np.abs(response) ** 2)))
    response = response / norm
    n = frequencies.size

    def unpack(theta: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
        return 2.0 * np.pi * np.exp(theta[:n]), np.exp(theta[n:])

    def fitted(theta: NDArray[np.float64]):
        return _solve(_design(omega, load_spectrum, *unpack(theta)), response)

    start = np.concatenate([np.log(frequencies), np.log(np.clip(damping_ratios, 2e-4, 0.4))])
    # Each pole stays near its start (+/-10 % in frequency) and physically damped.
    lower = np.concatenate([start[:n] - 0.1, np.full(n, np.log(1e-4))])
    upper = np.concatenate([start[:n] + 0.1, np.full(n, np.log(MAX_FIT_DAMPING))])
    solution = least_squares(
        lambda t: fitted(t)[1].ravel(),
        start,
        bounds=(lower, upper),
        method="trf",
        x_scale=np.concatenate([np.full(n, 1e-3), np.full(n, 0.05)]),
    )
    theta = solution.x
    coefficients, errors = fitted(theta)
    if noise is not None:
        coefficients = _compensated(_design(omega, load_spectrum, *unpack(theta)), load_spectrum, response, noise[0], n)
    coefficients *= norm
    # Standard errors: s^2 (J^T J)^-1, in the log parameters, then relative.
    dof = max(errors.size - theta.size - coefficients.size, 1)
    variance = float(np.sum(errors**2)) / dof
    try:
        covariance = variance * np.linalg.inv(solution.jac.T @ solution.jac)
        log_std = np.sqrt(np.clip(np.diag(covariance), 0.0, None))
    except np.linalg.LinAlgError:
        log_std = np.full(theta.size, np.nan)
    fitted_f = np.exp(theta[:n])
    fitted_z = np.exp(theta[n:])
    # Standard errors of the modal constants with the poles held: s_j^2 (X^T X)^-1 per floor.
    matrix = _design(omega, load_spectrum, *unpack(theta))
    stacked = np.vstack([matrix.real, matrix.imag])
    floor_variance = np.sum(errors**2, axis=0) / max(stacked.shape[0] - stacked.shape[1], 1)
    inverse = np.diag(np.linalg.pinv(stacked.T @ stacked))[:n]
    constant_std = norm * np.sqrt(np.outer(floor_variance, np.clip(inverse, 0.0, None)))
    return ForcedFit(
        constant_std=constant_std,
        frequencies=fitted_f,
        damping_ratios=fitted_z,
        constants=coefficients[:n].T,
        residuals=coefficients[n : n + 2],
        top=float(omega[-1]),
        frequency_std=fitted_f * log_std[:n],
        damping_std=fitted_z * log_std[n:],
    )


def synthesize(fit: ForcedFit, frequencies_hz: NDArray[np.float64]) -> NDArray[np.complex128]:
    """Accelerance of the fitted model (modes and residuals), frequencies x floors [(m/s^2)/N]."""
    omega = 2.0 * np.pi * np.asarray(frequencies_hz, dtype=float)
    modes = _modal_columns(omega, 2.0 * np.pi * fit.frequencies, fit.damping_ratios) @ fit.constants.T
    return modes + fit.residuals[0][None, :] + np.outer((omega / fit.top) ** 2, fit.residuals[1])
