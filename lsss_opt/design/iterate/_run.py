"""A measured run read and guarded before an iteration learns from it (:mod:`.iterate`).

Every recorded channel that measures a limited quantity is read: the stroke and
force channels the caller names (``stroke`` and ``force`` by default), and the
flow channel named ``flow`` when the recording has one (the flow is estimated
from the stroke and force, Eq. 33, only when it has none). A run whose peak, as
recorded, exceeds a capacity by more than its stated allowance is refused; the
allowance is never wider than the design margin it protects, and where the
reading's own uncertainty is wider than that margin the result says so.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError
from ...limits import SHAKER_KINDS, building_traces, capacities, limit_key, limit_word
from ...model import LIMIT_OUTPUTS
from ...problem import Problem
from ..verify import LIMIT_KEYS
from ._measured import MeasuredRun, channel_map, quiet_flow_noise, quiet_noise, window_peaks

__all__ = [
    "ESTIMATED_FLOW_TOLERANCE",
    "NOISE_ALLOWANCE",
    "RUN_TOLERANCE",
    "RunCheck",
    "building_overload",
    "check_run",
    "read_channels",
]

#: Sensor-noise standard deviations (from the quiet recording before the
#: command starts) a measured peak may exceed a capacity by before the run
#: counts as over it: with the stroke on its limit for hundreds of samples,
#: noise alone reaches 3-4 standard deviations there. Capped at the margin.
NOISE_ALLOWANCE = 4.5
#: The estimated flow's model part of its uncertainty, a fraction of the flow
#: capacity [-]: the estimate uses the model's oil stiffness, and on the paper's
#: example with the bulk modulus 25 % low its peak read 2.4 % above the true one.
ESTIMATED_FLOW_TOLERANCE = 0.03
#: A run counts as over a limit when a measured peak exceeds the capacity by this fraction.
RUN_TOLERANCE = 1e-3
#: The flow channel read when the caller names none and the recording has it.
DEFAULT_FLOW_CHANNEL = "flow"


def read_channels(
    recording: Any,
    floors: Sequence[str] | Mapping[int, str],
    n_floors: int,
    *,
    stroke: str,
    force: str,
    flow: str | None,
    command_channel: str | None,
    duration: float,
) -> dict[str, str]:
    """:func:`._measured.channel_map` with the flow channel by default: ``flow``
    when the recording has a flow channel of that name and the caller named none
    (a named channel that is missing is an error, a missing default is estimated);
    the command channel checked; a recording shorter than the command's ``duration``
    [s] refused."""
    if flow is None and DEFAULT_FLOW_CHANNEL in recording.channels and recording.kind(DEFAULT_FLOW_CHANNEL) == "flow":
        if command_channel != DEFAULT_FLOW_CHANNEL:
            flow = DEFAULT_FLOW_CHANNEL
    mapping = channel_map(recording, floors, n_floors, stroke=stroke, force=force, flow=flow)
    if command_channel is not None:
        recording.index(command_channel)  # names the file and the channels it has when missing
        if command_channel in mapping.values():
            raise InputError(f"channel {command_channel!r}", "given as the command channel and as a measured quantity")
        if recording.kind(command_channel) != "displacement":
            raise InputError(
                f"channel {command_channel!r}",
                f"is a {recording.kind(command_channel)} channel (the command asked for);"
                " expected a displacement channel",
            )
    if recording.n_samples * recording.time_step < duration:
        raise InputError(
            "measured",
            f"the recording lasts {recording.n_samples * recording.time_step:.3f} s, the command"
            f" {duration:.3f} s; expected a recording that covers the whole command",
        )
    return mapping


@dataclass(frozen=True)
class RunCheck:
    """What the run's peaks say against the capacities.

    Attributes
    ----------
    peaks : dict
        ``stroke_m`` [m], ``force_n`` [N], ``flow_m3_s`` [m^3/s]: the run's
        peaks at its own level (measured channels as recorded, unfiltered;
        the estimated flow on the design grid).
    allowance : dict
        How far above its capacity a peak may read before the run counts as
        over it [SI]: :data:`NOISE_ALLOWANCE` sensor-noise sigmas for a
        measured channel, plus :data:`ESTIMATED_FLOW_TOLERANCE` of the
        capacity for the estimated flow; at most ``margin`` times the capacity.
    uncertainty : dict
        The allowance before that cap [SI].
    capped : dict
        Whether the reading's uncertainty exceeded the margin (the allowance then is the margin).
    sources : dict
        Where each peak came from (``channel 'flow'`` or the estimate).
    over : tuple of str
        Keys over capacity + allowance.
    notes : tuple of str
        One line each: an uncertainty wider than the margin, a peak over its
        capacity but within its allowance.
    building_overload : str or None
        Why the run exceeded a building-side limit (:func:`building_overload`), or None.
    """

    peaks: dict[str, float]
    allowance: dict[str, float]
    uncertainty: dict[str, float]
    capped: dict[str, bool]
    sources: dict[str, str]
    over: tuple[str, ...]
    notes: tuple[str, ...]
    building_overload: str | None = None

    @property
    def refused(self) -> bool:
        """Whether the run exceeded a capacity or a building-side limit."""
        return bool(self.over or self.building_overload)

    def refusal(self, limits: Mapping[str, float]) -> str:
        """The one-line reason a run over a capacity is refused."""
        from ..._html import limit_text, limit_unit  # the design report's units: mm... kN, l/min

        details = ", ".join(
            f"{limit_word(key, long=True)} ({self.sources[key]}) {limit_text(key, self.peaks[key])}{limit_unit(key)}"
            f" > {limit_text(key, limits[key])}{limit_unit(key)}"
            f" ({self.peaks[key] / limits[key]:.3f} of capacity; allowance {self.allowance[key] / limits[key]:.1%})"
            for key in self.over
        )
        if not self.over:
            return str(self.building_overload)
        return f"the measured run exceeded a limit: {details}; no update is made from it; play a lower level"

    def to_dict(self, limits: Mapping[str, float]) -> dict[str, Any]:
        """JSON-ready summary (fractions of the capacities beside the SI values)."""
        return {
            key: {
                "source": self.sources[key],
                "peak": self.peaks[key],
                "peak_fraction": self.peaks[key] / limits[key],
                "allowance": self.allowance[key],
                "allowance_fraction": self.allowance[key] / limits[key],
                "uncertainty_fraction": self.uncertainty[key] / limits[key],
                "uncertainty_exceeds_margin": self.capped[key],
            }
            for key in self.peaks
        } | {"notes": list(self.notes)}


def check_run(
    problem: Problem,
    recording: Any,
    mapping: Mapping[str, str],
    run: MeasuredRun,
    delay: float,
) -> RunCheck:
    """The run's peaks against the shaker's capacities with the stated allowances."""
    dt = problem.design.time_step
    n_steps = problem.ground_motion.n_samples - 1
    shaker = problem.shaker
    margin = problem.design.margin
    limits = {kind.key: getattr(shaker, kind.source) for kind in SHAKER_KINDS}
    limited = {name: mapping[name] for name in LIMIT_OUTPUTS if name in mapping}
    raw = window_peaks(recording, limited, delay, n_steps * dt)
    noise = quiet_noise(recording, limited, delay, dt, filtered=False)
    peaks, uncertainty, sources = {}, {}, {}
    for name in LIMIT_OUTPUTS:
        key = LIMIT_KEYS[name]
        if name in limited:
            peaks[key] = raw[name]
            uncertainty[key] = NOISE_ALLOWANCE * noise[name]
            sources[key] = f"channel {limited[name]!r}"
        else:  # the flow, estimated
            peaks[key] = float(np.max(np.abs(run.flow)))
            flow_noise = quiet_flow_noise(recording, mapping, delay, shaker)
            uncertainty[key] = NOISE_ALLOWANCE * flow_noise + ESTIMATED_FLOW_TOLERANCE * limits[key]
            sources[key] = "estimated from the stroke and force (Eq. 33)"
    allowance = {key: min(value, margin * limits[key]) for key, value in uncertainty.items()}
    capped = {key: bool(uncertainty[key] > margin * limits[key]) for key in uncertainty}
    notes = []
    for key in peaks:
        if capped[key]:
            notes.append(
                f"{limit_word(key, long=True)} ({sources[key]}): its uncertainty, {uncertainty[key] / limits[key]:.1%}"
                " of capacity"
                f" ({_uncertainty_parts(sources[key])}), is wider than the {margin:.1%} margin it protects:"
                f" the guard allows only the margin, so a run within capacity may read as over it"
                + ("; record the flow to tell" if "estimated" in sources[key] else "")
            )
    over = tuple(key for key in peaks if peaks[key] > limits[key] * (1 + RUN_TOLERANCE) + allowance[key])
    for key in peaks:
        if key not in over and peaks[key] > limits[key] * (1 + RUN_TOLERANCE):
            notes.append(
                f"{limit_word(key, long=True)} ({sources[key]}) peaked at {peaks[key] / limits[key]:.3f} of capacity,"
                " over it by less than"
                f" its allowance ({allowance[key] / limits[key]:.1%}): read as sensor noise"
            )
    floors = run.floors
    building = None
    if problem.limits.any and sorted(floors) == list(range(1, problem.building.n_floors + 1)):
        building = building_overload(problem, None, np.column_stack([floors[i] for i in sorted(floors)]))
    return RunCheck(peaks, allowance, uncertainty, capped, sources, over, tuple(notes), building)


def building_overload(
    problem: Problem, displacement: NDArray[np.float64] | None, acceleration: NDArray[np.float64]
) -> str | None:
    """The one-line reason a run over a building-side limit (:mod:`lsss_opt.limits`) is refused, or None.

    ``displacement`` and ``acceleration`` are the run's floor displacements [m] and absolute floor
    accelerations [m/s^2], (T, n) a column a floor; without displacements (a measured run records
    accelerations) the story drift ratios are not checked here.
    """
    n = problem.building.n_floors
    settings = problem.limits
    if displacement is None:
        settings = replace(settings, story_drift_ratio=None)
    traces = building_traces(
        np.zeros_like(acceleration) if displacement is None else displacement, acceleration, settings
    )
    capacity = capacities((), settings, n)
    over = []
    for name, trace in traces.items():
        peak = float(np.max(np.abs(trace)))
        if peak > capacity[name] * (1 + RUN_TOLERANCE):
            key = limit_key(name)
            over.append(
                f"{limit_word(key)} {peak:.4g} > {capacity[name]:.4g} ({peak / capacity[name]:.3f} of its limit)"
            )
    if not over:
        return None
    return f"the run exceeded a building limit: {', '.join(over)}; no update is made from it; play a lower level"


def _uncertainty_parts(source: str) -> str:
    noise = f"{NOISE_ALLOWANCE:g} sigma of the quiet recording's noise"
    if "estimated" in source:
        return f"{noise} plus {ESTIMATED_FLOW_TOLERANCE:.0%} for the model's oil stiffness"
    return noise
