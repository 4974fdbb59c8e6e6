"""Linear lateral building models: mass, damping and stiffness in SI units.

A building has one lateral degree of freedom a floor, numbered from the bottom
(floor 1) to the roof (floor n). Its equation of motion is the paper's Eq. 2,

.. math::

    M \\ddot x(t) + C \\dot x(t) + K x(t) = f(t),

with :math:`x` the floor displacements relative to the base [m], :math:`M`
[kg], :math:`C` [N s/m], :math:`K` [N/m] and :math:`f` the lateral forces [N].
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import InputError

__all__ = ["Building", "ModalProperties"]

_ORTHONORMAL_TOLERANCE = 1e-3
_SYMMETRY_TOLERANCE = 1e-9


@dataclass(frozen=True)
class ModalProperties:
    """Modes of a building, mass-orthonormal in SI units.

    Attributes
    ----------
    frequencies : ndarray
        Natural frequencies [Hz], ascending.
    shapes : ndarray
        Mode shapes, one column a mode, one row a floor [kg^-1/2], with
        :math:`\\Phi^T M \\Phi = I`.
    damping_ratios : ndarray
        Modal damping ratios [-], :math:`\\phi_i^T C \\phi_i / (2 \\omega_i)`.
    """

    frequencies: NDArray[np.float64]
    shapes: NDArray[np.float64]
    damping_ratios: NDArray[np.float64]

    @property
    def circular_frequencies(self) -> NDArray[np.float64]:
        """Natural circular frequencies :math:`\\omega_i` [rad/s]."""
        return 2.0 * np.pi * self.frequencies


@dataclass(frozen=True)
class Building:
    """An n-DOF lateral building model (Eq. 2).

    Build one with :meth:`from_matrices`, :meth:`from_modal` or :meth:`from_shear`;
    they check their input and name the offending field in any error.

    Attributes
    ----------
    mass : ndarray
        Mass matrix :math:`M` [kg], symmetric positive definite, n x n.
    damping : ndarray
        Damping matrix :math:`C` [N s/m], n x n.
    stiffness : ndarray
        Stiffness matrix :math:`K` [N/m], symmetric positive semi-definite.
    description : str
        How the model was made, for reports.
    """

    mass: NDArray[np.float64]
    damping: NDArray[np.float64]
    stiffness: NDArray[np.float64]
    description: str = ""
    notes: tuple[str, ...] = field(default=())

    @property
    def n_floors(self) -> int:
        """Number of floors (degrees of freedom)."""
        return int(self.mass.shape[0])

    # ------------------------------------------------------------------ builders
    @classmethod
    def from_matrices(
        cls,
        mass: ArrayLike,
        stiffness: ArrayLike,
        *,
        damping: ArrayLike | None = None,
        damping_ratios: float | Sequence[float] | None = None,
    ) -> Building:
        """Build a model from its matrices.

        Parameters
        ----------
        mass
            Mass matrix [kg].
        stiffness
            Stiffness matrix [N/m].
        damping
            Damping matrix [N s/m]; give this or ``damping_ratios``.
        damping_ratios
            Modal damping ratio [-], one for all modes or one a mode; the
            damping matrix is then the classical
            :math:`C = M \\Phi \\, \\mathrm{diag}(2 \\zeta_i \\omega_i) \\, \\Phi^T M`.
        """
        mass_matrix = _square_symmetric(mass, "building.mass")
        n = mass_matrix.shape[0]
        stiffness_matrix = _square_symmetric(stiffness, "building.stiffness", size=n)
        _check_positive_definite(mass_matrix, "building.mass")
        _check_positive_semidefinite(stiffness_matrix, "building.stiffness")
        _check_grounded(mass_matrix, stiffness_matrix)
        if (damping is None) == (damping_ratios is None):
            raise InputError(
                "building.damping",
                "give either a damping matrix or modal damping ratio(s), not both or neither",
            )
        if damping is not None:
            damping_matrix = _square_symmetric(damping, "building.damping", size=n)
            _check_positive_semidefinite(damping_matrix, "building.damping")
            return cls(mass_matrix, damping_matrix, stiffness_matrix, "matrices")
        ratios = _damping_ratios(damping_ratios, n, "building.damping")
        circular, shapes = _eigen(mass_matrix, stiffness_matrix)
        damping_matrix = _classical_damping(mass_matrix, shapes, circular, ratios)
        return cls(mass_matrix, damping_matrix, stiffness_matrix, "matrices, classical modal damping")

    @classmethod
    def from_modal(
        cls,
        frequencies: Sequence[float],
        mode_shapes: ArrayLike,
        damping: float | Sequence[float],
        *,
        mass_normalized_unit: float | None = None,
        masses: Sequence[float] | None = None,
        normalize: bool = False,
    ) -> Building:
        """Build a model from modal data (the paper's Table I).

        With ``mass_normalized_unit`` the shapes are orthonormal to the mass
        matrix expressed in that unit, so
        :math:`M = u \\, (\\Phi \\Phi^T)^{-1}` with :math:`u` the unit [kg].
        With ``masses`` the mass matrix is diagonal and the shapes must be
        orthonormal to it, unless ``normalize`` asks for each shape to be scaled
        to unit modal mass (they must still be orthogonal). Then

        .. math::

            K = M \\Phi \\Omega^2 \\Phi^T M, \\qquad
            C = M \\Phi \\, \\mathrm{diag}(2 \\zeta_i \\omega_i) \\, \\Phi^T M.

        Parameters
        ----------
        frequencies
            Natural frequencies [Hz], positive and ascending.
        mode_shapes
            One row a floor (bottom to roof), one column a mode, n x n.
        damping
            Damping ratio [-], one for all modes or one a mode, in [0, 1).
        mass_normalized_unit
            Size of the mass unit the shapes are orthonormal to [kg], e.g.
            175126.8 for kip s^2/in.
        masses
            Floor masses [kg], bottom to roof.
        normalize
            Scale shapes to unit modal mass with respect to ``masses``.
        """
        freqs = _modal_frequencies(frequencies)
        n = freqs.size
        shapes = _matrix(mode_shapes, "building.mode_shapes")
        if shapes.shape != (n, n):
            raise InputError(
                "building.mode_shapes",
                f"got shape {shapes.shape}; expected ({n}, {n}): one row a floor, one column a"
                f" mode, as many modes as building.frequencies",
            )
        ratios = _damping_ratios(damping, n, "building.damping")
        notes: list[str] = []
        if (mass_normalized_unit is None) == (masses is None):
            raise InputError(
                "building.mass_normalized_unit",
                "give either the unit the mode shapes are mass-orthonormal to or the floor masses",
            )
        if mass_normalized_unit is not None:
            mass_matrix, shapes_si = _unit_mass_matrix(shapes, mass_normalized_unit, normalize=normalize)
        else:
            mass_matrix, shapes_si = _floor_mass_matrix(shapes, masses, normalize=normalize, notes=notes)
        omega = 2.0 * np.pi * freqs
        force_shapes = mass_matrix @ shapes_si
        stiffness_matrix = force_shapes @ np.diag(omega**2) @ force_shapes.T
        damping_matrix = force_shapes @ np.diag(2.0 * ratios * omega) @ force_shapes.T
        return cls(
            mass_matrix,
            0.5 * (damping_matrix + damping_matrix.T),
            0.5 * (stiffness_matrix + stiffness_matrix.T),
            "modal data",
            tuple(notes),
        )

    @classmethod
    def from_shear(
        cls,
        story_masses: Sequence[float],
        story_stiffnesses: Sequence[float],
        damping: float | Sequence[float],
    ) -> Building:
        """Build a shear building: lumped floor masses joined by story springs.

        Story i joins floor i-1 to floor i (floor 0 is the base), so

        .. math::

            K_{ii} = k_i + k_{i+1}, \\quad K_{i,i+1} = K_{i+1,i} = -k_{i+1}.

        Parameters
        ----------
        story_masses
            Floor masses [kg], bottom to roof.
        story_stiffnesses
            Story stiffnesses [N/m], bottom story first.
        damping
            Modal damping ratio [-], one for all modes or one a mode.
        """
        masses = _vector(story_masses, "building.story_masses")
        stiffnesses = _vector(story_stiffnesses, "building.story_stiffnesses")
        if stiffnesses.size != masses.size:
            raise InputError(
                "building.story_stiffnesses",
                f"got {stiffnesses.size} values; expected {masses.size}, one a story",
            )
        for name, values in (("story_masses", masses), ("story_stiffnesses", stiffnesses)):
            if np.any(values <= 0):
                bad = int(np.argmax(values <= 0))
                raise InputError(f"building.{name}[{bad}]", f"got {values[bad]:g}; expected > 0")
        n = masses.size
        stiffness_matrix = np.zeros((n, n))
        for story, k in enumerate(stiffnesses):
            stiffness_matrix[story, story] += k
            if story > 0:
                stiffness_matrix[story - 1, story - 1] += k
                stiffness_matrix[story - 1, story] -= k
                stiffness_matrix[story, story - 1] -= k
        mass_matrix = np.diag(masses)
        ratios = _damping_ratios(damping, n, "building.damping")
        circular, shapes = _eigen(mass_matrix, stiffness_matrix)
        damping_matrix = _classical_damping(mass_matrix, shapes, circular, ratios)
        return cls(mass_matrix, damping_matrix, stiffness_matrix, f"{n}-story shear building")

    # ------------------------------------------------------------------ analysis
    def modal_properties(self) -> ModalProperties:
        """Natural frequencies, mass-orthonormal shapes and modal damping ratios."""
        circular, shapes = _eigen(self.mass, self.stiffness)
        modal_damping = np.einsum("ij,ik,kj->j", shapes, self.damping, shapes)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios = np.where(circular > 0, modal_damping / (2.0 * circular), np.nan)
        return ModalProperties(circular / (2.0 * np.pi), shapes, ratios)

    def max_circular_frequency(self) -> float:
        """Largest natural circular frequency :math:`\\omega_{max}` [rad/s]."""
        circular, _ = _eigen(self.mass, self.stiffness)
        return float(circular[-1])

    def receptance(self, frequencies: ArrayLike) -> NDArray[np.complex128]:
        """Displacement-per-force transfer matrix at real frequencies (Eq. 6).

        .. math::

            H(s) = [M s^2 + C s + K]^{-1}, \\qquad s = i 2 \\pi f.

        Parameters
        ----------
        frequencies
            Frequencies f [Hz], any shape.

        Returns
        -------
        ndarray
            Complex array of shape ``frequencies.shape + (n, n)`` [m/N].
        """
        freqs = np.asarray(frequencies, dtype=float)
        s = 2j * np.pi * freqs[..., None, None]
        dynamic_stiffness = self.mass * s**2 + self.damping * s + self.stiffness
        return np.linalg.inv(dynamic_stiffness)

    def location_vector(self, floor: int, at=None, direction=None, *, field_name="shaker") -> NDArray[np.float64]:
        """:math:`e_p` (n,): a shaker on ``floor`` pushes its one DOF (``at`` [m], ``direction``: plan models)."""
        if at is not None or direction is not None:
            raise InputError(f"{field_name}.at", 'a position and direction need a plan building (model = "plan")')
        vector = np.zeros(self.n_floors)
        vector[self.floor_index(floor, field_name=f"{field_name}.floor")] = 1.0
        return vector

    def floor_index(self, floor: int, *, field_name: str = "shaker.floor") -> int:
        """0-based index of a 1-based floor number, checked against the model."""
        if isinstance(floor, bool) or not isinstance(floor, (int, np.integer)):
            raise InputError(field_name, f"got {floor!r}; expected a whole floor number 1..{self.n_floors}")
        if not 1 <= floor <= self.n_floors:
            raise InputError(field_name, f"got {floor}; expected a floor number 1..{self.n_floors}")
        return int(floor) - 1


# ---------------------------------------------------------------------- checks
def _matrix(value: ArrayLike, field_name: str) -> NDArray[np.float64]:
    try:
        matrix = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field_name, "expected a matrix of numbers (a list of equal-length rows)") from None
    if matrix.ndim != 2:
        raise InputError(field_name, f"got an array of {matrix.ndim} dimension(s); expected a matrix")
    if not np.all(np.isfinite(matrix)):
        raise InputError(field_name, "contains NaN or infinite entries; expected finite numbers")
    return matrix


def _square_symmetric(value: ArrayLike, field_name: str, *, size: int | None = None) -> NDArray[np.float64]:
    matrix = _matrix(value, field_name)
    rows, cols = matrix.shape
    if rows != cols:
        raise InputError(field_name, f"got shape ({rows}, {cols}); expected a square matrix")
    if size is not None and rows != size:
        raise InputError(field_name, f"got shape ({rows}, {cols}); expected ({size}, {size}) like building.mass")
    scale = max(float(np.max(np.abs(matrix))), np.finfo(float).tiny)
    asymmetry = float(np.max(np.abs(matrix - matrix.T))) / scale
    if asymmetry > _SYMMETRY_TOLERANCE:
        raise InputError(
            field_name, f"is not symmetric (largest |A - A^T| / max|A| = {asymmetry:.3g}); expected symmetric"
        )
    return 0.5 * (matrix + matrix.T)


def _check_positive_definite(matrix: NDArray[np.float64], field_name: str) -> None:
    try:
        np.linalg.cholesky(matrix)
    except np.linalg.LinAlgError:
        smallest = float(np.min(np.linalg.eigvalsh(matrix)))
        raise InputError(
            field_name, f"is not positive definite (smallest eigenvalue {smallest:.4g}); expected positive definite"
        ) from None


def _check_positive_semidefinite(matrix: NDArray[np.float64], field_name: str) -> None:
    eigenvalues = np.linalg.eigvalsh(matrix)
    tolerance = 1e-10 * max(float(np.max(np.abs(eigenvalues))), np.finfo(float).tiny)
    if eigenvalues[0] < -tolerance:
        raise InputError(
            field_name,
            f"is not positive semi-definite (smallest eigenvalue {eigenvalues[0]:.4g}); expected >= 0",
        )


def _check_grounded(mass: NDArray[np.float64], stiffness: NDArray[np.float64]) -> None:
    # Base excitation drives the structure through its springs to the ground; a free
    # rigid-body mode (K Phi = 0) would not follow the ground and has no rest position.
    from scipy.linalg import eigh

    eigenvalues = eigh(stiffness, mass, eigvals_only=True)
    if eigenvalues[0] <= 1e-10 * max(float(eigenvalues[-1]), np.finfo(float).tiny):
        raise InputError(
            "building.stiffness",
            f"has a free rigid-body mode (smallest omega^2 {max(float(eigenvalues[0]), 0.0):.3g} rad^2/s^2):"
            " base excitation needs a grounded structure; expected a spring from the first floor to the ground",
        )


def _vector(value: ArrayLike | None, field_name: str) -> NDArray[np.float64]:
    try:
        vector = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(field_name, f"got {value!r}; expected a list of numbers") from None
    if vector.ndim != 1 or vector.size == 0:
        raise InputError(field_name, f"got {value!r}; expected a non-empty list of numbers")
    if not np.all(np.isfinite(vector)):
        bad = int(np.argmax(~np.isfinite(vector)))
        raise InputError(f"{field_name}[{bad}]", f"got {vector[bad]:g}; expected a finite number")
    return vector


def _damping_ratios(value: float | Sequence[float] | None, n: int, field_name: str) -> NDArray[np.float64]:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        ratios = np.full(n, float(value))
    else:
        ratios = _vector(value, field_name)
        if ratios.size != n:
            raise InputError(field_name, f"got {ratios.size} ratios; expected 1 or {n}, one a mode")
    bad = np.flatnonzero(~((ratios >= 0.0) & (ratios < 1.0)))
    if bad.size:
        raise InputError(field_name, f"got damping ratio {ratios[bad[0]]:g}; expected a ratio in [0, 1)")
    return ratios


def _eigen(
    mass: NDArray[np.float64], stiffness: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Circular frequencies [rad/s] and mass-orthonormal shapes of (K, M)."""
    from scipy.linalg import eigh

    eigenvalues, shapes = eigh(stiffness, mass)
    return np.sqrt(np.clip(eigenvalues, 0.0, None)), shapes


def _classical_damping(
    mass: NDArray[np.float64],
    shapes: NDArray[np.float64],
    circular: NDArray[np.float64],
    ratios: NDArray[np.float64],
) -> NDArray[np.float64]:
    force_shapes = mass @ shapes
    damping = force_shapes @ np.diag(2.0 * ratios * circular) @ force_shapes.T
    return 0.5 * (damping + damping.T)


def _modal_frequencies(frequencies: Sequence[float]) -> NDArray[np.float64]:
    """Natural frequencies [Hz], checked positive and strictly ascending."""
    freqs = _vector(frequencies, "building.frequencies")
    if np.any(freqs <= 0.0):
        bad = int(np.argmax(freqs <= 0.0))
        raise InputError(f"building.frequencies[{bad}]", f"got {freqs[bad]:g} Hz; expected > 0")
    if np.any(np.diff(freqs) <= 0.0):
        bad = int(np.argmax(np.diff(freqs) <= 0.0)) + 1
        raise InputError(
            f"building.frequencies[{bad}]",
            f"got {freqs[bad]:g} Hz after {freqs[bad - 1]:g} Hz; expected strictly ascending",
        )
    return freqs


def _unit_mass_matrix(
    shapes: NDArray[np.float64], mass_normalized_unit: float, *, normalize: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The mass matrix :math:`M = u (\\Phi \\Phi^T)^{-1}` [kg] of shapes orthonormal to the unit ``u`` [kg],
    and the shapes in SI (orthonormal to M)."""
    if normalize:
        raise InputError(
            "building.normalize",
            "normalisation needs building.masses; shapes orthonormal to a unit mass matrix define that matrix",
        )
    if not np.isfinite(mass_normalized_unit) or mass_normalized_unit <= 0:
        raise InputError(
            "building.mass_normalized_unit",
            f"got {mass_normalized_unit!r} kg; expected a positive mass unit",
        )
    gram = shapes @ shapes.T
    if np.linalg.cond(gram) > 1e12:
        raise InputError("building.mode_shapes", "the shapes are linearly dependent; expected n independent modes")
    mass_matrix = mass_normalized_unit * np.linalg.inv(gram)
    mass_matrix = 0.5 * (mass_matrix + mass_matrix.T)
    shapes_si = shapes / np.sqrt(mass_normalized_unit)
    return mass_matrix, shapes_si


def _floor_mass_matrix(
    shapes: NDArray[np.float64], masses: Sequence[float] | None, *, normalize: bool, notes: list[str]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The diagonal mass matrix of the floor ``masses`` [kg] and the shapes orthonormal to it (checked, or
    scaled to unit modal mass with ``normalize``, said in ``notes``)."""
    n = shapes.shape[0]
    floor_masses = _vector(masses, "building.masses")
    if floor_masses.size != n:
        raise InputError("building.masses", f"got {floor_masses.size} values; expected {n}, one a floor")
    if np.any(floor_masses <= 0):
        bad = int(np.argmax(floor_masses <= 0))
        raise InputError(f"building.masses[{bad}]", f"got {floor_masses[bad]:g}; expected > 0")
    mass_matrix = np.diag(floor_masses)
    modal_masses = np.einsum("ij,i,ij->j", shapes, floor_masses, shapes)
    scaled = shapes / np.sqrt(modal_masses)
    gram = scaled.T @ mass_matrix @ scaled
    off_diagonal = np.max(np.abs(gram - np.diag(np.diag(gram))))
    if off_diagonal > _ORTHONORMAL_TOLERANCE:
        raise InputError(
            "building.mode_shapes",
            f"shapes are not orthogonal to building.masses: largest normalised"
            f" off-diagonal of Phi^T M Phi is {off_diagonal:.3g}; expected <="
            f" {_ORTHONORMAL_TOLERANCE}",
        )
    deviation = np.max(np.abs(modal_masses - 1.0))
    if not normalize and deviation > _ORTHONORMAL_TOLERANCE:
        raise InputError(
            "building.mode_shapes",
            f"shapes are not orthonormal to building.masses: modal masses"
            f" {np.array2string(modal_masses, precision=4)}, expected 1 within"
            f" {_ORTHONORMAL_TOLERANCE}; set building.normalize = true to scale them",
        )
    if normalize:
        notes.append(
            "mode shapes scaled to unit modal mass (factors "
            + ", ".join(f"{1 / np.sqrt(m):.6g}" for m in modal_masses)
            + ")"
        )
    shapes_si = scaled
    return mass_matrix, shapes_si
