"""The command-design QP on the sparse lifted system, nondimensionalised.

Variables, one block a design step k = 1..N: :math:`w_k = [z_k; u_k]`, with
:math:`z_0 = 0, u_0 = 0` (at rest). Each is scaled by a typical magnitude
(:math:`z = S_z \\hat z`, :math:`u = s_u \\hat u`) and each constraint row by
its own scale, so that every number the solver sees is of order one.

.. math::

    \\min_{\\hat w}\\; \\sum_j \\frac{w_j}{N \\sigma_j^2} \\sum_{k=1}^{N} (y_j(k) - r_j(k))^2
    + \\frac{\\varepsilon}{N} \\sum_k \\hat u_k^2

subject to the dynamics :math:`z_k = A z_{k-1} + B_0 u_{k-1} + B_1 u_k` (sparse
equalities), :math:`|y_\\ell(k)| \\le (1 - m) L_\\ell` for the stroke, force and
flow at every sample and at the inter-sample points added by refinement, and
:math:`z_N = 0, u_N = 0` when the design must end at rest. :math:`\\sigma_j` is
the RMS of the base-excitation response :math:`r_j` (Eq. 28's normaliser), so
the objective is a weighted sum of squared normalised RMS errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray
from scipy.linalg import expm

from ..errors import InputError
from ..problem import Problem
from ..solvers import QuadraticProgram
from ._models import LIMIT_OUTPUTS, DesignModel

__all__ = ["DesignQP", "TrackedOutputs", "build_qp", "build_tracked_outputs", "intersample_matrices"]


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
        :math:`D_t` (n_t,).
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
            feedthrough=model.feedthrough[:, 0],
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

    def add(name: str, row: NDArray[np.float64], d: float, ref: NDArray[np.float64], weight: float) -> None:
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
        add("base_shear", row, 0.0, x_ref @ stiffness_sum + v_ref @ damping_sum, weights_table.base_shear)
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
    nx, nu = b.shape
    augmented = np.zeros((nx + 2 * nu, nx + 2 * nu))
    augmented[:nx, :nx] = a * time_step
    augmented[:nx, nx : nx + nu] = b * time_step
    augmented[nx : nx + nu, nx + nu :] = np.eye(nu)
    exponential = expm(fraction * augmented)
    return exponential[:nx, :nx], exponential[:nx, nx : nx + nu], exponential[:nx, nx + nu :]


@dataclass
class DesignQP:
    """The assembled QP and what is needed to read its solution.

    Attributes
    ----------
    n_steps : int
        N.
    block : int
        Variables a step (nz + 1).
    variable_scale : ndarray
        :math:`w = \\text{variable\\_scale} \\cdot \\hat w`.
    design_limits : dict
        Limit of each constrained output after the margin [SI].
    intersample : list of tuple
        ``(output, step k, fraction)`` of each inter-sample row added so far.
    objective_constant : float
        The objective's constant term, so ``objective + constant`` is the
        weighted sum of squared errors.
    """

    model: DesignModel
    tracked: TrackedOutputs
    n_steps: int
    block: int
    variable_scale: NDArray[np.float64]
    design_limits: dict[str, float]
    end_at_rest: bool
    regularization: float
    hessian: sp.csc_array
    linear: NDArray[np.float64]
    objective_constant: float
    base_rows: sp.csc_array
    base_lower: NDArray[np.float64]
    base_upper: NDArray[np.float64]
    n_equalities: int
    sample_limit_rows: dict[str, slice]
    intersample: list[tuple[str, int, float]] = field(default_factory=list)
    _intersample_cache: dict[float, tuple[NDArray[np.float64], ...]] = field(default_factory=dict)
    _extra_rows: list[sp.csc_array] = field(default_factory=list)

    def program(self) -> QuadraticProgram:
        """The QP with every inter-sample row added so far."""
        if self._extra_rows:
            rows = sp.vstack([self.base_rows, *self._extra_rows], format="csc")
            bounds = np.ones(rows.shape[0] - self.base_rows.shape[0])
            lower = np.concatenate([self.base_lower, -bounds])
            upper = np.concatenate([self.base_upper, bounds])
        else:
            rows, lower, upper = self.base_rows, self.base_lower, self.base_upper
        return QuadraticProgram(P=self.hessian, q=self.linear, A=sp.csc_array(rows), l=lower, u=upper)

    def unscale(self, solution: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """States z(0..N) (N+1, nz) and inputs u(0..N) (N+1,) in SI from a scaled solution."""
        values = (solution * self.variable_scale).reshape(self.n_steps, self.block)
        nz = self.block - 1
        states = np.vstack([np.zeros((1, nz)), values[:, :nz]])
        inputs = np.concatenate([[0.0], values[:, nz]])
        return states, inputs

    def _fraction(self, fraction: float) -> tuple[NDArray[np.float64], ...]:
        if fraction not in self._intersample_cache:
            a, b = self.model.continuous  # type: ignore[misc]
            self._intersample_cache[fraction] = intersample_matrices(a, b, self.model.system.time_step, fraction)
        return self._intersample_cache[fraction]

    def intersample_outputs(
        self, states: NDArray[np.float64], inputs: NDArray[np.float64], name: str, fraction: float
    ) -> NDArray[np.float64]:
        """An output at :math:`t = (k - 1 + \\theta) \\Delta t` for k = 1..N (N,)."""
        phi, gamma0, gamma1 = self._fraction(fraction)
        row, d = self.model.row(name)
        previous_z, previous_u, current_u = states[:-1], inputs[:-1], inputs[1:]
        ramp = current_u - previous_u
        return (
            previous_z @ (phi.T @ row)
            + previous_u * float(row @ gamma0[:, 0])
            + ramp * float(row @ gamma1[:, 0])
            + d * (previous_u + fraction * ramp)
        )

    def add_intersample(self, points: list[tuple[str, int, float]]) -> None:
        """Constrain these (output, step k in 1..N, fraction) points to the design limit."""
        if not points:
            return
        nz = self.block - 1
        n_vars = self.n_steps * self.block
        data, row_index, col_index = [], [], []
        for r, (name, step, fraction) in enumerate(points):
            phi, gamma0, gamma1 = self._fraction(fraction)
            row, d = self.model.row(name)
            scale = 1.0 / self.design_limits[name]
            if step >= 2:
                start = (step - 2) * self.block
                previous_state = (phi.T @ row) * self.variable_scale[start : start + nz]
                previous_input = (
                    float(row @ (gamma0[:, 0] - gamma1[:, 0])) + d * (1 - fraction)
                ) * self.variable_scale[start + nz]
                data += [*(previous_state * scale), previous_input * scale]
                row_index += [r] * (nz + 1)
                col_index += list(range(start, start + nz + 1))
            start = (step - 1) * self.block
            current_input = (float(row @ gamma1[:, 0]) + d * fraction) * self.variable_scale[start + nz]
            data.append(current_input * scale)
            row_index.append(r)
            col_index.append(start + nz)
        self._extra_rows.append(
            sp.csc_array((np.array(data), (np.array(row_index), np.array(col_index))), shape=(len(points), n_vars))
        )
        self.intersample.extend(points)


def build_qp(
    problem: Problem,
    model: DesignModel,
    tracked: TrackedOutputs,
    *,
    limits: dict[str, float] | None,
) -> DesignQP:
    """Assemble the scaled sparse QP.

    Parameters
    ----------
    problem
        For the margin, regularisation and end conditions.
    model
        The design model.
    tracked
        The objective's terms.
    limits
        Capacity of each limited output (``stroke`` [m], ``force`` [N], ``flow``
        [m^3/s]) or None for no inequality limits (the paper's objective).
    """
    settings = problem.design
    system = model.system
    nz = system.n_states
    block = nz + 1
    n_steps = tracked.reference.shape[0]
    state_scale = model.state_scales
    input_scale = model.input_scale
    block_scale = np.concatenate([state_scale, [input_scale]])
    variable_scale = np.tile(block_scale, n_steps)

    # Objective, block by block: y_k = [C_t S_z, D_t s_u] w_hat_k.
    output_block = np.hstack([tracked.rows * state_scale[None, :], (tracked.feedthrough * input_scale)[:, None]])
    weighted = output_block.T * tracked.weights[None, :]
    hessian_block = weighted @ output_block
    regularization = settings.regularization if model.kind != "paper" else 0.0
    hessian_block[nz, nz] += regularization / n_steps
    hessian = sp.kron(sp.identity(n_steps), sp.csc_array(np.triu(hessian_block)), format="csc")
    linear = -(tracked.reference @ weighted.T).reshape(-1)
    constant = float(np.sum(tracked.weights * np.sum(tracked.reference**2, axis=0)))

    # Dynamics, each row divided by its state's scale.
    inverse_state_scale = 1.0 / state_scale
    current = np.hstack([np.eye(nz), -system.input_matrix_end * input_scale]) * inverse_state_scale[:, None]
    current[:, :nz] = np.diag(np.ones(nz))
    previous = (
        np.hstack([-system.state_matrix * state_scale[None, :], -system.input_matrix_start * input_scale])
        * inverse_state_scale[:, None]
    )
    dynamics = sp.kron(sp.identity(n_steps), sp.csc_array(current)) + sp.kron(
        sp.eye_array(n_steps, k=-1), sp.csc_array(previous)
    )
    row_blocks = [dynamics]
    lower = [np.zeros(nz * n_steps)]
    upper = [np.zeros(nz * n_steps)]
    if settings.end_at_rest and model.kind != "paper":
        terminal = sp.csc_array(
            (np.ones(block), (np.arange(block), (n_steps - 1) * block + np.arange(block))),
            shape=(block, n_steps * block),
        )
        row_blocks.append(terminal)
        lower.append(np.zeros(block))
        upper.append(np.zeros(block))
    n_equalities = sum(rows.shape[0] for rows in row_blocks)
    design_limits: dict[str, float] = {}
    sample_rows: dict[str, slice] = {}
    if limits is not None:
        offset = n_equalities
        for name in LIMIT_OUTPUTS:
            row, d = model.row(name)
            design_limits[name] = limits[name] * (1.0 - settings.margin)
            limit_block = np.concatenate([row * state_scale, [d * input_scale]])[None, :] / design_limits[name]
            row_blocks.append(sp.kron(sp.identity(n_steps), sp.csc_array(limit_block), format="csc"))
            lower.append(-np.ones(n_steps))
            upper.append(np.ones(n_steps))
            sample_rows[name] = slice(offset, offset + n_steps)
            offset += n_steps
    rows = sp.vstack(row_blocks, format="csc")
    return DesignQP(
        model=model,
        tracked=tracked,
        n_steps=n_steps,
        block=block,
        variable_scale=variable_scale,
        design_limits=design_limits,
        end_at_rest=bool(settings.end_at_rest and model.kind != "paper"),
        regularization=regularization,
        hessian=hessian,
        linear=linear,
        objective_constant=constant,
        base_rows=rows,
        base_lower=np.concatenate(lower),
        base_upper=np.concatenate(upper),
        n_equalities=n_equalities,
        sample_limit_rows=sample_rows,
    )
