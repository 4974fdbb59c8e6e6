"""The virtual test: the true plant played on a fine grid, recorded as a data
acquisition system would record it."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import scipy.linalg
import scipy.signal as signal
from numpy.typing import NDArray

from ..csi import coupled_model
from ..discretize import structural_state_space
from ..errors import InputError
from ..recording import Recording
from ..shaker import Shaker
from ._checks import _check_capacities, _check_size, _duration, _noise_floor, _positive, _warm_up
from ._plant import Plant
from ._signals import Ambient, Command, Excitation, ShakerRandom, ShakerSweep, band_limited_noise, ramps, sweep

#: Recorded channel -> (SI unit, kind).
_CHANNEL_UNITS = {"stroke": "m", "force": "N", "flow": "m^3/s", "command": "m"}


@dataclass(frozen=True)
class _LabModel:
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


def _building_model(plant: Plant) -> _LabModel:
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
    return _LabModel(a, b, c, d, inputs, tuple(f"a{i + 1}" for i in range(n)))


def _coupled_lab_model(plant: Plant, *, record_command: bool, floor_displacements: bool = False) -> _LabModel:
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
        return _LabModel(a, b, c, d, inputs, tuple(names))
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
    return _LabModel(a, b, c, d, inputs, tuple(names), shaker.delay, flow_c, flow_d)


def _lab_model(plant: Plant, with_shaker: bool, record_command: bool, building_check: bool) -> tuple[_LabModel, int]:
    """The test's model and how many of its outputs are recorded (the floors' displacements for the
    overload stop's drift ratios come after them, not recorded)."""
    if not with_shaker:
        model = _building_model(plant)
        return model, len(model.output_names)
    drifts = building_check and plant.limits.story_drift_ratio is not None
    model = _coupled_lab_model(plant, record_command=record_command, floor_displacements=drifts)
    return model, len(model.output_names) - (plant.building.n_floors if drifts else 0)


def _run(model: _LabModel, inputs: NDArray[np.float64], time_step: float) -> NDArray[np.float64]:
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


def _with_delay_register(model: _LabModel, time_step: float) -> tuple[NDArray[np.float64], ...]:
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


def _fine_factor(record_step: float, limit: float, command_step: float | None) -> int:
    factor = max(1, math.ceil(record_step / limit - 1e-9))
    if command_step is None:
        return factor
    # Prefer a grid through every command sample, so the interpolated command is played exactly.
    for candidate in range(factor, 8 * factor + 1):
        ratio = command_step / (record_step / candidate)
        if abs(ratio - round(ratio)) < 1e-6 and round(ratio) >= 1:
            return candidate
    return factor


def _describe(excitation: Excitation) -> str:
    if isinstance(excitation, Ambient):
        parts = []
        if excitation.ground_rms:
            parts.append(f"ground noise {excitation.ground_rms:g} m/s^2 RMS")
        if excitation.force_rms:
            parts.append(f"floor forces {excitation.force_rms:g} N RMS")
        band = f"{excitation.band[0]:g}-{excitation.band[1]:g} Hz"
        return f"ambient ({', '.join(parts)}, {band}{', shaker mounted' if excitation.with_shaker else ''})"
    if isinstance(excitation, ShakerRandom):
        return f"random command {excitation.level:g} m RMS, {excitation.band[0]:g}-{excitation.band[1]:g} Hz"
    if isinstance(excitation, ShakerSweep):
        return f"log sweep {excitation.level:g} m, {excitation.band[0]:g}-{excitation.band[1]:g} Hz"
    return f"command {excitation.source or f'({excitation.samples.size} samples)'}"


def simulate_test(
    plant: Plant,
    excitation: Excitation,
    *,
    duration: float | None = None,
    rate: float = 200.0,
    noise: float = 0.0,
    noise_floor: Mapping[str, float] | None = None,
    start_delay: float = 0.0,
    seed: int | None = None,
    record_command: bool = False,
    check_limits: bool = True,
) -> Recording:
    """Run a virtual test on the true plant and return what the recorder records.

    The plant is the continuous coupled shaker-building model
    (:func:`lsss_opt.csi.coupled_model`, the paper's Eqs. 2, 30-33), or the
    building alone for an ambient test without the shaker, driven in relative
    coordinates by

    .. math::

        M \\ddot x + C \\dot x + K x = -F e_p - M 1 \\ddot x_g + f, \\qquad
        m_s (\\ddot x_{sa} + \\ddot x_g) = F,

    and played on a fine grid by the exact solution for inputs linear between
    its points (the command interpolated as the controller plays it): what
    :func:`scipy.signal.lsim` with ``interp=True`` computes, run mode by mode
    with :func:`scipy.signal.lfilter` for speed (the tests check it against
    lsim). The fine grid divides the recorder's step so that it resolves the
    excitation's band twentyfold and the command's samples fourfold. A
    servovalve delay :math:`Q(t) = k_q V_c(t - \\tau)` is simulated as a true
    delay of the valve signal on that grid, not by a Padé approximation
    as the design models do. Nothing here shares code with the QP's discrete models.

    Parameters
    ----------
    plant
        The truth (:func:`load_plant`).
    excitation
        :class:`Ambient`, :class:`ShakerRandom`, :class:`ShakerSweep` or
        :class:`Command`.
    duration
        Length of the recording [s]; required except for a :class:`Command`
        (default: start delay + the command + 2 s).
    rate
        The recorder's sampling rate [Hz]; it samples the plant's signals at
        its instants (no anti-alias filter: keep bands below its Nyquist).
    noise
        Sensor noise: Gaussian, white, RMS this fraction of each channel's
        noise-free RMS over the recording [-].
    noise_floor
        Sensor noise floor RMS by channel kind (``"acceleration"`` [m/s^2],
        ``"displacement"`` [m], ``"force"`` [N], ``"flow"`` [m^3/s]) or by
        channel name; added in quadrature to ``noise``.
    start_delay
        The recorder starts this long before the excitation [s] (its clock
        starts at 0; the excitation starts at ``start_delay``). Shaker tests only.
    seed
        Seed of the excitation and the sensor noise.
    record_command
        Also record the controller's command ``command`` [m] (shaker tests).
    check_limits
        Raise :class:`CapacityExceeded` when the stroke, force or flow on the fine grid exceed the
        shaker's capacities, or a drift ratio or floor acceleration the plant's limits (False: record anyway).

    Returns
    -------
    Recording
        ``a1..an`` absolute floor accelerations [m/s^2], and with the shaker
        ``stroke`` [m], ``force`` (:math:`F = m_s \\ddot x_{sa}`, absolute; the shaker's
        floor receives :math:`-F`) [N],
        ``flow`` [m^3/s] (and ``command`` [m]); start time 0.
    """
    rate, noise, start_delay, shaker = _check_request(plant, excitation, rate, noise, start_delay, seed, record_command)
    ambient = isinstance(excitation, Ambient)
    with_shaker = shaker is not None
    duration = _duration(excitation, duration, start_delay)
    floors = plant.building.n_floors
    if with_shaker:
        _check_stable(plant)
    building_check = with_shaker and check_limits and not ambient and plant.limits.any
    model, n_recorded = _lab_model(plant, with_shaker, record_command, building_check)
    names = model.output_names[:n_recorded]  # (the floors' displacements after them only for the check)
    channel_units = [("m/s^2" if name.startswith("a") else _CHANNEL_UNITS[name]) for name in names]
    floor_noise = _noise_floor(noise_floor, names, channel_units)

    record_step = 1.0 / rate
    limit = _fine_limit(model, excitation, record_step)
    factor = _fine_factor(record_step, limit, excitation.time_step if isinstance(excitation, Command) else None)
    fine_step = record_step / factor
    n_record = round(duration * rate)
    warm_up = _warm_up(plant) if ambient else 0.0
    n_warm = math.ceil(warm_up / record_step - 1e-9) * factor
    n_fine = n_warm + (n_record - 1) * factor + 1
    _check_size(n_fine, len(model.input_names) + len(model.output_names) + model.a.shape[0], duration, rate)
    time = (np.arange(n_fine) - n_warm) * fine_step  # the recorder's clock
    rng = np.random.default_rng(seed)
    inputs = _inputs(excitation, model, time, fine_step, start_delay, duration, floors, rng)
    outputs = _run(model, inputs, fine_step)
    if shaker is not None and check_limits:
        building = plant.limits if building_check else None
        _check_capacities(outputs[n_warm:], time[n_warm:], model.output_names, shaker, building)
    recorded = outputs[n_warm::factor][:n_record, :n_recorded]
    return Recording(
        time_step=record_step,
        names=names,
        units=tuple(channel_units),
        data=_with_sensor_noise(recorded, noise, floor_noise, rng),
        start_time=0.0,
        source=f"virtual lab: {_describe(excitation)} on {plant.source or 'a plant'}",
    )


def _with_sensor_noise(
    recorded: NDArray[np.float64], noise: float, floor_noise: NDArray[np.float64], rng: np.random.Generator
) -> NDArray[np.float64]:
    """The recorded channels [SI] with the sensors' white Gaussian noise: RMS ``noise`` times each
    channel's noise-free RMS [-], in quadrature with its noise floor ``floor_noise`` [SI]."""
    recorded = recorded.copy()
    rms = np.sqrt(np.mean(recorded**2, axis=0))
    spread = np.sqrt((noise * rms) ** 2 + floor_noise**2)
    recorded += rng.standard_normal(recorded.shape) * spread
    return recorded


def _check_request(
    plant: Plant,
    excitation: Excitation,
    rate: float,
    noise: float,
    start_delay: float,
    seed: int | None,
    record_command: bool,
) -> tuple[float, float, float, Shaker | None]:
    """The plant and excitation's types, the band against the rate's Nyquist frequency, the loaded floors,
    a start delay only for shaker tests and a recorded command only with a shaker; the rate [Hz], noise [-]
    and start delay [s] as floats, and the shaker the test drives or has mounted (None for an ambient
    test of the building alone)."""
    if not isinstance(plant, Plant):
        raise InputError("plant", f"got {type(plant).__name__}; expected a Plant (see load_plant)")
    if not isinstance(excitation, (Ambient, ShakerRandom, ShakerSweep, Command)):
        raise InputError(
            "excitation", f"got {type(excitation).__name__}; expected Ambient, ShakerRandom, ShakerSweep or Command"
        )
    rate = _positive(rate, "rate", "Hz")
    noise = _positive(noise, "noise", "-", zero=True)
    start_delay = _positive(start_delay, "start_delay", "s", zero=True)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
        raise InputError("seed", f"got {seed!r}; expected a whole number >= 0")
    nyquist = rate / 2
    if not isinstance(excitation, Command) and excitation.band[1] >= nyquist:
        raise InputError(
            "band",
            f"top {excitation.band[1]:g} Hz reaches the recorder's Nyquist frequency {nyquist:g} Hz;"
            " expected a lower band or a higher rate",
        )
    if isinstance(excitation, Ambient) and excitation.force_floors is not None:
        for floor in excitation.force_floors:
            plant.building.floor_index(floor, field_name="ambient.force_floors")
    ambient = isinstance(excitation, Ambient)
    shaker = None
    if not ambient or excitation.with_shaker:
        shaker = plant.require_shaker("a shaker test" if not ambient else "an ambient test with the shaker mounted")
    if ambient and start_delay:
        raise InputError("start_delay", "ambient excitation is always present; a start delay is for shaker tests")
    if record_command and shaker is None:
        raise InputError("record_command", "an ambient test without the shaker has no command to record")
    return rate, noise, start_delay, shaker


def _fine_limit(model: _LabModel, excitation: Excitation, record_step: float) -> float:
    """Largest fine-grid step [s]: the recorder's step divided so that the excitation's band, the
    command's samples and the valve delay are all resolved."""
    limit = record_step / 2
    if isinstance(excitation, Command):
        limit = min(limit, excitation.time_step / 4)
    else:
        limit = min(limit, 1.0 / (20.0 * excitation.band[1]))
    if model.delay:
        # The delayed valve flow is interpolated linearly between fine points: resolve the
        # loop's fastest dynamics (the undelayed closed loop's largest |eigenvalue|) tenfold.
        fastest = float(np.max(np.abs(np.linalg.eigvals(model.a + np.outer(model.b[:, -1], model.flow_c)))))
        limit = min(limit, model.delay / 4, 0.1 / fastest)
    return limit


def _inputs(
    excitation: Excitation,
    model: _LabModel,
    time: NDArray[np.float64],
    fine_step: float,
    start_delay: float,
    duration: float,
    floors: int,
    rng: np.random.Generator,
) -> NDArray[np.float64]:
    """The plant's inputs on the fine grid (the recorder's clock ``time`` [s]): the command, or the
    ambient ground acceleration [m/s^2] and floor forces [N]."""
    n_fine = time.size
    inputs = np.zeros((n_fine, len(model.input_names)))
    if isinstance(excitation, Ambient):
        if excitation.ground_rms:
            inputs[:, 1] = band_limited_noise(n_fine, fine_step, excitation.band, excitation.ground_rms, rng)
        if excitation.force_rms:
            for floor in excitation.force_floors or range(1, floors + 1):
                inputs[:, 1 + floor] = band_limited_noise(n_fine, fine_step, excitation.band, excitation.force_rms, rng)
    else:
        local = time - start_delay
        if isinstance(excitation, Command):
            sample_times = np.arange(excitation.samples.size) * excitation.time_step
            command = np.interp(local, sample_times, excitation.samples, left=0.0)  # then held, as a controller does
        else:
            length = duration - start_delay
            active = (local >= 0) & (local <= length)
            command = np.zeros(n_fine)
            if isinstance(excitation, ShakerRandom):
                values = band_limited_noise(int(active.sum()), fine_step, excitation.band, excitation.level, rng)
            else:
                values = excitation.level * sweep(local[active], length, excitation.band)
            command[active] = values * ramps(local[active], length, excitation.ramp)
        inputs[:, 0] = command
    return inputs


def _check_stable(plant: Plant) -> None:
    # A closed loop the controller cannot hold would grow without bound; with a delay,
    # a high-order Padé model tells (it is only a check here, never the simulation).
    shaker = plant.shaker
    model = coupled_model(plant.building, shaker, shaker_floor=plant.shaker_floor, pade_order=8)
    growth = float(np.max(np.linalg.eigvals(model.a).real))
    if growth > 0:
        raise InputError(
            "plant.shaker",
            f"the shaker's control loop on this building is unstable (a mode grows at {growth:.3g} 1/s"
            f"{f' with its {shaker.delay:g} s valve delay' if shaker.delay else ''}); expected a stable plant",
        )
