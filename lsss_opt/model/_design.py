"""Discrete design models: what the QP's dynamics constraints encode.

Three models, one form :math:`z(k+1) = A z(k) + B_0 u(k) + B_1 u(k+1)`,
:math:`y(k) = C z(k) + D u(k)`, one input a shaker:

- ``coupled`` (CSI on): the coupled shaker-building model of
  :mod:`lsss_opt.csi`, inputs the displacement commands :math:`x_c` [m], first-order
  hold (the controller plays the samples linearly interpolated);
- ``perfect`` (CSI off): the building and ideal moving masses, inputs their
  absolute accelerations :math:`\\ddot x_{sa}` [m/s^2], first-order hold;
  the command is then the stroke it implies, :math:`x_c = x_s`;
- ``paper``: the paper's Newmark explicit top-excitation model (Eq. 17), inputs
  :math:`\\ddot x_{sa}` at the end of each step, tracking the whole state of
  Eq. 16a unweighted (Eq. 19).

Every model carries named states, inputs and outputs (:class:`~lsss_opt.model.Signals`);
with several shakers the shaker signals carry its number (``stroke2``, ``x_sa1``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._signals import NamedSignals, shaker_suffix
from ..building import Building
from ..csi import coupled_model
from ..discretize import DiscreteSystem, exact_discretization, newmark_explicit, simulate, structural_state_space
from ..limits import LIMIT_OUTPUTS, LimitSettings, limit_row
from ..limits import limit_outputs as _limit_outputs
from ..plan import is_plan
from ..problem import Problem
from ._plan import plan_base_response, plan_state_scales

__all__ = [
    "LIMIT_OUTPUTS",
    "DesignModel",
    "base_response",
    "build_design_model",
    "limit_outputs",
    "newmark_models",
    "perfect_actuation_model",
    "reference_outputs",
    "shaker_load",
]


def limit_outputs(n_shakers: int) -> tuple[str, ...]:
    """Names of the shakers' limited outputs, shaker by shaker (the table's, :mod:`lsss_opt.limits`)."""
    return _limit_outputs(n_shakers)


@dataclass(frozen=True)
class DesignModel(NamedSignals):
    """A discrete model for the QP, with named states, inputs and outputs.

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
        :math:`C` (n_out, nz) and :math:`D` (n_out, nu).
    output_names : tuple of str
        Names of the outputs: ``x<i>``, ``v<i>``, ``a<i>``, then each shaker's
        ``stroke``, ``force``, ``flow``, ``x_sa`` and ``command`` (:math:`x_c`) where the
        model has them (numbered with several shakers: ``stroke1``, ``command2``).
    state_scales : ndarray
        Typical magnitude of each state, for scaling.
    input_scale : float or ndarray
        Typical magnitude of the input (one a shaker with several).
    input_name : str
        What the input is, with its unit.
    notes : tuple of str
        Modelling choices worth reporting.
    state_names : tuple of str
        One a state (``x<i>``, ``v<i>``, each shaker's ``x_sa``, ``v_sa`` and its
        actuator states; the Newmark model's ``x<i>``, ``dt_v<i>``, ``dt2_a<i>``).
    input_names : tuple of str
        One an input (``x_c`` or ``xdd_sa``, numbered with several shakers).
    shaker_floors : tuple of int
        Each shaker's floor, 1-based, in input order.
    n_floors : int
        Floors of the building.
    limits : LimitSettings or None
        The problem's building-side limits (:mod:`lsss_opt.limits`): their outputs
        (``drift_ratio<i>`` among the outputs, ``a<i>``) are limited too.
    shaker_locations : tuple of ndarray
        A plan building's shakers' location vectors over the DOFs (:mod:`lsss_opt.plan`), one a shaker;
        empty for a planar building (each shaker on its floor's one DOF).
    """

    kind: str
    system: DiscreteSystem
    continuous: tuple[NDArray[np.float64], NDArray[np.float64]] | None
    output_matrix: NDArray[np.float64]
    feedthrough: NDArray[np.float64]
    output_names: tuple[str, ...]
    state_scales: NDArray[np.float64]
    input_scale: float | NDArray[np.float64]
    input_name: str
    notes: tuple[str, ...] = ()
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    shaker_floors: tuple[int, ...] = ()
    n_floors: int = 0
    limits: LimitSettings | None = None
    shaker_locations: tuple[NDArray[np.float64], ...] = ()

    @property
    def n_inputs(self) -> int:
        """nu: one a shaker."""
        return self.system.n_inputs

    @property
    def n_shakers(self) -> int:
        """k."""
        return len(self.shaker_floors)

    @property
    def input_scales(self) -> NDArray[np.float64]:
        """Typical magnitude of each input (nu,)."""
        return np.broadcast_to(np.asarray(self.input_scale, dtype=float), (self.n_inputs,)).copy()

    @property
    def limit_outputs(self) -> tuple[str, ...]:
        """The limited outputs, shaker by shaker (``stroke``, ``force``, ``flow``; numbered for several),
        then the building's (``drift_ratio1``, ..., ``a1``, ...) where the problem sets them."""
        return _limit_outputs(self.n_shakers, self.limits, self.n_floors)

    def shaker_tag(self, index: int) -> str:
        """What shaker ``index`` (0-based) appends to its signal names."""
        return shaker_suffix(index, self.n_shakers)

    def row(self, name: str) -> tuple[NDArray[np.float64], float | NDArray[np.float64]]:
        """``(C_row, D)`` of one output: D a float with one input, one a shaker (nu,) with several."""
        c_row, d_row = self.rows(name)
        return (c_row, float(d_row[0])) if d_row.size == 1 else (c_row, d_row)

    def rows(self, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(C_row (nz,), D_row (nu,))`` of one output, whatever the input count."""
        index = self.outputs.index(name)
        return self.output_matrix[index], self.feedthrough[index]

    def has_output(self, name: str) -> bool:
        """Whether the model has this output."""
        return name in self.output_names

    def rest_pairs(self) -> list[tuple[int, int]]:
        """``(moving-mass state, its floor's state)`` index pairs whose difference is at rest
        when the shaker is: ``x_sa`` with its floor's ``x``, ``v_sa`` with its ``v``, per shaker."""
        states = self.states
        pairs = []
        for index, floor in enumerate(self.shaker_floors):
            tag = self.shaker_tag(index)
            pairs.append((states[f"x_sa{tag}"], states[f"x{floor}"]))
            pairs.append((states[f"v_sa{tag}"], states[f"v{floor}"]))
        return pairs

    def rest_rows(self) -> list[tuple[list[int], list[float]]]:
        """``(states, coefficients)`` of each combination at rest when the shakers are: per shaker its
        stroke ``x_sa - L^T x`` and stroke velocity ``v_sa - L^T v`` (``L`` its location vector; ``e_p``
        in a planar building, :meth:`rest_pairs`)."""
        if not self.shaker_locations:
            return [([shaker, floor], [1.0, -1.0]) for shaker, floor in self.rest_pairs()]
        states = self.states
        rows = []
        for index, location in enumerate(self.shaker_locations):
            tag = self.shaker_tag(index)
            dofs = np.flatnonzero(location).tolist()
            for moving, kind in ((f"x_sa{tag}", "x"), (f"v_sa{tag}", "v")):
                columns = states.indices([f"{kind}{j + 1}" for j in dofs])
                rows.append(([states[moving], *columns], [1.0, *(-location[dofs])]))
        return rows

    def building_states(self) -> list[int]:
        """Indices of the floors' displacements then velocities (``x1..xn, v1..vn``)."""
        n = self.n_floors
        return self.states.indices([f"x{i + 1}" for i in range(n)] + [f"v{i + 1}" for i in range(n)])

    def actuator_states(self) -> list[int]:
        """Indices of the states neither the building's nor a moving mass's position or
        velocity: force, controller and delay states (zero with the shaker at rest)."""
        tags = [self.shaker_tag(i) for i in range(self.n_shakers)]
        moving = {self.states[f"{name}{tag}"] for tag in tags for name in ("x_sa", "v_sa")}
        building = set(self.building_states())
        return [i for i in range(len(self.state_names)) if i not in moving and i not in building]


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
            d_rows.append(np.zeros(b_struct.shape[1]))
    for i in range(n):
        names.append(f"a{i + 1}")
        c_rows.append(a_struct[n + i].copy())
        d_rows.append(b_struct[n + i].astype(float))
    return names, c_rows, d_rows


def _with_drift_ratios(
    problem: Problem, names: list[str], c: NDArray[np.float64], d: NDArray[np.float64]
) -> tuple[list[str], NDArray[np.float64], NDArray[np.float64]]:
    """The outputs with each story's drift ratio :math:`(x_i - x_{i-1}) / h_i` [-] appended
    (``drift_ratio<i>``) when ``[limits] story_drift_ratio`` asks for them."""
    if problem.limits.story_drift_ratio is None:
        return names, c, d

    def row_of(output: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        index = names.index(output)
        return c[index], d[index]

    pairs = [limit_row(f"drift_ratio{i + 1}", row_of, problem.limits) for i in range(problem.building.n_floors)]
    extra_c, extra_d = [pair[0] for pair in pairs], [pair[1] for pair in pairs]
    ratios = [f"drift_ratio{i + 1}" for i in range(problem.building.n_floors)]
    return [*names, *ratios], np.vstack([c, extra_c]), np.vstack([d, extra_d])


def build_design_model(problem: Problem) -> DesignModel:
    """The design model the problem's ``[design]`` table asks for."""
    settings = problem.design
    if settings.objective == "paper":
        return _paper_model(problem)
    if settings.csi:
        return _coupled_model(problem)
    return perfect_actuation_model(problem)


def _coupled_model(problem: Problem) -> DesignModel:
    dt = problem.design.time_step
    k = problem.n_shakers
    model = coupled_model(
        problem.building, problem.shakers, shaker_floor=problem.shaker_floors, pade_order=problem.design.pade_order
    )
    system = exact_discretization(model.a, model.b, dt, hold="foh")
    keep = [name for name in model.output_names if name[0] in "xva" and name[1:].isdigit()]
    for index in range(k):
        tag = shaker_suffix(index, k)
        keep += [f"stroke{tag}", f"force{tag}", f"flow{tag}", f"x_sa{tag}"]
    rows = model.outputs.indices(keep)
    commands = [f"command{shaker_suffix(index, k)}" for index in range(k)]
    c = np.vstack([model.c[rows], np.zeros((k, model.a.shape[0]))])
    d = np.vstack([model.d[rows], np.eye(k)])
    names, c, d = _with_drift_ratios(problem, [*keep, *commands], c, d)
    notes = ["coupled shaker-building model (Eqs. 2, 30-33), first-order hold on x_c"]
    if k > 1:
        notes.append(f"{k} shakers on floors {', '.join(map(str, problem.shaker_floors))}, one command each")
    if model.delay_model != "none":
        notes.append(f"servovalve delay: {model.delay_model}")
    strokes = np.array([shaker.stroke for shaker in problem.shakers])
    plan = is_plan(problem.building)
    if plan:
        notes.append("plan model: DOFs ux, uy, rz a floor (x<j> is DOF j); shakers at plan points along directions")
    locations = tuple(
        problem.building.location_vector(floor, shaker.at, shaker.direction)
        for shaker, floor in zip(problem.shakers, problem.shaker_floors, strict=True)
    )
    return DesignModel(
        kind="coupled",
        system=system,
        continuous=(model.a, model.b),
        output_matrix=c,
        feedthrough=d,
        output_names=tuple(names),
        state_scales=plan_state_scales(problem.building, model.state_scales) if plan else model.state_scales,
        input_scale=float(strokes[0]) if k == 1 else strokes,
        input_name="x_c [m]",
        notes=tuple(notes),
        state_names=model.state_names,
        input_names=model.input_names,
        shaker_floors=problem.shaker_floors,
        n_floors=problem.building.n_floors,
        limits=problem.limits,
        shaker_locations=locations if plan else (),
    )


def shaker_load(building: Building, floors: tuple[int, ...], masses: tuple[float, ...]) -> NDArray[np.float64]:
    """Force on each floor per unit moving-mass acceleration, (n, k) [N/(m/s^2)]:
    :math:`-m_{s,i}` on shaker i's floor (the top excitation of Eqs. 9-10)."""
    load = np.zeros((building.n_floors, len(floors)))
    for column, (floor, mass) in enumerate(zip(floors, masses, strict=True)):
        load[building.floor_index(floor), column] = -mass
    return load


def newmark_models(
    building: Building, time_step: float, *, shaker_floors: tuple[int, ...], moving_masses: tuple[float, ...]
) -> tuple[DiscreteSystem, DiscreteSystem]:
    """The paper's Newmark explicit pair (Eqs. 14-17): base excitation
    (:math:`-M 1 \\ddot x_g`, Eq. 1) and top excitation by the shakers' moving masses
    (one input a shaker; a vector load for one shaker, as the paper's roof shaker).

    Returns
    -------
    tuple of DiscreteSystem
        ``(base, top)`` at ``time_step`` [s].
    """
    base = newmark_explicit(building, -building.mass @ np.ones(building.n_floors), time_step)
    load = shaker_load(building, tuple(shaker_floors), tuple(moving_masses))
    top = newmark_explicit(building, load[:, 0] if load.shape[1] == 1 else load, time_step)
    return base, top


def perfect_actuation_model(problem: Problem) -> DesignModel:
    """The building and ideal moving masses driven by their absolute accelerations
    (first-order hold): what the paper's motion transformations assume."""
    building, dt = problem.building, problem.design.time_step
    n = building.n_floors
    k = problem.n_shakers
    a_struct, b_struct = structural_state_space(
        building, shaker_load(building, problem.shaker_floors, tuple(s.moving_mass for s in problem.shakers))
    )
    # Append the moving masses: x_sa' = v_sa, v_sa' = u.
    nz = 2 * n + 2 * k
    a = np.zeros((nz, nz))
    a[: 2 * n, : 2 * n] = a_struct
    b = np.zeros((nz, k))
    b[: 2 * n] = b_struct
    for index in range(k):
        a[2 * n + 2 * index, 2 * n + 2 * index + 1] = 1.0
        b[2 * n + 2 * index + 1, index] = 1.0
    names, c_rows, d_rows = _floor_rows(building, a, b)
    state_names = [f"x{i + 1}" for i in range(n)] + [f"v{i + 1}" for i in range(n)]
    scales = [np.full(n, max(s.stroke for s in problem.shakers))]
    scales.append(np.full(n, max(s.flow / s.piston_area for s in problem.shakers)))
    for index, (shaker, floor) in enumerate(zip(problem.shakers, problem.shaker_floors, strict=True)):
        tag = shaker_suffix(index, k)
        p = floor - 1
        i_x, i_v = 2 * n + 2 * index, 2 * n + 2 * index + 1
        stroke = np.zeros(nz)
        stroke[i_x], stroke[p] = 1.0, -1.0
        stroke_velocity = np.zeros(nz)
        stroke_velocity[i_v], stroke_velocity[n + p] = 1.0, -1.0
        x_sa = np.zeros(nz)
        x_sa[i_x] = 1.0
        own = np.zeros(k)
        own[index] = 1.0
        names += [f"stroke{tag}", f"force{tag}", f"flow{tag}", f"x_sa{tag}", f"command{tag}"]
        c_rows += [stroke, np.zeros(nz), shaker.piston_area * stroke_velocity, x_sa, stroke]
        leakage_flow = shaker.leakage * shaker.moving_mass
        d_rows += [0.0 * own, shaker.moving_mass * own, leakage_flow * own, 0.0 * own, 0.0 * own]
        state_names += [f"x_sa{tag}", f"v_sa{tag}"]
        scales.append(np.array([shaker.stroke, shaker.flow / shaker.piston_area]))
    accelerations = np.array([s.force / s.moving_mass for s in problem.shakers])
    names, c, d = _with_drift_ratios(problem, names, np.array(c_rows), np.array(d_rows).reshape(len(names), k))
    return DesignModel(
        kind="perfect",
        system=exact_discretization(a, b, dt, hold="foh"),
        continuous=(a, b),
        output_matrix=c,
        feedthrough=d,
        output_names=tuple(names),
        state_scales=np.concatenate(scales),
        input_scale=float(accelerations[0]) if k == 1 else accelerations,
        input_name="xdd_sa [m/s^2]",
        notes=(
            "perfect actuation (CSI off): x_s = x_c, first-order hold on the shaker acceleration;"
            " flow predicted as A dx_s/dt + k_le F (oil compressibility neglected)",
        ),
        state_names=tuple(state_names),
        input_names=tuple(f"xdd_sa{shaker_suffix(i, k)}" for i in range(k)),
        shaker_floors=problem.shaker_floors,
        n_floors=n,
        limits=problem.limits,
    )


def _paper_model(problem: Problem) -> DesignModel:
    building, dt = problem.building, problem.design.time_step
    n = building.n_floors
    k = problem.n_shakers
    _, system = newmark_models(
        building, dt, shaker_floors=problem.shaker_floors, moving_masses=tuple(s.moving_mass for s in problem.shakers)
    )
    names = [f"z{i}" for i in range(3 * n)]
    reference = _newmark_reference(problem)
    scales = np.maximum(np.max(np.abs(reference), axis=0), 1e-12)
    accelerations = np.array([s.force / s.moving_mass for s in problem.shakers])
    return DesignModel(
        kind="paper",
        system=system,
        continuous=None,
        output_matrix=np.eye(3 * n),
        feedthrough=np.zeros((3 * n, k)),
        output_names=tuple(names),
        state_scales=scales,
        input_scale=float(accelerations[0]) if k == 1 else accelerations,
        input_name="xdd_sa [m/s^2]",
        notes=("the paper's Newmark explicit model (Eq. 17) and unweighted error vector (Eq. 19)",),
        state_names=tuple(
            [f"x{i + 1}" for i in range(n)] + [f"dt_v{i + 1}" for i in range(n)] + [f"dt2_a{i + 1}" for i in range(n)]
        ),
        input_names=tuple(f"xdd_sa{shaker_suffix(i, k)}" for i in range(k)),
        shaker_floors=problem.shaker_floors,
        n_floors=n,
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
    if is_plan(building):
        return plan_base_response(problem, ground)
    n = building.n_floors
    a, b = structural_state_space(building, -building.mass @ np.ones(n))
    states = simulate(exact_discretization(a, b, problem.design.time_step, hold="foh"), ground)
    return states, states @ a[n:].T + ground[:, None] * b[n:, 0][None, :]
