"""The registry of solver backends walked: every backend's facts (its module's INFO) complete and consistent with
pyproject and with its own settings check, and the design chain and the benchmark reading them from there."""

from __future__ import annotations

import dataclasses
import re
import sys
from pathlib import Path

import pytest

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from lsss_opt import from_array
from lsss_opt.bench import DENSE, PROFILES, TOLERANCES, benchmarked, full_plan
from lsss_opt.bench._report import _versions
from lsss_opt.design import _solve as design_solve
from lsss_opt.design import design_command
from lsss_opt.errors import InputError
from lsss_opt.solvers import _NATIVE_MODULES as NATIVE_MODULES
from lsss_opt.solvers import (
    BackendInfo,
    SolverNotInstalledError,
    available_solvers,
    backend_info,
    backend_infos,
    check_solver,
    default_chain,
    known_solvers,
)
from lsss_opt.solvers._info import BENCHMARK_SCOPES

PYPROJECT = tomllib.loads((Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())["project"]
INFOS = backend_infos()
NATIVE = [module.INFO for module in NATIVE_MODULES]
INSTALLED = set(available_solvers())


def _distributions(requirements: list[str]) -> set[str]:
    """The distribution names of PEP 508 requirements (``"piqp>=0.4"`` -> ``piqp``; extras and markers dropped)."""
    return {re.match(r"[A-Za-z0-9_.-]+", requirement).group(0).lower() for requirement in requirements}


def _ids(infos: list[BackendInfo]) -> list[str]:
    return [info.name for info in infos]


@pytest.mark.parametrize("module", NATIVE_MODULES, ids=[module.NAME for module in NATIVE_MODULES])
def test_a_native_backend_is_its_module(module):
    # The registry lists the module once, under the name its INFO gives, and looks it up by that name.
    assert isinstance(module.INFO, BackendInfo)
    assert module.INFO.name == module.NAME
    assert backend_info(module.NAME) is module.INFO
    assert known_solvers().count(module.NAME) == 1
    for function in ("check_installed", "prepare_settings", "solve"):
        assert callable(getattr(module, function))


@pytest.mark.parametrize("info", NATIVE, ids=_ids(NATIVE))
def test_a_backends_package_is_declared_in_pyproject(info):
    extras = PYPROJECT["optional-dependencies"]
    if info.extra is None:
        assert info.distribution in _distributions(PYPROJECT["dependencies"])
        assert info.install.startswith("pip install lsss-opt (or pip install ")
    else:
        assert info.distribution in _distributions(extras[info.extra])
        assert info.install == f"pip install 'lsss-opt[{info.extra}]'"
        # the test extra installs it too, so that CI runs its tests
        assert info.distribution in _distributions(extras["test"])


@pytest.mark.parametrize("info", INFOS, ids=_ids(INFOS))
def test_a_backends_settings_are_its_own(info):
    # Every setting the design chain or the benchmark gives the backend is one its own prepare_settings takes,
    # with the value it was given.
    if info.name not in INSTALLED:
        pytest.skip(f"{info.name} is not installed")
    assert set(info.profiles) <= set(TOLERANCES) - {"default"}
    for settings in (info.fast_settings, info.rescue_settings, *info.profiles.values()):
        merged = check_solver(info.name, dict(settings))
        assert {key: merged[key] for key in settings} == dict(settings)
    assert info.name not in PROFILES["default"]
    for profile, settings in info.profiles.items():
        assert PROFILES[profile][info.name] == dict(settings)


@pytest.mark.parametrize("info", INFOS, ids=_ids(INFOS))
def test_a_backends_benchmark_scope_is_complete(info):
    assert info.benchmark in BENCHMARK_SCOPES
    if info.benchmark == "full":
        # run at the high and low profiles on every instance up to 6,000 steps: both must map onto its settings
        assert set(info.profiles) == {"high", "low"}
    runs = [run for run in full_plan([info.name]) if run.solver != DENSE]
    assert bool(runs) == (info.benchmark is not None)
    assert {run.solver for run in runs} <= {info.name}
    assert {run.profile for run in runs} == ({"default", *info.profiles} if runs else set())


def test_the_default_chain_is_ranked_on_the_modules():
    ranks = [info.chain_rank for info in NATIVE if info.chain_rank is not None]
    assert len(set(ranks)) == len(ranks)
    assert all(info.chain_rank is None for info in INFOS if info not in NATIVE)
    # the design's chain is the registry's; today's backends keep their order in it (a new one may come in anywhere)
    assert design_solve.DEFAULT_CHAIN == default_chain()
    today = ["hpipm", "clarabel", "piqp", "osqp"]
    assert [name for name in default_chain() if name in today] == today
    assert design_solve.STAGEWISE_ONLY == {info.name for info in NATIVE if info.stagewise_only} >= {"hpipm"}
    assert [name for name in benchmarked("full", known_solvers()) if name in today] == ["clarabel", "piqp"]


@pytest.mark.parametrize("info", NATIVE, ids=_ids(NATIVE))
def test_the_design_tries_what_the_module_says(info):
    fast, rescue = dict(info.fast_settings), dict(info.rescue_settings)
    expected = [*([fast] if fast else []), {}, *([rescue] if rescue else [])]
    assert design_solve.attempts(info.name, {}) == expected
    # a setting the user gives is never overridden by a fast or rescue one
    user = {key: "user's" for key in (*fast, *rescue)}
    assert design_solve.attempts(info.name, user) == [{}]


def test_a_missing_package_names_the_modules_install(monkeypatch):
    piqp = backend_info("piqp")
    monkeypatch.setitem(sys.modules, "piqp", None)
    with pytest.raises(SolverNotInstalledError) as caught:
        check_solver("piqp")
    assert str(caught.value) == "solver 'piqp' needs the piqp package: pip install 'lsss-opt[piqp]'"
    assert str(caught.value) == str(piqp.not_installed())
    assert backend_info("osqp").install == "pip install lsss-opt (or pip install 'osqp>=1')"
    assert backend_info("hpipm").not_installed().args[0] == (
        "solver 'hpipm' needs the casadi package: pip install 'lsss-opt[hpipm]'"
    )


def test_an_unknown_backend_has_no_info():
    with pytest.raises(InputError) as caught:
        backend_info("nope")
    assert caught.value.field == "solver"
    assert "unknown solver 'nope'" in caught.value.message


def test_the_version_report_names_every_backends_package():
    report = _versions()
    for info in NATIVE:
        assert re.search(rf"\b{re.escape(info.distribution)} ", report)


def test_backend_facts_are_read_only():
    clarabel = backend_info("clarabel")
    with pytest.raises(TypeError):
        clarabel.fast_settings["max_iter"] = 1  # type: ignore[index]
    with pytest.raises(dataclasses.FrozenInstanceError):
        clarabel.chain_rank = 1  # type: ignore[misc]


@pytest.fixture(scope="module")
def short_problem(paper_problem):
    # The paper's example cut to its first 1.5 s and a 1 s quiet tail: about 250 steps.
    record = paper_problem.record.resampled(paper_problem.design.time_step)
    samples = record.acceleration[: int(1.5 / record.time_step) + 1]
    motion = from_array(samples, time_step=record.time_step, unit="m/s**2", name=record.name).padded(1.0)
    design = dataclasses.replace(paper_problem.design, quiet_tail=1.0)
    return dataclasses.replace(paper_problem, design=design, ground_motion=motion)


@pytest.mark.parametrize("solver", ["clarabel", "piqp"])
def test_a_real_design_is_solved_with_the_modules_fast_settings(short_problem, solver):
    # No mocked solver: the design's first try is the backend's own fast settings, the solver was given them
    # merged over its defaults, and its point is verified by the design's own replay.
    if solver not in INSTALLED:
        pytest.skip(f"{solver} is not installed")
    info = backend_info(solver)
    design = design_command(short_problem, solver=solver)
    assert design.verified, design.message
    assert design.tries[0].solver == solver
    assert design.tries[0].settings == dict(info.fast_settings)
    assert design.tries[0].confirmed
    for key, value in info.fast_settings.items():
        assert design.solver_settings[key] == value
