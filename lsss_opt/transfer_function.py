"""The paper's transfer-function motion transformation (Eqs. 8-13, 25).

With the receptance :math:`H(s) = [M s^2 + C s + K]^{-1}` (Eq. 6), a ground
acceleration produces :math:`X = -H M l \\ddot X_g` (Eq. 8) and a shaker of mass
:math:`m_s` on floor p produces :math:`X' = -H_{:p} m_s \\ddot X_{sa}` (Eq. 10).
Matching floor i gives the filter of Eq. 12,

.. math::

    T_i(s) = \\frac{(H(s) M l)_i}{H_{ip}(s)\\, m_s},
    \\qquad \\ddot X_{sa} = T_i \\ddot X_g,

and matching the drift between floors i and k the filter of Eq. 25,

.. math::

    T_{ik}(s) = \\frac{(H(s) M l)_i - (H(s) M l)_k}{(H_{ip}(s) - H_{kp}(s))\\, m_s}.

(For a diagonal M, :math:`(H M l)_i = \\sum_j H_{ij} m_j`, the paper's form.)
Filters are applied to sampled records in the frequency domain, with zero
padding long enough for the filter's and the building's impulse responses to
die out, so that the circular convolution of the DFT does not wrap around.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from .building import Building
from .discretize import structural_state_space
from .errors import InputError

__all__ = [
    "TransferFunctionResult",
    "apply_filter",
    "filter_poles",
    "frequency_domain_response",
    "padded_length",
    "transfer_function_filter",
    "transfer_function_method",
]

#: Impulse responses are treated as gone once they decay by this factor.
_DECAY = 1e-9


def _target_vector(building: Building, floor: int, lower_floor: int | None) -> NDArray[np.float64]:
    vector = np.zeros(building.n_floors)
    vector[building.floor_index(floor, field_name="target.floor")] = 1.0
    if lower_floor is not None:
        lower = building.floor_index(lower_floor, field_name="target.lower_floor")
        if lower_floor == floor:
            raise InputError("target.lower_floor", f"got {lower_floor}; expected a floor other than {floor}")
        vector[lower] -= 1.0
    return vector


def transfer_function_filter(
    building: Building,
    frequencies: ArrayLike,
    *,
    floor: int,
    shaker_floor: int,
    shaker_mass: float,
    lower_floor: int | None = None,
) -> NDArray[np.complex128]:
    """The motion-transformation filter :math:`T(i 2\\pi f)` of Eq. 12 or Eq. 25.

    Parameters
    ----------
    building
        The building model.
    frequencies
        Frequencies f [Hz].
    floor
        Floor whose displacement is matched (1-based from the bottom).
    shaker_floor
        Floor the shaker stands on (1-based).
    shaker_mass
        Moving mass :math:`m_s` [kg].
    lower_floor
        If given, match the drift :math:`x_{floor} - x_{lower}` instead (Eq. 25).

    Returns
    -------
    ndarray
        Complex filter values [-] (shaker acceleration per ground acceleration).
    """
    target = _target_vector(building, floor, lower_floor)
    shaker = building.floor_index(shaker_floor)
    if not (np.isfinite(shaker_mass) and shaker_mass > 0):
        raise InputError("shaker.moving_mass", f"got {shaker_mass!r} kg; expected > 0")
    receptance = building.receptance(frequencies)
    base_load = building.mass @ np.ones(building.n_floors)
    numerator = (receptance @ base_load) @ target
    denominator = (receptance[..., :, shaker] @ target) * shaker_mass
    return numerator / denominator


def filter_poles(
    building: Building, *, floor: int, shaker_floor: int, shaker_mass: float, lower_floor: int | None = None
) -> NDArray[np.complex128]:
    """Poles of the filter T [rad/s]: the building's poles and the zeros of the
    shaker-to-target transfer function (its transmission zeros).

    Zeros in the right half-plane make T non-causal: the filtered command then
    starts before the record does.
    """
    target = _target_vector(building, floor, lower_floor)
    shaker = building.floor_index(shaker_floor)
    load = np.zeros(building.n_floors)
    load[shaker] = -shaker_mass
    a, b = structural_state_space(building, load)
    c = np.concatenate([target, np.zeros(building.n_floors)])[None, :]
    n = a.shape[0]
    # Transmission zeros: finite generalised eigenvalues of the Rosenbrock pencil.
    pencil = np.block([[a, b], [c, np.zeros((1, 1))]])
    mass = np.block([[np.eye(n), np.zeros((n, 1))], [np.zeros((1, n + 1))]])
    zeros = scipy.linalg.eigvals(pencil, mass)
    zeros = zeros[np.isfinite(zeros)]
    return np.concatenate([np.linalg.eigvals(a), zeros])


def padded_length(n_samples: int, time_step: float, poles: ArrayLike) -> int:
    """DFT length with enough zero padding that responses with these poles do
    not wrap around: the record plus the time for the slowest pole to decay by
    a factor of 1e9, rounded up to a fast FFT length.

    Parameters
    ----------
    n_samples
        Record length.
    time_step
        Sample interval [s].
    poles
        Poles [rad/s] of every filter and response involved.
    """
    rates = np.abs(np.real(np.asarray(poles)))
    slowest = float(np.min(rates)) if rates.size else np.inf
    if slowest <= 0:
        raise InputError(
            "building.damping",
            "a pole lies on the imaginary axis (undamped mode or zero); its response never decays, so"
            " a frequency-domain filter would wrap around; expected some damping in every mode",
        )
    tail = int(np.ceil(np.log(1.0 / _DECAY) / slowest / time_step))
    return int(scipy.fft.next_fast_len(n_samples + tail, real=True))


def apply_filter(
    signal: ArrayLike, time_step: float, transfer: NDArray[np.complex128], n_fft: int
) -> NDArray[np.float64]:
    """Filter a sampled signal by multiplying its zero-padded DFT.

    Parameters
    ----------
    signal
        Samples, shape (N,) [any unit].
    time_step
        Sample interval [s].
    transfer
        Filter values at ``numpy.fft.rfftfreq(n_fft, time_step)``.
    n_fft
        DFT length (>= N).

    Returns
    -------
    ndarray
        The whole circular result, shape (n_fft,): samples 0..N-1 are the
        record's span; a non-causal filter leaves part of its output at the end
        (negative times).
    """
    spectrum = scipy.fft.rfft(np.asarray(signal, dtype=float), n_fft)
    return scipy.fft.irfft(spectrum * transfer, n_fft)


def frequency_domain_response(
    building: Building, load: ArrayLike, signal: ArrayLike, time_step: float, n_fft: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Displacements [m] and accelerations [m/s^2] (relative to the base) of all
    floors under the force :math:`f(t) = b\\, u(t)`, by :math:`X = H(s) b U` on
    the zero-padded DFT grid.

    Returns
    -------
    tuple of ndarray
        Each of shape (n_fft, n).
    """
    frequencies = scipy.fft.rfftfreq(n_fft, time_step)
    spectrum = scipy.fft.rfft(np.asarray(signal, dtype=float), n_fft)
    displacement_spectrum = (building.receptance(frequencies) @ np.asarray(load, dtype=float)) * spectrum[:, None]
    s_squared = (2j * np.pi * frequencies[:, None]) ** 2
    displacement = scipy.fft.irfft(displacement_spectrum, n_fft, axis=0)
    acceleration = scipy.fft.irfft(displacement_spectrum * s_squared, n_fft, axis=0)
    return displacement, acceleration


@dataclass(frozen=True)
class TransferFunctionResult:
    """Shaker acceleration from the transfer-function method, with the base-
    and top-excitation responses it gives, all over the record's span.

    Attributes
    ----------
    time : ndarray
        Sample times [s], shape (N,).
    shaker_acceleration : ndarray
        Absolute acceleration of the moving mass :math:`\\ddot x_{sa}` [m/s^2], (N,).
    noncausal_energy_fraction : float
        Share of the filtered command's energy that falls before t = 0 (outside
        the record's span) [-]; nonzero when T has right-half-plane poles.
    base_displacement, top_displacement : ndarray
        Floor displacements relative to the base [m], (N, n).
    base_acceleration, top_acceleration : ndarray
        Floor accelerations relative to the base [m/s^2], (N, n).
    n_fft : int
        DFT length used (record plus zero padding).
    """

    time: NDArray[np.float64]
    shaker_acceleration: NDArray[np.float64]
    noncausal_energy_fraction: float
    base_displacement: NDArray[np.float64]
    top_displacement: NDArray[np.float64]
    base_acceleration: NDArray[np.float64]
    top_acceleration: NDArray[np.float64]
    n_fft: int


def transfer_function_method(
    building: Building,
    ground_acceleration: ArrayLike,
    time_step: float,
    *,
    floor: int,
    shaker_floor: int,
    shaker_mass: float,
    lower_floor: int | None = None,
) -> TransferFunctionResult:
    """Shaker acceleration matching one floor (Eq. 13) or one drift (Eq. 25),
    assuming perfect actuation, and the responses it gives.

    Parameters
    ----------
    building
        The building model.
    ground_acceleration
        Ground acceleration samples :math:`\\ddot x_g` [m/s^2], (N,).
    time_step
        Sample interval [s].
    floor, lower_floor, shaker_floor, shaker_mass
        As in :func:`transfer_function_filter` (floors 1-based; mass [kg]).
    """
    signal = np.asarray(ground_acceleration, dtype=float)
    n_samples = signal.size
    poles = filter_poles(
        building, floor=floor, shaker_floor=shaker_floor, shaker_mass=shaker_mass, lower_floor=lower_floor
    )
    n_fft = padded_length(n_samples, time_step, poles)
    frequencies = scipy.fft.rfftfreq(n_fft, time_step)
    transfer = transfer_function_filter(
        building, frequencies, floor=floor, shaker_floor=shaker_floor, shaker_mass=shaker_mass, lower_floor=lower_floor
    )
    command = apply_filter(signal, time_step, transfer, n_fft)
    total_energy = float(np.sum(command**2))
    noncausal = float(np.sum(command[n_samples:] ** 2)) / total_energy if total_energy > 0 else 0.0
    base_load = -building.mass @ np.ones(building.n_floors)
    shaker_load = np.zeros(building.n_floors)
    shaker_load[building.floor_index(shaker_floor)] = -shaker_mass
    base_x, base_a = frequency_domain_response(building, base_load, signal, time_step, n_fft)
    top_x, top_a = frequency_domain_response(building, shaker_load, command, time_step, n_fft)
    span = slice(0, n_samples)
    return TransferFunctionResult(
        time=np.arange(n_samples) * time_step,
        shaker_acceleration=command[span],
        noncausal_energy_fraction=noncausal,
        base_displacement=base_x[span],
        top_displacement=top_x[span],
        base_acceleration=base_a[span],
        top_acceleration=top_a[span],
        n_fft=n_fft,
    )
