"""The nonlinear design's result: the SCP command, its steps, its verification through the
independent integrator, and the linear design it started from."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._result import CommandDesign

__all__ = ["NonlinearDesign", "ScpStep"]


@dataclass(frozen=True)
class ScpStep:
    """One SCP step: the true nonlinear objective before and after, the QP's prediction and whether the
    step was taken.

    Attributes
    ----------
    objective, predicted, achieved : float
        The nonlinear objective at the step's start, the linearised QP's value at its solution and the
        nonlinear objective there [-].
    radius : float
        The trust region's radius [m] of the solve.
    accepted : bool
        Whether the step was taken.
    qp_time, simulate_time : float
        The QP's build and solve time and the linearisation and nonlinear plays' time [s].
    """

    objective: float
    predicted: float
    achieved: float
    radius: float
    accepted: bool
    qp_time: float
    simulate_time: float


@dataclass(frozen=True)
class NonlinearDesign:
    """A command designed for a building with hysteretic stories by sequential convex programming.

    Attributes
    ----------
    status : str
        ``"verified"`` (every peak within its capacity through the independent integrator, between samples
        too), ``"limits_exceeded"``, or ``"failed"`` (no step could be solved); only a verified design has
        a command to play.
    message : str
        One sentence on the outcome.
    time, command : ndarray
        Samples 0..N [s] and the command :math:`x_c` [m] ((N+1,), (N+1, k) with several shakers).
    steps : tuple of ScpStep
        Every SCP step tried.
    converged : bool
        Whether the last step's relative decrease was within ``tolerance``.
    tolerance : float
        The stopping tolerance on the objective's relative decrease [-].
    design_time, linear_time : float
        Wall time of the whole design and of its linear starting design [s].
    nrms, nrms_linear : dict
        Floor displacement NRMS (Eq. 28) against the nonlinear target of the SCP command (played through
        solve_ivp) and of the linear design's command (through the package's integrator) (``x1``.., [-]).
    peaks, limits : dict
        Verified peaks and capacities [SI] (``stroke``, ``force``, ``flow``), from the fine grid.
    drift_peaks, target_drift_peaks, residual_drifts, target_residual_drifts : dict
        Peak and residual (end of the post-roll) story drifts [m], prediction and target (``drift1``..).
    ductility : dict
        Peak drift over yield drift of each hysteretic story in the target [-].
    loops : dict
        Story force against drift of each hysteretic story, target and prediction at the samples:
        ``{"story1": {"target_drift", "target_force", "drift", "force"}}`` [m, N].
    amplitude : float
        The target's largest RMS story drift [m] (the amplitude this design is at).
    notes : tuple of str
        What a reader should know: the hysteresis model's own amplitude and whether this extrapolates.
    linear : CommandDesign
        The linear design the SCP started from.
    predicted : dict of str to ndarray
        The verification's outputs at samples 0..N (solve_ivp): ``x_sa``, ``stroke``, ``force``, ``flow``,
        ``x<i>``, ``drift<i>``, ``story_force<i>`` [SI].
    """

    status: str
    message: str
    time: NDArray[np.float64]
    command: NDArray[np.float64] | None
    steps: tuple[ScpStep, ...]
    converged: bool
    tolerance: float
    design_time: float
    linear_time: float
    nrms: dict[str, float]
    nrms_linear: dict[str, float]
    peaks: dict[str, float]
    limits: dict[str, float]
    drift_peaks: dict[str, float]
    target_drift_peaks: dict[str, float]
    residual_drifts: dict[str, float]
    target_residual_drifts: dict[str, float]
    ductility: dict[str, float]
    loops: dict[str, dict[str, NDArray[np.float64]]] = field(repr=False)
    amplitude: float
    notes: tuple[str, ...]
    linear: CommandDesign = field(repr=False)
    predicted: dict[str, NDArray[np.float64]] = field(default_factory=dict, repr=False)

    @property
    def verified(self) -> bool:
        """Whether the command may be played."""
        return self.status == "verified"

    @property
    def n_steps(self) -> int:
        """SCP steps taken (accepted)."""
        return sum(1 for step in self.steps if step.accepted)

    def summary(self) -> dict[str, Any]:
        """The JSON-able numbers (no arrays): what ``design.json`` holds for a nonlinear design."""
        return {
            "status": self.status,
            "message": self.message,
            "method": "sequential convex programming",
            "scp_steps": self.n_steps,
            "scp_tries": len(self.steps),
            "converged": self.converged,
            "tolerance": self.tolerance,
            "design_time_s": self.design_time,
            "linear_design_time_s": self.linear_time,
            "nrms": self.nrms,
            "nrms_linear_design": self.nrms_linear,
            "peaks": self.peaks,
            "limits": self.limits,
            "drift_peaks_m": self.drift_peaks,
            "target_drift_peaks_m": self.target_drift_peaks,
            "residual_drifts_m": self.residual_drifts,
            "target_residual_drifts_m": self.target_residual_drifts,
            "ductility": self.ductility,
            "amplitude_rms_drift_m": self.amplitude,
            "notes": list(self.notes),
            "steps": [
                {
                    "objective": step.objective,
                    "predicted": step.predicted,
                    "achieved": step.achieved,
                    "trust_radius_m": step.radius,
                    "accepted": step.accepted,
                    "qp_time_s": step.qp_time,
                    "simulate_time_s": step.simulate_time,
                }
                for step in self.steps
            ],
        }
