"""The nonlinear building, alone (base excitation) or coupled to its shakers: linear in every state
but the hysteretic ones.

With the hysteretic stories' displacements :math:`z` [m] as states beside the linear model's
:math:`s`, the state :math:`w = [s; z]` obeys

.. math::

    \\dot w = a\\, w + b\\, u + E\\, \\dot z(z, T_v w), \\qquad y = c\\, w + d\\, u,

where :math:`a` is the linear model (:mod:`lsss_opt.csi`, Eqs. 2 and 30-33, or Eq. 2 alone) with
each hysteretic story's stiffness :math:`k` replaced by :math:`\\alpha k` and the force
:math:`(1 - \\alpha) k z` added on its two floors, :math:`E` puts the Bouc-Wen rate
(:meth:`~lsss_opt.hysteresis.Hysteresis.rate`) on the :math:`z` rows and :math:`T_v w` is the
hysteretic stories' drift velocities. The shaker equations are those of the linear model, exact.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .._signals import NamedSignals, Signals
from ..building import Building
from ..csi import coupled_model
from ..hysteresis import Hysteresis, story_stiffnesses
from ..shaker import Shaker

__all__ = ["NonlinearModel", "nonlinear_building_model", "nonlinear_coupled_model"]


@dataclass(frozen=True)
class NonlinearModel(NamedSignals):
    """A model linear but for its hysteretic states (see the module's equation).

    Attributes
    ----------
    a, b, c, d : ndarray
        The linear part, (nw, nw), (nw, nu), (ny, nw), (ny, nu), SI units.
    drift_velocity : ndarray
        :math:`T_v` (nh, nw): the hysteretic stories' drift velocities [m/s] from the state.
    hysteresis : Hysteresis
        The law of the hysteretic stories.
    state_names : tuple of str
        The linear model's states, then ``z<i>`` [m], story i's hysteretic displacement (1 = bottom).
    input_names : tuple of str
        ``x_c`` (``x_c1..x_ck``) [m] for the coupled model, ``a_g`` [m/s^2] (ground acceleration) for
        the building alone.
    output_names : tuple of str
        The linear model's outputs (``x<i>``, ``v<i>``, ``a<i>`` relative to the base; the shakers'
        ``stroke``, ``force``, ``flow``, ...), then ``drift<i>`` [m] and ``story_force<i>`` [N] for every
        story and ``z<i>`` [m] for the hysteretic ones.
    state_scales : ndarray
        A typical magnitude of every state (the linear model's; the yield drift for ``z``).
    kind : str
        ``"coupled"`` or ``"building"``.
    shaker_floors : tuple of int
        The shakers' floors, 1-based (empty for the building alone).
    """

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]
    drift_velocity: NDArray[np.float64]
    hysteresis: Hysteresis
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    state_scales: NDArray[np.float64]
    kind: str
    shaker_floors: tuple[int, ...] = ()

    @property
    def n_states(self) -> int:
        """nw."""
        return int(self.a.shape[0])

    @property
    def n_inputs(self) -> int:
        """nu."""
        return int(self.b.shape[1])

    @property
    def n_floors(self) -> int:
        """Floors of the building."""
        return sum(1 for name in self.state_names if name[0] == "x" and name[1:].isdigit())

    @property
    def hysteretic_states(self) -> list[int]:
        """Indices of the z states, in story order."""
        return Signals(self.state_names, kind="state").indices(f"z{story + 1}" for story in self.hysteresis.stories)

    def output(self, name: str) -> int:
        """Row of an output by name."""
        return Signals(self.output_names, kind="output").index(name)

    def rows(self, name: str) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """An output's row of c and of d."""
        index = self.output(name)
        return self.c[index], self.d[index]

    def outputs_of(self, states: NDArray[np.float64], inputs: NDArray[np.float64]) -> NDArray[np.float64]:
        """Every output at given states (K, nw) and inputs (K, nu): (K, ny)."""
        inputs = np.asarray(inputs, dtype=float).reshape(states.shape[0], -1)
        return states @ self.c.T + inputs @ self.d.T


def _drift_rows(n: int) -> NDArray[np.float64]:
    """(n, n): story i's drift x_i - x_{i-1} from the floor displacements."""
    rows = np.eye(n)
    rows[np.arange(1, n), np.arange(n - 1)] = -1.0
    return rows


def _reduced(building: Building, hysteresis: Hysteresis) -> tuple[Building, NDArray[np.float64], NDArray[np.float64]]:
    """The building with each hysteretic story's stiffness k replaced by alpha k, its story
    stiffnesses [N/m] and the floor forces [N] of a unit z, one column a hysteretic story."""
    k = story_stiffnesses(building)
    n = building.n_floors
    drifts = _drift_rows(n)
    stiffness = building.stiffness.copy()
    loads = np.zeros((n, hysteresis.n_hysteretic))
    for j, story in enumerate(hysteresis.stories):
        share = (1.0 - hysteresis.post_yield_ratio[j]) * k[story]
        stiffness -= share * np.outer(drifts[story], drifts[story])
        loads[:, j] = share * drifts[story]  # restoring: M x'' = ... - loads z
    reduced = Building(building.mass, building.damping, stiffness, building.description + ", hysteretic stories")
    return reduced, k, loads


def _with_hysteresis(
    a: NDArray[np.float64],
    b: NDArray[np.float64],
    c: NDArray[np.float64],
    d: NDArray[np.float64],
    output_names: Sequence[str],
    building: Building,
    hysteresis: Hysteresis,
    k: NDArray[np.float64],
    loads: NDArray[np.float64],
) -> tuple[NDArray[np.float64], ...]:
    """The linear part's matrices with the z states and the drift, story-force and z outputs added."""
    n, nh, ns = building.n_floors, hysteresis.n_hysteretic, a.shape[0]
    nw = ns + nh
    a_full = np.zeros((nw, nw))
    a_full[:ns, :ns] = a
    a_full[n : 2 * n, ns:] = -np.linalg.solve(building.mass, loads)
    b_full = np.vstack([b, np.zeros((nh, b.shape[1]))])
    c_full = np.hstack([c, np.zeros((c.shape[0], nh))])
    for i in range(n):  # the relative accelerations feel the hysteretic force
        c_full[list(output_names).index(f"a{i + 1}"), ns:] = a_full[n + i, ns:]
    drifts = _drift_rows(n)
    rows = [np.concatenate([drifts[i], np.zeros(nw - n)]) for i in range(n)]
    forces = [k[i] * rows[i] for i in range(n)]
    for j, story in enumerate(hysteresis.stories):
        alpha = hysteresis.post_yield_ratio[j]
        forces[story] = alpha * k[story] * rows[story]
        forces[story][ns + j] = (1.0 - alpha) * k[story]
    z_rows = [np.eye(nw)[ns + j] for j in range(nh)]
    extra = np.array(rows + forces + z_rows)
    velocity = np.zeros((nh, nw))
    for j, story in enumerate(hysteresis.stories):
        velocity[j, n : 2 * n] = drifts[story]
    return (
        a_full,
        b_full,
        np.vstack([c_full, extra]),
        np.vstack([d, np.zeros((extra.shape[0], d.shape[1]))]),
        velocity,
    )


def _extra_names(n: int, hysteresis: Hysteresis) -> list[str]:
    return (
        [f"drift{i + 1}" for i in range(n)]
        + [f"story_force{i + 1}" for i in range(n)]
        + [f"z{story + 1}" for story in hysteresis.stories]
    )


def nonlinear_coupled_model(
    building: Building,
    hysteresis: Hysteresis,
    shaker: Shaker | Sequence[Shaker],
    *,
    shaker_floor: int | Sequence[int],
    pade_order: int = 4,
) -> NonlinearModel:
    """The coupled shaker-building model (:func:`lsss_opt.csi.coupled_model`, Eqs. 2 and 30-33)
    with hysteretic stories; input the displacement command(s) :math:`x_c` [m].

    Raises
    ------
    InputError
        A building without stories (``building.hysteresis``).
    """
    reduced, k, loads = _reduced(building, hysteresis)
    linear = coupled_model(reduced, shaker, shaker_floor=shaker_floor, pade_order=pade_order)
    a, b, c, d, velocity = _with_hysteresis(
        linear.a, linear.b, linear.c, linear.d, linear.output_names, building, hysteresis, k, loads
    )
    n = building.n_floors
    return NonlinearModel(
        a,
        b,
        c,
        d,
        velocity,
        hysteresis,
        linear.state_names + tuple(f"z{story + 1}" for story in hysteresis.stories),
        linear.input_names,
        linear.output_names + tuple(_extra_names(n, hysteresis)),
        np.concatenate([linear.state_scales, hysteresis.yield_drift]),
        "coupled",
        linear.shaker_floors,
    )


def nonlinear_building_model(building: Building, hysteresis: Hysteresis) -> NonlinearModel:
    """The hysteretic building under base excitation (Eq. 2 with
    :math:`f = -M \\mathbf 1 \\ddot u_g`); input the ground acceleration :math:`\\ddot u_g` [m/s^2],
    outputs relative to the base."""
    reduced, k, loads = _reduced(building, hysteresis)
    n = building.n_floors
    mass_inv = np.linalg.inv(building.mass)
    a = np.zeros((2 * n, 2 * n))
    a[:n, n:] = np.eye(n)
    a[n:, :n] = -mass_inv @ reduced.stiffness
    a[n:, n:] = -mass_inv @ building.damping
    b = np.zeros((2 * n, 1))
    b[n:, 0] = -1.0
    c = np.vstack([np.eye(2 * n), a[n:]])
    d = np.vstack([np.zeros((2 * n, 1)), b[n:]])
    names = [f"x{i + 1}" for i in range(n)] + [f"v{i + 1}" for i in range(n)] + [f"a{i + 1}" for i in range(n)]
    a_full, b_full, c_full, d_full, velocity = _with_hysteresis(a, b, c, d, names, building, hysteresis, k, loads)
    frequency = float(np.sqrt(np.max(np.linalg.eigvals(mass_inv @ building.stiffness).real)))
    scale = float(np.max(hysteresis.yield_drift))
    return NonlinearModel(
        a_full,
        b_full,
        c_full,
        d_full,
        velocity,
        hysteresis,
        tuple(names[: 2 * n]) + tuple(f"z{story + 1}" for story in hysteresis.stories),
        ("a_g",),
        tuple(names) + tuple(_extra_names(n, hysteresis)),
        np.concatenate([np.full(n, scale), np.full(n, scale * frequency), hysteresis.yield_drift]),
        "building",
    )
