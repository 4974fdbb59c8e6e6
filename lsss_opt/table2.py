"""The paper's Table II: normalised RMS tracking errors of its motion
transformations, computed and set beside the published values.

Columns: the transfer-function method matching each floor's displacement
(Eq. 12) and the drift between the two top floors (Eq. 25), and the least
squares method (Eq. 23), all assuming perfect actuation. Every published cell
is either reproduced within 0.02 or carries a written reason
(:func:`compare_with_paper`; the published values and the reasons are in
``_table2_paper.py``).
"""

from __future__ import annotations

import textwrap
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from ._table2_paper import PAPER_TABLE2, REASONS, TOLERANCE, VARIANTS
from .discretize import DiscreteSystem, simulate
from .errors import InputError
from .ground_motion import GroundMotion
from .least_squares import solve_dense, solve_sparse
from .metrics import normalized_rms_error
from .model import newmark_models
from .problem import Problem
from .transfer_function import transfer_function_method

__all__ = [
    "PAPER_TABLE2",
    "TOLERANCE",
    "VARIANTS",
    "MethodErrors",
    "PaperCell",
    "Table2",
    "compare_with_paper",
    "format_table2",
    "reproduce_table2",
    "table2_json",
]

Variant = Literal["newmark", "frequency-domain"]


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
    """Computed Table II, one :class:`MethodErrors` a column.

    ``variant`` names how the transfer-function columns were computed (see
    :func:`reproduce_table2`); :func:`compare_with_paper` sets every cell beside
    the published one.
    """

    title: str
    n_floors: int
    methods: tuple[MethodErrors, ...]
    variant: str = "newmark"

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


def _column(
    method: str,
    errors: dict[str, float],
    target: str | None,
    motion: GroundMotion,
    discretization: str,
) -> MethodErrors:
    return MethodErrors(
        method=method,
        errors=errors,
        target=target,
        record=f"{motion.name}, {'; '.join(motion.history[1:]) or 'as recorded'}",
        time_step=motion.time_step,
        discretization=discretization,
        n_samples=motion.n_samples,
    )


def _newmark_states(system: DiscreteSystem, inputs: np.ndarray) -> np.ndarray:
    # Record sample j drives step j+1 from rest, so z(1..N) all see the record (Eq. 19).
    return simulate(system, np.concatenate([[0.0], inputs]))[1:]


def reproduce_table2(
    problem: Problem,
    *,
    variant: Variant = "newmark",
    least_squares_solver: Literal["sparse", "dense"] = "sparse",
    progress: Callable[[str], None] | None = None,
) -> Table2:
    """Compute Table II for a problem (the paper's: ``problems/yu2005_elcentro.toml``).

    Transfer-function columns (Eqs. 12 and 25): the filter T(i 2 pi f) multiplies
    the zero-padded DFT of the record, so the command :math:`\\ddot x_{sa} =
    \\mathcal{F}^{-1}\\{T \\ddot X_g\\}` is the linear (not circular)
    convolution; then, by ``variant``:

    - ``"newmark"`` (default; reproduces 23 of the 30 cells): the record at the
      design time step (0.01 s, linearly interpolated), and both responses by
      the paper's Newmark explicit scheme (Eqs. 15-17) from rest over the
      record's span, the same model as the least-squares column. A time-stepping
      run from rest cannot use the part of a non-causal filter's output that
      precedes the record: it is dropped, as on a shaker.
    - ``"frequency-domain"`` (18 of 30): the record at its own time step, and
      responses :math:`X = H(s) F(s)` on the same DFT grid as the filter, so the
      matched floor matches to round-off.

    Least-squares column (both variants): the record at the design time step,
    the Newmark explicit model, the unweighted error vector of Eq. 19, solved
    sparse (or dense, the paper's Eq. 23 baseline). Errors are Eq. 28 over the
    record's span, accelerations relative to the base.

    Parameters
    ----------
    problem
        The problem; its shaker floor is the loaded floor.
    variant
        ``"newmark"`` or ``"frequency-domain"``, as above.
    least_squares_solver
        ``"sparse"`` (lifted KKT) or ``"dense"`` (the paper's G).
    progress
        Called with a line as each column starts (e.g. ``print``), after the
        inputs have been checked.
    """
    if variant not in VARIANTS:
        raise InputError("variant", f"got {variant!r}; expected one of {', '.join(map(repr, VARIANTS))}")
    if least_squares_solver not in ("sparse", "dense"):
        raise InputError("least_squares_solver", f"got {least_squares_solver!r}; expected 'sparse' or 'dense'")
    if problem.n_shakers > 1:
        raise InputError(
            "shakers",
            f"got {problem.n_shakers} shakers; Table II is the paper's one-shaker comparison (give one [shaker])",
        )
    building, shaker = problem.building, problem.shaker
    n = building.n_floors
    columns: list[MethodErrors] = []
    # The paper's horizon is the record itself: no quiet tail.
    motion = problem.record.resampled(problem.design.time_step)
    dt = motion.time_step
    base, top = newmark_models(building, dt, shaker_floors=(problem.shaker_floor,), moving_masses=(shaker.moving_mass,))
    say = progress or (lambda _line: None)
    say(f"Table II, {variant} variant: base-excitation responses at {dt:g} s")
    reference = _newmark_states(base, motion.acceleration)
    reference_x, reference_a = reference[:, :n], reference[:, 2 * n :] / dt**2
    tfm_motion = motion if variant == "newmark" else problem.record
    targets: list[tuple[str, int, int | None, str]] = [(f"tfm_x{i}", i, None, f"x{i}") for i in range(1, n + 1)]
    if n >= 2:
        targets.append((f"tfm_drift{n}{n - 1}", n, n - 1, f"d{n}"))
    for method, floor, lower, target in targets:
        say(f"Table II: {method}")
        result = transfer_function_method(
            building,
            tfm_motion.acceleration,
            tfm_motion.time_step,
            floor=floor,
            lower_floor=lower,
            shaker_floor=problem.shaker_floor,
            shaker_mass=shaker.moving_mass,
        )
        filtered = f"filter by zero-padded DFT of {result.n_fft} samples"
        if variant == "newmark":
            states = _newmark_states(top, result.shaker_acceleration)
            errors = _errors(reference_x, states[:, :n], reference_a, states[:, 2 * n :] / dt**2)
            how = f"{filtered}; responses by Newmark explicit (Eqs. 15-17) from rest"
        else:
            errors = _errors(
                result.base_displacement, result.top_displacement, result.base_acceleration, result.top_acceleration
            )
            how = f"{filtered}; responses X = H(s) F(s) on the same grid"
        columns.append(_column(method, errors, target, tfm_motion, how))
    say(f"Table II: least_squares ({least_squares_solver} solve of Eq. 23)")
    solve = solve_sparse if least_squares_solver == "sparse" else solve_dense
    solution = solve(top, reference)
    errors = _errors(reference_x, solution.states[:, :n], reference_a, solution.states[:, 2 * n :] / dt**2)
    how = f"Newmark explicit (Eqs. 15-17), {least_squares_solver} solve of Eq. 23"
    columns.append(_column("least_squares", errors, None, motion, how))
    return Table2(title=problem.title, n_floors=n, methods=tuple(columns), variant=variant)


@dataclass(frozen=True)
class PaperCell:
    """One published cell of Table II beside its computed value.

    Attributes
    ----------
    key : str
        ``"<method>.<response>"``, e.g. ``"tfm_x1.a3"``.
    computed, paper, difference : float
        Our value, the paper's and ours minus the paper's [-].
    reproduced : bool
        ``abs(difference) <= tolerance``.
    reason : str or None
        Why the cell differs, for every cell not reproduced.
    """

    key: str
    computed: float
    paper: float
    difference: float
    reproduced: bool
    reason: str | None


def compare_with_paper(table: Table2, *, tolerance: float = TOLERANCE) -> tuple[PaperCell, ...]:
    """Every published cell of Table II (30, and the drift column's 6 in
    parentheses) beside the computed value, with the written reason of each
    cell outside ``tolerance`` [-].

    Meaningful for the paper's own problem only (three floors, shaker on the
    roof); for another problem the reasons do not apply and nothing is compared.
    """
    if table.n_floors != 3:
        return ()
    reasons = REASONS.get(table.variant, {})
    cells = []
    for column in table.methods:
        for response, paper in PAPER_TABLE2.get(column.method, {}).items():
            key = f"{column.method}.{response}"
            computed = column.errors[response]
            reproduced = abs(computed - paper) <= tolerance
            reason = None if reproduced else reasons.get(key, "not reproduced; no reason recorded for this variant")
            cells.append(PaperCell(key, computed, paper, computed - paper, reproduced, reason))
    return tuple(cells)


def table2_json(table: Table2, *, tolerance: float = TOLERANCE) -> dict[str, Any]:
    """What ``lsss-opt table2 --json`` writes.

    ``{"variant", "tolerance", "errors": {method: {"x1": e, ..., "r3": e}},
    "paper": {...}, "reproduced": {"<method>.<response>": bool},
    "reasons": {"<method>.<response>": text}}``; ``reasons`` has one entry for
    every cell not reproduced.
    """
    cells = compare_with_paper(table, tolerance=tolerance)
    return {
        "title": table.title,
        "variant": table.variant,
        "tolerance": tolerance,
        "errors": {column.method: dict(column.errors) for column in table.methods},
        "paper": {method: dict(values) for method, values in PAPER_TABLE2.items()} if cells else {},
        "reproduced": {cell.key: cell.reproduced for cell in cells},
        "reasons": {cell.key: cell.reason for cell in cells if cell.reason is not None},
    }


def format_table2(table: Table2, *, tolerance: float = TOLERANCE) -> str:
    """Table II as text: computed value, the paper's and the difference, then
    the reason of every cell not reproduced within ``tolerance``."""
    n = table.n_floors
    cells = {cell.key: cell for cell in compare_with_paper(table, tolerance=tolerance)}
    compare = bool(cells)
    lines = [f"Table II: normalised RMS tracking errors (Eq. 28) -- {table.title}", ""]
    floor_names = {n: "roof"} | {i: f"floor {i}" for i in range(1, n)}
    header = f"{'response':<22}" + "".join(f"{c.method:>24}" for c in table.methods)
    lines.append(header)
    sub = f"{'':<22}" + "".join(f"{'ours  paper   diff':>24}" if compare else f"{'ours':>24}" for _ in table.methods)
    lines.append(sub)
    for kind, label in (("x", "displacement"), ("a", "acceleration"), ("d", "story drift"), ("r", "story rel. acc.")):
        for floor in range(n, 0, -1):
            key = f"{kind}{floor}"
            row = []
            for column in table.methods:
                value = column.errors[key]
                mark = "*" if column.target == key else " "
                cell = cells.get(f"{column.method}.{key}")
                if cell is None:
                    row.append(f"{value:>9.3f}{mark}" + (" " * 14 if compare else ""))
                else:
                    flag = " " if cell.reproduced else "!"
                    row.append(f"{value:>9.3f}{mark}{cell.paper:>6.3f}{cell.difference:>+7.3f}{flag}")
            lines.append(f"{floor_names[floor] + ' ' + label:<22}" + "".join(f"{text:>24}" for text in row))
        lines.append("")
    lines.append("* the response the method matches by construction.")
    lines.append("story drift / rel. acc. of floor i: x_i - x_(i-1) (the paper gives them for the drift column only).")
    lines.append("")
    other = [variant for variant in VARIANTS if variant != table.variant]
    lines.append(
        f"variant: {table.variant}{' (the default)' if table.variant == VARIANTS[0] else ''};"
        f" also: {', '.join(other)} (lsss-opt table2 --variant NAME)."
    )
    for column in table.methods:
        lines.append(
            f"{column.method}: {column.discretization}; time step {column.time_step:g} s,"
            f" {column.n_samples} samples; record: {column.record}"
        )
    if compare:
        primary = [cell for key, cell in cells.items() if key.split(".")[1][0] in "xa"]
        inner = [cell for key, cell in cells.items() if key.split(".")[1][0] in "dr"]
        lines.append("")
        lines.append(
            f"Reproduced within {tolerance:g}: {sum(c.reproduced for c in primary)} of the {len(primary)} cells,"
            f" and {sum(c.reproduced for c in inner)} of the drift column's {len(inner)} in parentheses."
            " Not reproduced (marked !), and why:"
        )
        for cell in cells.values():
            if not cell.reproduced:
                lines.append(
                    textwrap.fill(
                        f"{cell.key} (ours {cell.computed:.3f}, paper {cell.paper:.3f}): {cell.reason}",
                        width=118,
                        initial_indent="- ",
                        subsequent_indent="  ",
                    )
                )
    return "\n".join(lines)
