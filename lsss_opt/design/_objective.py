"""The design QP's objective: the tracked outputs and their weights (Eq. 28's normalised errors), the
command's own penalty (regularisation and smoothness), and an iteration's change and roughness
penalties; :func:`._qp.build_qp` assembles them with the rows of :mod:`._rows`."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..errors import InputError
from ..lifted import Lifting
from ..model import DesignModel, plan_tracked_terms
from ..plan import is_plan
from ..problem import DesignSettings, Problem
from ._rows import Triplets

__all__ = [
    "TrackedOutputs",
    "add_change_penalty",
    "add_command_penalties",
    "add_iteration_penalties",
    "add_roughness",
    "add_tracking",
    "build_tracked_outputs",
    "command_penalty",
    "smoothing_penalty_weights",
    "with_stroke_acceleration",
]


@dataclass(frozen=True)
class TrackedOutputs:
    """The objective's terms: output rows, their reference and weights.

    Attributes
    ----------
    names : tuple of str
        One a term.
    rows : ndarray
        :math:`C_t` (n_t, nz) on the model's states.
    feedthrough : ndarray
        :math:`D_t` (n_t,) with one input, (n_t, nu) with several.
    reference : ndarray
        :math:`r` (N, n_t) at steps 1..N.
    weights : ndarray
        :math:`w_j / (N \\sigma_j^2)` (n_t,) (or the paper's uniform weight).
    """

    names: tuple[str, ...]
    rows: NDArray[np.float64]
    feedthrough: NDArray[np.float64]
    reference: NDArray[np.float64]
    weights: NDArray[np.float64]


def build_tracked_outputs(problem: Problem, model: DesignModel, reference: NDArray[np.float64]) -> TrackedOutputs:
    """Terms of the objective for the problem's weights.

    ``reference`` is what :func:`~lsss_opt.model.reference_outputs` gives:
    for the ``paper`` model the Newmark states z(1..N); otherwise the base
    responses [x, v, a] at samples 0..N (sample 0 is dropped here: both
    responses start at rest).
    """
    if model.kind == "paper":
        n_steps = reference.shape[0]
        # Eq. 19 is unweighted; one common factor keeps the objective of order one.
        weight = 1.0 / max(float(np.sum(reference**2)), np.finfo(float).tiny)
        return TrackedOutputs(
            names=model.output_names,
            rows=model.output_matrix,
            feedthrough=model.feedthrough[:, 0] if model.n_inputs == 1 else model.feedthrough,
            reference=reference,
            weights=np.full(reference.shape[1], weight),
        )
    building = problem.building
    if is_plan(building):  # each tracked plan point's x and y displacement (lsss_opt.model._plan)
        return TrackedOutputs(*plan_tracked_terms(problem, model, reference))
    n = building.n_floors
    weights_table = problem.design.weights
    base = reference[1:]
    x_ref, v_ref, a_ref = base[:, :n], base[:, n : 2 * n], base[:, 2 * n :]
    names: list[str] = []
    rows: list[NDArray[np.float64]] = []
    feedthrough: list[float] = []
    references: list[NDArray[np.float64]] = []
    raw_weights: list[float] = []

    def add(name: str, row: NDArray[np.float64], d, ref: NDArray[np.float64], weight: float) -> None:
        if weight > 0:
            names.append(name)
            rows.append(row)
            feedthrough.append(d)
            references.append(ref)
            raw_weights.append(weight)

    for i in range(n):
        for kind, ref, weights in (
            ("x", x_ref, weights_table.displacement),
            ("v", v_ref, weights_table.velocity),
            ("a", a_ref, weights_table.acceleration),
        ):
            row, d = model.row(f"{kind}{i + 1}")
            add(f"{kind}{i + 1}", row, d, ref[:, i], weights[i])
    for i in range(n):
        row, d = model.row(f"x{i + 1}")
        ref = x_ref[:, i].copy()
        if i > 0:
            below, d_below = model.row(f"x{i}")
            row, d, ref = row - below, d - d_below, ref - x_ref[:, i - 1]
        add(f"drift{i + 1}", row, d, ref, weights_table.drift[i])
    if weights_table.base_shear > 0:
        stiffness_sum = np.ones(n) @ building.stiffness
        damping_sum = np.ones(n) @ building.damping
        row = sum(
            stiffness_sum[i] * model.row(f"x{i + 1}")[0] + damping_sum[i] * model.row(f"v{i + 1}")[0] for i in range(n)
        )
        no_input = 0.0 if model.n_inputs == 1 else np.zeros(model.n_inputs)
        add("base_shear", row, no_input, x_ref @ stiffness_sum + v_ref @ damping_sum, weights_table.base_shear)
    reference_matrix = np.column_stack(references)
    n_steps = reference_matrix.shape[0]
    mean_square = np.mean(reference_matrix**2, axis=0)
    if np.any(mean_square == 0):
        zero = names[int(np.argmax(mean_square == 0))]
        raise InputError("design.weights", f"the base-excitation response {zero!r} is zero: it cannot be normalised")
    return TrackedOutputs(
        names=tuple(names),
        rows=np.array(rows),
        feedthrough=np.array(feedthrough),
        reference=reference_matrix,
        weights=np.array(raw_weights) / (n_steps * mean_square),
    )


def add_change_penalty(
    hessian: Triplets,
    linear: NDArray[np.float64],
    lifting: Lifting,
    scale: NDArray[np.float64],
    weights: tuple[float, float],
    previous_input: NDArray[np.float64] | None,
) -> tuple[float, NDArray[np.float64]]:
    """rho/N sum delta^2 + rho_2/N sum (second difference of delta)^2 on the
    scaled inputs (see build_qp); returns its constant and its linear coefficients
    of the scaled inputs u(0..N) (N + 1,)."""
    n_steps = lifting.n_steps
    previous = np.asarray(previous_input, dtype=float) if previous_input is not None else None
    if previous is None or previous.shape != (n_steps + 1,) or not np.all(np.isfinite(previous)):
        shape = None if previous is None else previous.shape
        raise InputError("previous_input", f"got shape {shape}; expected {n_steps + 1} finite samples")
    columns = np.array([lifting.input_column(step) for step in range(n_steps + 1)])
    target = previous / scale[columns]
    step_weight, smooth_weight = weights
    second = sp.diags([1.0, -2.0, 1.0], [0, 1, 2], shape=(max(n_steps - 1, 0), n_steps + 1))
    matrix = sp.csr_array(step_weight * sp.eye(n_steps + 1) + smooth_weight * (second.T @ second)) / n_steps
    upper = sp.triu(matrix, format="coo")
    hessian.add(columns[upper.row], columns[upper.col], upper.data)
    # As for the tracking terms: 2 x (1/2 x'Px + q'x) + constant is the sum.
    gradient = matrix @ target
    linear[columns] -= gradient
    return float(target @ gradient), -gradient


def add_roughness(hessian: Triplets, lifting: Lifting, weight: float) -> None:
    """rho_4/N sum (fourth difference of the scaled input)^2 (see build_qp)."""
    n_steps = lifting.n_steps
    columns = np.array([lifting.input_column(step) for step in range(n_steps + 1)])
    fourth = sp.diags([1.0, -4.0, 6.0, -4.0, 1.0], [0, 1, 2, 3, 4], shape=(max(n_steps - 3, 0), n_steps + 1))
    upper = sp.triu(sp.csr_array(weight / n_steps * (fourth.T @ fourth)), format="coo")
    hessian.add(columns[upper.row], columns[upper.col], upper.data)


def command_penalty(n_steps: int, regularization: float, smoothing: float) -> sp.coo_array:
    """One command's penalty in the objective, on its scaled samples :math:`\\hat u_0..\\hat u_N`:
    the upper triangle of :math:`R` in :math:`\\tfrac12 \\hat u^T R \\hat u`,

    .. math::

        \\frac{\\varepsilon}{N} \\sum_{k=1}^{N} \\hat u_k^2
        + w \\sum_{k=0}^{N} (\\hat u_{k+1} - 2 \\hat u_k + \\hat u_{k-1})^2,

    with :math:`\\hat u_{-1} = 0` (at rest before the start) and :math:`\\hat u_{N+1} = \\hat u_N`
    (held in the post-roll): the kinks at either end count too. ``smoothing`` is w
    (:math:`\\lambda / (N + 1)` over :math:`(\\Delta t^2 a_{ref})^2` in the input's scale).
    """
    diagonal = sp.diags(np.concatenate([[0.0], np.full(n_steps, regularization / n_steps)]), format="csr")
    matrix = sp.csr_array(diagonal)
    if smoothing > 0 and n_steps >= 2:
        main = np.full(n_steps + 1, -2.0)
        main[-1] = -1.0  # u_{N+1} = u_N
        ones = np.ones(n_steps)
        second = sp.csr_array(sp.diags([ones, main, ones], [-1, 0, 1], shape=(n_steps + 1, n_steps + 1)))
        matrix = matrix + smoothing * sp.csr_array(second.T @ second)
    return sp.coo_array(sp.triu(matrix, format="coo"))


def with_stroke_acceleration(model: DesignModel, tracked: TrackedOutputs, weight: float) -> TrackedOutputs:
    """The perfect-actuation model's smoothness term: the stroke's acceleration
    :math:`\\ddot x_{sa} - \\ddot x_p` (the command there is the stroke) tracked to zero."""
    names, rows, feedthrough = [], [], []
    for index, floor in enumerate(model.shaker_floors):
        row, d = model.rows(f"a{floor}")
        own = np.zeros(model.n_inputs)
        own[index] = 1.0
        names.append(f"stroke_acceleration{model.shaker_tag(index)}")
        rows.append(-row)
        feedthrough.append(own - d)
    extra = np.array(feedthrough)
    k = len(names)
    return TrackedOutputs(
        names=(*tracked.names, *names),
        rows=np.vstack([tracked.rows, *rows]),
        feedthrough=np.concatenate([tracked.feedthrough, extra[:, 0]])
        if model.n_inputs == 1
        else np.vstack([tracked.feedthrough, extra]),
        reference=np.hstack([tracked.reference, np.zeros((tracked.reference.shape[0], k))]),
        weights=np.concatenate([tracked.weights, np.full(k, weight)]),
    )


def add_tracking(
    hessian: Triplets,
    linear: NDArray[np.float64],
    tracked: TrackedOutputs,
    groups: list[tuple],
    scale: NDArray[np.float64],
) -> None:
    """The tracking terms' Hessian blocks (upper triangle) and linear coefficients, group by group of
    steps (:func:`._rows.state_groups`) on the scaled variables (``scale`` the variables')."""
    nu = groups[-1][4].stop - groups[-1][4].start
    feedthrough = np.reshape(tracked.feedthrough, (len(tracked.names), nu))
    for steps, starts, local, state_map, input_position in groups:
        columns = starts[:, None] + local[None, :]  # (m, w)
        local_scale = scale[columns[0]]  # identical in every block
        outputs = tracked.rows @ state_map
        outputs[:, input_position] += feedthrough
        outputs *= local_scale[None, :]
        weighted = outputs.T * tracked.weights[None, :]
        block_hessian = np.triu(weighted @ outputs)
        hessian.add(columns[:, :, None], columns[:, None, :], block_hessian[None, :, :])
        np.add.at(linear, columns, -(tracked.reference[steps - 1] @ weighted.T))


def smoothing_penalty_weights(
    model: DesignModel, smoothing: float, smoothing_scale: float, n_steps: int
) -> NDArray[np.float64]:
    """w of :func:`command_penalty`, one a command: :math:`\\lambda / (N + 1)` times
    :math:`(s_u / (\\Delta t^2 a_{ref}))^2` (``smoothing`` :math:`\\lambda` [-], ``smoothing_scale``
    :math:`a_{ref}` [m/s^2], :math:`s_u` the command's scale)."""
    dt = model.system.time_step
    nu = model.n_inputs
    scales = [model.input_scale] if nu == 1 else [float(value) for value in model.input_scales]
    return np.array([smoothing / (n_steps + 1) * (scale / (dt**2 * smoothing_scale)) ** 2 for scale in scales])


def add_iteration_penalties(
    hessian: Triplets,
    linear: NDArray[np.float64],
    lifting: Lifting,
    scale: NDArray[np.float64],
    weights: tuple[float, float, float],
    previous_input: NDArray[np.float64] | None,
) -> tuple[float, NDArray[np.float64] | None]:
    """An iteration's penalties (:func:`._qp.build_qp`'s ``change_penalty``, ``change_smoothing``,
    ``roughness``): the change's and its roughness (:func:`add_change_penalty`), the command's
    roughness (:func:`add_roughness`).

    Parameters
    ----------
    weights
        :math:`(\\rho, \\rho_2, \\rho_4)` [-]. With :math:`\\delta_k = (u_k - u_{old,k}) / s_u`
        (:math:`s_u` the input's scale, the stroke for :math:`x_c`), adds
        :math:`\\frac{\\rho}{N} \\sum_k \\delta_k^2 + \\frac{\\rho_2}{N} \\sum_k
        (\\delta_{k+1} - 2 \\delta_k + \\delta_{k-1})^2` to the objective (a step penalty and a
        penalty on the change's roughness, iterating on measured runs) and
        :math:`\\frac{\\rho_4}{N} \\sum_k (\\Delta^4 u_k / s_u)^2`, the command's own fourth
        difference: 16^2 times a slow one's weight at the design step's Nyquist frequency per
        (omega dt)^8 at frequency omega, so sample-to-sample wiggles go and the record's band is left alone.
    previous_input
        :math:`u_{old}(0..N)` [the input's unit].

    Returns
    -------
    tuple
        The objective's constant and the change's linear coefficients (None without a change penalty).
    """
    change_penalty, change_smoothing, roughness = weights
    if (change_penalty or change_smoothing or roughness) and lifting.n_inputs > 1:
        raise InputError("shakers", f"got {lifting.n_inputs} commands; iterating on measured runs takes one shaker")
    constant, change_linear = 0.0, None
    if change_penalty or change_smoothing:
        constant, change_linear = add_change_penalty(
            hessian, linear, lifting, scale, (change_penalty, change_smoothing), previous_input
        )
    if roughness:
        add_roughness(hessian, lifting, roughness)
    return constant, change_linear


def add_command_penalties(
    hessian: Triplets,
    model: DesignModel,
    all_inputs: NDArray[np.int64],
    settings: DesignSettings,
    smoothing_scale: float | None,
) -> tuple[float, NDArray[np.float64]]:
    """Every command's own penalty (:func:`command_penalty`) on its columns ``all_inputs`` (N + 1, nu):
    the regularisation (none for the paper's objective) and, for the coupled model with a
    ``smoothing_scale`` :math:`a_{ref}` [m/s^2], the smoothness term. Returns the regularisation
    and the smoothness weights w, one a command (:func:`smoothing_penalty_weights`)."""
    n_steps, nu = all_inputs.shape[0] - 1, all_inputs.shape[1]
    regularization = settings.regularization if model.kind != "paper" else 0.0
    smooth = smoothing_scale is not None and settings.smoothing > 0 and model.kind == "coupled" and n_steps >= 2
    weights = smoothing_penalty_weights(model, settings.smoothing, smoothing_scale, n_steps) if smooth else np.zeros(nu)
    for j in range(nu):
        penalty = command_penalty(n_steps, regularization, float(weights[j]))
        hessian.add(all_inputs[penalty.row, j], all_inputs[penalty.col, j], penalty.data)
    return regularization, weights
