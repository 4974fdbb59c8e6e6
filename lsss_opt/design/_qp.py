"""The command-design QP on the sparse lifted system, nondimensionalised.

Variables: node states and inputs in short segments (:mod:`._lifting`), with
:math:`z_0 = 0, u_0 = 0` (at rest). Each is scaled by a typical magnitude
(:math:`z = S_z \\hat z`, :math:`u = s_u \\hat u`) and each constraint row by
its own scale, so that every number the solver sees is of order one.

.. math::

    \\min_{\\hat w}\\; \\sum_j \\frac{w_j}{N \\sigma_j^2} \\sum_{k=1}^{N} (y_j(k) - r_j(k))^2
    + \\frac{\\varepsilon}{N} \\sum_k \\hat u_k^2

plus the smoothness penalty (:class:`~lsss_opt.problem.DesignSettings`
``smoothing``) subject to the dynamics :math:`z_k = A z_{k-1} + B_0 u_{k-1} + B_1 u_k`
(sparse equalities), :math:`|y_\\ell(k)| \\le (1 - m) L_\\ell` for the stroke, force and
flow at every sample k = 1..N, over the post-roll k = N+1..N+P that the
verification plays (the command held at :math:`u_N`, so those rows act on the
last block only) and at the inter-sample points added by refinement, an
optional bound on the command's rate, and the shaker at rest at the end when
asked (stroke, stroke velocity, actuator states and :math:`u_N` zero; the
building left free). :math:`\\sigma_j` is the RMS of the base-excitation
response :math:`r_j` (Eq. 28's normaliser), so the objective is a weighted sum
of squared normalised RMS errors.

The designer builds this QP at unit record amplitude (the record and the limits
divided by the same factor, :mod:`.designer`): every matrix is then the same at
any record scale and only the limit rows' bounds change.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..discretize import hold_matrices
from ..errors import InputError
from ..lifted import Lifting
from ..model import DesignModel
from ..problem import Problem
from ..solvers import QuadraticProgram
from ._stagewise import StageForm

__all__ = [
    "DesignQP",
    "TrackedOutputs",
    "build_qp",
    "build_tracked_outputs",
    "command_penalty",
    "estimate_memory",
    "intersample_matrices",
    "post_roll_maps",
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

    ``reference`` is what :func:`~lsss_opt.design._models.reference_outputs` gives:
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


def intersample_matrices(
    a: NDArray[np.float64], b: NDArray[np.float64], time_step: float, fraction: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """State a fraction :math:`\\theta` into a first-order-hold step.

    .. math::

        z(k + \\theta) = \\Phi_\\theta z(k) + \\Gamma_{0\\theta} u(k) + \\Gamma_{1\\theta} (u(k+1) - u(k))

    from one exponential of :math:`\\theta [[a, b, 0], [0, 0, I], [0, 0, 0]] \\Delta t`
    (the input ramps by :math:`u(k+1) - u(k)` over the whole step).
    """
    return hold_matrices(a, b, time_step, fraction)


class _Triplets:
    """COO entries gathered in numpy batches, summed into one sparse matrix."""

    def __init__(self) -> None:
        self.rows: list[NDArray[np.int64]] = []
        self.cols: list[NDArray[np.int64]] = []
        self.data: list[NDArray[np.float64]] = []

    def add(self, rows: NDArray[np.int64], cols: NDArray[np.int64], data: NDArray[np.float64]) -> None:
        rows, cols, data = np.broadcast_arrays(rows, cols, data)
        keep = data != 0.0
        self.rows.append(rows[keep].ravel())
        self.cols.append(cols[keep].ravel())
        self.data.append(data[keep].ravel())

    def matrix(self, shape: tuple[int, int]) -> sp.csc_array:
        if not self.data:
            return sp.csc_array(shape)
        return sp.csc_array(
            (np.concatenate(self.data), (np.concatenate(self.rows), np.concatenate(self.cols))), shape=shape
        )


@dataclass
class DesignQP:
    """The assembled QP and what is needed to read its solution.

    Attributes
    ----------
    lifting : Lifting
        Variable layout.
    variable_scale : ndarray
        :math:`x = \\text{variable\\_scale} \\cdot \\hat x`.
    design_limits : dict
        Limit of each constrained output after the margin [SI].
    limit_scales : dict
        Divisor of each limited output's rows [SI]: their bounds are
        :math:`\\pm` design limit / divisor.
    post_maps : ndarray
        :math:`z(N + j) = M_j [z_N; u_N]` for j = 0..P, the command held after
        the end (P + 1, nz, nz + 1); P = 0 without post-roll rows.
    intersample : list of tuple
        ``(output, step k, fraction)`` of each inter-sample row added so far:
        the point :math:`(k - 1 + \\theta) \\Delta t`, k = 1..N+P.
    objective_constant : float
        With it, 2 x (QP objective) + constant is the weighted sum of squared
        normalised errors plus the regularisation.
    """

    model: DesignModel
    lifting: Lifting
    end_at_rest: bool
    variable_scale: NDArray[np.float64]
    design_limits: dict[str, float]
    hessian: sp.csc_array
    linear: NDArray[np.float64]
    objective_constant: float
    base_rows: sp.csc_array
    base_lower: NDArray[np.float64]
    base_upper: NDArray[np.float64]
    limit_scales: dict[str, float] = field(default_factory=dict)
    post_maps: NDArray[np.float64] = field(default_factory=lambda: np.zeros((1, 0, 0)))
    intersample: list[tuple[str, int, float]] = field(default_factory=list)
    _intersample_cache: dict[float, tuple[NDArray[np.float64], ...]] = field(default_factory=dict)
    _extra_rows: list[sp.csc_array] = field(default_factory=list)
    _extra_bounds: list[NDArray[np.float64]] = field(default_factory=list)
    _extra_offsets: list[NDArray[np.float64]] = field(default_factory=list)
    #: Writes the QP stage-wise for structure-exploiting backends (a :class:`._stagewise.StageForm`).
    stage_form: StageForm | None = None
    #: The rows that fix the node states given the inputs (at rest at the start, then the node dynamics):
    #: as many as the non-input columns, so those states are a linear function of the inputs.
    defining_rows: NDArray[np.int64] = field(default_factory=lambda: np.zeros(0, dtype=np.int64))

    @property
    def n_steps(self) -> int:
        """N."""
        return self.lifting.n_steps

    @property
    def post_steps(self) -> int:
        """P: post-roll samples whose limits the QP holds."""
        return int(self.post_maps.shape[0] - 1)

    def program(self, *, stages: bool = True) -> QuadraticProgram:
        """The QP with every inter-sample row added so far (its stage-wise form too unless
        ``stages`` is false: the robust design's stacked QP has no use for it)."""
        if self._extra_rows:
            rows = sp.vstack([self.base_rows, *self._extra_rows], format="csc")
            bounds = np.concatenate(self._extra_bounds)
            offsets = np.concatenate(self._extra_offsets)
            lower = np.concatenate([self.base_lower, -bounds - offsets])
            upper = np.concatenate([self.base_upper, bounds - offsets])
        else:
            rows, lower, upper = self.base_rows, self.base_lower, self.base_upper
        structure = None if self.stage_form is None or not stages else self.stage_form.structure(self)
        return QuadraticProgram(P=self.hessian, q=self.linear, A=sp.csc_array(rows), l=lower, u=upper, stages=structure)

    def extended(
        self, states: NDArray[np.float64], inputs: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States z(0..N+P) and inputs u(0..N+P): the post-roll appended, the command held at u_N."""
        if self.post_steps == 0:
            return states, inputs
        last = np.concatenate([states[-1], np.atleast_1d(inputs[-1])])
        after = self.post_maps[1:] @ last
        held = np.repeat(inputs[-1:], self.post_steps, axis=0)
        return np.vstack([states, after]), np.concatenate([inputs, held])

    def _state_columns(self, step: int) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """:math:`z_k = \\text{map} \\; x[\\text{columns}]`, k = 0..N+P (unscaled variables)."""
        if step <= self.n_steps:
            return self.lifting.state(step)
        start = self.lifting.block_start[-1]
        width = self.lifting.n_states + self.lifting.n_inputs
        return np.arange(start, start + width), self.post_maps[step - self.n_steps]

    def _input_columns(self, step: int) -> NDArray[np.int64]:
        return self.lifting.input_columns(min(step, self.n_steps))

    def unscale(self, solution: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States z(0..N) (N+1, nz) and inputs u(0..N) (N+1,) in SI from a scaled solution
        ((N+1, nu) with several inputs).

        Values the equalities fix at zero (the start, and the end when the design
        ends at rest) are returned as exact zeros rather than the solver's 1e-20s.
        """
        states, inputs = self.lifting.reconstruct(solution * self.variable_scale)
        states[0], inputs[0] = 0.0, 0.0
        if self.end_at_rest:
            inputs[-1] = 0.0
            states[-1, self.model.actuator_states()] = 0.0  # (see _terminal_rows)
        return states, inputs

    def _fraction(self, fraction: float) -> tuple[NDArray[np.float64], ...]:
        if fraction not in self._intersample_cache:
            a, b = self.model.continuous  # type: ignore[misc]
            self._intersample_cache[fraction] = intersample_matrices(a, b, self.model.system.time_step, fraction)
        return self._intersample_cache[fraction]

    def intersample_outputs(
        self, states: NDArray[np.float64], inputs: NDArray[np.float64], name: str, fraction: float
    ) -> NDArray[np.float64]:
        """An output at :math:`t = (k - 1 + \\theta) \\Delta t` for k = 1..K (K,), from
        states and inputs at samples 0..K (:meth:`extended` for the post-roll)."""
        phi, gamma0, gamma1 = self._fraction(fraction)
        row, d = self.model.rows(name)
        if inputs.ndim == 1:  # one input: as before, term by term
            previous_u, current_u = inputs[:-1], inputs[1:]
            ramp = current_u - previous_u
            return (
                states[:-1] @ (phi.T @ row)
                + previous_u * float(row @ gamma0[:, 0])
                + ramp * float(row @ gamma1[:, 0])
                + float(d[0]) * (previous_u + fraction * ramp)
            )
        previous_u, current_u = inputs[:-1], inputs[1:]
        ramp = current_u - previous_u
        return (
            states[:-1] @ (phi.T @ row)
            + previous_u @ (row @ gamma0)
            + ramp @ (row @ gamma1)
            + (previous_u + fraction * ramp) @ d
        )

    def add_intersample(self, points: list[tuple[str, int, float]], offsets: NDArray[np.float64] | None = None) -> None:
        """Constrain these (output, step k in 1..N+P, fraction) points to the design limit.

        ``offsets`` [SI], one a point, are added to the model's output there
        before the limit applies (a measured run's model error, see ``build_qp``);
        like the rows, they are divided by the output's ``limit_scales`` divisor.
        """
        if not points:
            return
        lifting = self.lifting
        triplets = _Triplets()
        bounds = np.empty(len(points))
        for index, (name, step, fraction) in enumerate(points):
            phi, gamma0, gamma1 = self._fraction(fraction)
            row, d = self.model.rows(name)
            columns, state_map = self._state_columns(step - 1)
            previous, current = self._input_columns(step - 1), self._input_columns(step)
            if d.size == 1:  # one input: as before
                on_inputs = [
                    float(row @ (gamma0[:, 0] - gamma1[:, 0])) + float(d[0]) * (1.0 - fraction),
                    float(row @ gamma1[:, 0]) + float(d[0]) * fraction,
                ]
            else:
                on_inputs = np.concatenate(
                    [row @ (gamma0 - gamma1) + d * (1.0 - fraction), row @ gamma1 + d * fraction]
                )
            coefficients = np.concatenate([(row @ phi) @ state_map, on_inputs])
            all_columns = np.concatenate([columns, previous, current])
            divisor = self.limit_scales.get(name, self.design_limits[name])
            scaled = coefficients * self.variable_scale[all_columns] / divisor
            triplets.add(np.full(all_columns.size, index), all_columns, scaled)
            bounds[index] = self.design_limits[name] / divisor
        self._extra_rows.append(triplets.matrix((len(points), lifting.n_variables)))
        self._extra_bounds.append(bounds)
        scaled_offsets = np.zeros(len(points))
        if offsets is not None:
            offsets = np.asarray(offsets, dtype=float)
            if offsets.shape != (len(points),) or not np.all(np.isfinite(offsets)):
                raise InputError("offsets", f"got shape {offsets.shape}; expected {len(points)} finite values")
            divisors = np.array([self.limit_scales.get(name, self.design_limits[name]) for name, _, _ in points])
            scaled_offsets = offsets / divisors
        self._extra_offsets.append(scaled_offsets)
        self.intersample.extend(points)


def auto_segment(n_states: int) -> int:
    """Segment length that was fastest here for both small and large models:
    about a third of the state count, at least 4 (3,618 steps: 4-12 all alike
    for 11 states; 5,000 steps with 45 states: 16 took 8.5 s, 4 took 12 s, 1 took 40 s)."""
    return max(4, round(n_states / 3))


def _state_scales(model: DesignModel, building_response: NDArray[np.float64] | None) -> NDArray[np.float64]:
    """The model's shaker-based state scales, the building's lowered to its response peaks.

    With a weak record (a tall building the shaker can barely move) the floor
    responses are orders below the stroke, and stroke-scaled states put entries
    of 1e7 in the Hessian: Clarabel then stalls just short of its feasibility
    tolerance. Scaling a floor by its own peak keeps the objective of order one.
    """
    scales = np.array(model.state_scales, dtype=float)
    if building_response is None or model.kind == "paper":
        return scales
    n = model.n_floors
    states = model.building_states()  # x1..xn, v1..vn, as the response's first 2n columns
    peaks = np.max(np.abs(building_response[:, : 2 * n]), axis=0)
    building = scales[states]
    scales[states] = np.clip(peaks, 1e-6 * building, building)
    return scales


def _terminal_rows(
    model: DesignModel, state_scale: NDArray[np.float64]
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """The shakers at rest at the end, on the scaled last block (rows, columns, values).

    For every shaker, stroke and stroke velocity zero (the moving mass centred
    and still on its floor); every actuator state and every input zero. The
    building is left free: stopping every mode of a tall building through one
    roof actuator is nearly rank-deficient (interior-point solvers stall on it),
    and the base-excitation response it tracks is not at rest either; the
    verification's post-roll checks what follows the last sample. The states
    come from the model's names (:meth:`~lsss_opt.model.DesignModel.rest_pairs`,
    :meth:`~lsss_opt.model.DesignModel.actuator_states`).
    """
    nz = model.system.n_states
    rows: list[int] = []
    columns: list[int] = []
    values: list[float] = []
    for row, (shaker_state, floor_state) in enumerate(model.rest_pairs()):
        size = max(state_scale[shaker_state], state_scale[floor_state])
        rows += [row, row]
        columns += [shaker_state, floor_state]
        values += [state_scale[shaker_state] / size, -state_scale[floor_state] / size]
    first = len(model.rest_pairs())
    zero = [*model.actuator_states(), *(nz + j for j in range(model.n_inputs))]  # actuator states, then the inputs
    for row, column in enumerate(zero, start=first):
        rows.append(row)
        columns.append(column)
        values.append(1.0)
    return np.array(rows), np.array(columns), np.array(values)


def _scaled_offset(
    offsets: dict[str, NDArray[np.float64]] | None, name: str, n_steps: int, n_post: int, divisor: float
) -> NDArray[np.float64]:
    """An output's offsets at steps 1..N+P over its rows' divisor; with N values, zero in the post-roll
    (as :func:`~lsss_opt.design.verify_command` takes them, so the QP holds what the verification checks)."""
    if offsets is None or name not in offsets:
        return np.zeros(n_steps + n_post)
    offset = np.asarray(offsets[name], dtype=float)
    if offset.shape not in ((n_steps,), (n_steps + n_post,)) or not np.all(np.isfinite(offset)):
        expected = f"{n_steps}" if not n_post else f"{n_steps} or {n_steps + n_post}"
        raise InputError(f"limit_offsets.{name}", f"got shape {offset.shape}; expected {expected} finite values")
    if offset.size == n_steps and n_post:
        offset = np.concatenate([offset, np.zeros(n_post)])
    return offset / divisor


def _add_change_penalty(
    hessian: _Triplets,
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


def _add_roughness(hessian: _Triplets, lifting: Lifting, weight: float) -> None:
    """rho_4/N sum (fourth difference of the scaled input)^2 (see build_qp)."""
    n_steps = lifting.n_steps
    columns = np.array([lifting.input_column(step) for step in range(n_steps + 1)])
    fourth = sp.diags([1.0, -4.0, 6.0, -4.0, 1.0], [0, 1, 2, 3, 4], shape=(max(n_steps - 3, 0), n_steps + 1))
    upper = sp.triu(sp.csr_array(weight / n_steps * (fourth.T @ fourth)), format="coo")
    hessian.add(columns[upper.row], columns[upper.col], upper.data)


def _block_scales(
    lifting: Lifting, state_scale: NDArray[np.float64], input_scale: float | NDArray[np.float64]
) -> NDArray[np.float64]:
    input_scales = np.broadcast_to(np.asarray(input_scale, dtype=float), (lifting.n_inputs,))
    scale = np.full(lifting.n_variables, float(input_scales[0]))
    if lifting.n_inputs > 1:
        columns = lifting.input_matrix()
        for j in range(lifting.n_inputs):
            scale[columns[:, j]] = input_scales[j]
    for start in lifting.block_start:
        scale[start : start + lifting.n_states] = state_scale
    return scale


def post_roll_maps(system, post_steps: int) -> NDArray[np.float64]:
    """:math:`M_j` with :math:`z(N + j) = M_j [z_N; u_N]`, j = 0..P, the inputs held at
    :math:`u_N` (a first-order hold of a constant is a zero-order hold: :math:`B_0 + B_1`);
    shape (P + 1, nz, nz + nu)."""
    nz, nu = system.n_states, system.n_inputs
    maps = np.zeros((post_steps + 1, nz, nz + nu))
    maps[0, :, :nz] = np.eye(nz)
    hold = system.input_matrix_start + system.input_matrix_end
    for j in range(1, post_steps + 1):
        maps[j, :, :nz] = system.state_matrix @ maps[j - 1, :, :nz]
        if nu == 1:
            maps[j, :, nz] = system.state_matrix @ maps[j - 1, :, nz] + hold[:, 0]
        else:
            maps[j, :, nz:] = system.state_matrix @ maps[j - 1, :, nz:] + hold
    return maps


def estimate_memory(n_steps: int, n_states: int, *, segment: int | None = None, post_steps: int = 0) -> int:
    """Peak memory of a design [bytes], estimated from the QP's size before it is built.

    The QP's non-zeros (dynamics, limit rows, Hessian blocks) times the bytes
    each costs across our assembly, the solver's copy and its factorisation
    (:data:`BYTES_PER_NONZERO`, measured here on the paper's example at
    N = 3,618 and 50,000 and on 20 stories at N = 5,000), plus the per-step arrays (responses,
    verification on the fine grid) and the interpreter.
    """
    length = segment or auto_segment(n_states)
    width = n_states + length / 2.0 + 1.0
    nonzeros = n_steps * (
        n_states * (2.0 * n_states + length + 1.0) / length  # dynamics rows, one block a segment
        + 3.0 * width  # stroke, force and flow rows
        + (n_states + length + 1.0) ** 2 / (2.0 * length)  # the Hessian's upper triangle, one block a segment
    )
    nonzeros += post_steps * 3.0 * (n_states + 1.0)
    per_step = 8.0 * (12.0 * n_states + 40.0)
    return int(BYTES_PER_NONZERO * nonzeros + per_step * n_steps + BASE_MEMORY)


#: Bytes a QP non-zero costs at the peak of a design (assembly, solver copy, factorisation): with 140 the
#: estimate was 678 MiB for 20 stories at N = 5,000 (Clarabel's peak RSS 668 MiB, PIQP's 667) and 1,309 MiB
#: for the paper's example at N = 50,000 (1,291 and 906 MiB); 328 MiB at N = 3,618 (240 MiB).
BYTES_PER_NONZERO = 140.0
#: The interpreter and the imported packages [bytes].
BASE_MEMORY = 250 * 2**20


def build_qp(
    problem: Problem,
    model: DesignModel,
    tracked: TrackedOutputs,
    *,
    limits: dict[str, float] | None,
    building_response: NDArray[np.float64] | None = None,
    limit_scales: dict[str, float] | None = None,
    post_steps: int = 0,
    smoothing_scale: float | None = None,
    rate_limit: float | None = None,
    rate_scale: float | None = None,
    limit_offsets: dict[str, NDArray[np.float64]] | None = None,
    change_penalty: float = 0.0,
    change_smoothing: float = 0.0,
    previous_input: NDArray[np.float64] | None = None,
    roughness: float = 0.0,
) -> DesignQP:
    """Assemble the scaled sparse QP (one input a shaker: the commands of several shakers
    are one input vector a step, each with its own limit rows, smoothing and rate bound).

    Parameters
    ----------
    problem
        For the margin, regularisation, smoothing, end conditions and segment length.
    model
        The design model.
    tracked
        The objective's terms (steps 1..N).
    limits
        Capacity of each limited output (``stroke`` [m], ``force`` [N], ``flow``
        [m^3/s]; with several shakers ``stroke1``, ``force1``, ..., the model's
        ``limit_outputs``) or None for no inequality limits (the paper's objective).
    building_response
        Base-excitation response [x, v, ...] of every floor, (N + 1, >= 2n)
        [m, m/s]: scales the building's states by their peaks where those are
        below the shaker-based scales (coupled and perfect-actuation models).
    limit_scales
        Divisor of each limited output's rows, same keys and units as ``limits``
        (default: the design limits, so the bounds are :math:`\\pm 1`); the
        designer passes the capacities at unit record amplitude so that the
        matrices do not depend on the record's scale.
    post_steps
        P: the limits are also held at samples N+1..N+P, the command held at
        :math:`u_N` (the verification's post-roll); coupled model only.
    smoothing_scale
        :math:`a_{ref}` [m/s^2] of the smoothness penalty (see
        :class:`~lsss_opt.problem.DesignSettings`); None for no penalty.
    rate_limit
        Bound on :math:`|u_k - u_{k-1}| / \\Delta t` [input unit/s] (times 1 - margin),
        coupled model only; None for none.
    rate_scale
        Divisor of the rate rows (default: the bound).
    limit_offsets
        Per limited output, an offset at steps 1..N (N,) or 1..N+P (N + P,) [SI]
        added to the model's output before its limit applies:
        :math:`|y_\\ell(k) + o_\\ell(k)| \\le (1 - m) L_\\ell` (a measured run's
        model error, for iterating). Divided by the rows' divisor
        (``limit_scales``) like the rows; with N values, zero in the post-roll
        rows, as :func:`~lsss_opt.design.verify_command` takes its offsets.
    change_penalty, change_smoothing, previous_input
        :math:`\\rho`, :math:`\\rho_2` [-] and :math:`u_{old}(0..N)` [the input's
        unit]: with :math:`\\delta_k = (u_k - u_{old,k}) / s_u` (:math:`s_u` the
        input's scale, the stroke for :math:`x_c`), adds
        :math:`\\frac{\\rho}{N} \\sum_k \\delta_k^2 + \\frac{\\rho_2}{N} \\sum_k
        (\\delta_{k+1} - 2 \\delta_k + \\delta_{k-1})^2` to the objective: a step
        penalty and a penalty on the change's roughness (iterating on measured runs).
    roughness
        :math:`\\rho_4` [-]: adds :math:`\\frac{\\rho_4}{N} \\sum_k (\\Delta^4 u_k / s_u)^2`,
        the command's own fourth difference: 16^2 times a slow one's weight at
        the design step's Nyquist frequency per (omega dt)^8 at frequency omega,
        so sample-to-sample wiggles go and the record's band is left alone.
    """
    settings = problem.design
    system = model.system
    nz = system.n_states
    dt = system.time_step
    n_steps = tracked.reference.shape[0]
    lifting = Lifting(system, n_steps, settings.segment or auto_segment(nz))
    state_scale = _state_scales(model, building_response)
    scale = _block_scales(lifting, state_scale, model.input_scale)
    n_vars = lifting.n_variables
    coupled = model.kind == "coupled"
    if smoothing_scale is not None and settings.smoothing > 0 and model.kind == "perfect":
        tracked = _with_stroke_acceleration(model, tracked, settings.smoothing / (n_steps * smoothing_scale**2))

    nu = lifting.n_inputs
    # Every step's state as map @ block columns: (steps, block starts, local columns, map, its inputs' slice).
    groups = []
    for position in range(1, lifting.segment):
        steps, starts = lifting.interior(position)
        if steps.size:
            local = np.arange(nz + nu * (position + 1))
            own = slice(nz + nu * position, nz + nu * (position + 1))
            groups.append((steps, starts, local, lifting.interior_map(position), own))
    steps, starts = lifting.nodes()
    groups.append((steps, starts, np.arange(nz + nu), np.hstack([np.eye(nz), np.zeros((nz, nu))]), slice(nz, nz + nu)))
    feedthrough = np.reshape(tracked.feedthrough, (len(tracked.names), nu))

    hessian = _Triplets()
    linear = np.zeros(n_vars)
    limit_rows = {name: _Triplets() for name in (model.limit_outputs if limits is not None else ())}
    design_limits = {name: limits[name] * (1.0 - settings.margin) for name in limit_rows} if limits else {}
    divisors = {name: (limit_scales or design_limits)[name] for name in limit_rows}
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
        for name, triplets in limit_rows.items():
            row, d = model.rows(name)
            coefficients = row @ state_map
            coefficients[input_position] += d
            triplets.add((steps - 1)[:, None], columns, (coefficients * local_scale / divisors[name])[None, :])
    all_inputs = lifting.input_matrix()  # (N + 1, nu)
    input_scales = model.input_scales
    regularization = settings.regularization if model.kind != "paper" else 0.0
    smoothing = 0.0
    smoothing_weights = np.zeros(nu)
    if smoothing_scale is not None and settings.smoothing > 0 and coupled and n_steps >= 2:
        for j in range(nu):
            scale_j = model.input_scale if nu == 1 else float(input_scales[j])
            smoothing_weights[j] = settings.smoothing / (n_steps + 1) * (scale_j / (dt**2 * smoothing_scale)) ** 2
        smoothing = float(smoothing_weights[0])
    for j in range(nu):
        penalty = command_penalty(n_steps, regularization, float(smoothing_weights[j]))
        hessian.add(all_inputs[penalty.row, j], all_inputs[penalty.col, j], penalty.data)
    constant = float(np.sum(tracked.weights * np.sum(tracked.reference**2, axis=0)))

    # Equalities: at rest at the start, the node dynamics, at rest at the end.
    equalities = _Triplets()
    n_rows = 0
    equalities.add(np.arange(nz + nu), np.arange(nz + nu), np.ones(nz + nu))
    n_rows += nz + nu
    # Each dynamics row in units of its own state's scale: unit coefficient on z(k+1).
    inverse_state = 1.0 / state_scale
    for previous_columns, previous, current_columns, current in lifting.dynamics():
        rows = n_rows + np.arange(nz)
        equalities.add(
            rows[:, None],
            previous_columns[None, :],
            previous * inverse_state[:, None] * scale[previous_columns][None, :],
        )
        equalities.add(
            rows[:, None], current_columns[None, :], current * inverse_state[:, None] * scale[current_columns][None, :]
        )
        n_rows += nz
    defining = np.concatenate([np.arange(nz), np.arange(nz + nu, n_rows)])
    if settings.end_at_rest and model.kind != "paper":
        rows, columns, values = _terminal_rows(model, state_scale)
        equalities.add(n_rows + rows, lifting.block_start[-1] + columns, values)
        n_rows += int(rows.max()) + 1
    blocks = [equalities.matrix((n_rows, n_vars))]
    lower = [np.zeros(n_rows)]
    upper = [np.zeros(n_rows)]
    post = post_roll_maps(system, post_steps if coupled and limit_rows else 0)
    n_post = post.shape[0] - 1
    last = lifting.block_start[-1] + np.arange(nz + nu)
    for name, triplets in limit_rows.items():
        bound = design_limits[name] / divisors[name]
        offset = _scaled_offset(limit_offsets, name, n_steps, n_post, divisors[name])
        blocks.append(triplets.matrix((n_steps, n_vars)))
        lower.append(-bound - offset[:n_steps])
        upper.append(bound - offset[:n_steps])
        if n_post:
            row, d = model.rows(name)
            coefficients = np.einsum("i,jik->jk", row, post[1:])
            coefficients[:, nz:] += d[None, :]
            blocks.append(sp.csc_array(coefficients * scale[last][None, :] / divisors[name]))
            blocks[-1] = sp.hstack([sp.csc_array((n_post, last[0])), blocks[-1]], format="csc")
            lower.append(-bound - offset[n_steps:])
            upper.append(bound - offset[n_steps:])
    if rate_limit is not None and coupled:
        bound_rate = rate_limit * (1.0 - settings.margin)
        divisor = rate_scale or bound_rate
        k = np.arange(1, n_steps + 1)
        for j in range(nu):  # one bound a command
            factor = (model.input_scale if nu == 1 else float(input_scales[j])) / (dt * divisor)
            rate_rows = _Triplets()
            rate_rows.add(
                np.concatenate([k - 1, k - 1]),
                np.concatenate([all_inputs[k, j], all_inputs[k - 1, j]]),
                np.concatenate([np.full(n_steps, factor), np.full(n_steps, -factor)]),
            )
            blocks.append(rate_rows.matrix((n_steps, n_vars)))
            lower.append(np.full(n_steps, -bound_rate / divisor))
            upper.append(np.full(n_steps, bound_rate / divisor))
    if (change_penalty or change_smoothing or roughness) and nu > 1:
        raise InputError("shakers", f"got {nu} commands; iterating on measured runs takes one shaker")
    change_linear = None
    if change_penalty or change_smoothing:
        change_constant, change_linear = _add_change_penalty(
            hessian, linear, lifting, scale, (change_penalty, change_smoothing), previous_input
        )
        constant += change_constant
    if roughness:
        _add_roughness(hessian, lifting, roughness)
    return DesignQP(
        model=model,
        lifting=lifting,
        end_at_rest=bool(settings.end_at_rest and model.kind != "paper"),
        variable_scale=scale,
        design_limits=design_limits,
        hessian=sp.csc_array(sp.triu(hessian.matrix((n_vars, n_vars)), format="csc")),
        linear=linear,
        objective_constant=constant,
        base_rows=sp.vstack(blocks, format="csc"),
        base_lower=np.concatenate(lower),
        base_upper=np.concatenate(upper),
        limit_scales=divisors,
        post_maps=post,
        stage_form=StageForm(
            tracked,
            regularization,
            smoothing if nu == 1 else smoothing_weights,
            rate_limit is not None and coupled,
            change_weights=(change_penalty / n_steps, change_smoothing / n_steps, roughness / n_steps),
            change_linear=None if change_linear is None else change_linear[:, None],
        ),
        defining_rows=defining.astype(np.int64),
    )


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


def _with_stroke_acceleration(model: DesignModel, tracked: TrackedOutputs, weight: float) -> TrackedOutputs:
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
