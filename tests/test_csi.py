"""The coupled shaker-building model against the paper's closed form (Eqs. 34-36)."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as signal

from lsss_opt.csi import coupled_model, csi_corrected_filter, h_building, h_csi, pade_delay
from lsss_opt.errors import InputError


def _frequency_response(model, output, frequencies):
    s = 2j * np.pi * np.asarray(frequencies)
    row = model.output(output)
    resolvent = np.linalg.solve(s[:, None, None] * np.eye(model.a.shape[0]) - model.a, model.b[None, :, :])
    return resolvent[..., 0] @ model.c[row] + model.d[row, 0]


@pytest.fixture(scope="module")
def model(paper_problem):
    return coupled_model(paper_problem.building, paper_problem.shaker, shaker_floor=3)


def test_state_space_equals_eq34_closed_form(paper_problem, model):
    frequencies = np.geomspace(0.01, 100.0, 400)
    closed = h_csi(paper_problem.building, paper_problem.shaker, shaker_floor=3, frequencies=frequencies)
    state_space = _frequency_response(model, "x_sa", frequencies)
    assert np.max(np.abs(state_space - closed) / np.abs(closed)) < 1e-9


def test_h_csi_tends_to_one_at_low_frequency(paper_problem):
    value = h_csi(paper_problem.building, paper_problem.shaker, shaker_floor=3, frequencies=[1e-4])
    assert abs(value[0] - 1.0) < 1e-4


def test_h_csi_shape_matches_the_paper(paper_problem):
    # NOTES.md / Fig. 10: notches at the 1st and 2nd modes, a peak of about 3 near 11-12 Hz, then roll-off.
    frequencies = np.linspace(0.5, 40.0, 4000)
    magnitude = np.abs(h_csi(paper_problem.building, paper_problem.shaker, shaker_floor=3, frequencies=frequencies))
    peak = frequencies[np.argmax(magnitude)]
    assert 10.5 < peak < 12.5
    assert 2.5 < magnitude.max() < 3.5
    for mode in (2.85, 9.26):
        near = np.abs(frequencies - mode) < 0.5
        around = (np.abs(frequencies - mode) > 1.0) & (np.abs(frequencies - mode) < 2.0)
        assert magnitude[near].min() < magnitude[around].min()
    assert magnitude[-1] < 0.2


def test_building_transfer_modal_sum_equals_receptance(paper_problem):
    # Eq. 36 (modal sum) against -m_s s^2 H_nn(s) from the full receptance.
    frequencies = np.linspace(0.1, 30.0, 200)
    building, shaker = paper_problem.building, paper_problem.shaker
    modal = h_building(building, shaker, shaker_floor=3, frequencies=frequencies)
    s = 2j * np.pi * frequencies
    direct = -shaker.moving_mass * s**2 * building.receptance(frequencies)[:, 2, 2]
    assert np.max(np.abs(modal - direct) / np.abs(direct)) < 1e-9


def test_force_is_moving_mass_times_acceleration(paper_problem, model):
    frequencies = np.linspace(0.5, 30.0, 50)
    s = 2j * np.pi * frequencies
    force = _frequency_response(model, "force", frequencies)
    position = _frequency_response(model, "x_sa", frequencies)
    assert np.allclose(force, paper_problem.shaker.moving_mass * s**2 * position, rtol=1e-9)


def test_flow_obeys_continuity_eq33(paper_problem, model):
    # Q = A s X_s + k_le F + V/(4 beta A) s F, checked with a nonzero leakage too.
    shaker = paper_problem.shaker.with_values(leakage=1e-10)
    leaky = coupled_model(paper_problem.building, shaker, shaker_floor=3)
    frequencies = np.linspace(0.5, 30.0, 50)
    s = 2j * np.pi * frequencies
    flow = _frequency_response(leaky, "flow", frequencies)
    stroke = _frequency_response(leaky, "stroke", frequencies)
    force = _frequency_response(leaky, "force", frequencies)
    expected = (
        shaker.piston_area * s * stroke
        + shaker.leakage * force
        + shaker.volume / (4 * shaker.bulk_modulus * shaker.piston_area) * s * force
    )
    assert np.allclose(flow, expected, rtol=1e-8)


def test_stroke_is_moving_mass_minus_floor(model):
    frequencies = np.linspace(0.5, 30.0, 20)
    assert np.allclose(
        _frequency_response(model, "stroke", frequencies),
        _frequency_response(model, "x_sa", frequencies) - _frequency_response(model, "x3", frequencies),
        rtol=1e-10,
    )


def test_model_is_stable_and_oil_column_near_16_hz(paper_problem, model):
    assert np.max(np.linalg.eigvals(model.a).real) < 0
    assert paper_problem.shaker.oil_column_frequency == pytest.approx(16.3, abs=0.1)


def test_delay_uses_pade_and_approaches_the_exact_delay(paper_problem):
    shaker = paper_problem.shaker.with_values(delay=0.005)
    delayed = coupled_model(paper_problem.building, shaker, shaker_floor=3, pade_order=6)
    assert "Padé (6,6)" in delayed.delay_model
    frequencies = np.linspace(0.5, 15.0, 60)
    closed = h_csi(paper_problem.building, shaker, shaker_floor=3, frequencies=frequencies)
    state_space = _frequency_response(delayed, "x_sa", frequencies)
    assert np.max(np.abs(state_space - closed) / np.abs(closed)) < 1e-6
    # The Padé approximant is all-pass: |e^{-tau s}| = 1.
    a, b, c, d = pade_delay(0.01, 3)
    _, response = signal.freqresp(signal.StateSpace(a, b, c, d), w=np.linspace(1, 300, 30))
    assert np.allclose(np.abs(response), 1.0, atol=1e-10)


def test_corrected_filter_divides_by_h_csi_and_rolls_off(paper_problem):
    frequencies = np.array([1.0, 5.0, 200.0])
    csi = h_csi(paper_problem.building, paper_problem.shaker, shaker_floor=3, frequencies=frequencies)
    corrected = csi_corrected_filter(np.ones(3), csi, frequencies, lowpass_frequency=25.0)
    assert corrected[0] == pytest.approx(1.0 / csi[0], rel=1e-6)
    assert abs(corrected[2]) < 1e-3 * abs(1.0 / csi[2])
    with pytest.raises(InputError, match="lowpass_frequency"):
        csi_corrected_filter(np.ones(3), csi, frequencies, lowpass_frequency=0.0)


def test_default_lowpass_where_h_csi_falls_below_half(paper_problem):
    from lsss_opt.csi import default_lowpass_frequency

    cutoff = default_lowpass_frequency(paper_problem.building, paper_problem.shaker, shaker_floor=3)
    assert 12.0 < cutoff < 40.0  # above the ~11 Hz peak
    below, above = h_csi(
        paper_problem.building, paper_problem.shaker, shaker_floor=3, frequencies=[cutoff - 0.1, cutoff + 0.1]
    )
    assert abs(below) >= 0.5 > abs(above)


@pytest.mark.parametrize("order", [1, 2, 3, 4, 6])
@pytest.mark.parametrize("delay", [0.5e-3, 2e-3, 0.03])
def test_pade_delay_is_scipys_tf2ss_bit_for_bit(order, delay):
    """The Padé state space without scipy.signal: the same matrices as tf2ss of the same polynomials."""
    import math

    c = [
        math.factorial(2 * order - k) * math.factorial(order)
        / (math.factorial(2 * order) * math.factorial(k) * math.factorial(order - k))
        for k in range(order + 1)
    ]  # fmt: skip
    numerator = [(-1) ** k * c[k] * delay**k for k in range(order + 1)][::-1]
    denominator = [c[k] * delay**k for k in range(order + 1)][::-1]
    for ours, theirs in zip(pade_delay(delay, order), signal.tf2ss(numerator, denominator), strict=True):
        assert ours.shape == theirs.shape and np.array_equal(ours, theirs)
    # and it is the delay: the phase at 10 Hz is -omega tau to the Padé's accuracy
    a, b, cc, d = pade_delay(delay, order)
    omega = 2 * np.pi * 10.0
    response = (cc @ np.linalg.solve(1j * omega * np.eye(order) - a, b) + d)[0, 0]
    assert abs(response) == pytest.approx(1.0, rel=1e-12)
    if omega * delay < 1.0:
        assert np.angle(response) == pytest.approx(-omega * delay, abs=1e-3)
