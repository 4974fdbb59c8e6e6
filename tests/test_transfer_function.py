"""Transfer-function method (Eqs. 12, 25), checked against an independent
evaluation of the same filters from the continuous state space."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as signal

from lsss_opt import InputError, structural_state_space, transfer_function_filter, transfer_function_method
from lsss_opt.transfer_function import filter_poles


def _state_space_response(building, load, output, frequencies):
    # C (sI - A)^-1 B evaluated directly: scipy's freqresp goes through a badly
    # conditioned polynomial form for this model.
    a, b = structural_state_space(building, load)
    c = np.concatenate([output, np.zeros(building.n_floors)])
    s = 2j * np.pi * np.asarray(frequencies)[:, None, None]
    return np.linalg.solve(s * np.eye(a.shape[0]) - a, b)[..., 0] @ c


@pytest.mark.parametrize(("floor", "lower"), [(1, None), (2, None), (3, None), (3, 2)])
def test_filter_equals_ratio_of_state_space_responses(paper_problem, floor, lower):
    building, shaker = paper_problem.building, paper_problem.shaker
    frequencies = np.linspace(0.05, 40.0, 300)
    target = np.zeros(3)
    target[floor - 1] = 1.0
    if lower is not None:
        target[lower - 1] -= 1.0
    base = _state_space_response(building, -building.mass @ np.ones(3), target, frequencies)
    top = _state_space_response(building, np.array([0.0, 0.0, -shaker.moving_mass]), target, frequencies)
    filt = transfer_function_filter(
        building, frequencies, floor=floor, lower_floor=lower, shaker_floor=3, shaker_mass=shaker.moving_mass
    )
    assert np.max(np.abs(filt - base / top) / np.abs(base / top)) < 1e-9


def test_roof_filter_static_limit(paper_problem):
    # At f = 0 the receptance is K^-1: T3(0) = (K^-1 M 1)_3 / ((K^-1)_33 m_s).
    building, shaker = paper_problem.building, paper_problem.shaker
    flexibility = np.linalg.inv(building.stiffness)
    expected = (flexibility @ building.mass @ np.ones(3))[2] / (flexibility[2, 2] * shaker.moving_mass)
    value = transfer_function_filter(building, [0.0], floor=3, shaker_floor=3, shaker_mass=shaker.moving_mass)
    assert value[0] == pytest.approx(expected, rel=1e-12)
    # Statically the shaker must move at most (building mass / shaker mass) times the ground.
    assert 1.0 < expected < np.trace(building.mass) / shaker.moving_mass


def test_first_floor_filter_is_noncausal(paper_problem):
    # T1 has a right-half-plane pole: a zero of H_13 (non-collocated), so its
    # command starts before the record. T3 (collocated) has none.
    ms = paper_problem.shaker.moving_mass
    building = paper_problem.building
    assert np.max(filter_poles(building, floor=1, shaker_floor=3, shaker_mass=ms).real) > 0
    assert np.max(filter_poles(building, floor=3, shaker_floor=3, shaker_mass=ms).real) < 0


def test_matched_floor_is_reproduced_and_padding_suffices(paper_problem):
    record = paper_problem.record
    ms = paper_problem.shaker.moving_mass
    result = transfer_function_method(
        paper_problem.building, record.acceleration, record.time_step, floor=3, shaker_floor=3, shaker_mass=ms
    )
    error = np.linalg.norm(result.base_displacement[:, 2] - result.top_displacement[:, 2])
    assert error / np.linalg.norm(result.base_displacement[:, 2]) < 1e-8
    assert result.n_fft > record.n_samples
    # No wrap-around: twice the padding changes nothing.
    from lsss_opt.transfer_function import frequency_domain_response

    building = paper_problem.building
    load = -building.mass @ np.ones(3)
    doubled, _ = frequency_domain_response(building, load, record.acceleration, record.time_step, 2 * result.n_fft)
    span = doubled[: record.n_samples]
    assert np.max(np.abs(span - result.base_displacement)) < 1e-6 * np.max(np.abs(span))
    # A time-domain simulation from rest agrees to the interpolation error: lsim
    # interpolates the record linearly, which attenuates mode 1 by sinc^2(f dt) ~ 1.1 %.
    a, b = structural_state_space(building, load)
    _, _, states = signal.lsim(signal.StateSpace(a, b, np.eye(6), np.zeros((6, 1))), record.acceleration, record.time)
    assert np.max(np.abs(states[:, :3] - result.base_displacement)) < 0.03 * np.max(np.abs(states[:, :3]))


def test_same_floor_drift_rejected(paper_problem):
    with pytest.raises(InputError, match="target.lower_floor"):
        transfer_function_filter(paper_problem.building, [1.0], floor=3, lower_floor=3, shaker_floor=3, shaker_mass=1.0)


def test_undamped_building_rejected_for_frequency_domain_filtering():
    from lsss_opt import Building

    building = Building.from_shear([1e4, 1e4], [1e7, 1e7], 0.0)
    with pytest.raises(InputError, match="building.damping"):
        transfer_function_method(building, np.ones(100), 0.01, floor=2, shaker_floor=2, shaker_mass=100.0)
