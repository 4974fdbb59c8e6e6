"""The capacity report about the command it checks, its envelope like with like,
and figures that stay a page high (issue 14, items 1-3)."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest
import scipy.signal as signal

from lsss_opt.capacity import (
    capacity_json,
    capacity_lines,
    check_capacity,
    envelope_demand,
    envelope_demands,
    paper_method_demands,
    report_figures,
    report_html,
)
from lsss_opt.design import verify_command

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@pytest.fixture(scope="module")
def demands(paper_problem):
    return paper_method_demands(paper_problem)


@pytest.fixture(scope="module")
def fitted_least_squares(paper_problem, demands):
    """The paper's least-squares command scaled down to 0.97 of the stroke capacity: not the package's design."""
    least = demands["least_squares"]
    return least.command * 0.97 / least.verification.utilization["stroke_m"]


@pytest.fixture(scope="module")
def given_report(paper_problem, fitted_least_squares):
    return check_capacity(
        paper_problem, command=fitted_least_squares, command_label="scaled least-squares command", scales=[0.15]
    )


def _independent_base_response(problem):
    """Base-excitation floor displacements and relative accelerations by lsim on M, C, K."""
    building = problem.building
    n = building.n_floors
    m_inv = np.linalg.inv(building.mass)
    a = np.block([[np.zeros((n, n)), np.eye(n)], [-m_inv @ building.stiffness, -m_inv @ building.damping]])
    b = np.concatenate([np.zeros(n), -np.ones(n)])[:, None]
    c = np.vstack([np.hstack([np.eye(n), np.zeros((n, n))]), a[n:]])
    d = np.concatenate([np.zeros(n), -np.ones(n)])[:, None]
    ground = problem.ground_motion.acceleration
    time = np.arange(ground.size) * problem.design.time_step
    _, outputs, _ = signal.lsim(signal.StateSpace(a, b, c, d), ground, time, interp=True)
    return outputs[:, :n], outputs[:, n:]


@pytest.mark.slow
def test_given_command_report_is_about_that_command(paper_problem, fitted_least_squares, given_report):
    report = given_report
    assert report.design is None and "qp" not in report.methods and report.checked.given
    np.testing.assert_array_equal(report.checked.command, fitted_least_squares)
    # Its peaks, played here through the coupled model, and its NRMS against an independent base response.
    played = verify_command(
        paper_problem.building,
        paper_problem.shaker,
        fitted_least_squares,
        paper_problem.design.time_step,
        shaker_floor=paper_problem.shaker_floor,
    )
    assert played.peaks["stroke_m"] == pytest.approx(0.97 * 0.381, rel=1e-3)  # scaled to just fit
    x_ref, a_ref = _independent_base_response(paper_problem)
    nrms = np.sqrt(np.sum((played.displacement[1:] - x_ref[1:]) ** 2, axis=0) / np.sum(x_ref[1:] ** 2, axis=0))
    line = report.summary[1]
    assert "scaled least-squares command" in line and "fits every design limit (0.98 of capacity" in line
    assert f"stroke {played.peaks['stroke_m']:.3f} m at {played.peak_times['stroke_m']:.2f} s" in line
    assert f"force {played.peaks['force_n'] / 1000:.1f} kN" in line
    assert f"oil flow {played.peaks['flow_m3_s'] * 60000:.0f} lpm" in line
    assert f"displacement NRMS {np.max(nrms):.3f}" in line
    assert report.command_nrms["x3"] == pytest.approx(nrms[2], rel=1e-3)
    acc = np.sqrt(np.sum((played.acceleration[1:] - a_ref[1:]) ** 2, axis=0) / np.sum(a_ref[1:] ** 2, axis=0))
    assert report.command_nrms["a1"] == pytest.approx(acc[0], rel=1e-3)
    # Scaled with the record its NRMS does not change: reproducible up to where it fits, or at no scale.
    if np.max(nrms) <= report.nrms_threshold:
        # One margin everywhere: the scale at which it reaches the design limit, not the capacity.
        fits = paper_problem.scale * (1 - paper_problem.design.margin) / max(played.utilization.values())
        assert report.max_reproducible_scale == pytest.approx(fits, rel=1e-6)
        assert report.stopped_by == "capacity"
    else:
        assert report.max_reproducible_scale is None and report.stopped_by == "fidelity"
        assert "Fidelity stops it at every scale" in report.summary[2]
    # No figure or table shows the QP design: every figure is drawn from the checked command.
    figures = report_figures(report)
    page = re.sub(r"data:image/png;base64,[A-Za-z0-9+/=]+", "", report_html(report, figures))
    assert "QP" not in page and "constrained design" not in page
    assert page.count("scaled least-squares command") >= 4  # summary, tables, figure headings
    data = capacity_json(report)
    assert "qp" not in data["methods"] and data["given_command"] is True
    assert data["methods"]["given"]["peaks"]["stroke_m"] == pytest.approx(played.peaks["stroke_m"], rel=1e-9)
    for point in report.capacity_curve:  # the command scaled with the record
        factor = point.scale / paper_problem.scale
        assert point.peaks["stroke_m"] == pytest.approx(factor * played.peaks["stroke_m"], rel=1e-9)
        assert point.nrms_max == pytest.approx(np.max(nrms), rel=1e-3)


@pytest.mark.slow
def test_given_command_over_a_limit_is_said_so(paper_problem, demands):
    least = demands["least_squares"]
    report = check_capacity(paper_problem, command=least.command, command_label="least-squares command")
    assert "exceeds the stroke limit" in report.summary[1]
    assert "1.98 of capacity" in report.summary[1] or "1.97 of capacity" in report.summary[1]
    over = [a for a in report.checked.active if a.limit == "stroke_m"]
    assert over and all(a.end >= a.start for a in over)
    # Over the limit at the problem's scale, fits below: the curve's status changes at max_scale.
    statuses = {p.scale: p.status for p in report.capacity_curve}
    assert statuses[paper_problem.scale] == "limits_exceeded"
    assert all(s == "verified" for scale, s in statuses.items() if scale <= least.max_scale * (1 + 1e-9))


@pytest.mark.slow
def test_envelope_demand_of_least_squares_crosses_the_stroke_line(paper_problem, demands, given_report):
    shaker = paper_problem.shaker
    frequencies = np.geomspace(0.04, 50, 300)
    capacity = capacity_lines(shaker, frequencies)
    figure_data = envelope_demands(given_report)  # what the envelope figure draws
    least = figure_data["least squares (Eq. 23)"]
    lines = least.lines(frequencies)
    ratio = lines["stroke_m"] / capacity["stroke_m"]
    assert np.all(ratio > 1.7) and np.all(ratio < 2.4)  # 1.98x the stroke, at every frequency
    assert ratio == pytest.approx(demands["least_squares"].verification.utilization["stroke_m"], rel=1e-9)
    # The demand envelope is over the shaker's envelope where the stroke governs (low frequency) ...
    assert np.max(lines["envelope"] / capacity["envelope"]) > 1.7
    assert np.all(lines["envelope"][frequencies < 0.3] > capacity["envelope"][frequencies < 0.3])
    # ... and a command that fits stays under every line.
    fitting = figure_data["scaled least-squares command"].lines(frequencies)
    for key in ("stroke_m", "flow_m3_s", "force_n", "envelope"):
        assert np.all(fitting[key] <= capacity[key] * (1 + 1e-6)), key


def test_envelope_bands_read_a_sinusoid_at_its_amplitude(paper_problem, demands):
    # Bands measure as the lines are defined: a steady sinusoid of stroke amplitude X at f reads w^2 X at f.
    verification = demands["least_squares"].verification
    dt = paper_problem.design.time_step
    time = verification.time
    frequency, amplitude = 1000 * 2.0 ** (-30 / 3), 0.2  # the base-2 third-octave centre nearest 1 Hz
    window = np.clip(np.minimum(time, time[-1] - time) / 10.0, 0, 1)  # 10 s tapers, steady in between
    stroke = amplitude * window * np.sin(2 * np.pi * frequency * time)
    sinusoid = dataclasses.replace(verification, stroke=stroke)
    demand = envelope_demand(sinusoid, paper_problem.shaker, dt, label="sinusoid")
    band = int(np.argmin(np.abs(demand.band_frequencies - frequency)))
    assert demand.band_frequencies[band] == pytest.approx(frequency, rel=1e-9)
    expected = (2 * np.pi * frequency) ** 2 * amplitude
    assert demand.band_lines["stroke_m"][band] == pytest.approx(expected, rel=0.03)  # ringing of the band
    # A third-octave away it reads much less.
    assert demand.band_lines["stroke_m"][band + 3] < 0.3 * (2 * np.pi * demand.band_frequencies[band + 3]) ** 2 * 0.2


def _command_csv(path: Path, command: np.ndarray, time_step: float) -> Path:
    rows = "".join(f"{k * time_step:.10g},{x:.10g}\n" for k, x in enumerate(command))
    path.write_text("time_s,xc_m\n" + rows)
    return path


def test_command_time_base_mismatch_names_both_steps(tmp_path, capsys, paper_problem, fitted_least_squares):
    from lsss_opt.cli import main

    csv = _command_csv(tmp_path / "command.csv", fitted_least_squares, 0.02)
    out = tmp_path / "out"
    # The command line's own function in this process (exit code and stderr as a process's; tests/test_cli.py
    # runs the true processes).
    code = main(["check", str(PROBLEMS / "yu2005_elcentro.toml"), "--out", str(out), "--command", str(csv)])
    stderr = capsys.readouterr().err
    assert code == 2, stderr
    line = stderr.strip()
    assert len(line.splitlines()) == 1 and "--command" in line
    assert "0.02 s" in line and "0.01 s" in line and "design.time_step" in line
    assert not out.exists()


@pytest.mark.slow
def test_tables_use_human_names(given_report):
    page = report_html(given_report, {})
    for name in ("stroke [m]", "force [kN]", "flow [lpm]", "floor 3 (roof)", "displacement: ", "acceleration: "):
        assert name in page
    for key in ("stroke_m", "force_n", "flow_m3_s", "<td>x3</td>", "<td>a1</td>"):
        assert key not in page
    assert "at [s]" in page  # peak times in the HTML


@pytest.mark.slow
def test_curve_names_binding_limit_and_peak_times(given_report):
    for point in given_report.capacity_curve:
        assert point.binding == ("stroke_m",)  # the fitted least-squares command's largest use is stroke
        assert set(point.peak_times) == {"stroke_m", "force_n", "flow_m3_s"}


@pytest.mark.parametrize(
    "floors", [3, pytest.param(20, marks=pytest.mark.slow), pytest.param(40, marks=pytest.mark.slow)]
)
def test_response_figures_stay_a_page_high(tmp_path, floors):
    import matplotlib.image

    from lsss_opt._figures import response_figures

    # 100 samples a trace: the figure's size is what this checks, and matplotlib's time goes to the vertices.
    time = np.arange(0, 5, 0.05)
    rng = np.random.default_rng(floors)
    shape = (time.size, floors)
    response = {"x": rng.normal(size=shape), "a": rng.normal(size=shape)}
    reference = {"x": rng.normal(size=shape), "a": rng.normal(size=shape)}
    nrms = {f"{k}{i + 1}": 0.1 for k in "xa" for i in range(floors)}
    figures = response_figures(time, response, reference, nrms, label="a command")
    assert len(figures) == (1 if floors <= 6 else 2)
    for name, data in figures.items():
        path = tmp_path / name
        path.write_bytes(data)
        height, width = matplotlib.image.imread(path).shape[:2]
        assert height <= 1400 and width <= 1400, (name, height, width)
