"""The nonlinear design's front door, :func:`design_nonlinear`: the target, the linear design it starts
from, the SCP loop (:mod:`._scp`) and the verification through the independent integrator."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError
from ...limits import limit_key
from ...nonlinear import NonlinearModel, NonlinearResponse, nonlinear_coupled_model, play_nonlinear, play_reference
from ...problem import Problem
from ...solvers import available_solvers
from .._pipeline import intersample_tolerance
from .._result import CommandDesign
from ..verify import PEAK_TOLERANCE
from ._result import NonlinearDesign
from ._scp import Plant, ScpOutcome, run_scp
from ._setup import check_problem, limit_rows, objective_of, state_scale, target_response

__all__ = ["design_nonlinear"]

#: A hysteresis model's amplitude ratio beyond which a design at another amplitude extrapolates [-].
EXTRAPOLATION_RATIO = 1.25


def design_nonlinear(
    problem: Problem,
    *,
    solver: str | None = None,
    tolerance: float = 1e-2,
    max_steps: int = 12,
    substeps: int | None = None,
    linear: CommandDesign | None = None,
    progress: Callable[[str], None] | None = None,
) -> NonlinearDesign:
    """Design the command for a building with hysteretic stories (``[building.hysteresis]``) by
    sequential convex programming (:mod:`._scp`), starting from the linear design.

    The target is the yielding building's own base-excitation response (:func:`lsss_opt.nonlinear.
    play_nonlinear`, twice ``substeps`` a step). The result is verified by playing the command through
    the coupled nonlinear model with scipy's ``solve_ivp`` (:func:`~lsss_opt.nonlinear.play_reference`)
    on ``design.fine_factor`` points a step, over the post-roll too: a peak over its capacity means no
    command (status ``limits_exceeded``).

    Parameters
    ----------
    problem
        A problem with ``problem.hysteresis``.
    solver
        The QP backend of every step (default: clarabel where installed, else the first available).
    tolerance
        Stop when a step, or the QP's prediction, lowers the merit by less than this share of it [-].
    max_steps
        At most this many steps taken.
    substeps
        Integration steps a design step of the package's integrator (ETDRK4), its points between
        samples where the QP holds the limits; default ``design.fine_factor``, the verification's grid.
    linear
        The linear design to start from (made here when not given).
    progress
        Called with a line at each stage.

    Raises
    ------
    InputError
        A problem the nonlinear design does not take (no hysteresis, csi off, ...), a bad setting.
    """
    check_problem(problem)
    substeps = problem.design.fine_factor if substeps is None else substeps
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise InputError("substeps", f"got {substeps!r}; expected a whole number >= 1")
    if not (isinstance(tolerance, float | int) and 0 < tolerance < 1):
        raise InputError("tolerance", f"got {tolerance!r}; expected a fraction in (0, 1)")
    if isinstance(max_steps, bool) or not isinstance(max_steps, int) or max_steps < 0:
        raise InputError("max_steps", f"got {max_steps!r}; expected a whole number >= 0")
    installed = available_solvers()
    backend = solver or next((name for name in ("piqp", "clarabel") if name in installed), installed[0])
    say = progress or (lambda _line: None)
    start = time.perf_counter()
    target = target_response(problem, substeps=2 * substeps)
    if linear is None:
        from ..designer import design_command

        tick = time.perf_counter()
        linear = design_command(replace(problem, hysteresis=None), solver=solver, progress=say)
        linear_time = time.perf_counter() - tick
    else:
        linear_time = linear.build_time + linear.solve_time + linear.verify_time
    model = _model(problem)
    objective = objective_of(problem, model, target)
    limits, capacities = limit_rows(problem, model, linear)
    settings = problem.design
    n_steps = target.time.size - 1
    post_steps = int(np.ceil(settings.post_roll / settings.time_step))
    plant = Plant(
        model, objective, limits,
        time_step=settings.time_step, n_steps=n_steps, post_steps=post_steps, substeps=substeps,
        allowance=intersample_tolerance(problem),
    )  # fmt: skip
    first = np.asarray(linear.command, dtype=float).reshape(n_steps + 1, -1)
    outcome = run_scp(
        plant, first,
        state_scale=state_scale(model, target), end_at_rest=settings.end_at_rest,
        tolerance=float(tolerance), max_steps=max_steps, solver=backend, say=say,
    )  # fmt: skip
    say("verifying: the command through the nonlinear coupled model with solve_ivp, between samples too")
    return _verified(problem, model, plant, target, outcome, linear, capacities, start, linear_time, tolerance)


def _model(problem: Problem) -> NonlinearModel:
    assert problem.hysteresis is not None
    return nonlinear_coupled_model(
        problem.building,
        problem.hysteresis,
        problem.shakers,
        shaker_floor=problem.shaker_floors,
        pade_order=problem.design.pade_order,
    )


def _play(
    problem: Problem, model: NonlinearModel, plant: Plant, command: NDArray[np.float64], *, independent: bool = True
) -> dict[str, Any]:
    """The command through solve_ivp (the verification), or through the package's integrator at twice the
    design's substeps (the linear design's comparison, which no verdict rests on)."""
    factor = problem.design.fine_factor
    extended = plant.extended(command)
    if independent:
        times, outputs = play_reference(model, extended, problem.design.time_step, fine_factor=factor, rtol=1e-8)
    else:
        response = play_nonlinear(model, extended, problem.design.time_step, substeps=factor)
        times, outputs = response.fine_time, response.fine_outputs
    return {"time": times, "fine": outputs, "samples": {name: values[::factor] for name, values in outputs.items()}}


def _nrms(played: dict[str, Any], target: NonlinearResponse, n_floors: int) -> dict[str, float]:
    n = target.time.size
    out = {}
    for i in range(n_floors):
        name = f"x{i + 1}"
        reference = target.outputs[name]
        error = played["samples"][name][:n] - reference
        out[name] = float(np.sqrt(np.sum(error**2) / np.sum(reference**2)))
    return out


def _verified(problem, model, plant, target, outcome: ScpOutcome, linear, capacities, start, linear_time, tolerance):
    n = problem.building.n_floors
    hysteresis = problem.hysteresis
    played = _play(problem, model, plant, outcome.command)
    baseline = _play(
        problem, model, plant, np.asarray(linear.command, dtype=float).reshape(outcome.command.shape), independent=False
    )
    peaks, within = {}, True
    heights = problem.limits.story_heights
    for limit in plant.limits:
        name = limit.name
        if name.startswith("drift_ratio"):
            story = int(name[len("drift_ratio") :])
            values = played["fine"][f"drift{story}"] / heights[story - 1]
        else:
            values = played["fine"][name]
        peaks[limit_key(name)] = float(np.max(np.abs(values)))
        within &= peaks[limit_key(name)] <= capacities[name] * (1 + PEAK_TOLERANCE)
    n_target = target.time.size
    drift = {f"drift{i + 1}": float(np.max(np.abs(played["samples"][f"drift{i + 1}"]))) for i in range(n)}
    target_drift = {f"drift{i + 1}": float(np.max(np.abs(target.outputs[f"drift{i + 1}"]))) for i in range(n)}
    residual = {f"drift{i + 1}": float(played["samples"][f"drift{i + 1}"][-1]) for i in range(n)}
    target_residual = {f"drift{i + 1}": float(target.outputs[f"drift{i + 1}"][-1]) for i in range(n)}
    ductility, loops = {}, {}
    for j, story in enumerate(hysteresis.stories):
        key = f"story{story + 1}"
        ductility[key] = target_drift[f"drift{story + 1}"] / float(hysteresis.yield_drift[j])
        loops[key] = {
            "target_drift": target.outputs[f"drift{story + 1}"],
            "target_force": target.outputs[f"story_force{story + 1}"],
            "drift": played["samples"][f"drift{story + 1}"][:n_target],
            "force": played["samples"][f"story_force{story + 1}"][:n_target],
        }
    amplitude = max(float(np.sqrt(np.mean(target.outputs[f"drift{i + 1}"] ** 2))) for i in range(n))
    notes = _amplitude_notes(hysteresis.amplitude, amplitude)
    nrms, nrms_linear = _nrms(played, target, n), _nrms(baseline, target, n)
    taken = sum(step.accepted for step in outcome.steps)
    command = outcome.command[:, 0] if outcome.command.shape[1] == 1 else outcome.command
    if not within:
        status, message = (
            "limits_exceeded",
            "the command exceeds a capacity on the nonlinear model (solve_ivp): no command",
        )
        command = None
    else:
        how = "converged" if outcome.converged else f"not converged: {outcome.failure}"
        status, message = (
            "verified",
            (
                f"verified within limits on the model (the yielding building and its shakers, solve_ivp on the"
                f" fine grid and the post-roll; not on other plants) after {taken} SCP step(s), {how}; largest floor"
                f" NRMS {max(nrms.values()):.3f} (the linear design's {max(nrms_linear.values()):.3f})"
            ),
        )
    return NonlinearDesign(
        status=status,
        message=message,
        time=target.time,
        command=command,
        steps=outcome.steps,
        converged=outcome.converged,
        tolerance=float(tolerance),
        design_time=time.perf_counter() - start,
        linear_time=linear_time,
        nrms=nrms,
        nrms_linear=nrms_linear,
        peaks=peaks,
        limits={limit_key(name): value for name, value in capacities.items()},
        drift_peaks=drift,
        target_drift_peaks=target_drift,
        residual_drifts=residual,
        target_residual_drifts=target_residual,
        ductility=ductility,
        loops=loops,
        amplitude=amplitude,
        notes=notes,
        linear=linear,
        predicted={name: values[:n_target] for name, values in played["samples"].items()},
    )


def _amplitude_notes(identified: float | None, amplitude: float) -> tuple[str, ...]:
    if identified is None:
        return ()
    ratio = amplitude / identified
    if ratio > EXTRAPOLATION_RATIO or ratio < 1.0 / EXTRAPOLATION_RATIO:
        return (
            f"extrapolates: the hysteresis model was identified at an RMS drift of {identified * 1e3:.3g} mm,"
            f" this design is at {amplitude * 1e3:.3g} mm ({ratio:.2f} times)",
        )
    return (f"within the identified amplitude: RMS drift {amplitude * 1e3:.3g} mm, model's {identified * 1e3:.3g} mm",)
