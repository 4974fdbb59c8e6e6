"""What an iteration aims at (:mod:`.iterate`): the base-excited response of the
best model it has.

The point of a test is the building's own earthquake response. Before any run
the best model of the building is the problem's; once a run has re-estimated
the plant (:func:`._plant_fit.fit_plant`), it is the fitted building, whose
base-excited response (Eq. 2 under the record) can differ from the problem
model's by much more than the loop's error: on the paper's plant with its
first mode 4 % low and 1.5 times as damped, by a displacement NRMS of 0.5.
Aiming at the problem model's response there converges to the wrong motion.

``target="fitted"`` (the default) aims at the fitted building's response,
recomputed after every fit (the problem's when no fit is used);
``target="problem"`` keeps the problem model's. Both are reported.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ...errors import InputError
from ...model import reference_outputs
from ...problem import Problem
from ._errors import nrms

__all__ = ["TARGETS", "Target", "check_target", "iteration_targets", "nrms_by_target"]

#: The targets an iteration may aim at.
TARGETS = ("fitted", "problem")


@dataclass(frozen=True)
class Target:
    """A base-excited response an iteration can aim at.

    Attributes
    ----------
    name : str
        ``"fitted"`` (the building re-estimated from the run) or ``"problem"``.
    description : str
        One line for the report.
    problem : Problem
        The problem whose building responds (the fitted building in place of the problem's for ``"fitted"``).
    reference : ndarray
        Floor displacements, velocities and accelerations relative to the base, (N+1, 3n) [m, m/s, m/s^2].
    """

    name: str
    description: str
    problem: Problem
    reference: NDArray[np.float64]

    @property
    def displacement(self) -> NDArray[np.float64]:
        """(N+1, n) [m]."""
        return self.reference[:, : self.problem.building.n_floors]

    @property
    def acceleration(self) -> NDArray[np.float64]:
        """(N+1, n) [m/s^2]."""
        return self.reference[:, 2 * self.problem.building.n_floors :]


def check_target(target: str) -> str:
    """The target's name, or an input error naming the choices."""
    if target not in TARGETS:
        raise InputError("target", f"got {target!r}; expected one of {', '.join(map(repr, TARGETS))}")
    return target


def iteration_targets(problem: Problem, fitted: Problem | None, requested: str) -> tuple[Target, dict[str, Target]]:
    """The target aimed at and every target reported (``problem`` always, ``fitted`` when a fit is used)."""
    targets = {
        "problem": Target("problem", "the problem model's base-excited response", problem, reference_outputs(problem))
    }
    if fitted is not None:
        targets["fitted"] = Target(
            "fitted",
            "the base-excited response of the building re-estimated from this run",
            fitted,
            reference_outputs(fitted),
        )
    aim = targets["fitted"] if requested == "fitted" and "fitted" in targets else targets["problem"]
    return aim, targets


def nrms_by_target(
    targets: dict[str, Target],
    displacement: dict[int, NDArray[np.float64]],
    acceleration: dict[int, NDArray[np.float64]],
) -> dict[str, dict[str, float]]:
    """Eq. 28 of the given floors against each target (``x<i>``, ``a<i>``)."""
    return {
        name: nrms(target.displacement, target.acceleration, displacement, acceleration, problem=target.problem)
        for name, target in targets.items()
    }
