"""The virtual test lab (issue 9, item 2), checked against closed forms and
an independent lsim of the coupled model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.signal as signal

from lsss_opt import Building, InputError, Shaker
from lsss_opt.csi import coupled_model, h_building, h_csi
from lsss_opt.design import COMMAND_COLUMNS
from lsss_opt.lab import (
    Ambient,
    CapacityExceeded,
    Command,
    Plant,
    ShakerRandom,
    ShakerSweep,
    load_plant,
    simulate_test,
)
from lsss_opt.recording import read_recording

SHAKER = Shaker.preset("nees-ucla")


def _one_story(frequency: float = 3.0, mass: float = 30e3, damping: float = 0.05) -> Building:
    return Building.from_shear([mass], [mass * (2 * np.pi * frequency) ** 2], damping)


def _sine_fit(time: np.ndarray, values: np.ndarray, frequency: float) -> complex:
    basis = np.column_stack([np.cos(2 * np.pi * frequency * time), np.sin(2 * np.pi * frequency * time)])
    cos, sin = np.linalg.lstsq(basis, values, rcond=None)[0]
    return complex(cos, -sin)  # phasor: values = Re(p e^{i w t})


@pytest.mark.parametrize(("frequency", "delay"), [(1.7, 0.0), (4.0, 0.0), (9.5, 0.0), (4.0, 0.002), (9.5, 0.0015)])
def test_sine_command_steady_state_matches_the_coupled_transfer_function(frequency: float, delay: float) -> None:
    building = _one_story(3.0)
    plant = Plant(building, SHAKER.with_values(delay=delay))
    step, amplitude, length = 0.002, 0.002, 24.0
    time = np.arange(round(length / step) + 1) * step
    recording = simulate_test(plant, Command(amplitude * np.sin(2 * np.pi * frequency * time), step), rate=500)
    window = (recording.time > 14.0) & (recording.time < length - 0.5)
    t = recording.time[window]
    # The controller plays the samples linearly interpolated: the sine's own component is scaled by sinc^2(f dt).
    played = amplitude * np.sinc(frequency * step) ** 2 * -1j  # sin(wt) = Re(-i e^{iwt})
    csi = h_csi(building, plant.shaker, shaker_floor=1, frequencies=[frequency])[0]  # exact delay e^{-tau s}
    hb = h_building(building, plant.shaker, shaker_floor=1, frequencies=[frequency])[0]
    omega = 2 * np.pi * frequency
    expected = {
        "force": SHAKER.moving_mass * -(omega**2) * csi * played,  # F = m_s x_sa''
        "stroke": (1 - hb) * csi * played,  # x_s = x_sa - x_p, x_p = H_B x_sa
    }
    for name, phasor in expected.items():
        measured = _sine_fit(t, recording.channel(name)[window], frequency)
        assert abs(measured - phasor) < 2e-3 * abs(phasor), name


def test_lab_equals_an_independent_lsim_of_the_coupled_model() -> None:
    rng = np.random.default_rng(11)
    masses = rng.uniform(20e3, 60e3, 4)
    building = Building.from_shear(masses, rng.uniform(40e6, 90e6, 4), [0.02, 0.03, 0.04, 0.05])
    plant = Plant(building, SHAKER, shaker_floor=3)
    step = 0.01
    samples = np.convolve(rng.standard_normal(600), np.ones(25) / 25, mode="same") * 2e-3
    samples[:30] = samples[-30:] = 0.0
    recording = simulate_test(plant, Command(samples, step), rate=100, duration=8.0)
    model = coupled_model(building, SHAKER, shaker_floor=3)
    fine = np.arange(8.0 / 0.0025) * 0.0025
    command = np.interp(fine, np.arange(samples.size) * step, samples)
    _, outputs, _ = signal.lsim(model.state_space(), command, fine, interp=True)
    at_record = outputs[::4][: recording.n_samples]
    for name in ("a1", "a3", "a4", "stroke", "force", "flow"):
        reference = at_record[:, model.output(name)]
        assert np.max(np.abs(recording.channel(name) - reference)) < 1e-6 * np.max(np.abs(reference)), name


def test_ambient_spectrum_peaks_at_the_plants_natural_frequencies() -> None:
    rng = np.random.default_rng(5)
    building = Building.from_shear(rng.uniform(25e3, 45e3, 3), rng.uniform(30e6, 60e6, 3), 0.02)
    plant = Plant(building)
    recording = simulate_test(plant, Ambient(ground_rms=0.02, band=(0.2, 40.0)), duration=300.0, rate=100, seed=2)
    assert recording.channels == ("a1", "a2", "a3")
    frequencies, psd = signal.welch(recording.channel("a3"), fs=recording.rate, nperseg=4096)
    resolution = frequencies[1]
    for natural in building.modal_properties().frequencies:
        near = (frequencies > 0.85 * natural) & (frequencies < 1.15 * natural)
        peak = frequencies[near][np.argmax(psd[near])]
        assert abs(peak - natural) <= max(1.5 * resolution, 0.01 * natural)
        assert np.max(psd[near]) > 10 * np.min(psd[near])  # a resonance, not noise


def test_ambient_rms_as_stated_and_absolute_accelerations() -> None:
    # A very stiff one-story building moves with the ground: its absolute acceleration is the ground's.
    building = _one_story(200.0, damping=0.05)
    recording = simulate_test(Plant(building), Ambient(ground_rms=0.03, band=(0.5, 5.0)), duration=60.0, seed=1)
    assert np.sqrt(np.mean(recording.channel("a1") ** 2)) == pytest.approx(0.03, rel=0.01)
    forces = simulate_test(Plant(building), Ambient(force_rms=500.0, band=(0.5, 5.0)), duration=60.0, seed=1)
    # Quasi-static: a = f / m at frequencies far below resonance... no: k x = f, a = x'' is tiny; check it is.
    assert np.sqrt(np.mean(forces.channel("a1") ** 2)) < 1e-3 * 500.0 / 30e3


@pytest.mark.parametrize("excitation", ["random", "ambient"])
def test_force_is_moving_mass_times_its_absolute_acceleration(excitation: str) -> None:
    building = Building.from_shear([30e3, 25e3], [50e6, 40e6], 0.03)
    plant = Plant(building, SHAKER)
    if excitation == "random":
        signal_ = ShakerRandom(level=5e-4, band=(0.5, 8.0))
    else:
        signal_ = Ambient(ground_rms=0.05, band=(0.5, 8.0), with_shaker=True)
    recording = simulate_test(plant, signal_, duration=20.0, rate=2000, seed=4)
    step = recording.time_step
    stroke = recording.channel("stroke")
    stroke_acceleration = (stroke[2:] - 2 * stroke[1:-1] + stroke[:-2]) / step**2
    # x_sa(abs) = stroke + x_p(abs): F = m_s (stroke'' + a_p(abs)).
    newton = SHAKER.moving_mass * (stroke_acceleration + recording.channel("a2")[1:-1])
    force = recording.channel("force")[1:-1]
    assert np.sqrt(np.mean((newton - force) ** 2)) < 0.01 * np.sqrt(np.mean(force**2))


def test_start_delay_is_a_shift_found_by_cross_correlation() -> None:
    plant = Plant(Building.from_shear([30e3, 30e3], [45e6, 45e6], 0.03), SHAKER)
    sweep = ShakerSweep(level=1e-3, band=(0.5, 8.0))
    reference = simulate_test(plant, sweep, duration=20.0, rate=100, seed=1)
    delay = 1.37
    delayed = simulate_test(plant, sweep, duration=20.0 + delay, rate=100, start_delay=delay, seed=1)
    shift = round(delay * 100)
    for name in ("a1", "stroke", "force"):
        assert np.allclose(delayed.channel(name)[shift:], reference.channel(name), atol=1e-9, rtol=1e-6)
        assert np.max(np.abs(delayed.channel(name)[:shift])) == 0.0
    correlation = signal.correlate(delayed.channel("a2"), reference.channel("a2"), mode="full")
    lags = signal.correlation_lags(delayed.n_samples, reference.n_samples, mode="full")
    assert lags[np.argmax(correlation)] == shift


def test_valve_delay_simulated_exactly_close_to_a_high_order_pade_model() -> None:
    building = Building.from_shear([40e3, 30e3], [60e6, 50e6], 0.03)
    shaker = SHAKER.with_values(delay=0.0018)
    plant = Plant(building, shaker)
    rng = np.random.default_rng(3)
    step = 0.005
    samples = np.convolve(rng.standard_normal(1200), np.ones(20) / 20, mode="same") * 2e-3
    samples[:40] = samples[-40:] = 0
    recording = simulate_test(plant, Command(samples, step), rate=200, duration=6.0)
    model = coupled_model(building, shaker, shaker_floor=2, pade_order=10)
    fine = np.arange(6.0 / 0.00025) * 0.00025
    command = np.interp(fine, np.arange(samples.size) * step, samples)
    _, outputs, _ = signal.lsim(model.state_space(), command, fine, interp=True)
    at_record = outputs[::20][: recording.n_samples]
    undelayed = simulate_test(Plant(building, SHAKER), Command(samples, step), rate=200, duration=6.0)
    for name in ("stroke", "force", "flow"):
        pade = at_record[:, model.output(name)]
        error = np.max(np.abs(recording.channel(name) - pade))
        effect = np.max(np.abs(undelayed.channel(name) - pade))  # what the delay changes
        assert error < 0.02 * np.max(np.abs(pade)), name
        assert error < 0.1 * effect, name


def test_sensor_noise_as_stated() -> None:
    plant = Plant(Building.from_shear([30e3, 30e3], [45e6, 45e6], 0.03), SHAKER)
    sweep = ShakerSweep(level=1e-3, band=(0.5, 8.0))
    clean = simulate_test(plant, sweep, duration=60.0, rate=200, seed=9)
    noisy = simulate_test(plant, sweep, duration=60.0, rate=200, seed=9, noise=0.05)
    floor = simulate_test(plant, sweep, duration=60.0, rate=200, seed=9, noise_floor={"acceleration": 2e-3})
    for name in clean.channels:
        signal_rms = np.sqrt(np.mean(clean.channel(name) ** 2))
        residual = noisy.channel(name) - clean.channel(name)
        assert np.sqrt(np.mean(residual**2)) == pytest.approx(0.05 * signal_rms, rel=0.03)
        assert abs(np.corrcoef(residual[1:], residual[:-1])[0, 1]) < 0.03  # white
        extra = floor.channel(name) - clean.channel(name)
        expected = 2e-3 if name.startswith("a") else 0.0
        assert np.sqrt(np.mean(extra**2)) == pytest.approx(expected, rel=0.03, abs=1e-15)


def test_recorder_rate_and_random_level() -> None:
    plant = Plant(_one_story(4.0), SHAKER)
    recording = simulate_test(
        plant, ShakerRandom(level=3e-4, band=(1.0, 6.0), ramp=0.5), duration=40.0, rate=256, record_command=True, seed=2
    )
    assert recording.rate == 256 and recording.n_samples == 40 * 256
    command = recording.channel("command")
    middle = (recording.time > 1.0) & (recording.time < 39.0)
    assert np.sqrt(np.mean(command[middle] ** 2)) == pytest.approx(3e-4, rel=0.03)
    frequencies, psd = signal.welch(command, fs=256, nperseg=1024)
    assert np.sum(psd[(frequencies > 0.5) & (frequencies < 6.5)]) > 0.99 * np.sum(psd)  # Welch leaks 2 bins


def test_command_csv_is_played(tmp_path: Path) -> None:
    step = 0.01
    time = np.arange(501) * step
    xc = 1e-3 * np.sin(2 * np.pi * 2.0 * time) * np.sin(np.pi * time / 5.0)
    table = np.column_stack([time, xc] + [np.zeros_like(time)] * (len(COMMAND_COLUMNS) - 2))
    path = tmp_path / "command.csv"
    np.savetxt(path, table, delimiter=",", header=",".join(COMMAND_COLUMNS), comments="", fmt="%.12g")
    command = Command.from_csv(path)
    assert command.time_step == pytest.approx(step) and np.allclose(command.samples, xc)
    recording = simulate_test(Plant(_one_story(), SHAKER), command, rate=100, record_command=True)
    assert recording.duration == pytest.approx(5.0 + 2.0, abs=1e-9)  # the command, then 2 s
    assert np.allclose(recording.channel("command")[:501], xc, atol=1e-12)


def test_bad_input(tmp_path: Path) -> None:
    bare = Plant(_one_story())
    with pytest.raises(InputError, match="plant.*no \\[shaker\\] table"):
        simulate_test(bare, ShakerSweep(1e-3), duration=20)
    with pytest.raises(InputError, match="Nyquist"):
        simulate_test(bare, Ambient(ground_rms=0.01, band=(0.5, 60)), duration=20, rate=100)
    plant = Plant(_one_story(), SHAKER)
    with pytest.raises(InputError, match="start_delay"):
        simulate_test(plant, Ambient(ground_rms=0.01), duration=20, start_delay=1.0)
    with pytest.raises(InputError, match="duration.*missing"):
        simulate_test(plant, ShakerSweep(1e-3))
    with pytest.raises(InputError, match="duration.*5 periods"):
        simulate_test(plant, ShakerSweep(1e-3, band=(0.5, 10)), duration=4)
    with pytest.raises(InputError, match="unstable"):
        simulate_test(Plant(_one_story(), SHAKER.with_values(delay=0.008)), ShakerSweep(1e-3), duration=20)
    with pytest.raises(InputError, match="noise_floor\\['pressure'\\]"):
        simulate_test(plant, ShakerSweep(1e-3), duration=20, noise_floor={"pressure": 1.0})
    with pytest.raises(InputError, match="ambient.*both zero"):
        Ambient()
    with pytest.raises(InputError, match="random.band"):
        ShakerRandom(1e-3, band=(0.0, 10))
    with pytest.raises(InputError, match="ambient.force_floors"):
        simulate_test(plant, Ambient(force_rms=1.0, force_floors=(2,)), duration=20)
    with pytest.raises(CapacityExceeded, match="force"):
        simulate_test(plant, ShakerRandom(5e-3, band=(0.5, 25)), duration=20, seed=1)


def test_load_plant_without_design_tables(tmp_path: Path) -> None:
    path = tmp_path / "plant.toml"
    path.write_text(
        '[building]\nmodel = "shear"\nstory_masses = [30, 20]\nmass_unit = "t"\n'
        'story_stiffnesses = [40, 30]\nstiffness_unit = "MN/m"\ndamping = 0.02\n'
        '[shaker]\npreset = "nees-ucla"\nfloor = 1\n'
    )
    plant = load_plant(path)
    assert plant.shaker_floor == 1 and plant.building.n_floors == 2
    assert plant.building.mass[1, 1] == pytest.approx(20e3)
    (tmp_path / "ambient.toml").write_text(path.read_text().split("[shaker]")[0])
    assert load_plant(tmp_path / "ambient.toml").shaker is None


def test_cli_simulate(tmp_path: Path) -> None:
    from lsss_opt.cli import main

    plant = tmp_path / "plant.toml"
    plant.write_text(
        '[building]\nmodel = "shear"\nstory_masses = [30, 20]\nmass_unit = "t"\n'
        'story_stiffnesses = [40, 30]\nstiffness_unit = "MN/m"\ndamping = 0.02\n[shaker]\npreset = "nees-ucla"\n'
    )
    out = tmp_path / "forced.rsp"
    code = main(
        [
            "simulate", str(plant), "--random", "0.1 mm", "--band", "0.5 Hz,20 Hz", "--duration", "30",
            "--rate", "256", "--noise", "0.02", "--seed", "4", "--out", str(out),
        ]
    )  # fmt: skip
    assert code == 0
    recording = read_recording(out)
    assert recording.channels == ("a1", "a2", "stroke", "force", "flow") and recording.rate == pytest.approx(256)
    ambient = tmp_path / "ambient.csv"
    code = main(
        ["simulate", str(plant), "--ambient", "--ground-rms", "0.001 g", "--duration", "20", "--out", str(ambient)]
    )
    assert code == 0 and read_recording(ambient).channels == ("a1", "a2")
    for bad in (
        ["--ambient", "--duration", "10"],
        ["--random", "0.1 g", "--duration", "10"],
        ["--random", "0.1 mm"],
        ["--sweep", "1 mm", "--duration", "10", "--ground-rms", "0.01"],
        ["--ambient", "--ground-rms", "0.01", "--duration", "10", "--band", "1 Hz,150 Hz"],
    ):
        assert main(["simulate", str(plant), *bad, "--out", str(tmp_path / "bad.csv")]) == 2
    assert not (tmp_path / "bad.csv").exists()
    assert main(["simulate", str(plant), "--random", "5 mm", "--duration", "20", "--out", str(tmp_path / "x.mat")]) == 3
    assert not (tmp_path / "x.mat").exists()


def test_forced_test_frf_matches_the_buildings_accelerance() -> None:
    # What identification relies on: the building feels -force at the shaker floor, so a_i / force = w^2 R_ip.
    building = Building.from_matrices(
        np.diag([35e3, 30e3, 25e3]),
        np.array([[110e6, -50e6, 5e6], [-50e6, 90e6, -40e6], [5e6, -40e6, 38e6]]),  # a frame, not a shear building
        damping_ratios=[0.02, 0.03, 0.025],
    )
    plant = Plant(building, SHAKER, shaker_floor=2)
    recording = simulate_test(plant, ShakerRandom(2e-4, band=(0.5, 30.0)), duration=240.0, rate=200, seed=6)
    force = recording.channel("force")
    frequencies, cross = signal.csd(force, recording.data[:, :3].T, fs=200, nperseg=8192)
    _, auto = signal.welch(force, fs=200, nperseg=8192)
    measured = cross.T / auto[:, None]  # H1, (n_freq, floors)
    band = (frequencies > 1.0) & (frequencies < 25.0)
    accelerance = (2 * np.pi * frequencies[band, None]) ** 2 * building.receptance(frequencies[band])[:, :, 1]
    error = np.abs(measured[band] - accelerance) / np.abs(accelerance)
    assert np.median(error) < 0.02
    for natural in building.modal_properties().frequencies:
        nearest = np.argmin(np.abs(frequencies[band] - natural))
        # Welch's H1 leaks at a peak: mode 1 decays over 1/(zeta w) = 2.4 s against 41 s segments.
        assert np.all(error[nearest] < 0.15)


def test_plant_from_problem(paper_problem) -> None:
    plant = Plant.from_problem(paper_problem)
    assert plant.shaker_floor == 3 and plant.shaker == paper_problem.shaker
    assert np.array_equal(plant.building.mass, paper_problem.building.mass)


def test_cli_simulate_quiet_overload_and_new_folder(tmp_path: Path, capsys) -> None:
    """Issue 24: --quiet prints nothing; --allow-overload records the overload and says so on stderr (the force
    the test reaches, over the capacity: the same sentence the refusal gives); a missing folder of --out is
    made, as design and iterate make theirs."""
    from lsss_opt.cli import main

    plant = tmp_path / "plant.toml"
    plant.write_text(
        '[building]\nmodel = "shear"\nstory_masses = [30, 20]\nmass_unit = "t"\n'
        'story_stiffnesses = [40, 30]\nstiffness_unit = "MN/m"\ndamping = 0.02\n[shaker]\npreset = "nees-ucla"\n'
    )
    quiet = tmp_path / "new" / "deeper" / "quiet.csv"
    argv = ["simulate", str(plant), "--random", "0.1 mm", "--duration", "12", "--seed", "2"]
    assert main([*argv, "--out", str(quiet), "--quiet"]) == 0
    assert capsys.readouterr().out == "" and read_recording(quiet).n_samples == 2400
    over = tmp_path / "over.csv"
    overload = ["simulate", str(plant), "--random", "5 mm", "--duration", "20", "--seed", "1", "--out", str(over)]
    assert main([*overload, "--quiet"]) == 3
    refused = capsys.readouterr().err
    assert main([*overload, "--quiet", "--allow-overload"]) == 0
    warned = capsys.readouterr().err.strip().splitlines()
    assert warned and all(line.startswith("lsss-opt: warning: the test takes the shaker's") for line in warned)
    force = next(line for line in warned if "force" in line)
    peak = float(force.split("force to ")[1].split()[0])
    assert peak > SHAKER.force and f"force to {peak:.4g}" in refused
    assert np.max(np.abs(read_recording(over).channel("force"))) == pytest.approx(peak, rel=0.05)
