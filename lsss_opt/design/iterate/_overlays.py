"""What a trial run did per channel: desired against measured response, and the error's spectrum by run
(``iteration.json``'s ``error_spectra``, drawn beside the earlier runs' in ``report.html``)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._result import IterationResult

__all__ = ["BANDS_PER_OCTAVE", "band_rms", "error_spectra", "overlay_figure", "spectra_figure"]

#: Resolution of the error spectra: third-octave bands, as vibration spectra are read.
BANDS_PER_OCTAVE = 3


def band_rms(
    error: NDArray[np.float64], time_step: float, *, bands_per_octave: int = BANDS_PER_OCTAVE
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The RMS of ``error`` in each fractional-octave band (the mean removed).

    With :math:`E_k` the discrete Fourier transform of :math:`e - \\bar e` over :math:`N` samples, the
    one-sided power of bin :math:`k` is :math:`p_k = 2 |E_k|^2 / N^2` (:math:`|E_k|^2 / N^2` at the Nyquist
    frequency), so that :math:`\\sum_k p_k = \\overline{(e - \\bar e)^2}` (Parseval); a band's RMS is
    :math:`\\sqrt{\\sum_{k \\in band} p_k}`, and the bands' RMS values add in quadrature to the error's.

    Parameters
    ----------
    error
        Samples (N,) [any unit].
    time_step
        Sampling interval [s].
    bands_per_octave
        Bands an octave [-].

    Returns
    -------
    centres, rms
        Each band's geometric centre [Hz] and RMS [the error's unit]; the bands run from the record's
        frequency resolution 1 / (N dt) to the Nyquist frequency, each holding at least one bin (the first
        takes every bin below the frequency where a band grows wider than a bin).
    """
    values = np.asarray(error, dtype=float)
    n = values.size
    spectrum = np.fft.rfft(values - values.mean())
    power = 2.0 * np.abs(spectrum) ** 2 / n**2
    power[0] = 0.0
    if n % 2 == 0:
        power[-1] /= 2.0
    frequencies = np.fft.rfftfreq(n, time_step)
    resolution, nyquist = frequencies[1], 0.5 / time_step
    # Bands narrower than the bins would hold none: the first edge is where a band is wider than a bin, the
    # bins below it all go into the first band.
    start = min(resolution / (2.0 ** (1.0 / bands_per_octave) - 1.0), nyquist / 2.0)
    count = max(1, int(np.ceil(bands_per_octave * np.log2(nyquist / start) - 1e-9)))
    edges = start * 2.0 ** (np.arange(count + 1) / bands_per_octave)
    edges[0], edges[-1] = 0.5 * resolution, nyquist * (1 + 1e-9)
    which = np.searchsorted(edges, frequencies, side="right") - 1
    inside = (which >= 0) & (which < count)
    rms = np.sqrt(np.bincount(which[inside], weights=power[inside], minlength=count))
    return np.sqrt(edges[:-1] * edges[1:]), rms


def error_spectra(result: IterationResult) -> dict[str, Any]:
    """``iteration.json``'s ``error_spectra``: each measured floor's acceleration error (measured at full scale
    minus the target aimed at) as third-octave band RMS [m/s^2], and the bands' centres [Hz]."""
    floors = sorted(result.measured_acceleration)
    if not floors or result.time.size < 4:
        return {}
    step = float(result.time[1] - result.time[0])
    spectra: dict[str, Any] = {"unit": "m/s^2 RMS in third-octave bands"}
    for floor in floors:
        error = result.measured_acceleration[floor] - result.target_acceleration[:, floor - 1]
        centres, rms = band_rms(error, step)
        spectra.setdefault("frequencies_hz", [float(value) for value in centres])
        spectra[f"a{floor}"] = [float(value) for value in rms]
    return spectra


def overlay_figure(result: IterationResult, plt: Any) -> Any | None:
    """Each measured floor's absolute acceleration: the target (desired) against the run (full scale)."""
    floors = sorted(result.measured_acceleration, reverse=True)
    if not floors:
        return None
    figure, axes = plt.subplots(len(floors), 1, figsize=(10, 1.9 * len(floors) + 0.8), sharex=True, squeeze=False)
    for axis, floor in zip(axes[:, 0], floors, strict=True):
        desired = result.target_acceleration[:, floor - 1]
        axis.plot(result.time, desired, "k", lw=1.0, label=f"desired ({result.target})")
        axis.plot(result.time, result.measured_acceleration[floor], "C3", lw=0.7, label="measured (full scale)")
        axis.set_ylabel(f"a{floor} [m/s²]", fontsize=8)
        axis.grid(True, alpha=0.3)
    axes[0, 0].set_title("Roof first. Black: desired; red: measured, at full scale", fontsize=9)
    axes[-1, 0].set_xlabel("time [s]")
    return figure


def spectra_figure(current: dict[str, Any], iteration: int, history: Sequence[dict[str, Any]], plt: Any) -> Any | None:
    """Each floor's acceleration-error spectrum, one curve a run: this one and the earlier runs' (their
    ``iteration.json``), so that a run-to-run change shows band by band."""
    runs = [(row.get("iteration"), row.get("error_spectra") or {}) for row in history]
    runs.append((iteration, current))
    runs = [(number, spectra) for number, spectra in runs if spectra.get("frequencies_hz")]
    floors = sorted({key for _, spectra in runs for key in spectra if key[:1] == "a" and key[1:].isdigit()},
                    key=lambda key: -int(key[1:]))  # fmt: skip
    if not floors:
        return None
    figure, axes = plt.subplots(1, len(floors), figsize=(min(3.2 * len(floors) + 1, 12), 3.2), squeeze=False,
                                sharey=True)  # fmt: skip
    for axis, key in zip(axes[0], floors, strict=True):
        for index, (number, spectra) in enumerate(runs):
            if key in spectra:
                last = index == len(runs) - 1
                axis.loglog(spectra["frequencies_hz"], np.maximum(spectra[key], 1e-12), "o-" if last else "-",
                            ms=3, lw=1.4 if last else 0.9, color=f"C{index % 10}", label=f"run {number}")  # fmt: skip
        axis.set_title(f"floor {key[1:]}", fontsize=9)
        axis.set_xlabel("frequency [Hz]", fontsize=8)
        axis.grid(True, which="both", alpha=0.3)
    axes[0, 0].set_ylabel("error RMS, third-octave [m/s²]", fontsize=8)
    axes[0, -1].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0)
    return figure
