"""Outputs of an iteration: ``iteration.json`` and a self-contained ``report.html``."""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..._html import limit_header, limit_text, limit_unit
from ..._scorecard_report import scorecard_html
from ...limits import limit_word
from ...problem import Problem
from ._overlays import error_spectra, overlay_figure, spectra_figure
from ._result import IterationResult

__all__ = ["iteration_html", "iteration_json"]


def _floats(values: dict[str, float]) -> dict[str, float | None]:
    return {key: (float(value) if np.isfinite(value) else None) for key, value in values.items()}


def iteration_json(result: IterationResult, problem: Problem) -> dict[str, Any]:
    """Everything ``iteration.json`` holds, as plain JSON types."""
    return {
        "iteration": result.iteration,
        "status": result.status.value,
        "updated": result.updated,
        "message": result.message,
        "run_scale": result.run_scale,
        "delay_s": result.delay,
        "delay_estimated": result.delay_estimated,
        "target": result.target,
        "target_description": result.target_description,
        "measured_nrms": _floats(result.measured_nrms),
        "predicted_nrms": _floats(result.predicted_nrms),
        "nrms_by_target": {
            name: {
                "description": target.description,
                "aimed_at": name == result.target,
                "measured": _floats(result.measured_nrms_by_target.get(name, {})),
                "predicted": _floats(result.predicted_nrms_by_target.get(name, {})),
            }
            for name, target in result.targets.items()
        },
        "measured_peaks": _floats(result.measured_peaks),
        "run_check": None if result.run_check is None else result.run_check.to_dict(result.limits),
        "predicted_peaks": _floats(result.predicted_peaks),
        "predicted_peak_error": _floats(result.predicted_peak_error),
        "predicted_peak_bound": _floats(result.predicted_peak_bound),
        "predicted_peak_error_from": (
            "the largest played-minus-predicted difference estimated from the run's error transfer from the command"
            " (the change's model error and the run's own error between the samples), plus 3 sigma of the channel's"
            " noise divided by the run's level; the limits are lowered by it (a command kept after a full-scale run:"
            " the run's peak plus the guard's allowance)"
        ),
        "change_error": None if result.change_error is None else result.change_error.to_dict(),
        "limits": _floats(result.limits),
        "utilization": _floats(result.utilization),
        "objective_measured": result.objective_measured if np.isfinite(result.objective_measured) else None,
        "objective_predicted": result.objective_predicted if np.isfinite(result.objective_predicted) else None,
        "step_penalty": _floats(result.step_penalty),
        "flow_source": result.flow_source,
        "highpass_hz": result.highpass_hz,
        "displacement_from": (
            "the model's displacement plus the acceleration error (measured - model, both low-passed alike)"
            f" integrated twice from rest (trapezoidal), each integral high-passed at {result.highpass_hz:.3g} Hz"
            " (zero-phase Butterworth)"
        ),
        "channels": result.channels,
        "error_spectra": error_spectra(result),
        "model_update": None if result.plant_fit is None else result.plant_fit.to_dict(),
        "scorecard": {
            "measured": None if result.measured_scorecard is None else result.measured_scorecard.to_dict(),
            "predicted": None
            if result.design is None or result.design.scorecard is None
            else result.design.scorecard.to_dict(),
        },
        "hysteresis_fit": result.hysteresis_fit,
        "build_time_s": result.build_time,
        "solve_time_s": result.solve_time,
        "problem": {
            "title": problem.title,
            "file": str(problem.source) if problem.source else None,
            "time_step_s": problem.design.time_step,
            "n_samples": problem.ground_motion.n_samples,
            "scale": problem.scale,
        },
    }


def _allowance(result: IterationResult, key: str) -> str:
    if result.run_check is None:
        return ""
    fraction = result.run_check.allowance[key] / result.limits[key]
    return f"{fraction:.1%}" + (" (capped at the margin)" if result.run_check.capped[key] else "")


def _peak_row(result: IterationResult, key: str) -> str:
    """One limit's row, in the design report's units (mm... kN, l/min: :mod:`lsss_opt._html`); a measured
    peak over its capacity, or a next command's over it with its error, in red."""
    nan = float("nan")
    limit = result.limits[key]

    def value(number: float, *, over: bool = False) -> str:
        css = ' class="over"' if over else ""
        return f"<td{css}>{limit_text(key, number)}</td>" if np.isfinite(number) else "<td></td>"

    measured = result.measured_peaks.get(key, nan)
    bound = result.predicted_peak_bound.get(key, nan) / limit
    bound_css = ' class="over"' if bound > 1 else ""
    return (
        f"<tr><td>{html.escape(limit_header(key))}</td>{value(limit)}{value(measured, over=measured > limit)}"
        f"<td>{_allowance(result, key)}</td>{value(result.predicted_peaks.get(key, nan))}"
        f"{value(result.predicted_peak_error.get(key, nan))}<td>{result.utilization.get(key, nan):.3f}</td>"
        f"<td{bound_css}>{bound:.3f}</td></tr>"
    )


def _overloads(result: IterationResult) -> str:
    """A red line for every measured peak over its capacity (within the allowance, or the run is refused)."""
    over = [key for key, peak in result.measured_peaks.items() if key in result.limits and peak > result.limits[key]]
    if not over:
        return ""
    words = "; ".join(
        f"{limit_word(key, long=True)} {limit_text(key, result.measured_peaks[key])}{limit_unit(key)} >"
        f" {limit_text(key, result.limits[key])}{limit_unit(key)}"
        f" ({result.measured_peaks[key] / result.limits[key]:.3f} of capacity)"
        for key in over
    )
    return f'<p class="over">The measured run went over a capacity: {html.escape(words)}.</p>'


def _largest(nrms: dict[str, float | None]) -> float:
    return max((v for k, v in nrms.items() if k[0] == "x" and v is not None), default=float("nan"))


def _png(figure: Any, **margins: float) -> str:
    import matplotlib.pyplot as plt

    from ..._figures import fixed_layout

    buffer = io.BytesIO()
    fixed_layout(figure, **{"top": 0.25, "bottom": 0.5, "right": 0.15, **margins})  # not tight_layout's measuring
    figure.savefig(buffer, format="png", dpi=100)
    plt.close(figure)
    return base64.b64encode(buffer.getvalue()).decode("ascii")


def _figures(result: IterationResult, history: Sequence[dict[str, Any]]) -> dict[str, str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..._figures import FULL_WIDTH_BUCKETS, thin

    def line(axis: Any, time: Any, values: Any, *style: str, **keywords: Any) -> None:
        # Each bucket's minimum and maximum: what a panel 1,000 pixels wide shows of the samples, peaks kept.
        axis.plot(*thin(time, values, FULL_WIDTH_BUCKETS), *style, **keywords)

    figures = {}
    t = result.time
    n = result.target_displacement.shape[1]
    figure, axes = plt.subplots(n, 1, figsize=(10, 2.2 * n), sharex=True, squeeze=False)
    for i in range(n):
        axis = axes[n - 1 - i, 0]
        line(axis, t, result.target_displacement[:, i] * 1000, "k", lw=1.0, label=f"target ({result.target})")
        other = [target for name, target in result.targets.items() if name != result.target]
        for target in other:  # the response not aimed at, for comparison
            line(axis, t, target.displacement[:, i] * 1000, "C7:", lw=0.8, label=f"{target.name}'s response")
        if i + 1 in result.measured_displacement:
            line(axis, t, result.measured_displacement[i + 1] * 1000, "C3", lw=0.8, label="measured (full scale)")
        if result.predicted_displacement.size:
            line(axis, t, result.predicted_displacement[:, i] * 1000, "C0--", lw=0.8, label="predicted, next command")
        axis.set_ylabel(f"x{i + 1} [mm]")
    axes[0, 0].legend(loc="upper right", fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    figures["Floor displacements relative to the base"] = _png(figure)

    figure, axis = plt.subplots(figsize=(10, 2.8))
    line(axis, t, result.previous_command * 1000, "C7", lw=0.9, label="command played (full scale)")
    if result.command.size:
        line(axis, t, result.command * 1000, "C0", lw=0.8, label="next command")
    stroke = result.limits["stroke_m"] * 1000
    axis.axhline(stroke, color="C3", ls=":", lw=0.8)
    axis.axhline(-stroke, color="C3", ls=":", lw=0.8, label="stroke limit")
    axis.set_xlabel("time [s]")
    axis.set_ylabel("x_c [mm]")
    axis.legend(loc="upper right", fontsize=8)
    figures["Command before and after"] = _png(figure)

    if result.design is not None and result.design.verification is not None:
        verification = result.design.verification
        figure, axes = plt.subplots(3, 1, figsize=(10, 6), sharex=True, squeeze=False)
        for axis, (key, trace, factor, unit) in zip(
            axes[:, 0],
            (
                ("stroke_m", verification.stroke, 1000, "stroke [mm]"),
                ("force_n", verification.force, 1e-3, "force [kN]"),
                ("flow_m3_s", verification.flow, 60000, "flow [l/min]"),
            ),
            strict=True,
        ):
            line(axis, verification.time, trace * factor, "C0", lw=0.8, label="predicted, next command")
            limit = result.limits[key] * factor
            axis.axhline(limit, color="C3", ls=":", lw=0.8, label="limit")
            axis.axhline(-limit, color="C3", ls=":", lw=0.8)
            axis.set_ylabel(unit)
        axes[0, 0].legend(loc="upper right", fontsize=8)
        axes[-1, 0].set_xlabel("time [s]")
        figures["Predicted stroke, force and flow against the limits"] = _png(figure)

    overlay = overlay_figure(result, plt)
    if overlay is not None:
        figures["Each floor's acceleration: desired against measured"] = _png(overlay)
    spectra = spectra_figure(error_spectra(result), result.iteration, history, plt)
    if spectra is not None:
        figures["Acceleration error spectra, run by run"] = _png(spectra)

    rows = [*history, {"iteration": result.iteration, "measured_nrms": result.measured_nrms}]
    points = [
        (
            row["iteration"] - 1,
            max((v for k, v in row.get("measured_nrms", {}).items() if k[0] == "x" and v is not None), default=None),
        )
        for row in rows
    ]
    points = [(k, v) for k, v in points if v is not None]
    if len(points) > 1 or result.predicted_nrms:
        figure, axis = plt.subplots(figsize=(7, 3))
        if points:
            axis.plot([k for k, _ in points], [v for _, v in points], "C3o-", label="measured run (largest floor)")
        predicted = [v for k, v in result.predicted_nrms.items() if k[0] == "x"]
        if predicted:
            axis.plot([result.iteration], [max(predicted)], "C0s", label="predicted, next command")
        axis.set_xlabel("run (0 = the design)")
        axis.set_ylabel("displacement NRMS")
        axis.set_ylim(bottom=0)
        axis.legend(fontsize=8)
        figures["NRMS history"] = _png(figure, left=0.7)
    return figures


def _scorecards(result: IterationResult) -> str:
    """The run's scorecard against the target aimed at (with its spectra) and the next command's predicted one."""
    predicted = None if result.design is None else result.design.scorecard
    return scorecard_html(
        result.measured_scorecard,
        label="measured run (full scale)",
        title=f"Fidelity of the run as earthquake engineers score it (against {result.target})",
    ) + scorecard_html(
        predicted,
        label="predicted, next command",
        heading="h3",
        title="The next command, predicted",
        figure=False,
        explain=False,
    )


def iteration_html(result: IterationResult, problem: Problem, history: Sequence[dict[str, Any]] = ()) -> str:
    """The page: the outcome, a table of NRMS and peaks, and the figures (PNG embedded)."""
    figures = _figures(result, history)
    names = list(result.targets) or [result.target]
    keys = sorted(set(result.measured_nrms) | set(result.predicted_nrms), key=lambda k: (k[0] != "x", k))
    nan = float("nan")
    nrms_header = "".join(
        f"<th>measured, against {html.escape(name)}{' (aimed at)' if name == result.target else ''}</th>"
        f"<th>predicted, against {html.escape(name)}</th>"
        for name in names
    )
    nrms_rows = "".join(
        f"<tr><td>{html.escape(key)}</td>"
        + "".join(
            f"<td>{result.measured_nrms_by_target.get(name, {}).get(key, nan):.4f}</td>"
            f"<td>{result.predicted_nrms_by_target.get(name, {}).get(key, nan):.4f}</td>"
            for name in names
        )
        + "</tr>"
        for key in keys
    )
    target_lines = "".join(
        f"<li><b>{html.escape(name)}</b>: {html.escape(target.description)}"
        f"{' (the update aims at this one)' if name == result.target else ''}</li>"
        for name, target in result.targets.items()
    )
    peak_rows = "".join(_peak_row(result, key) for key in result.limits)
    overloads = _overloads(result)
    check_notes = "".join(
        f"<li>{html.escape(note)}</li>" for note in (() if result.run_check is None else result.run_check.notes)
    )
    history_rows = "".join(
        f"<tr><td>{row.get('iteration')}</td><td>{html.escape(str(row.get('status')))}</td>"
        f"<td>{_largest(row.get('measured_nrms', {})):.4f}</td>"
        f"<td>{_largest(row.get('predicted_nrms', {})):.4f}</td></tr>"
        for row in history
    )
    history_table = (
        "<h2>Earlier iterations</h2><table><tr><th>iteration</th><th>status</th><th>largest measured x NRMS</th>"
        f"<th>largest predicted x NRMS</th></tr>{history_rows}</table>"
        if history
        else ""
    )
    rms_change = result.step_penalty.get("rms_change_m", float("nan")) * 1000
    images = "".join(
        f"<h2>{html.escape(title)}</h2><img alt='{html.escape(title)}' src='data:image/png;base64,{data}'>"
        for title, data in figures.items()
    )
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>lsss-opt iteration {result.iteration}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 62em; color: #222; }}
#summary {{ background: #f2f6fa; border-left: 5px solid #2a6fb0; padding: 0.6em 1em; }}
table {{ border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }}
th, td {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }}
th:first-child, td:first-child {{ text-align: left; }}
img {{ max-width: 100%; border: 1px solid #ddd; }}
.note {{ color: #555; font-size: 0.88em; }}
.over {{ color: #b00; font-weight: bold; }}
</style></head><body>
<h1>Iteration {result.iteration}: {html.escape(problem.title)}</h1>
<div id="summary"><p><b>{html.escape(result.status.value)}</b>: {html.escape(result.message)}</p>
<p>Run played at {result.run_scale:.3g} of full scale; the command starts at {result.delay:.4f} s of the recording
({"estimated from the stroke" if result.delay_estimated else "given"}). Step penalty: weight
{result.step_penalty.get("weight", float("nan")):.3g}, RMS change {rms_change:.3g} mm.</p></div>
<h2>Normalised RMS errors (Eq. 28)</h2>
<ul>{target_lines}</ul>
<table><tr><th>response</th>{nrms_header}</tr>{nrms_rows}</table>
<h2>Peaks</h2>{overloads}
<table><tr><th>limit</th><th>capacity</th><th>measured run</th><th>allowance (of capacity)</th><th>predicted, next</th>
<th>its error</th><th>utilization, next</th><th>with its error</th></tr>
{peak_rows}</table>
{f"<ul>{check_notes}</ul>" if check_notes else ""}
{_scorecards(result)}
{history_table}
{images}
<p class="note">Measured displacements: the model's displacement plus the acceleration error (measured - model)
integrated twice from rest, each integral high-passed at {result.highpass_hz:.3g} Hz.
Flow: {html.escape(result.flow_source)}.
Predictions: the design model's playback of the next command plus the run's model error carried to full scale;
each peak's error: the change's model error and the run's own error between the samples, estimated from the run's
error transfer, plus 3 sigma of the channel's noise over the run's level (a command kept after a full-scale run:
the run's peak plus the guard's allowance).</p>
</body></html>
"""
