"""Discretisation: the Newmark explicit scheme and exact ZOH/FOH, checked
against scipy.signal on the continuous model and closed-form properties."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.signal as signal

from lsss_opt import Building, InputError, exact_discretization, newmark_explicit, simulate, structural_state_space


def _sdof(omega: float = 2 * np.pi, zeta: float = 0.0) -> Building:
    return Building.from_matrices([[1.0]], [[omega**2]], damping=[[2 * zeta * omega]])


def test_newmark_stability_limit_names_largest_stable_step(paper_problem):
    building = paper_problem.building
    omega_max = 2 * np.pi * 16.4
    with pytest.raises(InputError, match="design.time_step") as info:
        newmark_explicit(building, -building.mass @ np.ones(3), 0.02)
    # The record's own 0.02 s step gives omega_3 dt = 2.06 (NOTES.md).
    assert "2.061" in str(info.value)
    assert f"{2 / omega_max:.6g}" in str(info.value)
    newmark_explicit(building, -building.mass @ np.ones(3), 0.99 * 2 / omega_max)


def test_newmark_undamped_period_matches_central_difference_theory():
    # For gamma = 1/2, beta = 0 (central difference), the discrete frequency obeys
    # cos(Omega dt) = 1 - (omega dt)^2 / 2 (Hughes, The Finite Element Method, ch. 9).
    omega, dt = 2 * np.pi * 3.0, 0.02
    system = newmark_explicit(_sdof(omega), [1.0], dt)
    eigenvalues = np.linalg.eigvals(system.state_matrix)
    oscillatory = eigenvalues[np.abs(eigenvalues.imag) > 1e-12]
    assert np.allclose(np.abs(oscillatory), 1.0, atol=1e-12)
    expected = np.arccos(1 - (omega * dt) ** 2 / 2)
    assert np.allclose(np.abs(np.angle(oscillatory)), expected, rtol=1e-12)


def test_newmark_converges_to_continuous_response_at_second_order(paper_problem):
    building = paper_problem.building
    load = -building.mass @ np.ones(3)
    a, b = structural_state_space(building, load)
    continuous = signal.StateSpace(a, b, np.eye(6), np.zeros((6, 1)))
    duration = 2.0
    errors = []
    for dt in (0.004, 0.002):
        time = np.arange(0, duration + dt / 2, dt)
        ground = np.sin(2 * np.pi * 2.0 * time) * np.exp(-time)
        _, _, reference = signal.lsim(continuous, ground, time)
        states = simulate(newmark_explicit(building, load, dt), ground)
        errors.append(np.max(np.abs(states[:, :3] - reference[:, :3])) / np.max(np.abs(reference[:, :3])))
    assert errors[1] < 1e-3
    assert 3.0 < errors[0] / errors[1] < 5.0  # halving dt divides the error by about 4


def test_zero_order_hold_preserves_step_response(paper_problem):
    building = paper_problem.building
    a, b = structural_state_space(building, -building.mass @ np.ones(3))
    dt = 0.01
    system = exact_discretization(a, b, dt, hold="zoh")
    steps = 300
    states = simulate(system, np.ones(steps + 1))
    time = np.arange(steps + 1) * dt
    _, step_response = signal.step(signal.StateSpace(a, b, np.eye(6), np.zeros((6, 1))), T=time)
    assert np.max(np.abs(states - step_response)) < 1e-9 * np.max(np.abs(step_response))


def test_first_order_hold_matches_lsim_linear_interpolation(paper_problem):
    # scipy.signal.lsim interpolates the input linearly between samples: FOH exactly.
    building = paper_problem.building
    shaker_load = np.array([0.0, 0.0, -paper_problem.shaker.moving_mass])
    a, b = structural_state_space(building, shaker_load)
    dt = 0.01
    rng = np.random.default_rng(1)
    inputs = rng.standard_normal(401)
    inputs[0] = 0.0
    time = np.arange(inputs.size) * dt
    _, _, reference = signal.lsim(signal.StateSpace(a, b, np.eye(6), np.zeros((6, 1))), inputs, time)
    states = simulate(exact_discretization(a, b, dt, hold="foh"), inputs)
    assert np.max(np.abs(states - reference)) < 1e-8 * np.max(np.abs(reference))
    zoh_states = simulate(exact_discretization(a, b, dt, hold="zoh"), inputs)
    assert np.max(np.abs(zoh_states - reference)) > 1e-3 * np.max(np.abs(reference))


def test_first_order_hold_is_exact_for_a_ramp():
    a = np.array([[0.0, 1.0], [-4.0, -0.4]])
    b = np.array([[0.0], [1.0]])
    dt = 0.05
    time = np.arange(101) * dt
    states = simulate(exact_discretization(a, b, dt, hold="foh"), time)
    _, _, reference = signal.lsim(signal.StateSpace(a, b, np.eye(2), np.zeros((2, 1))), time, time)
    assert np.allclose(states, reference, rtol=0, atol=1e-10)


@pytest.mark.parametrize("bad", [0.0, -0.01, float("nan"), float("inf")])
def test_bad_time_step_rejected(bad):
    with pytest.raises(InputError, match="design.time_step"):
        newmark_explicit(_sdof(), [1.0], bad)
    with pytest.raises(InputError, match="design.time_step"):
        exact_discretization([[0.0]], [[1.0]], bad)


def test_unknown_hold_rejected():
    with pytest.raises(InputError, match="hold"):
        exact_discretization([[0.0]], [[1.0]], 0.1, hold="tustin")  # type: ignore[arg-type]


def _step_by_step(system, inputs):
    """The recursion z(k+1) = A z(k) + B0 u(k) + B1 u(k+1), one step at a time."""
    u = np.asarray(inputs, dtype=float).reshape(len(inputs), -1)
    states = np.zeros((u.shape[0], system.n_states))
    for k in range(u.shape[0] - 1):
        states[k + 1] = (
            system.state_matrix @ states[k] + system.input_matrix_start @ u[k] + system.input_matrix_end @ u[k + 1]
        )
    return states


@pytest.mark.parametrize(
    ("problem_file", "n_samples", "n_inputs"),
    [
        ("yu2005_elcentro.toml", 14_477, 1),  # the plant fit's playback: 11 states on the 4x grid, 16-step blocks
        ("yu2005_elcentro.toml", 1_003, 1),  # N not a multiple of the block
        ("yu2005_elcentro.toml", 30, 1),  # too short to block: the loop
        ("shear20_elcentro.toml", 3_001, 1),  # 45 states, 4-step blocks
        ("yu2005_two_shakers.toml", 2_001, 2),  # two commands
    ],
)
def test_simulate_blocked_is_the_step_by_step_recursion(problem_file, n_samples, n_inputs):
    from pathlib import Path

    from lsss_opt import load_problem
    from lsss_opt.model import build_design_model

    problem = load_problem(Path(__file__).resolve().parents[1] / "problems" / problem_file)
    model = build_design_model(problem)
    a, b = model.continuous
    system = exact_discretization(a, b, problem.design.time_step / 4, hold="foh")
    assert system.n_inputs == n_inputs
    rng = np.random.default_rng(n_samples)
    window = np.hanning(41) / 200.0
    inputs = np.column_stack(
        [np.convolve(rng.standard_normal(n_samples + 40), window, mode="valid") for _ in range(n_inputs)]
    )
    expected = _step_by_step(system, inputs)
    states = simulate(system, inputs if n_inputs > 1 else inputs[:, 0])
    assert states.shape == expected.shape and np.all(states[0] == 0.0)
    # Each state against its own peak: the sums are the loop's, in another order.
    peaks = np.max(np.abs(expected), axis=0)
    assert np.max(np.abs(states - expected) / peaks) < 1e-9


@pytest.mark.parametrize(("n_states", "n_inputs", "seed"), [(3, 1, 0), (14, 1, 1), (26, 2, 2), (60, 3, 3)])
def test_play_foh_is_lsims_first_order_hold(n_states, n_inputs, seed):
    """The verification's playback against scipy's lsim (interp=True) on random stable systems
    with direct feedthrough, inputs that wander (a random walk) over 4,001 samples."""
    from lsss_opt.discretize import play_foh

    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n_states, n_states))
    a -= (np.max(np.linalg.eigvals(a).real) + rng.uniform(0.05, 1.0)) * np.eye(n_states)
    b = rng.normal(size=(n_states, n_inputs))
    c = rng.normal(size=(5, n_states))
    d = rng.normal(size=(5, n_inputs))
    time_step = rng.uniform(0.001, 0.01)
    inputs = np.cumsum(rng.normal(size=(4001, n_inputs)), axis=0)
    time = np.arange(inputs.shape[0]) * time_step
    _, expected, _ = signal.lsim((a, b, c, d), inputs[:, 0] if n_inputs == 1 else inputs, time, interp=True)
    played = play_foh(a, b, c, d, inputs, time_step)
    assert played.shape == (inputs.shape[0], 5)
    assert np.max(np.abs(played - expected)) <= 1e-11 * np.max(np.abs(expected))


def test_play_foh_on_the_coupled_model_matches_lsim_on_the_balanced_model():
    """The coupled model mixes metres with pascals (entries of its state matrix from 1e-3 to 1e10):
    lsim on it as written is off by up to ~3e-7 of an acceleration's peak (its exponential of the
    transposed augmented matrix), lsim on the diagonally balanced model is not. The verification's
    playback agrees with the balanced lsim to 1e-10 on every output."""
    import scipy.linalg

    from lsss_opt.csi import coupled_model
    from lsss_opt.discretize import play_foh
    from lsss_opt.problem import load_problem

    problem = load_problem(Path(__file__).resolve().parents[1] / "problems" / "shear5_stiff_elcentro.toml")
    model = coupled_model(problem.building, problem.shaker, shaker_floor=problem.shaker_floor, pade_order=2)
    rng = np.random.default_rng(7)
    time_step = 0.0025
    command = 0.02 * np.cumsum(rng.normal(size=3001)) / np.sqrt(3001)
    time = np.arange(command.size) * time_step
    _, scale = scipy.linalg.matrix_balance(model.a, permute=False, separate=True)
    scale = scale[0]
    balanced = (model.a * scale[None, :] / scale[:, None], model.b / scale[:, None], model.c * scale[None, :], model.d)
    _, expected, _ = signal.lsim(balanced, command, time, interp=True)
    played = play_foh(model.a, model.b, model.c, model.d, command, time_step)
    error = np.max(np.abs(played - expected), axis=0) / np.max(np.abs(expected), axis=0)
    assert np.max(error) <= 1e-10, dict(zip(model.output_names, error, strict=True))


@pytest.mark.parametrize(
    ("n_states", "n_inputs", "fine_factor", "seed"), [(3, 1, 4, 0), (14, 1, 8, 1), (26, 2, 5, 2), (9, 3, 1, 3)]
)
def test_play_foh_between_is_lsim_on_the_interpolated_fine_grid(n_states, n_inputs, fine_factor, seed):
    """The fine grid's outputs from the sampled states (the verification's playback) against scipy's
    lsim of the samples linearly interpolated onto the fine grid, random stable systems with feedthrough."""
    from lsss_opt.discretize import play_foh_between

    rng = np.random.default_rng(seed)
    a = rng.normal(size=(n_states, n_states))
    a -= (np.max(np.linalg.eigvals(a).real) + rng.uniform(0.05, 1.0)) * np.eye(n_states)
    b = rng.normal(size=(n_states, n_inputs))
    c = rng.normal(size=(4, n_states))
    d = rng.normal(size=(4, n_inputs))
    time_step = rng.uniform(0.002, 0.02)
    inputs = np.cumsum(rng.normal(size=(701, n_inputs)), axis=0)
    fine_time = np.arange(700 * fine_factor + 1) * (time_step / fine_factor)
    fine_inputs = np.column_stack([np.interp(fine_time, np.arange(701) * time_step, col) for col in inputs.T])
    _, expected, _ = signal.lsim((a, b, c, d), fine_inputs[:, 0] if n_inputs == 1 else fine_inputs, fine_time)
    played = play_foh_between(a, b, c, d, inputs, time_step, fine_factor=fine_factor)
    assert played.shape == (fine_time.size, 4)
    assert np.max(np.abs(played - expected)) <= 1e-10 * np.max(np.abs(expected))
