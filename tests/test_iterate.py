"""Iterating a command on measured runs (issue 10): the virtual lab plays every
run on a plant that differs from the design model; the QP's offsets, the
alignment, the integration and every refusal are checked against it."""

from __future__ import annotations

import dataclasses
import itertools
import json
from pathlib import Path

import numpy as np
import pytest

from lsss_opt import Building, from_array
from lsss_opt.cli import main
from lsss_opt.design import (
    IterationStatus,
    design_command,
    iterate_command,
    iteration_json,
    verify_command,
    write_command_csv,
)
from lsss_opt.design._qp import build_qp, build_tracked_outputs
from lsss_opt.design.iterate._measured import FLOW_CUTOFF, estimate_flow, integrate_error, lowpass
from lsss_opt.errors import InputError
from lsss_opt.lab import Command, Plant, simulate_test
from lsss_opt.metrics import floor_errors
from lsss_opt.model import build_design_model, reference_outputs
from lsss_opt.recording import Recording, write_recording
from lsss_opt.solvers import available_solvers

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


def _short(problem, seconds=6.0, tail=2.0):
    """The paper's problem on the first seconds of its record (fast tests)."""
    dt = problem.design.time_step
    motion = from_array(problem.ground_motion.acceleration[: int(seconds / dt)], time_step=dt, unit="m/s**2")
    return dataclasses.replace(problem, ground_motion=motion.padded(tail))


def _strong_part(problem, seconds=8.0, tail=3.0):
    """The problem on its record's first ``seconds`` (El Centro's strong motion, its peak near 2 s) and
    ``tail`` of quiet, the design's quiet tail with it: the iteration's convergence tests need the strong
    shaking, not the record's coda. At x 0.3 (margin 0.05) the design's stroke 0.95, force 0.709 and flow
    0.95 of capacity are those on the first 12 s: the same limits bind."""
    short = _short(problem, seconds, tail)
    return dataclasses.replace(short, design=dataclasses.replace(short.design, quiet_tail=tail))


def true_plant(problem, *, stiffness=0.92, damping=1.5, bulk=0.75, flow_gain=0.9, delay=0.003):
    """The issue's true plant, with a 3 ms servovalve delay instead of its 5 ms.

    The paper's position loop (K_p + K_d = 1.063 V/cm) crosses over at 74 Hz on
    this plant with 91.7 degrees of phase margin without a delay: a delay margin
    of 3.45 ms (2.32 ms on the nominal model, crossover 109 Hz). With 5 ms the
    closed loop's exact characteristic roots (1 - G(s) e^{-s tau} = 0) have one at
    +53.7 1/s, 56 Hz, and the lab refuses the plant; 3 ms is the largest whole
    millisecond the loop carries (test_valve_delay_margin_is_physical)."""
    b, s = problem.building, problem.shaker
    building = Building(b.mass, b.damping * damping, b.stiffness * stiffness, "true plant")
    shaker = s.with_values(bulk_modulus=s.bulk_modulus * bulk, flow_gain=s.flow_gain * flow_gain, delay=delay)
    return Plant(building, shaker, problem.shaker_floor)


def play(
    plant, command, dt, *, level=1.0, seed=0, noise=0.02, start_delay=0.3, rate=200.0, check=True, record_command=False
):
    return simulate_test(
        plant,
        Command(level * command, dt),
        noise=noise,
        start_delay=start_delay,
        rate=rate,
        seed=seed,
        check_limits=check,
        record_command=record_command,
    )


def true_nrms(problem, plant, command, *, against="own"):
    """Floor displacement NRMS of the true plant's response (noise-free, true timing) against the
    true plant's own base-excited response (``against="own"``, the test's real goal) or the
    problem model's (``"problem"``)."""
    played = verify_command(
        plant.building, plant.shaker, command, problem.design.time_step, shaker_floor=plant.shaker_floor
    )
    source = dataclasses.replace(problem, building=plant.building) if against == "own" else problem
    design_reference = reference_outputs(source)
    n = problem.building.n_floors
    errors = floor_errors(
        design_reference[1:, :n], played.displacement[1:], design_reference[1:, 2 * n :], played.acceleration[1:]
    )
    return {key: value for key, value in errors.items() if key[0] == "x"}


@pytest.fixture(scope="module")
def short_problem(paper_problem):
    return _short(paper_problem)


@pytest.fixture(scope="module")
def short_design(short_problem):
    design = design_command(short_problem)
    assert design.verified
    return design


def test_integration_from_rest_matches_closed_form():
    dt, duration, omega = 0.01, 20.0, 2 * np.pi * 2.5
    t = np.arange(int(duration / dt) + 1) * dt
    envelope = np.sin(np.pi * t / duration) ** 2
    d_envelope = np.pi / duration * np.sin(2 * np.pi * t / duration)
    dd_envelope = 2 * (np.pi / duration) ** 2 * np.cos(2 * np.pi * t / duration)
    x = envelope * np.sin(omega * t)
    v = d_envelope * np.sin(omega * t) + envelope * omega * np.cos(omega * t)
    a = (
        dd_envelope * np.sin(omega * t)
        + 2 * d_envelope * omega * np.cos(omega * t)
        - envelope * omega**2 * np.sin(omega * t)
    )
    velocity, displacement = integrate_error(a, dt, 0.5)
    # Trapezoidal error (omega dt)^2 / 12 = 0.2 % a pass, the high-pass 0.16 % a pass.
    assert np.linalg.norm(displacement - x) / np.linalg.norm(x) < 1e-2
    assert np.linalg.norm(velocity - v) / np.linalg.norm(v) < 1e-2


def test_playback_of_some_outputs_and_integration_of_several_are_as_one_at_a_time(short_problem, short_design):
    """What the plant fit's faster playback relies on: a subset of the outputs is those outputs of the whole
    playback, and errors integrated as columns are each integrated alone."""
    from lsss_opt.design.iterate._playback import as_recorded

    model = build_design_model(short_problem)
    whole = as_recorded(model, short_design.command, 0.01)
    some = as_recorded(model, short_design.command, 0.01, ("a3", "x1", "force"))
    assert set(some) == {"a3", "x1", "force"}
    for name, values in some.items():
        assert np.allclose(values, whole[name], rtol=0, atol=1e-12 * np.max(np.abs(whole[name])))
    errors = np.column_stack([whole["a1"], whole["a3"] - 0.5 * whole["a2"]])
    velocities, displacements = integrate_error(errors, 0.01, 0.3)
    for column in range(2):
        velocity, displacement = integrate_error(errors[:, column], 0.01, 0.3)
        assert np.max(np.abs(velocities[:, column] - velocity)) <= 1e-12 * np.max(np.abs(velocity))
        assert np.max(np.abs(displacements[:, column] - displacement)) <= 1e-12 * np.max(np.abs(displacement))


def test_alignment_finds_the_recorders_start(short_problem, short_design):
    # The plant is the model: nothing but the recorder's offset (47.5 recorder samples) to find.
    plant = Plant(short_problem.building, short_problem.shaker, short_problem.shaker_floor)
    recording = play(plant, short_design.command, 0.01, start_delay=0.2375, seed=3)
    result = iterate_command(short_problem, short_design.command, recording, floors=["a1", "a2", "a3"])
    assert result.delay_estimated
    assert result.delay == pytest.approx(0.2375, abs=1e-4)
    # The update QP (step, change-smoothing and roughness penalties) is solved stage-wise by the chain's
    # first backend, as a design is, rather than skipped to a general one.
    if "hpipm" in available_solvers():
        assert result.design is not None and result.design.solver == "hpipm"
        assert result.design.tries[0].solver == "hpipm"


def test_on_its_own_model_the_update_keeps_the_design(short_problem, short_design):
    plant = Plant(short_problem.building, short_problem.shaker, short_problem.shaker_floor)
    recording = play(plant, short_design.command, 0.01, noise=0.0, seed=1)
    # Without the roughness penalty the iteration's QP is the design's (the default one
    # also smooths the design's own sample-to-sample wiggle at the start away).
    result = iterate_command(
        short_problem, short_design.command, recording, floors=["a1", "a2", "a3"], delay=0.3, roughness=0.0
    )
    # The design is already the model's optimum: the best update predicts the run's own
    # objective within the tolerance, so the iteration has converged and keeps the command.
    assert result.status is IterationStatus.CONVERGED, result.message
    assert result.playable and not result.updated and "converged" in result.message
    assert np.array_equal(result.command, short_design.command)
    assert abs(result.objective_predicted - result.objective_measured) <= 0.01 * result.objective_measured
    for key, value in short_design.nrms.items():
        if key[0] == "x":
            assert result.measured_nrms[key] == pytest.approx(value, abs=5e-3), key
            assert result.predicted_nrms[key] == pytest.approx(result.measured_nrms[key], abs=5e-3), key
    assert result.design is not None and np.array_equal(result.design.command, short_design.command)
    assert max(result.utilization.values()) <= 1.0


def test_flow_estimate_from_stroke_and_force(short_problem, short_design):
    plant = Plant(short_problem.building, short_problem.shaker, short_problem.shaker_floor)
    recording = play(plant, short_design.command, 0.01, noise=0.0, start_delay=0.0, rate=100.0)
    n = short_design.command.size
    stroke, force, flow = (recording.channel(name)[:n] for name in ("stroke", "force", "flow"))
    estimate = estimate_flow(stroke, force, short_problem.shaker, 0.01)
    # Compared in its band: the estimate is low-passed at FLOW_CUTOFF before differencing.
    in_band = lowpass(flow, 0.01, FLOW_CUTOFF, 4)
    assert np.linalg.norm(estimate - in_band) / np.linalg.norm(in_band) < 0.03


def test_iteration_qp_without_offsets_is_the_design_qp(short_problem, short_design):
    model = build_design_model(short_problem)
    reference = reference_outputs(short_problem)
    tracked = build_tracked_outputs(short_problem, model, reference)
    limits = {"stroke": 0.381, "force": 66750.0, "flow": 0.00568}
    plain = build_qp(short_problem, model, tracked, limits=limits, building_response=reference).program()
    zero = {name: np.zeros(tracked.reference.shape[0]) for name in limits}
    offset = build_qp(
        short_problem, model, tracked, limits=limits, building_response=reference, limit_offsets=zero
    ).program()
    assert (plain.P != offset.P).nnz == 0 and np.array_equal(plain.l, offset.l) and np.array_equal(plain.u, offset.u)
    shifted = build_qp(
        short_problem,
        model,
        tracked,
        limits=limits,
        building_response=reference,
        limit_offsets={"stroke": np.full(tracked.reference.shape[0], 0.01)},
    ).program()
    moved = np.flatnonzero(shifted.u != plain.u)
    assert moved.size == tracked.reference.shape[0]
    assert np.allclose(plain.u[moved] - shifted.u[moved], 0.01 / (0.381 * (1 - short_problem.design.margin)))


def test_offsets_share_the_rows_divisor_and_vanish_in_the_post_roll(short_problem):
    # The designer's unit-amplitude form: limits L / a, rows divided by the capacities
    # at a = 1. An offset o [SI] moves the bounds by o / divisor (as the rows), and
    # with N values the post-roll rows keep their bounds (verify_command takes the
    # offsets as zero there).
    model = build_design_model(short_problem)
    reference = reference_outputs(short_problem)
    tracked = build_tracked_outputs(short_problem, model, reference)
    capacities = {"stroke": 0.381, "force": 66750.0, "flow": 0.00568}
    amplitude, margin, post = 0.4, short_problem.design.margin, 7
    divisors = {name: value * (1 - margin) for name, value in capacities.items()}
    common = dict(
        limits={name: value / amplitude for name, value in capacities.items()},
        building_response=reference,
        limit_scales=divisors,
        post_steps=post,
    )
    n_steps = tracked.reference.shape[0]
    plain = build_qp(short_problem, model, tracked, **common)
    offset = np.linspace(-0.02, 0.03, n_steps)
    shifted = build_qp(short_problem, model, tracked, limit_offsets={"stroke": offset}, **common)
    a, b = plain.program(), shifted.program()
    moved = np.flatnonzero(a.u != b.u)
    assert moved.size == np.count_nonzero(offset)
    assert np.allclose(a.u[moved] - b.u[moved], offset[offset != 0] / divisors["stroke"], rtol=0, atol=1e-12)
    assert np.allclose(a.l[moved] - b.l[moved], offset[offset != 0] / divisors["stroke"], rtol=0, atol=1e-12)
    assert np.allclose(b.u[moved] + offset[offset != 0] / divisors["stroke"], 1.0 / amplitude)
    # N + P values: the post-roll rows move too.
    longer = np.concatenate([offset, np.full(post, 0.01)])
    held = build_qp(short_problem, model, tracked, limit_offsets={"stroke": longer}, **common).program()
    assert np.count_nonzero(held.u != a.u) == moved.size + post
    # Inter-sample rows: the same divisor, and the offset subtracted from the bound.
    points = [("stroke", 5, 0.5), ("force", n_steps + 3, 0.25)]
    plain.add_intersample(points)
    shifted.add_intersample(points, np.array([0.01, 500.0]))
    a, b = plain.program(), shifted.program()
    assert np.allclose(a.u[-2:] - b.u[-2:], [0.01 / divisors["stroke"], 500.0 / divisors["force"]])
    assert np.allclose(a.u[-2:], 1.0 / amplitude)
    with pytest.raises(InputError, match="limit_offsets.stroke"):
        build_qp(short_problem, model, tracked, limit_offsets={"stroke": offset[:-2]}, **common)


@pytest.mark.slow
def test_a_weak_record_is_iterated_at_unit_amplitude_in_proportion(short_problem):
    # x 0.05 and x 0.025: the designer's record amplitude a is below 1 (0.38, 0.19), so
    # the iteration's QP is built at unit amplitude from the record, the carried error,
    # the previous command and the limits all divided by a. Noise-free runs of a linear
    # plant that differs from the model: the two QPs are then the same, and the
    # updates are in proportion to the scales.
    results = []
    for scale in (0.05, 0.025):
        problem = short_problem.at_scale(scale)
        design = design_command(problem)
        assert design.verified and design.record_amplitude < 0.5
        plant = true_plant(problem)
        recording = play(plant, design.command, 0.01, noise=0.0, seed=3)
        result = iterate_command(problem, design.command, recording, floors=["a1", "a2", "a3"], delay=0.3)
        assert result.updated, result.message
        assert result.design.record_amplitude == pytest.approx(design.record_amplitude)
        assert max(result.utilization.values()) <= 1.0
        before, after = true_nrms(problem, plant, design.command), true_nrms(problem, plant, result.command)
        assert max(after.values()) < max(before.values())
        results.append(result)
    strong, weak = results
    assert np.max(np.abs(strong.command - 2.0 * weak.command)) < 1e-4 * np.max(np.abs(strong.command))


def test_a_subset_of_floors_and_a_measured_flow(short_problem, short_design):
    plant = true_plant(short_problem)
    recording = play(plant, short_design.command, 0.01, seed=5)
    result = iterate_command(
        short_problem, short_design.command, recording, floors={1: "a1", 3: "a3"}, flow="flow", delay=0.3
    )
    assert result.updated, result.message
    assert set(result.measured_nrms) == {"x1", "x3", "a1", "a3"}
    assert result.flow_source.startswith("measured")
    assert set(result.predicted_nrms) == {f"{k}{i}" for k in "xa" for i in (1, 2, 3)}
    # The run's scorecard (issue 24) covers the measured floors: the roof's story drift needs floor 2, not measured.
    data = iteration_json(result, short_problem)["scorecard"]
    measured = {entry["floor"]: entry for entry in data["measured"]["floors"]}
    assert set(measured) == {1, 3} and measured[3]["peak_drift_target_m"] is None
    ground = short_problem.ground_motion.acceleration
    for floor, entry in measured.items():
        target = result.target_acceleration[:, floor - 1] + ground  # absolute: relative plus the record's
        ratio = np.max(np.abs(result.measured_acceleration[floor])) / np.max(np.abs(target))
        assert entry["peak_acceleration_ratio"] == pytest.approx(ratio, rel=1e-9)
    drift = np.max(np.abs(result.measured_displacement[1]))
    assert measured[1]["peak_drift_reproduced_m"] == pytest.approx(drift, rel=1e-9)
    assert [entry["floor"] for entry in data["predicted"]["floors"]] == [1, 2, 3]


def test_the_iteration_takes_the_designs_backends(short_problem, short_design):
    # One choice of backends for every design (_solve.solver_chain): a setting goes to the
    # first backend of the chain that takes it (Clarabel's max_iter, past HPIPM), as
    # design_command sends it, and a setting none takes is refused with the design's words.
    plant = true_plant(short_problem)
    recording = play(plant, short_design.command, 0.01, seed=5)
    floors = ["a1", "a2", "a3"]
    with pytest.raises(InputError) as refused:
        iterate_command(short_problem, short_design.command, recording, floors=floors, not_a_setting=1)
    with pytest.raises(InputError) as designed:
        design_command(short_problem, not_a_setting=1)
    assert str(refused.value) == str(designed.value)
    design = design_command(short_problem, max_iter=400)
    result = iterate_command(
        short_problem, short_design.command, recording, floors=floors, delay=0.3, model_update=False, max_iter=400
    )
    assert result.updated, result.message
    assert result.design.solver_chain == design.solver_chain == ("clarabel",)
    assert result.design.solver == "clarabel" and result.design.solver_settings["max_iter"] == 400


# ------------------------------------------------------------------ bad input and refusals
def test_bad_input_before_any_work(short_problem, short_design):
    plant = true_plant(short_problem)
    recording = play(plant, short_design.command, 0.01, seed=2)
    floors = ["a1", "a2", "a3"]
    cut = Recording(
        time_step=recording.time_step,
        channels=recording.channels,
        units=recording.units,
        data=recording.data[: recording.n_samples // 2],
    )
    with pytest.raises(InputError, match="covers the whole command"):
        iterate_command(short_problem, short_design.command, cut, floors=floors)
    late = Recording(
        time_step=recording.time_step,
        channels=recording.channels,
        units=recording.units,
        data=recording.data[: int(0.3 * 200) + short_design.command.size * 2 - 40],
    )
    with pytest.raises(InputError, match="covers the whole command"):
        iterate_command(short_problem, short_design.command, late, floors=floors, delay=0.3)
    with pytest.raises(InputError, match="'a9'"):
        iterate_command(short_problem, short_design.command, recording, floors=["a1", "a2", "a9"])
    with pytest.raises(InputError, match="expected a displacement channel"):
        iterate_command(short_problem, short_design.command, recording, floors=floors, stroke="force", force="flow")
    with pytest.raises(InputError, match="floors"):
        iterate_command(short_problem, short_design.command, recording, floors=["a1", "a2"])
    with pytest.raises(InputError, match="command"):
        iterate_command(short_problem, short_design.command[:-5], recording, floors=floors)
    with pytest.raises(InputError, match="run_scale"):
        iterate_command(short_problem, short_design.command, recording, floors=floors, run_scale=1.5)


def test_a_run_over_a_limit_is_refused(short_problem, short_design):
    plant = true_plant(short_problem)
    recording = play(plant, short_design.command, 0.01, level=1.15, seed=4, check=False)
    result = iterate_command(short_problem, 1.15 * short_design.command, recording, floors=["a1", "a2", "a3"])
    assert result.status is IterationStatus.RUN_EXCEEDED
    assert "stroke (channel 'stroke')" in result.message and " m > 0.381 m" in result.message  # words, units
    assert result.command.size == 0
    # Issue 24: its report (the API writes one for a refused run too) shows the overload in red, in metres.
    from lsss_opt.design import iteration_html

    page = iteration_html(result, short_problem)
    stroke = f"{result.measured_peaks['stroke_m']:.3f}"
    assert f'<td class="over">{stroke}</td>' in page and "The measured run went over a capacity: stroke" in page


def _write_run(tmp_path, problem, design, recording, name="run0"):
    folder = tmp_path / name
    folder.mkdir()
    (folder / "command.csv").write_text(write_command_csv(design))
    write_recording(recording, folder / "recording.csv")
    return folder


def _problem_file(tmp_path, seconds=12.0):
    """The paper's problem file on the first ``seconds`` of its record (El Centro's strong motion), written beside."""
    source = (PROBLEMS / "yu2005_elcentro.toml").read_text()
    record = PROBLEMS / "data" / "elcentro_1940_ns_g_dt0.02.txt"
    lines = [line for line in record.read_text().splitlines() if line.strip() and float(line.split()[0]) <= seconds]
    (tmp_path / record.name).write_text("\n".join(lines) + "\n")
    path = tmp_path / "problem.toml"
    path.write_text(source.replace('file = "data/', f'file = "{tmp_path.as_posix()}/'))
    return path


@pytest.mark.slow
def test_cli_writes_the_next_command_and_refuses_cleanly(tmp_path, capsys):
    from lsss_opt import load_problem

    problem_path = _problem_file(tmp_path, seconds=8.0)
    paper_problem = load_problem(problem_path)
    design = design_command(paper_problem)
    plant = true_plant(paper_problem)
    run = _write_run(tmp_path, paper_problem, design, play(plant, design.command, 0.01, seed=7))
    out = tmp_path / "iteration1"
    args = [
        "iterate",
        str(problem_path),
        "--command",
        str(run / "command.csv"),
        "--measured",
        str(run / "recording.csv"),
        "--floors",
        "a1,a2,a3",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(args) == 0
    report = json.loads((out / "iteration.json").read_text())
    assert report["iteration"] == 1
    assert report["delay_s"] == pytest.approx(0.3, abs=2e-3)
    assert set(report["measured_nrms"]) >= {"x1", "x2", "x3", "a1", "a2", "a3"}
    assert max(report["predicted_nrms"][f"x{i}"] for i in (1, 2, 3)) < max(
        report["measured_nrms"][f"x{i}"] for i in (1, 2, 3)
    )
    assert all(0 < report["utilization"][key] <= 1.0 for key in ("stroke_m", "force_n", "flow_m3_s"))
    page = (out / "report.html").read_text()
    assert "data:image/png;base64," in page and "<script" not in page
    header = (out / "command.csv").read_text().splitlines()[0]
    assert header == "time_s,xc_m,xsa_m,xs_m,force_n,flow_m3_s"
    # Issue 24: the design report's units, not raw keys; each floor desired against measured; the error's
    # spectrum in iteration.json; the next command as run 2's drive, sample for sample.
    assert "<td>force [kN]</td>" in page and "<td>flow [lpm]</td>" in page and "force_n" not in page
    assert "desired against measured" in page and "error spectra, run by run" in page
    from browser_helpers import layout, overlaps

    laid = layout(out / "report.html", tmp_path, width=1400)  # the new figures fit at 1,400 px, none overlapping
    assert laid["document"] <= laid["window"] and not overlaps(laid["boxes"]), laid
    spectra = report["error_spectra"]
    assert {"a1", "a2", "a3"} <= set(spectra) and len(spectra["a3"]) == len(spectra["frequencies_hz"]) > 10
    import rpc3

    channels, _ = rpc3.read(str(out / "drive_002.drv"))
    played = np.loadtxt(out / "command.csv", delimiter=",", skiprows=1)[:, 1]
    np.testing.assert_allclose(np.asarray(channels[0].data, dtype=float), played, rtol=1e-6, atol=1e-9)

    # A command file at another time step: exit 2, nothing written.
    wrong = tmp_path / "wrong"
    wrong.mkdir()
    lines = (run / "command.csv").read_text().splitlines()
    rows = [lines[0]] + [f"{2 * float(r.split(',')[0]):.10g}," + r.split(",", 1)[1] for r in lines[1:]]
    (wrong / "command.csv").write_text("\n".join(rows) + "\n")
    bad_out = tmp_path / "bad"
    assert main([*args[:3], str(wrong / "command.csv"), *args[4:9], str(bad_out), "--quiet"]) == 2
    assert "time step" in capsys.readouterr().err
    assert not bad_out.exists()
    # A missing channel: exit 2, nothing written.
    assert main([*args[:7], "a1,a2,roof", "--out", str(bad_out), "--quiet"]) == 2
    assert "'roof'" in capsys.readouterr().err and not bad_out.exists()
    # A run over a limit: exit 3 with the reason, nothing written.
    over = _write_run(
        tmp_path, paper_problem, design, play(plant, design.command, 0.01, level=1.15, seed=8, check=False), "over"
    )
    assert main([*args[:5], str(over / "recording.csv"), *args[6:9], str(bad_out), "--quiet"]) == 3
    assert "exceeded a limit" in capsys.readouterr().err and not bad_out.exists()
    # The next iteration numbers itself and draws the history.
    second = tmp_path / "iteration2"
    recording = play(plant, np.loadtxt(out / "command.csv", delimiter=",", skiprows=1)[:, 1], 0.01, seed=9)
    write_recording(recording, out / "recording.csv")
    assert (
        main(
            [
                *args[:3],
                str(out / "command.csv"),
                "--measured",
                str(out / "recording.csv"),
                *args[6:9],
                str(second),
                "--history",
                str(out),
                "--no-model-update",  # the numbering and the history are checked here; the fit above
                "--quiet",
            ]
        )
        == 0
    )
    assert json.loads((second / "iteration.json").read_text())["iteration"] == 2
    assert "NRMS history" in (second / "report.html").read_text()
    assert sorted(path.name for path in second.glob("drive_*")) == ["drive_003.drv"]  # versioned by run


# ------------------------------------------------------------------ the loop on the virtual lab
def _reference_design(problem, plant):
    """What a design made on the true plant reaches: its floor displacement
    NRMS on its own model and target. The designer cannot solve with the valve
    delay's Padé states (Clarabel and PIQP stop short of an optimum), so this
    design drops the delay."""
    truth = dataclasses.replace(problem, building=plant.building, shaker=plant.shaker.with_values(delay=0.0))
    design = design_command(truth)
    assert design.verified, design.message
    return {key: value for key, value in design.nrms.items() if key[0] == "x"}


def _loop(
    problem,
    plant,
    command,
    *,
    updates,
    first_level=1.0,
    delay=None,
    seed=0,
    flow=None,
    command_channel=None,
    per_floor=False,
    floors=("a1", "a2", "a3"),
    **play_settings,
):
    """Play and update ``updates`` times; every run on the lab with its limit
    check on (a run over a capacity raises). Returns the true largest floor
    NRMS of every full-scale run (every floor's with ``per_floor``) and the results."""
    dt = problem.design.time_step
    level = first_level
    history, results = [], []
    for k in range(updates + 1):
        recording = play(
            plant, command, dt, level=level, seed=seed + k, record_command=command_channel is not None, **play_settings
        )
        if level == 1.0:
            truth = true_nrms(problem, plant, command)
            history.append(truth if per_floor else max(truth.values()))
        if k == updates:
            break
        result = iterate_command(
            problem,
            command,
            recording,
            floors=list(floors),
            flow=flow,
            command_channel=command_channel,
            run_scale=level,
            delay=delay,
            iteration=k + 1,
        )
        assert result.playable, result.message
        results.append(result)
        command, level = result.command, 1.0
    return history, results


#: Run-to-run spread of the largest floor NRMS once an iteration has settled
#: (sensor noise, the re-estimated plant): a settled run may sit this much above
#: the one before it.
SETTLED = 0.003


def _falls_then_settles(history):
    """Each run's largest floor NRMS is below the one before, or within
    ``SETTLED`` of the last run's (the iteration has settled there)."""
    settled = history[-1] + SETTLED
    return all(later < earlier or max(earlier, later) <= settled for earlier, later in itertools.pairwise(history))


_CONVERGING: dict = {}


def _converging_case(paper_problem, scale, margin):
    """The problem at ``scale`` and ``margin``, its true plant, its design and the design on the true plant:
    computed once for the cases that share them (the two alignments at x 0.15)."""
    if (scale, margin) not in _CONVERGING:
        problem = _strong_part(paper_problem).at_scale(scale)
        problem = dataclasses.replace(problem, design=dataclasses.replace(problem.design, margin=margin))
        plant = true_plant(problem)
        design = design_command(problem)
        assert design.verified
        _CONVERGING[scale, margin] = problem, plant, design, _reference_design(problem, plant)
    return _CONVERGING[scale, margin]


@pytest.mark.slow
@pytest.mark.parametrize(
    "scale, first_level, flow, margin, command_channel",
    [(0.15, 1.0, None, 0.02, None), (0.3, 0.5, "flow", 0.05, None), (0.15, 1.0, None, 0.02, "command")],
)
def test_paper_example_converges_on_a_plant_that_differs(
    paper_problem, scale, first_level, flow, margin, command_channel
):
    # Where every limit binds (x 0.3), the model's predicted change missed the
    # true plant's by a few per cent of a peak before the plant was re-estimated
    # (2 % of margin let the true flow reach 1.012 of capacity): this case keeps 5 %.
    problem, plant, design, best = _converging_case(paper_problem, scale, margin)
    floors, results = _loop(
        problem,
        plant,
        design.command,
        updates=3,
        first_level=first_level,
        flow=flow,
        command_channel=command_channel,
        per_floor=True,
    )
    if first_level < 1.0:  # the design's first run was a trial: its full-scale truth heads the history
        floors.insert(0, true_nrms(problem, plant, design.command))
    history = [max(run.values()) for run in floors]
    print(f"x{scale} ({command_channel or 'stroke'} alignment); design on the true plant {best}")
    for k, run in enumerate(floors):
        print(f"  run {k}: " + ", ".join(f"{key} {value:.4f}" for key, value in run.items()))
    print("  delays", [round(r.delay, 5) for r in results])
    # Against the building's own response the design scored 0.17-0.18 (0.44 against the problem
    # model's): one update reaches a design on the true plant within 0.02.
    assert history[1] <= max(best.values()) + 0.02
    assert _falls_then_settles(history), history
    for key, value in floors[-1].items():
        assert value <= best[key] + 0.02, key
    for result in results:
        assert result.delay == pytest.approx(0.3, abs=1.5e-3)
        assert max(result.utilization.values()) <= 1.0
        assert result.plant_fit is not None and result.plant_fit.used


@pytest.mark.slow
def test_a_quarter_scale_trial_is_worth_a_full_scale_run(paper_problem):
    problem = _strong_part(paper_problem)
    plant = true_plant(problem)
    design = design_command(problem)
    trial, _ = _loop(problem, plant, design.command, updates=1, first_level=0.25, seed=10)
    full, _ = _loop(problem, plant, design.command, updates=1, first_level=1.0, seed=20)
    print(
        f"after one update: from a 25 % trial {trial[-1]:.4f}, from a full-scale run {full[-1]:.4f}"
        f" (run 0 {full[0]:.4f})"
    )
    assert trial[-1] <= full[-1] + 0.01
    assert trial[-1] < 0.75 * full[0]


@pytest.mark.slow
def test_an_update_that_predicts_a_larger_error_is_refused(short_problem):
    # A command designed with no margin, played on its own model: the run is within
    # the capacities, but holding the next one to 2 % below them costs fidelity.
    bare = dataclasses.replace(short_problem, design=dataclasses.replace(short_problem.design, margin=0.0))
    design = design_command(bare)
    assert design.verified and max(design.utilization.values()) > 0.995
    plant = Plant(short_problem.building, short_problem.shaker, short_problem.shaker_floor)
    recording = play(plant, design.command, 0.01, noise=0.0, seed=6, check=False)
    floors = ["a1", "a2", "a3"]
    strict = iterate_command(short_problem, design.command, recording, floors=floors, delay=0.3, converged_tolerance=0)
    assert strict.status is IterationStatus.WORSE, strict.message
    assert strict.objective_predicted > strict.objective_measured
    assert strict.command.size == 0 and strict.design is None
    # Within the default tolerance the cost is no reason to refuse, and the previous command breaks
    # the margin (its stroke measured at capacity): the update restoring the margin is taken.
    result = iterate_command(short_problem, design.command, recording, floors=floors, delay=0.3)
    assert result.status is IterationStatus.UPDATED, result.message
    assert result.objective_predicted <= result.objective_measured * 1.01
    assert max(result.utilization.values()) <= 1 - short_problem.design.margin + 1e-6


# ------------------------------------------------------------------ the plant re-estimated from a run
def test_the_plant_is_re_estimated_from_a_run(short_problem, short_design):
    # The true plant's modes are 4.1 % low (story stiffnesses -8 %) and 1.5 x as
    # damped, its bulk modulus 25 % and flow gain 10 % low; the fit sees 8 s of a
    # noisy run and the design model's structure (no valve delay).
    plant = true_plant(short_problem)
    recording = play(plant, short_design.command, 0.01, seed=5)
    result = iterate_command(short_problem, short_design.command, recording, floors=["a1", "a2", "a3"], delay=0.3)
    assert result.updated, result.message
    fit = result.plant_fit
    assert fit.used and fit.misfit_fitted < 0.01 * fit.misfit_nominal
    truth = plant.building.modal_properties()
    for i in range(3):
        assert fit.parameters[f"f{i + 1}_hz"] == pytest.approx(truth.frequencies[i], rel=0.006)
        assert fit.parameters[f"zeta{i + 1}"] == pytest.approx(truth.damping_ratios[i], rel=0.06)
    assert fit.parameters["bulk_modulus_pa"] == pytest.approx(plant.shaker.bulk_modulus, rel=0.05)
    assert fit.parameters["flow_gain_m3_s_v"] == pytest.approx(plant.shaker.flow_gain, rel=0.03)
    assert fit.nominal["f1_hz"] == pytest.approx(2.85)
    # The carried error is what the estimate leaves: far smaller than the nominal model's.
    nominal = iterate_command(
        short_problem, short_design.command, recording, floors=["a1", "a2", "a3"], delay=0.3, model_update=False
    )
    assert nominal.plant_fit is None
    for floor in (1, 2, 3):
        key = f"x{floor}"
        assert np.std(result.model_error[key]) < 0.2 * np.std(nominal.model_error[key]), key


def test_alignment_on_a_recorded_command_channel(short_problem, short_design):
    # Aligned on the stroke, the recorder's start takes the true actuator's extra lag
    # (lower flow gain, valve delay) with it; on the recorded command it does not.
    plant = true_plant(short_problem)
    recording = play(plant, short_design.command, 0.01, seed=8, record_command=True)
    floors = ["a1", "a2", "a3"]
    # (The start is found before the plant is re-estimated: no fit needed here.)
    on_command = iterate_command(
        short_problem, short_design.command, recording, floors=floors, command_channel="command", model_update=False
    )
    on_stroke = iterate_command(short_problem, short_design.command, recording, floors=floors, model_update=False)
    assert on_command.delay == pytest.approx(0.3, abs=3e-4)
    assert on_stroke.delay - 0.3 > 4e-4
    with pytest.raises(InputError, match="'drive'"):
        iterate_command(short_problem, short_design.command, recording, floors=floors, command_channel="drive")
    with pytest.raises(InputError, match="expected a displacement channel"):
        iterate_command(short_problem, short_design.command, recording, floors=floors, command_channel="flow")
    with pytest.raises(InputError, match="as a measured quantity"):
        iterate_command(short_problem, short_design.command, recording, floors=floors, command_channel="a1")


def test_valve_delay_margin_is_physical(paper_problem):
    # The paper's loop broken at the servovalve: G(s) from the valve's flow back to
    # itself with the delay taken out (the lab's own construction, Eq. 33), the
    # closed loop's characteristic equation 1 - G(s) exp(-s tau) = 0 solved exactly
    # (Newton from the Padé-8 model's eigenvalues).
    from lsss_opt.csi import coupled_model

    def loop(building, shaker):
        model = coupled_model(building, shaker.with_values(delay=0.0), shaker_floor=3)
        stiffness = 4 * shaker.bulk_modulus * shaker.piston_area / shaker.volume
        flow_row = model.c[model.output("flow")]
        force = model.state_names.index("force")
        a_open = model.a.copy()
        a_open[force] -= stiffness * flow_row
        b = np.zeros(a_open.shape[0])
        b[force] = stiffness
        identity = np.eye(a_open.shape[0])
        return lambda s: flow_row @ np.linalg.solve(s * identity - a_open, b)

    def rightmost_root(building, shaker, tau):
        gain = loop(building, shaker)
        eigenvalues = np.linalg.eigvals(coupled_model(building, shaker.with_values(delay=tau), shaker_floor=3).a)
        roots = []
        for s in sorted(eigenvalues, key=lambda z: -z.real)[:6]:
            for _ in range(60):
                f = 1 - gain(s) * np.exp(-s * tau)
                h = 1e-6 * max(1.0, abs(s))
                s = s - f * h / ((1 - gain(s + h) * np.exp(-(s + h) * tau)) - f)
            if abs(1 - gain(s) * np.exp(-s * tau)) < 1e-8:
                roots.append(s)
        return max(roots, key=lambda z: z.real)

    def delay_margin(building, shaker):
        gain = loop(building, shaker)
        omega = np.logspace(np.log10(2 * np.pi * 30), np.log10(2 * np.pi * 300), 4000)
        magnitude = np.array([abs(gain(1j * w)) for w in omega])
        crossing = omega[np.flatnonzero(np.diff(np.sign(magnitude - 1)))[-1]]
        phase_margin = np.pi + np.angle(-gain(1j * crossing))
        return (phase_margin % (2 * np.pi)) / crossing

    plant = true_plant(paper_problem, delay=0.0)
    margin = delay_margin(plant.building, plant.shaker)
    assert 0.0034 < margin < 0.0035
    assert 0.0023 < delay_margin(paper_problem.building, paper_problem.shaker) < 0.0024
    assert rightmost_root(plant.building, plant.shaker, 0.003).real < 0
    unstable = rightmost_root(plant.building, plant.shaker, 0.005)
    assert unstable.real > 40 and 50 < abs(unstable.imag) / (2 * np.pi) < 65
    # The lab agrees: 3 ms plays, 5 ms is refused as unstable.
    command = Command(np.zeros(50), 0.01)
    simulate_test(true_plant(paper_problem), command, noise=0.0)
    with pytest.raises(InputError, match="unstable"):
        simulate_test(true_plant(paper_problem, delay=0.005), command, noise=0.0)


# ------------------------------------------------------------------ a plant and record the tests were not tuned to
UNTUNED = """
title = "5-story shear frame, Loma Prieta 1989 Treasure Island 000"
[building]
model = "shear"
story_masses = [40, 38, 36, 34, 30]
mass_unit = "t"
story_stiffnesses = [70, 64, 58, 50, 42]
stiffness_unit = "MN/m"
damping = 0.03
[ground_motion]
file = "{record}"
format = "at2"
scale = 0.1
[shaker]
preset = "nees-ucla"
[design]
time_step = "0.01 s"
quiet_tail = "5 s"
"""


@pytest.mark.slow
def test_a_building_and_record_the_tests_were_not_tuned_to(tmp_path):
    # A 5-story shear frame with the shaker on its roof, the PEER Loma Prieta record
    # (2-22 s), and a true plant whose story stiffnesses change unevenly (-12 % to
    # +3 %: the mode shapes change too, which the re-estimate does not model), 4.5 %
    # damping, bulk modulus -20 %, flow gain -7 %, a 2.5 ms valve delay; 3 % noise,
    # the recorder 0.45 s early at 250 Hz.
    from lsss_opt import load_problem

    path = tmp_path / "untuned.toml"
    path.write_text(UNTUNED.format(record=(PROBLEMS / "data" / "RSN808_LOMAP_TRI000.AT2").as_posix()))
    problem = load_problem(path)
    dt = problem.design.time_step
    motion = from_array(problem.ground_motion.acceleration[int(2 / dt) : int(22 / dt)], time_step=dt, unit="m/s**2")
    problem = dataclasses.replace(problem, ground_motion=motion.padded(4.0))
    springs = np.array([70, 64, 58, 50, 42]) * 1e6 * (1 + np.array([-0.12, -0.04, 0.03, -0.09, -0.06]))
    stiffness = np.diag(springs + np.append(springs[1:], 0.0)) - np.diag(springs[1:], 1) - np.diag(springs[1:], -1)
    building = Building.from_matrices(problem.building.mass, stiffness, damping_ratios=0.045)
    s = problem.shaker
    plant = Plant(
        building,
        s.with_values(bulk_modulus=0.8 * s.bulk_modulus, flow_gain=0.93 * s.flow_gain, delay=0.0025),
        problem.shaker_floor,
    )
    design = design_command(problem)
    assert design.verified and max(design.utilization.values()) > 0.9
    floors = [f"a{i}" for i in range(1, 6)]
    runs, results = _loop(
        problem,
        plant,
        design.command,
        updates=2,
        seed=40,
        floors=floors,
        per_floor=True,
        noise=0.03,
        start_delay=0.45,
        rate=250.0,
    )
    history = [max(run.values()) for run in runs]
    best = max(_reference_design(problem, plant).values())
    print("untuned: true largest floor NRMS by run", np.round(history, 4), "design on the true plant", best)
    assert history[1] <= best + 0.02
    assert _falls_then_settles(history), history
    assert history[-1] < best + 0.02
    for result in results:
        assert result.plant_fit.used and max(result.utilization.values()) <= 1.0


def test_error_band_rms_is_parseval_and_a_sine_sits_in_its_band():
    """The iteration's error spectra (third-octave band RMS): a sine of amplitude A puts A / sqrt(2) in the band
    holding its frequency and next to nothing elsewhere; any signal's bands add in quadrature to its RMS."""
    from lsss_opt.design.iterate._overlays import band_rms

    step = 0.01
    time = np.arange(4096) * step
    frequency = 100 / (4096 * step)  # on a DFT bin: no leakage
    centres, rms = band_rms(0.3 * np.sin(2 * np.pi * frequency * time) + 0.1, step)
    home = int(np.argmin(np.abs(np.log(centres / frequency))))
    assert rms[home] == pytest.approx(0.3 / np.sqrt(2), rel=1e-9)
    assert np.sqrt(np.sum(np.delete(rms, home) ** 2)) < 1e-9
    noise = np.random.default_rng(3).standard_normal(3001)
    centres, rms = band_rms(noise, step)
    assert np.sqrt(np.sum(rms**2)) == pytest.approx(np.std(noise), rel=1e-12)
    assert centres[0] < 6 / (3001 * step) and centres[-1] < 50.0 and np.all(np.diff(centres) > 0)
    assert np.all(rms > 0)  # every band holds a bin: no empty band drawn as a hole in the spectrum
