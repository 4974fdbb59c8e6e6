"""The paper's building identified from its own virtual-lab forced test, then designed on (issue 9).

The lab (lsss_opt.lab) plays the true coupled shaker-building plant; the
identified model goes into a problem through ``[building] from``; the command
designed on it is played on the true plant and its NRMS compared with a
design made on the true model.

The drive is band-limited random with a flat *force* spectrum (the moving
mass's acceleration white in 1.5-22 Hz, integrated twice), given to the lab as
a command. The lab's own ``ShakerRandom`` is flat in displacement, so its force
grows as omega^2 and starves the first mode (2.85 Hz): with it, 3 % sensor
noise on the force left the first mode's damping 4-7 % and its modal mass
1-3 % off, and the design's NRMS on the truth 0.011-0.016 away in 2 of 3 records.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lsss_opt import load_problem
from lsss_opt.design import design_command, verify_command
from lsss_opt.identify import building_toml, identify, mac_matrix
from lsss_opt.lab import Command, load_plant, simulate_test
from lsss_opt.metrics import normalized_rms_error

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _force_flat_drive(duration: float, seed: int, *, time_step: float = 0.005, rms: float = 2e-3) -> Command:
    """Displacement command [m] whose second derivative is white in 1.5-22 Hz, ramped in and out over 2 s."""
    from scipy import signal

    n = int(duration / time_step)
    sos = signal.butter(4, (1.5, 22.0), btype="bandpass", fs=1.0 / time_step, output="sos")
    acceleration = np.fft.rfft(signal.sosfiltfilt(sos, np.random.default_rng(seed).normal(size=n)))
    omega = 2.0 * np.pi * np.fft.rfftfreq(n, time_step)
    omega[0] = np.inf
    displacement = np.fft.irfft(-acceleration / omega**2, n=n)
    ramp = np.clip(np.minimum(np.arange(n), n - 1 - np.arange(n)) * time_step / 2.0, 0.0, 1.0)
    displacement *= ramp
    return Command(displacement * rms / displacement.std(), time_step)


def _on_identified(tmp_path: Path, building_toml: Path) -> Path:
    text = (PROBLEMS / "yu2005_elcentro.toml").read_text()
    start, end = text.index("[building]"), text.index("[ground_motion]")
    text = text[:start] + f'[building]\nfrom = "{building_toml.relative_to(tmp_path)}"\n\n' + text[end:]
    text = text.replace('file = "data/', f'file = "{PROBLEMS / "data"}/')
    problem = tmp_path / "identified_problem.toml"
    problem.write_text(text)
    return problem


@pytest.fixture(scope="module")
def design_on_true_model():
    """The paper's example designed on its own (true) model: the same for every identification below."""
    return design_command(load_problem(PROBLEMS / "yu2005_elcentro.toml"))


@pytest.mark.slow
@pytest.mark.parametrize(("duration", "seed"), [(160.0, 8), (120.0, 91), (200.0, 17)])
def test_paper_building_identified_then_designed(tmp_path, design_on_true_model, duration, seed):
    true = load_problem(PROBLEMS / "yu2005_elcentro.toml")
    plant = load_plant(PROBLEMS / "yu2005_elcentro.toml")
    record = simulate_test(plant, _force_flat_drive(duration, seed), duration=duration, noise=0.03, seed=seed)
    result = identify(record, kind="forced", floors=["a1", "a2", "a3"], force="force", band=(1.0, 25.0))
    truth = true.building.modal_properties()
    assert result.n_modes == 3
    assert np.allclose(result.frequencies, truth.frequencies, rtol=0.005)
    assert np.allclose(result.damping_ratios, truth.damping_ratios, rtol=0.2)
    assert np.all(np.diag(mac_matrix(result.mode_shapes, truth.shapes)) >= 0.99)
    assert np.allclose(np.diag(result.mode_shapes.T @ true.building.mass @ result.mode_shapes), 1.0, atol=0.05)
    # The model file write_identification writes (its report, drawn by test_identify_cli, left out here).
    (tmp_path / "identified").mkdir()
    (tmp_path / "identified" / "building.toml").write_text(building_toml(result), encoding="utf-8")
    identified = load_problem(_on_identified(tmp_path, tmp_path / "identified" / "building.toml"))
    on_true_model = design_on_true_model
    on_identified = design_command(identified)
    assert on_true_model.verified and on_identified.verified
    played = verify_command(
        true.building,
        true.shaker,
        on_identified.command,
        true.design.time_step,
        shaker_floor=true.shaker_floor,
        fine_factor=true.design.fine_factor,
        post_roll=true.design.post_roll,
        pade_order=true.design.pade_order,
    )
    assert played.within_limits
    nrms_played = normalized_rms_error(on_true_model.reference_displacement[1:], played.displacement[1:])
    nrms_true = np.array([on_true_model.nrms[f"x{i + 1}"] for i in range(3)])
    assert np.all(np.abs(nrms_played - nrms_true) <= 0.01), (nrms_played, nrms_true)


@pytest.mark.slow
def test_ambient_virtual_lab_frame_building():
    # A frame (flexural coupling) the method was not tuned on, recorded by the lab at 100 Hz.
    from _modal_data import frame_building

    from lsss_opt.identify import identify_ambient
    from lsss_opt.lab import Ambient, Plant

    building = frame_building(6, seed=77, damping=0.025)
    record = simulate_test(
        Plant(building), Ambient(ground_rms=0.01, force_rms=200.0, band=(0.2, 30.0)), duration=600.0, rate=100.0,
        noise=0.03, seed=78,
    )  # fmt: skip
    floors = [f"a{i + 1}" for i in range(6)]
    data = np.column_stack([record.channel(name) for name in floors])
    result = identify_ambient(data, record.time_step, floors=floors, masses=np.diag(building.mass), band=(0.2, 25.0))
    truth = building.modal_properties()
    for r in np.flatnonzero(truth.frequencies < 25.0):
        k = int(np.argmin(np.abs(result.frequencies - truth.frequencies[r])))
        assert abs(result.frequencies[k] / truth.frequencies[r] - 1) <= 0.01
        assert abs(result.damping_ratios[k] / truth.damping_ratios[r] - 1) <= 0.30
        assert mac_matrix(result.mode_shapes[:, [k]], truth.shapes[:, [r]])[0, 0] >= 0.98
