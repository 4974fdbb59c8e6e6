"""The update of an iteration (:func:`.iterate.iterate_command`) once its run is read and
its plant fitted: the QP solved with the limits lowered by the predicted peaks' errors
(:mod:`._peaks`), then refused, converged or updated."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...discretize import simulate
from ...limits import SHAKER_KINDS, output_of_key
from ...metrics import floor_errors
from ...model import LIMIT_OUTPUTS, plan_nrms
from ...plan import is_plan
from ...problem import Problem
from ...solvers import SolverResult, Status
from .._pipeline import Scaling
from .._qp import DesignQP, TrackedOutputs
from .._result import SolveTry
from .._setup import post_roll_steps
from .._solve import Chain
from ..verify import LIMIT_KEYS, Verification
from ._errors import terms, tracking_objective
from ._measured import quiet_flow_noise, quiet_noise
from ._peaks import ChangeError, change_error, fine_run_error, peak_errors
from ._result import IterationResult, IterationStatus, refused
from ._solve import as_design, solve_update
from ._steps import Observed, predict, update_qp
from ._target import Target

__all__ = ["MAX_TIGHTENING", "PEAK_SLACK", "update"]

#: Rounds of tightening the limits by the predicted peaks' errors after the
#: first solve (:mod:`._peaks`).
MAX_TIGHTENING = 1
#: A predicted peak plus its error counts as over a limit beyond this fraction of it
#: (the solver's tolerance on the limit rows).
PEAK_SLACK = 1e-6


@dataclass(frozen=True)
class _Solved:
    """The update's last QP round: its QP and aim, solver result, states and command, and prediction."""

    design_qp: DesignQP
    corrected: TrackedOutputs
    result: SolverResult
    tries: tuple[SolveTry, ...]
    states: NDArray[np.float64]
    inputs: NDArray[np.float64]
    command: NDArray[np.float64]
    prediction: tuple[Verification, NDArray[np.float64], NDArray[np.float64]]
    errors: dict[str, float]


def update(
    problem: Problem,
    run: tuple[NDArray[np.float64], Any, Mapping[str, str], Observed],
    aiming: tuple[Target, dict[str, Target]],
    common: dict[str, Any],
    *,
    chain: Chain,
    start: float,
    converged_tolerance: float,
    penalties: tuple[float, float, float],
    say: Callable[[str], None],
) -> IterationResult:
    """Solve the update's QP, its limits lowered by the predicted peaks' errors until
    the predicted peaks plus their errors are within the design limits, then decide.

    ``run`` is the previous command (full scale), the recording, its channel map and the
    run against the plant model; ``aiming`` the target aimed at and every target reported."""
    previous, observed = run[0], run[3]
    aim, targets = aiming
    model = observed.model
    scaling = Scaling.of(problem, model.kind)  # the design's: the QP at unit record amplitude
    estimate = _change_error(problem, run, common)
    chain_names = tuple(chain.solvers)
    solved = _solve_rounds(
        problem, observed, aim, previous, estimate, scaling, chain, penalties, common, start=start, say=say
    )
    if isinstance(solved, IterationResult):
        return solved
    corrected, new_command = solved.corrected, solved.command
    objective_measured = tracking_objective(corrected, terms(corrected, simulate(model.system, previous), previous))
    objective_predicted = tracking_objective(corrected, terms(corrected, solved.states, solved.inputs))
    change = new_command - previous
    common.update(
        objective_measured=objective_measured,
        objective_predicted=objective_predicted,
        change_error=estimate,
        step_penalty={
            "weight": float(penalties[0]),
            "value": penalties[0] / (change.size - 1) * float(np.sum((change / model.input_scale) ** 2)),
            "rms_change_m": float(np.sqrt(np.mean(change**2))),
        },
    )
    improvement = (objective_measured - objective_predicted) / objective_measured
    converged = False
    (verification, predicted_x, predicted_a), errors = solved.prediction, solved.errors
    if improvement <= converged_tolerance:
        # Nothing to gain: the previous command is kept if it keeps the margin (as the run
        # measured it after a full-scale run; as predicted after a trial), else the update
        # (within the tolerance) is taken for the margin it restores. An update worse beyond
        # the tolerance than a command measured within the margin leaves that command the
        # best known: kept too (its replay's peaks are the run's, not a prediction's).
        kept = predict(problem, observed, previous)
        kept_errors = peak_errors(previous, previous, estimate, post_steps=post_roll_steps(problem, model, True))
        if _keeps_the_margin(problem, common, kept[0], kept_errors) and (
            improvement >= -converged_tolerance or common["run_scale"] == 1.0
        ):
            converged = True
            new_command, (verification, predicted_x, predicted_a), errors = previous, kept, kept_errors
            if common["run_scale"] == 1.0:
                # Replayed, its peaks are the run's as recorded, within the guard's noise allowance.
                check = common["run_check"]
                errors = {
                    name: max(check.peaks[key] + check.allowance[key] - verification.peaks[key], 0.0)
                    for name, key in LIMIT_KEYS.items()
                }
    _predicted(common, verification, predicted_x, predicted_a, errors, targets, aim)
    return _decide(
        problem,
        common,
        improvement,
        converged_tolerance,
        converged,
        design=(
            model,
            solved.design_qp,
            solved.result,
            verification,
            new_command,
            predicted_x,
            predicted_a,
            aim,
            scaling,
        ),
        tries=solved.tries,
        chain_names=chain_names,
        say=say,
    )


def _change_error(
    problem: Problem, run: tuple[NDArray[np.float64], Any, Mapping[str, str], Observed], common: dict[str, Any]
) -> ChangeError:
    """The run's estimate of a change's model error (:func:`._peaks.change_error`)."""
    previous, measured, mapping, observed = run
    fine_error = fine_run_error(
        measured,
        mapping,
        observed.model,
        common["run_scale"] * previous,
        observed.limit_error,
        delay=common["delay"],
        run_scale=common["run_scale"],
        time_step=problem.design.time_step,
    )
    return change_error(
        fine_error,
        previous,
        _run_noise(measured, mapping, common["delay"], problem),
        post_steps=post_roll_steps(problem, observed.model, True),
        run_scale=common["run_scale"],
        estimated_flow="flow" not in mapping,
        flow_capacity=problem.shaker.flow,
    )


def _solve_rounds(
    problem: Problem,
    observed: Observed,
    aim: Target,
    previous: NDArray[np.float64],
    estimate: ChangeError,
    scaling: Scaling,
    chain: Chain,
    penalties: tuple[float, float, float],
    common: dict[str, Any],
    *,
    start: float,
    say: Callable[[str], None],
) -> _Solved | IterationResult:
    """The QP solved with its limits lowered by the error the previous command's own peaks
    would have (the noise term and the run's error between the samples), then (up to
    :data:`MAX_TIGHTENING` more rounds) by each limit's whole error where the predicted
    peak plus it exceeds the design limit; a refusal when no round gives a confirmed optimum."""
    model = observed.model
    post_steps = post_roll_steps(problem, model, True)
    design_limits = {name: (1 - problem.design.margin) * value for name, value in _capacities(problem).items()}
    # Known before the solve: the error with no change (the noise term and the run's own error
    # between the samples); the change's part after it, in a second round where needed.
    tightening = peak_errors(previous, previous, estimate, post_steps=post_steps)
    penalty = dict(zip(("change_penalty", "change_smoothing", "roughness"), penalties, strict=True))
    solve_time = 0.0
    all_tries: list[SolveTry] = []
    unit_error = {name: scaling.to_unit(values) for name, values in observed.limit_error.items()}
    for round_ in range(MAX_TIGHTENING + 1):
        built = time.perf_counter()
        design_qp, corrected = update_qp(
            problem, aim, observed, previous, scaling=scaling, tightening=tightening, **penalty
        )
        qp = design_qp.program(stages=False)  # for its sizes
        say(
            f"built the iteration QP: {qp.n_variables:,} variables, {qp.n_constraints:,} constraints"
            f" ({time.perf_counter() - built:.2f} s)"
        )
        # Everything before the solves (the fit included) is build time.
        common.update(build_time=time.perf_counter() - start - solve_time)
        refined = solve_update(design_qp, unit_error, problem, chain, say)
        result = refined.result
        solve_time += refined.solve_time
        all_tries += refined.tries
        common.update(solve_time=solve_time)
        if result.x is None or result.status is not Status.OPTIMAL or not result.accurate:
            infeasible = result.status is Status.PRIMAL_INFEASIBLE
            return refused(
                common,
                IterationStatus.INFEASIBLE if infeasible else IterationStatus.SOLVER_FAILED,
                "no command keeps the predicted stroke, force and flow (and their errors) within the limits"
                if infeasible
                else f"{result.solver} gave no confirmed optimum ({result.raw_status})",
                0.0,
                keep_times=True,
            )
        states, inputs = scaling.invert(design_qp, result.x)
        new_outputs = states @ model.output_matrix.T + inputs[:, None] * model.feedthrough[:, 0][None, :]
        new_command = new_outputs[:, model.output_names.index("command")]
        prediction = predict(problem, observed, new_command)
        errors = peak_errors(new_command, previous, estimate, post_steps=post_steps)
        over = {
            name: errors[name]
            for name in LIMIT_OUTPUTS
            if prediction[0].peaks[LIMIT_KEYS[name]] + errors[name] > design_limits[name] * (1 + PEAK_SLACK)
        }
        if not over or round_ == MAX_TIGHTENING:
            break
        say(
            "  a predicted peak plus its error exceeds its design limit: lowering "
            + ", ".join(f"{name} by {value / _capacities(problem)[name]:.1%}" for name, value in over.items())
        )
        tightening = {name: max(value, over.get(name, 0.0)) for name, value in tightening.items()}
    return _Solved(design_qp, corrected, result, tuple(all_tries), states, inputs, new_command, prediction, errors)


def _keeps_the_margin(
    problem: Problem, common: dict[str, Any], verification: Verification, errors: dict[str, float]
) -> bool:
    """Whether the previous command's peaks are within the design limits: as measured (less the
    guard's noise allowance) after a full-scale run, as predicted with their errors after a trial."""
    limits = common["limits"]
    margin = problem.design.margin
    if common["run_scale"] == 1.0:
        check = common["run_check"]
        return all(check.peaks[key] - check.allowance[key] <= limits[key] * (1 - margin) * (1 + 1e-3) for key in limits)
    return all(  # every limit the prediction checks, the building's too (no carried error there)
        verification.peaks[key] + errors.get(output_of_key(key), 0.0)
        <= verification.limits[key] * (1 - margin) * (1 + 1e-3)
        for key in verification.limits
    )


def _capacities(problem: Problem) -> dict[str, float]:
    return {kind.name: getattr(problem.shaker, kind.source) for kind in SHAKER_KINDS}


def _run_noise(recording: Any, mapping: Mapping[str, str], delay: float, problem: Problem) -> dict[str, float]:
    """Each limited channel's sensor noise at the run's level [SI] (the estimate's for an estimated flow)."""
    limited = {name: mapping[name] for name in LIMIT_OUTPUTS if name in mapping}
    noise = quiet_noise(recording, limited, delay, problem.design.time_step, filtered=False)
    if "flow" not in mapping:
        noise["flow"] = quiet_flow_noise(recording, mapping, delay, problem.shaker)
    return noise


def _predicted(
    common: dict[str, Any],
    verification: Verification,
    predicted_x: NDArray[np.float64],
    predicted_a: NDArray[np.float64],
    errors: dict[str, float],
    targets: dict[str, Target],
    aim: Target,
) -> None:
    """The prediction's entries of the result: floors, NRMS against every target, peaks and their errors."""
    by_target = {
        name: plan_nrms(
            target.problem, target.displacement[1:], predicted_x[1:], target.acceleration[1:], predicted_a[1:]
        )[0]
        if is_plan(target.problem.building)  # a floor's worst tracked point and direction
        else floor_errors(target.displacement[1:], predicted_x[1:], target.acceleration[1:], predicted_a[1:])
        for name, target in targets.items()
    }
    peak_error = {LIMIT_KEYS[name]: value for name, value in errors.items()}
    common.update(
        predicted_displacement=predicted_x,
        predicted_acceleration=predicted_a,
        predicted_nrms=by_target[aim.name],
        predicted_nrms_by_target=by_target,
        predicted_peaks=dict(verification.peaks),
        utilization=dict(verification.utilization),
        predicted_peak_error=peak_error,
        predicted_peak_bound={key: verification.peaks[key] + peak_error[key] for key in peak_error},
    )


def _peaks_line(common: dict[str, Any], verification: Verification, margin: float, measured: bool) -> str:
    limits, bound = common["limits"], common["predicted_peak_bound"]
    if measured:
        return (
            "the run's peaks "
            + ", ".join(f"{key} {common['measured_peaks'][key] / limits[key]:.3f}" for key in limits)
            + " of capacity (the command as played)"
        )
    # A bound on the design limit within the solver's tolerance of it (1e-3) is on it, not over it.
    beyond = [key for key in bound if bound[key] > limits[key] * (1 - margin) * (1 + 1e-3)]
    return (
        "predicted peaks "
        + ", ".join(
            f"{key} {verification.utilization[key]:.3f} (+ {common['predicted_peak_error'][key] / limits[key]:.3f})"
            for key in limits
        )
        + " of capacity (+ the error a played peak may have)"
        + (f"; with its error {', '.join(beyond)} is within capacity but not the {margin:.0%} margin" if beyond else "")
    )


def _decide(
    problem: Problem,
    common: dict[str, Any],
    improvement: float,
    tolerance: float,
    converged: bool,
    *,
    design: tuple[Any, ...],
    tries: tuple[Any, ...],
    chain_names: tuple[str, ...],
    say: Callable[[str], None],
) -> IterationResult:
    """Refused (over a capacity with the peaks' errors, or worse beyond the tolerance),
    converged (within it: the command kept) or updated."""
    model, design_qp, result, verification, command, predicted_x, predicted_a, aim, scaling = design
    limits, bound = common["limits"], common["predicted_peak_bound"]
    margin = problem.design.margin
    solve_time = common["solve_time"]
    over = [key for key in bound if bound[key] > limits[key] * (1 + PEAK_SLACK)]
    # Kept after a full-scale run, the command's peaks are the ones the run measured
    # (and its guard passed); after a trial, they are predicted like an update's.
    measured_already = converged and common["run_scale"] == 1.0
    if not measured_already and (not verification.within_limits or over):
        worst = max(bound, key=lambda key: bound[key] / limits[key])
        return refused(
            common,
            IterationStatus.LIMITS_EXCEEDED,
            f"the new command's predicted {worst} reaches {verification.utilization[worst]:.3f} of its limit, with"
            f" its error {bound[worst] / limits[worst]:.3f} (t = {verification.peak_times[worst]:.2f} s);"
            " not to be played",
            solve_time,
            keep_times=True,
            keep_prediction=True,
        )
    measured, predicted = common["objective_measured"], common["objective_predicted"]
    if not converged and improvement < -tolerance:
        return refused(
            common,
            IterationStatus.WORSE,
            f"the best update within the limits predicts a larger error than the run measured (objective"
            f" {predicted:.4g} > {measured:.4g}, by more than {tolerance:.1%}); play the previous command again",
            solve_time,
            keep_times=True,
            keep_prediction=True,
        )
    nrms_values = common["predicted_nrms"]
    worst_floor = max((key for key in nrms_values if key[0] == "x"), key=nrms_values.get)
    measured_x = [v for k, v in common["measured_nrms"].items() if k[0] == "x"]
    message = (
        f"iteration {common['iteration']}: "
        + (
            f"converged: the best update predicts objective {predicted:.4g} against the run's {measured:.4g}"
            + (f" (within {tolerance:.1%})" if improvement >= -tolerance else f" (worse by more than {tolerance:.1%})")
            + "; the command is kept. "
            if converged
            else ""
        )
        + f"predicted largest displacement NRMS {nrms_values[worst_floor]:.4f} ({worst_floor})"
        + (f", measured {max(measured_x):.4f}" if measured_x else "")
        + f" against {aim.description}; "
        + _peaks_line(common, verification, margin, measured_already)
    )
    say(message)
    fit = common["plant_fit"]
    design_result = as_design(
        problem,
        model,
        design_qp,
        result,
        verification,
        command,
        predicted_x,
        predicted_a,
        aim.displacement,
        aim.acceleration,
        nrms_values,
        predicted,
        common["build_time"],
        solve_time,
        message,
        scaling=scaling,
        tries=tries,
        chain=chain_names,
        notes=(
            *(() if fit is None else (fit.message,)),
            f"aimed at {aim.description}",
            *(("converged: the previous command kept",) if converged else ()),
        ),
    )
    return IterationResult(
        status=IterationStatus.CONVERGED if converged else IterationStatus.UPDATED,
        message=message,
        command=command,
        design=design_result,
        **common,
    )
