"""Drive files: read back by rpc3-file / scipy.io, compared with the linear
interpolation of command.csv, and played through the verification model."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import rpc3
import rpc3.rpc3 as rpc3_module
import scipy.io
from campaign_helpers import EL_CENTRO

from lsss_opt.design import design_command, verify_command, write_command_csv
from lsss_opt.errors import InputError
from lsss_opt.export import drive_signal, export_drive, read_command_csv
from lsss_opt.problem import load_problem

rpc3_module.progressbar = False

MM = 1e-3


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A verified design of a small problem (3-story shear building, 3 s of El Centro, 0.01 s)."""
    folder = tmp_path_factory.mktemp("export")
    table = np.loadtxt(EL_CENTRO)[:150]
    np.savetxt(folder / "record.txt", table, fmt="%.6f")
    (folder / "problem.toml").write_text(
        '[building]\nmodel = "shear"\nstory_masses = [60, 50, 40]\nmass_unit = "t"\n'
        'story_stiffnesses = [120, 100, 80]\nstiffness_unit = "MN/m"\ndamping = 0.04\n'
        '[ground_motion]\nfile = "record.txt"\nformat = "two-column"\nunit = "g"\nscale = 0.1\n'
        '[shaker]\npreset = "nees-ucla"\n[design]\ntime_step = "0.01 s"\nquiet_tail = "2 s"\n',
        encoding="utf-8",
    )
    problem = load_problem(folder / "problem.toml")
    design = design_command(problem)
    assert design.verified
    (folder / "command.csv").write_text(write_command_csv(design), encoding="utf-8")
    return folder, problem, design


def _expected(folder, rate):
    """command.csv as the design plays it (linear between samples), at ``rate`` [m]."""
    table = np.loadtxt(folder / "command.csv", delimiter=",", skiprows=1)
    times = np.arange(int(np.ceil(table[-1, 0] * rate - 1e-9)) + 1) / rate
    return np.interp(times, table[:, 0], table[:, 1])


def _peaks(problem, samples_m, time_step, fine_factor):
    return verify_command(
        problem.building, problem.shaker, samples_m, time_step, shaker_floor=problem.shaker_floor,
        fine_factor=fine_factor, post_roll=problem.design.post_roll, pade_order=problem.design.pade_order,
    ).peaks  # fmt: skip


def _peaks_match(problem, design, samples_m, rate):
    """The drive played through the verification model has the design's peaks within 0.5 %.

    Both on one verification grid of 1/20 of the design step: the force follows the
    command's changes of slope and needs it (the design's own 4 points a step
    under-resolve it by about 6 % on this problem)."""
    per_sample = round(20 * problem.design.time_step * rate) // round(problem.design.time_step * rate)
    played = _peaks(problem, samples_m, 1.0 / rate, max(4, per_sample))
    designed = _peaks(problem, design.command, problem.design.time_step, 20)
    for key, peak in designed.items():
        assert played[key] == pytest.approx(peak, rel=0.005), key
    for key in ("stroke_m", "flow_m3_s"):  # resolved on the design's grid too: as in design.json
        assert played[key] == pytest.approx(design.peaks[key], rel=0.005), key


@pytest.mark.parametrize(
    ("rate", "unit", "factor"), [(200.0, "mm", MM), (100.0, "in", 0.0254), (1000.0, "m", 1.0), (256.0, "mm", MM)]
)
def test_rpc3_int16_is_the_interpolated_command_within_half_a_count(run, tmp_path, rate, unit, factor):
    folder, problem, design = run
    out = tmp_path / "drive.rsp"
    drive = export_drive(folder / "command.csv", out, format="rpc3", rate=rate, unit=unit, channels=["act-roof"])
    channels, params = rpc3.read(str(out))
    assert params["DATA_TYPE"] == "SHORT_INTEGER"
    (channel,) = channels
    assert channel.name == "act-roof" and channel.unit == unit
    assert 1.0 / channel.dt == pytest.approx(rate, rel=1e-12)
    expected = _expected(folder, rate) / factor
    assert channel.data.size == expected.size
    count = channel.resolution  # one count of the channel [unit]
    assert count == pytest.approx(np.max(np.abs(expected)) / (2**15 - 16), rel=1e-12)
    assert drive.count_size == (pytest.approx(count, rel=1e-12),)
    # rpc3-file hands the counts back as float32: allow its rounding on top of half a count.
    assert np.max(np.abs(channel.data - expected)) <= 0.5 * count + 1e-7 * np.max(np.abs(expected))
    if rate % 100 == 0:
        _peaks_match(problem, design, channel.data.astype(float) * factor, rate)
    else:
        # Not a whole multiple: the design's knots are rounded off, and the file says by how much.
        assert any("not a whole multiple" in note for note in drive.signal.notes)
        resampled = np.interp(design.time, np.arange(expected.size) / rate, expected)
        cut = np.max(np.abs(resampled - design.command / factor))
        assert f"by up to {cut:.3g} {unit}" in " ".join(drive.signal.notes)


def test_rpc3_float32_within_1e7_relative(run, tmp_path):
    folder, problem, design = run
    out = tmp_path / "drive.rpc"
    export_drive(folder / "command.csv", out, format="rpc3", rate=500, unit="mm", precision="float32")
    channels, params = rpc3.read(str(out))
    assert params["DATA_TYPE"] == "FLOATING_POINT"
    expected = _expected(folder, 500.0) / MM
    data = channels[0].data.astype(float)
    assert np.all(np.abs(data - expected) <= 1e-7 * np.abs(expected))
    assert channels[0].name == "shaker" and channels[0].unit == "mm"
    _peaks_match(problem, design, data * MM, 500.0)


@pytest.mark.parametrize("precision", ["float64", "float32", "int16"])
def test_mat_read_back(run, tmp_path, precision):
    folder, problem, design = run
    out = tmp_path / "drive.mat"
    export_drive(folder / "command.csv", out, format="mat", rate=400, unit="mm", precision=precision)
    data = scipy.io.loadmat(str(out))
    assert float(data["rate_hz"].squeeze()) == 400.0
    assert str(data["unit"][0]) == "mm" and str(data["channels"].ravel()[0][0]) == "shaker"
    counts = data["drive"]
    assert counts.dtype == np.dtype(precision) and counts.shape[1] == 1
    values = counts[:, 0].astype(float) * float(data["scale"].ravel()[0])
    expected = _expected(folder, 400.0) / MM
    if precision == "int16":
        scale = float(data["scale"].ravel()[0])
        assert scale == pytest.approx(np.max(np.abs(expected)) / (2**15 - 16), rel=1e-12)
        assert np.max(np.abs(values - expected)) <= 0.5 * scale * (1 + 1e-9)
    else:
        tolerance = 1e-7 if precision == "float32" else 1e-12
        assert np.all(np.abs(values - expected) <= tolerance * np.abs(expected))
    _peaks_match(problem, design, values * MM, 400.0)


def test_csv_columns(run, tmp_path):
    folder = run[0]
    out = tmp_path / "drive.csv"
    export_drive(folder / "command.csv", out, format="csv", rate=200, unit="in")
    table = np.loadtxt(out, delimiter=",", skiprows=2)
    assert out.read_text().splitlines()[:2] == ["# level 1.0: 100 % of the designed command", "time_s,shaker_in"]
    assert np.allclose(np.diff(table[:, 0]), 1 / 200, rtol=1e-9, atol=0)
    expected = _expected(folder, 200.0) / 0.0254
    assert np.max(np.abs(table[:, 1] - expected)) <= 1e-9 * np.max(np.abs(expected))


def test_a_design_needs_no_ramp(run):
    folder, _, design = run
    step, commands = read_command_csv(folder / "command.csv")
    assert step == pytest.approx(0.01, rel=1e-9)
    signal = drive_signal(commands, step, rate=200, ramp=1.0)
    assert design.command[0] == 0.0 and design.command[-1] == 0.0  # end_at_rest: the design holds it there
    assert signal.ramp_in == signal.ramp_out == 0.0
    assert signal.samples.shape[0] == _expected(folder, 200.0).size
    assert any("already starts and ends at rest" in note for note in signal.notes)


def test_ramp_only_where_not_at_rest():
    step = 0.01
    command = np.concatenate([np.linspace(0.0, 0.02, 51), np.full(50, 0.02)])  # starts at rest, ends off it
    signal = drive_signal({"a": command, "b": -command}, step, rate=400, unit="mm", ramp=0.5)
    assert signal.channels == ("a", "b") and signal.ramp_in == 0.0 and signal.ramp_out == pytest.approx(0.5)
    body = _expected_two(command, step, 400.0)
    n = body.size
    assert np.allclose(signal.samples[:n, 0], body / MM, rtol=0, atol=1e-12)  # the design untouched
    tail = signal.samples[n:, 0]
    assert tail.size == 200 and tail[-1] == 0.0
    assert np.all(np.diff(tail) <= 0) and tail[0] == pytest.approx(20.0, rel=1e-3)
    # Cosine: the ramp's slope is zero where it meets the command and at rest.
    assert abs(tail[1] - tail[0]) < 1e-3 * 20.0 and abs(tail[-1] - tail[-2]) < 1e-3 * 20.0
    assert np.allclose(signal.samples[:, 1], -signal.samples[:, 0])


def _expected_two(command, step, rate):
    times = np.arange(int(np.ceil(step * (command.size - 1) * rate - 1e-9)) + 1) / rate
    return np.interp(times, np.arange(command.size) * step, command)


@pytest.mark.parametrize(
    ("kwargs", "field", "words"),
    [
        ({"rate": 50.0}, "--rate", "designed at 100 Hz"),
        ({"rate": 200.0, "unit": "ft"}, "--unit", "expected one of m, cm, mm, in"),
        ({"rate": 200.0, "format": "wav"}, "--format", "expected one of rpc3, mat, csv"),
        ({"rate": 200.0, "precision": "float64"}, "--precision", "expected one of int16, float32"),
        ({"rate": float("nan")}, "--rate", "positive"),
        ({"rate": 200.0, "ramp": -1.0}, "--ramp", ">= 0"),
    ],
)
def test_bad_export_input(run, tmp_path, kwargs, field, words):
    folder = run[0]
    options = {"format": "rpc3", **kwargs}
    out = tmp_path / "drive.rpc"
    with pytest.raises(InputError) as caught:
        export_drive(folder / "command.csv", out, **options)
    assert caught.value.field == field and words in caught.value.message
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_documented_values_in_either_case_and_no_silent_overwrite(run, tmp_path):
    """Issue 24: ``RPC3`` and ``CM`` are the documented rpc3 and cm; an existing drive is replaced only with
    ``overwrite`` (``--force``), else one error naming --out and leaving the file as it was."""
    folder = run[0]
    out = tmp_path / "drive.rsp"
    drive = export_drive(folder / "command.csv", out, format="RPC3", rate=200, unit="CM", precision="Float32")
    assert (drive.format, drive.precision, drive.signal.unit) == ("rpc3", "float32", "cm")
    samples = np.asarray(rpc3.read(str(out))[0][0].data, dtype=float)
    np.testing.assert_allclose(samples * 1e-2, _expected(folder, 200.0), rtol=1e-6, atol=1e-9)
    before = out.read_bytes()
    with pytest.raises(InputError) as caught:
        export_drive(folder / "command.csv", out, format="csv", rate=200)
    assert caught.value.field == "--out" and "exists" in caught.value.message and "--force" in caught.value.message
    assert out.read_bytes() == before
    export_drive(folder / "command.csv", out, format="rpc3", rate=200, unit="mm", precision="float32", overwrite=True)
    replaced = np.asarray(rpc3.read(str(out))[0][0].data, dtype=float)
    np.testing.assert_allclose(replaced, samples * 10, rtol=1e-6, atol=1e-9)


@pytest.mark.slow
def test_cli_export_and_bad_rate(run, tmp_path):
    folder = run[0]
    out = tmp_path / "drive.rsp"
    base = [sys.executable, "-m", "lsss_opt.cli", "export", str(folder / "command.csv"), "--format", "rpc3"]
    good = subprocess.run([*base, "--rate", "256", "--unit", "mm", "--out", str(out)], capture_output=True, text=True)
    assert good.returncode == 0, good.stderr
    assert "256 Hz" in good.stdout and "linear interpolation" in good.stdout
    assert "not a whole multiple of the design's 100 Hz" in good.stdout
    assert rpc3.read(str(out))[0][0].unit == "mm"
    bad = subprocess.run([*base, "--rate", "60", "--out", str(tmp_path / "x.rsp")], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.startswith("lsss-opt: error: --rate: got 60 Hz")
    assert len(bad.stderr.strip().splitlines()) == 1 and not (tmp_path / "x.rsp").exists()
