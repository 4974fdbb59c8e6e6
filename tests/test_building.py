"""Tests of :mod:`lsss_opt.building`: input checks, the paper's Table I model,
closed-form shear buildings and the receptance (Eq. 6)."""

from __future__ import annotations

import re

import numpy as np
import pytest
from scipy.linalg import eigh

from lsss_opt.building import Building
from lsss_opt.errors import InputError

KIP_S2_PER_IN = 4448.2216152605 / 0.0254  # kg (1 kip s^2/in = 175126.835 kg)

# The paper's Table I.
FREQUENCIES = [2.85, 9.26, 16.4]  # Hz
SHAPES = [[0.643, 1.719, -1.816], [1.479, 1.251, 1.707], [2.016, -1.466, -0.673]]


def _raises(field: str):
    """pytest.raises for an InputError whose message starts with the field name."""
    return pytest.raises(InputError, match=rf"^{re.escape(field)}: ")


def _check_error(info, field: str) -> None:
    assert isinstance(info.value, ValueError)
    assert info.value.field == field


def _paper() -> Building:
    return Building.from_modal(FREQUENCIES, SHAPES, 0.05, mass_normalized_unit=KIP_S2_PER_IN)


def _shear_reference() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A 3-story shear building: masses [kg], K [N/m], its frequencies [Hz] and mass-orthonormal shapes."""
    masses = np.array([30e3, 25e3, 20e3])
    k1, k2, k3 = 60e6, 45e6, 30e6
    stiffness = np.array([[k1 + k2, -k2, 0.0], [-k2, k2 + k3, -k3], [0.0, -k3, k3]])
    eigenvalues, shapes = eigh(stiffness, np.diag(masses))
    return masses, stiffness, np.sqrt(eigenvalues) / (2 * np.pi), shapes


SPD = np.array([[2.0, -1.0], [-1.0, 2.0]])


# ================================================================== from_matrices rejections
@pytest.mark.parametrize(
    ("mass", "stiffness", "field"),
    [
        (np.eye(3)[:2], np.eye(3), "building.mass"),  # 2 x 3
        (np.eye(2), np.eye(3), "building.stiffness"),  # size differs from M
        (np.eye(2), np.ones((2, 3)), "building.stiffness"),
        ([1.0, 2.0], np.eye(2), "building.mass"),  # a vector
        ([[1.0, 0.0], [0.0]], np.eye(2), "building.mass"),  # ragged
        ([[1.0, np.nan], [np.nan, 1.0]], np.eye(2), "building.mass"),
    ],
)
def test_from_matrices_rejects_bad_shapes(mass, stiffness, field):
    with _raises(field) as info:
        Building.from_matrices(mass, stiffness, damping_ratios=0.05)
    _check_error(info, field)


def test_from_matrices_rejects_non_symmetric_matrices():
    skew = np.array([[2.0, -1.0], [-1.001, 2.0]])
    with _raises("building.mass") as info:
        Building.from_matrices(skew, SPD, damping_ratios=0.05)
    _check_error(info, "building.mass")
    assert "symmetric" in str(info.value)
    with _raises("building.stiffness") as info:
        Building.from_matrices(SPD, skew, damping_ratios=0.05)
    _check_error(info, "building.stiffness")
    with _raises("building.damping") as info:
        Building.from_matrices(SPD, SPD, damping=skew)
    _check_error(info, "building.damping")


def test_asymmetry_below_tolerance_is_accepted_and_symmetrised():
    nearly = np.array([[2.0, -1.0], [-1.0 - 1e-12, 2.0]])
    building = Building.from_matrices(nearly, SPD, damping_ratios=0.05)
    np.testing.assert_array_equal(building.mass, building.mass.T)


@pytest.mark.parametrize(
    "mass",
    [
        [[1.0, 0.0], [0.0, -1.0]],  # indefinite
        [[1.0, 2.0], [2.0, 1.0]],  # indefinite, positive diagonal
        [[1.0, 1.0], [1.0, 1.0]],  # singular
        [[0.0, 0.0], [0.0, 0.0]],
    ],
)
def test_mass_must_be_positive_definite(mass):
    with _raises("building.mass") as info:
        Building.from_matrices(mass, SPD, damping_ratios=0.05)
    _check_error(info, "building.mass")
    assert "positive definite" in str(info.value)


@pytest.mark.parametrize("stiffness", [[[1.0, 2.0], [2.0, 1.0]], [[-1.0, 0.0], [0.0, 1.0]]])
def test_stiffness_must_be_positive_semidefinite(stiffness):
    with _raises("building.stiffness") as info:
        Building.from_matrices(np.eye(2), stiffness, damping_ratios=0.05)
    _check_error(info, "building.stiffness")
    assert "semi-definite" in str(info.value)


def test_free_rigid_body_mode_is_refused():
    # A free-free model (no spring to the ground) is positive semi-definite, but base
    # excitation needs a grounded structure.
    with _raises("building.stiffness") as info:
        Building.from_matrices(np.eye(2), [[1.0, -1.0], [-1.0, 1.0]], damping=np.zeros((2, 2)))
    _check_error(info, "building.stiffness")
    assert "rigid-body" in str(info.value) and "ground" in str(info.value)
    # The same chain with a spring to the ground is accepted, with the closed-form frequencies.
    building = Building.from_matrices(np.eye(2), [[2.0, -1.0], [-1.0, 1.0]], damping=np.zeros((2, 2)))
    omega_squared = np.array([(3.0 - np.sqrt(5.0)) / 2.0, (3.0 + np.sqrt(5.0)) / 2.0])
    assert building.modal_properties().frequencies == pytest.approx(np.sqrt(omega_squared) / (2 * np.pi), rel=1e-10)


def test_damping_matrix_must_be_positive_semidefinite():
    with _raises("building.damping") as info:
        Building.from_matrices(np.eye(2), SPD, damping=-SPD)
    _check_error(info, "building.damping")


@pytest.mark.parametrize("kwargs", [{}, {"damping": np.eye(2), "damping_ratios": 0.05}])
def test_damping_matrix_or_ratios_exactly_one(kwargs):
    with _raises("building.damping") as info:
        Building.from_matrices(np.eye(2), SPD, **kwargs)
    _check_error(info, "building.damping")


@pytest.mark.parametrize("ratios", [1.0, -0.1, 1.5, [0.05, 1.0], [-0.01, 0.05], float("nan")])
def test_from_matrices_rejects_damping_ratio_outside_0_1(ratios):
    with _raises("building.damping") as info:
        Building.from_matrices(np.eye(2), SPD, damping_ratios=ratios)
    _check_error(info, "building.damping")


def test_from_matrices_rejects_wrong_count_of_ratios():
    with _raises("building.damping") as info:
        Building.from_matrices(np.eye(2), SPD, damping_ratios=[0.05, 0.05, 0.05])
    _check_error(info, "building.damping")


def test_zero_damping_ratio_is_accepted():
    building = Building.from_matrices(np.eye(2), SPD, damping_ratios=0.0)
    np.testing.assert_allclose(building.damping, 0.0, atol=1e-15)


# ================================================================== from_modal rejections
@pytest.mark.parametrize(
    ("frequencies", "field"),
    [
        ([0.0, 9.26, 16.4], "building.frequencies[0]"),
        ([-2.85, 9.26, 16.4], "building.frequencies[0]"),
        ([2.85, -9.26, 16.4], "building.frequencies[1]"),
        ([2.85, 9.26, 0.0], "building.frequencies[2]"),
        ([2.85, 9.26, np.inf], "building.frequencies[2]"),
        ([np.nan, 9.26, 16.4], "building.frequencies[0]"),
    ],
)
def test_frequencies_must_be_positive(frequencies, field):
    with _raises(field) as info:
        Building.from_modal(frequencies, SHAPES, 0.05, mass_normalized_unit=KIP_S2_PER_IN)
    _check_error(info, field)


@pytest.mark.parametrize(
    ("frequencies", "field"),
    [
        ([2.85, 16.4, 9.26], "building.frequencies[2]"),
        ([9.26, 2.85, 16.4], "building.frequencies[1]"),
        ([2.85, 2.85, 16.4], "building.frequencies[1]"),  # equal is not ascending
    ],
)
def test_frequencies_must_ascend(frequencies, field):
    with _raises(field) as info:
        Building.from_modal(frequencies, SHAPES, 0.05, mass_normalized_unit=KIP_S2_PER_IN)
    _check_error(info, field)
    assert "ascending" in str(info.value)


@pytest.mark.parametrize("damping", [1.0, -0.1, [0.05, 0.05, 1.0], [0.05, -0.1, 0.05]])
def test_modal_damping_ratio_outside_0_1(damping):
    with _raises("building.damping") as info:
        Building.from_modal(FREQUENCIES, SHAPES, damping, mass_normalized_unit=KIP_S2_PER_IN)
    _check_error(info, "building.damping")
    assert "[0, 1)" in str(info.value)


@pytest.mark.parametrize("damping", [[0.05, 0.05], [0.05] * 4, []])
def test_modal_damping_wrong_count(damping):
    with _raises("building.damping") as info:
        Building.from_modal(FREQUENCIES, SHAPES, damping, mass_normalized_unit=KIP_S2_PER_IN)
    _check_error(info, "building.damping")


@pytest.mark.parametrize(
    "shapes",
    [
        np.array(SHAPES)[:, :2],  # 3 x 2
        np.array(SHAPES)[:2, :],  # 2 x 3
        np.array(SHAPES)[0],  # a vector
        np.zeros((4, 4)),
    ],
)
def test_mode_shape_matrix_of_wrong_shape(shapes):
    with _raises("building.mode_shapes") as info:
        Building.from_modal(FREQUENCIES, shapes, 0.05, mass_normalized_unit=KIP_S2_PER_IN)
    _check_error(info, "building.mode_shapes")


def test_linearly_dependent_shapes_with_mass_unit():
    shapes = np.array(SHAPES)
    shapes[:, 2] = shapes[:, 0]
    with _raises("building.mode_shapes") as info:
        Building.from_modal(FREQUENCIES, shapes, 0.05, mass_normalized_unit=KIP_S2_PER_IN)
    _check_error(info, "building.mode_shapes")


@pytest.mark.parametrize(
    "kwargs",
    [
        {},
        {"mass_normalized_unit": KIP_S2_PER_IN, "masses": [1.0, 1.0, 1.0]},
    ],
)
def test_mass_unit_or_masses_exactly_one(kwargs):
    with _raises("building.mass_normalized_unit") as info:
        Building.from_modal(FREQUENCIES, SHAPES, 0.05, **kwargs)
    _check_error(info, "building.mass_normalized_unit")


@pytest.mark.parametrize("unit", [0.0, -1.0, np.inf, np.nan])
def test_mass_unit_must_be_positive(unit):
    with _raises("building.mass_normalized_unit") as info:
        Building.from_modal(FREQUENCIES, SHAPES, 0.05, mass_normalized_unit=unit)
    _check_error(info, "building.mass_normalized_unit")


def test_normalize_needs_masses():
    with _raises("building.normalize") as info:
        Building.from_modal(FREQUENCIES, SHAPES, 0.05, mass_normalized_unit=KIP_S2_PER_IN, normalize=True)
    _check_error(info, "building.normalize")


@pytest.mark.parametrize(
    ("masses", "field"),
    [([1.0, 1.0], "building.masses"), ([1.0, 0.0, 1.0], "building.masses[1]"), ([-1.0, 1, 1], "building.masses[0]")],
)
def test_bad_masses(masses, field):
    with _raises(field) as info:
        Building.from_modal(FREQUENCIES, SHAPES, 0.05, masses=masses)
    _check_error(info, field)


# ------------------------------------------------------------------ orthonormality to stated masses
@pytest.mark.parametrize("factor", [1.01, 0.99, 1.0006])
def test_shapes_not_orthonormal_to_masses_are_rejected(factor):
    masses, _, frequencies, shapes = _shear_reference()
    with _raises("building.mode_shapes") as info:
        Building.from_modal(frequencies, shapes * factor, 0.05, masses=masses)
    _check_error(info, "building.mode_shapes")
    assert "normalize" in str(info.value)


def test_one_shape_too_big_is_rejected():
    masses, _, frequencies, shapes = _shear_reference()
    shapes = shapes.copy()
    shapes[:, 1] *= 1.01
    with _raises("building.mode_shapes"):
        Building.from_modal(frequencies, shapes, 0.05, masses=masses)


@pytest.mark.parametrize("factor", [1.0, 1.0001, 0.9999, -1.0])
def test_shapes_within_tolerance_are_accepted(factor):
    masses, stiffness, frequencies, shapes = _shear_reference()
    building = Building.from_modal(frequencies, shapes * factor, 0.05, masses=masses)
    np.testing.assert_array_equal(building.mass, np.diag(masses))
    np.testing.assert_allclose(building.stiffness, stiffness, rtol=0, atol=1e-3 * np.abs(stiffness).max())
    np.testing.assert_allclose(building.modal_properties().frequencies, frequencies, rtol=1e-3)


def test_shapes_not_orthogonal_are_rejected_even_with_normalize():
    masses, _, frequencies, shapes = _shear_reference()
    skewed = shapes.copy()
    skewed[:, 1] += 0.05 * shapes[:, 0]
    for normalize in (False, True):
        with _raises("building.mode_shapes") as info:
            Building.from_modal(frequencies, skewed, 0.05, masses=masses, normalize=normalize)
        _check_error(info, "building.mode_shapes")
        assert "orthogonal" in str(info.value)


def test_normalize_scales_shapes_to_unit_modal_mass():
    masses, stiffness, frequencies, shapes = _shear_reference()
    scales = np.array([3.7, -0.02, 125.0])
    scaled = shapes * scales  # e.g. shapes normalised to a roof value of 1
    with _raises("building.mode_shapes"):
        Building.from_modal(frequencies, scaled, 0.05, masses=masses)
    building = Building.from_modal(frequencies, scaled, [0.02, 0.05, 0.1], masses=masses, normalize=True)
    np.testing.assert_array_equal(building.mass, np.diag(masses))
    np.testing.assert_allclose(building.stiffness, stiffness, rtol=0, atol=1e-9 * np.abs(stiffness).max())
    modal = building.modal_properties()
    np.testing.assert_allclose(modal.frequencies, frequencies, rtol=1e-10)
    np.testing.assert_allclose(modal.damping_ratios, [0.02, 0.05, 0.1], rtol=1e-9)
    # Each returned shape is the input shape up to sign, at unit modal mass.
    np.testing.assert_allclose(np.abs(modal.shapes), np.abs(shapes), rtol=1e-8, atol=1e-12)
    assert len(building.notes) == 1
    assert "scaled" in building.notes[0]
    for factor in 1 / np.abs(scales):
        assert f"{factor:.6g}" in building.notes[0]


# ================================================================== from_shear rejections
def test_shear_mismatched_lengths():
    with _raises("building.story_stiffnesses") as info:
        Building.from_shear([1e4, 1e4, 1e4], [1e7, 1e7], 0.05)
    _check_error(info, "building.story_stiffnesses")


@pytest.mark.parametrize(
    ("masses", "stiffnesses", "field"),
    [
        ([1e4, 1e4], [1e7, 0.0], "building.story_stiffnesses[1]"),
        ([1e4, 1e4], [-1e7, 1e7], "building.story_stiffnesses[0]"),
        ([1e4, 0.0], [1e7, 1e7], "building.story_masses[1]"),
        ([1e4, np.nan], [1e7, 1e7], "building.story_masses[1]"),
        ([], [], "building.story_masses"),
    ],
)
def test_shear_non_positive_values(masses, stiffnesses, field):
    with _raises(field) as info:
        Building.from_shear(masses, stiffnesses, 0.05)
    _check_error(info, field)


def test_shear_bad_damping():
    with _raises("building.damping"):
        Building.from_shear([1e4, 1e4], [1e7, 1e7], 1.0)


# ================================================================== the paper's model (Table I)
def test_paper_mass_matrix_is_0_15_kip_s2_per_in():
    building = _paper()
    assert building.n_floors == 3
    np.testing.assert_allclose(building.mass / KIP_S2_PER_IN, 0.15 * np.eye(3), rtol=0, atol=5e-5)
    assert np.diag(building.mass) / 1e3 == pytest.approx([26.27] * 3, abs=0.01)  # t a floor


def test_paper_modal_properties():
    modal = _paper().modal_properties()
    np.testing.assert_allclose(modal.frequencies, FREQUENCIES, rtol=1e-9)
    np.testing.assert_allclose(modal.damping_ratios, 0.05, rtol=1e-9)
    np.testing.assert_allclose(modal.circular_frequencies, 2 * np.pi * np.array(FREQUENCIES), rtol=1e-9)
    # The shapes come back as Table I (up to sign), in SI (kg^-1/2).
    signs = np.sign(modal.shapes[0] / np.array(SHAPES)[0])
    np.testing.assert_allclose(modal.shapes * signs * np.sqrt(KIP_S2_PER_IN), SHAPES, rtol=1e-8)


def test_paper_matrices_diagonalise_in_table_i_modes():
    building = _paper()
    phi = np.array(SHAPES) / np.sqrt(KIP_S2_PER_IN)
    omega = 2 * np.pi * np.array(FREQUENCIES)
    np.testing.assert_allclose(phi.T @ building.mass @ phi, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(phi.T @ building.stiffness @ phi, np.diag(omega**2), atol=1e-9 * omega[-1] ** 2)
    np.testing.assert_allclose(phi.T @ building.damping @ phi, np.diag(0.1 * omega), atol=1e-9 * omega[-1])


def test_paper_stiffness_is_symmetric_and_full():
    building = _paper()
    stiffness = building.stiffness
    np.testing.assert_array_equal(stiffness, stiffness.T)
    np.testing.assert_array_equal(building.damping, building.damping.T)
    # A condensed frame, not a shear building: no zero entries, in particular K[0, 2].
    assert np.all(np.abs(stiffness) > 1e-3 * np.abs(stiffness).max())
    assert np.all(np.linalg.eigvalsh(stiffness) > 0)
    assert building.max_circular_frequency() == pytest.approx(2 * np.pi * 16.4, rel=1e-9)


def test_per_mode_damping_in_from_modal():
    building = Building.from_modal(FREQUENCIES, SHAPES, [0.02, 0.05, 0.08], mass_normalized_unit=KIP_S2_PER_IN)
    np.testing.assert_allclose(building.modal_properties().damping_ratios, [0.02, 0.05, 0.08], rtol=1e-9)


# ================================================================== shear buildings in closed form
def test_two_story_shear_building_closed_form():
    m, k = 2.5e4, 3.0e7
    building = Building.from_shear([m, m], [k, k], 0.05)
    np.testing.assert_array_equal(building.mass, np.diag([m, m]))
    np.testing.assert_array_equal(building.stiffness, [[2 * k, -k], [-k, k]])
    expected = np.sqrt(k / m) * np.sqrt((3 - np.array([1, -1]) * np.sqrt(5)) / 2) / (2 * np.pi)
    modal = building.modal_properties()
    np.testing.assert_allclose(modal.frequencies, expected, rtol=1e-10)
    np.testing.assert_allclose(modal.damping_ratios, 0.05, rtol=1e-10)
    # Mode 1: the roof moves the golden ratio times floor 1, in phase.
    assert modal.shapes[1, 0] / modal.shapes[0, 0] == pytest.approx((1 + np.sqrt(5)) / 2, rel=1e-10)
    assert modal.shapes[1, 1] / modal.shapes[0, 1] == pytest.approx((1 - np.sqrt(5)) / 2, rel=1e-10)
    assert building.description == "2-story shear building"


def test_shear_stiffness_assembly():
    masses, stiffness, frequencies, _ = _shear_reference()
    building = Building.from_shear(masses, [60e6, 45e6, 30e6], [0.01, 0.02, 0.03])
    np.testing.assert_array_equal(building.stiffness, stiffness)
    np.testing.assert_array_equal(building.mass, np.diag(masses))
    modal = building.modal_properties()
    np.testing.assert_allclose(modal.frequencies, frequencies, rtol=1e-12)
    np.testing.assert_allclose(modal.damping_ratios, [0.01, 0.02, 0.03], rtol=1e-10)


def test_single_story_shear_building():
    building = Building.from_shear([1e4], [4e6], 0.02)
    assert building.modal_properties().frequencies[0] == pytest.approx(20.0 / (2 * np.pi), rel=1e-14)


# ================================================================== damping from matrices
def test_from_matrices_classical_damping_gives_ratios_back():
    masses, stiffness, frequencies, shapes = _shear_reference()
    ratios = [0.02, 0.05, 0.1]
    building = Building.from_matrices(np.diag(masses), stiffness, damping_ratios=ratios)
    modal = building.modal_properties()
    np.testing.assert_allclose(modal.frequencies, frequencies, rtol=1e-12)
    np.testing.assert_allclose(modal.damping_ratios, ratios, rtol=1e-10)
    # Classical: C is diagonal in the undamped modes.
    modal_c = shapes.T @ building.damping @ shapes
    omega = 2 * np.pi * frequencies
    np.testing.assert_allclose(modal_c, np.diag(2 * np.array(ratios) * omega), atol=1e-10 * omega[-1])
    scalar = Building.from_matrices(np.diag(masses), stiffness, damping_ratios=0.05)
    np.testing.assert_allclose(scalar.modal_properties().damping_ratios, 0.05, rtol=1e-10)


def test_from_matrices_keeps_a_damping_matrix():
    masses, stiffness, frequencies, _ = _shear_reference()
    a, b = 0.4, 2e-3  # Rayleigh damping C = a M + b K
    damping = a * np.diag(masses) + b * stiffness
    building = Building.from_matrices(np.diag(masses), stiffness, damping=damping)
    np.testing.assert_array_equal(building.damping, damping)
    np.testing.assert_array_equal(building.stiffness, stiffness)
    omega = 2 * np.pi * frequencies
    np.testing.assert_allclose(building.modal_properties().damping_ratios, a / (2 * omega) + b * omega / 2, rtol=1e-10)
    assert building.description == "matrices"


# ================================================================== receptance (Eq. 6)
def _state_space_receptance(building: Building, frequency: float) -> np.ndarray:
    """C (sI - A)^-1 B of x' = A x + B f, y = C x with x = [displacements; velocities]."""
    n = building.n_floors
    m_inv = np.linalg.inv(building.mass)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-m_inv @ building.stiffness, -m_inv @ building.damping]])
    b = np.vstack([np.zeros((n, n)), m_inv])
    c = np.hstack([np.eye(n), np.zeros((n, n))])
    s = 2j * np.pi * frequency
    return c @ np.linalg.solve(s * np.eye(2 * n) - a, b)


@pytest.mark.parametrize("building", [_paper(), Building.from_shear([3e4, 2.5e4, 2e4], [6e7, 4.5e7, 3e7], 0.03)])
def test_receptance_matches_state_space(building):
    frequencies = np.concatenate([np.linspace(0.05, 40.0, 47), [2.85, 9.26, 16.4]])
    response = building.receptance(frequencies)
    assert response.shape == (50, 3, 3)
    assert response.dtype == np.complex128
    for f, h in zip(frequencies, response, strict=True):
        reference = _state_space_receptance(building, f)
        assert np.linalg.norm(h - reference) / np.linalg.norm(reference) < 1e-9, f


def test_receptance_is_the_modal_sum_for_classical_damping():
    # H(i w) = sum_j phi_j phi_j^T / (w_j^2 - w^2 + 2 i zeta_j w_j w), with Table I shapes in SI.
    building = Building.from_modal(FREQUENCIES, SHAPES, [0.02, 0.05, 0.08], mass_normalized_unit=KIP_S2_PER_IN)
    phi = np.array(SHAPES) / np.sqrt(KIP_S2_PER_IN)
    omega_j = 2 * np.pi * np.array(FREQUENCIES)
    zeta = np.array([0.02, 0.05, 0.08])
    frequencies = np.linspace(0.0, 30.0, 61)
    response = building.receptance(frequencies)
    for f, h in zip(frequencies, response, strict=True):
        w = 2 * np.pi * f
        reference = (phi / (omega_j**2 - w**2 + 2j * zeta * omega_j * w)) @ phi.T
        assert np.linalg.norm(h - reference) / np.linalg.norm(reference) < 1e-9, f
    # The roof-to-roof response peaks near the first mode: 1/(2 zeta) = 25 times its static value.
    peak = abs(building.receptance(2.85)[2, 2])
    static_first_mode = phi[2, 0] ** 2 / omega_j[0] ** 2
    assert peak == pytest.approx(static_first_mode / (2 * 0.02), rel=0.05)


def test_receptance_at_zero_is_the_flexibility():
    building = _paper()
    np.testing.assert_allclose(building.receptance(0.0), np.linalg.inv(building.stiffness), rtol=1e-12)
    assert np.all(building.receptance(0.0).imag == 0)
    assert building.receptance(0.0).shape == (3, 3)


def test_receptance_keeps_the_frequency_shape():
    building = _paper()
    frequencies = np.array([[1.0, 2.0], [3.0, 4.0]])
    response = building.receptance(frequencies)
    assert response.shape == (2, 2, 3, 3)
    np.testing.assert_array_equal(response[1, 0], building.receptance(3.0))


# ================================================================== floor_index
def test_floor_index_accepts_1_to_n():
    building = _paper()
    assert [building.floor_index(floor) for floor in (1, 2, 3)] == [0, 1, 2]
    assert building.floor_index(np.int64(3)) == 2


@pytest.mark.parametrize("floor", [0, 4, -1, True, 2.0, "3", None])
def test_floor_index_rejects(floor):
    with _raises("shaker.floor") as info:
        _paper().floor_index(floor)
    _check_error(info, "shaker.floor")


def test_floor_index_names_the_given_field():
    with _raises("metrics.floor") as info:
        _paper().floor_index(4, field_name="metrics.floor")
    _check_error(info, "metrics.floor")
    assert "1..3" in str(info.value)


@pytest.mark.parametrize(
    ("masses", "stiffnesses"), [([60e3, 50e3, 40e3], [120e6, 100e6, 80e6]), ([3e4] * 7, [9e7] * 7)]
)
def test_mode_shapes_are_signed_with_their_largest_entry_positive(masses, stiffnesses):
    """Issue 24: the first mode is all positive (roof largest) for a shear building; every shape's largest-
    magnitude entry is positive; the shapes stay mass-orthonormal and solve K phi = w^2 M phi (scipy's eigh)."""
    building = Building.from_shear(masses, stiffnesses, 0.05)
    modes = building.modal_properties()
    shapes = modes.shapes
    assert np.all(shapes[:, 0] > 0) and np.argmax(shapes[:, 0]) == len(masses) - 1
    biggest = shapes[np.argmax(np.abs(shapes), axis=0), np.arange(shapes.shape[1])]
    assert np.all(biggest > 0)
    np.testing.assert_allclose(shapes.T @ building.mass @ shapes, np.eye(len(masses)), atol=1e-9)
    values, vectors = eigh(building.stiffness, building.mass)
    np.testing.assert_allclose((2 * np.pi * modes.frequencies) ** 2, values, rtol=1e-10)
    np.testing.assert_allclose(np.abs(shapes), np.abs(vectors), atol=1e-9)
