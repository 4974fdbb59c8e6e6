"""Capacity checks: the paper's commands against the limits, and the
constrained design's reach, against independent computations."""

from __future__ import annotations

import dataclasses
import html

import numpy as np
import pytest
import scipy.fft
import scipy.signal as signal
from browser_helpers import layout, overlaps, render, summary_rows

from lsss_opt import from_array, newmark_explicit, simulate, solve_sparse
from lsss_opt.capacity import capacity_json, check_capacity, paper_method_demands
from lsss_opt.csi import h_building, h_csi
from lsss_opt.errors import InputError
from lsss_opt.limits import limit_word


@pytest.fixture(scope="module")
def demands(paper_problem):
    return paper_method_demands(paper_problem)


def _independent_least_squares_stroke(problem):
    """The paper's LS acceleration, its stroke under perfect actuation by lsim, and
    that command played through the closed-form H_CSI (Eq. 34) on a DFT."""
    building, shaker, dt = problem.building, problem.shaker, problem.design.time_step
    ground = problem.ground_motion.acceleration
    base = newmark_explicit(building, -building.mass @ np.ones(3), dt)
    top = newmark_explicit(building, [0.0, 0.0, -shaker.moving_mass], dt)
    reference = simulate(base, np.concatenate([[0.0], ground]))[1:]
    acceleration = solve_sparse(top, reference).shaker_input
    time = np.arange(acceleration.size) * dt
    # Building + moving mass written out here: states [x (3), v (3), x_sa, v_sa], input xdd_sa.
    m_inv = np.linalg.inv(building.mass)
    a = np.zeros((8, 8))
    a[:3, 3:6] = np.eye(3)
    a[3:6, :3] = -m_inv @ building.stiffness
    a[3:6, 3:6] = -m_inv @ building.damping
    a[6, 7] = 1.0
    b = np.zeros((8, 1))
    b[3:6, 0] = m_inv @ np.array([0.0, 0.0, -shaker.moving_mass])
    b[7, 0] = 1.0
    c = np.zeros((1, 8))
    c[0, 6], c[0, 2] = 1.0, -1.0
    _, command, _ = signal.lsim(signal.StateSpace(a, b, c, np.zeros((1, 1))), acceleration, time)
    n_fft = scipy.fft.next_fast_len(4 * command.size)
    frequencies = scipy.fft.rfftfreq(n_fft, dt)
    frequencies[0] = 1e-9
    shaker_motion = h_csi(building, shaker, shaker_floor=3, frequencies=frequencies) * scipy.fft.rfft(command, n_fft)
    stroke = scipy.fft.irfft(
        (1 - h_building(building, shaker, shaker_floor=3, frequencies=frequencies)) * shaker_motion, n_fft
    )
    return command, float(np.max(np.abs(stroke)))


def test_least_squares_command_needs_twice_the_stroke(paper_problem, demands):
    least = demands["least_squares"]
    command, peak = _independent_least_squares_stroke(paper_problem)
    assert np.max(np.abs(least.command - command)) < 1e-6 * np.max(np.abs(command))
    assert least.verification.peaks["stroke_m"] == pytest.approx(peak, rel=0.01)
    assert least.binding == "stroke_m"
    assert 1.7 < least.verification.utilization["stroke_m"] < 2.4  # NOTES.md: about 0.75 m on +/-0.381 m
    # At the design limit, capacity x (1 - margin), as the constrained design's own curve.
    assert least.max_scale == pytest.approx(0.15 * 0.381 * (1 - paper_problem.design.margin) / peak, rel=0.01)
    # It ends off centre: low-frequency content costs the fit nothing (NOTES.md: about 9 cm).
    assert 0.05 < abs(least.command[-1]) < 0.15


@pytest.mark.parametrize("method", ["least_squares", "least_squares_csi", "tfm", "tfm_csi"])
def test_max_scale_is_scale_over_largest_utilisation(paper_problem, demands, method):
    demand = demands[method]
    largest = max(demand.verification.utilization.values())
    allowed = 1 - paper_problem.design.margin
    assert demand.max_scale == pytest.approx(paper_problem.scale * allowed / largest, rel=1e-6)
    # Linear in the scale: the command scaled to max_scale just reaches the design limit.
    scaled = paper_method_demands(paper_problem.at_scale(demand.max_scale))[method] if method == "tfm" else None
    if scaled is not None:
        assert max(scaled.verification.utilization.values()) == pytest.approx(allowed, rel=1e-6)


def test_csi_correction_reduces_force_demand(demands):
    # 1/H_CSI undoes the shaker's resonance near 11 Hz, where the uncorrected command overshoots.
    assert (
        demands["least_squares_csi"].verification.peaks["force_n"]
        < demands["least_squares"].verification.peaks["force_n"]
    )
    assert abs(demands["least_squares_csi"].command[-1]) < 1e-3  # brought back to centre


@pytest.fixture(scope="module")
def report(paper_problem):
    # The capacity search is what these check, every design's limits at 1 - margin (the plausible-plant margin
    # of issue 23 would design the scales where force or flow bind two or three times: tests/test_design_claims.py).
    # No scales given: the bracketing search (lsss_opt.capacity._search) finds the largest reproducible scale.
    return check_capacity(_model_only(paper_problem))


def _model_only(problem):
    return dataclasses.replace(problem, design=dataclasses.replace(problem.design, plausible_margin=False))


@pytest.mark.slow
def test_scales_given_are_the_only_scales_designed(paper_problem, report):
    # Those scales only, no search between them: the answer is the largest that passes, each point the design
    # there (the curve's designs against the search's, made at the same scales with other neighbours' seeds).
    asked = [0.3, 0.6]
    lines: list[str] = []
    only = check_capacity(_model_only(paper_problem), scales=asked, progress=lines.append)
    assert [p.scale for p in only.capacity_curve] == asked
    designed = [line for line in lines if line.startswith("  scale ")]
    assert [float(line.split()[1].rstrip(":")) for line in designed] == asked
    assert only.max_reproducible_scale == 0.3
    searched = {p.scale: p for p in report.capacity_curve}
    for point in only.capacity_curve:
        if point.scale in searched:
            assert point.nrms_max == pytest.approx(searched[point.scale].nrms_max, rel=1e-5)


@pytest.mark.slow
def test_constrained_design_reaches_a_larger_scale(report):
    least = report.methods["least_squares"]
    assert report.max_reproducible_scale is not None
    assert report.max_reproducible_scale > 5 * least.max_scale
    assert 0.15 <= report.max_reproducible_scale < 0.6
    # Bracketed to 1 %: the next scale up (within 1 %) is on the curve and fails; a few designs, not a bisection
    # from a grid (which took 13 here).
    assert sum(p.source == "design" for p in report.capacity_curve) <= 8
    above = [p for p in report.capacity_curve if p.scale > report.max_reproducible_scale]
    assert min(p.scale for p in above) <= report.max_reproducible_scale * 1.01
    assert not min(above, key=lambda p: p.scale).reproducible(report.nrms_threshold)
    assert "exceeds the shaker's stroke limit" in report.summary[0]
    # What stops it: at the first failing scale the design is verified (within every limit) but misses the
    # threshold, so fidelity stops it; the summary says so and names the limits the design sits on.
    first = min(above, key=lambda p: p.scale)
    assert first.status == "verified" and first.nrms_max > report.nrms_threshold
    assert report.stopped_by == "fidelity" and report.summary[3].startswith("Fidelity stops it: at scale")
    assert "not a capacity" not in report.summary[3]  # issue 24: it said so while naming the limits holding it back
    assert f"stays within every limit, held to the {limit_word(first.binding[0], long=True)}" in report.summary[3]
    at_best = next(p for p in report.capacity_curve if p.scale == report.max_reproducible_scale)
    assert "stroke_m" in at_best.binding
    assert f"stroke {at_best.peaks['stroke_m']:.3f} m at {at_best.peak_times['stroke_m']:.2f} s" in report.summary[3]
    for point in report.capacity_curve:  # every scale: the binding limits, each peak within its limit, and when
        assert set(point.peak_times) == {"stroke_m", "force_n", "flow_m3_s"}
        assert all(point.peaks[k] <= report.limits[k] * (1 + 1e-6) for k in point.peaks)
        margin = report.problem.design.margin
        assert set(point.binding) == {k for k, v in point.utilization.items() if v >= 1 - margin - 1e-3}


@pytest.mark.slow
def test_capacity_json_keys(report):
    data = capacity_json(report)
    assert set(data["limits"]) == {"stroke_m", "force_n", "flow_m3_s"}
    assert set(data["methods"]) == {"least_squares", "least_squares_csi", "tfm", "tfm_csi", "qp"}
    for name in ("least_squares", "least_squares_csi", "tfm", "tfm_csi"):
        assert "max_scale" in data["methods"][name]
        assert set(data["methods"][name]["utilization"]) == set(data["limits"])
    assert data["max_reproducible_scale"] == report.max_reproducible_scale
    assert data["nrms_threshold"] == 0.15
    keys = {"scale", "nrms_max", "status", "binding", "peaks", "peak_times_s", "utilization", "source"}
    assert all(set(p) == keys for p in data["capacity_curve"])
    assert data["stopped_by"] == "fidelity" and data["given_command"] is False


@pytest.mark.slow
def test_nothing_fits_is_said_plainly(paper_problem):
    # El Centro's first 6 s (its strongest) on a 1 mm stroke: what the summary says, not the record's length.
    record = paper_problem.record.resampled(paper_problem.design.time_step)
    first = from_array(record.acceleration[:601], time_step=record.time_step, unit="m/s**2", name=record.name)
    short = dataclasses.replace(paper_problem, ground_motion=first.padded(paper_problem.design.quiet_tail))
    tiny = dataclasses.replace(short, shaker=paper_problem.shaker.with_values(stroke=0.001))
    result = check_capacity(tiny, scales=[0.15])
    assert result.max_reproducible_scale is None
    (line,) = [line for line in result.summary if "Nothing fits" in line]
    assert "lsss-opt check --placements '2;3;2,3'" in line  # issue 24: where to look next


@pytest.mark.parametrize(
    ("kwargs", "field"), [({"nrms_threshold": 0.0}, "--threshold"), ({"scales": [-1.0]}, "--scales")]
)
def test_bad_arguments(paper_problem, kwargs, field):
    with pytest.raises(InputError, match=field):
        check_capacity(paper_problem, **kwargs)


@pytest.mark.slow
def test_report_html_first_screen_shows_the_summary(report, tmp_path, monkeypatch):
    import matplotlib.image

    import lsss_opt.capacity._figures as figures_module
    from lsss_opt.capacity import report_figures, report_html

    figures = report_figures(report)
    page = report_html(report, figures)
    assert "http://" not in page and "https://" not in page  # self-contained
    assert page.index('id="summary"') < page.index("<img")
    for name, data in figures.items():
        path = tmp_path / name
        path.write_bytes(data)
        height, width = matplotlib.image.imread(path).shape[:2]
        assert width > 600 and height > 300, name
    html_path = tmp_path / "report.html"
    html_path.write_text(page, encoding="utf-8")
    pixels, text = render(html_path, tmp_path)
    rows = summary_rows(pixels)
    assert rows.size > 50 and rows.max() < 800
    assert report.summary[0].split(";")[0] in text
    laid = layout(html_path, tmp_path, width=1400)  # issue 24: nothing overflows or overlaps at 1,400 px
    assert laid["document"] <= laid["window"] and not overlaps(laid["boxes"]), laid
    from lsss_opt.capacity import write_capacity_report  # issue 24: the design's writer shape, for the check

    # The writer would draw this report's figures again (the same bytes: no date in them): the ones drawn above.
    real = figures_module.report_figures
    monkeypatch.setattr(figures_module, "report_figures", lambda given: figures if given is report else real(given))
    written = write_capacity_report(report, tmp_path / "new" / "folder")
    assert written == tmp_path / "new" / "folder" / "report.html"
    again = written.read_text(encoding="utf-8")
    spectra = int(report.checked.scorecard is not None)  # the scorecard's floor response spectra, drawn by the page
    assert again.count("<img") == page.count("<img") == len(figures) + spectra
    assert report.summary[0] in html.unescape(again) and again == page


@pytest.mark.slow
def test_given_command_is_checked_not_designed(paper_problem, report):
    # The constrained design's own command, given back, checks the same; scaled by 1.1 it exceeds the stroke.
    command = report.design.command
    same = check_capacity(paper_problem, command=command, scales=[0.15])
    assert same.design is None and "qp" not in same.methods
    assert same.methods["given"].verification.peaks["stroke_m"] == pytest.approx(
        report.design.peaks["stroke_m"], rel=1e-9
    )
    assert same.command_nrms["x3"] == pytest.approx(report.design.nrms["x3"], rel=1e-6)
    bigger = check_capacity(paper_problem, command=1.1 * command, scales=[0.15])
    assert bigger.methods["given"].verification.utilization["stroke_m"] > 1.0
    assert capacity_json(bigger)["methods"]["given"]["binding"] == "stroke_m"
    assert "exceeds the stroke limit" in bigger.summary[1]


def test_a_command_within_its_limit_is_said_to_stay_within_it(tmp_path):
    """Issue 24: "least-squares command fits the shaker's oil flow limit" read as if it fits the limit; a command
    below it "stays within" it, with its largest use of the capacity."""
    from pathlib import Path

    data = Path(__file__).resolve().parents[1] / "problems" / "data" / "elcentro_1940_ns_g_dt0.02.txt"
    np.savetxt(tmp_path / "record.txt", np.loadtxt(data)[:400])
    (tmp_path / "problem.toml").write_text(
        '[building]\nmodel = "shear"\nstory_masses = [60, 50, 40]\nmass_unit = "t"\n'
        'story_stiffnesses = [120, 100, 80]\nstiffness_unit = "MN/m"\ndamping = 0.04\n'
        '[ground_motion]\nfile = "record.txt"\nformat = "two-column"\nunit = "g"\nscale = 0.002\n'
        '[shaker]\npreset = "nees-ucla"\n[design]\ntime_step = "0.02 s"\nquiet_tail = "3 s"\n'
    )
    from lsss_opt import load_problem

    report = check_capacity(load_problem(tmp_path / "problem.toml"), scales=[0.002], nrms_threshold=0.35)
    least = report.methods["least_squares"]
    use = least.verification.utilization[least.binding]
    assert use < 1
    expected = f"stays within the shaker's {limit_word(least.binding, long=True)} limit at scale 0.002"
    assert expected in report.summary[0] and f"(its largest use: {use:.2f} of capacity)" in report.summary[0]
    assert " fits the shaker's" not in report.summary[0]


@pytest.mark.slow
def test_search_points_are_the_designs_made_from_scratch(paper_problem, report, monkeypatch):
    # The curve's designs reuse the equality rows and start from a neighbour's inter-sample points; the same
    # scales designed alone, with nothing kept, give the same commands to the solver's tolerance.
    import lsss_opt.design._rows as rows
    from lsss_opt.design import design_command

    monkeypatch.setattr(rows, "_EQUALITY_CACHE_SIZE", 0)
    rows._EQUALITY_CACHE.clear()
    best = report.max_reproducible_scale
    above = min(p.scale for p in report.capacity_curve if p.scale > best)
    for scale in (best, above):
        point = next(p for p in report.capacity_curve if p.scale == scale)
        alone = design_command(_model_only(paper_problem).at_scale(scale))
        assert alone.verified
        nrms = max(value for key, value in alone.nrms.items() if key.startswith("x"))
        assert point.nrms_max == pytest.approx(nrms, rel=1e-5), scale
        for key, value in alone.utilization.items():
            assert point.utilization[key] == pytest.approx(value, abs=1e-5), (scale, key)
    assert rows._EQUALITY_CACHE == {}


def test_equality_rows_kept_are_the_rows_built(paper_problem):
    # The kept rows are the ones a fresh build gives, for the same numbers only: another record scale at the
    # same unit amplitude shares them, another time step does not.
    import lsss_opt.design._rows as rows
    from lsss_opt.design._qp import _block_scales, _state_scales
    from lsss_opt.lifted import Lifting
    from lsss_opt.model import build_design_model

    def parts(problem):
        model = build_design_model(problem)
        lifting = Lifting(model.system, 200, 4)
        state_scale = _state_scales(model, None)
        return model, lifting, state_scale, _block_scales(lifting, state_scale, model.input_scale)

    first = rows.equality_rows(*parts(paper_problem), end_at_rest=True)
    again = rows.equality_rows(*parts(paper_problem.at_scale(0.3)), end_at_rest=True)
    fresh = rows._equality_rows(*parts(paper_problem), end_at_rest=True)
    assert again[0] is first[0]
    assert (first[0] != fresh[0]).nnz == 0 and np.array_equal(first[1], fresh[1])
    coarser = dataclasses.replace(paper_problem, design=dataclasses.replace(paper_problem.design, time_step=0.02))
    other = rows.equality_rows(*parts(coarser), end_at_rest=True)
    assert other[0] is not first[0] and (other[0] != first[0]).nnz > 0
