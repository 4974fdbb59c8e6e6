"""Lazy imports: the package and the CLI start without numpy, cvxpy or matplotlib; every public name still resolves.

Each check runs in a fresh interpreter, so that what the test session already imported does not hide a load.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import lsss_opt

HEAVY = ("numpy", "scipy", "pint", "matplotlib", "cvxpy", "dask")


def _loaded_after(code: str) -> dict[str, bool]:
    """Run ``code`` in a fresh interpreter; which of HEAVY (and their children) it left loaded."""
    script = textwrap.dedent(code) + textwrap.dedent(
        f"""
        import json, sys
        roots = {{m.split(".")[0] for m in sys.modules}}
        print(json.dumps({{name: name in roots for name in {HEAVY!r}}}))
        """
    )
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])


def test_import_lsss_opt_loads_no_heavy_dependency():
    loaded = _loaded_after("import lsss_opt")
    assert not any(loaded.values()), loaded


def test_cli_module_and_help_load_no_heavy_dependency():
    loaded = _loaded_after(
        """
        import contextlib, io
        from lsss_opt.cli import main
        with contextlib.redirect_stdout(io.StringIO()):
            try:
                main(["--help"])
            except SystemExit:
                pass
        """
    )
    assert not any(loaded.values()), loaded


def test_design_and_capacity_check_load_neither_cvxpy_nor_matplotlib():
    loaded = _loaded_after(
        """
        import numpy as np
        import scipy.sparse as sp
        from lsss_opt import check_capacity, design_command, reproduce_table2
        from lsss_opt.solvers import QuadraticProgram, check_solver, solve_qp
        check_solver("clarabel")
        qp = QuadraticProgram(P=sp.csc_array(sp.eye(2)), q=np.array([1.0, -1.0]), A=sp.csc_array(sp.eye(2)),
                              l=np.array([-0.5, -0.5]), u=np.array([0.5, 0.5]))
        assert solve_qp(qp, solver="clarabel").status.value == "optimal"
        """
    )
    assert loaded["numpy"] and not loaded["cvxpy"] and not loaded["matplotlib"], loaded


def test_a_design_loads_neither_the_iteration_nor_scipy_signal():
    """``lsss-opt design``'s start (issue 22): a nominal design of the paper's example, Padé delay included,
    imports neither scipy.signal (a second) nor the iteration or robust packages."""
    script = textwrap.dedent(
        """
        import json, sys
        from pathlib import Path
        from lsss_opt.design import design_command
        from lsss_opt.problem import load_problem
        problem = load_problem(Path(sys.argv[1]))
        design = design_command(problem, solver="clarabel")
        assert design.verified, design.message
        print(json.dumps([name for name in ("scipy.signal", "lsss_opt.design.iterate", "lsss_opt.design.robust")
                          if name in sys.modules]))
        """
    )
    problem = Path(__file__).resolve().parents[1] / "problems" / "yu2005_elcentro.toml"
    result = subprocess.run([sys.executable, "-c", script, str(problem)], capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    assert json.loads(result.stdout.strip().splitlines()[-1]) == []


@pytest.mark.slow
def test_cvxpy_and_matplotlib_load_when_asked_for():
    loaded = _loaded_after(
        """
        from lsss_opt._figures import nrms_figure
        from lsss_opt.solvers import check_solver
        nrms_figure({"x1": 0.1}, label="a figure")  # importing the figure modules alone loads no matplotlib
        check_solver("cvxpy:CLARABEL")
        """
    )
    assert loaded["cvxpy"] and loaded["matplotlib"], loaded


def test_every_public_name_resolves_to_its_module_object():
    import lsss_opt.design
    import lsss_opt.table2

    for name in lsss_opt.__all__:
        assert getattr(lsss_opt, name) is not None, name
    assert set(lsss_opt.__all__) <= set(dir(lsss_opt))
    assert lsss_opt.reproduce_table2 is lsss_opt.table2.reproduce_table2
    assert lsss_opt.design_command is lsss_opt.design.design_command
    namespace: dict[str, object] = {}
    exec("from lsss_opt import *", namespace)
    assert set(lsss_opt.__all__) <= set(namespace)


def test_unknown_attribute_is_an_attribute_error():
    try:
        lsss_opt.no_such_name  # noqa: B018
    except AttributeError as error:
        assert "no_such_name" in str(error)
    else:
        raise AssertionError("expected AttributeError")
