"""The scorecard's response spectra against closed forms and scipy.signal.lsim, and its shares and ratios."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal as signal

from lsss_opt.errors import InputError
from lsss_opt.scorecard import pseudo_acceleration_spectrum, score_floors


def _lsim_peak(acceleration, time_step, period, damping):
    """max |u| of u'' + 2 z w u' + w^2 u = -a by lsim on the continuous oscillator (exact for linear input)."""
    omega = 2 * np.pi / period
    system = signal.StateSpace([[0, 1], [-(omega**2), -2 * damping * omega]], [[0], [-1]], [[1, 0]], [[0]])
    time = np.arange(acceleration.size) * time_step
    _, displacement, _ = signal.lsim(system, acceleration, time, interp=True)
    return float(np.max(np.abs(displacement)))


@pytest.mark.parametrize("seed", [1, 7])
def test_spectrum_equals_lsim_on_the_continuous_oscillator(seed):
    rng = np.random.default_rng(seed)
    time_step = 0.02
    record = np.convolve(rng.standard_normal(1500), np.ones(5) / 5, mode="same")  # starts off zero on purpose
    periods = np.array([0.07, 0.3, 1.0, 2.7, 8.0])
    for damping in (0.02, 0.05):
        spectrum = pseudo_acceleration_spectrum(record, time_step, periods=periods, damping=damping)
        for period, value in zip(periods, spectrum, strict=True):
            expected = (2 * np.pi / period) ** 2 * _lsim_peak(record, time_step, period, damping)
            assert value == pytest.approx(expected, rel=1e-6), (period, damping)


def test_resonant_sine_reaches_one_over_twice_the_damping():
    # a = A sin(w t) at the oscillator's own period: steady amplitude A / (2 z w^2), S_a = A / (2 z).
    period, amplitude, damping, time_step = 0.5, 1.3, 0.05, 0.001
    time = np.arange(0, 60 * period, time_step)
    spectrum = pseudo_acceleration_spectrum(amplitude * np.sin(2 * np.pi * time / period), time_step,
                                            periods=[period], damping=damping)  # fmt: skip
    assert spectrum[0] == pytest.approx(amplitude / (2 * damping), rel=2e-3)


def test_a_stiff_oscillator_follows_the_ground():
    time_step = 0.001
    time = np.arange(0, 4, time_step)
    record = np.sin(2 * np.pi * 1.5 * time) * np.exp(-0.3 * time)
    spectrum = pseudo_acceleration_spectrum(record, time_step, periods=[0.005])
    assert spectrum[0] == pytest.approx(np.max(np.abs(record)), rel=2e-3)


def test_several_histories_at_once_equal_each_alone():
    rng = np.random.default_rng(3)
    records = rng.standard_normal((400, 3))
    together = pseudo_acceleration_spectrum(records, 0.01)
    for column in range(3):
        np.testing.assert_allclose(together[:, column], pseudo_acceleration_spectrum(records[:, column], 0.01),
                                   rtol=1e-12)  # fmt: skip


def _floors(scale_x=1.0, scale_a=1.0):
    rng = np.random.default_rng(11)
    x = np.cumsum(np.cumsum(rng.standard_normal((800, 3)), axis=0), axis=0) * 1e-6
    x -= np.linspace(0, 1, 800)[:, None] * x[-1]  # ends at rest
    a = rng.standard_normal((800, 3))
    return x, a, scale_x * x, scale_a * a


def test_score_of_a_perfect_and_a_scaled_reproduction():
    x, a, x_same, a_same = _floors()
    periods = [0.2, 0.45, 1.1]
    same = score_floors(x, a, x_same, a_same, 0.01, modal_periods=periods)
    for floor in same.floors:
        assert floor.outside_band == {0.1: 0.0, 0.2: 0.0}
        assert floor.peak_acceleration_ratio == 1.0
        assert floor.peak_drift_reproduced == floor.peak_drift_target
    _, _, x_big, a_big = _floors(1.3, 1.15)
    heights = [4.0, 3.5, 3.5]
    scaled = score_floors(x, a, x_big, a_big, 0.01, modal_periods=periods, story_heights=heights)
    assert scaled.band == (0.2, 1.1)
    for i, floor in enumerate(scaled.floors):
        assert floor.outside_band == {0.1: 1.0, 0.2: 0.0}  # every ordinate 15 % high
        assert floor.peak_acceleration_ratio == pytest.approx(1.15, rel=1e-12)
        drift = np.diff(np.hstack([np.zeros((800, 1)), x]), axis=1)[:, i]
        assert floor.peak_drift_target == pytest.approx(np.max(np.abs(drift)), rel=1e-12)
        assert floor.peak_drift_ratio_reproduced == pytest.approx(1.3 * np.max(np.abs(drift)) / heights[i])
        assert abs(floor.residual_drift_target) < 1e-12
    data = scaled.to_dict()
    assert data["floors"][2]["outside_band"] == {"0.1": 1.0, "0.2": 0.0}
    assert len(data["floors"][0]["spectrum_target_m_s2"]) == len(data["periods_s"]) == 60


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"modal_periods": []}, "modal_periods"),
        ({"modal_periods": [0.3], "story_heights": [3.0]}, "story_heights"),
        ({"modal_periods": [-1.0]}, "modal_periods"),
    ],
)
def test_bad_scorecard_input(kwargs, field):
    x, a, _, _ = _floors()
    with pytest.raises(InputError) as caught:
        score_floors(x, a, x, a, 0.01, **kwargs)
    assert caught.value.field == field
