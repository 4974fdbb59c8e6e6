"""``lsss-opt identify``: files, exit codes, and every bad input refused before work (exit 2, nothing written)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from _modal_data import ambient_record, forced_record, shear_building

from lsss_opt.cli import main
from lsss_opt.identify import mac_matrix
from lsss_opt.problem import problem_from_mapping
from lsss_opt.recording import Recording, write_recording

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
BUILDING = shear_building(3, seed=31, damping=[0.02, 0.025, 0.03])


def _write(path: Path, accelerations, step, force=None) -> Path:
    names = ["a1", "a2", "a3"] + (["force"] if force is not None else [])
    units = ["m/s^2"] * 3 + (["N"] if force is not None else [])
    data = accelerations if force is None else np.column_stack([accelerations, force])
    recording = Recording(time_step=step, channels=tuple(names), units=tuple(units), data=data)
    write_recording(recording, path, format="csv")
    return path


@pytest.fixture(scope="module")
def records(tmp_path_factory):
    folder = tmp_path_factory.mktemp("records")
    accelerations, force, step = forced_record(
        BUILDING, shaker_floor=3, duration=180.0, rate=100.0, band=(0.5, 25.0), noise=0.03, seed=41
    )
    ambient, ambient_step = ambient_record(BUILDING, duration=300.0, rate=100.0, noise=0.03, seed=42)
    return {
        "forced": _write(folder / "forced.csv", accelerations, step, force),
        "ambient": _write(folder / "ambient.csv", ambient, ambient_step),
        "arrays": (accelerations, force, step),
    }


def test_forced_files_and_model(records, tmp_path, monkeypatch):
    import lsss_opt.identify._report as report

    drawn, real = [], report._png
    monkeypatch.setattr(report, "_png", lambda figure: (drawn.append(figure), figure.canvas.draw(), real(figure))[2])
    results, diagram = [], report._stabilization
    monkeypatch.setattr(report, "_stabilization", lambda result, plt: (results.append(result), diagram(result, plt))[1])
    out = tmp_path / "identified"
    code = main(["identify", str(records["forced"]), "--kind", "forced", "--floors", "a1,a2,a3", "--force", "force",
                 "--band", "0.5 Hz,25 Hz", "--out", str(out)])  # fmt: skip
    assert code == 0
    data = json.loads((out / "identification.json").read_text())
    truth = BUILDING.modal_properties()
    assert data["kind"] == "forced" and data["n_modes"] == 3 and data["mass_normalized"] is True
    frequencies = np.array(data["frequencies_hz"])
    assert np.all(np.diff(frequencies) > 0)
    assert np.allclose(frequencies, truth.frequencies, rtol=0.005)
    assert np.allclose(data["damping_ratios"], truth.damping_ratios, rtol=0.2)
    shapes = np.array(data["mode_shapes"])
    assert shapes.shape == (3, 3)
    assert np.allclose(np.diag(shapes.T @ BUILDING.mass @ shapes), 1.0, atol=0.05)
    assert np.all(np.diag(mac_matrix(shapes, truth.shapes)) >= 0.99)
    assert np.allclose(np.diag(data["mac"]), 1.0) and len(data["frequency_std_hz"]) == 3
    # building.toml is a complete [building] table: a problem built on it has the truth's modes.
    table = tomllib.loads((out / "building.toml").read_text())["building"]
    problem_data = tomllib.loads((PROBLEMS / "yu2005_elcentro.toml").read_text())
    problem_data["building"] = table
    problem = problem_from_mapping(problem_data, base_dir=PROBLEMS)
    assert np.allclose(problem.building.modal_properties().frequencies, truth.frequencies, rtol=0.005)
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") == 3 and "Auto-MAC" in page
    # Issue 24: headings in sentence case, never a file name; the stabilisation legend covers no pole.
    headings = [part.split("</h2>")[0] for part in page.split("<h2>")[1:]]
    assert headings[:2] == ["Modes", "Auto-MAC"] and "Stabilisation diagram" in headings
    assert all(heading[0].isupper() and ".png" not in heading for heading in headings), headings
    axis = drawn[0].axes[0]
    legend = axis.get_legend().get_window_extent()
    for line in axis.get_lines():
        points = axis.transData.transform(np.column_stack(line.get_data()))
        if len(points) and line.get_transform() == axis.transData:  # (not the mode lines, drawn in axes heights)
            inside = (points[:, 0] >= legend.x0) & (points[:, 0] <= legend.x1)
            inside &= (points[:, 1] >= legend.y0) & (points[:, 1] <= legend.y1)
            assert not inside.any(), line.get_label()
    # A mode of the forced fit with no stable pole near it (as one found in the fit's residual) is marked on the
    # diagram, at its frequency: here a made-up 23.5 Hz mode added to the result.
    import dataclasses

    import matplotlib.pyplot as plt

    lonely = dataclasses.replace(results[0], frequencies=np.append(results[0].frequencies, 23.5))
    diagram(lonely, plt)
    (marker,) = [line for line in drawn[-1].axes[0].get_lines() if "without stable poles" in line.get_label()]
    assert list(marker.get_xdata()) == [23.5]


def test_ambient_masses_and_missing_modes_exit_3(records, tmp_path):
    out = tmp_path / "ambient"
    masses = ",".join(f"{m / 1000:.6f} t" for m in np.diag(BUILDING.mass))
    code = main(["identify", str(records["ambient"]), "--kind", "ambient", "--floors", "a1,a2,a3",
                 "--masses", masses, "--modes", "4", "--out", str(out)])  # fmt: skip
    assert code == 3
    data = json.loads((out / "identification.json").read_text())
    assert data["n_modes"] == 3 and data["n_requested"] == 4 and data["missing"] == ["mode 4 of 4"]
    shapes = np.array(data["mode_shapes"])
    assert np.allclose(np.diag(shapes.T @ BUILDING.mass @ shapes), 1.0)
    assert np.allclose(data["frequencies_hz"], BUILDING.modal_properties().frequencies, rtol=0.01)


def _bad(tmp_path, capsys, argv, expected):
    out = tmp_path / "out"
    code = main(["identify", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2, err
    assert expected in err and err.count("\n") == 1, err
    assert not out.exists()


FORCED = ["--kind", "forced", "--floors", "a1,a2,a3", "--force", "force"]


def test_short_record(records, tmp_path, capsys):
    accelerations, force, step = records["arrays"]
    short = _write(tmp_path / "short.csv", accelerations[:3000], step, force[:3000])  # 30 s: ~130 periods
    _bad(tmp_path, capsys, [str(short), *FORCED], "recording: lasts 30 s")


def test_missing_channel(records, tmp_path, capsys):
    _bad(tmp_path, capsys, [str(records["forced"]), "--kind", "forced", "--floors", "a1,a2,a9", "--force", "force"],
         "channel 'a9'")  # fmt: skip


def test_duplicated_channel(records, tmp_path, capsys):
    _bad(tmp_path, capsys, [str(records["forced"]), "--kind", "forced", "--floors", "a1,a1,a3", "--force", "force"],
         "channel 'a1'")  # fmt: skip


def test_nan_sample(records, tmp_path, capsys):
    lines = records["forced"].read_text().splitlines()
    cells = lines[500].split(",")
    cells[2] = "nan"
    lines[500] = ",".join(cells)
    broken = tmp_path / "nan.csv"
    broken.write_text("\n".join(lines) + "\n")
    _bad(tmp_path, capsys, [str(broken), *FORCED], "channel 'a2_m_s2': sample 499 is nan")


def test_rate_too_low_for_band(records, tmp_path, capsys):
    _bad(tmp_path, capsys, [str(records["forced"]), *FORCED, "--band", "0.5 Hz,45 Hz"], "band: top 45 Hz needs")


def test_zero_force(records, tmp_path, capsys):
    accelerations, force, step = records["arrays"]
    silent = _write(tmp_path / "zero.csv", accelerations, step, np.zeros_like(force))
    _bad(tmp_path, capsys, [str(silent), *FORCED], "force: is zero throughout")


def test_masses_not_matching_floors(records, tmp_path, capsys):
    argv = [str(records["ambient"]), "--kind", "ambient", "--floors", "a1,a2,a3", "--masses", "30 t,30 t"]
    _bad(tmp_path, capsys, argv, "--masses: got 2 masses for 3 floors")
    _bad(tmp_path, capsys, [*argv[:-1], "30 t,30 t,30 kN"], "--masses")
