"""Independent verification of a command before it is returned.

The command samples are played the way the controller plays them, linearly
interpolated, through the continuous coupled shaker-building model
(:func:`lsss_opt.csi.coupled_model`), integrated by :func:`scipy.signal.lsim`
on a grid ``fine_factor`` times finer than the design step and continued for a
post-roll after the command ends (holding it at its last value). Peaks of
stroke, force and flow are recomputed there. None of this shares code with the
QP builder or its discretisation.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.signal as signal
from numpy.typing import ArrayLike, NDArray

from ..building import Building
from ..csi import coupled_model
from ..errors import InputError
from ..shaker import Shaker

__all__ = ["LIMIT_KEYS", "Verification", "verify_command"]

#: Output name in the coupled model -> key in reports.
LIMIT_KEYS = {"stroke": "stroke_m", "force": "force_n", "flow": "flow_m3_s"}

#: Relative tolerance of the peak-within-limit check.
PEAK_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Verification:
    """What the coupled model does with a command.

    Attributes
    ----------
    limits : dict
        Capacities ``stroke_m`` [m], ``force_n`` [N], ``flow_m3_s`` [m^3/s].
    peaks : dict
        Largest magnitude of each on the fine grid, same keys and units.
    peak_times : dict
        When each peak occurs [s].
    utilization : dict
        peak / limit [-].
    within_limits : bool
        Every peak <= limit (1 + 1e-6).
    fine_time_step : float
        Verification grid step [s].
    time : ndarray
        Design sample times [s] (N+1,).
    displacement, acceleration : ndarray
        Floor responses relative to the base at the design samples (N+1, n)
        [m], [m/s^2].
    shaker_displacement, stroke, force, flow : ndarray
        :math:`x_{sa}` [m], :math:`x_s` [m], F [N], Q [m^3/s] at the design samples (N+1,).
    residual_motion : dict
        Largest |stroke| [m] and |moving-mass velocity| [m/s] over the post-roll's
        last second: how far from rest the shaker is once the command has ended.
    """

    limits: dict[str, float]
    peaks: dict[str, float]
    peak_times: dict[str, float]
    utilization: dict[str, float]
    within_limits: bool
    fine_time_step: float
    time: NDArray[np.float64]
    displacement: NDArray[np.float64]
    acceleration: NDArray[np.float64]
    shaker_displacement: NDArray[np.float64]
    stroke: NDArray[np.float64]
    force: NDArray[np.float64]
    flow: NDArray[np.float64]
    residual_motion: dict[str, float]


def verify_command(
    building: Building,
    shaker: Shaker,
    command: ArrayLike,
    time_step: float,
    *,
    shaker_floor: int,
    fine_factor: int = 4,
    post_roll: float = 2.0,
    pade_order: int = 4,
    offsets: Mapping[str, ArrayLike] | None = None,
) -> Verification:
    """Play a displacement command through the continuous coupled model.

    Parameters
    ----------
    building, shaker
        The plant.
    command
        Command samples :math:`x_c(k \\Delta t)`, k = 0..N [m].
    time_step
        :math:`\\Delta t` [s].
    shaker_floor
        Floor the shaker stands on, 1-based.
    fine_factor
        Grid points a design step (>= 4).
    post_roll
        Simulated time after the last sample, command held [s].
    pade_order
        Padé order for a servovalve delay.
    offsets
        Optional ``stroke``, ``force``, ``flow`` offsets at the command samples
        (N+1,) [m, N, m^3/s], added to the model's outputs before the peaks are
        taken (linearly interpolated between samples, zero in the post-roll),
        and included in the returned traces: a measured run's model error, so
        the peaks are those predicted for the plant (iterating on trial runs).
    """
    samples = np.asarray(command, dtype=float)
    if samples.ndim != 1 or samples.size < 2 or not np.all(np.isfinite(samples)):
        raise InputError("command", "expected at least two finite command samples [m]")
    if isinstance(fine_factor, bool) or not isinstance(fine_factor, int) or fine_factor < 4:
        raise InputError("design.fine_factor", f"got {fine_factor!r}; expected a whole number >= 4")
    model = coupled_model(building, shaker, shaker_floor=shaker_floor, pade_order=pade_order)
    n_samples = samples.size
    post_steps = int(np.ceil(post_roll / time_step))
    fine_step = time_step / fine_factor
    n_fine = (n_samples - 1 + post_steps) * fine_factor + 1
    fine_time = np.arange(n_fine) * fine_step
    sample_time = np.arange(n_samples) * time_step
    fine_command = np.interp(fine_time, sample_time, samples)  # holds the last value after the end
    _, outputs, _ = signal.lsim(model.state_space(), fine_command, fine_time, interp=True)
    outputs = np.atleast_2d(outputs)
    limits = {"stroke_m": shaker.stroke, "force_n": shaker.force, "flow_m3_s": shaker.flow}
    peaks: dict[str, float] = {}
    peak_times: dict[str, float] = {}
    added = _fine_offsets(offsets, sample_time, fine_time)
    for name in added:
        outputs[:, model.output(name)] += added[name]
    for name, key in LIMIT_KEYS.items():
        trace = np.abs(outputs[:, model.output(name)])
        index = int(np.argmax(trace))
        peaks[key] = float(trace[index])
        peak_times[key] = float(fine_time[index])
    utilization = {key: peaks[key] / limits[key] for key in limits}
    within = all(peaks[key] <= limits[key] * (1 + PEAK_TOLERANCE) for key in limits)
    at_samples = outputs[: (n_samples - 1) * fine_factor + 1 : fine_factor]
    n = building.n_floors
    last_second = fine_time >= fine_time[-1] - 1.0
    residual = {
        "stroke_m": float(np.max(np.abs(outputs[last_second, model.output("stroke")]))),
        "velocity_m_s": float(np.max(np.abs(outputs[last_second, model.output("v_sa")]))),
    }
    return Verification(
        limits=limits,
        peaks=peaks,
        peak_times=peak_times,
        utilization=utilization,
        within_limits=bool(within),
        fine_time_step=fine_step,
        time=sample_time,
        displacement=at_samples[:, [model.output(f"x{i + 1}") for i in range(n)]],
        acceleration=at_samples[:, [model.output(f"a{i + 1}") for i in range(n)]],
        shaker_displacement=at_samples[:, model.output("x_sa")],
        stroke=at_samples[:, model.output("stroke")],
        force=at_samples[:, model.output("force")],
        flow=at_samples[:, model.output("flow")],
        residual_motion=residual,
    )


def _fine_offsets(
    offsets: Mapping[str, ArrayLike] | None, sample_time: NDArray[np.float64], fine_time: NDArray[np.float64]
) -> dict[str, NDArray[np.float64]]:
    if not offsets:
        return {}
    added = {}
    for name, values in offsets.items():
        samples = np.asarray(values, dtype=float)
        if name not in LIMIT_KEYS:
            raise InputError(f"offsets.{name}", f"unknown output; expected one of {', '.join(LIMIT_KEYS)}")
        if samples.shape != sample_time.shape or not np.all(np.isfinite(samples)):
            raise InputError(f"offsets.{name}", f"got shape {samples.shape}; expected {sample_time.size} finite values")
        added[name] = np.interp(fine_time, sample_time, samples, right=0.0)
    return added
