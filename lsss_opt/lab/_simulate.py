"""The virtual test: the true plant played on a fine grid, recorded as a data
acquisition system would record it."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from ..csi import coupled_model
from ..errors import InputError
from ..recording import Recording
from ..shaker import Shaker
from ._checks import _check_capacities, _check_size, _duration, _noise_floor, _positive, _warm_up
from ._models import LabModel, lab_model, run_model
from ._plant import Plant
from ._signals import Ambient, Command, Excitation, ShakerRandom, ShakerSweep, band_limited_noise, ramps, sweep
from ._yielding import play_yielding

#: Recorded channel -> (SI unit, kind).
_CHANNEL_UNITS = {"stroke": "m", "force": "N", "flow": "m^3/s", "command": "m"}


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
    A plant with ``[building.hysteresis]`` plays shaker tests through the nonlinear coupled
    model instead (:mod:`._yielding`).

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
        shaker's capacities, or a drift ratio or floor acceleration the plant's limits (False: record anyway,
        each overload warned as an :class:`OverloadWarning`).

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
    building_check = with_shaker and not ambient and plant.limits.any
    model, n_recorded = lab_model(plant, with_shaker, record_command, building_check)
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
    if plant.hysteresis is None:
        outputs = run_model(model, inputs, fine_step)
    else:
        outputs = play_yielding(plant, model, inputs, fine_step, ambient=ambient)
    if shaker is not None:
        building = plant.limits if building_check else None
        _check_capacities(outputs[n_warm:], time[n_warm:], model.output_names, shaker, building, allow=not check_limits)
    recorded = outputs[n_warm::factor][:n_record, :n_recorded]
    return Recording(
        time_step=record_step,
        channels=names,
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


def _fine_limit(model: LabModel, excitation: Excitation, record_step: float) -> float:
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
    model: LabModel,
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
