"""One design pipeline: the steps every design takes around its QP, written once.

The nominal design (:mod:`.designer`), the robust design (:mod:`.robust._design`,
:mod:`.robust._stacked`) and the iteration on measured runs (:mod:`.iterate._update`,
:mod:`.iterate._steps`, :mod:`.iterate._solve`) go through the same steps, as cvxpy's reductions
do (``apply`` on the way in, ``invert`` on the way out):

1. :class:`Scaling` ``apply``: the problem and its reference at unit record amplitude (the QP's
   numbers of order one at any record scale), the limits and the smoothing scale with them;
2. :func:`solve_and_refine`: a round of the solver chain, then inter-sample rows where the solution
   exceeds a design limit between samples (:class:`Intersample`, or the robust design's
   :class:`~.robust._stacked.StackedIntersample`, one per scenario), solved again;
3. :class:`Scaling` ``invert``: the scaled solution back to states and inputs in SI at the
   problem's own scale;
4. :func:`replay` and :func:`replay_nrms`: the command played through the continuous coupled
   model (:mod:`.verify`), the independent check every returned command gets, and its NRMS (a
   scenario's plant for the robust design, the fitted plant plus the carried error for the
   iteration's prediction; the capacity check plays the paper's commands and a given one so too);
5. :func:`verdict`: our own residuals of the last round's point
   (:meth:`~lsss_opt.solvers.SolverResult.residuals`, never the backend's status alone), then the
   status and its sentence (:mod:`._finish`: :func:`~._finish.failure`, :func:`~._finish.inaccurate`).

The backends a design tries are chosen once too (:func:`~._solve.solver_chain`), the iteration's
as the designs'.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, TypeVar

import numpy as np
from numpy.typing import NDArray

from ..building import Building
from ..limits import limit_key
from ..metrics import floor_errors
from ..model import base_response, plan_nrms, reference_outputs
from ..plan import is_plan
from ..problem import Problem
from ..shaker import Shaker
from ..solvers import QuadraticProgram, SolverResult, WarmStart
from ._qp import DesignQP
from ._result import SolveTry
from ._setup import (
    INTERSAMPLE_SHARE,
    carried_error,
    intersample_violations,
    limit_arguments,
    record_amplitude,
    reference_base_shear,
    smoothing_acceleration,
)
from ._solve import RoundOutcome
from .verify import Verification, verify_command

__all__ = [
    "NO_REFINEMENT",
    "Intersample",
    "Refinable",
    "Refined",
    "Scaling",
    "built_line",
    "intersample_tolerance",
    "replay",
    "replay_nrms",
    "solve_and_refine",
    "verdict",
]

#: An inter-sample point: (limited output, step k in 1..N+P, fraction of the step).
Point = tuple[str, int, float]
Found = TypeVar("Found", bound=Sequence[Any])


def intersample_tolerance(problem: Problem) -> float:
    """A round's inter-sample excess over a design limit accepted without another round, a fraction
    of it (:data:`~._setup.INTERSAMPLE_SHARE` of the margin)."""
    return INTERSAMPLE_SHARE * problem.design.margin


@dataclass(frozen=True)
class Scaling:
    """The design QP at unit record amplitude: the record, its reference response and the limits
    divided by the amplitude :math:`a \\le 1` (:func:`~._setup.record_amplitude`), the solution
    multiplied back by it. Where no limit is active the command at scale :math:`s` is then exactly
    :math:`s` times the command at scale 1. The QP's own solution (``CommandDesign.solution``)
    stays at unit amplitude: it warm-starts a design of the problem at another scale as it is.

    Attributes
    ----------
    amplitude
        :math:`a` [-].
    shear
        The base-excitation response's base shear at the problem's own scale [N], one a sample
        (the amplitude's and the smoothing scale's source); None where only the amplitude is known.
    """

    amplitude: float
    shear: NDArray[np.float64] | None = field(default=None, repr=False)

    @classmethod
    def of(cls, problem: Problem, kind: str, reference: NDArray[np.float64] | None = None) -> Scaling:
        """The scaling of ``problem``'s QP for a design model of ``kind`` (``"paper"`` or
        ``"coupled"``), from its base-excitation response ``reference`` (computed if not given)."""
        reference = reference_outputs(problem) if reference is None else reference
        shear = reference_base_shear(problem, reference, kind)
        return cls(record_amplitude(problem, shear), shear)

    def apply(self, problem: Problem, reference: NDArray[np.float64]) -> tuple[Problem, NDArray[np.float64]]:
        """The problem and its reference outputs at unit record amplitude."""
        unit = problem.scaled(1.0 / self.amplitude) if self.amplitude != 1.0 else problem
        return unit, reference / self.amplitude

    def to_unit(self, values: Any) -> Any:
        """Values at the problem's scale [SI] at unit record amplitude (a carried error, a command)."""
        return values / self.amplitude

    def to_full(self, values: Any) -> Any:
        """Values at unit record amplitude back at the problem's scale [SI]."""
        return values * self.amplitude

    def invert(self, design_qp: DesignQP, x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States z(0..N) and inputs u(0..N) in SI at the problem's scale from the QP's scaled solution
        (:meth:`~._qp.DesignQP.unscale`, times the amplitude)."""
        states, inputs = design_qp.unscale(x)
        return self.to_full(states), self.to_full(inputs)

    def limits(self, problem: Problem, capacities: dict[str, float] | None, rate: float | None) -> dict[str, Any]:
        """:func:`~._qp.build_qp`'s limit keywords at unit record amplitude (:func:`~._setup.limit_arguments`)."""
        return limit_arguments(problem, capacities, self.amplitude, rate)

    def smoothing(self, problem: Problem) -> float | None:
        """The smoothing's reference acceleration at unit record amplitude [m/s^2]."""
        assert self.shear is not None, "the smoothing scale needs the reference base shear"
        return smoothing_acceleration(problem, self.shear, self.amplitude)

    def design_limits(self, design_qp: DesignQP) -> dict[str, float]:
        """The QP's design limits at the problem's scale [SI], keyed as ``utilization`` (``stroke_m``, ...)."""
        return {limit_key(name): self.to_full(value) for name, value in design_qp.design_limits.items()}


class Refinable(Protocol[Found]):
    """A QP that can take inter-sample rows: what :func:`solve_and_refine` refines."""

    def violations(self, x: NDArray[np.float64]) -> Found:
        """The inter-sample points to constrain next for the scaled solution ``x``; empty when none."""
        ...

    def add(self, found: Found) -> int:
        """Constrain ``found``; the number of rows added (appended after the QP's rows)."""
        ...

    def describe(self, found: Found) -> str:
        """The progress line that says what ``found`` is."""
        ...


class Intersample:
    """One design QP's inter-sample refinement (:func:`~._setup.intersample_violations`).

    Parameters
    ----------
    design_qp
        The QP the rows are added to.
    fine_factor
        Points a step the outputs are checked at, less one.
    tolerance
        Excess over a design limit between samples accepted without another round, a fraction of it.
    error
        The iteration's carried model error per limited output at samples 0..N, at unit record
        amplitude [SI]: the predicted plant's outputs are the model's plus it, and each added row
        carries its value at the point as an offset.
    predicted
        Says "a predicted limit" in the progress line (the iteration's plant is a prediction).
    """

    def __init__(
        self,
        design_qp: DesignQP,
        *,
        fine_factor: int,
        tolerance: float,
        error: dict[str, NDArray[np.float64]] | None = None,
        predicted: bool = False,
    ) -> None:
        self.design_qp = design_qp
        self.fine_factor = fine_factor
        self.tolerance = tolerance
        self.error = error
        self.predicted = predicted

    def violations(self, x: NDArray[np.float64]) -> list[Point]:
        design_qp = self.design_qp
        states, inputs = design_qp.extended(*design_qp.unscale(x))
        return intersample_violations(design_qp, states, inputs, self.fine_factor, self.tolerance, error=self.error)

    def add(self, found: list[Point]) -> int:
        self.design_qp.add_intersample(found, None if self.error is None else self._offsets(found))
        return len(found)

    def describe(self, found: list[Point]) -> str:
        if self.predicted:
            return f"  a predicted limit is exceeded between samples: constraining {len(found)} inter-sample points"
        return (
            f"  a limit is exceeded between samples: constraining {len(found)} inter-sample points"
            " there and solving again"
        )

    def _offsets(self, points: list[Point]) -> NDArray[np.float64]:
        """Each point's carried error [SI]: linear between the samples, zero over the post-roll."""
        design_qp = self.design_qp
        n_steps = design_qp.n_steps
        total = n_steps + design_qp.post_steps
        offsets = {name: carried_error(self.error, name, n_steps, total) for name in design_qp.model.limit_outputs}
        values = [
            (1.0 - fraction) * offsets[name][step - 1] + fraction * offsets[name][step] if step <= n_steps else 0.0
            for name, step, fraction in points
        ]
        return np.array(values)


class _NoRefinement:
    """No inter-sample rows (the paper's model, or no limits): the loop is one round."""

    def violations(self, x: NDArray[np.float64]) -> list[Point]:
        return []

    def add(self, found: list[Point]) -> int:
        return 0

    def describe(self, found: list[Point]) -> str:
        return ""


#: :func:`solve_and_refine`'s program where nothing is held between samples.
NO_REFINEMENT = _NoRefinement()


@dataclass(frozen=True)
class Refined:
    """What :func:`solve_and_refine` gave: the last round's result, the rounds of inter-sample
    rows added and every try of every round."""

    result: SolverResult
    refinements: int
    tries: tuple[SolveTry, ...]

    @property
    def solve_time(self) -> float:
        """Set-up and solve time of every try [s]."""
        return sum(entry.setup_time + entry.solve_time for entry in self.tries)

    @property
    def iterations(self) -> int:
        """Iterations of every try."""
        return sum(entry.iterations or 0 for entry in self.tries)


def solve_and_refine(
    program: Refinable[Found],
    *,
    solve_round: Callable[[int, WarmStart | None], RoundOutcome],
    max_refinements: int,
    say: Callable[[str], None],
    polish: Callable[[SolverResult, int, list[SolveTry]], SolverResult] | None = None,
    warm_start: WarmStart | None = None,
    carry_warm: bool = True,
    settle_last: bool = True,
) -> Refined:
    """Solve, add inter-sample rows where the solution exceeds a limit between samples, solve again.

    Each round is ``solve_round(round_number, warm_start)``; a round without a confirmed optimum
    ends the loop (its result is returned, for the verdict to say why). A confirmed point is
    first ``polish``-ed (given the round number and the tries so far, to which it may append),
    then ``program.violations`` says which points to constrain; with none, or after
    ``max_refinements`` rounds of rows, the loop ends.

    Parameters
    ----------
    carry_warm
        Start the next round from the last point (its duals padded with zeros for the new rows);
        otherwise every round after the first starts cold.
    settle_last
        Solve again after the last rows allowed were added; False stops there (where only the rows
        are wanted, as the robust design's seeding wants them).
    """
    tries: list[SolveTry] = []
    refinements = 0
    warm = warm_start
    while True:
        outcome = solve_round(refinements + 1, warm)
        tries += outcome.tries
        result = outcome.result
        if not outcome.confirmed or result.x is None:
            break
        if polish is not None:
            result = polish(result, refinements + 1, tries)
        found = program.violations(result.x)
        if not found or refinements >= max_refinements:
            break
        refinements += 1
        say(program.describe(found))
        added = program.add(found)
        if not settle_last and refinements >= max_refinements:
            break
        warm = None
        if carry_warm:
            y = None if result.y is None else np.concatenate([result.y, np.zeros(added)])
            warm = WarmStart(x=result.x, y=y)
    return Refined(result, refinements, tuple(tries))


def verdict(result: SolverResult, program: Callable[[], QuadraticProgram]) -> dict[str, float]:
    """Our residuals of the design's last round: stored with its result (on the QP it was solved on,
    which a round's refinement does not change after it), else computed on ``program()``."""
    return result.verdict if result.verdict is not None else result.residuals(program())


def built_line(name: str, qp: Any, n_steps: int, build_time: float, memory: int, detail: str = "") -> str:
    """The progress line that says a design's QP is built: its size, time and estimated memory."""
    return (
        f"built the {name}: {detail}N = {n_steps:,} steps, {qp.n_variables:,} variables,"
        f" {qp.n_constraints:,} constraints, {qp.A.nnz:,} non-zeros ({build_time:.2f} s,"
        f" estimated {memory / 2**20:,.0f} MiB)"
    )


def replay(
    problem: Problem,
    command: NDArray[np.float64],
    *,
    building: Building | None = None,
    shakers: Sequence[Shaker] | None = None,
    offsets: Mapping[str, NDArray[np.float64]] | None = None,
) -> Verification:
    """The command played through the continuous coupled model of the problem (or of ``building``
    and ``shakers``, a scenario's or a fitted plant's, each shaker on the problem's floor) on the
    design's fine grid and post-roll (:func:`~.verify.verify_command`): the independent check of
    every command. ``offsets`` (an iteration's carried model error at the samples [SI]) are
    added to the limited outputs before the peaks are taken: the predicted plant's."""
    building = problem.building if building is None else building
    shakers = problem.shakers if shakers is None else tuple(shakers)
    one = problem.n_shakers == 1
    return verify_command(
        building,
        shakers[0] if one else shakers,
        command,
        problem.design.time_step,
        shaker_floor=problem.shaker_floor if one else problem.shaker_floors,
        fine_factor=problem.design.fine_factor,
        post_roll=problem.design.post_roll,
        pade_order=problem.design.pade_order,
        offsets=offsets,
        limits=problem.limits,
    )


def replay_nrms(
    problem: Problem, verification: Verification, ground: NDArray[np.float64]
) -> tuple[dict[str, float], NDArray[np.float64], NDArray[np.float64]]:
    """The replay's floor NRMS against the problem's base-excited response to ``ground`` [m/s^2]
    (:func:`~lsss_opt.metrics.floor_errors`, from sample 1), and that response's floor
    displacements [m] and accelerations [m/s^2]."""
    states, acceleration = base_response(problem, ground)
    displacement = states[:, : problem.building.n_floors]
    if is_plan(problem.building):  # the floors' worst tracked point and direction (lsss_opt.model._plan)
        nrms = plan_nrms(
            problem, displacement[1:], verification.displacement[1:], acceleration[1:], verification.acceleration[1:]
        )[0]
        return nrms, displacement, acceleration
    nrms = floor_errors(
        displacement[1:], verification.displacement[1:], acceleration[1:], verification.acceleration[1:]
    )
    return nrms, displacement, acceleration
