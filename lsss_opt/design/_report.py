"""Machine-readable outputs of a design: ``design.json`` and ``command.csv``."""

from __future__ import annotations

import io
import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .._signals import nest_per_shaker
from ..errors import InputError
from ..plan import is_plan
from ..problem import Problem
from ..solvers import hpipm_library
from ._html import beyond_capacity, fidelity_ok
from ._plan_report import plan_fidelity
from ._result import CommandDesign

if TYPE_CHECKING:
    from ..recording import Recording

__all__ = [
    "COMMAND_COLUMNS",
    "checked_on",
    "command_columns",
    "design_report",
    "read_command_csv",
    "read_command_samples",
    "read_command_table",
    "write_command_csv",
]

#: Columns of command.csv, in order, all SI.
COMMAND_COLUMNS = ("time_s", "xc_m", "xsa_m", "xs_m", "force_n", "flow_m3_s")


def command_columns(n_shakers: int) -> tuple[str, ...]:
    """Columns of ``command.csv``: :data:`COMMAND_COLUMNS` for one shaker; for k > 1,
    ``time_s`` then, shaker by shaker, ``xc{i}_m, xsa{i}_m, xs{i}_m, force{i}_n, flow{i}_m3_s``."""
    if n_shakers == 1:
        return COMMAND_COLUMNS
    groups = (("xc", "m"), ("xsa", "m"), ("xs", "m"), ("force", "n"), ("flow", "m3_s"))
    return ("time_s", *(f"{name}{i}_{unit}" for i in range(1, n_shakers + 1) for name, unit in groups))


def write_command_csv(design: CommandDesign) -> str:
    """The command and the coupled model's shaker displacement, stroke, force
    and flow at each design sample, as CSV text (SI units, header row); one
    group of columns a shaker with several (:func:`command_columns`)."""
    verification = design.verification
    if verification is None:
        raise ValueError("a design without a command has no command.csv")
    commands = design.command.reshape(design.command.shape[0], -1)
    count = commands.shape[1]
    columns = [design.time]
    for index in range(count):
        for values in (
            commands,
            verification.shaker_displacement,
            verification.stroke,
            verification.force,
            verification.flow,
        ):
            columns.append(values.reshape(values.shape[0], -1)[:, index])
    table = np.column_stack(columns)
    buffer = io.StringIO()
    buffer.write(",".join(command_columns(count)) + "\n")
    np.savetxt(buffer, table, delimiter=",", fmt="%.10g")
    return buffer.getvalue()


def read_command_csv(path: str | Path) -> Recording:
    """Read a ``command.csv`` (from :func:`write_command_csv`) back.

    Returns
    -------
    Recording
        Channels ``xc`` (the command) [m] and, when present, ``xsa``, ``xs`` [m],
        ``force`` [N], ``flow`` [m^3/s], at the design time step (``xc1``, ``xsa1``,
        ... with several shakers).
    """
    from ..recording import read_recording

    recording = read_recording(path, format="csv")
    if "xc" not in recording.names and "xc1" not in recording.names:
        raise InputError(f"command {path}", "has no 'xc_m' column; expected a command.csv written by 'lsss-opt design'")
    return recording


#: A command column: ``xc_m`` (one shaker), ``xc<i>_m`` (shaker i of several) or ``xc_<name>_m`` (a named channel).
_COMMAND_COLUMN = re.compile(r"^xc(?:(?P<number>[0-9]+)|_(?P<name>.+?))?_m$")


def read_command_table(path: str | Path, *, field: str = "--command") -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The one reader of a ``command.csv``: its ``time_s`` [s] and command columns [m] by channel.

    Channels: ``shaker`` for ``xc_m`` (one shaker), ``shaker<i>`` for ``xc<i>_m``
    (several, in file order), ``<name>`` for ``xc_<name>_m``. At least two rows,
    every value finite; the callers check the time base for their use.
    """
    import csv

    file = Path(path)
    if not file.is_file():
        raise InputError(field, f"file {str(file)!r} not found")
    try:
        with file.open(newline="", encoding="utf-8") as stream:
            reader = csv.reader(stream)
            header = [column.strip() for column in next(reader, [])]
            rows = [row for row in reader if row]
    except UnicodeDecodeError as exc:
        raise InputError(field, f"{file} is not UTF-8 text (byte {exc.start}); expected a command.csv") from None
    twice = sorted({column for column in header if header.count(column) > 1})
    if twice:
        raise InputError(field, f"{file} has the column {twice[0]!r} twice; expected each column once")
    channels: dict[str, int] = {}
    for index, column in enumerate(header):
        match = _COMMAND_COLUMN.match(column)
        if match:
            number, name = match.group("number"), match.group("name")
            channels[f"shaker{number}" if number else (name or "shaker")] = index
    if "time_s" not in header or not channels:
        raise InputError(
            field, f"{file} has no 'time_s' and 'xc_m' columns; expected a command.csv from 'lsss-opt design'"
        )
    wanted = [header.index("time_s"), *channels.values()]
    try:
        table = np.array([[float(row[i]) for i in wanted] for row in rows])
    except (TypeError, ValueError, IndexError):
        raise InputError(field, f"{file} has a non-numeric or missing time_s/xc_m value") from None
    if table.shape[0] < 2 or not np.all(np.isfinite(table)):
        raise InputError(field, f"{file} has {table.shape[0]} finite rows; expected the problem's design samples")
    return table[:, 0], {channel: table[:, 1 + i] for i, channel in enumerate(channels)}


def read_command_samples(
    path: str | Path,
    *,
    time_step: float,
    n_samples: int | None = None,
    field: str = "--command",
    n_shakers: int | None = None,
) -> np.ndarray:
    """The command samples :math:`x_c` [m] of a design's or an iteration's ``command.csv``:
    column ``xc_m`` (N,), or ``xc1_m .. xck_m`` (N, k) with several shakers.

    Its ``time_s`` column must be ``time_step`` [s] apart from 0 s and, when ``n_samples`` is given, have
    that many rows: a command for another problem is refused naming both steps, never resampled. With
    ``n_shakers``, the file must have that many command columns.
    """
    file = Path(path)
    times, channels = read_command_table(file, field=field)
    step = float(times[-1] - times[0]) / (times.size - 1)
    uneven = float(np.max(np.abs(np.diff(times) - step)))
    if abs(step - time_step) > 1e-6 * time_step or uneven > 1e-6 * time_step + 1e-9 or abs(times[0]) > 1e-9:
        raise InputError(
            field,
            f"{file} has time step {step:g} s (time_s from {times[0]:g} s); the problem's design.time_step is"
            f" {time_step:g} s from 0 s: design the command for this problem or resample it",
        )
    columns = list(channels.values())
    if n_shakers is not None and len(columns) != n_shakers:
        raise InputError(field, f"{file} has {len(columns)} command column(s); the problem has {n_shakers} shaker(s)")
    if n_samples is not None and columns[0].size != n_samples:
        raise InputError(field, f"{file} has {columns[0].size} samples; the problem's design has {n_samples}")
    return columns[0] if len(columns) == 1 else np.column_stack(columns)


def design_report(design: CommandDesign, problem: Problem, *, nrms_threshold: float = 0.15) -> dict[str, Any]:
    """Everything ``design.json`` holds, as plain JSON types; ``fidelity_ok``
    says whether every floor's displacement NRMS is at most ``nrms_threshold``."""
    report = {
        "status": design.status.value,
        "verified": design.verified,
        "fidelity_ok": fidelity_ok(design, nrms_threshold),
        "beyond_capacity": beyond_capacity(design, nrms_threshold),
        "nrms_threshold": nrms_threshold,
        "message": design.message,
        "solver": design.solver,
        "solver_status": design.solver_status,
        "solver_status_mapped": design.solver_result_status.value,
        "solver_chain": list(design.solver_chain),
        # which HPIPM (the AVX2/FMA acados build or the portable casadi one) where the design tried hpipm
        "hpipm_library": hpipm_library() if "hpipm" in {design.solver, *(t.solver for t in design.tries)} else None,
        "solver_tries": [entry.to_dict() for entry in design.tries],
        "record_amplitude": design.record_amplitude,
        "memory_estimate_bytes": design.memory_estimate,
        "force_content": design.force_content,
        "build_time_s": design.build_time,
        "solve_time_s": design.solve_time,
        "verify_time_s": design.verify_time,
        "iterations": design.iterations,
        "refinements": design.refinements,
        "intersample_constraints": design.intersample_constraints,
        "limits": nest_per_shaker(design.limits),
        "design_limits": nest_per_shaker(design.design_limits),
        "margin": problem.design.margin,
        "smoothing": problem.design.smoothing,
        "command_rate_limit_m_s": problem.design.command_rate_limit,
        "peaks": nest_per_shaker(design.peaks),
        "peak_times_s": nest_per_shaker(design.peak_times),
        "utilization": nest_per_shaker(design.utilization),
        "nrms": design.nrms,
        "nrms_predicted": design.nrms_predicted,
        "active_limits": [
            {"limit": a.limit, "start_s": a.start, "end_s": a.end, "side": a.side} for a in design.active
        ],
        "objective": design.objective if np.isfinite(design.objective) else None,
        "residuals": design.residuals,
        "solver_settings": {
            key: value if isinstance(value, (bool, int, float, str)) or value is None else str(value)
            for key, value in design.solver_settings.items()
        },
        "model": design.model,
        "notes": list(design.notes),
        "force_definition": "F = m_s * xdd_sa (Newton's law on the moving mass)",
        "problem": {
            "title": problem.title,
            "file": str(problem.source) if problem.source else None,
            "time_step_s": problem.design.time_step,
            "n_samples": problem.ground_motion.n_samples,
            "record": list(problem.ground_motion.history),
            "shaker": problem.shaker.name,
            "shaker_floor": problem.shaker_floor,
            **(
                {}
                if problem.n_shakers == 1
                else {
                    "shakers": [
                        {"name": shaker.name, "floor": floor}
                        for shaker, floor in zip(problem.shakers, problem.shaker_floors, strict=True)
                    ]
                }
            ),
        },
    }
    report["checked_on"] = checked_on(design)
    if is_plan(problem.building):  # fidelity a floor and a direction, the torsion, the shakers in plan
        report["plan"] = plan_fidelity(design, problem, nrms_threshold=nrms_threshold)
    if design.sensitivity is not None:
        report["sensitivity"] = design.sensitivity.to_dict()
    if design.scenarios is not None:
        report["scenarios"] = design.scenarios.to_dict()
    return report


def checked_on(design: CommandDesign) -> str:
    """What the design's safety claim was checked on, in a few words (``design.json``'s ``checked_on``)."""
    if design.verification is None:
        return "nothing: no command was verified"
    where = "the model" if design.scenarios is None else f"{design.scenarios.count} scenarios of the uncertainty set"
    if design.sensitivity is None:
        return where
    guarded = ", its margins sized by that table" if design.sensitivity.guarded else ""
    return f"{where}; plausible plants by a sensitivity table (first order){guarded}"
