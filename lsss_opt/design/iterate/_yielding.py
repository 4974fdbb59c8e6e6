"""Iterating on a yielding building (a problem with ``[building.hysteresis]``): the learning operator is
the trajectory linearisation of the nonlinear coupled model, re-fitted to the run, not the linear model.

A run of :math:`u_{old}` measured :math:`y_{meas}`; the nonlinear model :math:`f_\\theta` (its hysteresis
parameters :math:`\\theta`) predicts :math:`f_\\theta(u)`. The iteration

1. re-fits the yield drift (every hysteretic story's by one factor :math:`s`, :math:`\\beta, \\gamma` by
   :math:`s^{-n}` so the law's shape is kept) to the run: the bounded 1-D least squares of the measured
   floor accelerations, stroke and force against :func:`~lsss_opt.nonlinear.play_nonlinear`'s, all
   low-passed alike below the learning cutoff, each normalised by its measured RMS (:func:`fit_yield_drift`);
2. carries the run's error against the re-fitted model, :math:`e = y_{meas} - f_{\\hat\\theta}(u_{old})`
   (floors from the acceleration error integrated twice, :func:`._measured.integrate_error`, low-passed
   at the learning cutoff; stroke, force and flow unfiltered at the samples), so that the next run is
   predicted as :math:`\\hat y(u) = f_{\\hat\\theta}(u) + e`;
3. aims at the base-excited response of the re-fitted yielding building
   (:func:`~lsss_opt.nonlinear.nonlinear_building_model` under the record);
4. minimises the misfit of :math:`\\hat y` by sequential convex programming from :math:`u_{old}`
   (:func:`._scp.scp_command`: each step linearises :math:`f_{\\hat\\theta}` along the predicted
   trajectory, the first along the measured run's), every stroke, force and flow held at
   :math:`|\\hat y_\\ell| \\le (1 - m) L_\\ell` on the samples and between them, checked on the nonlinear
   prediction.

Iterating with the linear model as the learning operator (target += error, redesign) does not
converge on such a building (issue 21: 0.62, 0.33, 0.51, 0.85 on the first floor).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError
from ...hysteresis import Hysteresis
from ...limits import SHAKER_KINDS
from ...metrics import floor_errors
from ...nonlinear import NonlinearModel, nonlinear_building_model, nonlinear_coupled_model, play_nonlinear
from ...problem import Problem
from ._errors import measured_run, nrms
from ._measured import ANTI_ALIAS_FRACTION, ANTI_ALIAS_ORDER, align_delay, integrate_error, lowpass, resample_channels
from ._result import IterationResult, IterationStatus, refused
from ._run import check_run
from ._scp import ScpProblem, scp_command
from ._target import Target
from ._yielding_design import yielding_design

__all__ = ["YIELD_BOUNDS", "fit_yield_drift", "iterate_yielding", "scaled_yield", "yielding_model"]

#: Range of the yield drift factor searched by the re-fit [-].
YIELD_BOUNDS = (0.5, 2.0)
#: The nonlinear integrator's steps a design step in the fit and the SCP (h = 5 ms at the usual 10 ms) [-].
SUBSTEPS = 2
#: The re-fit is used when it lowers the misfit by this fraction or more [-].
FIT_GAIN = 0.05


def scaled_yield(hysteresis: Hysteresis, factor: float) -> Hysteresis:
    """The law with every yield drift times ``factor`` and :math:`\\beta, \\gamma` over
    ``factor``:math:`^n` (the same shape of loop, larger or smaller)."""
    power = float(factor) ** hysteresis.exponent
    return dataclasses.replace(
        hysteresis,
        yield_drift=hysteresis.yield_drift * factor,
        beta=hysteresis.beta / power,
        gamma=hysteresis.gamma / power,
    )


def yielding_model(problem: Problem, hysteresis: Hysteresis | None = None) -> NonlinearModel:
    """The problem's coupled nonlinear model (with ``hysteresis`` in place of the problem's, if given)."""
    law = hysteresis if hysteresis is not None else problem.hysteresis
    assert law is not None
    return nonlinear_coupled_model(
        problem.building, law, problem.shaker, shaker_floor=problem.shaker_floor, pade_order=problem.design.pade_order
    )


def yielding_target(problem: Problem, hysteresis: Hysteresis, name: str, description: str) -> Target:
    """The base-excited response of the yielding building (x, v, a relative to the base at the samples)."""
    building = nonlinear_building_model(problem.building, hysteresis)
    response = play_nonlinear(building, problem.ground_motion.acceleration, problem.design.time_step)
    n = problem.building.n_floors
    columns = [response.outputs[f"{kind}{i + 1}"] for kind in "xva" for i in range(n)]
    return Target(name, description, dataclasses.replace(problem, hysteresis=hysteresis), np.column_stack(columns))


def fit_yield_drift(
    problem: Problem,
    played: NDArray[np.float64],
    measured: Mapping[str, NDArray[np.float64]],
    *,
    cutoff: float,
) -> tuple[float, float, float, int]:
    """The yield drift factor that best explains the run: ``(factor, misfit at 1, misfit at it, playbacks)``.

    ``measured``: the run's ``a<i>``, ``stroke``, ``force`` at the samples [SI]. Each channel is compared
    low-passed at ``cutoff`` [Hz], normalised by its measured RMS.
    """
    from scipy.optimize import minimize_scalar

    dt = problem.design.time_step
    assert problem.hysteresis is not None
    names = [name for name in measured if name[0] == "a" or name in ("stroke", "force")]
    targets = {name: lowpass(measured[name], dt, cutoff, 4) for name in names}
    norms = {name: float(np.sum(values**2)) for name, values in targets.items()}
    count = 0

    def misfit(log_factor: float) -> float:
        nonlocal count
        count += 1
        model = yielding_model(problem, scaled_yield(problem.hysteresis, float(np.exp(log_factor))))
        outputs = play_nonlinear(model, played, dt, substeps=SUBSTEPS).outputs
        return sum(
            float(np.sum((lowpass(outputs[name], dt, cutoff, 4) - targets[name]) ** 2)) / norms[name] for name in names
        )

    nominal = misfit(0.0)
    low, high = np.log(YIELD_BOUNDS)
    found = minimize_scalar(misfit, bounds=(low, high), method="bounded", options={"xatol": 2e-3})
    return float(np.exp(found.x)), nominal, float(found.fun), count


def iterate_yielding(
    problem: Problem,
    previous: NDArray[np.float64],
    measured: Any,
    mapping: Mapping[str, str],
    *,
    given: dict[str, Any],
    learning_cutoff: float,
    converged_tolerance: float,
    change_penalty: float,
    model_update: bool,
    iteration: int,
    say: Callable[[str], None],
) -> IterationResult:
    """The next command from a run on a yielding building (see the module); ``given`` holds the caller's
    ``delay``, ``command_channel``, ``run_scale`` and ``highpass``."""
    if given["run_scale"] != 1.0:
        raise InputError(
            "run_scale",
            f"got {given['run_scale']!r}; a yielding building's run error does not scale with the level:"
            " expected a full-scale run (1)",
        )
    start = time.perf_counter()
    dt, n_steps = problem.design.time_step, problem.ground_motion.n_samples - 1
    assert problem.hysteresis is not None
    model = yielding_model(problem)
    delay, estimated = _delay(model, measured, mapping, previous, given, dt, say)
    sampled = resample_channels(measured, mapping, delay, n_steps, dt)
    law, fit = problem.hysteresis, None
    if model_update:
        say("re-fitting the yield drift to the run...")
        factor, before, after, count = fit_yield_drift(problem, previous, sampled, cutoff=learning_cutoff)
        used = after <= (1.0 - FIT_GAIN) * before
        fit = {"yield_drift_factor": factor, "misfit_nominal": before, "misfit_fitted": after, "playbacks": count}
        fit["used"] = bool(used)
        say(f"  yield drift x {factor:.4f}: misfit {before:.4g} -> {after:.4g} ({count} playbacks)")
        if used:
            law = scaled_yield(problem.hysteresis, factor)
            model = yielding_model(problem, law)
    old = play_nonlinear(model, previous, dt, substeps=SUBSTEPS).outputs
    recorded = {name: old[name] for name in ("stroke", "force", "flow")}
    run = measured_run(problem, measured, dict(mapping), delay, estimated, recorded)
    check = check_run(problem, measured, mapping, run, delay)
    error, limit_error = _carried(problem, run, old, measured, mapping, delay, given["highpass"], learning_cutoff)
    targets = {
        "problem": yielding_target(problem, problem.hysteresis, "problem", "the problem model's yielding response")
    }
    if law is not problem.hysteresis:
        targets["fitted"] = yielding_target(
            problem, law, "fitted", "the base-excited response of the yielding building re-fitted to this run"
        )
    aim = targets.get("fitted", targets["problem"])
    n = problem.building.n_floors
    measured_x = {floor: old[f"x{floor}"] + error[f"x{floor}"] for floor in run.floors}
    by_target = {
        name: nrms(target.displacement, target.acceleration, measured_x, run.floors) for name, target in targets.items()
    }
    common = _common(problem, previous, given, delay, estimated, aim, targets, measured_x, run, check, by_target)
    common.update(model_error={**error, **{f"{k}_limit": v for k, v in limit_error.items()}}, iteration=iteration)
    common["hysteresis_fit"] = fit
    common["_old_outputs"] = old  # the kept command's prediction, if it is kept (popped by _decide)
    if check.refused:
        common.pop("_old_outputs")
        return refused(
            common, IterationStatus.RUN_EXCEEDED, check.refusal(common["limits"]), time.perf_counter() - start
        )
    scp_problem = _scp_problem(problem, model, aim, error, limit_error, previous, change_penalty)
    common.update(build_time=time.perf_counter() - start)
    say("sequential convex programming on the re-fitted yielding model, from the run's command...")
    solved = scp_command(scp_problem, previous, say=say)
    common.update(solve_time=solved.elapsed)
    measured_objective = float(
        np.sum(
            scp_problem.weights
            * np.sum(
                (np.column_stack([measured_x.get(i + 1, old[f"x{i + 1}"]) for i in range(n)]) - aim.displacement)[1:]
                ** 2,
                axis=0,
            )
        )
    )
    return _decide(problem, common, solved, scp_problem, aim, targets, measured_objective, converged_tolerance, say)


def _delay(
    model: NonlinearModel,
    measured: Any,
    mapping: Mapping[str, str],
    previous: NDArray[np.float64],
    given: dict[str, Any],
    dt: float,
    say: Callable[[str], None],
) -> tuple[float, bool]:
    if given["delay"] is not None:
        return float(given["delay"]), False
    if given["command_channel"] is not None:
        delay = align_delay(measured, given["command_channel"], previous, dt)
    else:
        stroke = play_nonlinear(model, previous, dt).outputs["stroke"]
        delay = align_delay(measured, mapping["stroke"], stroke, dt)
    say(f"the command starts at t = {delay:.4f} s of the recording")
    return float(delay), True


def _carried(
    problem: Problem,
    run: Any,
    old: dict[str, NDArray[np.float64]],
    measured: Any,
    mapping: Mapping[str, str],
    delay: float,
    highpass: float | None,
    cutoff: float,
) -> tuple[dict[str, NDArray[np.float64]], dict[str, NDArray[np.float64]]]:
    """The carried error: floors (x, v, a) for tracking, stroke/force/flow unfiltered for the limits."""
    dt, n_steps = problem.design.time_step, problem.ground_motion.n_samples - 1
    lowest = float(np.min(problem.building.modal_properties().frequencies))
    highpass = highpass or 0.25 * lowest
    anti_alias = ANTI_ALIAS_FRACTION * 0.5 / dt
    error: dict[str, NDArray[np.float64]] = {}
    for floor, acceleration in run.floors.items():
        # The model's samples low-passed as the recording's were (resample_channels).
        difference = acceleration - lowpass(old[f"a{floor}"], dt, anti_alias, ANTI_ALIAS_ORDER)
        velocity, displacement = integrate_error(difference, dt, highpass)
        error[f"a{floor}"] = lowpass(difference, dt, cutoff, 4)
        error[f"v{floor}"] = lowpass(velocity, dt, cutoff, 4)
        error[f"x{floor}"] = lowpass(displacement, dt, cutoff, 4)
    limited = {name: mapping[name] for name in ("stroke", "force", "flow") if name in mapping}
    unfiltered = resample_channels(measured, limited, delay, n_steps, dt, filtered=False)
    limit_error = {name: unfiltered[name] - old[name] for name in limited}
    if "flow" not in limit_error:
        limit_error["flow"] = run.flow - old["flow"]
    return error, limit_error


def _scp_problem(
    problem: Problem,
    model: NonlinearModel,
    aim: Target,
    error: dict[str, NDArray[np.float64]],
    limit_error: dict[str, NDArray[np.float64]],
    previous: NDArray[np.float64],
    change_penalty: float,
) -> ScpProblem:
    n = problem.building.n_floors
    zero = np.zeros(problem.ground_motion.n_samples)
    margin = problem.design.margin
    return ScpProblem(
        model=model,
        time_step=problem.design.time_step,
        tracked=tuple(f"x{i + 1}" for i in range(n)),
        reference=aim.displacement,
        offset=np.column_stack([error.get(f"x{i + 1}", zero) for i in range(n)]),
        limits={kind.name: (1.0 - margin) * getattr(problem.shaker, kind.source) for kind in SHAKER_KINDS},
        limit_offset=limit_error,
        input_scale=problem.shaker.stroke,
        previous=previous,
        change_penalty=change_penalty,
        smoothing=_smoothing(problem, aim),
        post_steps=int(np.ceil(problem.design.post_roll / problem.design.time_step)),
        substeps=SUBSTEPS,
    )


def _smoothing(problem: Problem, aim: Target) -> float:
    r""":math:`\lambda` of :class:`._scp.ScpProblem` for the design's smoothness penalty
    (``design.smoothing`` over :math:`(N + 1)` on the command's second difference over
    :math:`\Delta t^2 a_{ref}`, :math:`a_{ref}` the target's RMS base shear over the moving mass)."""
    building, settings = problem.building, problem.design
    n = building.n_floors
    ground = problem.ground_motion.acceleration
    shear = (aim.acceleration + ground[:, None]) @ (building.mass @ np.ones(n))
    reference = float(np.sqrt(np.mean(shear**2))) / problem.shaker.moving_mass
    n_steps = ground.size - 1
    if reference <= 0 or settings.smoothing <= 0:
        return 0.0
    per_meter = settings.smoothing / (n_steps + 1) / (settings.time_step**2 * reference) ** 2  # [m^-2]
    return per_meter * n_steps * problem.shaker.stroke**2


def _common(
    problem: Problem,
    previous: NDArray[np.float64],
    given: dict[str, Any],
    delay: float,
    estimated: bool,
    aim: Target,
    targets: dict[str, Target],
    measured_x: dict[int, NDArray[np.float64]],
    run: Any,
    check: Any,
    by_target: dict[str, dict[str, float]],
) -> dict[str, Any]:
    shaker = problem.shaker
    lowest = float(np.min(problem.building.modal_properties().frequencies))
    return {
        "run_scale": 1.0,
        "delay": delay,
        "delay_estimated": estimated,
        "time": np.arange(problem.ground_motion.n_samples) * problem.design.time_step,
        "previous_command": previous,
        "target": aim.name,
        "target_description": aim.description,
        "target_displacement": aim.displacement,
        "target_acceleration": aim.acceleration,
        "targets": targets,
        "measured_displacement": measured_x,
        "measured_acceleration": dict(run.floors),
        "measured_nrms": by_target[aim.name],
        "measured_nrms_by_target": by_target,
        "measured_peaks": dict(check.peaks),
        "run_check": check,
        "limits": {kind.key: getattr(shaker, kind.source) for kind in SHAKER_KINDS},
        "flow_source": run.flow_source,
        "highpass_hz": given["highpass"] or 0.25 * lowest,
        "channels": run.channels,
        "plant_fit": None,
        "build_time": 0.0,
        "solve_time": 0.0,
    }


def _decide(
    problem: Problem,
    common: dict[str, Any],
    solved: Any,
    scp_problem: ScpProblem,
    aim: Target,
    targets: dict[str, Target],
    measured_objective: float,
    tolerance: float,
    say: Callable[[str], None],
) -> IterationResult:
    """Refused (a predicted peak over its design limit), converged (no gain beyond the tolerance: the
    command kept, its peaks the run's as measured) or updated."""
    capacity = common["limits"]
    improvement = (measured_objective - solved.objective) / measured_objective
    converged = solved.within_limits and (improvement <= tolerance or solved.steps == 0)
    if converged:
        command, outputs = common["previous_command"], common.pop("_old_outputs")
        peaks, objective = dict(common["measured_peaks"]), measured_objective
    else:
        common.pop("_old_outputs")
        keys = {kind.name: kind.key for kind in SHAKER_KINDS}
        command, outputs = solved.command, solved.outputs
        peaks, objective = {keys[name]: value for name, value in solved.peaks.items()}, solved.objective
    prediction = _prediction(problem, outputs, common["model_error"], targets, aim)
    common.update(
        predicted_displacement=prediction["displacement"],
        predicted_acceleration=prediction["acceleration"],
        predicted_nrms=prediction["nrms"],
        predicted_nrms_by_target=prediction["by_target"],
        predicted_peaks=peaks,
        utilization={key: peaks[key] / capacity[key] for key in peaks},
        objective_measured=measured_objective,
        objective_predicted=objective,
        step_penalty={"weight": scp_problem.change_penalty, "scp_steps": float(solved.steps)},
        predicted_peak_error={key: 0.0 for key in peaks},
        predicted_peak_bound=dict(peaks),
    )
    if not solved.within_limits:
        worst = max(peaks, key=lambda key: peaks[key] / capacity[key])
        return refused(
            common,
            IterationStatus.LIMITS_EXCEEDED,
            f"the new command's predicted {worst} reaches {peaks[worst] / capacity[worst]:.3f} of capacity on the"
            " yielding model; not to be played",
            common["solve_time"],
            keep_times=True,
            keep_prediction=True,
        )
    nrms_values = prediction["nrms"]
    worst_floor = max((key for key in nrms_values if key[0] == "x"), key=nrms_values.get)
    message = (
        f"iteration {common['iteration']} (yielding): "
        + ("converged: the command is kept; " if converged else "")
        + f"{solved.steps} SCP steps, predicted largest displacement NRMS {nrms_values[worst_floor]:.4f}"
        + f" ({worst_floor}) against {aim.description}; "
        + ("the run's peaks " if converged else "predicted peaks ")
        + ", ".join(f"{key} {peaks[key] / capacity[key]:.3f}" for key in peaks)
        + " of capacity"
    )
    say(message)
    fit = common["hysteresis_fit"]
    design = yielding_design(
        problem,
        command,
        outputs,
        {name: common["model_error"][f"{name}_limit"] for name in ("stroke", "force", "flow")},
        {**prediction, "peaks": peaks, "objective": objective},
        message=message,
        times=(common["build_time"], common["solve_time"]),
        notes=(
            *(() if fit is None else (f"yield drift re-fitted x {fit['yield_drift_factor']:.4f}",)),
            f"aimed at {aim.description}",
        ),
    )
    return IterationResult(
        status=IterationStatus.CONVERGED if converged else IterationStatus.UPDATED,
        message=message,
        command=command,
        design=design,
        **common,
    )


def _prediction(
    problem: Problem,
    outputs: dict[str, NDArray[np.float64]],
    error: dict[str, NDArray[np.float64]],
    targets: dict[str, Target],
    aim: Target,
) -> dict[str, Any]:
    """The predicted floors (model plus carried error, measured floors) and their NRMS against every target."""
    n = problem.building.n_floors
    zero = np.zeros(problem.ground_motion.n_samples)
    x = np.column_stack([outputs[f"x{i + 1}"] + error.get(f"x{i + 1}", zero) for i in range(n)])
    a = np.column_stack([outputs[f"a{i + 1}"] + error.get(f"a{i + 1}", zero) for i in range(n)])
    by_target = {
        name: floor_errors(target.displacement[1:], x[1:], target.acceleration[1:], a[1:])
        for name, target in targets.items()
    }
    return {
        "displacement": x,
        "acceleration": a,
        "nrms": by_target[aim.name],
        "by_target": by_target,
        "target_displacement": aim.displacement,
        "target_acceleration": aim.acceleration,
    }
