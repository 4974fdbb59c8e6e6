"""The forced test's load and the driving-point scaling of its modal fit.

A mass-normalised mode :math:`\\phi_r` gives the modal constants :math:`A_{jr} = (L\\phi_r)_j\\,(l_s^T\\phi_r)`
of the channels :math:`y = L u` under a load along the shaker's location vector :math:`l_s`. The
driving-point constant :math:`D_r = (l_s^T\\phi_r)^2` scales the shape: :math:`\\phi_r = A_r/\\sqrt{D_r}`.
With one channel a floor (planar) :math:`L = I` and :math:`D_r = A_{sr}`; in plan the floors' DOFs
come from the channels by least squares, :math:`\\phi_r \\sqrt{D_r} = L^+ A_r` and
:math:`D_r = l_s^T L^+ A_r`, so no channel need sit at the shaker.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ._frf import MAX_FIT_DAMPING
from ._plan import PlanLayout

__all__ = ["driven_modes", "driving_constants", "driving_point_shapes", "floor_load", "shaker_floor_number"]

#: Largest relative standard error of a driving-point modal constant that still scales a shape.
MAX_DRIVING_ERROR = 0.1


def floor_load(force: ArrayLike, n_samples: int) -> NDArray[np.float64]:
    """The load on the shaker's floor, :math:`-F` [N], checked against the accelerations' samples."""
    load = -np.asarray(force, dtype=float).ravel()
    if load.size != n_samples:
        raise InputError("force", f"has {load.size} samples; the accelerations have {n_samples}")
    if not np.all(np.isfinite(load)):
        raise InputError("force", f"sample {int(np.argmax(~np.isfinite(load)))} is not finite; expected finite")
    if not np.any(load != 0):
        raise InputError("force", "is zero throughout; expected the shaker force of a forced test")
    return load


def shaker_floor_number(shaker_floor: int | None, n_floors: int) -> int:
    """The 1-based floor the shaker stands on (default the roof), checked."""
    floor = n_floors if shaker_floor is None else shaker_floor
    if isinstance(floor, bool) or not isinstance(floor, (int, np.integer)) or not 1 <= floor <= n_floors:
        raise InputError("shaker_floor", f"got {floor!r}; expected a floor number 1..{n_floors}")
    return floor


def driven_modes(fit, driving: NDArray, driving_std: NDArray, notes: list[str]) -> NDArray[np.intp]:
    """Indices of the fitted poles that are structural modes the driving point scales; why the others dropped.

    ``driving``, ``driving_std``: each pole's driving-point constant :math:`D_r` and its standard error [kg^-1].
    """
    if np.all(driving < 0):
        raise InputError(
            "force",
            "every driving-point modal constant is negative: the channel looks like the force on the floor;"
            " expected m_s times the moving mass's acceleration (the floor feels minus it)",
        )
    physical = fit.damping_ratios < 0.9 * MAX_FIT_DAMPING
    for index in np.flatnonzero(~physical):
        notes.append(f"pole at {fit.frequencies[index]:.3f} Hz dropped: its damping ran to the fit's bound")
    # The driving-point constant scales the shape (phi_s = sqrt(A_ss)); one not known to
    # MAX_DRIVING_ERROR cannot mass-normalise it.
    certain = driving_std <= MAX_DRIVING_ERROR * np.abs(driving)
    for index in np.flatnonzero(physical & (driving > 0) & ~certain):
        notes.append(
            f"mode at {fit.frequencies[index]:.3f} Hz dropped: the shaker's floor barely moves in it"
            f" (driving-point constant {driving[index]:.3g} +/- {driving_std[index]:.2g} kg^-1),"
            " so this test cannot scale its shape; an ambient test or another shaker floor can"
        )
    kept = np.flatnonzero((driving > 0) & physical & certain)
    for index in np.flatnonzero((driving <= 0) & physical):
        notes.append(
            f"pole at {fit.frequencies[index]:.3f} Hz dropped: its driving-point modal constant is not positive"
            " (the shaker floor does not move in it, or it is not a structural mode)"
        )
    return kept


def driving_point_shapes(
    fit, kept: NDArray[np.intp], constants: NDArray, driving: NDArray, requested: int | None, *, n_rows: int
) -> tuple[NDArray[np.intp], NDArray[np.float64]]:
    """The kept modes by frequency and their mass-normalised shapes :math:`A_{:,r} / \\sqrt{D_r}`
    (rows of ``constants`` x modes); the ``requested`` strongest (driving-point constant over damping) when more."""
    fitted_f = fit.frequencies[kept] if fit is not None else np.zeros(0)
    order = np.argsort(fitted_f)
    kept = kept[order]
    modes = []
    if fit is not None:
        for index in kept:
            modes.append(constants[:, index] / np.sqrt(driving[index]))
    shapes = np.column_stack(modes) if modes else np.zeros((n_rows, 0))
    if requested is not None and len(kept) > requested:
        strength = np.array([driving[i] / fit.damping_ratios[i] for i in kept])
        best = np.sort(np.argsort(-strength)[:requested])
        kept, shapes = kept[best], shapes[:, best]
    return kept, shapes


def driving_constants(fit, floor: int, layout: PlanLayout | None):
    """The modal constants in the shapes' rows, the driving-point constants and their standard errors.

    Planar: the channels are the floors, :math:`D_r = A_{sr}`. Plan: the floors' DOFs by least
    squares, :math:`L^+ A_r`, and :math:`D_r = w^T A_r` with :math:`w = (L^+)^T l_s`, its error
    from the channels' (taken independent).
    """
    if fit is None:
        return None, np.zeros(0), np.zeros(0)
    if layout is None:
        return fit.constants, fit.constants[floor - 1], fit.constant_std[floor - 1]
    to_dofs = layout.floor_map()
    weights = layout.shaker_vector() @ to_dofs
    driving_std = np.sqrt((weights**2) @ fit.constant_std**2)
    return to_dofs @ fit.constants, weights @ fit.constants, driving_std
