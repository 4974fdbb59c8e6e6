"""Machine-readable outputs of a design: ``design.json`` and ``command.csv``."""

from __future__ import annotations

import io
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import InputError
from ..problem import Problem
from ._result import CommandDesign

if TYPE_CHECKING:
    from ..recording import Recording

__all__ = ["COMMAND_COLUMNS", "design_report", "read_command_csv", "read_command_samples", "write_command_csv"]

#: Columns of command.csv, in order, all SI.
COMMAND_COLUMNS = ("time_s", "xc_m", "xsa_m", "xs_m", "force_n", "flow_m3_s")


def write_command_csv(design: CommandDesign) -> str:
    """The command and the coupled model's shaker displacement, stroke, force
    and flow at each design sample, as CSV text (SI units, header row)."""
    verification = design.verification
    if verification is None:
        raise ValueError("a design without a command has no command.csv")
    table = np.column_stack(
        [
            design.time,
            design.command,
            verification.shaker_displacement,
            verification.stroke,
            verification.force,
            verification.flow,
        ]
    )
    buffer = io.StringIO()
    buffer.write(",".join(COMMAND_COLUMNS) + "\n")
    np.savetxt(buffer, table, delimiter=",", fmt="%.10g")
    return buffer.getvalue()


def read_command_csv(path: str | Path) -> Recording:
    """Read a ``command.csv`` (from :func:`write_command_csv`) back.

    Returns
    -------
    Recording
        Channels ``xc`` (the command) [m] and, when present, ``xsa``, ``xs`` [m],
        ``force`` [N], ``flow`` [m^3/s], at the design time step.
    """
    from ..recording import read_recording

    recording = read_recording(path, format="csv")
    if "xc" not in recording.names:
        raise InputError(f"command {path}", "has no 'xc_m' column; expected a command.csv written by 'lsss-opt design'")
    return recording


def read_command_samples(
    path: str | Path, *, time_step: float, n_samples: int | None = None, field: str = "--command"
) -> np.ndarray:
    """The command samples :math:`x_c` [m] (column ``xc_m``) of a design's or an iteration's ``command.csv``.

    Its ``time_s`` column must be ``time_step`` [s] apart from 0 s and, when ``n_samples`` is given, have
    that many rows: a command for another problem is refused naming both steps, never resampled.
    """
    import csv

    file = Path(path)
    if not file.is_file():
        raise InputError(field, f"file {str(file)!r} not found")
    with file.open(newline="", encoding="utf-8") as stream:
        rows = list(csv.DictReader(stream))
    if not rows or "xc_m" not in rows[0] or "time_s" not in rows[0]:
        raise InputError(
            field, f"{file} has no 'time_s' and 'xc_m' columns; expected a command.csv from 'lsss-opt design'"
        )
    try:
        table = np.array([[float(row["time_s"]), float(row["xc_m"])] for row in rows])
    except (TypeError, ValueError):
        raise InputError(field, f"{file} has a non-numeric or missing time_s/xc_m value") from None
    if table.shape[0] < 2 or not np.all(np.isfinite(table)):
        raise InputError(field, f"{file} has {table.shape[0]} finite rows; expected the problem's design samples")
    times = table[:, 0]
    step = float(times[-1] - times[0]) / (times.size - 1)
    uneven = float(np.max(np.abs(np.diff(times) - step)))
    if abs(step - time_step) > 1e-6 * time_step or uneven > 1e-6 * time_step + 1e-9 or abs(times[0]) > 1e-9:
        raise InputError(
            field,
            f"{file} has time step {step:g} s (time_s from {times[0]:g} s); the problem's design.time_step is"
            f" {time_step:g} s from 0 s: design the command for this problem or resample it",
        )
    if n_samples is not None and times.size != n_samples:
        raise InputError(field, f"{file} has {times.size} samples; the problem's design has {n_samples}")
    return table[:, 1]


def design_report(design: CommandDesign, problem: Problem, *, nrms_threshold: float = 0.15) -> dict[str, Any]:
    """Everything ``design.json`` holds, as plain JSON types; ``fidelity_ok``
    says whether every floor's displacement NRMS is at most ``nrms_threshold``."""
    report = {
        "status": design.status.value,
        "verified": design.verified,
        "fidelity_ok": design.fidelity_ok(nrms_threshold),
        "nrms_threshold": nrms_threshold,
        "message": design.message,
        "solver": design.solver,
        "solver_status": design.solver_status,
        "solver_status_mapped": design.solver_result_status.value,
        "solver_chain": list(design.solver_chain),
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
        "limits": design.limits,
        "design_limits": design.design_limits,
        "margin": problem.design.margin,
        "smoothing": problem.design.smoothing,
        "command_rate_limit_m_s": problem.design.command_rate_limit,
        "peaks": design.peaks,
        "peak_times_s": design.peak_times,
        "utilization": design.utilization,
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
        },
    }
    if design.scenarios is not None:
        report["scenarios"] = design.scenarios.to_dict()
    return report
