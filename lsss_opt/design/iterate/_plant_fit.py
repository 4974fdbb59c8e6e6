"""The plant as a measured run shows it: the design model's building modes and
hydraulics re-estimated from the run (:func:`fit_plant`), for iterating a
command (:mod:`.iterate`).

Iterating on the nominal model alone learns at the rate
:math:`|1 - G_{true}(j\\omega) / G_{model}(j\\omega)|` per run. Near the first
mode that ratio is set by the frequency and damping errors: with the paper's
example, a true first mode 4 % low and 1.5 times as damped gives
:math:`G_t / G_m = 0.52 - 0.28j` at the model's resonance, an error 0.56 times
the last run's after each update, which is what the runs showed (0.45, 0.25,
0.15, 0.11, 0.09). With the plant re-estimated from the run (iterative learning
control with a model update) the next command is computed on a model whose
ratio is near 1, and the carried error is only what the estimate leaves.

The estimate keeps the design model's structure: the building's modes below
the learning band's edge get a frequency and a damping ratio each,

.. math::

    K' = K + M \\Phi_f \\,\\mathrm{diag}(\\omega_i'^2 - \\omega_i^2)\\, \\Phi_f^T M, \\qquad
    C' = C + M \\Phi_f \\,\\mathrm{diag}(2 \\zeta_i' \\omega_i' - 2 \\zeta_i \\omega_i)\\, \\Phi_f^T M

(mass-orthonormal shapes :math:`\\Phi^T M \\Phi = I`: the other modes, the shapes
and the mass are unchanged), and the shaker its oil bulk modulus
:math:`\\beta` and servovalve flow gain :math:`k_q` (Eqs. 30-33). The
parameters (logarithms of their ratios to the nominal values) minimise the
run's misfit below the learning cutoff,

.. math::

    J(\\theta) = \\sum_c \\frac{\\lVert y_{meas,c} - y_c(\\theta)\\rVert^2}{\\lVert y_{nom,c}\\rVert^2}
    + \\lambda \\lVert\\theta\\rVert^2

over the measured floors' accelerations and displacements (the acceleration
error integrated as for the iteration), the stroke and the force, by
``scipy.optimize.least_squares`` (bounded trust region). The estimate is used
only when it lowers the misfit by :data:`MIN_IMPROVEMENT`.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from ...building import Building
from ...model import build_design_model
from ...problem import Problem
from ...shaker import Shaker
from ._measured import MeasuredRun, integrate_error, lowpass
from ._playback import as_recorded

__all__ = ["MAX_FIT_MODES", "PlantFit", "fit_plant"]

#: Most building modes re-estimated (the lowest ones below the learning cutoff).
MAX_FIT_MODES = 4
#: Bounds of the frequency ratios (x 1/1.3 .. x 1.3), damping ratios (x 1/5 ..
#: x 5) and shaker ratios (x 1/2 .. x 2) [-].
FREQUENCY_BOUND = np.log(1.3)
DAMPING_BOUND = np.log(5.0)
SHAKER_BOUND = np.log(2.0)
#: Weight :math:`\lambda` of the pull towards the nominal values [-]: a
#: parameter the run does not excite stays where it was.
PRIOR_WEIGHT = 1e-4
#: The estimate is used only when it lowers the misfit by at least this fraction.
MIN_IMPROVEMENT = 0.05


@dataclass(frozen=True)
class PlantFit:
    """The plant re-estimated from a run.

    Attributes
    ----------
    used : bool
        Whether the estimate replaced the nominal model.
    building, shaker : Building, Shaker
        The estimated plant (the nominal ones when not used).
    parameters, nominal : dict
        ``f<i>_hz`` [Hz], ``zeta<i>`` [-] of each fitted mode,
        ``bulk_modulus_pa`` [Pa], ``flow_gain_m3_s_v`` [m^3/s/V].
    misfit_nominal, misfit_fitted : float
        :math:`J` at the nominal values and at the estimate (without the prior) [-].
    evaluations : int
        Model playbacks the fit took.
    fit_time : float
        [s].
    message : str
        One line for the report.
    """

    used: bool
    building: Building
    shaker: Shaker
    parameters: dict[str, float]
    nominal: dict[str, float]
    misfit_nominal: float
    misfit_fitted: float
    evaluations: int
    fit_time: float
    message: str

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary."""
        return {
            "used": self.used,
            "parameters": dict(self.parameters),
            "nominal": dict(self.nominal),
            "misfit_nominal": self.misfit_nominal,
            "misfit_fitted": self.misfit_fitted,
            "evaluations": self.evaluations,
            "fit_time_s": self.fit_time,
            "message": self.message,
        }


def _building(
    building: Building, modes: list[int], ratios: NDArray[np.float64], zetas: NDArray[np.float64]
) -> Building:
    properties = building.modal_properties()
    omega = properties.circular_frequencies[modes]
    zeta = properties.damping_ratios[modes]
    shapes = building.mass @ properties.shapes[:, modes]
    new_omega = omega * ratios
    stiffness = building.stiffness + shapes @ np.diag(new_omega**2 - omega**2) @ shapes.T
    damping = building.damping + shapes @ np.diag(2 * zetas * new_omega - 2 * zeta * omega) @ shapes.T
    symmetric = 0.5
    return dataclasses.replace(
        building,
        stiffness=symmetric * (stiffness + stiffness.T),
        damping=symmetric * (damping + damping.T),
        description=f"{building.description} (re-estimated from a run)".strip(),
    )


class _RunMisfit:
    """The run's misfit :math:`J(\\theta)` as a function of the fitted parameters :math:`\\theta`: the log
    ratios of the low modes' frequencies, then of their damping ratios, then of the shaker's bulk modulus
    and flow gain to the nominal values [-]; the nominal model is played back once, for the scales."""

    def __init__(
        self, problem: Problem, played: NDArray[np.float64], run: MeasuredRun, *, cutoff: float, highpass: float
    ) -> None:
        self.problem = problem
        self.played = played
        self.dt = problem.design.time_step
        self.cutoff = cutoff
        self.highpass = highpass
        self.properties = problem.building.modal_properties()
        self.modes = [i for i, f in enumerate(self.properties.frequencies) if f < cutoff][:MAX_FIT_MODES]
        self.n_modes = len(self.modes)
        self.n_parameters = 2 * self.n_modes + 2
        self.floors = sorted(run.floors)
        # The outputs the misfit compares (the other channels of a playback are not filtered).
        self.compared = (*(f"{kind}{floor}" for floor in self.floors for kind in "ax"), "stroke", "force")
        measured = {f"a{floor}": self.band(run.floors[floor]) for floor in self.floors}
        measured["stroke"], measured["force"] = self.band(run.stroke), self.band(run.force)
        self.banded = (*(f"a{floor}" for floor in self.floors), "stroke", "force")
        self.measured_columns = np.column_stack([measured[name] for name in self.banded])
        self.evaluations = 0
        self.nominal_outputs = self.playback(np.zeros(self.n_parameters))
        self.scales = self._scales(self.nominal_outputs)
        self.norm = 1.0 / np.sqrt(played.size)

    def band(self, values: NDArray[np.float64]) -> NDArray[np.float64]:
        """``values`` below the learning cutoff."""
        return lowpass(values, self.dt, self.cutoff, 4)

    def _scales(self, outputs: dict[str, NDArray[np.float64]]) -> dict[str, float]:
        scales: dict[str, float] = {}
        for floor in self.floors:
            scales[f"a{floor}"] = _rms(self.band(outputs[f"a{floor}"]))
            scales[f"x{floor}"] = _rms(outputs[f"x{floor}"])
        scales["stroke"] = _rms(outputs["stroke"])
        scales["force"] = _rms(outputs["force"])
        return scales

    def plant(self, theta: NDArray[np.float64]) -> tuple[Building, Shaker]:
        """The building and shaker at ``theta``."""
        building, shaker, n_modes = self.problem.building, self.problem.shaker, self.n_modes
        ratios = np.exp(theta[:n_modes])
        zetas = self.properties.damping_ratios[self.modes] * np.exp(theta[n_modes : 2 * n_modes])
        fitted = _building(building, self.modes, ratios, zetas) if n_modes else building
        changed = shaker.with_values(
            bulk_modulus=shaker.bulk_modulus * float(np.exp(theta[2 * n_modes])),
            flow_gain=shaker.flow_gain * float(np.exp(theta[2 * n_modes + 1])),
        )
        return fitted, changed

    def playback(self, theta: NDArray[np.float64], names: tuple[str, ...] | None = None) -> dict[str, NDArray]:
        """The outputs ``names`` (default: every compared one) of the played command on the plant at ``theta``
        (one evaluation)."""
        self.evaluations += 1
        fitted, changed = self.plant(theta)
        model = build_design_model(dataclasses.replace(self.problem, building=fitted, shaker=changed))
        return as_recorded(model, self.played, self.dt, self.compared if names is None else names)

    def terms(self, outputs: dict[str, NDArray[np.float64]]) -> NDArray[np.float64]:
        """The misfit's terms (without the prior): :math:`J` is their sum of squares."""
        n_floors = len(self.floors)
        # Every channel filtered and integrated at once, column by column (as one at a time).
        errors = self.measured_columns - self.band(np.column_stack([outputs[name] for name in self.banded]))
        _, displacements = integrate_error(errors[:, :n_floors], self.dt, self.highpass)
        parts = []
        for index, floor in enumerate(self.floors):
            parts.append(errors[:, index] / self.scales[f"a{floor}"])
            parts.append(displacements[:, index] / self.scales[f"x{floor}"])
        parts.append(errors[:, n_floors] / self.scales["stroke"])
        parts.append(errors[:, n_floors + 1] / self.scales["force"])
        return self.norm * np.concatenate(parts)

    def residual(self, theta: NDArray[np.float64]) -> NDArray[np.float64]:
        """The least-squares residual: the misfit's terms and the prior's pull towards the nominal values."""
        # The terms read the banded channels only (the displacements come from the integrated acceleration
        # errors): the floors' displacements, 3 of 8 channels, are not played back (each channel alone, so the
        # same numbers).
        return np.concatenate([self.terms(self.playback(theta, self.banded)), np.sqrt(PRIOR_WEIGHT) * theta])


def _describe(building: Building, shaker: Shaker, modes: list[int]) -> dict[str, float]:
    """``f<i>_hz`` [Hz] and ``zeta<i>`` [-] of each fitted mode, ``bulk_modulus_pa`` [Pa], ``flow_gain_m3_s_v``."""
    props = building.modal_properties()
    values: dict[str, float] = {}
    for i in modes:
        values[f"f{i + 1}_hz"] = float(props.frequencies[i])
        values[f"zeta{i + 1}"] = float(props.damping_ratios[i])
    values["bulk_modulus_pa"] = float(shaker.bulk_modulus)
    values["flow_gain_m3_s_v"] = float(shaker.flow_gain)
    return values


def fit_plant(
    problem: Problem,
    played: NDArray[np.float64],
    run: MeasuredRun,
    *,
    cutoff: float,
    highpass: float,
    max_evaluations: int = 60,
) -> PlantFit:
    """Re-estimate the building's low modes and the shaker's bulk modulus and
    flow gain from a run of ``played`` (the command as played [m]).

    Parameters
    ----------
    problem
        The design problem (its building and shaker are the starting point).
    played
        The command samples the run played, at its level [m].
    run
        The run's channels at the design samples, aligned (:func:`._measured.resample_channels`).
    cutoff
        Upper edge of the band compared [Hz] (the iteration's learning cutoff).
    highpass
        High-pass of the acceleration-error integration [Hz].
    max_evaluations
        Most model playbacks for the least-squares fit.

    Notes
    -----
    The recorder's start time is not a parameter here: the servovalve delay,
    which the design model does not carry, is a pure lag of every channel as
    a start time is, and a fit given both moved the start by the lag (0.8 ms
    with the paper's example and a 2 ms valve delay). Giving the servovalve
    delay as a parameter was tried too: near the loop's stability margin
    (2.3 ms with the paper's gains) the fit did not converge.
    """
    start = time.perf_counter()
    misfit = _RunMisfit(problem, played, run, cutoff=cutoff, highpass=highpass)
    n_modes, n_parameters = misfit.n_modes, misfit.n_parameters
    bound = np.concatenate(
        [np.full(n_modes, FREQUENCY_BOUND), np.full(n_modes, DAMPING_BOUND), np.full(2, SHAKER_BOUND)]
    )
    initial = misfit.terms(misfit.nominal_outputs)
    misfit_nominal = float(initial @ initial)
    solution = least_squares(
        misfit.residual,
        np.zeros(n_parameters),
        bounds=(-bound, bound),
        method="trf",
        x_scale=np.full(n_parameters, 0.05),
        diff_step=1e-4,
        ftol=1e-6,
        xtol=1e-6,
        max_nfev=max_evaluations,
    )
    fitted_terms = misfit.terms(misfit.playback(solution.x, misfit.banded))
    misfit_fitted = float(fitted_terms @ fitted_terms)
    fitted_building, fitted_shaker = misfit.plant(solution.x)
    building, shaker = problem.building, problem.shaker
    nominal = _describe(building, shaker, misfit.modes)
    parameters = _describe(fitted_building, fitted_shaker, misfit.modes)
    used = bool(misfit_fitted <= (1.0 - MIN_IMPROVEMENT) * misfit_nominal)
    changes = ", ".join(f"{key} {parameters[key] / nominal[key] - 1:+.1%}" for key in parameters)
    message = (
        f"plant re-estimated from the run: misfit {misfit_fitted:.3g} (nominal {misfit_nominal:.3g}); {changes}"
        if used
        else f"plant estimate not used: misfit {misfit_fitted:.3g} against the nominal model's {misfit_nominal:.3g}"
    )
    return PlantFit(
        used=used,
        building=fitted_building if used else building,
        shaker=fitted_shaker if used else shaker,
        parameters=parameters,
        nominal=nominal,
        misfit_nominal=misfit_nominal,
        misfit_fitted=misfit_fitted,
        evaluations=misfit.evaluations,
        fit_time=time.perf_counter() - start,
        message=message,
    )


def _rms(values: NDArray[np.float64]) -> float:
    value = float(np.sqrt(np.mean(values**2)))
    return value if value > 0 else 1.0
