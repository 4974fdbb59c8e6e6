"""The nonlinear design's writers: ``command.csv``, ``design.json`` and ``report.html`` (hysteresis loops of
target and prediction, peak and residual drifts)."""

from __future__ import annotations

import html
import io
from typing import Any

import numpy as np

from ...problem import Problem
from .._report import design_report
from ._result import NonlinearDesign

__all__ = ["nonlinear_command_csv", "nonlinear_json", "nonlinear_report_html"]


def nonlinear_command_csv(design: NonlinearDesign) -> str:
    """The command and the verification's moving-mass displacement, stroke, force and flow at each sample
    (one shaker), the linear design's columns."""
    if design.command is None:
        raise ValueError("a design without a command has no command.csv")
    predicted = design.predicted
    names = ("x_sa", "stroke", "force", "flow")
    table = np.column_stack(
        [design.time, np.reshape(design.command, (design.time.size, -1))[:, 0]] + [predicted[name] for name in names]
    )
    buffer = io.StringIO()
    buffer.write("time_s,xc_m,xsa_m,xs_m,force_n,flow_m3_s\n")
    np.savetxt(buffer, table, delimiter=",", fmt="%.10g")
    return buffer.getvalue()


def nonlinear_json(design: NonlinearDesign, problem: Problem, *, nrms_threshold: float) -> dict[str, Any]:
    """``design.json``: the SCP's numbers, the linear starting design's report under ``linear_design``."""
    report = design.summary()
    report["reproduces_record"] = bool(design.verified and max(design.nrms.values()) <= nrms_threshold)
    report["linear_design"] = design_report(design.linear, problem, nrms_threshold=nrms_threshold)
    return report


def nonlinear_report_html(design: NonlinearDesign, problem: Problem) -> str:
    """One self-contained page: the verdict, the drifts and every hysteretic story's loop."""
    import matplotlib

    from ..._figures import png

    matplotlib.use("Agg")
    import base64

    import matplotlib.pyplot as plt

    rows = "".join(
        f"<tr><td>{name}</td>"
        + "".join(
            f"<td>{values[name] * 1e3:.3f}</td>"
            for values in (
                design.target_drift_peaks,
                design.drift_peaks,
                design.target_residual_drifts,
                design.residual_drifts,
            )
        )
        + "</tr>"
        for name in design.drift_peaks
    )
    figures = []
    for story, loop in design.loops.items():
        figure, axes = plt.subplots(figsize=(5.5, 4.0))
        axes.plot(loop["target_drift"] * 1e3, loop["target_force"] / 1e3, label="target (base excitation)", lw=1.2)
        axes.plot(loop["drift"] * 1e3, loop["force"] / 1e3, "--", label="prediction (command, solve_ivp)", lw=1.0)
        axes.set_xlabel(f"{story} drift [mm]")
        axes.set_ylabel(f"{story} force [kN]")
        axes.legend()
        axes.grid(alpha=0.3)
        encoded = base64.b64encode(png(figure)).decode("ascii")
        plt.close(figure)
        figures.append(
            f"<h3>{html.escape(story)}: story force against drift</h3>"
            f'<img alt="hysteresis loop of {html.escape(story)}" src="data:image/png;base64,{encoded}">'
        )
    nrms = ", ".join(f"{name} {value:.3f}" for name, value in design.nrms.items())
    nrms_linear = ", ".join(f"{name} {value:.3f}" for name, value in design.nrms_linear.items())
    notes = "".join(f"<li>{html.escape(note)}</li>" for note in design.notes)
    return (
        "<!doctype html><html><head><meta charset='utf-8'>"
        f"<title>{html.escape(problem.title)}: nonlinear design</title></head><body>"
        f"<h1>{html.escape(problem.title)}</h1>"
        f"<p><b>{html.escape(design.status)}</b>: {html.escape(design.message)}</p>"
        f"<p>SCP steps taken: {design.n_steps} of {len(design.steps)} tried, {design.design_time:.1f} s"
        f" (linear design {design.linear_time:.1f} s). Floor NRMS {nrms}; the linear design's on the yielding"
        f" building {nrms_linear}.</p><ul>{notes}</ul>"
        "<h2>Story drifts [mm]</h2><table border='1'><tr><th>story</th><th>target peak</th><th>predicted peak</th>"
        f"<th>target residual</th><th>predicted residual</th></tr>{rows}</table>"
        f"<h2>Hysteresis loops</h2>{''.join(figures)}</body></html>\n"
    )
