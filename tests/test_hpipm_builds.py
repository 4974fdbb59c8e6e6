"""The two HPIPM builds (issue 22): the acados one (BLASFEO for AVX2/FMA) where the CPU runs it, else casadi's.

Each installed build's optimum on the designer's QPs is Clarabel's; the choice follows the CPU check (simulated
here), ``LSSS_HPIPM_LIBRARY`` forces one, and with no build the designer falls back to Clarabel and still
designs a verified command.
"""

from __future__ import annotations

import dataclasses
import functools
import json
from pathlib import Path

import pytest

from lsss_opt import from_array, load_problem
from lsss_opt.design import DesignStatus, design_command, design_report
from lsss_opt.design._solve import Chain, accurate, residuals
from lsss_opt.errors import InputError
from lsss_opt.solvers import SolverNotInstalledError, Status, available_solvers, check_solver, solve_qp
from lsss_opt.solvers import _hpipm_lib as hpipm_lib

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def _loads(build: str) -> bool:
    if build == "acados" and not hpipm_lib.cpu_has_avx2_fma():
        return False  # never load it where it would die of an illegal instruction
    try:
        hpipm_lib._load(build)
    except OSError:
        return False
    return True


BUILDS = [
    pytest.param(b, marks=pytest.mark.skipif(not _loads(b), reason=f"no {b} HPIPM here")) for b in hpipm_lib.BUILDS
]


@functools.cache
def _problem(name: str):
    if name == "rate":  # the paper's example with a command-rate bound that binds
        base = _problem("yu2005_elcentro")
        return dataclasses.replace(base, design=dataclasses.replace(base.design, command_rate_limit=0.25))
    problem = load_problem(PROBLEMS / f"{name}.toml")
    if name == "shear20_elcentro":  # the first 6 s and a 2 s quiet tail: N = 800 with 46 states
        motion = problem.ground_motion
        n = round(6.0 / motion.time_step)
        short = from_array(motion.acceleration[:n], time_step=motion.time_step, unit="m/s**2", name="short")
        problem = dataclasses.replace(problem, ground_motion=short.padded(2.0))
    return problem


class _Built(Exception):
    pass


@functools.cache
def _qp(name: str):
    """The designer's first-round QP (with its stage-wise form), captured before its first solve."""

    def stop(self, design_qp, *args, **kwargs):
        raise _Built(design_qp)

    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(Chain, "solve_round", stop)
        with pytest.raises(_Built) as built:
            design_command(_problem(name), solver="clarabel")
    return built.value.args[0].program()


@functools.cache
def _clarabel(name: str):
    return solve_qp(_qp(name), solver="clarabel", **TIGHT)


@pytest.fixture
def cpu(monkeypatch):
    """Set the CPU check's answer: ``cpu(False)`` is a machine without AVX2/FMA."""
    return lambda answer: monkeypatch.setattr(hpipm_lib, "cpu_has_avx2_fma", lambda: answer)


@pytest.mark.parametrize("build", BUILDS)
@pytest.mark.parametrize(
    ("name", "block_size"),
    [
        ("rate", 16),
        ("rate", 1),
        ("yu2005_elcentro", 16),
        pytest.param("shear20_elcentro", 16, marks=pytest.mark.slow),
    ],
)
def test_each_build_solves_the_designers_qps_as_clarabel_does(monkeypatch, build, name, block_size):
    monkeypatch.setenv(hpipm_lib.ENV_VARIABLE, build)
    qp, reference = _qp(name), _clarabel(name)
    assert reference.status is Status.OPTIMAL
    result = solve_qp(qp, solver="hpipm", block_size=block_size)
    assert f"HPIPM build: {build} (" in result.message
    assert result.raw_status == "SUCCESS" and result.status is Status.OPTIMAL
    assert result.objective == pytest.approx(reference.objective, rel=1e-8)
    checked = residuals(qp, result)
    assert accurate(checked) and checked["stationarity"] < 1e-8, checked
    # x itself is not compared: the objective is flat to 1e-8 along directions where the two optima differ by
    # 3e-3 of the command's peak (the paper's example), as Clarabel's own tolerances leave it.


def test_the_builds_agree_with_each_other_to_many_digits(monkeypatch):
    if not (_loads("acados") and _loads("casadi")):
        pytest.skip("needs both builds")
    objectives = {}
    for build in hpipm_lib.BUILDS:
        monkeypatch.setenv(hpipm_lib.ENV_VARIABLE, build)
        objectives[build] = solve_qp(_qp("rate"), solver="hpipm").objective
    assert objectives["acados"] == pytest.approx(objectives["casadi"], rel=1e-11)


def test_the_acados_build_is_preferred_where_the_cpu_runs_it(monkeypatch, cpu):
    monkeypatch.delenv(hpipm_lib.ENV_VARIABLE, raising=False)
    cpu(True)
    expected = "acados" if _loads("acados") else "casadi"
    if not _loads(expected):
        pytest.skip("no HPIPM build here")
    assert hpipm_lib.library().build == expected


def test_a_cpu_without_avx2_gets_the_casadi_build_and_never_loads_acados(monkeypatch, cpu):
    monkeypatch.delenv(hpipm_lib.ENV_VARIABLE, raising=False)
    cpu(False)
    loaded = []
    real = hpipm_lib._load
    monkeypatch.setattr(hpipm_lib, "_load", lambda build: loaded.append(build) or real(build))
    if _loads("casadi"):
        assert hpipm_lib.library().build == "casadi"
        assert hpipm_lib.library_description().startswith("casadi (generic")
    else:
        with pytest.raises(OSError, match="the CPU lacks AVX2/FMA"):
            hpipm_lib.library()
    assert "acados" not in loaded
    with pytest.raises(InputError, match="LSSS_HPIPM_LIBRARY: the acados build needs .* AVX2 and FMA"):
        monkeypatch.setenv(hpipm_lib.ENV_VARIABLE, "acados")
        hpipm_lib.library()
    assert "acados" not in loaded


def _without_casadi(monkeypatch, cpu):
    """A machine without AVX2 and without the casadi wheel: no HPIPM at all."""
    cpu(False)
    real = hpipm_lib.library_directory
    monkeypatch.setattr(
        hpipm_lib, "library_directory", lambda build="casadi": None if build == "casadi" else real(build)
    )
    hpipm_lib._load.cache_clear()
    monkeypatch.delenv(hpipm_lib.ENV_VARIABLE, raising=False)


def test_no_build_here_names_the_pip_extra(monkeypatch, cpu):
    _without_casadi(monkeypatch, cpu)
    try:
        with pytest.raises(SolverNotInstalledError, match=r"lsss-opt\[hpipm\]"):
            check_solver("hpipm")
        assert "hpipm" not in available_solvers()
        assert hpipm_lib.library_description() is None
    finally:
        hpipm_lib._load.cache_clear()


def test_without_any_hpipm_the_designer_falls_back_to_clarabel_and_verifies(monkeypatch, cpu):
    _without_casadi(monkeypatch, cpu)
    try:
        problem = _problem("yu2005_elcentro")
        design = design_command(problem)
        assert design.status is DesignStatus.VERIFIED, design.message
        assert design.solver == "clarabel" and "hpipm" not in design.solver_chain
        assert json.loads(json.dumps(design_report(design, problem)))["hpipm_library"] is None
    finally:
        hpipm_lib._load.cache_clear()


@pytest.mark.parametrize("value", ["acados", "casadi", "auto", ""])
def test_the_variable_forces_a_build(monkeypatch, value):
    monkeypatch.setenv(hpipm_lib.ENV_VARIABLE, value)
    if value in hpipm_lib.BUILDS and not _loads(value):
        with pytest.raises(InputError, match=f"^{hpipm_lib.ENV_VARIABLE}: ") as caught:
            check_solver("hpipm")
        assert "\n" not in str(caught.value)
        return
    if value in hpipm_lib.BUILDS:
        assert hpipm_lib.library().build == value
    elif _loads("acados") or _loads("casadi"):
        assert hpipm_lib.library().build == ("acados" if _loads("acados") else "casadi")


@pytest.mark.parametrize("value", ["mkl", "acados,casadi", "1"])
def test_a_bad_value_is_a_one_line_error_naming_the_variable(monkeypatch, value):
    monkeypatch.setenv(hpipm_lib.ENV_VARIABLE, value)
    with pytest.raises(InputError) as caught:
        check_solver("hpipm")
    assert caught.value.field == hpipm_lib.ENV_VARIABLE
    assert str(caught.value) == (
        f"LSSS_HPIPM_LIBRARY: expected one of acados, casadi or auto, got {value.strip().lower()!r}"
    )


def test_a_forced_build_that_is_not_installed_names_the_variable(monkeypatch):
    monkeypatch.setattr(hpipm_lib, "library_directory", lambda build="casadi": None)
    hpipm_lib._load.cache_clear()
    try:
        for build in hpipm_lib.BUILDS:
            monkeypatch.setenv(hpipm_lib.ENV_VARIABLE, build)
            with pytest.raises(InputError, match="^LSSS_HPIPM_LIBRARY: ") as caught:
                solve_qp(_qp("rate"), solver="hpipm")
            assert "\n" not in str(caught.value)
    finally:
        hpipm_lib._load.cache_clear()


def test_a_build_whose_headers_disagree_is_refused(monkeypatch, tmp_path):
    from lsss_opt.solvers._hpipm_headers import header_mismatch

    (tmp_path / "hpipm_d_ocp_qp.h").write_text(
        "/* d_ocp_qp_set_all(int a); */\nvoid d_ocp_qp_set_all(double **A, // one\n struct d_ocp_qp *qp);\n"
    )
    signatures = {"d_ocp_qp_set_all": (None, [None] * 27)}
    assert header_mismatch(tmp_path, signatures) == (
        "its headers declare d_ocp_qp_set_all with 2 arguments, this package binds 27"
    )
    assert header_mismatch(tmp_path, {"d_ocp_qp_create": (None, [])}) == "its headers do not declare d_ocp_qp_create"
    assert header_mismatch(tmp_path / "none", signatures) == ""


@pytest.mark.parametrize("build", BUILDS)
def test_design_json_names_the_build_that_designed(monkeypatch, build):
    monkeypatch.setenv(hpipm_lib.ENV_VARIABLE, build)
    problem = _problem("rate")
    design = design_command(problem, solver="hpipm")
    assert design.status is DesignStatus.VERIFIED, design.message
    report = design_report(design, problem)
    assert report["solver"] == "hpipm" and report["hpipm_library"] == hpipm_lib.library().describe()
    assert report["hpipm_library"].startswith(f"{build} (")


def test_version_names_the_build(monkeypatch):
    from lsss_opt.cli._main import version_text

    monkeypatch.delenv(hpipm_lib.ENV_VARIABLE, raising=False)
    description = hpipm_lib.library_description()
    lines = version_text().splitlines()
    assert lines[2] == f"hpipm library: {description or 'none (the default chain starts at clarabel)'}"
    assert ("hpipm" in lines[1]) == (description is not None)
    monkeypatch.setenv(hpipm_lib.ENV_VARIABLE, "nonsense")
    assert version_text().splitlines()[2].startswith("hpipm library: none: LSSS_HPIPM_LIBRARY: expected one of")
