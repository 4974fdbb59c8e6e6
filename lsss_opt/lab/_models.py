"""The virtual lab's linear models: the coupled shaker-building model (or the building alone) with
named inputs and outputs, played exactly on a fine grid for inputs linear between its points."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal as signal
from numpy.typing import NDArray

from ..csi import coupled_model
from ..discretize import structural_state_space
from ..errors import InputError
from ._plant import Plant

__all__ = ["LabModel", "lab_model", "run_model"]


@dataclass(frozen=True)
class LabModel:
    """Continuous model :math:`\\dot s = a s + b u`, :math:`y = c s + d u`, with
    named inputs and outputs; a servovalve delay as a delayed input."""

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    delay: float = 0.0
    # Undelayed valve flow q = flow_c s + flow_d x_c; the plant sees q(t - delay).
    flow_c: NDArray[np.float64] | None = None
    flow_d: float = 0.0


def _building_model(plant: Plant) -> LabModel:
    building = plant.building
    n = building.n_floors
    influence = plant.ground_influence
    # Relative coordinates: M x'' + C x' + K x = -M r a_g + f (r = 1; in plan r_x, the ground along x).
    load = np.column_stack([np.zeros(n), -building.mass @ influence, np.eye(n)])
    a, b = structural_state_space(building, load)
    c = a[n:].copy()  # absolute acceleration = relative + r a_g
    d = b[n:].copy()
    d[:, 1] += influence
    inputs = ("xc", "ground", *tuple(f"f{i + 1}" for i in range(n)))
    return LabModel(a, b, c, d, inputs, tuple(f"a{i + 1}" for i in range(n)))


def _coupled_lab_model(plant: Plant, *, record_command: bool, floor_displacements: bool = False) -> LabModel:
    shaker = plant.require_shaker("a test with the shaker")
    building = plant.building
    n = building.n_floors
    # The delay is simulated exactly below, so the model itself is built without one.
    model = coupled_model(building, shaker.with_values(delay=0.0), shaker_floor=plant.shaker_floor)
    state = model.state_names.index
    mass_inverse = np.linalg.inv(building.mass)
    n_states = len(model.state_names)
    delayed = shaker.delay > 0
    inputs = ("xc", "ground") + tuple(f"f{i + 1}" for i in range(n)) + (("q_delayed",) if delayed else ())
    a = model.a.copy()
    b = np.zeros((n_states, len(inputs)))
    b[:, 0] = model.b[:, 0]
    # Relative to the base, every mass feels -a_g along its line: the floors and the moving mass
    # (in plan the ground moves along x: the ux DOFs, and a shaker along (cx, cy) by cx).
    influence = plant.ground_influence
    for i in range(n):
        b[state(f"v{i + 1}"), 1] = -influence[i]
        b[state(f"v{i + 1}"), 2 : 2 + n] = mass_inverse[i]
    b[state("v_sa"), 1] = -1.0 if shaker.direction is None else -shaker.direction[0]
    names = [f"a{i + 1}" for i in range(n)] + ["stroke", "force", "flow"] + (["command"] if record_command else [])
    # Floor displacements (relative to the base) for the overload stop's drift ratios, after the recorded channels.
    names += [f"x{i + 1}" for i in range(n)] if floor_displacements else []
    c = np.zeros((len(names), n_states))
    d = np.zeros((len(names), len(inputs)))
    for row, name in enumerate(names):
        if name == "command":
            d[row, 0] = 1.0
            continue
        c[row] = model.c[model.output(name)]
        d[row, 0] = model.d[model.output(name), 0]
        if name[0] == "a":
            # The model's a_i is the relative acceleration less the ground term, i.e. the absolute one.
            d[row, 2 : 2 + n] = mass_inverse[int(name[1:]) - 1]
    if not delayed:
        return LabModel(a, b, c, d, inputs, tuple(names))
    # Eq. 33: dF/dt = (4 beta A / V) (Q - A v_stroke - k_le F) with Q = q(t - tau), the valve's
    # flow delayed; take the undelayed q out of the force equation and feed the delayed one in.
    hydraulic_stiffness = 4.0 * shaker.bulk_modulus * shaker.piston_area / shaker.volume
    flow_c = model.c[model.output("flow")].copy()
    flow_d = float(model.d[model.output("flow"), 0])
    force = state("force")
    a[force] -= hydraulic_stiffness * flow_c
    b[force, 0] -= hydraulic_stiffness * flow_d
    b[force, -1] = hydraulic_stiffness
    flow_row = names.index("flow")
    c[flow_row] = 0.0
    d[flow_row] = 0.0
    d[flow_row, -1] = 1.0
    return LabModel(a, b, c, d, inputs, tuple(names), shaker.delay, flow_c, flow_d)


def lab_model(plant: Plant, with_shaker: bool, record_command: bool, building_check: bool) -> tuple[LabModel, int]:
    """The test's model and how many of its outputs are recorded (the floors' displacements for the
    overload stop's drift ratios come after them, not recorded)."""
    if not with_shaker:
        model = _building_model(plant)
        return model, len(model.output_names)
    drifts = building_check and plant.limits.story_drift_ratio is not None
    model = _coupled_lab_model(plant, record_command=record_command, floor_displacements=drifts)
    return model, len(model.output_names) - (plant.building.n_floors if drifts else 0)


def run_model(model: LabModel, inputs: NDArray[np.float64], time_step: float) -> NDArray[np.float64]:
    """Outputs on the fine grid from rest; inputs linearly interpolated between its points.

    The exact first-order-hold solution, what ``scipy.signal.lsim(..., interp=True)``
    computes, from :func:`scipy.signal.cont2discrete` (``method="foh"``): none of the
    package's own discretisations, which the design models use, is involved.
    """
    # One zero sample first: the system is at rest before the first input.
    padded = np.vstack([np.zeros((1, inputs.shape[1])), inputs])
    if model.delay == 0:
        discrete = signal.cont2discrete((model.a, model.b, model.c, model.d), time_step, method="foh")
        return _play(*discrete[:4], padded)[1:]
    return _play(*_with_delay_register(model, time_step), padded[:, :-1])[1:]


def _with_delay_register(model: LabModel, time_step: float) -> tuple[NDArray[np.float64], ...]:
    """The plant with its valve delay as a discrete system on the fine grid.

    The valve sees :math:`q(t - \\tau)`, :math:`\\tau = (m + \\alpha) h`, m >= 1: the
    undelayed flow's past values :math:`q_{k-1} .. q_{k-m-1}` are kept in a shift
    register (extra states) and :math:`q(t_k - \\tau) = (1 - \\alpha) q_{k-m} + \\alpha
    q_{k-m-1}`, linear between fine points like every other input. Returns
    (transition, input, output, feedthrough) over the inputs without ``q_delayed``.
    """
    lag = model.delay / time_step
    whole = math.floor(lag + 1e-9)
    fraction = min(max(lag - whole, 0.0), 1.0)
    if whole < 1:
        raise InputError("plant.shaker.delay", f"{model.delay:g} s is shorter than the fine step {time_step:g} s")
    # The undelayed flow q = flow_c s + flow_d x_c as one more output, so the discretisation's
    # change of state (it absorbs the end-of-step input) is applied to it too.
    flow_d = np.zeros((1, model.b.shape[1]))
    flow_d[0, 0] = model.flow_d
    c = np.vstack([model.c, model.flow_c])
    d = np.vstack([model.d, flow_d])
    phi, gamma, c_discrete, d_discrete, _ = signal.cont2discrete((model.a, model.b, c, d), time_step, method="foh")
    n_states, n_inputs = phi.shape[0], model.b.shape[1] - 1
    n_register = whole + 1
    size = n_states + n_register
    mix = np.zeros(size)  # q(t_k - tau) as a combination of the register
    mix[n_states + whole - 1] = 1.0 - fraction
    mix[n_states + whole] = fraction
    transition = np.zeros((size, size))
    transition[:n_states, :n_states] = phi
    transition[:n_states] += np.outer(gamma[:, -1], mix)
    transition[n_states, :n_states] = c_discrete[-1]  # the register takes q_k ...
    transition[n_states] += d_discrete[-1, -1] * mix
    for i in range(1, n_register):  # ... and shifts the older values on
        transition[n_states + i, n_states + i - 1] = 1.0
    inputs = np.zeros((size, n_inputs))
    inputs[:n_states] = gamma[:, :-1]
    inputs[n_states] = d_discrete[-1, :-1]
    output = np.zeros((model.c.shape[0], size))
    output[:, :n_states] = c_discrete[:-1]
    output += np.outer(d_discrete[:-1, -1], mix)
    return transition, inputs, output, d_discrete[:-1, :-1]


#: Samples a chunk of the modal recursion (bounds the memory of long records).
_CHUNK = 65536


def _play(
    transition: NDArray[np.float64],
    input_matrix: NDArray[np.float64],
    output: NDArray[np.float64],
    feedthrough: NDArray[np.float64],
    inputs: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Run :math:`z_{k+1} = \\Phi z_k + \\Gamma u_k`, :math:`y_k = C z_k + D u_k` from :math:`z_0 = 0`.

    Mode by mode: with :math:`\\Phi = V \\Lambda V^{-1}` each modal coordinate obeys
    :math:`w_{k+1} = \\lambda w_k + g_k`, a one-pole filter run by
    :func:`scipy.signal.lfilter` in C rather than a Python loop over the steps.
    """
    # Balance first: the states' units (m, N, Pa s) differ by orders of magnitude.
    _, (scales, _) = scipy.linalg.matrix_balance(transition, permute=False, separate=True)
    transition = transition / scales[:, None] * scales[None, :]
    input_matrix = input_matrix / scales[:, None]
    output = output * scales[None, :]
    outputs = inputs @ feedthrough.T
    eigenvalues, vectors = np.linalg.eig(transition)
    if np.linalg.cond(vectors) > 1e8:  # (nearly) defective: no reliable modal basis, step it
        forcing = inputs[:-1] @ input_matrix.T
        state = np.zeros(transition.shape[0])
        states = np.zeros((inputs.shape[0], transition.shape[0]))
        for k in range(inputs.shape[0] - 1):
            state = transition @ state + forcing[k]
            states[k + 1] = state
        return outputs + states @ output.T
    inverse = np.linalg.inv(vectors)
    # Of a conjugate pair only one mode is run, counted twice: the outputs are real.
    scale = np.abs(eigenvalues).clip(min=1e-300)
    kept = eigenvalues.imag >= -1e-12 * scale
    weights = np.where(eigenvalues.imag > 1e-12 * scale, 2.0, 1.0)[kept]
    eigenvalues = eigenvalues[kept]
    to_modes = (inverse[kept] @ input_matrix).T
    from_modes = (output @ vectors[:, kept] * weights).T
    modal = np.zeros(eigenvalues.size, dtype=complex)  # w at the start of the chunk
    for first in range(0, inputs.shape[0] - 1, _CHUNK):
        last = min(first + _CHUNK, inputs.shape[0] - 1)
        forcing = inputs[first:last] @ to_modes
        forcing[0] += eigenvalues * modal  # w[first] as the initial state
        filtered = np.empty_like(forcing)
        for mode, value in enumerate(eigenvalues):
            filtered[:, mode] = signal.lfilter([1.0], [1.0, -value], forcing[:, mode])
        outputs[first + 1 : last + 1] += (filtered @ from_modes).real
        modal = filtered[-1]
    return outputs
