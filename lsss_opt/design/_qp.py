"""The command-design QP on the sparse lifted system, nondimensionalised.

Variables: node states and inputs in short segments (:mod:`lsss_opt.lifted`), with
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
from ._objective import (
    TrackedOutputs,
    add_command_penalties,
    add_iteration_penalties,
    add_tracking,
    build_tracked_outputs,
    command_penalty,
    with_stroke_acceleration,
)
from ._rows import (
    BASE_MEMORY,
    BYTES_PER_NONZERO,
    LimitRows,
    Triplets,
    auto_segment,
    equality_rows,
    estimate_memory,
    post_roll_maps,
    rate_rows,
    state_groups,
)
from ._stagewise import StageForm

__all__ = [
    "BASE_MEMORY",
    "BYTES_PER_NONZERO",
    "DesignQP",
    "TrackedOutputs",
    "auto_segment",
    "build_qp",
    "build_tracked_outputs",
    "command_penalty",
    "estimate_memory",
    "intersample_matrices",
    "post_roll_maps",
]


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
        # What a point's row takes from its output and fraction alone, once for each pair.
        terms: dict[tuple[str, float], tuple[NDArray[np.float64], NDArray[np.float64], float]] = {}
        row_index, column_parts, value_parts = [], [], []
        bounds = np.empty(len(points))
        for index, (name, step, fraction) in enumerate(points):
            if (name, fraction) not in terms:
                phi, gamma0, gamma1 = self._fraction(fraction)
                row, d = self.model.rows(name)
                if d.size == 1:  # one input: as before
                    on_inputs = np.array(
                        [
                            float(row @ (gamma0[:, 0] - gamma1[:, 0])) + float(d[0]) * (1.0 - fraction),
                            float(row @ gamma1[:, 0]) + float(d[0]) * fraction,
                        ]
                    )
                else:
                    on_inputs = np.concatenate(
                        [row @ (gamma0 - gamma1) + d * (1.0 - fraction), row @ gamma1 + d * fraction]
                    )
                divisor = self.limit_scales.get(name, self.design_limits[name])
                terms[name, fraction] = (row @ phi, on_inputs, divisor)
            on_states, on_inputs, divisor = terms[name, fraction]
            columns, state_map = self._state_columns(step - 1)
            previous, current = self._input_columns(step - 1), self._input_columns(step)
            coefficients = np.concatenate([on_states @ state_map, on_inputs])
            all_columns = np.concatenate([columns, previous, current])
            scaled = coefficients * self.variable_scale[all_columns] / divisor
            keep = scaled != 0.0
            row_index.append(np.full(int(np.count_nonzero(keep)), index))
            column_parts.append(all_columns[keep])
            value_parts.append(scaled[keep])
            bounds[index] = self.design_limits[name] / divisor
        triplets = Triplets()
        triplets.rows, triplets.cols, triplets.data = row_index, column_parts, value_parts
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
    change_penalty, change_smoothing, previous_input, roughness
        :math:`\\rho`, :math:`\\rho_2`, :math:`\\rho_4` [-] and :math:`u_{old}(0..N)` [the input's unit]:
        an iteration's penalties on the change and the command's roughness
        (:func:`._objective.add_iteration_penalties`).
    """
    settings, system, n_steps = problem.design, model.system, tracked.reference.shape[0]
    nz = system.n_states
    lifting = Lifting(system, n_steps, settings.segment or auto_segment(nz))
    state_scale = _state_scales(model, building_response)
    scale = _block_scales(lifting, state_scale, model.input_scale)
    n_vars = lifting.n_variables
    coupled = model.kind == "coupled"
    end_at_rest = bool(settings.end_at_rest and model.kind != "paper")
    if smoothing_scale is not None and settings.smoothing > 0 and model.kind == "perfect":
        tracked = with_stroke_acceleration(model, tracked, settings.smoothing / (n_steps * smoothing_scale**2))
    nu, groups = lifting.n_inputs, state_groups(lifting)
    hessian, linear = Triplets(), np.zeros(n_vars)
    add_tracking(hessian, linear, tracked, groups, scale)
    limit_rows = LimitRows.for_limits(model, limits, limit_scales, settings.margin)
    limit_rows.add_groups(groups, scale)
    design_limits = limit_rows.design_limits
    all_inputs = lifting.input_matrix()  # (N + 1, nu)
    regularization, smoothing_weights = add_command_penalties(hessian, model, all_inputs, settings, smoothing_scale)
    constant = float(np.sum(tracked.weights * np.sum(tracked.reference**2, axis=0)))
    equalities, defining = equality_rows(model, lifting, state_scale, scale, end_at_rest=end_at_rest)
    post = post_roll_maps(system, post_steps if coupled and design_limits else 0)
    last = lifting.block_start[-1] + np.arange(nz + nu)
    blocks, lower, upper = [equalities], [np.zeros(equalities.shape[0])], [np.zeros(equalities.shape[0])]
    for more, low, high in (
        limit_rows.blocks(n_vars, n_steps, post, last, scale[last], limit_offsets),
        _rate_blocks(model, all_inputs, n_vars, settings.margin, rate_limit, rate_scale) if coupled else ([], [], []),
    ):
        blocks, lower, upper = blocks + more, lower + low, upper + high
    penalties = (change_penalty, change_smoothing, roughness)
    change_constant, change_linear = add_iteration_penalties(hessian, linear, lifting, scale, penalties, previous_input)
    return DesignQP(
        model=model,
        lifting=lifting,
        end_at_rest=end_at_rest,
        variable_scale=scale,
        design_limits=design_limits,
        hessian=sp.csc_array(sp.triu(hessian.matrix((n_vars, n_vars)), format="csc")),
        linear=linear,
        objective_constant=constant + change_constant,
        base_rows=sp.vstack(blocks, format="csc"),
        base_lower=np.concatenate(lower),
        base_upper=np.concatenate(upper),
        limit_scales=limit_rows.divisors,
        post_maps=post,
        stage_form=StageForm(
            tracked,
            regularization,
            float(smoothing_weights[0]) if nu == 1 else smoothing_weights,
            rate_limit is not None and coupled,
            change_weights=tuple(weight / n_steps for weight in penalties),
            change_linear=None if change_linear is None else change_linear[:, None],
        ),
        defining_rows=defining.astype(np.int64),
    )


def _rate_blocks(
    model: DesignModel,
    all_inputs: NDArray[np.int64],
    n_variables: int,
    margin: float,
    rate_limit: float | None,
    rate_scale: float | None,
) -> tuple[list[sp.csc_array], list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """The rate rows of :func:`build_qp` (none without a rate limit)."""
    if rate_limit is None:
        return [], [], []
    bound_rate = rate_limit * (1.0 - margin)
    divisor = rate_scale or bound_rate
    dt = model.system.time_step
    nu = all_inputs.shape[1]
    scales = [model.input_scale] if nu == 1 else list(model.input_scales)
    factors = np.array([float(scale) / (dt * divisor) for scale in scales])
    return rate_rows(all_inputs, n_variables, factors, bound_rate / divisor)
