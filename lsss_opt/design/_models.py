"""Discrete design models: what the QP's dynamics constraints encode.

Three models, one form :math:`z(k+1) = A z(k) + B_0 u(k) + B_1 u(k+1)`,
:math:`y(k) = C z(k) + D u(k)`:

- ``coupled`` (CSI on): the coupled shaker-building model of
  :mod:`lsss_opt.csi`, input the displacement command :math:`x_c` [m], first-order
  hold (the controller plays the samples linearly interpolated);
- ``perfect`` (CSI off): the building and an ideal moving mass, input the
  absolute shaker acceleration :math:`\\ddot x_{sa}` [m/s^2], first-order hold;
  the command is then the stroke it implies, :math:`x_c = x_s`;
- ``paper``: the paper's Newmark explicit top-excitation model (Eq. 17), input
  :math:`\\ddot x_{sa}` at the end of each step, tracking the whole state of
  Eq. 16a unweighted (Eq. 19).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..building import Building
from ..csi import coupled_model
from ..discretize import DiscreteSystem, exact_discretization, newmark_explicit, simulate, structural_state_space
from ..problem import Problem

__all__ = ["DesignModel", "base_response", "build_design_model", "perfect_actuation_model", "reference_outputs"]

LIMIT_OUTPUTS = ("stroke", "force", "flow")


@dataclass(frozen=True)
class DesignModel:
    """A discrete model for the QP, with named outputs.

    Attributes
    ----------
    kind : str
        ``"coupled"``, ``"perfect"`` or ``"paper"``.
    system : DiscreteSystem
        Dynamics at the design step.
    continuous : tuple of ndarray or None
        ``(a, b)`` of the continuous model behind ``system`` (first-order hold),
        for inter-sample outputs; None for the Newmark model.
    output_matrix, feedthrough : ndarray
        :math:`C` (n_out, nz) and :math:`D` (n_out, 1).
    output_names : tuple of str
        Names of the outputs: ``x<i>``, ``v<i>``, ``a<i>``, ``stroke``, ``force``,
        ``flow``, ``command`` (:math:`x_c`), ``x_sa`` where the model has them.
    state_scales : ndarray
        Typical magnitude of each state, for scaling.
    input_scale : float
        Typical magnitude of the input.
    input_name : str
        What the input is, with its unit.
    notes : tuple of str
        Modelling choices worth reporting.
    """

    kind: str
    system: DiscreteSystem
    continuous: tuple[NDArray[np.float64], NDArray[np.float64]] | None
    output_matrix: NDArray[np.float64]
    feedthrough: NDArray[np.float64]
    output_names: tuple[str, ...]
    state_scales: NDArray[np.float64]
    input_scale: float
    input_name: str
    notes: tuple[str, ...] = ()

    def row(self, name: str) -> tuple[NDArray[np.float64], float]:
        """``(C_row, D_value)`` of one output."""
        index = self.output_names.index(name)
        return self.output_matrix[index], float(self.feedthrough[index, 0])

    def has_output(self, name: str) -> bool:
        """Whether the model has this output."""
        return name in self.output_names


def _floor_rows(building: Building, a_struct: NDArray[np.float64], b_struct: NDArray[np.float64]):
    n = building.n_floors
    size = a_struct.shape[0]
    names, c_rows, d_rows = [], [], []
    for kind, offset in (("x", 0), ("v", n)):
        for i in range(n):
            row = np.zeros(size)
            row[offset + i] = 1.0
            names.append(f"{kind}{i + 1}")
            c_rows.append(row)
            d_rows.append(0.0)
    for i in range(n):
        names.append(f"a{i + 1}")
        c_rows.append(a_struct[n + i].copy())
        d_rows.append(float(b_struct[n + i, 0]))
    return names, c_rows, d_rows


def build_design_model(problem: Problem) -> DesignModel:
    """The design model the problem's ``[design]`` table asks for."""
    settings = problem.design
    if settings.objective == "paper":
        return _paper_model(problem)
    if settings.csi:
        return _coupled_model(problem)
    return perfect_actuation_model(problem)


def _coupled_model(problem: Problem) -> DesignModel:
    shaker, dt = problem.shaker, problem.design.time_step
    model = coupled_model(
        problem.building, shaker, shaker_floor=problem.shaker_floor, pade_order=problem.design.pade_order
    )
    system = exact_discretization(model.a, model.b, dt, hold="foh")
    keep = [name for name in model.output_names if name[0] in "xva" and name[1:].isdigit()]
    keep += ["stroke", "force", "flow", "x_sa"]
    rows = [model.output(name) for name in keep]
    c = np.vstack([model.c[rows], np.zeros((1, model.a.shape[0]))])
    d = np.vstack([model.d[rows], np.ones((1, 1))])
    notes = ["coupled shaker-building model (Eqs. 2, 30-33), first-order hold on x_c"]
    if model.delay_model != "none":
        notes.append(f"servovalve delay: {model.delay_model}")
    return DesignModel(
        kind="coupled",
        system=system,
        continuous=(model.a, model.b),
        output_matrix=c,
        feedthrough=d,
        output_names=(*keep, "command"),
        state_scales=model.state_scales,
        input_scale=shaker.stroke,
        input_name="x_c [m]",
        notes=tuple(notes),
    )


def perfect_actuation_model(problem: Problem) -> DesignModel:
    """The building and an ideal moving mass driven by its absolute acceleration
    (first-order hold): what the paper's motion transformations assume."""
    building, shaker, dt = problem.building, problem.shaker, problem.design.time_step
    n = building.n_floors
    p = problem.shaker_floor - 1
    load = np.zeros(n)
    load[p] = -shaker.moving_mass
    a_struct, b_struct = structural_state_space(building, load)
    # Append the moving mass: x_sa' = v_sa, v_sa' = u.
    a = np.zeros((2 * n + 2, 2 * n + 2))
    a[: 2 * n, : 2 * n] = a_struct
    a[2 * n, 2 * n + 1] = 1.0
    b = np.zeros((2 * n + 2, 1))
    b[: 2 * n] = b_struct
    b[2 * n + 1, 0] = 1.0
    names, c_rows, d_rows = _floor_rows(building, a, b)
    stroke = np.zeros(2 * n + 2)
    stroke[2 * n], stroke[p] = 1.0, -1.0
    stroke_velocity = np.zeros(2 * n + 2)
    stroke_velocity[2 * n + 1], stroke_velocity[n + p] = 1.0, -1.0
    x_sa = np.zeros(2 * n + 2)
    x_sa[2 * n] = 1.0
    names += ["stroke", "force", "flow", "x_sa", "command"]
    c_rows += [stroke, np.zeros(2 * n + 2), shaker.piston_area * stroke_velocity, x_sa, stroke]
    leakage_flow = shaker.leakage * shaker.moving_mass
    d_rows += [0.0, shaker.moving_mass, leakage_flow, 0.0, 0.0]
    acceleration_scale = shaker.force / shaker.moving_mass
    scales = np.concatenate(
        [
            np.full(n, shaker.stroke),
            np.full(n, shaker.flow / shaker.piston_area),
            [shaker.stroke, shaker.flow / shaker.piston_area],
        ]
    )
    return DesignModel(
        kind="perfect",
        system=exact_discretization(a, b, dt, hold="foh"),
        continuous=(a, b),
        output_matrix=np.array(c_rows),
        feedthrough=np.array(d_rows)[:, None],
        output_names=tuple(names),
        state_scales=scales,
        input_scale=acceleration_scale,
        input_name="xdd_sa [m/s^2]",
        notes=(
            "perfect actuation (CSI off): x_s = x_c, first-order hold on the shaker acceleration;"
            " flow predicted as A dx_s/dt + k_le F (oil compressibility neglected)",
        ),
    )


def _paper_model(problem: Problem) -> DesignModel:
    building, shaker, dt = problem.building, problem.shaker, problem.design.time_step
    n = building.n_floors
    load = np.zeros(n)
    load[problem.shaker_floor - 1] = -shaker.moving_mass
    system = newmark_explicit(building, load, dt)
    names = [f"z{i}" for i in range(3 * n)]
    reference = _newmark_reference(problem)
    scales = np.maximum(np.max(np.abs(reference), axis=0), 1e-12)
    return DesignModel(
        kind="paper",
        system=system,
        continuous=None,
        output_matrix=np.eye(3 * n),
        feedthrough=np.zeros((3 * n, 1)),
        output_names=tuple(names),
        state_scales=scales,
        input_scale=shaker.force / shaker.moving_mass,
        input_name="xdd_sa [m/s^2]",
        notes=("the paper's Newmark explicit model (Eq. 17) and unweighted error vector (Eq. 19)",),
    )


def _newmark_reference(problem: Problem) -> NDArray[np.float64]:
    building = problem.building
    base = newmark_explicit(building, -building.mass @ np.ones(building.n_floors), problem.design.time_step)
    return simulate(base, np.concatenate([[0.0], problem.ground_motion.acceleration]))[1:]


def reference_outputs(problem: Problem) -> NDArray[np.float64]:
    """Base-excitation responses the design tracks, one row a design sample.

    - ``paper``: the Newmark states :math:`z(1..N)` of Eq. 15, the record's sample j
      driving step j+1 from rest (shape (N, 3n));
    - otherwise: floor displacements, velocities and accelerations relative to
      the base, :math:`x, \\dot x, \\ddot x` at samples 0..N, from the exact
      first-order-hold discretisation of Eq. 2 (the record linearly
      interpolated), shape (N+1, 3n).
    """
    if problem.design.objective == "paper":
        return _newmark_reference(problem)
    states, acceleration = base_response(problem, problem.ground_motion.acceleration)
    return np.hstack([states, acceleration])


def base_response(problem: Problem, ground: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Base-excitation states :math:`[x, \\dot x]` and relative floor accelerations at
    the samples, the record linearly interpolated (exact first-order hold).

    Returns
    -------
    tuple of ndarray
        ``(states (N+1, 2n), acceleration (N+1, n))``.
    """
    building = problem.building
    n = building.n_floors
    a, b = structural_state_space(building, -building.mass @ np.ones(n))
    states = simulate(exact_discretization(a, b, problem.design.time_step, hold="foh"), ground)
    return states, states @ a[n:].T + ground[:, None] * b[n:, 0][None, :]
