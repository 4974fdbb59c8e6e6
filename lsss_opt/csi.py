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
from dataclasses import dataclass

import numpy as np
import scipy.signal as signal
from numpy.typing import ArrayLike, NDArray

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
class CoupledModel:
    """Continuous state space of the coupled shaker-building system.

    :math:`\\dot s = a s + b x_c`, :math:`y = c s + d x_c`.

    Attributes
    ----------
    a, b, c, d : ndarray
        State-space matrices (SI units; input :math:`x_c` [m]).
    state_names : tuple of str
        ``x1..xn`` [m], ``v1..vn`` [m/s] (floors relative to the base), ``x_sa`` [m],
        ``v_sa`` [m/s] (moving mass, absolute), ``force`` [N], ``lead_state`` [m s],
        ``pressure_state`` [Pa s], then ``delay_<k>`` for a Padé delay.
    output_names : tuple of str
        ``x<i>`` [m], ``v<i>`` [m/s], ``a<i>`` [m/s^2] for every floor, ``x_sa`` [m],
        ``v_sa`` [m/s], ``a_sa`` [m/s^2], ``stroke`` (:math:`x_s`) [m], ``stroke_velocity`` [m/s],
        ``force`` (:math:`F = m_s \\ddot x_{sa}`) [N], ``flow`` (:math:`Q`) [m^3/s].
    state_scales : ndarray
        A typical magnitude of each state when the stroke is about the stroke
        limit, for nondimensionalising the design problem.
    delay_model : str
        ``"none"`` or the Padé approximation used for :math:`e^{-\\tau s}`.
    """

    a: NDArray[np.float64]
    b: NDArray[np.float64]
    c: NDArray[np.float64]
    d: NDArray[np.float64]
    state_names: tuple[str, ...]
    output_names: tuple[str, ...]
    state_scales: NDArray[np.float64]
    delay_model: str

    def output(self, name: str) -> int:
        """Row of an output by name."""
        try:
            return self.output_names.index(name)
        except ValueError:
            raise InputError(
                "output", f"unknown output {name!r}; expected one of {', '.join(self.output_names)}"
            ) from None

    def state_space(self) -> signal.StateSpace:
        """The model as a :class:`scipy.signal.StateSpace`."""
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
    return signal.tf2ss(numerator, denominator)


def coupled_model(building: Building, shaker: Shaker, *, shaker_floor: int, pade_order: int = 4) -> CoupledModel:
    """Build the coupled shaker-building state space (Eqs. 2, 30-33).

    Parameters
    ----------
    building
        The building.
    shaker
        The shaker (hydraulics, controller, moving mass).
    shaker_floor
        Floor the shaker stands on, 1-based.
    pade_order
        Order of the Padé approximation of the servovalve delay, used only when
        ``shaker.delay > 0``.
    """
    n = building.n_floors
    p = building.floor_index(shaker_floor)
    mass_inv = np.linalg.inv(building.mass)
    ms, area = shaker.moving_mass, shaker.piston_area
    kp, kd, kdp = shaker.proportional_gain, shaker.derivative_gain, shaker.pressure_gain
    p1, p2 = shaker.controller_pole, shaker.pressure_pole
    hydraulic_stiffness = 4.0 * shaker.bulk_modulus * area / shaker.volume  # dF/dt per unit net flow [N/m^3]

    i_x, i_v = slice(0, n), slice(n, 2 * n)
    i_xsa, i_vsa, i_force, i_lead, i_pressure = 2 * n, 2 * n + 1, 2 * n + 2, 2 * n + 3, 2 * n + 4
    n_core = 2 * n + 5
    e_p = np.zeros(n)
    e_p[p] = 1.0

    # Servovalve command V_c = vc_state @ s + vc_input * x_c.
    vc_state = np.zeros(n_core)
    vc_state[i_xsa] = -(kp + kd)  # e = x_c - x_s, x_s = x_sa - x_p
    vc_state[p] = kp + kd
    vc_state[i_lead] = -kd * p1
    vc_state[i_force] = -kdp / area
    vc_state[i_pressure] = kdp * p2
    vc_input = kp + kd

    if shaker.delay > 0:
        delay_a, delay_b, delay_c, delay_d = pade_delay(shaker.delay, pade_order)
        n_delay = delay_a.shape[0]
        delay_model = f"Padé ({pade_order},{pade_order}) approximation of exp(-{shaker.delay:g} s * s)"
    else:
        delay_a = np.zeros((0, 0))
        delay_b = np.zeros((0, 1))
        delay_c = np.zeros((1, 0))
        delay_d = np.ones((1, 1))
        n_delay = 0
        delay_model = "none"
    n_states = n_core + n_delay
    a = np.zeros((n_states, n_states))
    b = np.zeros((n_states, 1))
    # Flow Q = k_q (delay_c w + delay_d V_c).
    flow_state = np.zeros(n_states)
    flow_state[:n_core] = shaker.flow_gain * float(delay_d[0, 0]) * vc_state
    flow_state[n_core:] = shaker.flow_gain * delay_c[0]
    flow_input = shaker.flow_gain * float(delay_d[0, 0]) * vc_input

    a[i_x, i_v] = np.eye(n)
    a[i_v, i_x] = -mass_inv @ building.stiffness
    a[i_v, i_v] = -mass_inv @ building.damping
    a[i_v, i_force] = -mass_inv @ e_p  # the actuator's reaction on its floor
    a[i_xsa, i_vsa] = 1.0
    a[i_vsa, i_force] = 1.0 / ms
    # Eq. 33: dF/dt = 4 beta A / V (Q - A (v_sa - v_p) - k_le F).
    a[i_force] = hydraulic_stiffness * flow_state
    a[i_force, i_vsa] -= hydraulic_stiffness * area
    a[i_force, n + p] += hydraulic_stiffness * area
    a[i_force, i_force] -= hydraulic_stiffness * shaker.leakage
    b[i_force, 0] = hydraulic_stiffness * flow_input
    # Lead states: w1' = -p1 w1 + (x_c - x_s); w2' = -p2 w2 + F/A.
    a[i_lead, i_lead] = -p1
    a[i_lead, i_xsa] = -1.0
    a[i_lead, p] = 1.0
    b[i_lead, 0] = 1.0
    a[i_pressure, i_pressure] = -p2
    a[i_pressure, i_force] = 1.0 / area
    if n_delay:
        a[n_core:, n_core:] = delay_a
        a[n_core:, :n_core] = delay_b @ vc_state[None, :]
        b[n_core:, 0] = delay_b[:, 0] * vc_input

    rows: list[tuple[str, NDArray[np.float64], float]] = []
    for i in range(n):
        rows.append((f"x{i + 1}", _unit(n_states, i), 0.0))
    for i in range(n):
        rows.append((f"v{i + 1}", _unit(n_states, n + i), 0.0))
    for i in range(n):
        rows.append((f"a{i + 1}", a[n + i].copy(), 0.0))
    stroke = _unit(n_states, i_xsa) - _unit(n_states, p)
    stroke_velocity = _unit(n_states, i_vsa) - _unit(n_states, n + p)
    rows += [
        ("x_sa", _unit(n_states, i_xsa), 0.0),
        ("v_sa", _unit(n_states, i_vsa), 0.0),
        ("a_sa", _unit(n_states, i_force) / ms, 0.0),
        ("stroke", stroke, 0.0),
        ("stroke_velocity", stroke_velocity, 0.0),
        ("force", _unit(n_states, i_force), 0.0),
        ("flow", flow_state, flow_input),
    ]
    c = np.array([row for _, row, _ in rows])
    d = np.array([[feedthrough] for _, _, feedthrough in rows])

    stroke_scale = shaker.stroke
    velocity_scale = shaker.flow / area
    scales = np.concatenate(
        [
            np.full(n, stroke_scale),
            np.full(n, velocity_scale),
            [stroke_scale, velocity_scale, shaker.force, stroke_scale / p1, shaker.force / area / p2],
            np.full(n_delay, stroke_scale * (kp + kd)),
        ]
    )
    names = (
        tuple(f"x{i + 1}" for i in range(n))
        + tuple(f"v{i + 1}" for i in range(n))
        + ("x_sa", "v_sa", "force", "lead_state", "pressure_state")
        + tuple(f"delay_{k}" for k in range(n_delay))
    )
    return CoupledModel(a, b, c, d, names, tuple(name for name, _, _ in rows), scales, delay_model)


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
