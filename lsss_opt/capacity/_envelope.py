"""A command's demand drawn the way the shaker's performance envelope is defined.

The envelope's lines are the moving-mass acceleration amplitude a sinusoid of
frequency f may have under each limit: :math:`\\omega^2 x_{max}` (stroke),
:math:`\\omega Q_{max} / A` (flow, as piston velocity) and :math:`F_{max} / m_s`
(force). A command's demand is drawn the same way from its own peaks on the
coupled model: :math:`\\omega^2 \\max|x_s|`, :math:`\\omega \\max|Q| / A` and
:math:`\\max|F| / m_s`. Each demand line lies above the capacity line of the
same limit exactly when the command exceeds that limit (the ratio is its
utilisation, at every frequency). Where in frequency the demand lies is shown by
the peak of each third-octave band of the same three signals, converted the
same way; a narrow band of a transient holds only part of its peak (the paper's
least-squares stroke, 1.98 of the limit, has at most 0.37 of it in any one
third-octave band), so the bands show where, the lines show whether.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft
import scipy.signal as signal
from numpy.typing import ArrayLike, NDArray

from ..design import Verification
from ..shaker import Shaker

__all__ = ["EnvelopeDemand", "capacity_lines", "envelope_demand"]

#: Third-octave band centres [Hz] (base-2, through 1 kHz), between these frequencies.
BAND_RANGE = (0.04, 50.0)
#: Seconds the end value is held, then brought to zero over, before the DFT [s].
RAMP_TIME = 30.0
#: Order of each band's Butterworth band-pass (applied forward and back: zero phase).
BAND_ORDER = 2

MEASURED = (
    "Demand measured as the lines are defined: solid lines are w^2 max|stroke|, w max|Q|/A and max|F|/m_s of the"
    " command on the coupled model (above the dashed line of its colour = over that limit, by the same factor at"
    " every frequency); dots: the peak of each third-octave band of the same signals, converted the same way"
    " (where in frequency the demand lies)."
)


def capacity_lines(shaker: Shaker, frequencies: ArrayLike) -> dict[str, NDArray[np.float64]]:
    """Moving-mass acceleration amplitude [m/s^2] a sinusoid may have under each limit.

    :math:`\\omega^2 x_{max}`, :math:`\\omega Q_{max} / A_p` and :math:`F_{max} / m_s`,
    keys ``stroke_m``, ``flow_m3_s``, ``force_n``; ``envelope`` is their minimum.
    """
    omega = 2 * np.pi * np.asarray(frequencies, dtype=float)
    lines = {
        "stroke_m": omega**2 * shaker.stroke,
        "flow_m3_s": omega * shaker.flow / shaker.piston_area,
        "force_n": np.full_like(omega, shaker.force / shaker.moving_mass),
    }
    lines["envelope"] = np.minimum(np.minimum(lines["stroke_m"], lines["flow_m3_s"]), lines["force_n"])
    return lines


@dataclass(frozen=True)
class EnvelopeDemand:
    """A command's demand in the units of the performance envelope.

    Attributes
    ----------
    label : str
        Which command.
    stroke_peak : float
        :math:`\\max |x_s|` [m].
    velocity_peak : float
        :math:`\\max |Q| / A_p` [m/s], the flow as piston velocity.
    acceleration_peak : float
        :math:`\\max |F| / m_s` [m/s^2].
    utilization : dict
        Peak over capacity [-], keys ``stroke_m``, ``flow_m3_s``, ``force_n``:
        how far each demand line is above (> 1) or below its capacity line.
    band_frequencies : ndarray
        Third-octave band centres [Hz].
    band_lines : dict of ndarray
        Each band's peak converted like the lines [m/s^2]: :math:`\\omega_c^2`
        times the stroke's, :math:`\\omega_c` times the velocity's, and the
        acceleration's; same keys.
    """

    label: str
    stroke_peak: float
    velocity_peak: float
    acceleration_peak: float
    utilization: dict[str, float]
    band_frequencies: NDArray[np.float64]
    band_lines: dict[str, NDArray[np.float64]]

    def lines(self, frequencies: ArrayLike) -> dict[str, NDArray[np.float64]]:
        """The demand lines [m/s^2] at these frequencies [Hz], keyed like
        :func:`capacity_lines` (``envelope``: their minimum)."""
        omega = 2 * np.pi * np.asarray(frequencies, dtype=float)
        lines = {
            "stroke_m": omega**2 * self.stroke_peak,
            "flow_m3_s": omega * self.velocity_peak,
            "force_n": np.full_like(omega, self.acceleration_peak),
        }
        lines["envelope"] = np.minimum(np.minimum(lines["stroke_m"], lines["flow_m3_s"]), lines["force_n"])
        return lines


def _band_peaks(values: NDArray[np.float64], time_step: float, centres: NDArray[np.float64]) -> NDArray[np.float64]:
    # Zero-phase band-pass on a zero-padded DFT (|H|^2 of an analogue Butterworth): a
    # steady sinusoid at a band's centre keeps its amplitude. The signal is continued as
    # the shaker continues it, holding its last value, then brought to zero over a
    # half-cosine of RAMP_TIME: an off-centre end (the least-squares stroke ends 9 cm
    # out) cut off by zero padding would be a step, whose ringing fills every band.
    ramp = round(RAMP_TIME / time_step)
    tail = values[-1] * 0.5 * (1 + np.cos(np.pi * np.arange(1, ramp + 1) / ramp))
    extended = np.concatenate([values, np.full(ramp, values[-1]), tail])
    n_fft = scipy.fft.next_fast_len(2 * extended.size)
    spectrum = scipy.fft.rfft(extended, n_fft)
    omega = 2 * np.pi * scipy.fft.rfftfreq(n_fft, time_step)
    peaks = np.empty(centres.size)
    for index, centre in enumerate(centres):
        edges = 2 * np.pi * centre * np.array([2 ** (-1 / 6), 2 ** (1 / 6)])
        b, a = signal.butter(BAND_ORDER, edges, btype="bandpass", analog=True)
        _, response = signal.freqs(b, a, omega)
        peaks[index] = np.max(np.abs(scipy.fft.irfft(spectrum * np.abs(response) ** 2, n_fft)[: values.size]))
    return peaks


def envelope_demand(verification: Verification, shaker: Shaker, time_step: float, *, label: str) -> EnvelopeDemand:
    """The demand of a verified (played) command, for the performance envelope.

    Parameters
    ----------
    verification
        The command played through the coupled model
        (:func:`~lsss_opt.design.verify_command`); peaks from its fine grid.
    shaker
        Its capacities, piston area [m^2] and moving mass [kg].
    time_step
        Design step of the sampled signals [s] (for the bands).
    label
        Which command.
    """
    area, mass = shaker.piston_area, shaker.moving_mass
    nyquist = 0.5 / time_step
    exponents = np.arange(-60, 31)
    centres = 1000.0 * 2.0 ** (exponents / 3.0)
    centres = centres[(centres >= BAND_RANGE[0]) & (centres <= min(BAND_RANGE[1], 0.8 * nyquist))]
    omega = 2 * np.pi * centres
    bands = {
        "stroke_m": omega**2 * _band_peaks(verification.stroke, time_step, centres),
        "flow_m3_s": omega * _band_peaks(verification.flow / area, time_step, centres),
        "force_n": _band_peaks(verification.force / mass, time_step, centres),
    }
    peaks = verification.peaks
    return EnvelopeDemand(
        label=label,
        stroke_peak=peaks["stroke_m"],
        velocity_peak=peaks["flow_m3_s"] / area,
        acceleration_peak=peaks["force_n"] / mass,
        utilization={key: peaks[key] / verification.limits[key] for key in ("stroke_m", "flow_m3_s", "force_n")},
        band_frequencies=centres,
        band_lines=bands,
    )
