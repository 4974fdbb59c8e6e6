"""The steps of an iteration (:func:`.iterate.iterate_command`): the run's start,
the run against a plant model (its carried error and measured floors), the
update's QP aimed at a target, and the prediction of a command."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...model import LIMIT_OUTPUTS, DesignModel, build_design_model
from ...problem import Problem
from .._pipeline import Scaling, replay
from .._qp import DesignQP, TrackedOutputs, build_qp, build_tracked_outputs
from .._setup import post_roll_steps
from ..verify import Verification
from ._errors import measured_run, model_error, tracking_offsets
from ._measured import MeasuredRun, align_delay, lowpass, resample_channels
from ._playback import as_recorded, model_outputs
from ._target import Target

__all__ = ["Observed", "find_start", "observe", "predict", "update_qp"]


def find_start(
    model: DesignModel,
    recording: Any,
    mapping: Mapping[str, str],
    played: NDArray[np.float64],
    *,
    delay: float | None,
    command_channel: str | None,
    time_step: float,
    say: Callable[[str], None],
) -> tuple[float, bool]:
    """The recorder time at which the command started [s], and whether it was estimated.

    Aligned on a recorded command channel exactly; on the stroke, the start takes the
    actuator's lag the model does not have (a servovalve delay) with it: 0.8 ms with the
    paper's example and a 2 ms delay, an error of :math:`\\omega \\Delta t` = 0.013 of the
    target at its first mode in every floor's displacement."""
    if delay is not None:
        return float(delay), False
    if command_channel is not None:
        say(f"aligning: cross-correlating the recorded command ({command_channel!r}) with the command...")
        delay = align_delay(recording, command_channel, played, time_step)
    else:
        say("aligning: cross-correlating the measured stroke with the model's...")
        delay = align_delay(recording, mapping["stroke"], model_outputs(model, played)["stroke"], time_step)
    return float(delay), True


@dataclass(frozen=True)
class Observed:
    """The run against one plant model (the problem's, or the one fitted to the run).

    Attributes
    ----------
    problem : Problem
        The problem with that plant's building and shaker.
    model : DesignModel
        Its coupled design model.
    outputs : dict
        The model's outputs for the command as played, at the samples [SI].
    run : MeasuredRun
        The run's channels at the samples (the estimated flow on this model).
    error : dict
        The carried model error at full scale (low-passed for tracking) [SI].
    limit_error : dict
        ``stroke``, ``force``, ``flow``: the carried error for the limits, unfiltered at the samples [SI].
    measured_displacement, measured_acceleration : dict
        Floor -> the run's response at full scale [m], [m/s^2].
    """

    problem: Problem
    model: DesignModel
    outputs: dict[str, NDArray[np.float64]]
    run: MeasuredRun
    error: dict[str, NDArray[np.float64]]
    limit_error: dict[str, NDArray[np.float64]]
    measured_displacement: dict[int, NDArray[np.float64]]
    measured_acceleration: dict[int, NDArray[np.float64]]


def observe(
    problem: Problem,
    recording: Any,
    mapping: Mapping[str, str],
    played: NDArray[np.float64],
    *,
    delay: float,
    delay_estimated: bool,
    run_scale: float,
    highpass: float,
    learning_cutoff: float,
) -> Observed:
    """The run's model error against ``problem``'s plant, carried to full scale
    (floors from the acceleration error integrated, :func:`._errors.model_error`)."""
    dt = problem.design.time_step
    n_steps = problem.ground_motion.n_samples - 1
    model = build_design_model(problem)
    outputs = model_outputs(model, played)
    recorded = as_recorded(model, played, dt)
    run = measured_run(problem, recording, dict(mapping), delay, delay_estimated, recorded)
    error = model_error(run, recorded, problem.building.n_floors, dt, highpass)
    error = {key: lowpass(value, dt, learning_cutoff, 4) / run_scale for key, value in error.items()}
    # The limits take the error as recorded at the samples, unfiltered: content at
    # the design step's Nyquist frequency (a command's sample-to-sample wiggle)
    # is a real part of the peaks the filtered error would hide.
    limited = {name: mapping[name] for name in LIMIT_OUTPUTS if name in mapping}
    unfiltered = resample_channels(recording, limited, delay, n_steps, dt, filtered=False)
    limit_error = {
        name: (unfiltered[name] - outputs[name]) / run_scale if name in unfiltered else error[name]
        for name in LIMIT_OUTPUTS
    }
    measured_x = {floor: outputs[f"x{floor}"] / run_scale + error[f"x{floor}"] for floor in run.floors}
    measured_a = {floor: values / run_scale for floor, values in run.floors.items()}
    return Observed(problem, model, outputs, run, error, limit_error, measured_x, measured_a)


def update_qp(
    problem: Problem,
    target: Target,
    observed: Observed,
    previous: NDArray[np.float64],
    *,
    scaling: Scaling,
    tightening: Mapping[str, float],
    change_penalty: float,
    change_smoothing: float,
    roughness: float,
) -> tuple[DesignQP, TrackedOutputs]:
    """The update's QP at unit record amplitude and the tracked terms it aims with (full scale).

    As :func:`~.designer.design_command`, through the design's ``scaling``
    (:meth:`~._pipeline.Scaling.of` of the problem, :meth:`~._pipeline.Scaling.apply`): the
    target, the carried errors, the previous command and the limits all divided by :math:`a`,
    the rows by the capacities at a = 1. Each limit is lowered by its ``tightening`` [SI] (the
    predicted peak's error), so that the predicted peak plus that error stays within the design limit.
    """
    model = observed.model
    reference = target.reference
    tracked = build_tracked_outputs(target.problem, model, reference)
    offsets = tracking_offsets(tracked.names, observed.error, target.problem)
    corrected = dataclasses.replace(tracked, reference=tracked.reference - offsets[1:])
    unit_target, unit_target_reference = scaling.apply(target.problem, reference)
    unit_tracked = build_tracked_outputs(unit_target, model, unit_target_reference)
    unit_tracked = dataclasses.replace(unit_tracked, reference=unit_tracked.reference - scaling.to_unit(offsets[1:]))
    shaker = problem.shaker
    capacities = {"stroke": shaker.stroke, "force": shaker.force, "flow": shaker.flow}
    limits = scaling.limits(problem, capacities, problem.design.command_rate_limit)
    margin = problem.design.margin
    # (1 - m) L' = (1 - m) L - E: the design limit lowered by the error, the rows' divisors kept.
    limits["limits"] = {
        name: scaling.to_unit(value - tightening.get(name, 0.0) / (1.0 - margin)) for name, value in capacities.items()
    }
    unit, unit_reference = scaling.apply(problem, reference)
    design_qp = build_qp(
        unit,
        model,
        unit_tracked,
        building_response=unit_reference,
        post_steps=post_roll_steps(problem, model, True),
        smoothing_scale=scaling.smoothing(problem),
        **limits,
        limit_offsets={name: scaling.to_unit(values[1:]) for name, values in observed.limit_error.items()},
        change_penalty=change_penalty,
        change_smoothing=change_smoothing,
        previous_input=scaling.to_unit(previous),
        roughness=roughness,
    )
    return design_qp, corrected


def predict(
    problem: Problem, observed: Observed, command: NDArray[np.float64]
) -> tuple[Verification, NDArray[np.float64], NDArray[np.float64]]:
    """A command played through the continuous plant model on the fine grid with the
    carried error added (:func:`~._pipeline.replay` on the observed plant), and its floors [m], [m/s^2]."""
    plant = observed.problem
    verification = replay(
        problem, command, building=plant.building, shakers=(plant.shaker,), offsets=dict(observed.limit_error)
    )
    predicted_x = verification.displacement.copy()
    predicted_a = verification.acceleration.copy()
    for floor in observed.run.floors:
        predicted_x[:, floor - 1] += observed.error[f"x{floor}"]
        predicted_a[:, floor - 1] += observed.error[f"a{floor}"]
    return verification, predicted_x, predicted_a
