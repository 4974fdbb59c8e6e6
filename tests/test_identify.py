"""Identification against the models that made the data (issue 9, item 3).

The records are simulated here, independently of the package, by modal
superposition with scipy.signal (tests/_modal_data.py); buildings, seeds and
noise vary, and none of them was used to tune the method.
"""

from __future__ import annotations

import numpy as np
import pytest
from _modal_data import ambient_record, close_modes_building, forced_record, frame_building, shear_building

from lsss_opt import Building, InputError
from lsss_opt.identify import building_toml, identify_ambient, identify_forced, mac_matrix


def _match(result, building: Building, *, below: float, modes=None):
    """Each true mode below `below` Hz (or of `modes`) with its identified mode (near in frequency, best MAC)."""
    truth = building.modal_properties()
    pairs = []
    for r in np.flatnonzero(truth.frequencies < below) if modes is None else modes:
        relative = np.abs(result.frequencies / truth.frequencies[r] - 1.0)
        candidates = np.flatnonzero(relative < 0.05)
        assert candidates.size, f"true mode {r + 1} at {truth.frequencies[r]:.3f} Hz not found in {result.frequencies}"
        mac = mac_matrix(result.mode_shapes[:, candidates], truth.shapes[:, [r]])[:, 0]
        pairs.append((r, int(candidates[np.argmax(mac)])))
    return truth, pairs


def _assert_modes(result, building, *, below=np.inf, modes=None, frequency, damping, mac, mass=None):
    truth, pairs = _match(result, building, below=below, modes=modes)
    for r, k in pairs:
        f_error = abs(result.frequencies[k] / truth.frequencies[r] - 1.0)
        z_error = abs(result.damping_ratios[k] / truth.damping_ratios[r] - 1.0)
        shape_mac = mac_matrix(result.mode_shapes[:, [k]], truth.shapes[:, [r]])[0, 0]
        where = f"mode {r + 1} ({truth.frequencies[r]:.3f} Hz)"
        assert f_error <= frequency, f"{where}: frequency {result.frequencies[k]:.4f} Hz, error {f_error:.2%}"
        assert z_error <= damping, f"{where}: damping {result.damping_ratios[k]:.4f}, error {z_error:.1%}"
        assert shape_mac >= mac, f"{where}: MAC {shape_mac:.4f}"
        if mass is not None:
            phi = result.mode_shapes[:, k]
            modal_mass = phi @ building.mass @ phi
            assert abs(modal_mass - 1.0) <= mass, f"{where}: phi^T M phi = {modal_mass:.4f}"
    return pairs


# ------------------------------------------------------------------ ambient
AMBIENT = {
    "frequency": 0.01,  # the tolerances
    "damping": 0.30,
    "mac": 0.98,
}


def test_ambient_shear_four_floors_at_100_hz():
    building = shear_building(4, seed=11, damping=0.025)
    accelerations, step = ambient_record(building, duration=600.0, rate=100.0, noise=0.03, seed=21)
    result = identify_ambient(accelerations, step, masses=np.diag(building.mass), band=(0.2, 25.0))
    pairs = _assert_modes(result, building, below=25.0, **AMBIENT, mass=1e-9)
    assert len(pairs) == 4 and result.n_modes == 4
    assert result.mass_normalized
    assert np.allclose(np.diag(result.mode_shapes.T @ building.mass @ result.mode_shapes), 1.0)
    assert np.all(np.diff(result.frequencies) > 0)
    assert np.all(result.frequency_std > 0) and np.all(result.damping_std > 0)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("make", "floors", "seed", "rate"),
    [
        (shear_building, 12, 51, 200.0),
        (frame_building, 8, 52, 200.0),
        (frame_building, 2, 53, 100.0),
        (shear_building, 7, 54, 150.0),
    ],
)
def test_ambient_buildings(make, floors, seed, rate):
    building = make(floors, seed=seed)
    accelerations, step = ambient_record(building, duration=400.0, rate=rate, noise=0.03, seed=seed + 100)
    result = identify_ambient(accelerations, step, masses=np.diag(building.mass), band=(0.2, 25.0))
    truth = building.modal_properties()
    pairs = _assert_modes(result, building, below=25.0, **AMBIENT)
    assert len(pairs) == int(np.sum(truth.frequencies < 25.0))


@pytest.mark.slow
def test_ambient_closely_spaced_modes():
    # 4.60 and 4.75 Hz: 3 % apart, with 2 % damping their half-power bands overlap.
    building = close_modes_building(seed=55, frequencies=[1.6, 4.6, 4.75, 8.5, 14.0], damping=0.02)
    accelerations, step = ambient_record(building, duration=600.0, rate=100.0, noise=0.03, seed=56)
    result = identify_ambient(accelerations, step, masses=np.diag(building.mass), band=(0.5, 25.0))
    pairs = _assert_modes(result, building, below=25.0, **AMBIENT)
    assert len(pairs) == 5 and len({k for _, k in pairs}) == 5


def test_ambient_without_masses_shapes_are_unscaled_and_n_modes_reported():
    building = shear_building(3, seed=12)
    accelerations, step = ambient_record(building, duration=400.0, rate=100.0, noise=0.03, seed=22)
    result = identify_ambient(accelerations, step, n_modes=4, band=(0.5, 30.0))
    assert not result.mass_normalized
    assert np.allclose(np.max(np.abs(result.mode_shapes), axis=0), 1.0)
    assert result.n_modes == 3
    assert result.missing == ("mode 4 of 4",)
    assert building_toml(result) is None


# ------------------------------------------------------------------- forced
FORCED = {"frequency": 0.005, "damping": 0.20, "mac": 0.99, "mass": 0.05}


def test_forced_three_floors_three_minutes():
    building = shear_building(3, seed=13, damping=[0.02, 0.03, 0.04])
    accelerations, force, step = forced_record(
        building, shaker_floor=3, duration=180.0, rate=100.0, band=(0.5, 25.0), noise=0.03, seed=23
    )
    result = identify_forced(accelerations, force, step, band=(0.5, 25.0))
    pairs = _assert_modes(result, building, below=25.0, **FORCED)
    assert len(pairs) == 3 and result.n_modes == 3
    assert result.mass_normalized and result.shaker_floor == 3
    # The model file rebuilds the building: its mass matrix is the truth's within the fit.
    table = result.building_table()
    model = Building.from_modal(table["frequencies"], table["mode_shapes"], table["damping"], mass_normalized_unit=1.0)
    assert np.allclose(model.mass, building.mass, rtol=0.05, atol=0.05 * np.max(building.mass))


def test_forced_reaction_sign_is_checked():
    building = shear_building(2, seed=14)
    accelerations, force, step = forced_record(
        building, shaker_floor=2, duration=120.0, rate=100.0, band=(0.5, 25.0), noise=0.03, seed=24
    )
    with pytest.raises(InputError, match="force: every driving-point modal constant is negative"):
        identify_forced(accelerations, -force, step, band=(0.5, 25.0))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("make", "floors", "seed", "shaker_floor", "duration"),
    [(shear_building, 12, 8, 12, 240.0), (frame_building, 6, 9, 6, 240.0), (frame_building, 5, 10, 4, 180.0)],
)
def test_forced_buildings(make, floors, seed, shaker_floor, duration):
    building = make(floors, seed=seed)
    accelerations, force, step = forced_record(
        building, shaker_floor=shaker_floor, duration=duration, rate=100.0, band=(0.5, 25.0), noise=0.03, seed=seed
    )
    result = identify_forced(accelerations, force, step, shaker_floor=shaker_floor, band=(0.5, 25.0))
    truth = building.modal_properties()
    # A mode the shaker's floor barely moves in cannot be scaled from this test: it is
    # dropped with a note. Every other mode below 25 Hz must be found.
    driving = truth.shapes[shaker_floor - 1] ** 2
    visible = np.flatnonzero((driving > 0.02 * driving.max()) & (truth.frequencies < 25.0))
    _assert_modes(result, building, modes=visible, **FORCED)
    assert result.n_modes >= visible.size


@pytest.mark.slow
def test_forced_closely_spaced_modes():
    building = close_modes_building(seed=4, frequencies=[2.2, 6.0, 6.2, 11.0], damping=[0.02, 0.025, 0.02, 0.03])
    accelerations, force, step = forced_record(
        building, shaker_floor=4, duration=240.0, rate=100.0, band=(0.5, 25.0), noise=0.03, seed=44
    )
    result = identify_forced(accelerations, force, step, band=(0.5, 25.0))
    pairs = _assert_modes(result, building, below=25.0, **FORCED)
    assert len({k for _, k in pairs}) == 4
