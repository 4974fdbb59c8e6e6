"""Measured-data files: CSV, RPC III and MAT round trips with units, and every
input check (issue 9, item 1)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.io

from lsss_opt.errors import InputError
from lsss_opt.recording import Recording, read_recording, write_recording

G = 9.80665
KIP = 4448.2216152605
INCH = 0.0254


@pytest.fixture
def recording() -> Recording:
    rng = np.random.default_rng(7)
    data = rng.standard_normal((700, 6)) * np.array([0.3, 0.5, 2e4, 0.01, 0.02, 1e-3])
    return Recording(
        time_step=1 / 256,
        channels=("a1", "a2", "force", "stroke", "x2", "flow"),
        units=("g", "m/s^2", "kip", "mm", "in", "m^3/s"),
        data=data,
        start_time=-0.25,
    )


@pytest.mark.parametrize("extension", ["csv", "rsp", "tim", "drv", "mat"])
def test_round_trip_keeps_names_units_rate_start_and_data(tmp_path: Path, recording: Recording, extension: str) -> None:
    path = write_recording(recording, tmp_path / f"run.{extension}")
    back = read_recording(path)
    assert back.channels == recording.channels
    assert back.units == recording.units
    assert back.time_step == pytest.approx(recording.time_step, rel=1e-9)
    assert back.start_time == pytest.approx(recording.start_time, abs=1e-12)
    # RPC III stores 32-bit floats: 6e-8 of full scale; CSV 12 digits; MAT exact.
    tolerance = {"csv": 1e-10, "mat": 1e-15}.get(extension, 2e-7)
    scale = np.max(np.abs(recording.data), axis=0)
    assert np.max(np.abs(back.data - recording.data) / scale) < tolerance
    assert sorted(p.name for p in tmp_path.iterdir()) == [f"run.{extension}"]  # no temporary left behind


@pytest.mark.parametrize("extension", ["csv", "rsp", "mat"])
def test_in_si_writes_si_units(tmp_path: Path, recording: Recording, extension: str) -> None:
    back = read_recording(write_recording(recording, tmp_path / f"si.{extension}", in_si=True))
    assert back.units == ("m/s^2", "m/s^2", "N", "m", "m", "m^3/s")
    assert np.allclose(back.data, recording.data, rtol=2e-7, atol=0)


def test_csv_units_converted_to_si(tmp_path: Path) -> None:
    path = tmp_path / "units.csv"
    path.write_text(
        "time_s,a1_g,a2_m_s2,f_kn,f2_kip,f3_n,d1_mm,d2_in,d3_m,q_m3_s\n"
        "0.0,1,2,3,1,5,10,1,0.5,0.001\n"
        "0.005,-1,0,0,2,0,0,2,0,0\n"
    )
    rec = read_recording(path)
    assert rec.rate == pytest.approx(200.0)
    assert rec.kinds == ("acceleration",) * 2 + ("force",) * 3 + ("displacement",) * 3 + ("flow",)
    expected = [G, 2, 3000, KIP, 5, 0.010, INCH, 0.5, 0.001]
    assert np.allclose(rec.data[0], expected, rtol=1e-12)
    assert rec.channel("d2")[1] == pytest.approx(2 * INCH)
    assert rec.si_units[0] == "m/s^2" and rec.si_units[2] == "N"


def test_csv_rate_instead_of_time_column_and_selection(tmp_path: Path) -> None:
    path = tmp_path / "norate.csv"
    path.write_text("# roof test, 2026-12-14\na1_m_s2,a2_m_s2,force_n\n" + "1,2,3\n4,5,6\n7,8,9\n")
    rec = read_recording(path, rate="100 Hz", channels=["force", "a1"])
    assert rec.channels == ("force", "a1")
    assert rec.time_step == pytest.approx(0.01)
    assert np.array_equal(rec.channel("force"), [3, 6, 9])
    assert np.array_equal(read_recording(path, rate=50, channels="a2").channel("a2"), [2, 5, 8])


def test_rpc_written_by_a_controller_with_header_units(tmp_path: Path) -> None:
    import rpc3.rpc3 as rpc

    rpc.progressbar = False
    t = np.arange(2000) / 500
    channels = [
        rpc.Channel("Roof Accel", "m/s²", dt=1 / 500, data=np.sin(2 * np.pi * 3 * t)),
        rpc.Channel("Actuator Force", "lbf", dt=1 / 500, data=1000 * np.cos(2 * np.pi * 3 * t)),
        rpc.Channel("Stroke", "in", dt=1 / 500, data=0.5 * t),
    ]
    path = tmp_path / "run01.rsp"
    rpc.write(str(path), channels, datatype=int, overwrite=True)  # 16-bit integers, as controllers write
    rec = read_recording(path)
    assert rec.channels == ("Roof Accel", "Actuator Force", "Stroke")
    assert rec.units == ("m/s^2", "lbf", "in")
    assert rec.rate == pytest.approx(500)
    assert rec.n_samples == 2000
    force = rec.channel("Actuator Force")
    assert np.max(np.abs(force - 1000 * 4.4482216152605 * np.cos(2 * np.pi * 3 * t))) < 4.45 * 1000 / 2**14
    # An lbf channel has no CSV suffix: written in SI, read back equal.
    back = read_recording(write_recording(rec, tmp_path / "run01.csv"))
    assert back.units == ("m/s^2", "N", "in") and np.allclose(back.data, rec.data, rtol=1e-10)


def test_mat_from_matlab_layout(tmp_path: Path) -> None:
    path = tmp_path / "m.mat"
    scipy.io.savemat(path, {"a1_g": np.ones((5, 1)), "force_kn": np.arange(5.0), "rate_hz": 100.0, "note": "ambient"})
    rec = read_recording(path)
    assert set(rec.channels) == {"a1", "force"}
    assert rec.channel("a1")[0] == pytest.approx(G)
    assert rec.channel("force")[4] == pytest.approx(4000.0)
    assert rec.time_step == pytest.approx(0.01)


# ----------------------------------------------------------------- bad input
def _csv(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "bad.csv"
    path.write_text(text)
    return path


@pytest.mark.parametrize(
    ("text", "kwargs", "pattern"),
    [
        ("time_s,a1_m_s2\n0,1\n0.01,2\n0.03,3\n0.04,4\n", {}, r"bad.csv: channel 'time_s'.*uniform"),
        ("time_s,a1_m_s2,a2_m_s2\n0,1,2\n0.01,2\n", {}, r"bad.csv: channel 'a2_m_s2'.*equal length"),
        ("time_s,a1_m_s2,a2_m_s2\n0,1,2\n0.01,nan,3\n", {}, r"bad.csv: channel 'a1_m_s2'.*sample 1 is nan.*finite"),
        ("time_s,a1_m_s2\n0,1\n0.01,inf\n", {}, r"channel 'a1_m_s2'.*finite"),
        ("time_s,a1_furlong\n0,1\n0.01,2\n", {}, r"bad.csv: channel 'a1_furlong'.*unit suffix.*_m_s2"),
        ("time_s,a1_m_s2\n0,1\n0.01,abc\n", {}, r"bad.csv: channel 'a1_m_s2'.*'abc'"),
        ("a1_m_s2\n1\n2\n", {}, r"bad.csv: channel 'time_s'.*missing.*rate"),
        ("time_s,a1_m_s2\n0,1\n0.01,2\n", {"rate": 50}, r"bad.csv: rate.*disagrees"),
        ("time_s,a1_m_s2\n0,1\n0.01,2\n", {"rate": -5}, r"bad.csv: rate"),
        ("time_s,a1_m_s2,a1_g\n0,1,2\n0.01,2,3\n", {}, r"bad.csv: channel 'a1_g'.*duplicates channel 'a1_m_s2'"),
        ("time_s,a1_m_s2,a1_g,a2_n\n0,1,2,3\n0.01,2,3,4\n", {"channels": ["a1"]}, r"channel 'a1'.*2 times"),
        ("time_s,a1_m_s2\n0,1\n0.01,2\n", {"channels": ["a1", "a3"]}, r"bad.csv: channel 'a3'.*not in the file"),
        ("time_s,a1_m_s2,a2_n\n0,1,1\n0.01,2,2\n", {"channels": ["a1", "a1"]}, r"channel 'a1'.*asked for twice"),
        ("time_s,a1_m_s2\n0,1\n", {}, r"at least 2"),
        ("time_s,a1_m_s2\n", {}, r"no samples"),
        ("", {}, r"empty"),
        ("time_s\n0\n0.01\n", {}, r"no data channels"),
        ("time_s,a1_m_s2\n0,1\n0,2\n", {}, r"channel 'time_s'.*does not increase"),
    ],
)
def test_csv_checks(tmp_path: Path, text: str, kwargs: dict, pattern: str) -> None:
    path = _csv(tmp_path, text)
    with pytest.raises(InputError, match=pattern) as error:
        read_recording(path, **kwargs)
    assert "\n" not in str(error.value)


def test_duplicates_not_asked_for_are_not_an_error(tmp_path: Path) -> None:
    path = _csv(tmp_path, "time_s,a1_m_s2,a1_g,a2_n\n0,1,2,3\n0.01,2,3,4\n")
    assert read_recording(path, channels=["a2"]).channel("a2").tolist() == [3, 4]


def test_rpc_checks(tmp_path: Path) -> None:
    import rpc3.rpc3 as rpc

    rpc.progressbar = False
    path = tmp_path / "volts.rsp"
    rpc.write(str(path), [rpc.Channel("LVDT", "V", dt=0.01, data=np.ones(10))], datatype=float)
    with pytest.raises(InputError, match=r"volts.rsp: channel 'LVDT'.*unit 'V'"):
        read_recording(path)
    path = tmp_path / "nounit.tim"
    rpc.write(str(tmp_path / "nounit.rsp"), [rpc.Channel("a1", "", dt=0.01, data=np.ones(10))], datatype=float)
    (tmp_path / "nounit.rsp").rename(path)
    with pytest.raises(InputError, match=r"nounit.tim: channel 'a1'.*no unit"):
        read_recording(path)
    garbage = tmp_path / "garbage.drv"
    garbage.write_bytes(b"not an rpc file" * 100)
    with pytest.raises(InputError, match=r"garbage.drv.*not a readable RPC III"):
        read_recording(garbage)
    nan_file = tmp_path / "nan.rsp"
    rpc.write(str(nan_file), [rpc.Channel("a1", "g", dt=0.01, data=[1.0, np.nan, 2.0])], datatype=float)
    with pytest.raises(InputError, match=r"nan.rsp: channel 'a1'.*sample 1"):
        read_recording(nan_file)


def test_mat_checks(tmp_path: Path) -> None:
    path = tmp_path / "bad.mat"
    scipy.io.savemat(path, {"a1_g": np.ones(5), "a2_g": np.ones(4), "rate_hz": 100.0})
    with pytest.raises(InputError, match=r"bad.mat: channel 'a(1|2)_g'.*equal lengths"):
        read_recording(path)
    scipy.io.savemat(path, {"a1_g": np.ones((5, 2)), "rate_hz": 100.0})
    with pytest.raises(InputError, match=r"bad.mat: channel 'a1_g'.*vector"):
        read_recording(path)
    scipy.io.savemat(path, {"a1": np.ones(5), "rate_hz": 100.0})
    with pytest.raises(InputError, match=r"bad.mat: channel 'a1'.*unit suffix"):
        read_recording(path)
    scipy.io.savemat(path, {"a1_g": np.ones(5), "time_s": np.arange(5) * 0.01, "rate_hz": 50.0})
    with pytest.raises(InputError, match=r"bad.mat: channel 'time_s'.*disagree"):
        read_recording(path)


def test_file_and_format_errors(tmp_path: Path, recording: Recording) -> None:
    with pytest.raises(InputError, match="not found"):
        read_recording(tmp_path / "missing.csv")
    with pytest.raises(InputError, match=r"cannot tell the format.*'.txt'"):
        read_recording(tmp_path / "data.txt")
    with pytest.raises(InputError, match="folder"):
        write_recording(recording, tmp_path / "nowhere" / "x.csv")
    spaced = Recording(time_step=0.1, channels=("Roof Accel",), units=("g",), data=np.ones((3, 1)))
    with pytest.raises(InputError, match="MATLAB variable name"):
        write_recording(spaced, tmp_path / "x.mat")
    assert not list(tmp_path.iterdir())


def test_recording_checks_its_own_fields() -> None:
    with pytest.raises(InputError, match="channel 'a1'.*appears twice"):
        Recording(time_step=0.1, channels=("a1", "a1"), units=("g", "g"), data=np.ones((3, 2)))
    with pytest.raises(InputError, match="time_step"):
        Recording(time_step=0.0, channels=("a1",), units=("g",), data=np.ones((3, 1)))
    with pytest.raises(InputError, match="channel 'a1'.*'V'"):
        Recording(time_step=0.1, channels=("a1",), units=("V",), data=np.ones((3, 1)))
    with pytest.raises(InputError, match="1 names and 1 units for 2"):
        Recording(time_step=0.1, channels=("a1",), units=("g",), data=np.ones((3, 2)))
    rec = Recording(time_step=0.1, channels=("a1", "f"), units=("g", "kN"), data=[[1, 2], [3, 4]])
    with pytest.raises(InputError, match="channel 'a9'.*not recorded.*a1, f"):
        rec.channel("a9")
    assert rec.select(["f"]).channels == ("f",) and rec.kind("f") == "force"
    assert np.allclose(rec.time, [0.0, 0.1]) and rec.duration == pytest.approx(0.2)


def test_rpc_names_must_fit_the_header(tmp_path: Path) -> None:
    long_name = Recording(time_step=0.1, channels=("x" * 97,), units=("g",), data=np.ones((3, 1)))
    with pytest.raises(InputError, match="96 Latin-1"):
        write_recording(long_name, tmp_path / "x.rsp")
    chinese = Recording(time_step=0.1, channels=("\u4e001",), units=("g",), data=np.ones((3, 1)))
    with pytest.raises(InputError, match="channel .\u4e001.*Latin-1"):
        write_recording(chinese, tmp_path / "x.drv")
    assert not list(tmp_path.iterdir())


def test_channels_is_the_name_and_names_a_deprecated_alias(recording):
    """Issue 24: ``Recording.channels`` (as iterate's --floors and select() call them); ``names`` still works,
    as argument and attribute, with a DeprecationWarning."""
    assert recording.channels == ("a1", "a2", "force", "stroke", "x2", "flow")
    with pytest.warns(DeprecationWarning, match="channels"):
        assert recording.names == recording.channels
    with pytest.warns(DeprecationWarning, match="channels"):
        old = Recording(time_step=0.1, names=("a1",), units=("g",), data=np.ones((3, 1)))
    assert old.channels == ("a1",) and old.channel("a1")[0] == 1.0
    with pytest.raises(TypeError):
        Recording(time_step=0.1, channels=("a1",), names=("a1",), units=("g",), data=np.ones((3, 1)))
