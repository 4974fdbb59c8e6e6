"""The problem: a building, a record, its shakers, limits and design settings (the data a problem file holds;
read by :mod:`._toml`)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

from ..building import Building
from ..errors import InputError
from ..ground_motion import GroundMotion
from ..limits import LimitSettings
from ..shaker import Shaker
from ._floors import check_one_shaker_a_floor

if TYPE_CHECKING:
    from ..hysteresis import Hysteresis
    from ._uncertainty import UncertaintySet

__all__ = ["DesignSettings", "Problem", "TrackingWeights"]


@dataclass(frozen=True)
class TrackingWeights:
    """Weights of the design objective's terms, one a floor [-].

    Each response is normalised by its base-excitation RMS, so the weights are
    dimensionless: a weight of 1 on a floor's displacement adds that floor's
    squared normalised RMS error (Eq. 28) to the objective.

    Attributes
    ----------
    displacement, velocity, acceleration : tuple of float
        Per floor, relative to the base.
    drift : tuple of float
        Per story i: :math:`x_i - x_{i-1}` (story 1 is floor 1 against the base).
    base_shear : float
        The base shear :math:`1^T (K x + C \\dot x)`.
    """

    displacement: tuple[float, ...]
    velocity: tuple[float, ...]
    acceleration: tuple[float, ...]
    drift: tuple[float, ...]
    base_shear: float = 0.0


@dataclass(frozen=True)
class DesignSettings:
    """The ``[design]`` table.

    Attributes
    ----------
    time_step : float
        Design time step [s]; the record is resampled to it.
    quiet_tail : float
        Zeros appended to the record so the building comes to rest [s].
    csi : bool
        Design through the coupled shaker-building model (True) or assume perfect
        actuation (False).
    objective : str
        ``"tracking"`` (normalised responses, :class:`TrackingWeights`) or
        ``"paper"`` (the paper's Newmark explicit model and unweighted Eq. 19).
    margin : float
        Design limits are the capacities times (1 - margin) [-].
    weights : TrackingWeights
        Objective weights.
    regularization : float
        Weight :math:`\\varepsilon` of the mean squared command,
        :math:`\\varepsilon\\, \\overline{(x_c / (a\\, x_{s,max}))^2}` [-] (for the
        perfect-actuation model its input over :math:`a F_{max} / m_s`), where
        :math:`a \\le 1` is the record's amplitude factor
        (:attr:`~lsss_opt.design.CommandDesign.record_amplitude`, proportional to the
        record's scale below the shaker's capacity): the same at any record scale.
    smoothing : float
        Weight :math:`\\lambda` of the command's smoothness penalty [-], default 0.01:

        .. math::

            \\frac{\\lambda}{N + 1} \\sum_{k=0}^{N} \\left( \\frac{x_c(k+1) - 2 x_c(k) + x_c(k-1)}
            {\\Delta t^2 \\, a_{ref}} \\right)^2, \\qquad a_{ref} = \\mathrm{RMS}(V_{ref}) / m_s,

        the command's acceleration [m/s^2] over :math:`a_{ref}` [m/s^2], the
        moving-mass acceleration whose force equals the RMS base shear
        :math:`V_{ref} = \\sum_i m_i \\ddot u_i` (absolute floor accelerations) of the
        base-excitation response (:math:`x_c(-1) = 0`, at rest before the start;
        :math:`x_c(N+1) = x_c(N)`, held). With CSI off (perfect actuation) the
        command is the stroke and its continuous acceleration at the samples is
        penalised. Without it the optimum plays a Nyquist-rate sawtooth at the
        start (high-frequency motion costs nothing until the force limit); 0.01
        removes it and moves the bundled example's displacement NRMS by under
        0.001. Not used by the paper's objective.
    command_rate_limit : float or None
        Hard bound on the command's rate between samples,
        :math:`|x_c(k) - x_c(k-1)| / \\Delta t \\le (1 - m)` this [m/s]; None
        (``"none"``) for no bound. Needs CSI on (the command is the QP's input there).
    fine_factor : int
        Points a design step on the verification grid (>= 4).
    end_at_rest : bool
        Require the shaker to be at rest at the end: command, stroke, stroke
        velocity and every actuator state zero (the building is left to its
        free vibration, which the post-roll verification covers).
    pade_order : int
        Order of the Padé approximation of a servovalve delay.
    max_refinements : int
        Rounds of adding inter-sample limit constraints.
    post_roll : float
        Time after the command ends that verification keeps simulating [s]; the
        QP holds the limits over it too (the command held, the building's free
        vibration driving the shaker).
    segment : int or None
        Steps a multiple-shooting segment of the lifted QP (1 = every state a
        variable; None = chosen from the model's size); the optimum does not
        depend on it, the solve time does.
    uncertainty : UncertaintySet or None
        ``[design.uncertainty]``: design one command for every model of this set
        (:func:`~lsss_opt.design.design_command` then gives the robust design); None for the nominal only.
    plausible_margin : bool
        True (the default): where the command's sensitivity table (every design has one:
        its peaks with a 2 ms valve delay, moving mass +/-2 %, bulk modulus -20/+10 %,
        stiffness +/-5 %, flow gain +/-7 %, damping x0.6/x1.2, one at a time) projects a
        peak over a capacity on a plausible plant to first order, the nominal design is
        made once more with each limit's margin sized to cover it. False: the design
        limits are the capacities times (1 - margin) only (the table is still reported).
    """

    time_step: float
    quiet_tail: float = 5.0
    csi: bool = True
    objective: str = "tracking"
    margin: float = 0.02
    weights: TrackingWeights | None = None
    regularization: float = 1e-6
    smoothing: float = 0.01
    command_rate_limit: float | None = None
    fine_factor: int = 4
    end_at_rest: bool = True
    pade_order: int = 4
    max_refinements: int = 10
    post_roll: float = 2.0
    segment: int | None = None
    uncertainty: UncertaintySet | None = None
    plausible_margin: bool = True


@dataclass(frozen=True)
class Problem:
    """A command-design problem.

    Attributes
    ----------
    title : str
        Free text.
    building : Building
        The structure.
    record : GroundMotion
        The ground motion as recorded, scaled (its own time step).
    ground_motion : GroundMotion
        The record scaled, resampled to the design time step and padded with
        the quiet tail: the one every design works on.
    shaker : Shaker
        The shaker (the first of several).
    shaker_floor : int
        Floor the shaker stands on, 1-based (the roof unless set).
    design : DesignSettings
        Design settings.
    source : Path or None
        The problem file.
    scale : float
        The factor the record is multiplied by in all [-] (the file's
        ``ground_motion.scale``, times any :meth:`scaled` since).
    other_shakers : tuple of (Shaker, int)
        Shakers 2..k and their floors (1-based), from ``[[shakers]]``; empty for
        one shaker. :attr:`shakers` and :attr:`shaker_floors` list all of them.
    limits : LimitSettings
        The building-side limits of ``[limits]`` and the story heights [m] of
        ``[building] story_heights`` (:mod:`lsss_opt.limits`).
    hysteresis : Hysteresis or None
        ``[building.hysteresis]``: the stories that yield (:mod:`lsss_opt.hysteresis`); None for a
        linear building.
    """

    title: str
    building: Building
    record: GroundMotion
    ground_motion: GroundMotion
    shaker: Shaker
    shaker_floor: int
    design: DesignSettings
    source: Path | None = None
    scale: float = 1.0
    other_shakers: tuple[tuple[Shaker, int], ...] = ()
    limits: LimitSettings = field(default_factory=LimitSettings)
    hysteresis: Hysteresis | None = None

    @property
    def shakers(self) -> tuple[Shaker, ...]:
        """Every shaker, in command order."""
        return (self.shaker, *(shaker for shaker, _ in self.other_shakers))

    @property
    def shaker_floors(self) -> tuple[int, ...]:
        """Every shaker's floor, 1-based, in command order."""
        return (self.shaker_floor, *(floor for _, floor in self.other_shakers))

    @property
    def n_shakers(self) -> int:
        """k."""
        return 1 + len(self.other_shakers)

    def with_shakers(self, shakers: Shaker | tuple[Shaker, ...], floors: int | tuple[int, ...]) -> Problem:
        """The same problem with other shakers: one :class:`Shaker` a floor (1-based),
        or one shaker (all of the same kind) on every floor given.

        Raises
        ------
        InputError
            A floor the building does not have (naming ``shakers[i].floor``).
        """
        floor_list = (floors,) if isinstance(floors, int) else tuple(floors)
        shaker_list = (shakers,) * len(floor_list) if isinstance(shakers, Shaker) else tuple(shakers)
        if not floor_list or len(shaker_list) != len(floor_list):
            raise InputError(
                "shakers", f"got {len(shaker_list)} shakers for {len(floor_list)} floors; expected one a floor"
            )
        for index, floor in enumerate(floor_list):
            self.building.floor_index(floor, field_name=f"shakers[{index}].floor")
        check_one_shaker_a_floor(floor_list)
        pairs = tuple((shaker, int(floor)) for shaker, floor in zip(shaker_list, floor_list, strict=True))
        return replace(self, shaker=pairs[0][0], shaker_floor=pairs[0][1], other_shakers=pairs[1:])

    def scaled(self, factor: float) -> Problem:
        """The same problem with the ground motion multiplied by ``factor`` [-]
        (on top of the file's own scale; recorded in the record's history)."""
        return replace(
            self,
            record=self.record.scaled(factor),
            ground_motion=self.ground_motion.scaled(factor),
            scale=self.scale * factor,
        )

    def at_scale(self, scale: float) -> Problem:
        """The same problem with the record multiplied by ``scale`` in all [-]
        (the file's ``ground_motion.scale`` replaced)."""
        return self.scaled(scale / self.scale)
