"""Tracking-error metrics."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError

__all__ = ["normalized_rms_error"]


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
