"""Result types of the command designer: data only; their writers (``design.json``, ``command.csv``,
``report.html``) and verdicts are in :mod:`._report`, :mod:`._html` and :mod:`._claims`."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from ..solvers import SolverResult, Status, WarmStart
from .verify import Verification

if TYPE_CHECKING:
    from ..scorecard import Scorecard
    from ._sensitivity_result import Sensitivity
    from .robust import RobustSummary

__all__ = ["ActiveInterval", "CommandDesign", "DesignStatus", "SolveTry"]


class DesignStatus(str, Enum):
    """Outcome of a design."""

    VERIFIED = "verified"
    """Solved to optimality and every verified peak within its limit on the model (the coupled model, or
    every scenario of a robust design); what a plausible plant does is in ``CommandDesign.sensitivity``."""
    LIMITS_EXCEEDED = "limits_exceeded"
    """Solved, but the coupled model shows a limit exceeded (e.g. a design that ignores CSI)."""
    INFEASIBLE = "infeasible"
    """No command satisfies the limits and end conditions."""
    INACCURATE = "inaccurate"
    """The solver stopped short of a confirmed optimum."""
    SOLVER_FAILED = "solver_failed"
    """The solver failed (numerical error, iteration or time limit)."""


@dataclass(frozen=True)
class ActiveInterval:
    """A stretch of design samples on a limit.

    Attributes
    ----------
    limit : str
        ``stroke_m``, ``force_n`` or ``flow_m3_s``.
    start, end : float
        First and last sample time on the limit [s].
    side : str
        ``"upper"`` or ``"lower"``.
    """

    limit: str
    start: float
    end: float
    side: str


@dataclass(frozen=True)
class SolveTry:
    """One solve of the design QP.

    Attributes
    ----------
    round : int
        Refinement round, from 1.
    solver : str
        Backend name.
    settings : dict
        The designer's own settings for this try, on top of the user's (empty:
        the backend's defaults).
    raw_status : str
        The backend's own status.
    status : Status
        Mapped onto :class:`~lsss_opt.solvers.Status`.
    iterations : int or None
        Solver iterations.
    setup_time, solve_time : float
        [s].
    confirmed : bool
        Optimal and confirmed by our residual check.
    residuals : dict
        ``primal``, ``stationarity`` of this try (see :attr:`CommandDesign.residuals`).
    """

    round: int
    solver: str
    settings: dict[str, Any]
    raw_status: str
    status: Status
    iterations: int | None
    setup_time: float
    solve_time: float
    confirmed: bool
    residuals: dict[str, float]

    @classmethod
    def of(
        cls,
        result: SolverResult,
        *,
        round_number: int,
        solver: str,
        settings: dict[str, Any],
        confirmed: bool,
        residuals: dict[str, float],
    ) -> SolveTry:
        """The record of one try from the backend's result (status, iterations and times as it gave them)."""
        return cls(
            round=round_number,
            solver=solver,
            settings=dict(settings),
            raw_status=result.raw_status,
            status=result.status,
            iterations=result.iterations,
            setup_time=result.setup_time,
            solve_time=result.solve_time,
            confirmed=bool(confirmed),
            residuals=residuals,
        )

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types."""
        return {
            "round": self.round,
            "solver": self.solver,
            "settings": {
                key: value if isinstance(value, (bool, int, float, str)) else str(value)
                for key, value in self.settings.items()
            },
            "raw_status": self.raw_status,
            "status": self.status.value,
            "iterations": self.iterations,
            "setup_time_s": self.setup_time,
            "solve_time_s": self.solve_time,
            "confirmed": self.confirmed,
            "residuals": {key: value if np.isfinite(value) else None for key, value in self.residuals.items()},
        }


@dataclass(frozen=True)
class CommandDesign:
    """A designed shaker command and everything known about it.

    Units: time [s], displacements [m], accelerations [m/s^2], force [N],
    flow [m^3/s]; arrays have one entry a design sample k = 0..N.

    Attributes
    ----------
    status : DesignStatus
        ``VERIFIED`` only when the command may be played.
    message : str
        Why, in one sentence.
    solver, solver_status : str
        Backend name and its own raw status.
    solver_result_status : Status
        The raw status mapped onto :class:`~lsss_opt.solvers.Status`.
    time, command : ndarray
        Sample times [s] and the displacement command :math:`x_c` [m] the controller
        plays: (N+1,) for one shaker, (N+1, k) for k shakers (a column a shaker, in
        the problem file's order).
    predicted : dict of ndarray
        The design model's ``x_sa``, ``stroke``, ``force``, ``flow`` at the samples
        (perfect actuation when CSI is off); ``x_sa1``, ``stroke2``, ... with several shakers.
    displacement, acceleration : ndarray
        Floor responses relative to the base under the command, from the
        verification (N+1, n).
    reference_displacement, reference_acceleration : ndarray
        Base-excitation responses to the record (N+1, n).
    nrms : dict
        Normalised RMS errors (Eq. 28) ``x1..xn``, ``a1..an`` of the verified responses.
    nrms_predicted : dict
        The same from the design model (for the paper's objective, its Newmark model).
    limits, design_limits : dict
        Capacities and the limits the QP used (times 1 - margin), keys
        ``stroke_m``, ``force_n``, ``flow_m3_s``.
    peaks, peak_times, utilization : dict
        From the verification's fine grid.
    active : tuple of ActiveInterval
        Where the design sits on a limit.
    objective : float
        Weighted sum of squared normalised errors plus regularisation.
    build_time, solve_time, verify_time : float
        [s]; solve_time sums every refinement round.
    iterations : int or None
        Solver iterations, summed over rounds.
    refinements : int
        Rounds that added inter-sample constraints.
    intersample_constraints : int
        Inter-sample points constrained.
    intersample_points : tuple of tuple
        Every inter-sample point ``(limited output, step k, fraction)`` its designs constrained (a nominal
        design's; empty for others): a seed for a design at a neighbouring scale
        (:func:`~lsss_opt.design.design_command`'s ``intersample_seed``).
    residuals : dict
        ``primal`` (largest scaled constraint violation), ``stationarity``
        (relative KKT residual, when the solver gives duals).
    solver_settings : dict
        The settings the last solve was given (defaults merged with the user's).
    solution : WarmStart or None
        The solver's scaled primal (and dual, for the rows every design of this
        problem has) point: a warm start for a design at another scale.
    model : str
        ``coupled``, ``perfect`` or ``paper``.
    notes : tuple of str
        Modelling choices.
    verification : Verification or None
        The full verification record.
    tries : tuple of SolveTry
        Every solve, in order, across backends and rounds.
    solver_chain : tuple of str
        The backends that were in play, in the order they are tried (the user's
        solver alone when one was named).
    record_amplitude : float
        The factor the record and the limits were divided by for the QP (an
        estimate of the unconstrained command's utilisation, at most 1) [-].
    force_content : dict
        The actuator force's content above ``frequency_hz`` (root energy fraction
        of its spectrum) over the design horizon (``record``) and the largest
        over 1 s windows (``worst_window``, at ``worst_window_start_s``), and
        the largest force in the first second and after it [N].
    memory_estimate : int
        Bytes the design was estimated to need before it was built.
    scenarios : RobustSummary or None
        A robust design's scenarios (each one's values, utilisation and NRMS); ``peaks``,
        ``utilization`` and ``status`` are then the worst over them. None for a nominal design.
    sensitivity : Sensitivity or None
        The verified command replayed on plausible plants (:mod:`._sensitivity`).
    scorecard : Scorecard or None
        The verified responses scored as earthquake engineers do (:mod:`lsss_opt.scorecard`): per floor,
        displacement and absolute acceleration NRMS, floor response spectra against the target's with the
        share outside +/-10 % and +/-20 %, the peak floor acceleration ratio, peak and residual drifts.
        None without a command (the solver stopped short); a command over a limit is scored too.
    """

    status: DesignStatus
    message: str
    solver: str
    solver_status: str
    solver_result_status: Status
    time: NDArray[np.float64]
    command: NDArray[np.float64]
    predicted: dict[str, NDArray[np.float64]]
    displacement: NDArray[np.float64]
    acceleration: NDArray[np.float64]
    reference_displacement: NDArray[np.float64]
    reference_acceleration: NDArray[np.float64]
    nrms: dict[str, float]
    nrms_predicted: dict[str, float]
    limits: dict[str, float]
    design_limits: dict[str, float]
    peaks: dict[str, float]
    peak_times: dict[str, float]
    utilization: dict[str, float]
    active: tuple[ActiveInterval, ...]
    objective: float
    build_time: float
    solve_time: float
    verify_time: float
    iterations: int | None
    refinements: int
    intersample_constraints: int
    residuals: dict[str, float]
    solver_settings: dict[str, Any]
    solution: WarmStart | None
    model: str
    notes: tuple[str, ...] = field(default=())
    verification: Verification | None = None
    tries: tuple[SolveTry, ...] = ()
    solver_chain: tuple[str, ...] = ()
    record_amplitude: float = 1.0
    force_content: dict[str, float] = field(default_factory=dict)
    memory_estimate: int = 0
    scenarios: RobustSummary | None = None
    sensitivity: Sensitivity | None = None
    scorecard: Scorecard | None = None
    intersample_points: tuple[tuple[str, int, float], ...] = ()

    @property
    def verified(self) -> bool:
        """Whether the command may be played."""
        return self.status is DesignStatus.VERIFIED
