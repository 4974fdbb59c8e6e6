"""What an iteration returns (:mod:`.iterate`): its status and result, and
the result of a refusal."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...scorecard import Scorecard
from .._result import CommandDesign
from ._peaks import ChangeError
from ._plant_fit import PlantFit
from ._run import RunCheck
from ._target import Target

__all__ = ["IterationResult", "IterationStatus", "refused"]


class IterationStatus(str, Enum):
    """Outcome of an iteration."""

    UPDATED = "updated"
    """A new command, verified: predicted peaks with their errors within the limits, predicted error smaller."""
    CONVERGED = "converged"
    """The best update predicts an error within the tolerance of the run's: the command is kept (and may be played)."""
    RUN_EXCEEDED = "run_exceeded"
    """The measured run exceeded a limit: no update from it."""
    WORSE = "worse"
    """The best update the model predicts is worse than the measured run: refused."""
    LIMITS_EXCEEDED = "limits_exceeded"
    """The new command's predicted peaks exceed a limit on the fine grid: refused."""
    INFEASIBLE = "infeasible"
    """No command keeps the predicted peaks within the limits."""
    SOLVER_FAILED = "solver_failed"
    """The solver gave no confirmed optimum."""


@dataclass(frozen=True)
class IterationResult:
    """An iteration: what the run measured, the next command and its prediction.

    Units: time [s], displacements [m], accelerations [m/s^2], force [N],
    flow [m^3/s]; arrays have one entry a design sample k = 0..N, at the
    problem's full scale (a trial run's measurements divided by its level).

    Attributes
    ----------
    status : IterationStatus
        ``UPDATED`` (a new command) or ``CONVERGED`` (the previous one kept) when ``command`` may be played.
    message : str
        Why, in one sentence.
    iteration : int
        Number of the new command (the run measured played iteration - 1).
    run_scale : float
        Level the measured run played the command at [-].
    delay : float
        Recorder time at which the command started [s].
    delay_estimated : bool
        Whether ``delay`` came from the stroke cross-correlation.
    time : ndarray
        Design sample times [s].
    previous_command, command : ndarray
        :math:`u_{old}` (the file's samples, full scale) and the command to
        play next [m]: the new one, the previous one when converged, empty
        when refused.
    target, target_description : str
        What the update aims at: ``"fitted"`` (the base-excited response of
        the building re-estimated from the run) or ``"problem"`` (the problem
        model's), and in words.
    target_displacement, target_acceleration : ndarray
        That target's base-excitation response (N+1, n) [m], [m/s^2].
    targets : dict
        Every target reported (``problem``, and ``fitted`` when a fit was used).
    measured_displacement, measured_acceleration : dict
        Floor number -> the run's response at full scale (displacement from
        the model plus the integrated acceleration error).
    predicted_displacement, predicted_acceleration : ndarray
        The new command's prediction, model plus carried error (N+1, n).
    measured_nrms, predicted_nrms : dict
        Eq. 28 per floor against the target aimed at, ``x<i>``, ``a<i>``
        (measured floors only for the run).
    measured_nrms_by_target, predicted_nrms_by_target : dict
        The same against every target (``targets``' keys).
    measured_peaks, predicted_peaks, utilization : dict
        ``stroke_m``, ``force_n``, ``flow_m3_s``: the run's peaks at its own
        level, the new command's predicted peaks (fine grid), predicted / capacity.
    predicted_peak_error, predicted_peak_bound : dict
        The error a played peak may have against its prediction, estimated
        from the run (:mod:`._peaks`), and the prediction plus it [SI].
    run_check : RunCheck or None
        The run's peaks against the capacities with their stated allowances.
    change_error : ChangeError or None
        The run's estimate of the model error of a change, per limited output.
    limits : dict
        Capacities.
    objective_measured, objective_predicted : float
        The design's tracking objective (weighted sum of squared normalised
        errors) of the run and of the new command's prediction.
    step_penalty : dict
        ``weight`` :math:`\\rho`, ``value`` (the penalty at the new command),
        ``rms_change_m``.
    flow_source : str
        Measured channel or the estimate used.
    highpass_hz : float
        High-pass of the acceleration-error integration [Hz].
    model_error : dict of ndarray
        The carried error at full scale: ``x<i>``, ``v<i>``, ``a<i>`` (measured
        floors), ``stroke``, ``force``, ``flow`` (low-passed, for tracking) and
        ``stroke_limit``, ``force_limit``, ``flow_limit`` (unfiltered at the
        samples, for the limits).
    plant_fit : PlantFit or None
        The plant re-estimated from the run (None with ``model_update=False``
        or a refused run); the next command was computed on it when ``used``.
    hysteresis_fit : dict or None
        A yielding building's re-fit (:mod:`._yielding`): ``yield_drift_factor``, ``misfit_nominal``,
        ``misfit_fitted``, ``playbacks``, ``used``; None for a linear building or without the update.
    design : CommandDesign or None
        The new command as a design (None on a yielding building: its prediction is the nonlinear
        model's, ``predicted_*``) (for :func:`write_command_csv`), its
        ``verification`` traces the predicted plant (model plus carried error).
    solve_time, build_time : float
        [s].
    measured_scorecard : Scorecard or None
        The run's measured floors (full scale) scored against the target aimed at as earthquake
        engineers do (:mod:`lsss_opt.scorecard`); the new command's predicted one is ``design.scorecard``.
    """

    status: IterationStatus
    message: str
    iteration: int
    run_scale: float
    delay: float
    delay_estimated: bool
    time: NDArray[np.float64]
    previous_command: NDArray[np.float64]
    command: NDArray[np.float64]
    target_displacement: NDArray[np.float64]
    target_acceleration: NDArray[np.float64]
    measured_displacement: dict[int, NDArray[np.float64]]
    measured_acceleration: dict[int, NDArray[np.float64]]
    predicted_displacement: NDArray[np.float64]
    predicted_acceleration: NDArray[np.float64]
    measured_nrms: dict[str, float]
    predicted_nrms: dict[str, float]
    measured_peaks: dict[str, float]
    predicted_peaks: dict[str, float]
    utilization: dict[str, float]
    limits: dict[str, float]
    objective_measured: float
    objective_predicted: float
    step_penalty: dict[str, float]
    flow_source: str
    highpass_hz: float
    model_error: dict[str, NDArray[np.float64]]
    design: CommandDesign | None
    build_time: float
    solve_time: float
    channels: dict[str, str]
    plant_fit: PlantFit | None = None
    target: str = "problem"
    target_description: str = ""
    targets: dict[str, Target] = field(default_factory=dict)
    measured_nrms_by_target: dict[str, dict[str, float]] = field(default_factory=dict)
    predicted_nrms_by_target: dict[str, dict[str, float]] = field(default_factory=dict)
    predicted_peak_error: dict[str, float] = field(default_factory=dict)
    predicted_peak_bound: dict[str, float] = field(default_factory=dict)
    run_check: RunCheck | None = None
    change_error: ChangeError | None = None
    measured_scorecard: Scorecard | None = None
    hysteresis_fit: dict[str, float] | None = None

    @property
    def updated(self) -> bool:
        """Whether a new command was made (and may be played)."""
        return self.status is IterationStatus.UPDATED

    @property
    def playable(self) -> bool:
        """Whether ``command`` may be played: a new one, or the previous one kept on convergence."""
        return self.status in (IterationStatus.UPDATED, IterationStatus.CONVERGED)


_EMPTY_PREDICTION = {
    "predicted_displacement": np.zeros((0, 0)),
    "predicted_acceleration": np.zeros((0, 0)),
    "predicted_nrms": {},
    "predicted_peaks": {},
    "utilization": {},
    "objective_measured": float("nan"),
    "objective_predicted": float("nan"),
    "step_penalty": {},
}


def refused(
    common: dict[str, Any],
    status: IterationStatus,
    reason: str,
    elapsed: float,
    *,
    keep_times: bool = False,
    keep_prediction: bool = False,
) -> IterationResult:
    values = dict(common)
    if not keep_times:
        values.update(build_time=elapsed, solve_time=0.0)
    if not keep_prediction:
        for key, value in _EMPTY_PREDICTION.items():
            values.setdefault(key, value)
    return IterationResult(status=status, message=reason, command=np.zeros(0), design=None, **values)
