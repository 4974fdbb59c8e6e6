"""One round of the design QP: the backends and settings tried, in order, each try recorded.

A backend's "solved" is a claim: a try counts only if its status is optimal and
our own residuals (:meth:`~lsss_opt.solvers.SolverResult.residuals`, stored with the
result as its ``verdict``) confirm it. Within a backend the fast
settings are tried first, then its defaults, then a rescue; when a backend
gives no confirmed optimum the next one of the chain is tried
(:data:`DEFAULT_CHAIN`), unless the user named a solver, which is then tried
alone.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..errors import InputError
from ..solvers import (
    HPIPM_ENV_VARIABLE,
    PRIMAL_TOLERANCE,
    QuadraticProgram,
    SolverNotInstalledError,
    SolverResult,
    Status,
    WarmStart,
    backend_infos,
    check_solver,
    confirms,
    default_chain,
    solve_qp,
)
from ._qp import DesignQP
from ._result import SolveTry

__all__ = [
    "DEFAULT_CHAIN",
    "STAGEWISE_ONLY",
    "Chain",
    "RoundOutcome",
    "accurate",
    "attempts",
    "installed_chain",
    "polish_inactive",
    "polish_round",
    "residuals",
    "settings_backend",
    "solver_chain",
]

# Every table below is read off the backends' own modules (their ``INFO``, :mod:`lsss_opt.solvers`), where the
# reasons for each entry are given.

#: Backends tried in this order when the user names none (:func:`lsss_opt.solvers.default_chain`, today
#: ``hpipm``, ``clarabel``, ``piqp``, ``osqp``); those not installed are skipped.
DEFAULT_CHAIN: list[str] = default_chain()
#: Backends that solve only a QP written stage-wise (``QuadraticProgram.stages``); skipped where it has none.
STAGEWISE_ONLY = frozenset(info.name for info in backend_infos() if info.stagewise_only)

#: Settings the designer tries first, where the user has not set them (a backend's
#: ``INFO.fast_settings``); a solve the residual check does not confirm is repeated with
#: the solver's own defaults.
FAST_SETTINGS: dict[str, dict[str, Any]] = {
    info.name: dict(info.fast_settings) for info in backend_infos() if info.fast_settings
}
#: Settings tried last, where the user has not set them, when the solver's defaults
#: give no confirmed optimum either (a backend's ``INFO.rescue_settings``).
RESCUE_SETTINGS: dict[str, dict[str, Any]] = {
    info.name: dict(info.rescue_settings) for info in backend_infos() if info.rescue_settings
}
_DEFAULTS: dict[str, Any] = {}


def installed_chain(chain: list[str] | None = None) -> list[str]:
    """The backends of ``chain`` (default :data:`DEFAULT_CHAIN`) that are
    registered and installed, in order: :func:`~lsss_opt.solvers.available_solvers`
    filtered, without importing cvxpy to find out."""
    names = []
    for name in DEFAULT_CHAIN if chain is None else chain:
        try:
            check_solver(name)
        except SolverNotInstalledError:
            continue
        except InputError as error:
            if error.field == HPIPM_ENV_VARIABLE:
                raise  # a build the user forced that cannot load is said, not skipped
            continue
        names.append(name)
    return names


def solver_chain(solver: str | None, settings: dict[str, Any], *, without: tuple[str, ...] = ()) -> list[str]:
    """The backends a design tries, in order: ``solver`` alone (checked with its ``settings``), or
    the installed ones of :data:`DEFAULT_CHAIN` but those ``without`` (with ``settings``, the first
    that takes them all, alone: :func:`settings_backend`).

    Raises
    ------
    InputError
        An unknown solver or setting, or no default solver installed; before any work.
    """
    if solver is not None:
        check_solver(solver, settings)
        return [solver]
    names = [name for name in installed_chain() if name not in without]
    if not names:
        raise InputError("solver", f"none of the default solvers ({', '.join(DEFAULT_CHAIN)}) is installed")
    # settings are one backend's options: the chain's first that takes them, tried alone
    return [settings_backend(names, settings)] if settings else names


def settings_backend(chain: list[str], settings: dict[str, Any]) -> str:
    """The first backend of ``chain`` that takes every one of ``settings``.

    Settings are one backend's options (HPIPM's ``iter_max``, Clarabel's
    ``max_iter``...): with no solver named they go to the first installed
    backend of the chain that knows them all, which is then tried alone.

    Raises
    ------
    InputError
        Naming the first backend's offending setting, when no backend takes them all.
    """
    first: InputError | None = None
    for name in chain:
        try:
            check_solver(name, settings)
        except InputError as error:
            first = first or error
            continue
        return name
    if first is None:
        raise InputError("solver", f"none of the default solvers ({', '.join(DEFAULT_CHAIN)}) is installed")
    raise InputError(first.field, f"{first.message} (no default solver, {', '.join(chain)}, takes these settings)")


def attempts(solver: str, settings: dict[str, Any]) -> list[dict[str, Any]]:
    """Extra settings for each try of a backend: the fast one, its defaults, the rescue."""
    fast = {key: value for key, value in FAST_SETTINGS.get(solver, {}).items() if key not in settings}
    rescue = {key: value for key, value in RESCUE_SETTINGS.get(solver, {}).items() if key not in settings}
    return [attempt for attempt in (fast, _DEFAULTS, rescue) if attempt or attempt is _DEFAULTS]


def accurate(values: dict[str, float]) -> bool:
    """Whether our residuals confirm an optimum (:func:`~lsss_opt.solvers._types.confirms`)."""
    return confirms(values)


def residuals(qp: QuadraticProgram, result: SolverResult) -> dict[str, float]:
    """Our own check of the solver's point (:meth:`~lsss_opt.solvers.SolverResult.residuals`)."""
    return result.residuals(qp)


class RoundOutcome:
    """What a round gave: the result kept (the confirmed one, else the last try) and every try."""

    def __init__(self, result: SolverResult, confirmed: bool, tries: list[SolveTry]) -> None:
        self.result = result
        self.confirmed = confirmed
        self.tries = tries


class Chain:
    """The backends still in play and, for each, the settings still worth trying.

    A backend that gave no confirmed optimum in a round is not tried again in
    later rounds; a fast setting that failed once is dropped for that backend.
    """

    def __init__(self, solvers: list[str], settings: dict[str, Any]) -> None:
        self.settings = settings
        self.solvers = list(solvers)
        self.tries = {name: attempts(name, settings) for name in solvers}

    def prefer_rescue(self, solver: str) -> None:
        """Try ``solver``'s rescue settings first (a plan QP: HPIPM's partial condensing stalled at MAX_ITER on
        the 27-state plan building over 4,300 steps, 56 s, where plain Riccati took 6 iterations)."""
        rescue = {key: value for key, value in RESCUE_SETTINGS.get(solver, {}).items() if key not in self.settings}
        if solver in self.tries and rescue:
            self.tries[solver] = [rescue, *(attempt for attempt in self.tries[solver] if attempt != rescue)]

    def solve_round(
        self,
        design_qp: DesignQP,
        round_number: int,
        warm: WarmStart | None,
        say: Callable[[str], None],
    ) -> RoundOutcome:
        """Solve the QP as it stands with the first backend that confirms an optimum."""
        # The stage-wise form costs a pass over every inter-sample row: written only while a backend that needs it
        # is still in play.
        qp = design_qp.program(stages=any(name in STAGEWISE_ONLY for name in self.solvers))
        tries: list[SolveTry] = []
        result: SolverResult | None = None
        for solver in list(self.solvers):
            if solver in STAGEWISE_ONLY and qp.stages is None and len(self.solvers) > 1:
                self.solvers.remove(solver)
                say(f"  {solver} skipped: the QP has no stage-wise form; trying {self.solvers[0]}")
                continue
            say(f"solving with {solver} (round {round_number})...")
            options = self.tries[solver]
            for index, extra in enumerate(options):
                result = solve_qp(qp, solver=solver, warm_start=warm, **self.settings, **extra).checked(qp)
                checked = result.verdict
                confirmed = result.status is Status.OPTIMAL and result.accurate
                tries.append(
                    SolveTry.of(
                        result,
                        round_number=round_number,
                        solver=solver,
                        settings=extra,
                        confirmed=confirmed,
                        residuals=checked,
                    )
                )
                say(
                    f"  {result.raw_status} after {result.iterations} iterations,"
                    f" {result.setup_time + result.solve_time:.2f} s"
                )
                if confirmed:
                    if index > 0 and options[0] is not _DEFAULTS and options[0]:
                        self.tries[solver] = options[1:]  # the fast try failed: not tried again
                    return RoundOutcome(result, True, tries)
                if index + 1 < len(options):
                    following = options[index + 1]
                    say(
                        f"  not confirmed with {extra or 'its defaults'}:"
                        f" solving again with {following or 'its defaults'}"
                    )
            if len(self.solvers) > 1:
                self.solvers.remove(solver)
                if self.solvers:
                    say(f"  {solver} gave no confirmed optimum: trying {self.solvers[0]}")
        assert result is not None
        return RoundOutcome(result, False, tries)


#: No inequality row within this fraction of its bound: the optimum is the equality-constrained one.
_INACTIVE_FRACTION = 0.99


def polish_round(
    qp: QuadraticProgram,
    result: SolverResult,
    round_number: int,
    tries: list[SolveTry],
    say: Callable[[str], None],
    where: str = "",
) -> SolverResult:
    """:func:`polish_inactive` as every design's round takes it: its try appended to ``tries``,
    and the exact equality-constrained optimum returned where no limit is active (said, with
    ``where`` after "no limit active"), else ``result``."""
    polished = polish_inactive(qp, result, round_number)
    if polished is None:
        return result
    better, entry = polished
    tries.append(entry)
    if better is None:
        return result
    say(f"  no limit active{where}: polished to the exact equality-constrained optimum")
    return better


def polish_inactive(
    qp: QuadraticProgram, result: SolverResult, round_number: int
) -> tuple[SolverResult, SolveTry] | None:
    """The exact optimum where no limit is active, or None.

    An interior point stops at a barrier point: with every limit inactive its
    command differs from the optimum by about its tolerance (7e-6 relative on
    the paper's example at 0.01 of El Centro). Where every inequality row of the
    confirmed point is below 0.99 of its bound, the equality-constrained QP
    (dynamics and end conditions) is solved exactly by one sparse LU of its KKT
    matrix (the ``scipy`` backend) and kept if it is within every limit and our
    residuals confirm it: the command is then exactly proportional to the
    record's scale, as the optimum is.
    """
    if result.x is None:
        return None
    equal = qp.l == qp.u
    if np.all(equal):
        return None
    activity = qp.A @ result.x
    inequality = ~equal
    bound = np.maximum(np.abs(qp.l[inequality]), np.abs(qp.u[inequality]))
    if np.any(np.abs(activity[inequality]) > _INACTIVE_FRACTION * bound):
        return None
    rows = np.flatnonzero(equal)
    reduced = QuadraticProgram(P=qp.P, q=qp.q, A=qp.A[rows], l=qp.l[rows], u=qp.u[rows])
    exact = solve_qp(reduced, solver="scipy")
    if exact.status is not Status.OPTIMAL or exact.x is None:
        return None
    y = np.zeros(qp.n_constraints)
    if exact.y is not None:
        y[rows] = exact.y
    full = SolverResult(
        solver=result.solver,
        status=exact.status,
        raw_status=result.raw_status,
        x=exact.x,
        y=y,
        objective=exact.objective,
        iterations=result.iterations,
        setup_time=exact.setup_time,
        solve_time=exact.solve_time,
        settings=result.settings,
        message="no limit active: the equality-constrained optimum by a sparse LU (scipy)",
    ).checked(qp)
    checked = full.verdict
    confirmed = full.accurate
    activity = qp.A @ exact.x
    within = bool(np.all(activity <= qp.u + PRIMAL_TOLERANCE) and np.all(activity >= qp.l - PRIMAL_TOLERANCE))
    entry = SolveTry.of(
        exact,
        round_number=round_number,
        solver="scipy",
        settings={"polish": True},
        confirmed=confirmed and within,
        residuals=checked,
    )
    return (full if confirmed and within else None), entry
