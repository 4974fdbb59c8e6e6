"""The robust design: one command for every model of an uncertainty set.

Each scenario's design QP (:func:`~._qp.build_qp`, its own coupled model,
reference and limit rows) is kept as it is and the scenarios are stacked
block-diagonally, their input columns shared: the variables are the command
:math:`\\hat u_0..\\hat u_N` once and every scenario's own states,

.. math::

    \\min_{u, z^{(1..S)}} \\; \\frac1S \\sum_{s=1}^{S} J_s(z^{(s)}, u) \\quad\\text{(mean)}
    \\qquad\\text{or}\\qquad \\min_{u, z, t}\\; t + R(u) \\;\\text{ s.t. }\\; E_s(z^{(s)}, u) \\le t
    \\quad\\text{(worst)},

subject to every scenario's dynamics, end conditions and stroke, force and flow
limits at the samples, over the post-roll and at inter-sample points: those the
nominal design alone needs, seeded on every scenario before the first round
(:func:`_seed_intersample`), and those each scenario's own refinement adds
(:func:`~._setup.intersample_violations` on each scenario's solution, as the
nominal design does). :math:`J_s = E_s + R` is the
nominal design's objective on scenario s: its weighted squared normalised
tracking errors :math:`E_s` against its own base-excitation response and the
command-only regularisation and smoothing :math:`R`. The worst case is a
second-order-cone program (:mod:`._socp`, Clarabel). By default the mean-objective
QP is solved in the command alone (:mod:`._reduced`: every scenario's states eliminated
through its own dynamics rows, the point confirmed by our residuals on the stacked QP, else the
solver chain takes the round); an explicit ``solver``, the worst case and a dense Hessian past
:data:`DENSE_COLUMNS` or the memory budget solve the stacked QP. The command is then
played through every scenario's continuous model (:func:`~.verify.verify_command`)
and is ``verified`` only if every peak on every scenario is within its limit.

With k shakers (``[[shakers]]``) the shared columns are all k commands
(:meth:`~lsss_opt.lifted.Lifting.input_matrix`), every scenario perturbs every shaker
alike (:mod:`lsss_opt.problem`) and holds each shaker's own stroke, force and flow
limits (``stroke1``, ``force1``, ..., the model's ``limit_outputs``) at the samples and
between them; the worst case's tracking factor carries the k feedthroughs; each
scenario's verification plays the (N+1, k) command with every shaker on its floor, and
its utilisation is keyed per shaker (``shaker1.stroke_m``, ...) as the rest of the design.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError
from ...model import build_design_model
from ...problem import Problem, Scenario, UncertaintySet, describe
from ...solvers import SolverResult, Status, WarmStart, confirms, solve_qp
from .. import _setup
from .._finish import finish, inaccurate
from .._pipeline import (
    Refined,
    Scaling,
    built_line,
    intersample_tolerance,
    replay,
    replay_nrms,
    solve_and_refine,
    verdict,
)
from .._qp import BASE_MEMORY, DesignQP, auto_segment, estimate_memory
from .._result import CommandDesign, DesignStatus, SolveTry
from .._solve import RoundOutcome, attempts, polish_round, solver_chain
from ..verify import Verification
from ._result import RobustSummary, ScenarioOutcome
from ._stacked import (
    StackedIntersample,
    StackedQP,
    _build_parts,
    _seed_intersample,
    _symmetric,
    problem_scenarios,
)

__all__ = ["design_robust", "robust_memory"]


def robust_memory(problem: Problem, n_scenarios: int, n_states: int) -> int:
    """Estimated peak memory of a robust design [bytes]: every scenario's QP, one interpreter."""
    n_steps = problem.ground_motion.n_samples - 1
    segment = problem.design.segment or auto_segment(n_states)
    post_steps = int(np.ceil(problem.design.post_roll / problem.design.time_step))
    one = estimate_memory(n_steps, n_states, segment=segment, post_steps=post_steps) - BASE_MEMORY
    return int(n_scenarios * one + BASE_MEMORY)


def _check_memory(problem: Problem, uncertainty: UncertaintySet) -> int:
    nominal = build_design_model(problem)
    delays = [r for r in uncertainty.ranges if r.name == "delay"]
    n_states = nominal.system.n_states
    if delays and delays[0].high > 0:  # a scenario's delay gives every shaker without one its Padé states
        n_states += problem.design.pade_order * sum(1 for shaker in problem.shakers if shaker.delay == 0)
    count = uncertainty.n_scenarios
    estimate = robust_memory(problem, count, n_states)
    budget = _setup.MEMORY_SHARE * _setup.available_memory()
    if estimate <= budget:
        return estimate
    one = robust_memory(problem, 1, n_states) - BASE_MEMORY
    fitting = max(0, int((budget - BASE_MEMORY) // max(one, 1)))
    raise InputError(
        "design.uncertainty.scenarios",
        f"got {count:,} scenarios ({uncertainty.sampling}): the robust QP would need about {estimate / 2**30:,.1f} GiB"
        f" and {budget / 2**30:,.1f} GiB is available; expected at most {fitting:,} scenarios at this time step",
    )


#: The QP in the command alone factors a dense (N + 1) k square Hessian, O(((N + 1) k)^3): about 1.2 s
#: at 3,619 columns and 8 s at 7,238 here, against the stacked QP's O(N) interior point; past this many
#: columns the stacked QP is solved instead.
DENSE_COLUMNS = 12_000


def _dense_fits(problem: Problem, stacked_memory: int) -> bool:
    """Whether the QP in the command alone is worth it and fits: its columns at most
    :data:`DENSE_COLUMNS`, and three dense copies of its Hessian (the Hessian, the copy
    factored, the factor) besides the stacked QP within the design's memory budget."""
    columns = problem.ground_motion.n_samples * problem.n_shakers  # (N + 1) k
    dense = 3 * 8 * columns**2
    budget = _setup.MEMORY_SHARE * _setup.available_memory()
    return columns <= DENSE_COLUMNS and stacked_memory + dense <= budget


def design_robust(
    problem: Problem,
    uncertainty: UncertaintySet,
    *,
    solver: str | None = None,
    progress: Callable[[str], None] | None = None,
    **settings: Any,
) -> CommandDesign:
    """One command for every scenario of ``uncertainty`` (see the module docstring).

    Called by :func:`~lsss_opt.design.design_command` when the problem has a
    ``[design.uncertainty]`` table or an ``uncertainty`` is passed to it.

    Returns
    -------
    CommandDesign
        The nominal scenario's responses, NRMS and command; ``peaks``,
        ``utilization`` and ``status`` over every scenario (the worst);
        ``scenarios`` with each one's values, utilisation and NRMS.
    """
    if problem.design.objective != "tracking" or not problem.design.csi:
        raise InputError("design.uncertainty", "a robust design needs csi = true and the tracking objective")
    chain_names = _chain(solver, settings, uncertainty.robust)
    say = progress or (lambda _line: None)
    start = time.perf_counter()
    memory = _check_memory(problem, uncertainty)
    scenarios = problem_scenarios(problem, uncertainty)
    say(
        f"robust design over {len(scenarios)} scenarios ({uncertainty.sampling}, objective the {uncertainty.robust}"
        f" of their tracking errors): " + ", ".join(r.name for r in uncertainty.ranges)
    )
    parts, problems, references, nominal_model, scaling = _build_parts(problem, scenarios)
    worst = uncertainty.robust == "worst"
    # The reduced QP's rounds reuse its factor and rows, so seeding (which saves the stacked QP's
    # costly interior point a round) is only for the solver chain.
    in_command_alone = not worst and solver is None and not settings and _dense_fits(problem, memory)
    if not in_command_alone:
        _seed_intersample(parts, problem, say)
    stacked = StackedQP(parts, uncertainty.scenario_weights())
    if worst:
        from ._socp import WorstCaseProgram

        program: Any = WorstCaseProgram(stacked, [tracked for _, tracked in references])
    else:
        program = stacked
    build_time = time.perf_counter() - start
    qp = stacked.program()
    say(built_line("robust QP", qp, stacked.n_steps, build_time, memory, f"{len(parts)} scenarios, "))
    reduced = _reduced(stacked, say) if in_command_alone else None

    def solve_round(number: int, _warm: WarmStart | None) -> RoundOutcome:
        if worst:
            return program.solve_round(number, say, settings)
        if reduced is not None:
            return _solve_round_reduced(reduced, stacked, chain_names, settings, number, say)
        return _solve_round(program, chain_names, settings, number, say)

    def polish(result: SolverResult, number: int, tries: list[SolveTry]) -> SolverResult:
        if worst or result.solver == "reduced":  # the reduced QP's point is its exact optimum already
            return result
        return polish_round(stacked.program(), result, number, tries, say, " on any scenario")

    refined = solve_and_refine(
        StackedIntersample(
            stacked,
            fine_factor=problem.design.fine_factor,
            tolerance=intersample_tolerance(problem),
        ),
        solve_round=solve_round,
        max_refinements=problem.design.max_refinements,
        say=say,
        polish=polish,
        carry_warm=False,
    )
    return _finish(
        problem,
        problems,
        scenarios,
        uncertainty,
        stacked,
        refined,
        references,
        nominal_model,
        scaling,
        say,
        build_time=build_time,
        extra={"solver_chain": tuple(chain_names), "memory_estimate": memory},
    )


def _reduced(stacked: StackedQP, say: Callable[[str], None]) -> Any:
    """The stacked QP in the command alone (:mod:`._reduced`), or None where it does not apply."""
    from ._reduced import ReducedQP

    start = time.perf_counter()
    try:
        reduced = ReducedQP(stacked)
    except ValueError as error:
        say(f"  the stacked QP is solved as it stands: {error}")
        return None
    say(f"  the mean objective in the command alone: {time.perf_counter() - start:.2f} s")
    return reduced


def _solve_round_reduced(
    reduced: Any,
    stacked: StackedQP,
    names: list[str],
    settings: dict[str, Any],
    round_number: int,
    say: Callable[[str], None],
) -> RoundOutcome:
    """The reduced QP first (:mod:`._reduced`); its point is kept only if our residuals
    on the stacked QP confirm it, else the round goes to the solver chain (:func:`_solve_round`)."""
    from ._reduced import NAME

    qp = stacked.program()
    row_maps = stacked.rows()[3]  # the rows program() stacked, kept until a scenario gains rows
    say(f"solving the robust QP in the command alone (round {round_number})...")
    reduced.prepare(qp, row_maps)  # the stacked QP as it stands, inter-sample rows included
    solved = reduced.solve(say, reduced.working)
    if solved is not None:
        result, working = solved
        result = result.checked(qp)
        checked = result.verdict
        confirmed = result.accurate
        say(
            f"  {result.raw_status}, {result.solve_time:.2f} s; on the stacked QP: primal {checked['primal']:.1e},"
            f" stationarity {checked.get('stationarity', float('nan')):.1e}"
        )
        entry = SolveTry.of(
            result, round_number=round_number, solver=NAME, settings={}, confirmed=confirmed, residuals=checked
        )
        if confirmed:
            reduced.working = working
            return RoundOutcome(result, True, [entry])
        say("  not confirmed by our residuals on the stacked QP: the solver chain takes the round")
        fallback = _solve_round(stacked, names, settings, round_number, say)
        return RoundOutcome(fallback.result, fallback.confirmed, [entry, *fallback.tries])
    return _solve_round(stacked, names, settings, round_number, say)


def _solve_round(
    stacked: StackedQP, names: list[str], settings: dict[str, Any], round_number: int, say: Callable[[str], None]
) -> RoundOutcome:
    """Each backend once, in order, until one's point is confirmed by our own residuals.

    The stacked QP is degenerate where a limit binds: every scenario's stroke row is nearly
    the same function of the command, so several almost parallel rows are active together.
    Clarabel then often stops at ``AlmostSolved`` (its reduced tolerances) with a point our
    residual check (:meth:`~lsss_opt.solvers.SolverResult.residuals`, primal 1e-5, stationarity
    1e-4) confirms; such a point is kept, and every scenario's verification decides as for any other.
    """
    qp = stacked.program()
    tries: list[SolveTry] = []
    result: SolverResult | None = None
    for name in names:
        for extra in attempts(name, settings):  # the designer's fast settings, the defaults, the rescue
            say(f"solving with {name} {extra or ''}(round {round_number})...")
            result = solve_qp(qp, solver=name, **settings, **extra).checked(qp)
            checked = result.verdict
            confirmed = result.status in (Status.OPTIMAL, Status.OPTIMAL_INACCURATE) and result.accurate
            seconds = result.setup_time + result.solve_time
            say(f"  {result.raw_status} after {result.iterations} iterations, {seconds:.2f} s")
            tries.append(
                SolveTry.of(
                    result,
                    round_number=round_number,
                    solver=name,
                    settings=extra,
                    confirmed=confirmed,
                    residuals=checked,
                )
            )
            if confirmed:
                if result.status is not Status.OPTIMAL:
                    say(f"  {result.raw_status}: our residuals confirm the point (primal {checked['primal']:.1e})")
                    result = dataclasses.replace(result, status=Status.OPTIMAL)
                return RoundOutcome(result, True, tries)
    assert result is not None
    return RoundOutcome(result, False, tries)


def _chain(solver: str | None, settings: dict[str, Any], robust: str) -> list[str]:
    from ...solvers import check_solver

    if robust == "worst":
        if solver not in (None, "clarabel"):
            raise InputError(
                "solver",
                f"got {solver!r}; the worst-case robust design is a second-order-cone program, solved by clarabel",
            )
        check_solver("clarabel", settings)
        return ["clarabel"]
    # hpipm needs a stage-wise form; the stacked one has S n_z + 2 states a stage, and its Riccati
    # recursion took 2.3 s an iteration on 8 scenarios of the paper's example (Clarabel 0.8 s).
    return solver_chain(solver, settings, without=("hpipm",))


def _scenario_objective(part: DesignQP, x: NDArray[np.float64]) -> float:
    """:math:`J_s` at scenario s's scaled variables: 2 (1/2 x'Px + q'x) + constant."""
    full = _symmetric(part.hessian)
    return float(x @ (full @ x) + 2.0 * part.linear @ x + part.objective_constant)


def _finish(
    problem: Problem,
    problems: list[Problem],
    scenarios: tuple[Scenario, ...],
    uncertainty: UncertaintySet,
    stacked: StackedQP,
    refined: Refined,
    references: list[tuple[NDArray[np.float64], Any]],
    nominal_model: Any,
    scaling: Scaling,
    say: Callable[[str], None],
    *,
    build_time: float,
    extra: dict[str, Any],
) -> CommandDesign:
    """The nominal scenario's design (:func:`~._finish.finish`), then every other
    scenario verified; the status, peaks and utilisation are the worst over all."""
    nominal_part = stacked.parts[0]
    result = refined.result
    if result.x is None:
        nominal_result = result
    else:
        x0 = stacked.part(result.x, 0)
        objective = _scenario_objective(nominal_part, x0)
        nominal_result = dataclasses.replace(
            result, x=x0, y=None, objective=0.5 * (objective - nominal_part.objective_constant), verdict=None
        )
    design = finish(
        problem,
        nominal_model,
        nominal_part,
        refined,
        scaling,
        references[0][0],
        build_time,
        lambda _line: None,
        extra=extra,
        result=nominal_result,
    )
    intersample = sum(len(part.intersample) for part in stacked.parts)
    solution = None if result.x is None else WarmStart(x=result.x, y=None)
    if design.verification is None:  # no solution: the nominal's failure says why
        say(f"no verified command: {design.message}")
        return dataclasses.replace(design, intersample_constraints=intersample, solution=solution)
    checked = verdict(result, stacked.program)  # on the stacked QP (the worst case's: its SOCP's)
    say(f"verifying: playing the command through {len(scenarios)} scenarios' continuous coupled models...")
    verify_start = time.perf_counter()
    outcomes = [_outcome(scenarios[0], design.verification, design.nrms, uncertainty, nominal_part, nominal_result.x)]
    for scenario, scenario_problem, part in zip(scenarios[1:], problems[1:], stacked.parts[1:], strict=True):
        verification = replay(problem, design.command, building=scenario.building, shakers=scenario.shakers)
        nrms = replay_nrms(scenario_problem, verification, problem.ground_motion.acceleration)[0]
        outcomes.append(
            _outcome(scenario, verification, nrms, uncertainty, part, stacked.part(result.x, scenario.index))
        )
    verify_time = design.verify_time + time.perf_counter() - verify_start
    peaks, peak_times, utilization = _worst(outcomes)
    status, message = _robust_verdict(design, result, checked, outcomes, utilization)
    say(message)
    objectives = np.array([outcome.objective for outcome in outcomes])
    summary = RobustSummary(
        uncertainty=uncertainty,
        outcomes=tuple(outcomes),
        objective=float(
            np.max(objectives) if uncertainty.robust == "worst" else objectives @ uncertainty.scenario_weights()
        ),
    )
    return dataclasses.replace(
        design,
        status=status,
        message=message,
        peaks=peaks,
        peak_times=peak_times,
        utilization=utilization,
        residuals=checked,
        verify_time=verify_time,
        intersample_constraints=intersample,
        solution=solution,
        objective=summary.objective,
        scenarios=summary,
        notes=(*design.notes, f"robust over {len(outcomes)} scenarios ({uncertainty.sampling}, {uncertainty.robust})"),
    )


def _worst(
    outcomes: list[ScenarioOutcome],
) -> tuple[dict[str, float], dict[str, float], dict[str, float]]:
    """Each limit's worst peak over the scenarios [SI], its time [s] and its utilisation [-]."""
    peaks, peak_times, utilization = {}, {}, {}
    for key in outcomes[0].utilization:  # stroke_m, ... or shaker1.stroke_m, ... with several shakers
        worst = max(outcomes, key=lambda outcome: outcome.utilization[key])
        utilization[key] = worst.utilization[key]
        peaks[key] = worst.peaks[key]
        peak_times[key] = worst.peak_times[key]
    return peaks, peak_times, utilization


def _robust_verdict(
    design: CommandDesign,
    result: SolverResult,
    checked: dict[str, float],
    outcomes: list[ScenarioOutcome],
    utilization: dict[str, float],
) -> tuple[DesignStatus, str]:
    """The nominal scenario's verdict, unless our residuals on the stacked QP refuse its optimum
    or a scenario exceeds a limit; the sentence that says so."""
    exceeded = [outcome for outcome in outcomes if not outcome.within_limits]
    if not confirms(checked):
        return DesignStatus.INACCURATE, inaccurate(result, checked, " of the robust QP")
    if design.status is not DesignStatus.VERIFIED:
        return design.status, design.message
    if exceeded:
        first = exceeded[0]
        key = max(first.utilization, key=first.utilization.get)
        return DesignStatus.LIMITS_EXCEEDED, (
            f"{len(exceeded)} of {len(outcomes)} scenarios exceed a limit: on {first.label}"
            f" ({first.description}) {key} at {first.utilization[key]:.3f} of its limit; the command must not be played"
        )
    return DesignStatus.VERIFIED, (
        f"verified on all {len(outcomes)} scenarios: every peak within its limit on the fine grid (worst "
        + ", ".join(f"{key} {value:.3f}" for key, value in utilization.items())
        + " of capacity)"
    )


def _outcome(
    scenario: Scenario,
    verification: Verification,
    nrms: dict[str, float],
    uncertainty: UncertaintySet,
    part: DesignQP,
    x: NDArray[np.float64] | None,
) -> ScenarioOutcome:
    return ScenarioOutcome(
        index=scenario.index,
        label=scenario.label,
        values=dict(scenario.values),
        description=describe(scenario.values, uncertainty.ranges),
        peaks=dict(verification.peaks),
        peak_times=dict(verification.peak_times),
        utilization=dict(verification.utilization),
        within_limits=verification.within_limits,
        nrms=dict(nrms),
        objective=float("nan") if x is None else _scenario_objective(part, x),
    )
