"""The paper's Table II: normalised RMS tracking errors of its motion
transformations, computed and set beside the published values.

Columns: the transfer-function method matching each floor's displacement
(Eq. 12) and the drift between the two top floors (Eq. 25), and the least
squares method (Eq. 23), all assuming perfect actuation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from .discretize import newmark_explicit, simulate
from .least_squares import solve_dense, solve_sparse
from .metrics import normalized_rms_error
from .problem import Problem
from .transfer_function import transfer_function_method

__all__ = ["PAPER_TABLE2", "MethodErrors", "Table2", "format_table2", "reproduce_table2"]

#: Table II of Yu et al. (2005) as published; x = displacement, a = acceleration
#: relative to the base, floors from the bottom. ``tfm_drift32`` also gives, in
#: the paper's parentheses, errors of each story's relative response (d, r).
PAPER_TABLE2: dict[str, dict[str, float]] = {
    "tfm_x1": {"x3": 0.143, "x2": 0.077, "x1": 0.042, "a3": 0.913, "a2": 0.165, "a1": 0.074},
    "tfm_x2": {"x3": 0.082, "x2": 0.042, "x1": 0.108, "a3": 0.510, "a2": 0.056, "a1": 0.801},
    "tfm_x3": {"x3": 0.001, "x2": 0.126, "x1": 0.246, "a3": 0.002, "a2": 0.698, "a1": 1.292},
    "tfm_drift32": {
        "x3": 0.389,
        "x2": 0.528,
        "x1": 0.636,
        "a3": 1.094,
        "a2": 1.499,
        "a1": 1.700,
        "d3": 0.001,
        "d2": 0.442,
        "d1": 0.636,
        "r3": 0.009,
        "r2": 1.267,
        "r1": 1.700,
    },
    "least_squares": {"x3": 0.043, "x2": 0.040, "x1": 0.116, "a3": 0.232, "a2": 0.138, "a1": 0.292},
}


@dataclass(frozen=True)
class MethodErrors:
    """Normalised RMS errors (Eq. 28) of one motion transformation.

    Attributes
    ----------
    method : str
        ``tfm_x<i>``, ``tfm_drift<i><k>`` or ``least_squares``.
    errors : dict
        ``x<i>`` (floor displacement) and ``a<i>`` (floor acceleration relative to
        the base) for every floor, and ``d<i>``/``r<i>`` for story i's relative
        displacement and acceleration :math:`x_i - x_{i-1}` [-].
    target : str or None
        The key the method matches exactly in theory, if any.
    record : str
        Which record, at which step, as processed.
    time_step : float
        Sample interval of this column's computation [s].
    discretization : str
        How responses were computed.
    n_samples : int
        Samples in the error sums.
    """

    method: str
    errors: dict[str, float]
    target: str | None
    record: str
    time_step: float
    discretization: str
    n_samples: int


@dataclass(frozen=True)
class Table2:
    """Computed Table II, one :class:`MethodErrors` a column."""

    title: str
    n_floors: int
    methods: tuple[MethodErrors, ...]

    def as_dict(self) -> dict[str, dict[str, float]]:
        """``{method: {"x1": e, ..., "a1": e, ...}}`` (floor responses only)."""
        keys = [f"x{i}" for i in range(1, self.n_floors + 1)] + [f"a{i}" for i in range(1, self.n_floors + 1)]
        return {column.method: {key: column.errors[key] for key in keys} for column in self.methods}

    def column(self, method: str) -> MethodErrors:
        """The column of one method."""
        for column in self.methods:
            if column.method == method:
                return column
        raise KeyError(method)


def _errors(
    base_displacement: np.ndarray,
    top_displacement: np.ndarray,
    base_acceleration: np.ndarray,
    top_acceleration: np.ndarray,
) -> dict[str, float]:
    n = base_displacement.shape[1]

    def stories(values: np.ndarray) -> np.ndarray:
        return np.diff(values, axis=1, prepend=0.0)

    pairs = {
        "x": normalized_rms_error(base_displacement, top_displacement),
        "a": normalized_rms_error(base_acceleration, top_acceleration),
        "d": normalized_rms_error(stories(base_displacement), stories(top_displacement)),
        "r": normalized_rms_error(stories(base_acceleration), stories(top_acceleration)),
    }
    return {f"{kind}{i + 1}": float(values[i]) for kind, values in pairs.items() for i in range(n)}


def reproduce_table2(problem: Problem, *, least_squares_solver: Literal["sparse", "dense"] = "sparse") -> Table2:
    """Compute Table II for a problem (the paper's: ``problems/yu2005_elcentro.toml``).

    - Transfer-function columns: the scaled record at its own time step,
      filtered in the frequency domain (zero-padded DFT), responses by
      :math:`X = H(s) F(s)` on the same grid, errors over the record's span.
    - Least-squares column: the record at the design time step, the paper's
      Newmark explicit model (Eqs. 15-17), the unweighted error vector of
      Eq. 19, solved sparse (or dense, the paper's Eq. 23 baseline).

    Parameters
    ----------
    problem
        The problem; its shaker floor is the loaded floor.
    least_squares_solver
        ``"sparse"`` (lifted KKT) or ``"dense"`` (the paper's G).
    """
    building, shaker = problem.building, problem.shaker
    n = building.n_floors
    columns: list[MethodErrors] = []
    record = problem.record
    targets: list[tuple[str, int, int | None, str]] = [(f"tfm_x{i}", i, None, f"x{i}") for i in range(1, n + 1)]
    if n >= 2:
        targets.append((f"tfm_drift{n}{n - 1}", n, n - 1, f"d{n}"))
    for method, floor, lower, target in targets:
        result = transfer_function_method(
            building,
            record.acceleration,
            record.time_step,
            floor=floor,
            lower_floor=lower,
            shaker_floor=problem.shaker_floor,
            shaker_mass=shaker.moving_mass,
        )
        columns.append(
            MethodErrors(
                method=method,
                errors=_errors(
                    result.base_displacement,
                    result.top_displacement,
                    result.base_acceleration,
                    result.top_acceleration,
                ),
                target=target,
                record=f"{record.name}, {'; '.join(record.history[1:]) or 'as recorded'}",
                time_step=record.time_step,
                discretization=f"frequency domain, zero-padded DFT of {result.n_fft} samples",
                n_samples=record.n_samples,
            )
        )
    # The paper's horizon is the record itself: no quiet tail.
    motion = problem.record.resampled(problem.design.time_step)
    dt = motion.time_step
    base = newmark_explicit(building, -building.mass @ np.ones(n), dt)
    shaker_load = np.zeros(n)
    shaker_load[problem.shaker_floor - 1] = -shaker.moving_mass
    top = newmark_explicit(building, shaker_load, dt)
    # Record sample j drives step j+1 from rest, so z(1..N) all see the record (Eq. 19).
    reference = simulate(base, np.concatenate([[0.0], motion.acceleration]))[1:]
    solve = solve_sparse if least_squares_solver == "sparse" else solve_dense
    solution = solve(top, reference)
    columns.append(
        MethodErrors(
            method="least_squares",
            errors=_errors(
                reference[:, :n],
                solution.states[:, :n],
                reference[:, 2 * n :] / dt**2,
                solution.states[:, 2 * n :] / dt**2,
            ),
            target=None,
            record=f"{motion.name}, {'; '.join(motion.history[1:]) or 'as recorded'}",
            time_step=dt,
            discretization=f"Newmark explicit (Eqs. 15-17), {least_squares_solver} solve of Eq. 23",
            n_samples=motion.n_samples,
        )
    )
    return Table2(title=problem.title, n_floors=n, methods=tuple(columns))


def format_table2(table: Table2, *, paper: dict[str, dict[str, float]] | None = PAPER_TABLE2) -> str:
    """Table II as text: computed value, the paper's and the difference."""
    n = table.n_floors
    compare = paper is not None and n == 3
    lines = [f"Table II: normalised RMS tracking errors (Eq. 28) -- {table.title}", ""]
    floor_names = {n: "roof"} | {i: f"floor {i}" for i in range(1, n)}
    header = f"{'response':<22}" + "".join(f"{c.method:>24}" for c in table.methods)
    lines.append(header)
    sub = f"{'':<22}" + "".join(f"{'ours  paper   diff':>24}" if compare else f"{'ours':>24}" for _ in table.methods)
    lines.append(sub)
    for kind, label in (("x", "displacement"), ("a", "acceleration"), ("d", "story drift"), ("r", "story rel. acc.")):
        for floor in range(n, 0, -1):
            key = f"{kind}{floor}"
            cells = []
            for column in table.methods:
                value = column.errors[key]
                mark = "*" if column.target == key else " "
                reference = paper.get(column.method, {}).get(key) if compare and paper else None
                if reference is None:
                    cells.append(f"{value:>9.3f}{mark}" + (" " * 14 if compare else ""))
                else:
                    cells.append(f"{value:>9.3f}{mark}{reference:>6.3f}{value - reference:>+8.3f}")
            lines.append(f"{floor_names[floor] + ' ' + label:<22}" + "".join(f"{cell:>24}" for cell in cells))
        lines.append("")
    lines.append("* the response the method matches by construction.")
    lines.append("story drift / rel. acc. of floor i: x_i - x_(i-1) (the paper gives them for the drift column only).")
    lines.append("")
    for column in table.methods:
        lines.append(
            f"{column.method}: {column.discretization}; time step {column.time_step:g} s,"
            f" {column.n_samples} samples; record: {column.record}"
        )
    if compare:
        lines.append("")
        lines.append(
            "Note: the paper reports 0.042 for the matched floor under tfm_x1 and tfm_x2; the filter applied"
            " without truncation matches it exactly. T1 and T2 have right-half-plane poles, so part of"
            " their command precedes the record (kept here in the DFT's wrap-around)."
        )
    return "\n".join(lines)
