"""How far a played peak may lie from an iteration's prediction (:mod:`.iterate`),
estimated from the run itself.

The next run is predicted as :math:`\\hat y(u) = y_{mod}(u) + e`, with
:math:`e = (y_{meas} - y_{mod}(u_{old} s)) / s` the run's model error carried
to full scale. The played run is
:math:`y(u) = y_{mod}(u) + e_{true} + (G - G_{mod})(u - u_{old})`, so per limited output

.. math::

    y - \\hat y = (G - G_{mod})\\,\\delta u - n / s

with :math:`n` the run's sensor noise at the samples and :math:`\\delta u = u - u_{old}`.
The run measured :math:`(G - G_{mod})` where the command it played had content: its
error's transfer from the command,

.. math::

    \\hat H(\\omega) = \\frac{\\overline{E U^*}}{\\overline{|U|^2} + \\lambda \\max \\overline{|U|^2}}

(the spectra of the zero-padded error and command, each averaged over
:data:`SMOOTHING_BINS` neighbouring bins; :math:`\\lambda` = :data:`REGULARIZATION`).
A gain and a lag fitted to the run's error (a valve delay or an oil stiffness the
fitted model lacks) missed the change's error on the paper's plant by a factor of
7 (flow: 0.006 of capacity estimated, 0.041 played): the change has its content
where the first command had little, and the error is far from a gain there. The bound
on a played peak is

.. math::

    E_\\ell = \\max_k |\\mathcal F^{-1}[\\hat H_\\ell\\, \\Delta U]| + \\frac{k_n \\sigma_\\ell}{s}
    (+ \\text{the flow estimate's model part})

with :math:`\\Delta U` the change's spectrum (the command held in the post-roll),
:math:`\\sigma_\\ell` the channel's quiet-recording noise and :math:`k_n` =
:data:`PREDICTION_NOISE`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline

from ...model import LIMIT_OUTPUTS, DesignModel
from ._playback import RECORDED_FACTOR, fine_outputs
from ._run import ESTIMATED_FLOW_TOLERANCE

__all__ = [
    "PREDICTION_NOISE",
    "REGULARIZATION",
    "SMOOTHING_BINS",
    "ChangeError",
    "change_error",
    "fine_run_error",
    "peak_errors",
]

#: Bins the spectra are averaged over (a Daniell window) [-]: the error's transfer is
#: estimated from one record, and a single bin's ratio is as noisy as the bin.
SMOOTHING_BINS = 9
#: :math:`\lambda` [-]: only where the command had no power at all (under this share
#: of its largest) is the estimate set to fade: the loop's resonance with a valve
#: delay (75 Hz on the paper's plant) is excited by a command's 1e-8 of its power
#: there, and 1e-4 hid it (the run's own flow error reproduced to 14 %, 97 % with this).
REGULARIZATION = 1e-12
#: :math:`k_n` [-]: sensor-noise standard deviations between a played peak and its
#: prediction. The prediction carries the run's noise at the samples where the new
#: command sits on its limit (a few, not the whole record a run's peak is taken
#: over, for which the run's guard allows NOISE_ALLOWANCE): 3 sigma is exceeded at
#: one sample with probability 0.13 %.
PREDICTION_NOISE = 3.0


@dataclass(frozen=True)
class ChangeError:
    """The run's estimate of the model error of a change, per limited output.

    Attributes
    ----------
    transfer : dict
        :math:`\\hat H_\\ell` at the rfft bins of a record ``length`` samples long
        [output's SI unit per m of command].
    length : int
        Samples of the zero-padded records (at least twice the command's, so that
        the products are linear convolutions).
    noise : dict
        :math:`k_n \\sigma / s` at full scale [SI], plus the flow estimate's model
        part when the flow is estimated.
    relative : dict
        The run's own error on its command as the estimate reproduces it, RMS over the error's RMS [-].
    """

    transfer: dict[str, NDArray[np.complex128]]
    length: int
    noise: dict[str, float]
    relative: dict[str, float]

    def to_dict(self) -> dict[str, dict[str, float]]:
        return {name: {"noise": self.noise[name], "reproduced": self.relative[name]} for name in self.noise}


def _smooth(values: NDArray[np.complex128]) -> NDArray[np.complex128]:
    kernel = np.ones(SMOOTHING_BINS) / SMOOTHING_BINS
    return np.convolve(values, kernel, mode="same")


def fine_run_error(
    recording: Any,
    mapping: Mapping[str, str],
    model: DesignModel,
    played: NDArray[np.float64],
    coarse: dict[str, NDArray[np.float64]],
    *,
    delay: float,
    run_scale: float,
    time_step: float,
) -> dict[str, NDArray[np.float64]]:
    """The run's model error of each limited output at full scale on the grid
    :data:`RECORDED_FACTOR` times finer than the samples [SI]: each recorded
    channel as recorded (a cubic spline through its samples, unfiltered) minus the
    model's playback there. The loop's own resonance with a valve delay the model
    lacks (75 Hz on the paper's plant with 3 ms) is above the design step's Nyquist
    frequency: at the samples it aliases, between them it is the peak. An
    estimated flow (``coarse``, at the samples) is interpolated linearly."""
    fine_step = time_step / RECORDED_FACTOR
    n_fine = (played.size - 1) * RECORDED_FACTOR + 1
    times = delay + np.arange(n_fine) * fine_step
    names = tuple(name for name in LIMIT_OUTPUTS if name in mapping)
    model_values = fine_outputs(model, played, time_step, names)
    out = {}
    for index, name in enumerate(names):
        recorded = CubicSpline(recording.time, recording.channel(mapping[name]))(times)
        out[name] = (recorded - model_values[:, index]) / run_scale
    coarse_times = np.arange(played.size) * time_step
    for name in LIMIT_OUTPUTS:
        if name not in out:
            out[name] = np.interp(np.arange(n_fine) * fine_step, coarse_times, coarse[name])
    return out


def _fine(values: NDArray[np.float64], post_steps: int) -> NDArray[np.float64]:
    """A command's samples held over the post-roll, linearly interpolated on the fine grid."""
    held = np.concatenate([values, np.full(post_steps, values[-1])])
    steps = np.arange(held.size)
    return np.interp(np.arange((held.size - 1) * RECORDED_FACTOR + 1) / RECORDED_FACTOR, steps, held)


def change_error(
    error: dict[str, NDArray[np.float64]],
    command: NDArray[np.float64],
    noise: dict[str, float],
    *,
    post_steps: int,
    run_scale: float,
    estimated_flow: bool,
    flow_capacity: float,
) -> ChangeError:
    """:math:`\\hat H_\\ell` and the noise term of each limited output.

    Parameters
    ----------
    error
        The run's model error at full scale, per limited output, on the fine
        grid (:func:`fine_run_error`) [SI] (unfiltered: the sensor noise is in it).
    command
        The command the run played, at full scale (the file's samples) [m].
    noise
        Each measured channel's quiet-recording noise, at the run's level [SI];
        for an estimated flow, the estimate's.
    post_steps
        Post-roll samples the command is held over (the verification's).
    run_scale
        The run's level :math:`s` [-].
    estimated_flow
        Whether the flow is estimated (its model part, :data:`ESTIMATED_FLOW_TOLERANCE`
        of ``flow_capacity``, is added to its noise term).
    flow_capacity
        [m^3/s].
    """
    fine = _fine(command, post_steps)
    length = int(2 ** np.ceil(np.log2(2 * fine.size)))
    spectrum = np.fft.rfft(fine, length)
    power = _smooth(np.abs(spectrum) ** 2 + 0j).real
    floor = REGULARIZATION * float(np.max(power))
    transfer, relative, noise_term = {}, {}, {}
    for name in LIMIT_OUTPUTS:
        cross = _smooth(np.fft.rfft(error[name], length) * np.conj(spectrum))
        raw = cross / (power + floor)
        # Shrunk where the estimate is mostly the noise's: one bin of white noise of
        # variance sigma^2 over n samples has power n sigma^2, and the Daniell average
        # divides its share of the estimate's variance by the bins averaged.
        sigma = noise.get(name, 0.0) / run_scale
        variance = error[name].size * sigma**2 / (SMOOTHING_BINS * (power + floor))
        transfer[name] = raw * np.abs(raw) ** 2 / (np.abs(raw) ** 2 + variance)
        reproduced = np.fft.irfft(transfer[name] * spectrum, length)[: error[name].size]
        scale = float(np.sqrt(np.mean(error[name] ** 2)))
        relative[name] = float(np.sqrt(np.mean(reproduced**2))) / scale if scale > 0 else 0.0
        noise_term[name] = PREDICTION_NOISE * noise.get(name, 0.0) / run_scale
    if estimated_flow:
        noise_term["flow"] += ESTIMATED_FLOW_TOLERANCE * flow_capacity
    return ChangeError(transfer, length, noise_term, relative)


def peak_errors(
    command: NDArray[np.float64], previous: NDArray[np.float64], estimate: ChangeError, *, post_steps: int
) -> dict[str, float]:
    """:math:`E_\\ell` [SI] of a command's predicted peaks.

    The prediction carries the run's error at the samples, linearly between them
    and zero after the last (as :func:`~.verify.verify_command` takes it); the played
    run has, on the fine grid, :math:`\\hat H` applied to the new command. Their
    difference, with the old command's error estimated alike,

    .. math::

        r = \\mathcal F^{-1}[\\hat H U_{new}] - I\\{\\mathcal F^{-1}[\\hat H U_{old}](t_k)\\}

    (:math:`I` the linear interpolation between the samples), holds the change's
    error and the run's own error between the samples (the loop's resonance with a
    valve delay): :math:`E_\\ell = \\max_t |r_\\ell| + k_n \\sigma_\\ell / s`.
    The peak of :math:`\\hat y + r` over that of :math:`\\hat y` (the estimate where the
    peak is) was tried: on the paper's plant after a 50 % trial it said +0.020 of the
    flow capacity where the played peak was +0.044 over the prediction; :math:`\\max |r|`
    (+0.091) held.
    """
    new, old = _fine(command, post_steps), _fine(previous, post_steps)
    new_spectrum, old_spectrum = np.fft.rfft(new, estimate.length), np.fft.rfft(old, estimate.length)
    fine_time = np.arange(new.size) / RECORDED_FACTOR
    sample_time = np.arange(command.size)
    out = {}
    for name in LIMIT_OUTPUTS:
        played = np.fft.irfft(estimate.transfer[name] * new_spectrum, estimate.length)[: new.size]
        carried = np.fft.irfft(estimate.transfer[name] * old_spectrum, estimate.length)[: new.size]
        at_samples = np.interp(fine_time, sample_time, carried[::RECORDED_FACTOR][: command.size], right=0.0)
        out[name] = float(np.max(np.abs(played - at_samples))) + estimate.noise[name]
    return out
