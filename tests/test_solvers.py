"""Solver backends: known solutions, dual signs, statuses, settings and registry errors."""

from __future__ import annotations

import sys

import numpy as np
import pytest
import scipy.sparse as sp

from lsss_opt.errors import InputError, LsssError
from lsss_opt.solvers import (
    QuadraticProgram,
    SolverNotInstalledError,
    SolverResult,
    Status,
    WarmStart,
    available_solvers,
    check_solver,
    known_solvers,
    solve_qp,
)

# hpipm takes only QPs written stage-wise, as the designer writes them: tested in tests/test_hpipm.py.
AVAILABLE = [name for name in available_solvers() if name != "hpipm"]
# Solvers that take inequality limits (scipy's direct KKT solve does not).
WITH_LIMITS = [name for name in AVAILABLE if name != "scipy"]
# cvxpy solvers whose settings are passed through unchecked.
UNCHECKED = [
    name
    for name in AVAILABLE
    if name.startswith("cvxpy:") and name not in {"cvxpy:CLARABEL", "cvxpy:OSQP", "cvxpy:SCS"}
]

# Accuracy each backend is held to with its default settings. First-order methods stop at their eps: 1e-6 for the
# osqp adapter, cvxpy's 1e-5 for OSQP and 1e-4 for SCS (polishing usually takes OSQP to ~1e-15, and SCS reaches ~3e-6
# here, but neither is promised). Interior-point and direct solvers reach 1e-8 or better (HiGHS's QP duals ~2e-7).
TOLERANCE = {"osqp": 1e-5, "cvxpy:OSQP": 1e-4, "cvxpy:SCS": 1e-4}
DEFAULT_TOLERANCE = 1e-6


def _tolerance(solver: str) -> float:
    return TOLERANCE.get(solver, DEFAULT_TOLERANCE)


def _close(actual, expected, tolerance):
    return np.linalg.norm(np.asarray(actual) - expected) <= tolerance * (1.0 + np.linalg.norm(expected))


@pytest.fixture(scope="module")
def equality_qp():
    """Random sparse PD P (n = 30), random sparse A_eq (m = 10), and the KKT solution by a dense solve."""
    rng = np.random.default_rng(20250101)
    n, m = 30, 10
    factor = np.where(rng.random((n, n)) < 0.1, rng.standard_normal((n, n)), 0.0)
    hessian = factor @ factor.T + np.eye(n)
    constraints = np.where(rng.random((m, n)) < 0.4, rng.standard_normal((m, n)), 0.0)
    # A random sparse A can have an empty row; a diagonal block keeps it of full row rank.
    constraints[:, :m] += 2.0 * np.eye(m)
    cost = rng.standard_normal(n)
    rhs = rng.standard_normal(m)
    kkt = np.block([[hessian, constraints.T], [constraints, np.zeros((m, m))]])
    solution = np.linalg.solve(kkt, np.concatenate([-cost, rhs]))
    qp = QuadraticProgram(P=sp.csc_array(hessian), q=cost, A=sp.csc_array(constraints), l=rhs, u=rhs)
    return qp, solution[:n], solution[n:]


@pytest.fixture(scope="module")
def box_qp():
    """Projection of p onto limits, min 1/2 |x - p|^2; the solution and duals follow by hand.

    Stationarity x - p + A^T y = 0 gives y_i = p_i - x_i on a row limiting x_i alone.
    """
    p = np.array([2.0, -3.0, 0.5, 0.0, 0.0, -4.0, 3.0])
    inf = np.inf
    rows = [
        ([1, 0, 0, 0, 0, 0, 0], -1.0, 1.0),  # x0 -> 1: upper active, y = 1
        ([0, 1, 0, 0, 0, 0, 0], -1.0, 1.0),  # x1 -> -1: lower active, y = -2
        ([0, 0, 1, 0, 0, 0, 0], -1.0, 1.0),  # x2 = 0.5: inactive
        ([0, 0, 0, 1, 1, 0, 0], 1.0, 1.0),  # x3 + x4 = 1: x3 = x4 = 0.5, y = -0.5
        ([0, 0, 0, 1, 0, 0, 0], -inf, 2.0),  # one-sided upper, inactive
        ([0, 0, 0, 0, 1, 0, 0], -5.0, inf),  # one-sided lower, inactive
        ([0, 0, 0, 0, 0, 1, 0], -2.0, inf),  # x5 -> -2: one-sided lower active, y = -2
        ([0, 0, 0, 0, 0, 0, 1], -inf, 1.0),  # x6 -> 1: one-sided upper active, y = 2
        ([0, 0, 0, 0, 0, 0, 0], -inf, inf),  # a free row: no limit, y = 0
    ]
    qp = QuadraticProgram(
        P=sp.csc_array(np.eye(7)),
        q=-p,
        A=sp.csc_array(np.array([row for row, _, _ in rows], dtype=float)),
        l=np.array([low for _, low, _ in rows]),
        u=np.array([high for _, _, high in rows]),
    )
    x = np.array([1.0, -1.0, 0.5, 0.5, 0.5, -2.0, 1.0])
    y = np.array([1.0, -2.0, 0.0, -0.5, 0.0, 0.0, -2.0, 2.0, 0.0])
    return qp, x, y


def _infeasible_qp():
    # x0 >= 1 and x0 <= 0.
    return QuadraticProgram(
        P=sp.csc_array(np.eye(2)),
        q=np.zeros(2),
        A=sp.csc_array(np.array([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]])),
        l=np.array([1.0, -np.inf, -1.0]),
        u=np.array([np.inf, 0.0, 1.0]),
    )


def _unbounded_lp():
    # min -sum(x) over x >= 0.
    n = 3
    return QuadraticProgram(
        P=sp.csc_array((n, n)), q=-np.ones(n), A=sp.csc_array(np.eye(n)), l=np.zeros(n), u=np.full(n, np.inf)
    )


# ---------------------------------------------------------------- known solutions


@pytest.mark.parametrize("solver", AVAILABLE)
def test_equality_qp_matches_kkt_solution(solver, equality_qp):
    qp, x_star, y_star = equality_qp
    result = solve_qp(qp, solver=solver)
    tolerance = _tolerance(solver)
    assert result.status in {Status.OPTIMAL, Status.OPTIMAL_INACCURATE}, result
    assert result.solver == solver
    assert _close(result.x, x_star, tolerance)
    assert _close(result.y, y_star, tolerance)
    assert result.objective == pytest.approx(qp.objective(x_star), rel=tolerance, abs=tolerance)
    # The objective is ours, from x, not the solver's figure.
    assert result.objective == qp.objective(result.x)
    assert result.setup_time >= 0.0 and result.solve_time >= 0.0


@pytest.mark.parametrize("solver", WITH_LIMITS)
def test_box_projection_solution_and_dual_signs(solver, box_qp):
    qp, x_star, y_star = box_qp
    result = solve_qp(qp, solver=solver)
    tolerance = _tolerance(solver)
    assert result.status in {Status.OPTIMAL, Status.OPTIMAL_INACCURATE}, result
    assert np.max(np.abs(result.x - x_star)) <= tolerance
    assert result.objective == pytest.approx(qp.objective(x_star), abs=tolerance)
    assert np.max(np.abs(result.y - y_star)) <= tolerance
    # OSQP's convention: positive on an active upper bound, negative on an active lower bound, ~0 when inactive.
    assert np.all(result.y[[0, 7]] > 0.5)
    assert np.all(result.y[[1, 6]] < -0.5)
    assert np.all(np.abs(result.y[[2, 4, 5, 8]]) <= tolerance)


@pytest.mark.parametrize("solver", WITH_LIMITS)
def test_primal_infeasible(solver):
    result = solve_qp(_infeasible_qp(), solver=solver)
    assert result.status is Status.PRIMAL_INFEASIBLE, result
    assert result.x is None and result.y is None and result.objective is None
    assert result.raw_status


@pytest.mark.parametrize("solver", WITH_LIMITS)
def test_dual_infeasible(solver):
    result = solve_qp(_unbounded_lp(), solver=solver)
    assert result.status is Status.DUAL_INFEASIBLE, result
    assert result.x is None


@pytest.mark.parametrize("solver", AVAILABLE)
def test_unconstrained_qp(solver):
    hessian = np.array([[2.0, 1.0], [1.0, 2.0]])
    qp = QuadraticProgram(P=hessian, q=np.array([1.0, -1.0]), A=sp.csc_array((0, 2)), l=np.zeros(0), u=np.zeros(0))
    result = solve_qp(qp, solver=solver)
    if solver == "cvxpy:SCS":
        # SCS refuses a problem without constraint rows; the adapter reports it instead of raising.
        assert result.status is Status.SOLVER_ERROR
        assert "ValueError" in result.message
        return
    assert result.status is Status.OPTIMAL, result
    assert _close(result.x, [-1.0, 1.0], _tolerance(solver))
    assert result.y.shape == (0,)


def test_result_is_a_frozen_dataclass(box_qp):
    result = solve_qp(box_qp[0])
    assert isinstance(result, SolverResult)
    with pytest.raises(AttributeError):
        result.status = Status.SOLVER_ERROR  # type: ignore[misc]
    assert result.settings["verbose"] is False


# ---------------------------------------------------------------- the scipy backend


def test_scipy_rejects_inequalities(box_qp):
    with pytest.raises(InputError) as caught:
        solve_qp(box_qp[0], solver="scipy")
    assert caught.value.field == "solver"
    assert "clarabel" in caught.value.message


def test_scipy_ignores_free_rows(equality_qp):
    qp, x_star, y_star = equality_qp
    # Append a row with no limits: it stays an equality problem, and its dual is 0.
    free = QuadraticProgram(
        P=qp.P,
        q=qp.q,
        A=sp.vstack([qp.A, sp.csc_array(np.ones((1, qp.n_variables)))], format="csc"),
        l=np.append(qp.l, -np.inf),
        u=np.append(qp.u, np.inf),
    )
    assert not free.has_inequalities
    result = solve_qp(free, solver="scipy", permc_spec="NATURAL")
    assert result.status is Status.OPTIMAL
    assert _close(result.x, x_star, 1e-9)
    assert _close(result.y, np.append(y_star, 0.0), 1e-9)
    assert result.settings == {"permc_spec": "NATURAL"}


def test_scipy_singular_kkt_is_a_numerical_error():
    # The same equality twice: dependent rows make the KKT matrix singular.
    qp = QuadraticProgram(
        P=sp.csc_array(np.eye(2)),
        q=np.zeros(2),
        A=sp.csc_array(np.array([[1.0, 1.0], [1.0, 1.0]])),
        l=np.array([1.0, 1.0]),
        u=np.array([1.0, 1.0]),
    )
    result = solve_qp(qp, solver="scipy")
    assert result.status is Status.NUMERICAL_ERROR
    assert result.x is None
    assert "singular" in result.message


def test_scipy_rejects_a_bad_ordering(equality_qp):
    with pytest.raises(InputError) as caught:
        solve_qp(equality_qp[0], solver="scipy", permc_spec="BEST")
    assert caught.value.field == "settings.permc_spec"


# ---------------------------------------------------------------- registry and settings


def test_registry_lists():
    known = known_solvers()
    for name in ("clarabel", "osqp", "piqp", "scipy", "cvxpy:CLARABEL", "cvxpy:OSQP", "cvxpy:SCS"):
        assert name in known
    assert set(AVAILABLE) <= set(known)
    # Core dependencies are always there.
    for name in ("clarabel", "osqp", "scipy", "cvxpy:CLARABEL", "cvxpy:OSQP", "cvxpy:SCS"):
        assert name in AVAILABLE


def test_unknown_solver_lists_available(box_qp):
    with pytest.raises(InputError) as caught:
        solve_qp(box_qp[0], solver="foo")
    assert caught.value.field == "solver"
    assert "unknown solver 'foo'" in caught.value.message
    for name in AVAILABLE:
        assert name in caught.value.message


def test_unknown_cvxpy_solver_is_unknown(box_qp):
    with pytest.raises(InputError) as caught:
        solve_qp(box_qp[0], solver="cvxpy:NO_SUCH_SOLVER")
    assert caught.value.field == "solver"


def test_check_solver_checks_without_solving():
    assert check_solver("osqp", {"max_iter": 10})["max_iter"] == 10
    assert check_solver("clarabel") == {"verbose": False}
    with pytest.raises(InputError) as caught:
        check_solver("clarabel", {"maxiter": 10})
    assert caught.value.field == "settings.maxiter"
    with pytest.raises(InputError):
        check_solver("nope")


@pytest.mark.parametrize("solver", [name for name in AVAILABLE if name not in UNCHECKED])
def test_unknown_setting_is_rejected_before_solving(solver):
    # An infeasible problem: a solve would return a result, so the error can only come from the check.
    qp = (
        _infeasible_qp()
        if solver != "scipy"
        else QuadraticProgram(P=sp.csc_array(np.eye(1)), q=[0.0], A=[[1.0]], l=[1.0], u=[1.0])
    )
    with pytest.raises(InputError) as caught:
        solve_qp(qp, solver=solver, no_such_setting=1)
    assert caught.value.field == "settings.no_such_setting"
    assert f"unknown setting for {solver}; expected one of" in caught.value.message


@pytest.mark.parametrize(
    ("solver", "settings", "field"),
    [
        ("clarabel", {"max_iter": "many"}, "settings.max_iter"),
        ("clarabel", {"direct_solve_method": "no-such-method"}, "settings"),
        ("osqp", {"max_iter": "many"}, "settings.max_iter"),
        ("osqp", {"max_iter": -5}, "settings"),
        ("osqp", {"solver_type": "magic"}, "settings.solver_type"),
        ("piqp", {"max_iter": "many"}, "settings.max_iter"),
        ("piqp", {"eps_abs": -1.0}, "settings"),
    ],
)
def test_bad_setting_value_is_an_input_error(solver, settings, field):
    if solver not in AVAILABLE:
        pytest.skip(f"{solver} not installed")
    with pytest.raises(InputError) as caught:
        solve_qp(_infeasible_qp(), solver=solver, **settings)
    assert caught.value.field == field


@pytest.mark.filterwarnings("ignore:Solution may be inaccurate:UserWarning")
@pytest.mark.parametrize(
    ("solver", "settings"),
    [
        ("clarabel", {"max_iter": 1}),
        ("osqp", {"max_iter": 1}),
        ("piqp", {"max_iter": 1}),
        ("cvxpy:CLARABEL", {"max_iter": 1}),
        ("cvxpy:OSQP", {"max_iter": 1}),
    ],
)
def test_valid_setting_is_passed(solver, settings, box_qp):
    if solver not in AVAILABLE:
        pytest.skip(f"{solver} not installed")
    # Inequalities: an interior-point method solves an equality-only QP in one step.
    result = solve_qp(box_qp[0], solver=solver, **settings)
    assert result.status is Status.MAX_ITERATIONS, result
    assert result.settings["max_iter"] == 1
    assert result.settings["verbose"] is False
    assert result.iterations is not None and result.iterations <= 1


def test_osqp_defaults_are_merged(box_qp):
    result = solve_qp(box_qp[0], solver="osqp", eps_abs=1e-7)
    assert result.settings["eps_abs"] == 1e-7
    assert result.settings["eps_rel"] == 1e-6
    assert result.settings["polishing"] is True


# ---------------------------------------------------------------- missing packages


@pytest.mark.parametrize(
    ("solver", "module", "hint"),
    [
        ("piqp", "piqp", "pip install 'lsss-opt[piqp]'"),
        ("clarabel", "clarabel", "pip install lsss-opt"),
        ("osqp", "osqp", "pip install lsss-opt"),
        ("cvxpy:SCS", "cvxpy", "pip install lsss-opt"),
    ],
)
def test_missing_package(monkeypatch, box_qp, solver, module, hint):
    # A None entry in sys.modules makes `import module` raise ImportError; the adapters import on each use and
    # monkeypatch restores the real module afterwards.
    monkeypatch.setitem(sys.modules, module, None)
    with pytest.raises(SolverNotInstalledError) as caught:
        solve_qp(box_qp[0], solver=solver)
    assert isinstance(caught.value, LsssError)
    assert hint in str(caught.value)
    assert solver not in available_solvers()
    if module != "cvxpy":
        assert "scipy" in available_solvers()


def test_blocked_package_comes_back(box_qp):
    # After the monkeypatched tests, the real modules work again.
    for solver in WITH_LIMITS:
        assert solve_qp(box_qp[0], solver=solver).status in {Status.OPTIMAL, Status.OPTIMAL_INACCURATE}


# ---------------------------------------------------------------- warm starts and failures


def test_osqp_warm_start_is_used(box_qp):
    qp = box_qp[0]
    cold = solve_qp(qp, solver="osqp")
    warm = solve_qp(qp, solver="osqp", warm_start=WarmStart(x=cold.x, y=cold.y))
    assert warm.status is Status.OPTIMAL
    assert "warm started" in warm.message
    assert warm.iterations < cold.iterations
    assert np.allclose(warm.x, cold.x, atol=1e-6)


def test_clarabel_warm_start_is_ignored(box_qp):
    qp, x_star, _ = box_qp
    result = solve_qp(qp, solver="clarabel", warm_start=WarmStart(x=x_star))
    assert result.status is Status.OPTIMAL
    assert "warm start not supported" in result.message and "ignored" in result.message


def test_warm_start_shape_is_checked(box_qp):
    with pytest.raises(InputError) as caught:
        solve_qp(box_qp[0], solver="osqp", warm_start=WarmStart(x=np.zeros(3)))
    assert caught.value.field == "warm_start.x"


def test_solver_failure_is_a_status_not_a_crash():
    # P = -I is not convex: OSQP's setup fails, which must come back as a result.
    qp = QuadraticProgram(
        P=-sp.csc_array(np.eye(2)), q=np.zeros(2), A=sp.csc_array(np.eye(2)), l=-np.ones(2), u=np.ones(2)
    )
    result = solve_qp(qp, solver="osqp")
    assert result.status is Status.NUMERICAL_ERROR
    assert result.x is None
    assert "OSQP_NONCVX_ERROR" in result.message


# ---------------------------------------------------------------- QuadraticProgram


def _data(**changes):
    data = {
        "P": sp.csc_array(np.eye(3)),
        "q": np.zeros(3),
        "A": sp.csc_array(np.ones((2, 3))),
        "l": np.array([0.0, -np.inf]),
        "u": np.array([0.0, 1.0]),
    }
    data.update(changes)
    return data


@pytest.mark.parametrize(
    ("changes", "field"),
    [
        ({"P": np.ones((3, 2))}, "qp.P"),
        ({"q": np.zeros(4)}, "qp.q"),
        ({"q": np.array([0.0, np.nan, 0.0])}, "qp.q"),
        ({"A": np.ones((2, 4))}, "qp.A"),
        ({"l": np.zeros(3)}, "qp.l"),
        ({"u": np.zeros(1)}, "qp.u"),
        ({"l": np.array([0.0, 2.0])}, "qp.l"),
        ({"l": np.array([np.nan, 0.0])}, "qp.l"),
        ({"u": np.array([0.0, -np.inf])}, "qp.u"),
        ({"P": np.array([[1.0, 2.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 1.0]])}, "qp.P"),
        ({"A": sp.csc_array(np.array([[np.inf, 0, 0], [0, 0, 0]]))}, "qp.A"),
    ],
)
def test_validation_names_the_field(changes, field):
    with pytest.raises(InputError) as caught:
        QuadraticProgram(**_data(**changes))
    assert caught.value.field == field
    assert isinstance(caught.value, ValueError)


def test_full_hessian_is_stored_as_upper_triangle():
    full = np.array([[2.0, 1.0, 0.0], [1.0, 3.0, 0.5], [0.0, 0.5, 1.0]])
    qp = QuadraticProgram(**_data(P=full))
    assert sp.tril(qp.P, k=-1).nnz == 0
    assert np.array_equal(qp.P.toarray(), np.triu(full))
    assert np.array_equal(qp.full_hessian().toarray(), full)
    x = np.array([1.0, -2.0, 0.5])
    assert qp.objective(x) == pytest.approx(0.5 * x @ full @ x)


def test_row_properties():
    qp = QuadraticProgram(**_data())
    assert (qp.n_variables, qp.n_constraints) == (3, 2)
    assert qp.equality_rows.tolist() == [True, False]
    assert qp.has_inequalities
    only_equalities = QuadraticProgram(**_data(l=np.array([0.0, -np.inf]), u=np.array([0.0, np.inf])))
    assert not only_equalities.has_inequalities


# ----------------------------------------------------------------- the optimality verdict
def _one_bound_qp():
    """min 1/2 x^2 - x s.t. x <= 0.5: x* = 0.5 and, from P x + q + A^T y = 0, y* = 0.5."""
    return QuadraticProgram(P=[[1.0]], q=[-1.0], A=[[1.0]], l=[-np.inf], u=[0.5])


def _claimed(x, y):
    """A result that says optimal whatever its point: the verdict must not take its word."""
    return SolverResult(
        solver="claim", status=Status.OPTIMAL, raw_status="Solved", x=np.array(x), y=None if y is None else np.array(y),
        objective=None, iterations=1, setup_time=0.0, solve_time=0.0, settings={},
    )  # fmt: skip


def test_the_verdict_is_recomputed_not_taken_from_the_status():
    qp = _one_bound_qp()
    exact = _claimed([0.5], [0.5]).checked(qp)
    assert exact.verdict == pytest.approx({"primal": 0.0, "stationarity": 0.0, "gap": 0.0}, abs=1e-15)
    assert exact.accurate
    # 0.1 over the bound: primal 0.1 although the status says optimal.
    over = _claimed([0.6], [0.4]).checked(qp)
    assert over.verdict["primal"] == pytest.approx(0.1) and not over.accurate
    # Feasible but its dual 0.1 short: gradient -0.5, stationarity |-0.5 + 0.4| / max(0.5, 1) = 0.1;
    # gap |x P x + q x + u y| = |0.25 - 0.5 + 0.2| = 0.05 over max(0.25, 0.5, 0.2): 0.1.
    short = _claimed([0.5], [0.4]).checked(qp)
    assert short.verdict["stationarity"] == pytest.approx(0.1) and short.verdict["gap"] == pytest.approx(0.1)
    assert not short.accurate
    # Without duals only the primal side is known; without a point, nothing is confirmed.
    assert _claimed([0.5], None).residuals(qp) == {"primal": 0.0}
    assert not _claimed([0.5], None).accurate  # never checked: no verdict, not accurate
    assert _wrappers_agree(exact, qp)


def _wrappers_agree(result, qp) -> bool:
    """A backend's verdict on its own point agrees with the design's wrappers (design/_solve.py)."""
    from lsss_opt.design._solve import accurate, residuals

    return residuals(qp, result) == result.verdict and accurate(result.verdict) == result.accurate


@pytest.mark.parametrize("solver", WITH_LIMITS)
def test_every_backend_point_is_confirmed_by_the_verdict(solver):
    result = solve_qp(_one_bound_qp(), solver=solver).checked(_one_bound_qp())
    assert result.accurate, result.verdict
    assert result.x[0] == pytest.approx(0.5, abs=_tolerance(solver))
