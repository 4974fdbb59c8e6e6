"""Tests of :mod:`lsss_opt.ground_motion`."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lsss_opt.errors import InputError
from lsss_opt.ground_motion import GroundMotion, from_array, load_record

DATA = Path(__file__).parents[1] / "problems" / "data"
ELCENTRO = DATA / "elcentro_1940_ns_g_dt0.02.txt"
LOMA_PRIETA = DATA / "RSN808_LOMAP_TRI000.AT2"
G = 9.80665


@pytest.fixture(scope="module")
def elcentro() -> GroundMotion:
    return load_record(ELCENTRO, format="two-column", unit="g")


def _write(path: Path, text: str, newline: str = "\n") -> Path:
    path.write_bytes(text.replace("\n", newline).encode())
    return path


# --- real records ---------------------------------------------------------


def test_elcentro(elcentro: GroundMotion) -> None:
    assert elcentro.n_samples == 1560
    assert elcentro.time_step == 0.02
    assert elcentro.duration == pytest.approx(31.18, rel=1e-12)
    assert elcentro.peak == pytest.approx(0.31882 * G, rel=1e-12)
    assert elcentro.peak / G == pytest.approx(0.3188, abs=5e-5)
    assert elcentro.peak_time == pytest.approx(2.02, abs=1e-12)
    assert elcentro.unit == "g"
    assert elcentro.name == "elcentro_1940_ns_g_dt0.02"
    assert "loaded 1560 samples at 0.02 s" in elcentro.history[0]
    assert not elcentro.acceleration.flags.writeable


def test_loma_prieta_at2() -> None:
    record = load_record(LOMA_PRIETA, format="at2")
    assert record.n_samples == 7999
    assert record.time_step == 0.005
    assert record.unit == "g"
    assert record.peak / G == pytest.approx(0.100, abs=1e-3)
    assert record.acceleration[0] == pytest.approx(0.8923640e-04 * G, rel=1e-12)
    assert record.name == "Loma Prieta, 10/18/1989, Treasure Island, 0"


def test_at2_unit_consistent_with_header_is_accepted() -> None:
    record = load_record(LOMA_PRIETA, format="at2", unit="standard_gravity", time_step="5 ms")
    assert record.n_samples == 7999


def test_at2_unit_disagreeing_with_header() -> None:
    with pytest.raises(InputError, match=r"ground_motion\.unit.*UNITS OF G"):
        load_record(LOMA_PRIETA, format="at2", unit="cm/s**2")


def test_at2_time_step_disagreeing_with_header() -> None:
    with pytest.raises(InputError, match=r"ground_motion\.time_step"):
        load_record(LOMA_PRIETA, format="at2", time_step=0.01)


# --- synthetic AT2 files ----------------------------------------------------

_OLD_HEADER = (
    "PEER STRONG MOTION DATABASE RECORD. PROCESSING BY PACIFIC ENGINEERING.\n"
    "SYNTHETIC 01/01/00, TEST STATION, 090\n"
    "ACCELERATION TIME HISTORY IN UNITS OF G\n"
)


def test_at2_old_header_fortran_exponents_crlf_short_last_line(tmp_path: Path) -> None:
    text = (
        _OLD_HEADER
        + "    7   0.0050   NPTS, DT\n"
        + "  .1234D-03  -.5000D+00   .2500D+00   1.0E-01  -2.0d-02\n"
        + "  .7500D-01   0.0\n"
    )
    path = _write(tmp_path / "old.at2", text, newline="\r\n")
    record = load_record(path, format="at2")
    expected = np.array([0.1234e-03, -0.5, 0.25, 0.1, -0.02, 0.075, 0.0]) * G
    assert record.n_samples == 7
    assert record.time_step == 0.005
    np.testing.assert_array_equal(record.acceleration, expected)
    assert record.name == "SYNTHETIC 01/01/00, TEST STATION, 090"


def test_at2_fewer_values_than_npts(tmp_path: Path) -> None:
    values = "\n".join("  .1E-01" * 5 for _ in range(1598)) + "\n"
    lines = _OLD_HEADER + "NPTS=   7999, DT=   .0050 SEC,\n" + values
    path = _write(tmp_path / "short.at2", lines)
    with pytest.raises(InputError, match="ground_motion.file") as info:
        load_record(path, format="at2")
    assert "7990 values" in str(info.value)
    assert "NPTS=7999" in str(info.value)


def test_at2_more_values_than_npts(tmp_path: Path) -> None:
    path = _write(tmp_path / "long.at2", _OLD_HEADER + "3 0.01 NPTS, DT\n1 2 3 4\n")
    with pytest.raises(InputError, match=r"ground_motion\.file.*4 values.*NPTS=3.*more"):
        load_record(path, format="at2")


def test_at2_missing_npts_line(tmp_path: Path) -> None:
    path = _write(tmp_path / "bad.at2", _OLD_HEADER + "1 2 3 4\n" * 12)
    with pytest.raises(InputError, match=r"ground_motion\.file.*NPTS"):
        load_record(path, format="at2")


def test_at2_without_unit_in_header_needs_unit(tmp_path: Path) -> None:
    path = _write(tmp_path / "nounit.at2", "TITLE\nNAME\nACCEL\n2 0.01 NPTS, DT\n1 2\n")
    with pytest.raises(InputError, match=r"ground_motion\.unit"):
        load_record(path, format="at2")
    record = load_record(path, format="at2", unit="cm/s**2")
    np.testing.assert_allclose(record.acceleration, [0.01, 0.02], rtol=1e-15)


# --- rejections -------------------------------------------------------------


def test_nan_sample_is_reported_with_its_index(tmp_path: Path) -> None:
    lines = [f"{0.01 * k:.2f} 0.001" for k in range(30)]
    lines[17] = "0.17 nan"
    path = _write(tmp_path / "nan.txt", "\n".join(lines) + "\n")
    with pytest.raises(InputError, match=r"ground_motion\.file: sample 17 is nan"):
        load_record(path, format="two-column", unit="g")


def test_inf_in_single_column(tmp_path: Path) -> None:
    path = _write(tmp_path / "inf.txt", "0.1 0.2 0.3\n0.4 inf\n")
    with pytest.raises(InputError, match=r"ground_motion\.file: sample 4 is inf"):
        load_record(path, format="single-column", unit="g", time_step=0.01)


def test_non_uniform_time_step(tmp_path: Path) -> None:
    times = [0.0, 0.01, 0.02, 0.03, 0.045, 0.055]
    path = _write(tmp_path / "jitter.txt", "".join(f"{t} 0.1\n" for t in times))
    with pytest.raises(InputError, match=r"ground_motion\.file: time step is not uniform.*sample 4"):
        load_record(path, format="two-column", unit="g")


def test_time_must_increase(tmp_path: Path) -> None:
    path = _write(tmp_path / "back.txt", "0 0\n0.01 0\n0.01 0\n")
    with pytest.raises(InputError, match=r"ground_motion\.file: time must increase: sample 2"):
        load_record(path, format="two-column", unit="g")


def test_tiny_time_jitter_is_accepted(tmp_path: Path) -> None:
    times = 0.005 * np.arange(100) + 1e-12 * np.sin(np.arange(100))
    path = _write(tmp_path / "ok.txt", "".join(f"{t:.15f} 0.1\n" for t in times))
    assert load_record(path, format="two-column", unit="g").time_step == pytest.approx(0.005, rel=1e-9)


@pytest.mark.parametrize("step", [0, -0.01, math.nan, math.inf, "-5 ms"])
def test_non_positive_time_step(tmp_path: Path, step: object) -> None:
    path = _write(tmp_path / "one.txt", "0.1\n0.2\n0.3\n")
    with pytest.raises(InputError, match=r"ground_motion\.time_step"):
        load_record(path, format="single-column", unit="g", time_step=step)


def test_single_column_needs_time_step(tmp_path: Path) -> None:
    path = _write(tmp_path / "one.txt", "0.1\n0.2\n")
    with pytest.raises(InputError, match=r"ground_motion\.time_step"):
        load_record(path, format="single-column", unit="g")


def test_two_column_time_step_disagreeing_with_file(elcentro: GroundMotion) -> None:
    with pytest.raises(InputError, match=r"ground_motion\.time_step.*0\.02"):
        load_record(ELCENTRO, format="two-column", unit="g", time_step=0.01)
    agreed = load_record(ELCENTRO, format="two-column", unit="g", time_step="20 ms")
    assert agreed.n_samples == elcentro.n_samples


def test_unit_required_for_text_formats() -> None:
    with pytest.raises(InputError, match=r"ground_motion\.unit"):
        load_record(ELCENTRO, format="two-column")


def test_implausible_peak(tmp_path: Path) -> None:
    # El Centro in m/s**2 would be a weak but possible motion ...
    weak = load_record(ELCENTRO, format="two-column", unit="m/s**2")
    assert weak.peak == pytest.approx(0.31882, rel=1e-12)
    # ... but a record in cm/s**2 declared as g is not.
    path = _write(tmp_path / "cms2.txt", "0 0\n0.01 312.7\n0.02 -150\n")
    with pytest.raises(InputError, match=r"ground_motion\.unit: peak 312.7 g = 312.7 g is implausible"):
        load_record(path, format="two-column", unit="g")
    assert load_record(path, format="two-column", unit="gal").peak == pytest.approx(3.127)


def test_empty_and_one_sample_files(tmp_path: Path) -> None:
    empty = _write(tmp_path / "empty.txt", "# nothing here\n\n")
    with pytest.raises(InputError, match=r"ground_motion\.file.*no samples"):
        load_record(empty, format="two-column", unit="g")
    with pytest.raises(InputError, match=r"ground_motion\.file.*no samples"):
        load_record(empty, format="single-column", unit="g", time_step=0.01)
    one = _write(tmp_path / "one.txt", "0.5\n")
    with pytest.raises(InputError, match=r"ground_motion\.file.*only 1 sample"):
        load_record(one, format="single-column", unit="g", time_step=0.01)


def test_unreadable_number(tmp_path: Path) -> None:
    path = _write(tmp_path / "text.txt", "time accel\n0 0\n0.01 0.1\n")
    with pytest.raises(InputError, match=r"ground_motion\.file: line 1: cannot read 'time'"):
        load_record(path, format="two-column", unit="g")


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"ground_motion\.file.*nope\.at2"):
        load_record(tmp_path / "nope.at2", format="at2")


def test_unknown_format() -> None:
    with pytest.raises(InputError, match=r"ground_motion\.format.*'at2', 'two-column'"):
        load_record(ELCENTRO, format="peer")


# --- units ------------------------------------------------------------------


def test_gal_equals_cm_per_s2() -> None:
    values = [1.0, -250.0, 3.5]
    gal = from_array(values, time_step=0.01, unit="gal")
    cms2 = from_array(values, time_step=0.01, unit="cm/s**2")
    np.testing.assert_array_equal(gal.acceleration, cms2.acceleration)
    assert gal.acceleration[1] == pytest.approx(-2.5, rel=1e-15)


@pytest.mark.parametrize(
    ("unit", "factor"),
    [("g", G), ("G", G), ("m/s**2", 1.0), ("mm/s**2", 1e-3), ("in/s**2", 0.0254), ("ft/s**2", 0.3048), ("Gal", 0.01)],
)
def test_unit_factors(unit: str, factor: float) -> None:
    record = from_array([0.0, 2.0], time_step=0.01, unit=unit)
    assert record.acceleration[1] == pytest.approx(2.0 * factor, rel=1e-12)


def test_unit_that_is_not_an_acceleration() -> None:
    with pytest.raises(InputError, match=r"ground_motion\.unit"):
        from_array([0.0, 1.0], time_step=0.01, unit="m/s")


# --- csv --------------------------------------------------------------------

_CSV = "Time (s), Accel (cm/s2), Vel\n0.00, 1.0, 9\n0.01, -2.0, 9\n0.02, 4.0, 9\n"


def test_csv_with_named_columns(tmp_path: Path) -> None:
    path = _write(tmp_path / "rec.csv", _CSV)
    columns = {"time": "Time (s)", "acceleration": "Accel (cm/s2)"}
    record = load_record(path, format="csv", unit="cm/s**2", columns=columns)
    assert record.time_step == 0.01
    np.testing.assert_allclose(record.acceleration, [0.01, -0.02, 0.04], rtol=1e-15)
    no_time = load_record(path, format="csv", unit="cm/s**2", time_step=0.02, columns={"acceleration": "Accel (cm/s2)"})
    assert no_time.time_step == 0.02
    assert no_time.n_samples == 3


def test_csv_missing_column(tmp_path: Path) -> None:
    path = _write(tmp_path / "rec.csv", _CSV)
    with pytest.raises(InputError, match=r"ground_motion\.columns.*'Accel'.*Accel \(cm/s2\)"):
        load_record(path, format="csv", unit="g", columns={"time": "Time (s)", "acceleration": "Accel"})


# --- processing -------------------------------------------------------------


def test_resampled_to_half_step(elcentro: GroundMotion) -> None:
    fine = elcentro.resampled(0.01)
    assert fine.n_samples == 3119
    assert fine.time_step == 0.01
    assert fine.duration == pytest.approx(elcentro.duration, rel=1e-12)
    np.testing.assert_array_equal(fine.acceleration[::2], elcentro.acceleration)
    midpoints = 0.5 * (elcentro.acceleration[:-1] + elcentro.acceleration[1:])
    np.testing.assert_allclose(fine.acceleration[1::2], midpoints, rtol=1e-14, atol=1e-15)
    assert "linear interpolation" in fine.history[-1]
    assert "1560 -> 3119 samples" in fine.history[-1]
    assert elcentro.resampled(0.02) is elcentro


def test_resampled_rejects_bad_step(elcentro: GroundMotion) -> None:
    for step in (0.0, -0.01, math.inf):
        with pytest.raises(InputError, match=r"design\.time_step"):
            elcentro.resampled(step)


def test_scaled(elcentro: GroundMotion) -> None:
    scaled = elcentro.scaled(0.15)
    assert scaled.peak == pytest.approx(0.15 * elcentro.peak, rel=1e-15)
    assert scaled.peak_time == elcentro.peak_time
    assert scaled.history[-1] == "scaled by 0.15"
    assert len(scaled.history) == len(elcentro.history) + 1
    for factor in (0.0, -1.0, math.nan):
        with pytest.raises(InputError, match=r"ground_motion\.scale"):
            elcentro.scaled(factor)


def test_padded(elcentro: GroundMotion) -> None:
    padded = elcentro.padded(2.0)
    assert padded.n_samples == 1560 + 100
    np.testing.assert_array_equal(padded.acceleration[1560:], 0.0)
    np.testing.assert_array_equal(padded.acceleration[:1560], elcentro.acceleration)
    assert padded.duration == pytest.approx(33.18, rel=1e-12)
    assert padded.history[-1] == "padded with 2.00 s of quiet tail (100 zero samples)"
    assert elcentro.padded(0) is elcentro
    with pytest.raises(InputError, match=r"ground_motion\.quiet_tail"):
        elcentro.padded(-1.0)


def test_record_is_immutable(elcentro: GroundMotion) -> None:
    with pytest.raises(ValueError, match="read-only"):
        elcentro.acceleration[0] = 1.0
    source = np.array([0.0, 1.0, 2.0])
    record = GroundMotion(0.01, source, "x", "test", "m/s**2")
    source[1] = 99.0
    assert record.acceleration[1] == 1.0


@settings(max_examples=200, deadline=None)
@given(
    step=st.floats(1e-3, 0.1),
    n=st.integers(2, 400),
    ratio=st.floats(0.01, 0.999),
    slope=st.floats(-50.0, 50.0).filter(lambda s: abs(s) > 1e-3),
    intercept=st.floats(-5.0, 5.0),
)
def test_resampling_a_ramp_is_exact(step: float, n: int, ratio: float, slope: float, intercept: float) -> None:
    ramp = intercept + slope * (np.arange(n) * step)
    record = GroundMotion(step, ramp, "ramp", "test", "m/s**2")
    fine = record.resampled(step * ratio)
    assert fine.time[-1] <= record.duration * (1 + 1e-9)
    assert fine.time[-1] + fine.time_step > record.duration
    # Past the last sample (within the 1e-9 tolerance) the record holds its end value.
    expected = intercept + slope * np.minimum(fine.time, record.duration)
    scale = np.max(np.abs(ramp))
    np.testing.assert_allclose(fine.acceleration, expected, rtol=0, atol=1e-12 * scale)
