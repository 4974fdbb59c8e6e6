"""Result types of the capacity check."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..design import ActiveInterval, CommandDesign, DesignStatus, Verification
from ..problem import Problem
from ..scorecard import Scorecard
from ._demand import MethodDemand

__all__ = ["CapacityReport", "CheckedCommand", "CurvePoint"]


@dataclass(frozen=True)
class CurvePoint:
    """One record scale on the capacity curve.

    Attributes
    ----------
    scale : float
        Record scale [-].
    nrms_max : float or None
        Largest per-floor displacement NRMS (Eq. 28) of the verified command [-];
        None when no verified command was made.
    status : str
        The design's status (for a given command: ``verified`` when it fits every
        design limit, capacity x (1 - margin), at that scale, else ``limits_exceeded``).
    binding : tuple of str
        Limits the command sits on (a design: within 0.1 % of its design limit;
        a given command: its largest utilisation), e.g. ``("stroke_m",)``.
    peaks, peak_times, utilization : dict
        Of the command at this scale, keys ``stroke_m``, ``force_n``,
        ``flow_m3_s``: [m], [N], [m^3/s]; [s]; [-]. Empty without a command.
    source : str
        ``design`` (a design at this scale), ``unconstrained optimum scaled`` (below the scale where it reaches
        no limit, where the design is that optimum) or ``command scaled`` (a given command).
    """

    scale: float
    nrms_max: float | None
    status: str
    binding: tuple[str, ...] = ()
    peaks: dict[str, float] = field(default_factory=dict)
    peak_times: dict[str, float] = field(default_factory=dict)
    utilization: dict[str, float] = field(default_factory=dict)
    source: str = "design"

    def reproducible(self, threshold: float) -> bool:
        """Verified and within the fidelity threshold."""
        return self.status == DesignStatus.VERIFIED.value and self.nrms_max is not None and self.nrms_max <= threshold


@dataclass(frozen=True)
class CheckedCommand:
    """The command the report is about: the constrained design at the problem's
    scale, or the command given to check.

    Attributes
    ----------
    label : str
        How tables and figures name it.
    given : bool
        True for a given command.
    time, command : ndarray
        Sample times [s] and :math:`x_c` [m].
    verification : Verification
        The command played through the continuous coupled model.
    nrms : dict
        ``x1..xn``, ``a1..an`` (Eq. 28) of the verified responses [-].
    active : tuple of ActiveInterval
        Where it sits on a limit (a given command: at 99.9 % of the capacity or over).
    reference_displacement, reference_acceleration : ndarray
        Base-excitation responses (N+1, n) [m], [m/s^2].
    max_scale : float or None
        A given command: the largest record scale at which it, scaled with the
        record, fits every design limit, capacity x (1 - margin), as the
        constrained design's curve does (exact: linear) [-]; None for the design.
    scorecard : Scorecard or None
        Its verified responses scored as earthquake engineers do (:mod:`lsss_opt.scorecard`), at the
        problem's scale; None without a verified command.
    """

    label: str
    given: bool
    time: NDArray[np.float64]
    command: NDArray[np.float64]
    verification: Verification
    nrms: dict[str, float]
    active: tuple[ActiveInterval, ...]
    reference_displacement: NDArray[np.float64]
    reference_acceleration: NDArray[np.float64]
    max_scale: float | None = None
    scorecard: Scorecard | None = None

    @property
    def nrms_max(self) -> float:
        """Largest displacement NRMS [-]."""
        return max(value for key, value in self.nrms.items() if key.startswith("x"))


@dataclass(frozen=True)
class CapacityReport:
    """Everything the capacity check found.

    Attributes
    ----------
    problem : Problem
        What was checked.
    limits : dict
        ``stroke_m`` [m], ``force_n`` [N], ``flow_m3_s`` [m^3/s].
    methods : dict of MethodDemand
        ``least_squares``, ``least_squares_csi``, ``tfm``, ``tfm_csi``, then
        ``qp`` (the constrained design) or ``given`` (the given command).
    checked : CheckedCommand
        The command the report describes.
    design : CommandDesign or None
        The constrained design at the problem's scale; None when a command was
        given (nothing is designed then but the unconstrained reference).
    unconstrained_nrms : dict
        Normalised RMS errors of the unconstrained optimum of the same objective.
    command_nrms : dict
        Normalised RMS errors of the checked command (``checked.nrms``).
    capacity_curve : tuple of CurvePoint
        Constrained designs at the scales the search for the largest reproducible
        scale tried (or at the scales asked, only those), and the unconstrained
        optimum scaled below the free scale; for a given command, that command
        scaled with the record.
    max_reproducible_scale : float or None
        Largest scale whose verified command keeps every floor's displacement
        NRMS at or below the threshold, to 1 % (bracketed by the search); with
        the scales asked, the largest of them that passes; None when none does.
    nrms_threshold : float
        The threshold [-].
    stopped_by : str
        What stops it above the largest reproducible scale: ``"fidelity"``,
        ``"capacity"`` (with the limit in the summary), ``"solver"`` or ``""``
        (nothing within the scales tried).
    summary : tuple of str
        The answers in sentences, first the three questions.
    """

    problem: Problem
    limits: dict[str, float]
    methods: dict[str, MethodDemand]
    checked: CheckedCommand
    design: CommandDesign | None
    unconstrained_nrms: dict[str, float]
    command_nrms: dict[str, float]
    capacity_curve: tuple[CurvePoint, ...]
    max_reproducible_scale: float | None
    nrms_threshold: float
    stopped_by: str
    summary: tuple[str, ...]
