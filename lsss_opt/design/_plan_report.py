"""A plan design's fidelity a floor and a direction, its torsion and its shakers' plan positions
(``design.json``'s ``plan``, the report page's plan section; issue 20)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..model import base_response, plan_nrms, torsion_nrms, tracked_points
from ..problem import Problem
from ._result import CommandDesign

__all__ = ["plan_fidelity", "plan_html", "plan_response_figure", "plan_sentences", "plan_view_figure"]


def _finite(value: float) -> float | None:
    return None if not math.isfinite(value) else float(value)


def _worst(values: list[float]) -> float | None:
    finite = [value for value in values if math.isfinite(value)]
    return max(finite) if finite else None


def plan_fidelity(design: CommandDesign, problem: Problem, *, nrms_threshold: float) -> dict[str, Any]:
    """``design.json``'s ``plan``: every tracked point's x and y displacement NRMS (Eq. 28, ``null`` where the
    record does not excite it), each floor's worst in x, in y and its rotation's NRMS, the worst a direction,
    and a plain statement of what is not reproduced (above ``nrms_threshold`` [-])."""
    building = problem.building
    shakers = [
        {"floor": floor, "at_m": list(shaker.at or (0.0, 0.0)), "direction": list(shaker.direction or (1.0, 0.0))}
        for shaker, floor in zip(problem.shakers, problem.shaker_floors, strict=True)
    ]
    out: dict[str, Any] = {
        "dofs": list(building.dof_names),
        "plan_m": None if building.plan is None else list(building.plan),
        "tracked_points_m": [list(point) for point in problem.design.track or ()],
        "shakers": shakers,
        "record_x": list(problem.ground_motion.history),
        "record_y": None if problem.ground_motion_y is None else list(problem.ground_motion_y.history),
        "assumption": "every floor's centre of mass on one vertical line; points measured from it",
    }
    if design.verification is None:
        return out
    states, acceleration = base_response(problem, problem.ground_motion.acceleration)
    n = building.n_floors
    reference = states[1:, :n]
    got = design.verification.displacement[1:]
    _, detail = plan_nrms(problem, reference, got, acceleration[1:], design.verification.acceleration[1:])
    torsion = torsion_nrms(problem, reference, got)
    points = tracked_points(problem)
    floors = []
    for floor in range(1, building.n_stories + 1):
        row: dict[str, Any] = {"floor": floor}
        for direction in "xy":
            row[direction] = _worst([detail[p.name] for p in points if p.floor == floor and p.direction == direction])
        row["torsion"] = _finite(torsion[f"rz{floor}"])
        floors.append(row)
    directions = {
        "x": _worst([detail[p.name] for p in points if p.direction == "x"]),
        "y": _worst([detail[p.name] for p in points if p.direction == "y"]),
        "torsion": _worst(list(torsion.values())),
    }
    out.update(
        nrms={name: _finite(value) for name, value in detail.items()},
        torsion_nrms={name: _finite(value) for name, value in torsion.items()},
        floors=floors,
        directions=directions,
        reproduced={key: (value is not None and value <= nrms_threshold) for key, value in directions.items()},
    )
    out["statement"] = plan_sentences(directions, nrms_threshold)
    return out


def plan_sentences(directions: dict[str, float | None], nrms_threshold: float) -> list[str]:
    """One plain sentence a direction (x, y, torsion): reproduced or not, with its worst NRMS."""
    words = {"x": "the x response", "y": "the y response", "torsion": "the torsion"}
    lines = []
    for key, value in directions.items():
        if value is None:
            lines.append(f"{words[key].capitalize()} is not excited by the record (not tracked).")
        elif value <= nrms_threshold:
            lines.append(f"{words[key].capitalize()} is reproduced (largest NRMS {value:.3f} <= {nrms_threshold:g}).")
        else:
            lines.append(
                f"{words[key].capitalize()} is NOT reproduced (largest NRMS {value:.3f} > {nrms_threshold:g})."
            )
    return lines


def plan_view_figure(problem: Problem) -> bytes:
    """A plan view: the outline, the tracked points and every shaker's position and direction (PNG)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    building = problem.building
    figure, axes = plt.subplots(figsize=(6, 4))
    if building.plan is not None:
        hx, hy = building.plan[0] / 2, building.plan[1] / 2
        axes.plot([-hx, hx, hx, -hx, -hx], [-hy, -hy, hy, hy, -hy], color="0.3")
    span = max(building.plan) if building.plan is not None else 10.0
    for point in problem.design.track or ():
        axes.plot(*point, "o", color="tab:blue", markersize=5)
    for index, (shaker, floor) in enumerate(zip(problem.shakers, problem.shaker_floors, strict=True)):
        at = np.array(shaker.at or (0.0, 0.0))
        direction = np.array(shaker.direction or (1.0, 0.0)) * 0.12 * span
        axes.annotate(
            "", xy=at + direction, xytext=at - direction, arrowprops={"arrowstyle": "<->", "color": "tab:red"}
        )
        axes.text(*(at + 0.02 * span), f"shaker {index + 1} (floor {floor})", fontsize=8, color="tab:red")
    axes.plot(0, 0, "+", color="k")
    axes.set_aspect("equal")
    axes.set_xlabel("x [m] from the centre of mass")
    axes.set_ylabel("y [m]")
    axes.set_title("Plan: shakers (red, push along the arrow) and tracked points (blue)")
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=90, bbox_inches="tight")
    plt.close(figure)
    return buffer.getvalue()


def plan_html(design: CommandDesign, problem: Problem, nrms_threshold: float) -> str:
    """The report page's plan section ("" for a planar building): what is reproduced a direction, the
    fidelity a floor and a direction with the torsion, and the plan view of the shakers."""
    import html

    from .._html import figure_html, table_html
    from ..plan import is_plan

    if not is_plan(problem.building):
        return ""
    fidelity = plan_fidelity(design, problem, nrms_threshold=nrms_threshold)
    statement = "".join(f"<li>{html.escape(line)}</li>" for line in fidelity.get("statement", []))

    def cell(value: float | None) -> str:
        if value is None:
            return "not excited"
        css = ' class="over"' if value > nrms_threshold else ""
        return f"<span{css}>{value:.3f}</span>"

    rows = [
        [str(row["floor"]), cell(row["x"]), cell(row["y"]), cell(row["torsion"])] for row in fidelity.get("floors", [])
    ]
    table = table_html(["floor", "x (worst tracked point)", "y (worst tracked point)", "torsion rz"], rows)
    figure = figure_html(
        "Plan view",
        "The plan outline, the tracked points and each shaker's position and direction.",
        plan_view_figure(problem),
        alt="plan view of the shakers",
    )
    if design.verification is not None:
        figure += figure_html(
            "The roof in plan",
            "Each tracked point's x and y displacement and the roof's rotation: under the command (orange)"
            " against base excitation (black).",
            plan_response_figure(design, problem),
            alt="roof displacements in plan and torsion",
        )
    return f"<h2>In plan: fidelity a floor and a direction, and the torsion</h2><ul>{statement}</ul>{table}{figure}"


def plan_response_figure(design: CommandDesign, problem: Problem) -> bytes:
    """The roof in plan: every tracked point's x and y displacement and the rotation, under the command
    against base excitation (PNG)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    building = problem.building
    n = building.n_floors
    states, _ = base_response(problem, problem.ground_motion.acceleration)
    reference, got = states[:, :n], design.verification.displacement
    roof = [point for point in tracked_points(problem) if point.floor == building.n_stories]
    labels = sorted({point.label for point in roof}, key=[point.label for point in roof].index)
    figure, axes = plt.subplots(len(labels) + 1, 2, figsize=(9, 1.7 * (len(labels) + 1)), sharex=True, squeeze=False)
    steps = min(reference.shape[0], got.shape[0], design.time.size)
    t = design.time[:steps]
    for row, label in enumerate(labels):
        for column, direction in enumerate("xy"):
            point = next(p for p in roof if p.label == label and p.direction == direction)
            axis = axes[row, column]
            axis.plot(t, 1000 * reference[:steps] @ point.row, color="k", lw=1.0, label="base excitation")
            axis.plot(t, 1000 * got[:steps] @ point.row, color="C1", lw=0.7, label="under the command")
            axis.set_ylabel(f"{label} u{direction} [mm]", fontsize=8)
    rz = 3 * building.n_stories - 1
    for column in (0, 1):
        axis = axes[-1, column]
        axis.plot(t, 1e3 * reference[:steps, rz], color="k", lw=1.0)
        axis.plot(t, 1e3 * got[:steps, rz], color="C1", lw=0.7)
        axis.set_ylabel("rz [mrad]", fontsize=8)
        axis.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    axes[0, 0].set_title(f"Roof (floor {building.n_stories}), x at each tracked point", fontsize=9)
    axes[0, 1].set_title("y at each tracked point; the torsion below", fontsize=9)
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=80, bbox_inches="tight")
    plt.close(figure)
    return buffer.getvalue()
