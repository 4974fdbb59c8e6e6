"""Control-structure interaction (CSI): the shaker and the building as one
system (the paper's Eqs. 29-37).

The coupled model takes the displacement command :math:`x_c` [m] and is built
from:

- controller (Eqs. 30-31): :math:`V_c = H_c (X_c - X_s) - H_{dp}\\, \\Delta P`,
  :math:`H_c = K_p + K_d s/(s + p_1)`, :math:`H_{dp} = K_{dp} s/(s + p_2)`,
  :math:`\\Delta P = F/A`;
- servovalve (Eq. 32): :math:`Q = k_q e^{-\\tau s} V_c`;
- actuator flow continuity (Eq. 33): :math:`Q = A \\dot x_s + k_{le} F + \\frac{V}{4 \\beta A} \\dot F`;
- moving mass: :math:`F = m_s \\ddot x_{sa}`, stroke :math:`x_s = x_{sa} - x_p`;
- building (Eq. 2) loaded by the actuator's reaction on its floor p:
  :math:`M \\ddot x + C \\dot x + K x = -F e_p`.

Its frequency response from :math:`x_c` to :math:`x_{sa}` is the paper's
:math:`H_{CSI}` (Eq. 34), which :func:`h_csi` evaluates in closed form from
Eqs. 34-36 for comparison.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._signals import NamedSignals, Signals, shaker_suffix
from .building import Building
from .errors import InputError
from .shaker import Shaker

__all__ = [
    "CoupledModel",
    "coupled_model",
    "csi_corrected_filter",
    "default_lowpass_frequency",
    "h_building",
    "h_csi",
    "pade_delay",
]


@dataclass(frozen=True)
class CoupledModel(NamedSignals):
    """Continuous state space of the coupled shaker-building system, with named signals.

    :math:`\\dot s = a s + b x_c`, :math:`y = c s + d x_c`, one command
    :math:`x_c` a shaker.

    Consumers ask for indices by name (``model.states["x_sa"]``,
    ``model.outputs["stroke2"]``, :meth:`output`), never by position.

    Attributes
    ----------
    a, b, c, d : ndarray
        State-space matrices (SI units; inputs :math:`x_c` [m]).
    state_names : tuple of str
        ``x1..xn`` [m], ``v1..vn`` [m/s] (floors relative to the base), then each
        shaker's ``x_sa`` [m], ``v_sa`` [m/s] (moving mass, absolute), ``force`` [N],
        ``lead_state`` [m s], ``pressure_state`` [Pa s] and ``delay_<k>`` for a Padé
        delay. With several shakers each of these carries the shaker's number
        (``x_sa1``, ``force2``, ``delay2_0``).
    output_names : tuple of str
        ``x<i>`` [m], ``v<i>`` [m/s], ``a<i>`` [m/s^2] for every floor, then each
        shaker's ``x_sa`` [m], ``v_sa`` [m/s], ``a_sa`` [m/s^2], ``stroke``
        (:math:`x_s`) [m], ``stroke_velocity`` [m/s], ``force``
        (:math:`F = m_s \\ddot x_{sa}`) [N], ``flow`` (:math:`Q`) [m^3/s], numbered
        as the states with several shakers.
    state_scales : ndarray
        A typical magnitude of each state when the stroke is about the stroke
        limit, for nondimensionalising the design problem.
    delay_model : str
        ``"none"`` or the Padé approximation used for :math:`e^{-\\tau s}`.
    input_names : tuple of str
        ``x_c`` for one shaker, ``x_c1..x_ck`` for several.
    shaker_floors : tuple of int
        Floor of each shaker, 1-based, in input order.
    """

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    state_scales: NDArray[np.float64]
    delay_model: str
    input_names: tuple[str, ...] = ("x_c",)
    shaker_floors: tuple[int, ...] = ()

    @property
    def n_floors(self) -> int:
        """Floors of the building."""
        return sum(1 for name in self.state_names if name[0] == "x" and name[1:].isdigit())

    def output(self, name: str) -> int:
        """Row of an output by name."""
        return Signals(self.output_names, kind="output").index(name)

    def state_space(self) -> Any:
        """The model as a :class:`scipy.signal.StateSpace`."""
        import scipy.signal as signal  # lazily: scipy.signal takes a second to import, the design never needs it

        return signal.StateSpace(self.a, self.b, self.c, self.d)


def pade_delay(delay: float, order: int) -> tuple[NDArray[np.float64], ...]:
    """State space of the (order, order) Padé approximation of :math:`e^{-\\tau s}`.

    .. math::

        e^{-\\tau s} \\approx \\frac{\\sum_k (-1)^k c_k (\\tau s)^k}{\\sum_k c_k (\\tau s)^k},
        \\qquad c_k = \\frac{(2m-k)!\\, m!}{(2m)!\\, k!\\, (m-k)!}

    Parameters
    ----------
    delay
        :math:`\\tau` [s], > 0.
    order
        m >= 1.
    """
    if order < 1:
        raise InputError("design.pade_order", f"got {order!r}; expected an order >= 1 for a delay > 0")
    coefficients = [
        math.factorial(2 * order - k)
        * math.factorial(order)
        / (math.factorial(2 * order) * math.factorial(k) * math.factorial(order - k))
        for k in range(order + 1)
    ]
    numerator = [(-1) ** k * coefficients[k] * delay**k for k in range(order + 1)][::-1]
    denominator = [coefficients[k] * delay**k for k in range(order + 1)][::-1]
    return _controllable_form(np.array(numerator), np.array(denominator))


def _controllable_form(
    numerator: NDArray[np.float64], denominator: NDArray[np.float64]
) -> tuple[NDArray[np.float64], ...]:
    """(A, B, C, D) of a proper SISO transfer function in controllable canonical form, the
    operations of :func:`scipy.signal.tf2ss` in its order (bit for bit the same matrices,
    ``tests/test_csi.py``) without importing scipy.signal (a second of a command's start)."""
    numerator = numerator / denominator[0]
    denominator = denominator / denominator[0]
    order = denominator.size - 1
    numerator = np.hstack((np.zeros(denominator.size - numerator.size), numerator))[None, :]
    state = np.r_[-np.array([denominator[1:]]), np.eye(order - 1, order)]
    inputs = np.eye(order, 1)
    outputs = numerator[:, 1:] - np.outer(numerator[:, 0], denominator[1:])
    feedthrough = np.atleast_2d(numerator[:, 0]).reshape((outputs.shape[0], inputs.shape[1]))
    return state, inputs, outputs, feedthrough


def coupled_model(
    building: Building,
    shaker: Shaker | Sequence[Shaker],
    *,
    shaker_floor: int | Sequence[int],
    pade_order: int = 4,
) -> CoupledModel:
    """Build the coupled shaker-building state space (Eqs. 2, 30-33).

    Every shaker has its own controller, servovalve, actuator and moving mass,
    and loads its own floor by its reaction (Eq. 9 sums them):
    :math:`M \\ddot x + C \\dot x + K x = -\\sum_i F_i e_{p_i}`.

    Parameters
    ----------
    building
        The building.
    shaker
        The shaker (hydraulics, controller, moving mass), or one a shaker.
    shaker_floor
        Floor the shaker stands on, 1-based, or one a shaker (two may share a floor).
    pade_order
        Order of the Padé approximation of a servovalve delay, used only for a
        shaker with ``delay > 0``.
    """
    shakers = (shaker,) if isinstance(shaker, Shaker) else tuple(shaker)
    floors = (shaker_floor,) if isinstance(shaker_floor, (int, np.integer)) else tuple(shaker_floor)
    if not shakers or len(floors) != len(shakers):
        raise InputError("shaker_floor", f"got {len(floors)} floors for {len(shakers)} shakers; expected one a shaker")
    n = building.n_floors
    count = len(shakers)
    mass_inv = np.linalg.inv(building.mass)
    blocks = [
        _shaker_block(shaker_i, _location(building, shaker_i, floor, index), pade_order)
        for index, (shaker_i, floor) in enumerate(zip(shakers, floors, strict=True))
    ]
    offsets = 2 * n + np.concatenate([[0], np.cumsum([block.size for block in blocks])[:-1]]).astype(int)
    n_states = 2 * n + sum(block.size for block in blocks)
    a = np.zeros((n_states, n_states))
    b = np.zeros((n_states, count))
    a[:n, n : 2 * n] = np.eye(n)
    a[n : 2 * n, :n] = -mass_inv @ building.stiffness
    a[n : 2 * n, n : 2 * n] = -mass_inv @ building.damping
    flows = []
    for column, (block, offset) in enumerate(zip(blocks, offsets, strict=True)):
        flows.append(block.place(a, b, mass_inv, n, offset, column))
    rows: list[tuple[str, NDArray[np.float64], NDArray[np.float64]]] = []
    none = np.zeros(count)
    for i in range(n):
        rows.append((f"x{i + 1}", _unit(n_states, i), none))
    for i in range(n):
        rows.append((f"v{i + 1}", _unit(n_states, n + i), none))
    for i in range(n):
        rows.append((f"a{i + 1}", a[n + i].copy(), none))
    state_names = [f"x{i + 1}" for i in range(n)] + [f"v{i + 1}" for i in range(n)]
    scales = []
    for index, (block, offset, (flow_state, flow_input)) in enumerate(zip(blocks, offsets, flows, strict=True)):
        tag = shaker_suffix(index, count)
        location = _padded(block.location, n_states)
        velocity_location = np.roll(location, n)
        x_sa, v_sa, force = offset, offset + 1, offset + 2
        feed = np.zeros(count)
        feed[index] = flow_input
        rows += [
            (f"x_sa{tag}", _unit(n_states, x_sa), none),
            (f"v_sa{tag}", _unit(n_states, v_sa), none),
            (f"a_sa{tag}", _unit(n_states, force) / block.shaker.moving_mass, none),
            (f"stroke{tag}", _unit(n_states, x_sa) - location, none),
            (f"stroke_velocity{tag}", _unit(n_states, v_sa) - velocity_location, none),
            (f"force{tag}", _unit(n_states, force), none),
            (f"flow{tag}", flow_state, feed),
        ]
        state_names += [f"{name}{tag}" for name in ("x_sa", "v_sa", "force", "lead_state", "pressure_state")]
        state_names += [f"delay{tag}_{k}" if tag else f"delay_{k}" for k in range(block.n_delay)]
        scales.append(block.scales)
    c = np.array([row for _, row, _ in rows])
    d = np.array([feedthrough for _, _, feedthrough in rows])
    # The building's states scaled by the largest shaker's stroke and velocity (one shaker: its own).
    stroke_scale = max(block.shaker.stroke for block in blocks)
    velocity_scale = max(block.shaker.flow / block.shaker.piston_area for block in blocks)
    state_scales = np.concatenate([np.full(n, stroke_scale), np.full(n, velocity_scale), *scales])
    delay_models = [block.delay_model for block in blocks]
    if count == 1 or len(set(delay_models)) == 1:
        delay_model = delay_models[0]
    else:
        delay_model = "; ".join(f"shaker {i + 1}: {model}" for i, model in enumerate(delay_models))
    return CoupledModel(
        a,
        b,
        c,
        d,
        tuple(state_names),
        tuple(name for name, _, _ in rows),
        state_scales,
        delay_model,
        input_names=("x_c",) if count == 1 else tuple(f"x_c{i + 1}" for i in range(count)),
        shaker_floors=tuple(int(floor) for floor in floors),
    )


class _ShakerBlock:
    """One shaker's states in the coupled model: ``x_sa, v_sa, force, lead_state,
    pressure_state`` and its Padé delay states."""

    def __init__(self, shaker: Shaker, location: NDArray[np.float64], pade_order: int) -> None:
        # location: L over the building's DOFs (e_p for a planar floor p), Eq. 9's load -F L.
        self.shaker, self.location = shaker, location
        if shaker.delay > 0:
            self.delay = pade_delay(shaker.delay, pade_order)
            self.delay_model = f"Padé ({pade_order},{pade_order}) approximation of exp(-{shaker.delay:g} s * s)"
        else:
            self.delay = (np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0)), np.ones((1, 1)))
            self.delay_model = "none"
        self.n_delay = self.delay[0].shape[0]
        self.size = 5 + self.n_delay
        kp, kd = shaker.proportional_gain, shaker.derivative_gain
        stroke_scale, velocity_scale = shaker.stroke, shaker.flow / shaker.piston_area
        self.scales = np.concatenate(
            [
                [stroke_scale, velocity_scale, shaker.force, stroke_scale / shaker.controller_pole],
                [shaker.force / shaker.piston_area / shaker.pressure_pole],
                np.full(self.n_delay, stroke_scale * (kp + kd)),
            ]
        )

    def place(
        self,
        a: NDArray[np.float64],
        b: NDArray[np.float64],
        mass_inv: NDArray[np.float64],
        n: int,
        offset: int,
        column: int,
    ) -> tuple[NDArray[np.float64], float]:
        """Write this shaker's rows into ``a`` and ``b`` (its input is ``column``);
        return its flow's state row and input coefficient."""
        shaker, location = self.shaker, self.location
        n_states = a.shape[0]
        ms, area = shaker.moving_mass, shaker.piston_area
        kp, kd, kdp = shaker.proportional_gain, shaker.derivative_gain, shaker.pressure_gain
        p1, p2 = shaker.controller_pole, shaker.pressure_pole
        hydraulic_stiffness = 4.0 * shaker.bulk_modulus * area / shaker.volume  # dF/dt per unit net flow [N/m^3]
        i_xsa, i_vsa, i_force, i_lead, i_pressure = (offset + k for k in range(5))
        delay = slice(offset + 5, offset + self.size)
        delay_a, delay_b, delay_c, delay_d = self.delay
        # Servovalve command V_c = vc_state @ s + vc_input * x_c.
        vc_state = np.zeros(n_states)
        vc_state[i_xsa] = -(kp + kd)  # e = x_c - x_s, x_s = x_sa - x_p
        vc_state[:n] = (kp + kd) * location
        vc_state[i_lead] = -kd * p1
        vc_state[i_force] = -kdp / area
        vc_state[i_pressure] = kdp * p2
        vc_input = kp + kd
        # Flow Q = k_q (delay_c w + delay_d V_c).
        flow_state = shaker.flow_gain * float(delay_d[0, 0]) * vc_state
        flow_state[delay] = shaker.flow_gain * delay_c[0]
        flow_input = shaker.flow_gain * float(delay_d[0, 0]) * vc_input
        a[n : 2 * n, i_force] = -mass_inv @ location  # the actuator's reaction on its floor
        a[i_xsa, i_vsa] = 1.0
        a[i_vsa, i_force] = 1.0 / ms
        # Eq. 33: dF/dt = 4 beta A / V (Q - A (v_sa - v_p) - k_le F).
        a[i_force] = hydraulic_stiffness * flow_state
        a[i_force, i_vsa] -= hydraulic_stiffness * area
        a[i_force, n : 2 * n] += hydraulic_stiffness * area * location
        a[i_force, i_force] -= hydraulic_stiffness * shaker.leakage
        b[i_force, column] = hydraulic_stiffness * flow_input
        # Lead states: w1' = -p1 w1 + (x_c - x_s); w2' = -p2 w2 + F/A.
        a[i_lead, i_lead] = -p1
        a[i_lead, i_xsa] = -1.0
        a[i_lead, :n] = location
        b[i_lead, column] = 1.0
        a[i_pressure, i_pressure] = -p2
        a[i_pressure, i_force] = 1.0 / area
        if self.n_delay:
            a[delay, delay] = delay_a
            a[delay, :] += delay_b @ vc_state[None, :]
            b[delay, column] = delay_b[:, 0] * vc_input
        return flow_state, flow_input


def _shaker_block(shaker: Shaker, location: NDArray[np.float64], pade_order: int) -> _ShakerBlock:
    return _ShakerBlock(shaker, location, pade_order)


def _location(building: Building, shaker: Shaker, floor: int, index: int) -> NDArray[np.float64]:
    """The shaker's location vector over the building's DOFs: :math:`e_p` for a planar building,
    :math:`[c_x, c_y, p_x c_y - p_y c_x]` on its floor's DOFs in plan (:mod:`lsss_opt.plan`)."""
    return building.location_vector(floor, shaker.at, shaker.direction, field_name="shaker")


def _padded(vector: NDArray[np.float64], size: int) -> NDArray[np.float64]:
    row = np.zeros(size)
    row[: vector.size] = vector
    return row


def _unit(size: int, index: int) -> NDArray[np.float64]:
    row = np.zeros(size)
    row[index] = 1.0
    return row


def h_building(
    building: Building, shaker: Shaker, *, shaker_floor: int, frequencies: ArrayLike
) -> NDArray[np.complex128]:
    """:math:`H_B = X_p / X_{sa}` (Eq. 36): the shaker floor's displacement per
    absolute displacement of the moving mass.

    .. math::

        H_B(s) = -\\sum_i \\frac{m_s \\phi_{pi}^2 s^2}{M_i (s^2 + 2 \\zeta_i \\omega_i s + \\omega_i^2)}

    by the modal sum with unit modal masses :math:`M_i = 1`, for classically
    damped buildings; otherwise :math:`-m_s s^2 H_{pp}(s)` from the receptance.

    Parameters
    ----------
    frequencies
        Frequencies f [Hz].
    """
    p = building.floor_index(shaker_floor)
    s = 2j * np.pi * np.asarray(frequencies, dtype=float)
    modes = building.modal_properties()
    shapes = modes.shapes
    modal_damping = shapes.T @ building.damping @ shapes
    off_diagonal = modal_damping - np.diag(np.diag(modal_damping))
    if np.max(np.abs(off_diagonal)) <= 1e-9 * max(float(np.max(np.abs(modal_damping))), 1e-300):
        omega = modes.circular_frequencies
        zeta = modes.damping_ratios
        terms = shapes[p] ** 2 / (s[..., None] ** 2 + 2 * zeta * omega * s[..., None] + omega**2)
        return -shaker.moving_mass * s**2 * np.sum(terms, axis=-1)
    return -shaker.moving_mass * s**2 * building.receptance(frequencies)[..., p, p]


def h_csi(building: Building, shaker: Shaker, *, shaker_floor: int, frequencies: ArrayLike) -> NDArray[np.complex128]:
    """:math:`H_{CSI} = X_{sa}/X_c` in closed form (Eqs. 34-36).

    .. math::

        H_{CSI} = \\frac{H_s H_c k_q e^{-\\tau s}}
        {1 - H_B + H_s k_q e^{-\\tau s} [H_c (1 - H_B) + s^2 (m_s / A) H_{dp}]},
        \\qquad
        H_s = \\frac{1 - H_B}{s^3 V m_s / (4 \\beta A) + s^2 m_s k_{le} + s A (1 - H_B)}

    The delay is exact here (the state space uses a Padé approximation).

    Parameters
    ----------
    frequencies
        Frequencies f [Hz], > 0.
    """
    freqs = np.asarray(frequencies, dtype=float)
    s = 2j * np.pi * freqs
    h_b = h_building(building, shaker, shaker_floor=shaker_floor, frequencies=freqs)
    h_c = shaker.proportional_gain + shaker.derivative_gain * s / (s + shaker.controller_pole)
    h_dp = shaker.pressure_gain * s / (s + shaker.pressure_pole)
    ms, area = shaker.moving_mass, shaker.piston_area
    h_s = (1 - h_b) / (
        s**3 * shaker.volume * ms / (4 * shaker.bulk_modulus * area) + s**2 * ms * shaker.leakage + s * area * (1 - h_b)
    )
    valve = shaker.flow_gain * np.exp(-shaker.delay * s)
    return h_s * h_c * valve / (1 - h_b + h_s * valve * (h_c * (1 - h_b) + s**2 * (ms / area) * h_dp))


def csi_corrected_filter(
    transfer: ArrayLike,
    csi: ArrayLike,
    frequencies: ArrayLike,
    *,
    lowpass_frequency: float,
    lowpass_order: int = 8,
) -> NDArray[np.complex128]:
    """The paper's CSI pre-correction :math:`T' = H_{CSI}^{-1} T` (Eq. 37), with a
    zero-phase Butterworth-magnitude low-pass where :math:`|H_{CSI}|` is small.

    .. math::

        T'(f) = \\frac{T(f)}{H_{CSI}(f)} \\, \\frac{1}{\\sqrt{1 + (f / f_c)^{2k}}}

    Above the oil-column and controller bandwidth :math:`|H_{CSI}|` falls off,
    so :math:`1/H_{CSI}` grows without bound; the low-pass keeps the
    corrected command finite.

    Parameters
    ----------
    transfer
        The uncorrected filter T at ``frequencies``.
    csi
        :math:`H_{CSI}` at the same frequencies.
    frequencies
        f [Hz].
    lowpass_frequency
        :math:`f_c` [Hz].
    lowpass_order
        k.
    """
    if not (np.isfinite(lowpass_frequency) and lowpass_frequency > 0):
        raise InputError("lowpass_frequency", f"got {lowpass_frequency!r} Hz; expected > 0")
    freqs = np.asarray(frequencies, dtype=float)
    lowpass = 1.0 / np.sqrt(1.0 + (freqs / lowpass_frequency) ** (2 * lowpass_order))
    return np.asarray(transfer) / np.asarray(csi) * lowpass


def default_lowpass_frequency(building: Building, shaker: Shaker, *, shaker_floor: int) -> float:
    """Where :math:`|H_{CSI}|` falls below 1/2 above its peak [Hz]: beyond it,
    :math:`1/H_{CSI}` amplifies more than twofold, so Eq. 37 is low-passed there."""
    frequencies = np.linspace(0.05, 200.0, 8000)
    magnitude = np.abs(h_csi(building, shaker, shaker_floor=shaker_floor, frequencies=frequencies))
    peak = int(np.argmax(magnitude))
    below = np.flatnonzero(magnitude[peak:] < 0.5)
    return float(frequencies[peak + below[0]]) if below.size else float(frequencies[-1])
