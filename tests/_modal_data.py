"""Measured-like data for identification tests, simulated independently with scipy.signal.

The building is the truth; its records are made by exact (zero-order-hold,
finer than the recorder) discretisation of the continuous model
:math:`M\\ddot x + C\\dot x + Kx = f - M 1 \\ddot x_g`, sampled and noised
like a data acquisition would: absolute floor accelerations, a stated
fraction of each channel's RMS as white sensor noise.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from lsss_opt import Building


def shear_building(n_floors: int, *, seed: int, damping=0.02) -> Building:
    """A shear building with varied floor masses [kg] and story stiffnesses [N/m]."""
    rng = np.random.default_rng(seed)
    masses = rng.uniform(2.0e4, 6.0e4, n_floors)
    # Stiffer low stories; the first mode lands near 1-3 Hz.
    stiffness = rng.uniform(0.7, 1.3, n_floors) * np.linspace(1.0, 0.6, n_floors) * 1.0e8 * np.sqrt(12 / n_floors)
    return Building.from_shear(masses, stiffness, damping)


def frame_building(n_floors: int, *, seed: int, damping=0.03) -> Building:
    """A frame: shear stiffness plus a flexural (second-neighbour) coupling, Rayleigh-like damping."""
    rng = np.random.default_rng(seed)
    masses = rng.uniform(2.0e4, 5.0e4, n_floors)
    k = rng.uniform(0.8, 1.2, n_floors) * 8.0e7 * np.sqrt(10 / n_floors)
    stiffness = np.zeros((n_floors, n_floors))
    for story in range(n_floors):
        stiffness[story, story] += k[story]
        if story:
            stiffness[story - 1 : story + 1, story - 1 : story + 1] += k[story] * np.array([[1, -1], [-1, 0]])
    # Flexural coupling: a beam-like [1 -2 1] stencil adds second-neighbour terms.
    second = np.zeros((n_floors + 1, n_floors + 1))
    for i in range(1, n_floors):
        row = np.zeros(n_floors + 1)
        row[i - 1 : i + 2] = [1.0, -2.0, 1.0]
        second += np.outer(row, row)
    stiffness = stiffness + 0.15 * k.mean() * second[1:, 1:]
    ratios = damping if np.isscalar(damping) else list(damping)
    return Building.from_matrices(np.diag(masses), stiffness, damping_ratios=ratios)


def close_modes_building(*, seed: int, frequencies, damping) -> Building:
    """Floor masses and chosen (closely spaced) frequencies with random orthonormal shapes."""
    rng = np.random.default_rng(seed)
    n = len(frequencies)
    masses = rng.uniform(2.0e4, 4.0e4, n)
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    shapes = q / np.sqrt(masses)[:, None]  # Phi^T M Phi = Q^T Q = I
    return Building.from_modal(frequencies, shapes, damping, masses=masses)


def _record(building, inputs, input_matrix, ground, fine_step, decimation, rng, noise):
    """Absolute floor accelerations sampled every `decimation` fine steps.

    Classically damped, so each mode is its own oscillator: the modal load
    :math:`\\phi_r^T p(t)` through :math:`s^2/(s^2 + 2\\zeta_r\\omega_r s + \\omega_r^2)`,
    discretised exactly for inputs linear between fine steps (first-order hold).
    """
    modes = building.modal_properties()
    load = inputs @ input_matrix.T  # samples x floors [N]
    modal_load = load @ modes.shapes
    relative = np.zeros_like(load)
    for r, omega in enumerate(modes.circular_frequencies):
        zeta = modes.damping_ratios[r]
        num, den, _ = signal.cont2discrete(
            ([1.0, 0.0, 0.0], [1.0, 2 * zeta * omega, omega**2]), fine_step, method="foh"
        )
        relative += np.outer(signal.lfilter(np.ravel(num), den, modal_load[:, r]), modes.shapes[:, r])
    absolute = relative + (ground[:, None] if ground is not None else 0.0)
    absolute = absolute[::decimation]
    if noise:
        absolute = absolute + noise * absolute.std(axis=0) * rng.normal(size=absolute.shape)
    return absolute


def ambient_record(
    building: Building, *, duration: float, rate: float, noise: float, seed: int, floor_force: float = 300.0
):
    """Ambient vibration: white ground acceleration (0.01 m/s^2 a sample) and random forces at every
    floor (wind, occupants: `floor_force` [N] a sample, scaled with the floor's mass).

    Returns (accelerations [m/s^2] samples x floors, time_step [s]).
    """
    rng = np.random.default_rng(seed)
    n = building.n_floors
    oversample = 2
    fine_step = 1.0 / (rate * oversample)
    samples = round(duration / fine_step)
    ground = 0.01 * rng.normal(size=samples)
    forces = (
        floor_force * rng.normal(size=(samples, n)) * np.sqrt(np.diag(building.mass) / np.mean(np.diag(building.mass)))
    )
    inputs = np.column_stack([ground, forces])
    input_matrix = np.column_stack([-building.mass @ np.ones(n), np.eye(n)])
    record = _record(building, inputs, input_matrix, ground, fine_step, oversample, rng, noise)
    return record, 1.0 / rate


def forced_record(
    building: Building,
    *,
    shaker_floor: int,
    duration: float,
    rate: float,
    band: tuple[float, float],
    noise: float,
    seed: int,
    force_rms: float = 2000.0,
):
    """Shaker test: band-limited random moving-mass force; the floor feels the reaction.

    Returns (accelerations [m/s^2], force channel [N] = m_s times the moving mass's
    acceleration, time_step [s]). A little ambient ground noise is added.
    """
    rng = np.random.default_rng(seed)
    n = building.n_floors
    oversample = 2
    fine_step = 1.0 / (rate * oversample)
    samples = round(duration / fine_step)
    sos = signal.butter(6, band, btype="bandpass", fs=1.0 / fine_step, output="sos")
    force = signal.sosfiltfilt(sos, rng.normal(size=samples))
    force *= force_rms / force.std()
    ground = 1e-4 * rng.normal(size=samples)
    load = np.zeros((n, 1))
    load[shaker_floor - 1, 0] = -1.0  # the reaction of the moving mass on its floor
    inputs = np.column_stack([force, ground])
    input_matrix = np.column_stack([load, -building.mass @ np.ones(n)])
    record = _record(building, inputs, input_matrix, ground, fine_step, oversample, rng, noise)
    measured_force = force[::oversample]
    measured_force = measured_force + noise * measured_force.std() * rng.normal(size=measured_force.size)
    return record, measured_force, 1.0 / rate
