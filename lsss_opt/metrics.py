"""Tracking-error metrics."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError

__all__ = ["floor_errors", "normalized_rms_error"]


def normalized_rms_error(reference: ArrayLike, response: ArrayLike) -> NDArray[np.float64] | float:
    """Normalised RMS tracking error (Eq. 28, read cleanly).

    .. math::

        e = \\frac{\\sqrt{\\sum_t (y_t - y'_t)^2}}{\\sqrt{\\sum_t y_t^2}}

    with :math:`y` the base-excitation (reference) response and :math:`y'` the
    top-excitation one, summed over time (axis 0). Dimensionless; 0 is a
    perfect match, 1 is as large an error as the response itself.

    Parameters
    ----------
    reference
        Base-excitation response, shape (N,) or (N, m) [any unit].
    response
        Top-excitation response, same shape and unit.

    Returns
    -------
    float or ndarray
        One error a column.
    """
    y = np.asarray(reference, dtype=float)
    y_top = np.asarray(response, dtype=float)
    if y.shape != y_top.shape:
        raise InputError("response", f"got shape {y_top.shape}; expected {y.shape} like the reference")
    norm = np.sqrt(np.sum(y**2, axis=0))
    if np.any(norm == 0):
        raise InputError("reference", "a reference response is identically zero; its normalised error is undefined")
    error = np.sqrt(np.sum((y - y_top) ** 2, axis=0)) / norm
    return float(error) if np.ndim(error) == 0 else error


def floor_errors(
    reference_displacement: ArrayLike,
    displacement: ArrayLike,
    reference_acceleration: ArrayLike,
    acceleration: ArrayLike,
) -> dict[str, float]:
    """Eq. 28 for every floor: ``{"x1": .., "xn": .., "a1": .., "an": ..}``.

    Parameters
    ----------
    reference_displacement, displacement
        Base- and top-excitation floor displacements, (N, n) [m].
    reference_acceleration, acceleration
        The same for floor accelerations relative to the base, (N, n) [m/s^2].
    """
    x = np.atleast_1d(normalized_rms_error(reference_displacement, displacement))
    a = np.atleast_1d(normalized_rms_error(reference_acceleration, acceleration))
    return {f"x{i + 1}": float(v) for i, v in enumerate(x)} | {f"a{i + 1}": float(v) for i, v in enumerate(a)}
