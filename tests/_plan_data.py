"""A plan building (ux, uy, rz a floor) and its lab records at plan points, simulated independently.

The building is assembled here from its frames (not by the package's plan model), in the lead's
convention: DOFs floor-major ``ux<i>``, ``uy<i>``, ``rz<i>`` at each floor's centre of mass, a
point (px, py) moving :math:`u_x = u_x - p_y r_z`, :math:`u_y = u_y + p_x r_z`, so a unit
direction (cx, cy) there reads :math:`[c_x, c_y, p_x c_y - p_y c_x]` of the floor's DOFs.
Records are made like ``_modal_data``'s: modal superposition of the continuous model, each mode
discretised exactly (first-order hold) on a grid OVERSAMPLE times the recorder's rate, white sensor
noise a stated fraction of each channel's RMS. (The hold's own filter, sinc^2(f / fine rate), is the
truth's input between the recorded samples: at twice the recorder's rate it took 7 % off a 15 Hz
mode's driving-point constant, so the grid here is finer.)
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from lsss_opt.plan import PlanBuilding, canonical_dof_names, plan_building_from_matrices

#: Plan 20 m (x) by 12 m (y); 60 t floors, a uniform rectangle's polar inertia [kg m^2].
WIDTH, DEPTH, FLOOR_MASS = 20.0, 12.0, 60.0e3
INERTIA = FLOOR_MASS * (WIDTH**2 + DEPTH**2) / 12.0
#: Fine simulation steps a recorded sample.
OVERSAMPLE = 8


def frames(
    n_floors: int = 4, *, kx: float = 27.0e6, ky: float = 26.0e6, y_factors=(0.7, 1.3), taper=(1.2, 1.05, 0.9, 0.7)
):
    """Lateral frames of each story: (px, py, kx, ky) [m, m, N/m, N/m]; x frames on the long edges
    (y = +/- 6 m), y frames on the short ones (x = -10 m at y_factors[0], +10 m at y_factors[1])."""
    taper = np.ones(n_floors) if taper is None else np.asarray(taper, dtype=float)
    stories = []
    for t in taper:
        stories.append(
            [
                (0.0, DEPTH / 2, kx * t, 0.0),
                (0.0, -DEPTH / 2, kx * t, 0.0),
                (-WIDTH / 2, 0.0, 0.0, ky * y_factors[0] * t),
                (WIDTH / 2, 0.0, 0.0, ky * y_factors[1] * t),
            ]
        )
    return stories


def location(px: float, py: float, cx: float, cy: float) -> np.ndarray:
    """Location vector of a point and direction on its floor's (ux, uy, rz)."""
    return np.array([cx, cy, px * cy - py * cx])


def plan_building(
    n_floors: int = 4, *, damping=0.02, mass=FLOOR_MASS, inertia=INERTIA, **frame_options
) -> PlanBuilding:
    """The eccentric plan building: M = blockdiag(m, m, J), K from each story's frames (story i joins
    floor i-1 to floor i), classical modal damping."""
    n = 3 * n_floors
    stiffness = np.zeros((n, n))
    for story, elements in enumerate(frames(n_floors, **frame_options)):
        for px, py, kx, ky in elements:
            for k, direction in ((kx, (1.0, 0.0)), (ky, (0.0, 1.0))):
                if not k:
                    continue
                vector = location(px, py, *direction)
                block = k * np.outer(vector, vector)
                top = slice(3 * story, 3 * story + 3)
                stiffness[top, top] += block
                if story:
                    below = slice(3 * story - 3, 3 * story)
                    stiffness[below, below] += block
                    stiffness[top, below] -= block
                    stiffness[below, top] -= block
    masses = np.tile([mass, mass, inertia], n_floors)
    return plan_building_from_matrices(
        np.diag(masses), stiffness, canonical_dof_names(n_floors), damping_ratios=damping, plan=(WIDTH, DEPTH)
    )


def corner_channels(n_floors: int = 4) -> list[dict]:
    """Two biaxial accelerometers a floor at opposite corners: 4 channels a floor (x and y at each)."""
    channels = []
    for floor in range(1, n_floors + 1):
        for corner, (px, py) in (("ne", (WIDTH / 2, DEPTH / 2)), ("sw", (-WIDTH / 2, -DEPTH / 2))):
            for axis in ("x", "y"):
                channels.append({"name": f"a{floor}{corner}{axis}", "floor": floor, "at": [px, py], "direction": axis})
    return channels


def location_matrix(channels: list[dict], n_floors: int) -> np.ndarray:
    """Channels x DOFs (independent of the package's)."""
    matrix = np.zeros((len(channels), 3 * n_floors))
    for row, channel in enumerate(channels):
        direction = {"x": (1.0, 0.0), "y": (0.0, 1.0)}.get(channel["direction"], channel["direction"])
        cx, cy = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
        floor = channel["floor"] - 1
        matrix[row, 3 * floor : 3 * floor + 3] = location(*channel["at"], cx, cy)
    return matrix


def _record(building, load, ground, fine_step, decimation, channels_matrix, rng, noise):
    """Absolute accelerations at the channels, sampled every `decimation` fine steps.

    ``load``: samples x DOFs [N, N m]; ``ground``: samples x 2 (x, y) [m/s^2] or None.
    """
    modes = building.modal_properties()
    n = building.n_floors
    influence = np.zeros((n, 2))
    influence[0::3, 0] = 1.0
    influence[1::3, 1] = 1.0
    total = load.copy()
    if ground is not None:
        total -= ground @ (building.mass @ influence).T
    modal_load = total @ modes.shapes
    relative = np.zeros((load.shape[0], n))
    for r, omega in enumerate(modes.circular_frequencies):
        zeta = modes.damping_ratios[r]
        num, den, _ = signal.cont2discrete(
            ([1.0, 0.0, 0.0], [1.0, 2 * zeta * omega, omega**2]), fine_step, method="foh"
        )
        relative += np.outer(signal.lfilter(np.ravel(num), den, modal_load[:, r]), modes.shapes[:, r])
    absolute = relative + (ground @ influence.T if ground is not None else 0.0)
    measured = (absolute @ channels_matrix.T)[::decimation]
    if noise:
        measured = measured + noise * measured.std(axis=0) * rng.normal(size=measured.shape)
    return measured


def plan_ambient(building, channels, *, duration, rate, noise, seed, force=300.0):
    """Ambient: white ground acceleration in x and y (0.01 m/s^2 a sample at twice the recorder's rate)
    and random forces and torques at every floor. Returns (accelerations samples x channels [m/s^2], time_step [s])."""
    rng = np.random.default_rng(seed)
    fine_step = 1.0 / (OVERSAMPLE * rate)
    samples = round(duration / fine_step)
    n = building.n_floors
    scale = np.tile([1.0, 1.0, np.sqrt(INERTIA / FLOOR_MASS)], n // 3)
    load = force * np.sqrt(OVERSAMPLE / 2) * rng.normal(size=(samples, n)) * scale
    ground = 0.01 * np.sqrt(OVERSAMPLE / 2) * rng.normal(size=(samples, 2))
    matrix = location_matrix(channels, n // 3)
    return _record(building, load, ground, fine_step, OVERSAMPLE, matrix, rng, noise), 1.0 / rate


def plan_forced(building, channels, shaker, *, duration, rate, band, noise, seed, force_rms=2000.0):
    """Shaker at ``shaker = (floor, (px, py), (cx, cy))``: band-limited random moving-mass force,
    flat in force; the floor feels its reaction there. Returns (accelerations, force channel [N],
    time_step [s])."""
    rng = np.random.default_rng(seed)
    fine_step = 1.0 / (OVERSAMPLE * rate)
    samples = round(duration / fine_step)
    sos = signal.butter(6, band, btype="bandpass", fs=1.0 / fine_step, output="sos")
    force = signal.sosfiltfilt(sos, rng.normal(size=samples))
    force *= force_rms / force.std()
    floor, (px, py), (cx, cy) = shaker
    vector = np.zeros(building.n_floors)
    norm = np.hypot(cx, cy)
    vector[3 * (floor - 1) : 3 * floor] = location(px, py, cx / norm, cy / norm)
    load = -np.outer(force, vector)  # the reaction of the moving mass on its floor
    ground = 1e-4 * rng.normal(size=(samples, 2))
    matrix = location_matrix(channels, building.n_floors // 3)
    record = _record(building, load, ground, fine_step, OVERSAMPLE, matrix, rng, noise)
    measured = force[::OVERSAMPLE]
    measured = measured + noise * measured.std() * rng.normal(size=measured.size)
    return record, measured, 1.0 / rate
