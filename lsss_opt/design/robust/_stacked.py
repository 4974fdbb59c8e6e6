"""The robust design's stacked QP: every scenario's design QP, the command's columns shared.

:class:`StackedQP` keeps each scenario's :func:`~._qp.build_qp` as it is and stacks them
block-diagonally, their input columns shared (the variables are the command once and every
scenario's own states); :func:`build_stacked` builds it for a problem and an uncertainty set
as :func:`~._design.design_robust` does, and :func:`_seed_intersample` constrains every
scenario at the inter-sample points the nominal design alone needs.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ...model import build_design_model, reference_outputs
from ...problem import Problem, Scenario, UncertaintySet, build_scenarios
from ...solvers import QuadraticProgram
from .. import _setup
from .._pipeline import Intersample, Scaling, intersample_tolerance, solve_and_refine
from .._qp import DesignQP, build_qp, build_tracked_outputs

__all__ = ["StackedIntersample", "StackedQP", "build_stacked"]


class StackedQP:
    """Every scenario's :class:`~._qp.DesignQP` in one QP, the command's columns shared.

    Global variables: the (N + 1) k scaled inputs of the k commands (one a shaker,
    :meth:`~lsss_opt.lifted.Lifting.input_matrix` row by row, scenario 0's scaling),
    then each scenario's other columns in turn. Scenario s's scaled variables are
    :math:`x_s = E_s x` (:meth:`part`). Rows on the command alone (at rest at the
    start and end, a rate bound) are kept once, from scenario 0.

    Parameters
    ----------
    parts
        One design QP a scenario, scenario 0 (the nominal) first; same N.
    weights
        Of each scenario's objective in the mean [-], summing to 1 (default: equal).
    """

    def __init__(self, parts: list[DesignQP], weights: NDArray[np.float64] | None = None) -> None:
        self.parts = parts
        count = len(parts)
        self.weights = np.full(count, 1.0 / count) if weights is None else np.asarray(weights, dtype=float)
        n_steps = parts[0].n_steps
        n_commands = parts[0].lifting.n_inputs
        #: Shared columns: every command's N + 1 samples.
        self.n_inputs = (n_steps + 1) * n_commands
        maps: list[tuple[NDArray[np.float64], NDArray[np.int64]]] = []
        self.shared: list[NDArray[np.bool_]] = []
        #: Each scenario's own (non-input) stacked columns.
        self.own_columns: list[NDArray[np.int64]] = []
        reference_scale = None
        offset = self.n_inputs
        for part in parts:
            if part.n_steps != n_steps or part.lifting.n_inputs != n_commands:
                raise ValueError("every scenario's QP must have the same N and the same commands")
            n_vars = part.lifting.n_variables
            inputs = part.lifting.input_matrix().ravel()  # step by step, each step's k commands
            is_input = np.zeros(n_vars, dtype=bool)
            is_input[inputs] = True
            scale = part.variable_scale[inputs]
            reference_scale = scale if reference_scale is None else reference_scale
            columns = np.empty(n_vars, dtype=np.int64)
            values = np.ones(n_vars)
            columns[inputs] = np.arange(self.n_inputs)
            values[inputs] = reference_scale / scale  # u = scale_s x_s = scale_0 x
            own = np.flatnonzero(~is_input)
            columns[own] = offset + np.arange(own.size)
            self.own_columns.append(offset + np.arange(own.size))
            offset += own.size
            maps.append((values, columns))
            self.shared.append(is_input)
        self.n_variables = offset
        self.selectors = [
            sp.csr_array((values, (np.arange(values.size), columns)), shape=(values.size, offset))
            for values, columns in maps
        ]
        self._objective: tuple[sp.csc_array, NDArray[np.float64]] | None = None
        self._rows: tuple[tuple[int, ...], Any] | None = None

    @property
    def n_steps(self) -> int:
        """N."""
        return self.parts[0].n_steps

    def part(self, x: NDArray[np.float64], index: int) -> NDArray[np.float64]:
        """Scenario ``index``'s scaled variables from the stacked ones."""
        return self.selectors[index] @ x[: self.n_variables]

    def objective(self) -> tuple[sp.csc_array, NDArray[np.float64]]:
        """The (weighted) mean objective: upper-triangular :math:`P` and :math:`q`."""
        if self._objective is None:
            hessian = sp.csc_array((self.n_variables, self.n_variables))
            linear = np.zeros(self.n_variables)
            for part, selector, weight in zip(self.parts, self.selectors, self.weights, strict=True):
                full = _symmetric(part.hessian)
                hessian = hessian + weight * (selector.T @ full @ selector)
                linear += weight * (selector.T @ part.linear)
            self._objective = (sp.csc_array(sp.triu(hessian, format="csc")), linear)
        return self._objective

    def rows(self) -> tuple[sp.csc_array, NDArray[np.float64], NDArray[np.float64], list[NDArray[np.int64]]]:
        """Every scenario's rows (inter-sample ones included) on the stacked variables, and for each
        scenario the stacked row of each of its rows (-1: dropped, a row on the command alone)."""
        key = tuple(len(part.intersample) for part in self.parts)  # rows are only ever added between samples
        if self._rows is not None and self._rows[0] == key:
            return self._rows[1]
        blocks, lower, upper, row_maps = [], [], [], []
        first = 0
        for index, (part, selector, shared) in enumerate(zip(self.parts, self.selectors, self.shared, strict=True)):
            program = part.program(stages=False)
            rows = sp.csr_array(program.A)
            keep = np.arange(rows.shape[0])
            if index > 0:
                on_own = sp.csr_array(rows[:, np.flatnonzero(~shared)])
                keep = np.flatnonzero(np.diff(on_own.indptr) > 0)  # rows on the command alone are scenario 0's
                rows = rows[keep]
            row_map = np.full(program.A.shape[0], -1, dtype=np.int64)
            row_map[keep] = first + np.arange(keep.size)
            first += keep.size
            row_maps.append(row_map)
            blocks.append(rows @ selector)
            lower.append(program.l[keep])
            upper.append(program.u[keep])
        matrix = sp.csc_array(sp.vstack(blocks, format="csc"))
        stacked = (matrix, np.concatenate(lower), np.concatenate(upper), row_maps)
        self._rows = (key, stacked)
        return stacked

    def program(self) -> QuadraticProgram:
        """The mean-objective QP as it stands (no stage-wise form: ``hpipm`` is not used)."""
        hessian, linear = self.objective()
        rows, lower, upper, _ = self.rows()
        return QuadraticProgram(P=hessian, q=linear, A=rows, l=lower, u=upper)


def _symmetric(upper: sp.csc_array) -> sp.csc_array:
    """The full symmetric matrix of an upper triangle."""
    return sp.csc_array(upper + upper.T - sp.diags(upper.diagonal()))


def _build_parts(
    problem: Problem, scenarios: tuple[Scenario, ...]
) -> tuple[list[DesignQP], list[Problem], list[tuple[NDArray[np.float64], Any]], Any, Scaling]:
    """Every scenario's design QP at the nominal's record amplitude, smoothing scale and limits;
    their problems, (reference, tracked outputs), the nominal model and the scaling."""
    nominal_model = build_design_model(problem)
    nominal_reference = reference_outputs(problem)
    scaling = Scaling.of(problem, nominal_model.kind, nominal_reference)
    smoothing_scale = scaling.smoothing(problem)
    capacities = _setup.shaker_capacities(problem)
    post_steps = _setup.post_roll_steps(problem, nominal_model, True)
    limits = scaling.limits(problem, capacities, problem.design.command_rate_limit)
    parts, problems, references = [], [], []
    for scenario in scenarios:
        scenario_problem = _scenario_problem(problem, scenario)
        model = nominal_model if scenario.index == 0 else build_design_model(scenario_problem)
        unit, reference = scaling.apply(
            scenario_problem, nominal_reference if scenario.index == 0 else reference_outputs(scenario_problem)
        )
        tracked = build_tracked_outputs(unit, model, reference)
        part = build_qp(
            unit,
            model,
            tracked,
            building_response=reference,
            post_steps=post_steps,
            smoothing_scale=smoothing_scale,
            **limits,
        )
        parts.append(part)
        problems.append(scenario_problem)
        references.append((reference, tracked))
    return parts, problems, references, nominal_model, scaling


def build_stacked(problem: Problem, uncertainty: UncertaintySet) -> StackedQP:
    """The robust mean-objective QP of ``problem`` over ``uncertainty``'s scenarios, as
    :func:`design_robust` builds it before its first round (no inter-sample rows yet)."""
    parts = _build_parts(problem, problem_scenarios(problem, uncertainty))[0]
    return StackedQP(parts, uncertainty.scenario_weights())


def problem_scenarios(problem: Problem, uncertainty: UncertaintySet) -> tuple[Scenario, ...]:
    """The set's scenarios of the problem's building and every one of its shakers, each on its floor."""
    one = problem.n_shakers == 1
    return build_scenarios(
        problem.building,
        problem.shaker if one else problem.shakers,
        uncertainty,
        shaker_floor=problem.shaker_floor if one else problem.shaker_floors,
        pade_order=problem.design.pade_order,
    )


def _seed_intersample(parts: list[DesignQP], problem: Problem, say: Callable[[str], None]) -> int:
    """Constrain, on every scenario, the inter-sample points the nominal design alone needs.

    The nominal QP alone is cheap (its stage-wise form, ``hpipm`` where installed); its
    refinement (:func:`~._pipeline.solve_and_refine`, without the last solve: only its rows
    are wanted) finds where the command peaks between samples, and the scenarios peak
    there too. Seeding those points saves a round of the stacked QP, whose interior
    point is the costly part of a robust design (a prediction: later rounds still add
    whatever a scenario's own solution needs).
    """
    from .._solve import Chain, installed_chain

    if problem.design.max_refinements < 1:
        return 0
    nominal = parts[0]
    chain = Chain(installed_chain(), {})
    before = len(nominal.intersample)
    silent: Callable[[str], None] = lambda _line: None  # noqa: E731 - the seeding's rounds are not reported
    solve_and_refine(
        Intersample(nominal, fine_factor=problem.design.fine_factor, tolerance=intersample_tolerance(problem)),
        solve_round=lambda number, _warm: chain.solve_round(nominal, number, None, silent),
        max_refinements=problem.design.max_refinements,
        say=silent,
        carry_warm=False,
        settle_last=False,
    )
    points = list(nominal.intersample[before:])
    for part in parts[1:]:
        part.add_intersample(points)
    if points:
        say(f"seeded every scenario with the {len(points)} inter-sample points the nominal design needs")
    return len(points)


class StackedIntersample:
    """The stacked QP's inter-sample refinement for :func:`~._pipeline.solve_and_refine`: each
    scenario's own (:class:`~._pipeline.Intersample` on its part of the solution), the points
    found one list a scenario."""

    def __init__(self, stacked: StackedQP, *, fine_factor: int, tolerance: float) -> None:
        self.stacked = stacked
        self.parts = [Intersample(part, fine_factor=fine_factor, tolerance=tolerance) for part in stacked.parts]

    def violations(self, x: NDArray[np.float64]) -> list[list[tuple[str, int, float]]]:
        pending = [one.violations(self.stacked.part(x, index)) for index, one in enumerate(self.parts)]
        return pending if any(pending) else []

    def add(self, found: list[list[tuple[str, int, float]]]) -> int:
        return sum(one.add(points) for one, points in zip(self.parts, found, strict=True))

    def describe(self, found: list[list[tuple[str, int, float]]]) -> str:
        hit = sum(1 for points in found if points)
        added = sum(len(points) for points in found)
        return (
            f"  a limit is exceeded between samples on {hit} scenario(s): constraining {added} inter-sample points"
            " there and solving again"
        )


def _scenario_problem(problem: Problem, scenario: Scenario) -> Problem:
    """The problem with the scenario's building and every one of its shakers, each on its own floor."""
    if scenario.index == 0:
        return problem
    others = tuple(zip(scenario.shakers[1:], problem.shaker_floors[1:], strict=True))
    return dataclasses.replace(problem, building=scenario.building, shaker=scenario.shakers[0], other_shakers=others)
