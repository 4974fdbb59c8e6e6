"""Independent verification of a command before it is returned.

The command samples are played the way the controller plays them, linearly
interpolated, through the continuous coupled shaker-building model
(:func:`lsss_opt.csi.coupled_model`), integrated exactly for that input
(:func:`lsss_opt.discretize.play_foh_between`: scipy.signal.lsim's first-order hold, its own matrix
exponential at the fine step, the recursion on the samples and the fine points from the sampled
states; equal to lsim to rounding)
on a grid ``fine_factor`` times finer than the design step and continued for a
post-roll after the command ends (holding it at its last value). Peaks of
stroke, force and flow, and of the building-side limits a problem sets (each
story's drift ratio from the floor displacements, each floor's acceleration;
:mod:`lsss_opt.limits`), are recomputed there. None of this shares code with the
QP builder or its discretisation.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._signals import shaker_suffix
from ..building import Building
from ..csi import coupled_model
from ..discretize import play_foh_between
from ..errors import InputError
from ..limits import LIMIT_KEYS, SHAKER_KINDS, LimitSettings, building_traces, capacities, limit_key, oversample
from ..shaker import Shaker

__all__ = ["LIMIT_KEYS", "Verification", "held_samples", "limit_key", "verify_command"]


#: Relative tolerance of the peak-within-limit check.
PEAK_TOLERANCE = 1e-6


@dataclass(frozen=True)
class Verification:
    """What the coupled model does with a command.

    Attributes
    ----------
    limits : dict
        Capacities ``stroke_m`` [m], ``force_n`` [N], ``flow_m3_s`` [m^3/s]; with
        several shakers one set a shaker, keyed ``shaker1.stroke_m``, ...; then the
        building's where set: ``story1.drift_ratio`` [-], ``floor1.acceleration_m_s2``
        [m/s^2], ... (:mod:`lsss_opt.limits`).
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
        :math:`x_{sa}` [m], :math:`x_s` [m], F [N], Q [m^3/s] at the design samples (N+1,);
        (N+1, k) with k shakers, a column a shaker.
    residual_motion : dict
        Largest |stroke| [m] and |moving-mass velocity| [m/s] over the post-roll's
        last second: how far from rest the shaker is once the command has ended
        (``shaker1.stroke_m``, ... with several).
    traces : dict
        Every limited output at the design samples (N+1,), by report key (as ``limits``) [SI].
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
    traces: dict[str, NDArray[np.float64]] = field(default_factory=dict)


def verify_command(
    building: Building,
    shaker: Shaker | Sequence[Shaker],
    command: ArrayLike,
    time_step: float,
    *,
    shaker_floor: int | Sequence[int],
    fine_factor: int = 4,
    post_roll: float = 2.0,
    pade_order: int = 4,
    offsets: Mapping[str, ArrayLike] | None = None,
    limits: LimitSettings | None = None,
) -> Verification:
    """Play a displacement command through the continuous coupled model.

    Parameters
    ----------
    building, shaker
        The plant (a sequence of shakers for several).
    command
        Command samples :math:`x_c(k \\Delta t)`, k = 0..N [m]: (N+1,), or (N+1, k)
        for k shakers, a column a shaker.
    time_step
        :math:`\\Delta t` [s].
    shaker_floor
        Floor the shaker stands on, 1-based (one a shaker for several).
    fine_factor
        Grid points a design step (>= 4); times the largest
        :attr:`~lsss_opt.limits.LimitKind.oversample` of the limits in use.
    post_roll
        Simulated time after the last sample, command held [s].
    pade_order
        Padé order for a servovalve delay.
    offsets
        Optional ``stroke``, ``force``, ``flow`` (``stroke2``, ... with several shakers) offsets at the command samples
        (N+1,) [m, N, m^3/s], added to the model's outputs before the peaks are
        taken (linearly interpolated between samples, zero in the post-roll),
        and included in the returned traces: a measured run's model error, so
        the peaks are those predicted for the plant (iterating on trial runs).
    limits
        The building-side limits and story heights [m] (a problem's ``limits``): each
        story's drift ratio :math:`(x_i - x_{i-1}) / h_i` and each floor's absolute
        acceleration (the ground still) are checked on the fine grid too.
    """
    shakers = (shaker,) if isinstance(shaker, Shaker) else tuple(shaker)
    count = len(shakers)
    samples = np.asarray(command, dtype=float)
    columns = 1 if samples.ndim == 1 else samples.shape[-1]
    if samples.ndim not in (1, 2) or samples.shape[0] < 2 or not np.all(np.isfinite(samples)):
        raise InputError("command", "expected at least two finite command samples [m]")
    if columns != count or (count > 1 and samples.ndim != 2):
        raise InputError("command", f"got {columns} command column(s) for {count} shaker(s); expected one a shaker")
    if isinstance(fine_factor, bool) or not isinstance(fine_factor, int) or fine_factor < 4:
        raise InputError("design.fine_factor", f"got {fine_factor!r}; expected a whole number >= 4")
    model = coupled_model(building, shakers, shaker_floor=shaker_floor, pade_order=pade_order)
    fine_factor *= oversample(limits)  # a floor acceleration limit is checked on a finer grid
    n_samples = samples.shape[0]
    fine_step = time_step / fine_factor
    held = held_samples(samples, time_step, post_roll=post_roll)
    fine_time = np.arange((held.shape[0] - 1) * fine_factor + 1) * fine_step
    sample_time = np.arange(n_samples) * time_step
    outputs = play_foh_between(model.a, model.b, model.c, model.d, held, time_step, fine_factor=fine_factor)
    tags = [shaker_suffix(index, count) for index in range(count)]
    n = building.n_floors
    capacity = capacities(shakers, limits, n)
    shaker_outputs = [kind.output(index, count) for index in range(count) for kind in SHAKER_KINDS]
    added = _fine_offsets(offsets, sample_time, fine_time, shaker_outputs)
    for name in added:
        outputs[:, model.output(name)] += added[name]
    traces = {name: outputs[:, model.output(name)] for name in shaker_outputs}
    floors_x = outputs[:, [model.output(f"x{i + 1}") for i in range(n)]]
    floors_a = outputs[:, [model.output(f"a{i + 1}") for i in range(n)]]
    traces.update(building_traces(floors_x, floors_a, limits))
    peaks: dict[str, float] = {}
    peak_times: dict[str, float] = {}
    for name, values in traces.items():
        trace = np.abs(values)
        index = int(np.argmax(trace))
        peaks[limit_key(name)] = float(trace[index])
        peak_times[limit_key(name)] = float(fine_time[index])
    limit_values = {limit_key(name): value for name, value in capacity.items()}
    utilization = {key: peaks[key] / limit_values[key] for key in limit_values}
    within = all(peaks[key] <= limit_values[key] * (1 + PEAK_TOLERANCE) for key in limit_values)
    at_samples = outputs[: (n_samples - 1) * fine_factor + 1 : fine_factor]
    last_second = fine_time >= fine_time[-1] - 1.0
    residual = {}
    for tag in tags:
        prefix = f"shaker{tag}." if tag else ""
        residual[f"{prefix}stroke_m"] = float(np.max(np.abs(outputs[last_second, model.output(f"stroke{tag}")])))
        residual[f"{prefix}velocity_m_s"] = float(np.max(np.abs(outputs[last_second, model.output(f"v_sa{tag}")])))

    def trace_of(name: str) -> NDArray[np.float64]:
        rows = [model.output(name + tag) for tag in tags]
        return at_samples[:, rows[0]] if count == 1 else at_samples[:, rows]

    return Verification(
        limits=limit_values,
        peaks=peaks,
        peak_times=peak_times,
        utilization=utilization,
        within_limits=bool(within),
        fine_time_step=fine_step,
        time=sample_time,
        displacement=at_samples[:, [model.output(f"x{i + 1}") for i in range(n)]],
        acceleration=at_samples[:, [model.output(f"a{i + 1}") for i in range(n)]],
        shaker_displacement=trace_of("x_sa"),
        stroke=trace_of("stroke"),
        force=trace_of("force"),
        flow=trace_of("flow"),
        residual_motion=residual,
        traces={limit_key(name): values[::fine_factor][:n_samples] for name, values in traces.items()},
    )


def held_samples(samples: NDArray[np.float64], time_step: float, *, post_roll: float) -> NDArray[np.float64]:
    """The samples [m] followed by their last value held over the post-roll (``post_roll`` [s] rounded up to
    whole design steps ``time_step`` [s]): linear between them, the command as the controller plays it."""
    post_steps = int(np.ceil(post_roll / time_step))
    return np.concatenate([samples, np.repeat(samples[-1:], post_steps, axis=0)], axis=0)


def _fine_offsets(
    offsets: Mapping[str, ArrayLike] | None,
    sample_time: NDArray[np.float64],
    fine_time: NDArray[np.float64],
    names: list[str],
) -> dict[str, NDArray[np.float64]]:
    if not offsets:
        return {}
    added = {}
    for name, values in offsets.items():
        samples = np.asarray(values, dtype=float)
        if name not in names:
            raise InputError(f"offsets.{name}", f"unknown output; expected one of {', '.join(names)}")
        if samples.shape != sample_time.shape or not np.all(np.isfinite(samples)):
            raise InputError(f"offsets.{name}", f"got shape {samples.shape}; expected {sample_time.size} finite values")
        added[name] = np.interp(fine_time, sample_time, samples, right=0.0)
    return added
