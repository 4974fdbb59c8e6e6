"""Issue 12: the designer never gives up on a playable problem, its numbers do not
depend on the record's scale, its default command is smooth, the limits hold over
the post-roll, and a problem too large for memory is refused before any work."""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path

import numpy as np
import pytest

from lsss_opt import from_array
from lsss_opt.bench import fuzz_case
from lsss_opt.design import DEFAULT_CHAIN, design_command, design_report, verify_command
from lsss_opt.errors import InputError
from lsss_opt.solvers import available_solvers

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
#: The bundled example's displacement NRMS before the smoothing term (issue 12).
NRMS_BEFORE = {"x1": 0.0721, "x2": 0.0190, "x3": 0.0765}


def _with_design(problem, **changes):
    return dataclasses.replace(problem, design=dataclasses.replace(problem.design, **changes))


def _short(problem, seconds, tail=2.0):
    """The problem's record cut to its first ``seconds`` and a ``tail`` of quiet."""
    record = problem.record.resampled(problem.design.time_step)
    samples = record.acceleration[: int(seconds / record.time_step) + 1]
    motion = from_array(samples, time_step=record.time_step, unit="m/s**2", name=record.name).padded(tail)
    return dataclasses.replace(_with_design(problem, quiet_tail=tail), ground_motion=motion)


def _independent_peaks(problem, command):
    """Stroke, force and flow peaks from a playback of our own at 8x the design step."""
    check = verify_command(
        problem.building,
        problem.shaker,
        command,
        problem.design.time_step,
        shaker_floor=problem.shaker_floor,
        fine_factor=8,
        post_roll=problem.design.post_roll,
        pade_order=problem.design.pade_order,
    )
    return check.utilization


@pytest.fixture(scope="module")
def paper_default(paper_problem):
    return design_command(paper_problem)


# ----------------------------------------------------------------- smooth commands
def test_default_command_has_little_force_above_25_hz(paper_default):
    content = paper_default.force_content
    assert paper_default.verified
    assert content["frequency_hz"] == 25.0
    assert content["record"] < 0.05  # 25 % before the smoothing term
    assert content["worst_window"] < 0.15  # 96 % before, in the first second


def test_default_command_starts_gently(paper_default):
    content = paper_default.force_content
    force = np.abs(paper_default.verification.force)
    first = force[:101]
    assert content["peak_first_second_n"] == pytest.approx(first.max())
    assert first.max() <= force[101:].max()  # 45 kN against 22 kN before
    # The command no longer alternates sign at the Nyquist rate at the start.
    steps = np.diff(paper_default.command[:10])
    assert np.all(np.sign(steps[:-1]) == np.sign(steps[1:]))


def test_smoothing_costs_under_0005_of_displacement_nrms(paper_default):
    for floor, before in NRMS_BEFORE.items():
        assert abs(paper_default.nrms[floor] - before) < 0.005, floor


def test_design_json_reports_force_content_and_every_try(paper_problem, paper_default):
    report = json.loads(json.dumps(design_report(paper_default, paper_problem)))
    assert report["force_content"]["frequency_hz"] == 25.0
    assert report["force_content"]["record"] == pytest.approx(paper_default.force_content["record"])
    assert report["solver_chain"] == [s for s in DEFAULT_CHAIN if s in available_solvers()]
    assert len(report["solver_tries"]) == len(paper_default.tries) >= paper_default.refinements + 1
    assert report["solver_tries"][-1]["confirmed"] is True
    assert {"solver", "raw_status", "iterations", "setup_time_s", "solve_time_s"} <= set(report["solver_tries"][0])
    assert report["smoothing"] == 0.01


def test_command_rate_bound_is_held(paper_problem, paper_default):
    natural = float(np.max(np.abs(np.diff(paper_default.command)))) / paper_problem.design.time_step
    limit = 0.6 * natural
    problem = _with_design(_short(paper_problem, 8.0), command_rate_limit=limit)
    design = design_command(problem)
    assert design.verified, design.message
    rate = np.max(np.abs(np.diff(design.command))) / problem.design.time_step
    assert rate <= limit * (1 - problem.design.margin) * (1 + 1e-6)


def test_command_rate_bound_needs_csi():
    from lsss_opt.problem import problem_from_mapping

    data = {
        "building": {"model": "shear", "story_masses": [50.0], "mass_unit": "t", "story_stiffnesses": [20.0],
                     "stiffness_unit": "MN/m", "damping": 0.05},
        "ground_motion": {"file": "data/elcentro_1940_ns_g_dt0.02.txt", "format": "two-column", "unit": "g"},
        "shaker": {"preset": "nees-ucla"},
        "design": {"time_step": "0.01 s", "csi": False, "command_rate_limit": "0.5 m/s"},
    }  # fmt: skip
    with pytest.raises(InputError, match="design.command_rate_limit"):
        problem_from_mapping(data, base_dir=PROBLEMS)
    data["design"] = {"time_step": "0.01 s", "command_rate_limit": "-1 m/s"}
    with pytest.raises(InputError, match="design.command_rate_limit"):
        problem_from_mapping(data, base_dir=PROBLEMS)
    data["design"] = {"time_step": "0.01 s", "smoothing": -1.0}
    with pytest.raises(InputError, match="design.smoothing"):
        problem_from_mapping(data, base_dir=PROBLEMS)


# ----------------------------------------------------------------- the fallback chain
def test_a_backend_that_gives_up_hands_over_to_the_next(paper_problem, monkeypatch):
    pytest.importorskip("piqp")
    import lsss_opt.design._solve as solve

    real = solve.attempts
    # Clarabel stopped after 2 iterations whatever it tries: it gives up, PIQP takes over.
    monkeypatch.setattr(
        solve, "attempts", lambda name, settings: [{"max_iter": 2}] if name == "clarabel" else real(name, settings)
    )
    monkeypatch.setattr(solve, "DEFAULT_CHAIN", ["clarabel", "piqp", "osqp"])
    lines: list[str] = []
    design = design_command(_short(paper_problem, 6.0), progress=lines.append)
    assert design.verified, design.message
    assert design.solver == "piqp"
    assert design.tries[0].solver == "clarabel" and not design.tries[0].confirmed
    assert design.tries[0].raw_status == "MaxIterations"
    assert all(t.solver == "piqp" for t in design.tries[1:])  # not tried again in later rounds
    assert any("clarabel gave no confirmed optimum: trying piqp" in line for line in lines)


def test_a_named_solver_is_tried_alone(paper_problem):
    design = design_command(_short(paper_problem, 6.0), solver="clarabel", max_iter=3)
    assert not design.verified
    assert design.solver_chain == ("clarabel",)
    assert {t.solver for t in design.tries} == {"clarabel"}


def test_settings_without_a_solver_are_the_first_backends_alone(paper_problem):
    design = design_command(_short(paper_problem, 6.0), max_iter=3)  # Clarabel's (and OSQP's) name
    assert not design.verified
    assert design.solver_chain == ("clarabel",)


@pytest.fixture(scope="module")
def fuzz_family():
    """The seeded random family's cases and their checked designs, each made once for this module: the subset
    below and the forty share them (the same seeds give the same problems and designs)."""
    cache: dict = {}
    cases: dict = {}
    checked: dict = {}

    def case(index):
        if index not in cases:
            cases[index] = fuzz_case(12, index, PROBLEMS, _cache=cache)
        return cases[index]

    def design_checked(index):
        """Problem ``index`` designed with the default settings, asserted verified and within its limits in an
        independent, finer playback."""
        if index not in checked:
            problem = case(index)
            design = design_command(problem.problem)
            assert design.verified, f"{problem.name}: {design.message}"
            peak = max(_independent_peaks(problem.problem, design.command).values())
            assert peak <= 1 + 1e-4, problem.name
            checked[index] = design
        return checked[index]

    return case, design_checked


def test_fuzz_subset_verified_and_safe(fuzz_family):
    """Eight problems of the seeded random family (the smallest of its first 30):
    every one verified with the default settings, every command within its limits
    in an independent, finer playback."""
    case, design_checked = fuzz_family
    indices = sorted(range(30), key=lambda i: case(i).problem.ground_motion.n_samples * case(i).n_stories)
    scales = []
    for index in indices[:8]:
        design_checked(index)
        scales.append(case(index).scale / case(index).capacity_scale)
    assert min(scales) < 0.1 and max(scales) > 1.0  # weak and over-capacity records both


@pytest.mark.slow
def test_fuzz_family_40_verified_and_safe(fuzz_family):
    _, design_checked = fuzz_family
    for index in range(40):
        design_checked(index)


# ----------------------------------------------------------------- scale invariance
@pytest.mark.slow
def test_verified_at_every_scale_and_proportional_where_no_limit_binds(paper_problem):
    problem = _short(paper_problem, 4.0)  # El Centro's first 4 s (its peak near 2 s) and 2 s of quiet
    designs = {}
    # Eight decades, 1e-4 to 1e4: every other one, and 0.1 too (near where the limits start to bind).
    for exponent in (-4, -2, -1, 0, 2, 4):
        scale = 10.0**exponent
        design = design_command(problem.at_scale(scale))
        assert design.verified, f"scale {scale:g}: {design.message}"
        designs[scale] = design
    reference = designs[1e-4]
    free = [s for s, d in designs.items() if max(d.utilization.values()) < 0.97 and not d.active]
    assert {1e-4, 1e-2} <= set(free)
    for scale in free:
        ratio = designs[scale].command / scale - reference.command / 1e-4
        assert np.max(np.abs(ratio)) <= 1e-6 * np.max(np.abs(reference.command / 1e-4)), scale
    # Far over capacity the command is set by the limits: some limit binds at its design limit (lowered where
    # the sensitivity table finds a plausible plant over the capacity: issue 23).
    far = designs[1e4]
    assert max(far.utilization[key] / (far.design_limits[key] / far.limits[key]) for key in far.limits) > 0.99


def test_weak_records_give_proportional_commands(paper_problem):
    problem = _short(paper_problem, 5.0)
    small = design_command(problem.at_scale(1e-3))
    smaller = design_command(problem.at_scale(1e-4))
    assert small.verified and smaller.verified
    assert small.record_amplitude == pytest.approx(10 * smaller.record_amplitude, rel=1e-12)
    scale = np.max(np.abs(small.command))
    assert np.max(np.abs(small.command - 10 * smaller.command)) <= 1e-6 * scale


# ----------------------------------------------------------------- the post-roll
def test_limits_hold_over_the_post_roll(paper_problem):
    """A light, lightly damped one-story building, a 5 kN shaker and a record cut
    off at its strongest (no quiet tail): the building is still swinging when the
    command ends at rest, and its free vibration drives the shaker in the
    post-roll. The QP holds the limits there too."""
    from lsss_opt import Building
    from lsss_opt.problem import TrackingWeights

    mass, period = 10e3, 0.25
    building = Building.from_shear([mass], [mass * (2 * np.pi / period) ** 2], 0.01)
    record = paper_problem.record.resampled(0.01)
    motion = from_array(record.acceleration[:301], time_step=0.01, unit="m/s**2", name="first 3 s").scaled(5.0)
    weights = TrackingWeights(displacement=(1.0,), velocity=(0.0,), acceleration=(0.0,), drift=(0.0,))
    problem = dataclasses.replace(
        _with_design(paper_problem, quiet_tail=0.0, weights=weights, post_roll=2.0),
        building=building,
        shaker=paper_problem.shaker.with_values(force=5e3),
        shaker_floor=1,
        ground_motion=motion,
    )
    design = design_command(problem)
    assert design.verified, design.message
    assert max(_independent_peaks(problem, design.command).values()) <= 1 + 1e-4
    # Designed without the post-roll rows (and, as before issue 23, with every design limit at 1 - margin: the
    # plausible-plant margin would lower the force limit and hide what the post-roll rows do), the command
    # overloads the shaker after it ends (1.7x here).
    blind = design_command(_with_design(problem, post_roll=0.0, plausible_margin=False))
    check = verify_command(
        problem.building, problem.shaker, blind.command, problem.design.time_step, shaker_floor=1, post_roll=2.0
    )
    assert check.utilization["force_n"] > 1.2
    assert check.peak_times["force_n"] > blind.time[-1]


# ----------------------------------------------------------------- memory
def test_a_problem_too_large_for_memory_is_refused_up_front(paper_problem):
    problem = paper_problem
    record = problem.record
    tiny_step = 1e-6
    motion = from_array(record.acceleration[:200], time_step=record.time_step, unit="m/s**2").resampled(tiny_step)
    huge = dataclasses.replace(_with_design(problem, time_step=tiny_step, quiet_tail=0.0), ground_motion=motion)
    start = time.perf_counter()
    with pytest.raises(InputError, match="design.time_step") as info:
        design_command(huge)
    assert time.perf_counter() - start < 20.0  # refused before the 4 GB build
    message = str(info.value)
    assert "GiB" in message and "time step of at least" in message
    suggested = float(message.split("time step of at least ")[1].split(" s")[0])
    assert suggested > tiny_step


def test_memory_estimate_is_reported_and_of_the_right_size(paper_default):
    # The paper's example: a few hundred MiB, most of it the interpreter and its packages.
    assert 100 * 2**20 < paper_default.memory_estimate < 2 * 2**30
