"""How much of the actuator force is at frequencies a servovalve plays badly."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["CONTENT_FREQUENCY", "CONTENT_WINDOW", "force_content"]

#: Frequency above which force content is reported [Hz].
CONTENT_FREQUENCY = 25.0
#: Window of the windowed figure [s].
CONTENT_WINDOW = 1.0
#: Windows whose RMS is below this fraction of the whole horizon's are left out of the
#: windowed figure: their spectrum is the numerical noise of a shaker at rest.
_QUIET_FRACTION = 0.01


def _fraction_above(samples: np.ndarray, time_step: float, frequency: float) -> float:
    spectrum = np.abs(np.fft.rfft(samples)) ** 2
    total = float(np.sum(spectrum))
    if total == 0.0:
        return 0.0
    frequencies = np.fft.rfftfreq(samples.size, time_step)
    return float(np.sqrt(np.sum(spectrum[frequencies > frequency]) / total))


def force_content(
    force: ArrayLike,
    time_step: float,
    *,
    frequency: float = CONTENT_FREQUENCY,
    window: float = CONTENT_WINDOW,
) -> dict[str, float]:
    """The force's content above a frequency, over the horizon and in windows.

    .. math::

        c = \\sqrt{\\sum_{f_j > f_c} |F_j|^2 \\Big/ \\sum_j |F_j|^2}

    the root energy fraction of the DFT above :math:`f_c` (by Parseval, the RMS
    of the force's high-passed part over its RMS). Over the whole horizon the
    force starts and ends at rest, so it is taken as it is. In each consecutive
    window from t = 0 its straight-line trend is removed first (a window's ends
    are not at rest, and the jump a periodic DFT sees there would count as
    high-frequency content); windows quieter than 1 % of the horizon's RMS are
    skipped (the numerical noise of a shaker at rest).

    Parameters
    ----------
    force
        Force samples [N] at a uniform step.
    time_step
        Their step [s].
    frequency
        :math:`f_c` [Hz].
    window
        Window length [s].

    Returns
    -------
    dict
        ``frequency_hz``, ``window_s``, ``record`` and ``worst_window`` [-],
        ``worst_window_start_s`` [s], ``peak_first_second_n`` and
        ``peak_after_first_second_n`` [N].
    """
    samples = np.asarray(force, dtype=float)
    per_window = max(4, round(window / time_step))
    total_rms = float(np.sqrt(np.mean(samples**2))) if samples.size else 0.0
    ramp = np.arange(per_window) - (per_window - 1) / 2.0
    worst, worst_start = 0.0, 0.0
    for start in range(0, samples.size - per_window + 1, per_window):
        segment = samples[start : start + per_window]
        if np.sqrt(np.mean(segment**2)) < _QUIET_FRACTION * total_rms:
            continue
        trend = segment.mean() + ramp * (ramp @ segment) / (ramp @ ramp)
        value = _fraction_above(segment - trend, time_step, frequency)
        if value > worst:
            worst, worst_start = value, start * time_step
    first = round(1.0 / time_step) + 1
    return {
        "frequency_hz": float(frequency),
        "window_s": per_window * time_step,
        "record": _fraction_above(samples, time_step, frequency) if samples.size else 0.0,
        "worst_window": worst,
        "worst_window_start_s": worst_start,
        "peak_first_second_n": float(np.max(np.abs(samples[:first]))) if samples.size else 0.0,
        "peak_after_first_second_n": float(np.max(np.abs(samples[first:]))) if samples.size > first else 0.0,
    }
