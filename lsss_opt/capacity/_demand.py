"""What the paper's own commands demand of the shaker.

The least-squares (Eq. 23) and transfer-function (Eq. 12, matching the shaker's
floor) motion transformations give a moving-mass acceleration under perfect
actuation. From it:

- the uncorrected command is the stroke that acceleration implies,
  :math:`x_c = x_s = x_{sa} - x_p` (the paper's displacement control), from the
  perfect-actuation model with the acceleration linearly interpolated;
- the CSI-corrected command is :math:`X_c = X_{sa} / H_{CSI}` (Eq. 37) with the
  low-pass of :func:`~lsss_opt.csi.default_lowpass_frequency`, on a zero-padded
  DFT. :math:`x_{sa}` usually ends off centre (low-frequency content costs the
  fit nothing); before the transform it is held and brought back to zero over
  a 2 s half-cosine, which is then part of the command.

Each command is played through the continuous coupled model as every designed command is
(:func:`~lsss_opt.design.replay`, :func:`~lsss_opt.design.verify_command`); the
response is linear in the record's scale, so the largest scale at which a command fits every design limit is exact:
(scale of the problem) x (1 - margin) / (largest utilisation), the same design limits
(capacity x (1 - margin)) the constrained design is held to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.fft
from numpy.typing import NDArray

from ..csi import coupled_model, csi_corrected_filter, default_lowpass_frequency, h_csi
from ..design import Verification, replay
from ..least_squares import solve_sparse
from ..model import newmark_models, perfect_actuation_model, simulate
from ..problem import Problem
from ..transfer_function import padded_length, transfer_function_method

__all__ = ["MethodDemand", "paper_method_demands"]

#: Seconds over which an off-centre x_sa is brought back to zero before Eq. 37.
RETURN_TIME = 2.0


@dataclass(frozen=True)
class MethodDemand:
    """A command's peaks against the shaker's limits.

    Attributes
    ----------
    method : str
        ``least_squares``, ``least_squares_csi``, ``tfm``, ``tfm_csi`` or ``qp``.
    command : ndarray
        :math:`x_c` [m] at the design samples.
    verification : Verification
        The coupled model's response (peaks on the fine grid).
    binding : str
        The limit with the largest utilisation.
    max_scale : float or None
        Largest record scale at which the command fits every design limit,
        capacity x (1 - margin), the constrained design's own [-]; None for the
        constrained design (not linear in the scale).
    notes : tuple of str
        How the command was made.
    """

    method: str
    command: NDArray[np.float64]
    verification: Verification
    binding: str
    max_scale: float | None
    notes: tuple[str, ...]


def _play(
    problem: Problem, method: str, command: NDArray[np.float64], notes: tuple[str, ...], linear: bool
) -> MethodDemand:
    verification = replay(problem, command)
    binding = max(verification.utilization, key=verification.utilization.get)
    largest = verification.utilization[binding]
    # One margin everywhere: a scale is found at the design limit, as the constrained design's curve is.
    allowed = 1.0 - problem.design.margin
    max_scale = problem.scale * allowed / largest if linear and largest > 0 else None
    return MethodDemand(method, command, verification, binding, max_scale, notes)


def _perfect_actuation(problem: Problem, acceleration: NDArray[np.float64]) -> tuple[NDArray[np.float64], ...]:
    model = perfect_actuation_model(problem)
    states = simulate(model.system, acceleration)
    inputs = acceleration.reshape(acceleration.shape[0], -1)
    outputs = states @ model.output_matrix.T + inputs @ model.feedthrough.T
    tags = [model.shaker_tag(index) for index in range(model.n_shakers)]
    x_sa = outputs[:, model.outputs.indices([f"x_sa{tag}" for tag in tags])]
    stroke = outputs[:, model.outputs.indices([f"stroke{tag}" for tag in tags])]
    return (x_sa[:, 0], stroke[:, 0]) if len(tags) == 1 else (x_sa, stroke)


def _csi_corrected(problem: Problem, shaker_displacement: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    dt = problem.design.time_step
    ramp = round(RETURN_TIME / dt)
    back = shaker_displacement[-1] * 0.5 * (1 + np.cos(np.pi * np.arange(1, ramp + 1) / ramp))
    target = np.concatenate([shaker_displacement, back])
    model = coupled_model(problem.building, problem.shaker, shaker_floor=problem.shaker_floor)
    n_fft = padded_length(target.size, dt, np.linalg.eigvals(model.a))
    frequencies = scipy.fft.rfftfreq(n_fft, dt)
    frequencies[0] = 1e-6 * frequencies[1]  # H_CSI(0) = 1: the DC term passes unchanged
    cutoff = default_lowpass_frequency(problem.building, problem.shaker, shaker_floor=problem.shaker_floor)
    csi = h_csi(problem.building, problem.shaker, shaker_floor=problem.shaker_floor, frequencies=frequencies)
    spectrum = csi_corrected_filter(scipy.fft.rfft(target, n_fft), csi, frequencies, lowpass_frequency=cutoff)
    return scipy.fft.irfft(spectrum, n_fft)[: target.size], cutoff


def paper_method_demands(problem: Problem) -> dict[str, MethodDemand]:
    """Demand of the paper's least-squares and transfer-function commands, each
    without and with the CSI pre-correction of Eq. 37.

    With several shakers only the least-squares command (Eq. 23, one input a
    shaker, without CSI correction): Eqs. 12 and 37 are written for one shaker.
    """
    building, shaker, dt = problem.building, problem.shaker, problem.design.time_step
    ground = problem.ground_motion.acceleration
    base, top = newmark_models(
        building,
        dt,
        shaker_floors=problem.shaker_floors,
        moving_masses=tuple(one.moving_mass for one in problem.shakers),
    )
    reference = simulate(base, np.concatenate([[0.0], ground]))[1:]
    # The paper's sample j drives step j + 1; on the playback timeline it is at j dt.
    least_squares = solve_sparse(top, reference).shaker_input
    if problem.n_shakers > 1:
        _, stroke = _perfect_actuation(problem, least_squares)
        origin = f"least squares (Eq. 23, Newmark explicit, Eq. 19 unweighted), {problem.n_shakers} shakers"
        return {
            "least_squares": _play(
                problem, "least_squares", stroke, (f"{origin}; commands = the strokes they imply (x_c = x_s)",), True
            )
        }
    tfm = transfer_function_method(
        building,
        ground,
        dt,
        floor=problem.shaker_floor,
        shaker_floor=problem.shaker_floor,
        shaker_mass=shaker.moving_mass,
    )
    demands: dict[str, MethodDemand] = {}
    for name, acceleration, origin in (
        ("least_squares", least_squares, "least squares (Eq. 23, Newmark explicit, Eq. 19 unweighted)"),
        ("tfm", tfm.shaker_acceleration, f"transfer-function filter T{problem.shaker_floor} (Eq. 12)"),
    ):
        shaker_displacement, stroke = _perfect_actuation(problem, acceleration)
        demands[name] = _play(
            problem, name, stroke, (f"{origin}; command = the stroke it implies (x_c = x_s)",), linear=True
        )
        corrected, cutoff = _csi_corrected(problem, shaker_displacement)
        demands[f"{name}_csi"] = _play(
            problem,
            f"{name}_csi",
            corrected,
            (
                f"{origin}; CSI pre-corrected X_c = X_sa / H_CSI (Eq. 37), low-pass {cutoff:.1f} Hz (order 8);"
                f" x_sa ends at {shaker_displacement[-1]:+.3f} m and is brought back to zero over {RETURN_TIME:g} s",
            ),
            linear=True,
        )
    if tfm.noncausal_energy_fraction > 1e-6:
        note = f"{100 * tfm.noncausal_energy_fraction:.2g} % of the filtered command's energy precedes the record"
        for name in ("tfm", "tfm_csi"):
            demands[name] = MethodDemand(**{**demands[name].__dict__, "notes": (*demands[name].notes, note)})
    return demands
