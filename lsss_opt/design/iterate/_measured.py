"""A measured run on the design grid: alignment, resampling, integration and
the flow estimate, for iterating a command (:mod:`.iterate`).

Everything here works on a recording's channels (SI, its own rate, its own
start) and returns signals at the design samples :math:`t_k = k \\Delta t`,
k = 0..N, of the command the run played.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.signal as signal
from numpy.typing import NDArray
from scipy.interpolate import CubicSpline
from scipy.optimize import minimize_scalar

from ...errors import InputError
from ...shaker import Shaker

__all__ = [
    "MeasuredRun",
    "align_delay",
    "channel_map",
    "estimate_flow",
    "integrate_error",
    "lowpass",
    "quiet_flow_noise",
    "quiet_noise",
    "resample_channels",
    "window_peaks",
]

#: Low-pass of the channels before they are sampled at the design step, as a
#: fraction of the design step's Nyquist frequency (zero-phase Butterworth).
ANTI_ALIAS_FRACTION = 0.8
#: Order of that low-pass (applied forwards and backwards).
ANTI_ALIAS_ORDER = 4
#: Recorder time before the command's start left out of the quiet segment [s].
QUIET_GUARD = 0.02
#: Shortest quiet segment that gives a noise estimate [s].
QUIET_MINIMUM = 0.1
#: Low-pass of the stroke and force before they are differentiated for the
#: flow estimate [Hz] (zero-phase Butterworth, order 4).
FLOW_CUTOFF = 20.0


@dataclass(frozen=True)
class MeasuredRun:
    """A run's channels at the design samples.

    Attributes
    ----------
    delay : float
        Recorder time at which the command started [s] (on the recording's clock).
    delay_estimated : bool
        True if ``delay`` came from the stroke cross-correlation, False if given.
    floors : dict
        Floor number (1-based) -> absolute floor acceleration (N+1,) [m/s^2].
    stroke, force : ndarray
        (N+1,) [m], [N].
    flow : ndarray
        (N+1,) [m^3/s], measured or estimated.
    flow_source : str
        ``"measured (channel NAME)"`` or how it was estimated.
    channels : dict
        What each quantity was read from (``a1`` .. ``stroke``, ``force``, ``flow``).
    """

    delay: float
    delay_estimated: bool
    floors: dict[int, NDArray[np.float64]]
    stroke: NDArray[np.float64]
    force: NDArray[np.float64]
    flow: NDArray[np.float64]
    flow_source: str
    channels: dict[str, str]


def channel_map(
    recording: Any,
    floors: Sequence[str] | Mapping[int, str],
    n_floors: int,
    *,
    stroke: str,
    force: str,
    flow: str | None,
) -> dict[str, str]:
    """Check the channels asked for and name what each one measures.

    ``floors`` lists the floor channels bottom to roof (one a floor), or maps
    floor numbers (1-based) to channels for a subset of floors.

    Returns
    -------
    dict
        ``a<i>`` for each measured floor, ``stroke``, ``force`` and (if given)
        ``flow`` -> channel name.
    """
    if isinstance(floors, Mapping):
        pairs = list(floors.items())
    else:
        names = list(floors)
        if len(names) != n_floors:
            raise InputError(
                "floors",
                f"got {len(names)} channels for {n_floors} floors; list one a floor bottom to roof,"
                " or give floor numbers (e.g. 1=a1,3=a3) for a subset",
            )
        pairs = list(enumerate(names, start=1))
    if not pairs:
        raise InputError("floors", "no floor channel given; expected at least one floor acceleration")
    mapping: dict[str, str] = {}
    for floor, name in pairs:
        if isinstance(floor, bool) or not isinstance(floor, int) or not 1 <= floor <= n_floors:
            raise InputError("floors", f"floor {floor!r} for channel {name!r}; expected a floor 1..{n_floors}")
        if f"a{floor}" in mapping:
            raise InputError("floors", f"floor {floor} given twice; expected one channel a floor")
        mapping[f"a{floor}"] = name
    mapping["stroke"] = stroke
    mapping["force"] = force
    if flow is not None:
        mapping["flow"] = flow
    expected = {"stroke": "displacement", "force": "force", "flow": "flow"}
    seen: dict[str, str] = {}
    for quantity, name in mapping.items():
        if name in seen:
            raise InputError(
                f"channel {name!r}", f"given for both {seen[name]} and {quantity}; expected one channel each"
            )
        seen[name] = quantity
        recording.index(name)  # names the file and the channels it has when missing
        kind = recording.kind(name)
        wanted = expected.get(quantity, "acceleration")
        if kind != wanted:
            raise InputError(
                f"channel {name!r}", f"is a {kind} channel ({quantity} asked for); expected a {wanted} channel"
            )
    return mapping


def lowpass(values: NDArray[np.float64], time_step: float, cutoff: float, order: int) -> NDArray[np.float64]:
    """Zero-phase Butterworth low-pass (forwards and backwards); none at or above 0.95 x Nyquist."""
    nyquist = 0.5 / time_step
    if cutoff >= 0.95 * nyquist:
        return np.asarray(values, dtype=float)
    return signal.sosfiltfilt(_butterworth(order, cutoff / nyquist, "lowpass"), values, axis=0)


def _butterworth(order: int, normalized: float, kind: str) -> NDArray[np.float64]:
    """``signal.butter``'s sections, designed once: the plant fit filters every playback alike (the design was
    a quarter of a playback's cost). A copy, which the filter may write to."""
    return _butterworth_design(order, normalized, kind).copy()


@functools.lru_cache(maxsize=64)
def _butterworth_design(order: int, normalized: float, kind: str) -> NDArray[np.float64]:
    sos = signal.butter(order, normalized, btype=kind, output="sos")
    sos.flags.writeable = False
    return sos


def align_delay(recording: Any, stroke_channel: str, predicted_stroke: NDArray[np.float64], time_step: float) -> float:
    """The recorder time at which the command started [s].

    The measured stroke (low-passed like every channel) is cross-correlated
    with the predicted stroke at every whole recorder sample (FFT); the lag of
    the largest correlation is then refined to a fraction of a sample by
    minimising :math:`\\sum_k (s_{meas}(d + k \\Delta t) - s_{pred}(k))^2` over
    d within one recorder sample of it (cubic-spline interpolation).
    """
    h = recording.time_step
    measured = lowpass(recording.channel(stroke_channel), h, ANTI_ALIAS_FRACTION * 0.5 / max(time_step, h), 4)
    n_steps = predicted_stroke.size - 1
    duration = n_steps * time_step
    grid = np.arange(int(np.floor(duration / h)) + 1) * h
    predicted = np.interp(grid, np.arange(n_steps + 1) * time_step, predicted_stroke)
    if measured.size < predicted.size:
        raise InputError(
            "measured",
            f"the recording lasts {recording.n_samples * h:.3f} s, the command {duration:.3f} s;"
            " expected a recording that covers the whole command",
        )
    correlation = signal.correlate(measured, predicted, mode="valid", method="fft")
    lag = int(np.argmax(correlation))
    spline = CubicSpline(recording.time, measured)
    times = np.arange(n_steps + 1) * time_step
    start = recording.start_time

    def misfit(delay: float) -> float:
        return float(np.sum((spline(delay + times) - predicted_stroke) ** 2))

    first, last = start, start + (recording.n_samples - 1) * h - duration
    centre = start + lag * h
    low, high = max(first, centre - h), min(last, centre + h)
    if high <= low:
        return float(centre)
    return float(minimize_scalar(misfit, bounds=(low, high), method="bounded", options={"xatol": 1e-6 * h}).x)


def check_covers(
    recording: Any, delay: float, n_steps: int, time_step: float, field: str = "measured"
) -> tuple[float, float]:
    """The recording's first and last times [s]; an :class:`InputError` naming ``field`` unless the
    command, started at ``delay`` [s] and ``n_steps`` steps of ``time_step`` [s] long, lies within them."""
    first = recording.start_time
    last = first + (recording.n_samples - 1) * recording.time_step
    end = delay + n_steps * time_step
    tolerance = 1e-9 * max(1.0, abs(end))
    if delay < first - tolerance or end > last + tolerance:
        raise InputError(
            field,
            f"the recording covers {first:.3f}..{last:.3f} s; the command, starting at {delay:.3f} s, needs"
            f" {delay:.3f}..{end:.3f} s: expected a recording that covers the whole command",
        )
    return first, last


def resample_channels(
    recording: Any, mapping: Mapping[str, str], delay: float, n_steps: int, time_step: float, *, filtered: bool = True
) -> dict[str, NDArray[np.float64]]:
    """Each channel low-passed (zero-phase, below the design step's Nyquist;
    unless ``filtered`` is False) and sampled at :math:`d + k \\Delta t`,
    k = 0..N (cubic spline)."""
    first, last = check_covers(recording, delay, n_steps, time_step)
    times = np.clip(delay + np.arange(n_steps + 1) * time_step, first, last)
    cutoff = ANTI_ALIAS_FRACTION * 0.5 / time_step
    out = {}
    for quantity, name in mapping.items():
        values = recording.channel(name)
        if filtered:
            values = lowpass(values, recording.time_step, cutoff, ANTI_ALIAS_ORDER)
        out[quantity] = CubicSpline(recording.time, values)(times)
    return out


def _derivative(values: NDArray[np.float64], time_step: float) -> NDArray[np.float64]:
    return np.gradient(values, time_step)


def estimate_flow(
    stroke: NDArray[np.float64], force: NDArray[np.float64], shaker: Shaker, time_step: float
) -> NDArray[np.float64]:
    """Oil flow from the measured stroke and force by the actuator's flow
    continuity (Eq. 33) with the model's constants:

    .. math::

        Q = A \\dot x_s + k_{le} F + \\frac{V}{4 \\beta A} \\dot F

    the derivatives by central differences after a zero-phase low-pass at
    :data:`FLOW_CUTOFF` (differencing amplifies sensor noise).
    """
    cutoff = FLOW_CUTOFF
    smooth_stroke = lowpass(stroke, time_step, cutoff, 4)
    smooth_force = lowpass(force, time_step, cutoff, 4)
    area = shaker.piston_area
    compliance = shaker.volume / (4.0 * shaker.bulk_modulus * area)
    return (
        area * _derivative(smooth_stroke, time_step)
        + shaker.leakage * smooth_force
        + compliance * _derivative(smooth_force, time_step)
    )


def integrate_error(
    acceleration: NDArray[np.float64], time_step: float, highpass: float
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Velocity and displacement of an acceleration error signal (N+1,) [m/s^2]
    (or of several, (N+1, m), each column alike).

    Integrated in time from rest (the run starts at rest, so both start at
    zero exactly) by the trapezoidal rule, each integral then high-passed
    (zero-phase Butterworth, order 2 forwards and backwards, at ``highpass``
    [Hz]) to remove the drift that sensor noise integrates into:

    .. math::

        v = H_{hp} \\int_0^t e_a, \\qquad x = H_{hp} \\int_0^t v

    (A frequency-domain division by :math:`-\\omega^2` was tried first: it
    ignores the known start at rest and, where the record ends with the
    building still moving, put errors of 4-9 % of the target's RMS below
    1.5 Hz even without noise.)

    Returns
    -------
    tuple of ndarray
        ``(velocity [m/s], displacement [m])``.
    """
    sos = _butterworth(2, highpass / (0.5 / time_step), "highpass")

    def integral(values: NDArray[np.float64]) -> NDArray[np.float64]:
        out = np.zeros_like(values)
        out[1:] = np.cumsum(0.5 * (values[1:] + values[:-1]), axis=0) * time_step
        return out

    velocity = signal.sosfiltfilt(sos, integral(np.asarray(acceleration, dtype=float)), axis=0)
    displacement = signal.sosfiltfilt(sos, integral(velocity), axis=0)
    return velocity, displacement


def quiet_noise(
    recording: Any, mapping: Mapping[str, str], delay: float, time_step: float, *, filtered: bool = True
) -> dict[str, float]:
    """Standard deviation of each channel, low-passed as for the design grid,
    over the recording before the command starts (the shaker still at rest):
    the sensor noise the peak check allows for; 0 with less than
    :data:`QUIET_MINIMUM` seconds of it."""
    quiet = recording.time < delay - QUIET_GUARD
    if np.count_nonzero(quiet) * recording.time_step < QUIET_MINIMUM:
        return {quantity: 0.0 for quantity in mapping}
    cutoff = ANTI_ALIAS_FRACTION * 0.5 / time_step
    out = {}
    for quantity, name in mapping.items():
        values = recording.channel(name)
        if filtered:
            values = lowpass(values, recording.time_step, cutoff, ANTI_ALIAS_ORDER)
        out[quantity] = float(np.std(values[quiet]))
    return out


def quiet_flow_noise(recording: Any, mapping: Mapping[str, str], delay: float, shaker: Shaker) -> float:
    """Standard deviation of the flow estimate (:func:`estimate_flow`) over the
    quiet recording before the command starts: the sensor noise of the stroke
    and force, differentiated; 0 with less than :data:`QUIET_MINIMUM` seconds."""
    quiet = recording.time < delay - QUIET_GUARD
    if np.count_nonzero(quiet) * recording.time_step < QUIET_MINIMUM:
        return 0.0
    stroke = recording.channel(mapping["stroke"])[quiet]
    force = recording.channel(mapping["force"])[quiet]
    return float(np.std(estimate_flow(stroke, force, shaker, recording.time_step)))


def window_peaks(recording: Any, mapping: Mapping[str, str], delay: float, duration: float) -> dict[str, float]:
    """Largest magnitude of each channel as recorded, unfiltered (a peak above
    the design band is still a peak), while the command plays."""
    time = recording.time
    inside = (time >= delay - recording.time_step) & (time <= delay + duration + recording.time_step)
    return {quantity: float(np.max(np.abs(recording.channel(name)[inside]))) for quantity, name in mapping.items()}
