"""Iterating a command on measured runs: the design's QP with the run's model
error as offsets (one front door, :func:`iterate_command`).

A run of command :math:`u_{old}` measured :math:`y_{meas}`; the design model
predicts :math:`y_{mod}(u)`. The model error
:math:`e = y_{meas} - y_{mod}(u_{old})` is carried into the next run's
prediction, :math:`\\hat y(u) = y_{mod}(u) + e = y_{meas} + G (u - u_{old})`,
so the next command solves the design's own QP (same model, normalisation,
limits, end conditions, inter-sample refinement, solver) with

- the reference :math:`r` (the base-excited response aimed at: the building
  re-estimated from the run's, by default, :mod:`._target`) replaced by
  :math:`r - e` in every tracking term,
- each limit row's bounds shifted by :math:`-e_\\ell` and lowered by the error
  :math:`E_\\ell` a played peak may have against its prediction (:mod:`._peaks`):
  :math:`|y_{mod,\\ell}(u) + e_\\ell| \\le (1 - m) L_\\ell - E_\\ell` on the samples and,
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

from ...errors import InputError
from ...limits import SHAKER_KINDS
from ...model import build_design_model
from ...problem import Problem
from ...scorecard import Scorecard, score_problem
from .._solve import Chain, solver_chain
from ._measured import check_covers
from ._plant_fit import PlantFit, fit_plant
from ._result import IterationResult, IterationStatus, refused
from ._run import RunCheck, check_run, read_channels
from ._steps import Observed, find_start, observe
from ._target import Target, check_target, iteration_targets, nrms_by_target
from ._update import update
from ._yielding import iterate_yielding

__all__ = [
    "CONVERGED_TOLERANCE",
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
#: Relative tolerance of "converged" [-]: an update whose predicted tracking
#: objective is within this fraction of the run's measured one (0.5 % of the
#: NRMS) keeps the command. Run to run, sensor noise moves the measured
#: objective by several per cent (the largest floor NRMS by 0.003 at 0.08 on the
#: paper's example with 2 % noise): a smaller predicted gain is not measurable,
#: and a smaller predicted loss is not a reason to refuse.
CONVERGED_TOLERANCE = 0.01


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
    target: str = "fitted",
    change_penalty: float = DEFAULT_CHANGE_PENALTY,
    change_smoothing: float = DEFAULT_CHANGE_SMOOTHING,
    roughness: float = DEFAULT_ROUGHNESS,
    highpass: float | None = None,
    learning_cutoff: float = DEFAULT_LEARNING_CUTOFF,
    converged_tolerance: float = CONVERGED_TOLERANCE,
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
        Channel names. The flow is read from the channel named ``flow`` when
        ``flow`` is None and the recording has one; without a flow channel it is
        estimated from the measured stroke and force (Eq. 33,
        :func:`._measured.estimate_flow`), with a stated uncertainty.
    command_channel
        A displacement channel recording the command as the controller played it:
        the recording is aligned on it, exactly, instead of on the stroke (which
        takes the actuator's lag the model lacks for the start, :func:`._steps.find_start`).
    run_scale
        Level the run played the command at, 0 < s <= 1 [-] (0.25 for a 25 %
        trial); the next command is for full scale.
    delay
        Recorder time at which the command started [s]; estimated from the
        command channel, or else the stroke, when None.
    target
        ``"fitted"``: aim at the base-excited response of the building
        re-estimated from the run (the problem model's when no estimate is
        used); ``"problem"``: at the problem model's (:mod:`._target`).
        Both are reported.
    change_penalty, change_smoothing, roughness
        :math:`\\rho, \\rho_2, \\rho_4` >= 0 [-]: weights of the penalties on the change, its second
        difference and the new command's fourth difference (:func:`._qp.build_qp`).
    highpass
        High-pass of the acceleration-error integration [Hz]; default
        ``HIGHPASS_FRACTION`` times the model's lowest natural frequency.
    learning_cutoff
        Low-pass of the carried error used for tracking [Hz] (the limits take
        the error unfiltered at the samples).
    converged_tolerance
        An update whose predicted tracking objective is within this fraction of
        the run's measured one is ``CONVERGED``: the command is kept [-].
    model_update
        Re-estimate the building's low modes and the shaker's bulk modulus and flow
        gain from the run and compute the next command on that plant
        (:func:`._plant_fit.fit_plant`); without it, on the problem's model.
    iteration
        Number of the new command (the design is 0) [-].
    solver, **settings
        As for :func:`~lsss_opt.design.design_command`.
    progress
        Called with a line of text at each stage.

    On a yielding building (``[building.hysteresis]``) the update is :mod:`._yielding`'s: the yield drift
    re-fitted to the run, the nonlinear model's trajectory linearisation as the learning operator,
    sequential convex programming for the next command (full-scale runs only).

    Every predicted peak carries its error, estimated from the run (:mod:`._peaks`):
    the limits are lowered by it so that the peak plus its error is within :math:`(1 - m) L`.
    """
    say = progress or (lambda _line: None)
    chain = _solver_chain(problem, solver, settings)
    previous = _checked_command(problem, command)
    check_target(target)
    penalties = (change_penalty, change_smoothing, roughness)
    _check_settings(run_scale, delay, highpass, learning_cutoff, converged_tolerance, iteration, penalties)
    duration = (problem.ground_motion.n_samples - 1) * problem.design.time_step
    channels = {"stroke": stroke, "force": force, "flow": flow, "command_channel": command_channel}
    mapping = read_channels(measured, floors, problem.building.n_floors, duration=duration, **channels)
    if delay is not None:  # a start outside the recording is refused before any work is said
        check_covers(measured, float(delay), problem.ground_motion.n_samples - 1, problem.design.time_step, "delay")
    start = time.perf_counter()
    given = {"delay": delay, "command_channel": command_channel, "run_scale": run_scale, "highpass": highpass}
    if problem.hysteresis is not None:  # a yielding building: the nonlinear model's trajectory linearisation
        tuning = {"learning_cutoff": learning_cutoff, "converged_tolerance": converged_tolerance}
        keywords = {"given": given, "change_penalty": change_penalty, "model_update": model_update, "say": say}
        return iterate_yielding(problem, previous, measured, mapping, iteration=iteration, **tuning, **keywords)
    observed, check, fit, observing = _observe_and_fit(
        problem, measured, mapping, run_scale * previous, given, learning_cutoff, model_update, say
    )
    aim, targets = iteration_targets(problem, observed.problem if fit is not None and fit.used else None, target)
    say(f"aiming at {aim.description}")
    common = _common(problem, previous, observed, check, fit, aim, targets, iteration=iteration, **observing)
    if check.refused:
        elapsed = time.perf_counter() - start
        return refused(common, IterationStatus.RUN_EXCEEDED, check.refusal(common["limits"]), elapsed)
    run = (previous, measured, mapping, observed)
    keywords = {"start": start, "converged_tolerance": converged_tolerance, "penalties": penalties, "say": say}
    return update(problem, run, (aim, targets), common, chain=chain, **keywords)


def _observe_and_fit(
    problem: Problem,
    measured: Any,
    mapping: Mapping[str, str],
    played: NDArray[np.float64],
    given: dict[str, Any],
    learning_cutoff: float,
    model_update: bool,
    say: Callable[[str], None],
) -> tuple[Observed, RunCheck, PlantFit | None, dict[str, Any]]:
    """The run's start, the run against the problem's model, its guard, and (a run within its
    limits, ``model_update``) against the plant re-estimated from it when the estimate is used;
    with the keywords of :func:`._steps.observe` found (``given``: the caller's ``delay``,
    ``command_channel``, ``run_scale`` and ``highpass``)."""
    delay, delay_estimated = find_start(
        build_design_model(problem),
        measured,
        mapping,
        played,
        delay=given["delay"],
        command_channel=given["command_channel"],
        time_step=problem.design.time_step,
        say=say,
    )
    say(f"the command starts at t = {delay:.4f} s of the recording")
    lowest = float(np.min(problem.building.modal_properties().frequencies))
    observing = {
        "delay": delay,
        "delay_estimated": delay_estimated,
        "run_scale": given["run_scale"],
        "highpass": given["highpass"] or HIGHPASS_FRACTION * lowest,
        "learning_cutoff": learning_cutoff,
    }
    observed = observe(problem, measured, mapping, played, **observing)
    check = check_run(problem, measured, mapping, observed.run, observing["delay"])
    for note in check.notes:
        say(f"  {note}")
    if check.refused or not model_update:
        return observed, check, None, observing
    say("re-estimating the building's low modes and the shaker's bulk modulus and flow gain from the run...")
    fit = fit_plant(problem, played, observed.run, cutoff=observing["learning_cutoff"], highpass=observing["highpass"])
    say(f"  {fit.message} ({fit.evaluations} playbacks, {fit.fit_time:.1f} s)")
    if fit.used:  # the next command is computed, predicted and aimed on the plant the run showed
        plant = dataclasses.replace(problem, building=fit.building, shaker=fit.shaker)
        observed = observe(plant, measured, mapping, played, **observing)
    return observed, check, fit, observing


def _solver_chain(problem: Problem, solver: str | None, settings: dict[str, Any]) -> Chain:
    """The designs' chain of solvers (:func:`~.._solve.solver_chain`: ``solver`` alone when named),
    after the iteration's own check of the problem's shakers and before that of its model."""
    if len(problem.shakers) > 1:
        raise InputError("shakers", f"got {len(problem.shakers)} shakers; iterating on measured runs takes one shaker")
    chain_names = solver_chain(solver, settings)
    if not (problem.design.csi and problem.design.objective == "tracking"):
        raise InputError(
            "design.csi", "iterating plays the coupled shaker-building model; expected csi = true, objective tracking"
        )
    return Chain(chain_names, settings)


def _checked_command(problem: Problem, command: ArrayLike) -> NDArray[np.float64]:
    n_samples, dt = problem.ground_motion.n_samples, problem.design.time_step
    previous = np.asarray(command, dtype=float)
    if previous.shape != (n_samples,) or not np.all(np.isfinite(previous)):
        raise InputError(
            "command", f"got {previous.shape} samples; expected {n_samples} finite samples at {dt:g} s (the problem's)"
        )
    return previous


def _check_settings(
    run_scale: float,
    delay: float | None,
    highpass: float | None,
    learning_cutoff: float,
    converged_tolerance: float,
    iteration: int,
    penalties: tuple[float, float, float],
) -> None:
    weights = dict(zip(("change_penalty", "change_smoothing", "roughness"), penalties, strict=True))
    if not (np.isfinite(run_scale) and 0 < run_scale <= 1.0):
        raise InputError("run_scale", f"got {run_scale!r}; expected 0 < s <= 1 (a trial below full scale)")
    for name, value in weights.items():
        if not (np.isfinite(value) and value >= 0):
            raise InputError(name, f"got {value!r}; expected a weight >= 0")
    if not (np.isfinite(learning_cutoff) and learning_cutoff > 0):
        raise InputError("learning_cutoff", f"got {learning_cutoff!r} Hz; expected > 0")
    if not (np.isfinite(converged_tolerance) and 0 <= converged_tolerance < 1):
        raise InputError("converged_tolerance", f"got {converged_tolerance!r}; expected 0 <= tolerance < 1")
    if delay is not None and not np.isfinite(delay):
        raise InputError("delay", f"got {delay!r} s; expected a finite time")
    if highpass is not None and not (np.isfinite(highpass) and highpass > 0):
        raise InputError("highpass", f"got {highpass!r} Hz; expected > 0")
    if isinstance(iteration, bool) or not isinstance(iteration, int) or iteration < 1:
        raise InputError("iteration", f"got {iteration!r}; expected a whole number >= 1")


def _common(
    problem: Problem,
    previous: NDArray[np.float64],
    observed: Observed,
    check: RunCheck,
    fit: PlantFit | None,
    aim: Target,
    targets: dict[str, Target],
    *,
    iteration: int,
    run_scale: float,
    delay: float,
    delay_estimated: bool,
    highpass: float,
    learning_cutoff: float,
) -> dict[str, Any]:
    """What every outcome reports: the run, its check, the fit and the targets."""
    del learning_cutoff
    shaker = problem.shaker
    by_target = nrms_by_target(targets, observed.measured_displacement, observed.measured_acceleration)
    return {
        "iteration": iteration,
        "run_scale": float(run_scale),
        "delay": float(delay),
        "delay_estimated": delay_estimated,
        "time": np.arange(problem.ground_motion.n_samples) * problem.design.time_step,
        "previous_command": previous,
        "target": aim.name,
        "target_description": aim.description,
        "target_displacement": aim.displacement,
        "target_acceleration": aim.acceleration,
        "targets": targets,
        "measured_displacement": observed.measured_displacement,
        "measured_acceleration": observed.measured_acceleration,
        "measured_nrms": by_target[aim.name],
        "measured_nrms_by_target": by_target,
        "measured_peaks": dict(check.peaks),
        "run_check": check,
        "limits": {kind.key: getattr(shaker, kind.source) for kind in SHAKER_KINDS},  # the run check's
        "flow_source": observed.run.flow_source,
        "highpass_hz": highpass,
        "model_error": {
            **observed.error,
            **{f"{name}_limit": values for name, values in observed.limit_error.items()},
        },
        "channels": observed.run.channels,
        "plant_fit": fit,
        "measured_scorecard": _measured_scorecard(problem, observed, aim),
    }


def _measured_scorecard(problem: Problem, observed: Observed, aim: Target) -> Scorecard | None:
    """The run's measured floors against the target aimed at (:func:`~lsss_opt.scorecard.score_problem`)."""
    floors = sorted(set(observed.measured_displacement) & set(observed.measured_acceleration))
    if not floors:
        return None
    columns = [floor - 1 for floor in floors]
    return score_problem(
        problem,
        target_displacement=aim.displacement[:, columns],
        target_acceleration=aim.acceleration[:, columns],
        ground_acceleration=problem.ground_motion.acceleration,
        displacement=np.column_stack([observed.measured_displacement[floor] for floor in floors]),
        acceleration=np.column_stack([observed.measured_acceleration[floor] for floor in floors]),
        floors=floors,
    )
