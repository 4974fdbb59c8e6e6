"""Iterating a command on measured runs: the design's QP with the run's model
error as offsets (one front door, :func:`iterate_command`).

A run of command :math:`u_{old}` measured :math:`y_{meas}`; the design model
predicts :math:`y_{mod}(u)`. The model error
:math:`e = y_{meas} - y_{mod}(u_{old})` is carried into the next run's
prediction, :math:`\\hat y(u) = y_{mod}(u) + e = y_{meas} + G (u - u_{old})`,
so the next command solves the design's own QP (same model, normalisation,
limits, end conditions, inter-sample refinement, solver) with

- the reference :math:`r` replaced by :math:`r - e` in every tracking term,
- each limit row's bounds shifted by :math:`-e_\\ell`:
  :math:`|y_{mod,\\ell}(u) + e_\\ell| \\le (1 - m) L_\\ell` on the samples and,
  with :math:`e_\\ell` interpolated linearly, between them,
- penalties on the change and its roughness,
  :math:`\\frac{\\rho}{N} \\sum_k \\delta_k^2 + \\frac{\\rho_2}{N} \\sum_k (\\Delta^2 \\delta_k)^2`
  with :math:`\\delta = (u - u_{old}) / L_{stroke}`, and on the new command's
  own fourth difference, :math:`\\frac{\\rho_4}{N} \\sum_k (\\Delta^4 u_k / L_{stroke})^2`.

Floor displacements come from the measured accelerations: the error against
the model's playback (both low-passed alike) integrated twice from rest, each
integral high-passed (:func:`._measured.integrate_error`).

A run at a reduced level :math:`s` (the command file played at :math:`s`
times its samples) measures :math:`s` times the full-scale response; its model
error is carried to full scale as :math:`e / s` (linear plant), and the next
command is for the problem's own scale.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..discretize import simulate
from ..errors import InputError
from ..metrics import floor_errors
from ..problem import Problem
from ..solvers import Status, check_solver
from ._iterate_errors import measured_run, model_error, nrms, terms, tracking_objective, tracking_offsets
from ._iterate_result import IterationResult, IterationStatus, refused
from ._iterate_solve import as_design, solve_update
from ._measured import (
    MeasuredRun,
    align_delay,
    channel_map,
    lowpass,
    quiet_flow_noise,
    quiet_noise,
    resample_channels,
    window_peaks,
)
from ._models import LIMIT_OUTPUTS, base_response, build_design_model, reference_outputs
from ._plant_fit import fit_plant
from ._playback import as_recorded, model_outputs
from ._qp import build_qp, build_tracked_outputs
from ._setup import (
    limit_arguments,
    post_roll_steps,
    record_amplitude,
    reference_base_shear,
    smoothing_acceleration,
)
from ._solve import DEFAULT_CHAIN, Chain, accurate, installed_chain, residuals
from .verify import LIMIT_KEYS, verify_command

__all__ = [
    "DEFAULT_CHANGE_PENALTY",
    "DEFAULT_CHANGE_SMOOTHING",
    "IterationResult",
    "IterationStatus",
    "iterate_command",
]

#: Weight :math:`\rho` of the step penalty (mean squared change over the
#: stroke limit squared) [-]. The tracking terms are squared normalised RMS
#: errors of order 1e-2; a change of a tenth of the stroke costs 1e-6 with
#: 1e-4: it settles what the tracking leaves free without slowing the
#: learning (1e-3 and 1e-4 gave the same runs on the paper's example).
DEFAULT_CHANGE_PENALTY = 1e-4
#: Weight :math:`\rho_2` of the penalty on the change's second difference [-]:
#: a change at the design step's Nyquist frequency costs 16 rho_2, one at
#: 3 Hz (2 pi 3 Hz 0.01 s)^4 rho_2 = 1e-3 rho_2, so the update does not add the
#: sample-to-sample wiggles whose response the model predicts worst (the
#: servovalve, the oil column): with 1, the true plant's force peak rose above
#: its capacity by the second update on the paper's example; with 100 it did not.
DEFAULT_CHANGE_SMOOTHING = 100.0
#: Weight :math:`\rho_4` of the penalty on the new command's own fourth
#: difference [-]: a 3-sample wiggle at the design step's Nyquist frequency
#: (which the design may have at the start) costs about 1e-3 x rho_4, content
#: at 3 Hz 1e-7 x rho_4. The true plant's force under such a wiggle is what the
#: model predicts worst (20 % low with the paper's example and a 2 ms valve
#: delay): at El Centro x 0.3 after a 50 % trial, the next command's true force
#: peak was 0.91 of capacity with 0, 0.70 with 10 and 100, its flow 1.12, 1.01
#: and 0.998 (the NRMS the same to 3 decimals). With the designer's own smoothing
#: of the command's second difference (issue 12) in the iteration's QP too, rho_4
#: is mostly redundant there: four updates at x 0.15 and x 0.3 reach the same true
#: NRMS with 0 and 100 (to 1e-4), the largest true peak of the x 0.3 updates
#: 0.966 of capacity with 0 and 0.959 with 100; kept for that margin.
DEFAULT_ROUGHNESS = 100.0
#: High-pass of the acceleration-error integration, as a fraction of the
#: model's lowest natural frequency [-].
HIGHPASS_FRACTION = 0.25
#: Low-pass of the carried model error [Hz] (zero-phase Butterworth, order 4):
#: above it the model's phase is not trusted (oil column, servovalve), and
#: learning there makes the next run worse instead of better (the Q-filter of
#: iterative learning control).
DEFAULT_LEARNING_CUTOFF = 20.0
#: Sensor-noise standard deviations (from the quiet recording before the
#: command starts) a measured peak may exceed a capacity by before the run
#: counts as over it: with the stroke on its limit for hundreds of samples,
#: noise alone reaches 3-4 standard deviations there.
NOISE_ALLOWANCE = 4.5
#: A run's estimated flow (no flow channel) counts as over the flow capacity
#: only beyond this fraction of it [-], on top of the estimate's own noise
#: allowance: the estimate uses the model's oil stiffness, and on the paper's
#: example with the bulk modulus 25 % low its peak read 2.4 % above the true one.
ESTIMATED_FLOW_TOLERANCE = 0.03
#: A run counts as over a limit when a measured peak exceeds the capacity by this fraction.
RUN_TOLERANCE = 1e-3


def iterate_command(
    problem: Problem,
    command: ArrayLike,
    measured: Any,
    *,
    floors: Sequence[str] | Mapping[int, str],
    stroke: str = "stroke",
    force: str = "force",
    flow: str | None = None,
    command_channel: str | None = None,
    run_scale: float = 1.0,
    delay: float | None = None,
    change_penalty: float = DEFAULT_CHANGE_PENALTY,
    change_smoothing: float = DEFAULT_CHANGE_SMOOTHING,
    roughness: float = DEFAULT_ROUGHNESS,
    highpass: float | None = None,
    learning_cutoff: float = DEFAULT_LEARNING_CUTOFF,
    model_update: bool = True,
    iteration: int = 1,
    solver: str | None = None,
    progress: Callable[[str], None] | None = None,
    **settings: Any,
) -> IterationResult:
    """The next command from a measured run of ``command``.

    Parameters
    ----------
    problem
        The design problem (its model, record, limits and settings; the design
        model must be the coupled one, ``csi = true``).
    command
        The command samples the run played, :math:`x_c(k \\Delta t)`, k = 0..N [m],
        at the problem's design step (before ``run_scale``).
    measured
        A :class:`~lsss_opt.recording.Recording` of the run: absolute floor
        accelerations, stroke and force (and flow, if measured), SI.
    floors
        Floor acceleration channels bottom to roof (one a floor), or
        ``{floor: channel}`` for a subset of floors (1-based).
    stroke, force, flow
        Channel names; without a flow channel the flow is estimated from the
        measured stroke and force (Eq. 33, :func:`._measured.estimate_flow`).
    command_channel
        A channel recording the command as the controller played it (a
        displacement channel): the recording is aligned on it, exactly, instead
        of on the stroke. The stroke alignment takes the actuator's lag that the
        model does not have (a servovalve delay) for the recorder's start: 0.8 ms
        with the paper's example and a 2 ms delay, an error of
        :math:`\\omega \\Delta t` = 0.013 of the target at its first mode in every
        floor's displacement.
    run_scale
        Level the run played the command at, 0 < s <= 1 [-] (0.25 for a 25 %
        trial); the next command is for full scale.
    delay
        Recorder time at which the command started [s]; estimated from the
        command channel, or else the stroke, when None.
    change_penalty, change_smoothing
        :math:`\\rho, \\rho_2` >= 0 [-]: weights of the penalties on the change
        and on its second difference (see :func:`._qp.build_qp`).
    roughness
        :math:`\\rho_4` >= 0 [-]: weight of the penalty on the new command's
        fourth difference.
    highpass
        High-pass of the acceleration-error integration [Hz]; default
        ``HIGHPASS_FRACTION`` times the model's lowest natural frequency.
    learning_cutoff
        Low-pass of the carried error used for tracking [Hz] (the limits take
        the error unfiltered at the samples).
    model_update
        Re-estimate the building's low modes (frequency and damping ratio each)
        and the shaker's bulk modulus and flow gain from the run, and compute the
        next command on that plant (:func:`._plant_fit.fit_plant`); the target
        stays the problem's. Without it the next command is computed on the
        problem's model, and learns at :math:`|1 - G_{true}/G_{model}|` a run.
    iteration
        Number of the new command (the design is 0) [-].
    solver, **settings
        As for :func:`~lsss_opt.design.design_command`.
    progress
        Called with a line of text at each stage.
    """
    say = progress or (lambda _line: None)
    if len(problem.shakers) > 1:
        raise InputError("shakers", f"got {len(problem.shakers)} shakers; iterating on measured runs takes one shaker")
    if solver is None:
        chain_names = installed_chain()
        if not chain_names:
            raise InputError("solver", f"none of the default solvers ({', '.join(DEFAULT_CHAIN)}) is installed")
        if settings:  # as design_command: settings name the chain's first backend, tried alone
            chain_names = chain_names[:1]
            check_solver(chain_names[0], settings)
    else:
        check_solver(solver, settings)
        chain_names = [solver]
    model_kind = "coupled" if problem.design.csi and problem.design.objective == "tracking" else "other"
    if model_kind != "coupled":
        raise InputError(
            "design.csi", "iterating plays the coupled shaker-building model; expected csi = true, objective tracking"
        )
    n_samples = problem.ground_motion.n_samples
    dt = problem.design.time_step
    previous = np.asarray(command, dtype=float)
    if previous.shape != (n_samples,) or not np.all(np.isfinite(previous)):
        raise InputError(
            "command", f"got {previous.shape} samples; expected {n_samples} finite samples at {dt:g} s (the problem's)"
        )
    if not (np.isfinite(run_scale) and run_scale > 0):
        raise InputError("run_scale", f"got {run_scale!r}; expected 0 < s <= 1")
    for name, value in (
        ("change_penalty", change_penalty),
        ("change_smoothing", change_smoothing),
        ("roughness", roughness),
    ):
        if not (np.isfinite(value) and value >= 0):
            raise InputError(name, f"got {value!r}; expected a weight >= 0")
    if not (np.isfinite(learning_cutoff) and learning_cutoff > 0):
        raise InputError("learning_cutoff", f"got {learning_cutoff!r} Hz; expected > 0")
    if run_scale > 1.0:
        raise InputError("run_scale", f"got {run_scale!r}; expected 0 < s <= 1 (a trial below full scale)")
    if delay is not None and not np.isfinite(delay):
        raise InputError("delay", f"got {delay!r} s; expected a finite time")
    if highpass is not None and not (np.isfinite(highpass) and highpass > 0):
        raise InputError("highpass", f"got {highpass!r} Hz; expected > 0")
    if isinstance(iteration, bool) or not isinstance(iteration, int) or iteration < 1:
        raise InputError("iteration", f"got {iteration!r}; expected a whole number >= 1")
    n = problem.building.n_floors
    mapping = channel_map(measured, floors, n, stroke=stroke, force=force, flow=flow)
    if command_channel is not None:
        measured.index(command_channel)  # names the file and the channels it has when missing
        if command_channel in mapping.values():
            raise InputError(f"channel {command_channel!r}", "given as the command channel and as a measured quantity")
        if measured.kind(command_channel) != "displacement":
            raise InputError(
                f"channel {command_channel!r}",
                f"is a {measured.kind(command_channel)} channel (the command asked for);"
                " expected a displacement channel",
            )
    if measured.n_samples * measured.time_step < (n_samples - 1) * dt:
        raise InputError(
            "measured",
            f"the recording lasts {measured.n_samples * measured.time_step:.3f} s, the command"
            f" {(n_samples - 1) * dt:.3f} s; expected a recording that covers the whole command",
        )

    start = time.perf_counter()
    model = build_design_model(problem)
    reference = reference_outputs(problem)
    played = run_scale * previous
    outputs = model_outputs(model, played)
    delay_estimated = delay is None
    if delay is None and command_channel is not None:
        say(f"aligning: cross-correlating the recorded command ({command_channel!r}) with the command...")
        delay = align_delay(measured, command_channel, played, dt)
    elif delay is None:
        say("aligning: cross-correlating the measured stroke with the model's...")
        delay = align_delay(measured, mapping["stroke"], outputs["stroke"], dt)
    say(f"the command starts at t = {delay:.4f} s of the recording")
    recorded = as_recorded(model, played, dt)
    run = measured_run(problem, measured, mapping, delay, delay_estimated, recorded)
    highpass_hz = highpass or HIGHPASS_FRACTION * float(np.min(problem.building.modal_properties().frequencies))
    capacities = {"stroke": problem.shaker.stroke, "force": problem.shaker.force, "flow": problem.shaker.flow}
    limited = {name: mapping[name] for name in LIMIT_OUTPUTS if name in mapping}
    raw_peaks = window_peaks(measured, limited, delay, (n_samples - 1) * dt)
    measured_peaks = {
        LIMIT_KEYS[name]: raw_peaks.get(name, float(np.max(np.abs(getattr(run, name))))) for name in LIMIT_OUTPUTS
    }
    noise = quiet_noise(measured, limited, delay, dt, filtered=False)
    allowance = {LIMIT_KEYS[name]: NOISE_ALLOWANCE * noise.get(name, 0.0) for name in LIMIT_OUTPUTS}
    if "flow" not in mapping:
        flow_noise = quiet_flow_noise(measured, mapping, delay, problem.shaker)
        allowance["flow_m3_s"] = NOISE_ALLOWANCE * flow_noise + ESTIMATED_FLOW_TOLERANCE * problem.shaker.flow
    base_states, target_a = base_response(problem, problem.ground_motion.acceleration)
    target_x = base_states[:, :n]

    def carried(
        run: MeasuredRun, outputs: dict[str, NDArray[np.float64]], recorded: dict[str, NDArray[np.float64]]
    ) -> tuple[dict[str, NDArray[np.float64]], dict[int, NDArray[np.float64]], dict[str, float]]:
        """The model error at full scale, the measured floor displacements and their NRMS."""
        error = model_error(run, recorded, n, dt, highpass_hz)
        error = {key: lowpass(value, dt, learning_cutoff, 4) for key, value in error.items()}
        measured_x = {floor: (outputs[f"x{floor}"] + error[f"x{floor}"]) / run_scale for floor in run.floors}
        floor_nrms = nrms(target_x, target_a, measured_x, measured_a)
        return {key: value / run_scale for key, value in error.items()}, measured_x, floor_nrms

    measured_a = {floor: values / run_scale for floor, values in run.floors.items()}
    full_error, measured_x, measured_nrms = carried(run, outputs, recorded)
    common = {
        "iteration": iteration,
        "run_scale": float(run_scale),
        "delay": float(delay),
        "delay_estimated": delay_estimated,
        "time": np.arange(n_samples) * dt,
        "previous_command": previous,
        "target_displacement": target_x,
        "target_acceleration": target_a,
        "measured_displacement": measured_x,
        "measured_acceleration": measured_a,
        "measured_nrms": measured_nrms,
        "measured_peaks": measured_peaks,
        "limits": {LIMIT_KEYS[name]: value for name, value in capacities.items()},
        "flow_source": run.flow_source,
        "highpass_hz": highpass_hz,
        "model_error": full_error,
        "channels": run.channels,
    }
    over = [
        key
        for key, value in measured_peaks.items()
        if value > common["limits"][key] * (1 + RUN_TOLERANCE) + allowance[key]
    ]
    if over:
        details = ", ".join(f"{key} {measured_peaks[key]:.4g} > {common['limits'][key]:.4g}" for key in over)
        return refused(
            common,
            IterationStatus.RUN_EXCEEDED,
            f"the measured run exceeded a limit ({details}): no update is made from it; play a lower level",
            time.perf_counter() - start,
        )
    plant_problem = problem
    if model_update:
        say("re-estimating the building's low modes and the shaker's bulk modulus and flow gain from the run...")
        fit = fit_plant(problem, played, run, cutoff=learning_cutoff, highpass=highpass_hz)
        say(f"  {fit.message} ({fit.evaluations} playbacks, {fit.fit_time:.1f} s)")
        if fit.used:
            # The next command is computed on the plant the run showed; the target stays the problem's.
            plant_problem = dataclasses.replace(problem, building=fit.building, shaker=fit.shaker)
            model = build_design_model(plant_problem)
            outputs = model_outputs(model, played)
            recorded = as_recorded(model, played, dt)
            run = measured_run(plant_problem, measured, mapping, delay, delay_estimated, recorded)
            full_error, measured_x, measured_nrms = carried(run, outputs, recorded)
            common.update(
                measured_displacement=measured_x,
                measured_nrms=measured_nrms,
                flow_source=run.flow_source,
                model_error=full_error,
            )
        common["plant_fit"] = fit
    else:
        common["plant_fit"] = None

    tracked = build_tracked_outputs(problem, model, reference)
    offsets = tracking_offsets(tracked.names, full_error, problem)
    corrected = dataclasses.replace(tracked, reference=tracked.reference - offsets[1:])
    # The limits take the error as recorded at the samples, unfiltered: content at
    # the design step's Nyquist frequency (a command's sample-to-sample wiggle)
    # is a real part of the peaks the filtered error would hide.
    unfiltered = resample_channels(measured, limited, delay, n_samples - 1, dt, filtered=False)
    peak_error = {
        name: (unfiltered[name] - outputs[name]) / run_scale if name in unfiltered else full_error[name]
        for name in LIMIT_OUTPUTS
    }
    full_error.update({f"{name}_limit": values for name, values in peak_error.items()})
    # As design_command: the QP at unit record amplitude, the record, the carried
    # errors, the previous command and the limits all divided by a, the rows by the
    # capacities at a = 1 (so the matrices do not depend on the record's scale).
    shear = reference_base_shear(problem, reference, model.kind)
    amplitude = record_amplitude(problem, shear)
    unit = problem.scaled(1.0 / amplitude) if amplitude != 1.0 else problem
    # The weights from the unit record (the objective's normalisation), as design_command.
    unit_tracked = build_tracked_outputs(unit, model, reference / amplitude)
    unit_tracked = dataclasses.replace(unit_tracked, reference=unit_tracked.reference - offsets[1:] / amplitude)
    unit_error = {name: peak_error[name] / amplitude for name in LIMIT_OUTPUTS}
    design_qp = build_qp(
        unit,
        model,
        unit_tracked,
        building_response=reference / amplitude,
        post_steps=post_roll_steps(problem, model, True),
        smoothing_scale=smoothing_acceleration(problem, shear, amplitude),
        **limit_arguments(problem, capacities, amplitude, problem.design.command_rate_limit),
        limit_offsets={name: values[1:] for name, values in unit_error.items()},
        change_penalty=change_penalty,
        change_smoothing=change_smoothing,
        previous_input=previous / amplitude,
        roughness=roughness,
    )
    build_time = time.perf_counter() - start
    qp = design_qp.program()
    say(f"built the iteration QP: {qp.n_variables:,} variables, {qp.n_constraints:,} constraints ({build_time:.2f} s)")
    result, solve_time, tries = solve_update(design_qp, unit_error, problem, Chain(chain_names, settings), say)
    common["build_time"] = build_time
    common["solve_time"] = solve_time
    if result.x is None or result.status is not Status.OPTIMAL or not accurate(residuals(design_qp.program(), result)):
        status = (
            IterationStatus.INFEASIBLE if result.status is Status.PRIMAL_INFEASIBLE else IterationStatus.SOLVER_FAILED
        )
        reason = (
            "no command keeps the predicted stroke, force and flow within the limits"
            if status is IterationStatus.INFEASIBLE
            else f"{result.solver} gave no confirmed optimum ({result.raw_status})"
        )
        return refused(common, status, reason, 0.0, keep_times=True)
    states, inputs = design_qp.unscale(result.x)
    states, inputs = states * amplitude, inputs * amplitude
    new_outputs = states @ model.output_matrix.T + inputs[:, None] * model.feedthrough[:, 0][None, :]
    new_command = new_outputs[:, model.output_names.index("command")]
    objective_measured = tracking_objective(corrected, terms(corrected, simulate(model.system, previous), previous))
    objective_predicted = tracking_objective(corrected, terms(corrected, states, inputs))
    change = new_command - previous
    penalty_value = change_penalty / (n_samples - 1) * float(np.sum((change / model.input_scale) ** 2))
    verification = verify_command(
        plant_problem.building,
        plant_problem.shaker,
        new_command,
        dt,
        shaker_floor=problem.shaker_floor,
        fine_factor=problem.design.fine_factor,
        post_roll=problem.design.post_roll,
        pade_order=problem.design.pade_order,
        offsets={name: peak_error[name] for name in LIMIT_OUTPUTS},
    )
    predicted_x = verification.displacement.copy()
    predicted_a = verification.acceleration.copy()
    for floor in run.floors:
        predicted_x[:, floor - 1] += full_error[f"x{floor}"]
        predicted_a[:, floor - 1] += full_error[f"a{floor}"]
    predicted_nrms = floor_errors(target_x[1:], predicted_x[1:], target_a[1:], predicted_a[1:])
    common.update(
        predicted_displacement=predicted_x,
        predicted_acceleration=predicted_a,
        predicted_nrms=predicted_nrms,
        predicted_peaks=dict(verification.peaks),
        utilization=dict(verification.utilization),
        objective_measured=objective_measured,
        objective_predicted=objective_predicted,
        step_penalty={
            "weight": float(change_penalty),
            "value": penalty_value,
            "rms_change_m": float(np.sqrt(np.mean(change**2))),
        },
    )
    if not verification.within_limits:
        worst = max(verification.utilization, key=verification.utilization.get)
        return refused(
            common,
            IterationStatus.LIMITS_EXCEEDED,
            f"the new command's predicted {worst} reaches {verification.utilization[worst]:.3f} of its limit"
            f" (t = {verification.peak_times[worst]:.2f} s); not to be played",
            solve_time,
            keep_times=True,
            keep_prediction=True,
        )
    if objective_predicted > objective_measured * (1.0 + 1e-9):
        return refused(
            common,
            IterationStatus.WORSE,
            f"the best update within the limits predicts a larger error than the run measured (objective"
            f" {objective_predicted:.4g} > {objective_measured:.4g}); play the previous command again",
            solve_time,
            keep_times=True,
            keep_prediction=True,
        )
    worst_floor = max((key for key in predicted_nrms if key[0] == "x"), key=predicted_nrms.get)
    message = (
        f"iteration {iteration}: predicted largest displacement NRMS {predicted_nrms[worst_floor]:.4f} ({worst_floor})"
        + (
            f", measured {max(v for k, v in measured_nrms.items() if k[0] == 'x'):.4f}"
            if any(k[0] == "x" for k in measured_nrms)
            else ""
        )
        + "; predicted peaks "
        + ", ".join(f"{key} {value:.3f}" for key, value in verification.utilization.items())
        + " of capacity"
    )
    say(message)
    design = as_design(
        problem,
        model,
        design_qp,
        result,
        verification,
        new_command,
        predicted_x,
        predicted_a,
        target_x,
        target_a,
        predicted_nrms,
        objective_predicted,
        build_time,
        solve_time,
        message,
        amplitude=amplitude,
        tries=tuple(tries),
        chain=tuple(chain_names),
        notes=() if common["plant_fit"] is None else (common["plant_fit"].message,),
    )
    return IterationResult(
        status=IterationStatus.UPDATED, message=message, command=new_command, design=design, **common
    )
