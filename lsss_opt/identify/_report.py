"""report.html of an identification: self-contained (figures as base64 PNG), matplotlib imported lazily."""

from __future__ import annotations

import base64
import html
import io

import numpy as np

from ._frf import synthesize
from ._result import ModalIdentification

__all__ = ["FIGURE_HEADINGS", "identification_figures", "identification_html"]

#: Each figure's heading in the report (sentence case, as every report's headings).
FIGURE_HEADINGS = {
    "stabilization.png": "Stabilisation diagram",
    "frf.png": "Accelerances: measured and the modal fit",
    "shapes.png": "Mode shapes",
}


def _png(figure) -> bytes:
    import matplotlib.pyplot as plt

    buffer = io.BytesIO()
    figure.tight_layout()
    figure.savefig(buffer, format="png", dpi=100)
    plt.close(figure)
    return buffer.getvalue()


def _stabilization(result: ModalIdentification, plt) -> bytes:
    diagram = result.diagram
    figure, axis = plt.subplots(figsize=(9, 5.6))
    frequency = diagram.stable_frequency
    stable = diagram.stable
    unstable = ~(frequency | stable)
    axis.plot(diagram.frequencies[unstable], diagram.orders[unstable], ".", color="0.75", ms=3, label="new or unstable")
    only_f = frequency & ~stable
    axis.plot(diagram.frequencies[only_f], diagram.orders[only_f], "x", color="C1", ms=4,
              label="stable frequency")  # fmt: skip
    axis.plot(diagram.frequencies[stable], diagram.orders[stable], "o", mfc="none", color="C0", ms=4,
              label="stable frequency, damping, shape")  # fmt: skip
    chosen = diagram.cluster >= 0
    label = "chosen modes' poles" if result.kind == "ambient" else "modes that start the forced fit"
    axis.plot(diagram.frequencies[chosen], diagram.orders[chosen], "o", color="C2", ms=4, label=label)
    for index, f in enumerate(result.frequencies):  # the identified modes
        axis.axvline(f, color="C2", lw=0.8, alpha=0.6, label="identified modes" if index == 0 else None)
    # A mode the forced fit found in its residual has no stable pole on the diagram: marked, not only noted.
    near = diagram.frequencies[chosen]
    lonely = [f for f in result.frequencies if not np.any(np.abs(near - f) <= 0.03 * f)]
    if lonely:
        top = float(np.max(diagram.orders)) if diagram.orders.size else 1.0
        axis.plot(lonely, [top] * len(lonely), "v", color="C3", ms=10, clip_on=False, zorder=5,
                  label="mode of the forced fit without stable poles")  # fmt: skip
        for f in lonely:
            axis.annotate(f"{f:.3f} Hz", (f, top), xytext=(6, -4), textcoords="offset points", fontsize=8,
                          color="C3", va="top")  # fmt: skip
    if result.spectra:
        twin = axis.twinx()
        twin.semilogy(result.spectra[0], result.spectra[1], color="k", lw=0.8, alpha=0.6)
        twin.set_ylabel("first singular value of the output PSD [(m/s²)²/Hz]")
    axis.set_xlim(result.band[0], result.band[1])
    axis.set_xlabel("frequency [Hz]")
    axis.set_ylabel("model order")
    axis.set_title("SSI-cov stabilisation diagram")
    # Below the axes: inside, any corner may hold a mode's poles (the first mode's sit at the left edge).
    axis.legend(loc="upper center", bbox_to_anchor=(0.5, -0.12), ncol=3, fontsize=8, frameon=False)
    return _png(figure)


def _frf(result: ModalIdentification, plt) -> bytes:
    frf = result.frf
    keep = (frf.frequencies >= result.band[0]) & (frf.frequencies <= result.band[1])
    f = frf.frequencies[keep]
    model = synthesize(result.fit, f)
    n = len(result.floors)
    figure, axes = plt.subplots(n, 1, figsize=(9, 2.2 * n + 0.6), sharex=True, squeeze=False)
    for j, axis in enumerate(axes[:, 0]):
        axis.semilogy(f, np.abs(frf.accelerance[keep, j]), color="C0", lw=1, label="H1 measured")
        axis.semilogy(f, np.abs(model[:, j]), "--", color="C3", lw=1, label="modal fit")
        axis.set_ylabel(f"|{result.floors[j]}/F| [m/s²/N]", fontsize=8)
        twin = axis.twinx()
        twin.plot(f, frf.coherence[keep, j], color="0.6", lw=0.7)
        twin.set_ylim(0, 1.05)
        twin.set_ylabel("coherence", fontsize=8)
        for fr in result.frequencies:
            axis.axvline(fr, color="C2", lw=0.6, alpha=0.6)
    axes[0, 0].legend(fontsize=8, loc="upper right")
    axes[0, 0].set_title(f"Accelerances, load on floor {result.shaker_floor} (H1, {frf.averages} averages)")
    axes[-1, 0].set_xlabel("frequency [Hz]")
    return _png(figure)


def _shapes(result: ModalIdentification, plt) -> bytes:
    n = len(result.floors)
    count = result.n_modes
    figure, axes = plt.subplots(1, max(count, 1), figsize=(1.8 * max(count, 1) + 1, 3.6), sharey=True, squeeze=False)
    levels = np.arange(n + 1)
    for k, axis in enumerate(axes[0]):
        if k < count:
            shape = result.mode_shapes[:, k]
            axis.plot(np.concatenate([[0.0], shape / np.max(np.abs(shape))]), levels, "o-", color="C0")
            axis.set_title(f"{result.frequencies[k]:.3f} Hz", fontsize=9)
        axis.axvline(0, color="0.7", lw=0.8)
        axis.set_xlim(-1.15, 1.15)
    axes[0, 0].set_yticks(levels, ["base", *result.floors])
    figure.suptitle("Mode shapes (each scaled to its largest component)", fontsize=10)
    return _png(figure)


def _plan_shapes(result: ModalIdentification, plt) -> bytes:
    """Each plan mode a panel: ux, uy and rz times the channels' farthest arm, floor by floor."""
    layout = result.layout
    arm = max(max(np.hypot(*channel.at) for channel in layout.channels), 1e-9)
    count = result.n_modes
    levels = np.arange(layout.n_floors + 1)
    columns = min(max(count, 1), 6)
    rows = int(np.ceil(max(count, 1) / columns))
    figure, axes = plt.subplots(rows, columns, figsize=(1.9 * columns + 1, 3.2 * rows), sharey=True, squeeze=False)
    for k, axis in enumerate(axes.ravel()):
        if k < count:
            shape = result.mode_shapes[:, k].reshape(layout.n_floors, 3) * np.array([1.0, 1.0, arm])
            shape = shape / np.max(np.abs(shape))
            for column, (label, style) in enumerate((("ux", "o-"), ("uy", "s-"), (f"rz x {arm:.3g} m", "^--"))):
                axis.plot(np.concatenate([[0.0], shape[:, column]]), levels, style, ms=3, label=label)
            axis.set_title(f"{result.frequencies[k]:.3f} Hz", fontsize=9)
        axis.axvline(0, color="0.7", lw=0.8)
        axis.set_xlim(-1.15, 1.15)
    axes[0, 0].set_yticks(levels, ["base", *(f"floor {i + 1}" for i in range(layout.n_floors))])
    axes[0, 0].legend(fontsize=7, loc="lower left")
    figure.suptitle("plan mode shapes (each scaled to its largest component; rz times the farthest channel's arm)",
                    fontsize=10)  # fmt: skip
    return _png(figure)


def identification_figures(result: ModalIdentification) -> dict[str, bytes]:
    """PNG figures by file name: stabilisation diagram, FRFs (forced), shapes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = {"stabilization.png": _stabilization(result, plt)}
    if result.frf is not None and result.fit is not None:
        figures["frf.png"] = _frf(result, plt)
    if result.n_modes:
        figures["shapes.png"] = (_shapes if result.layout is None else _plan_shapes)(result, plt)
    return figures


def identification_html(result: ModalIdentification, figures: dict[str, bytes], *, source: str = "") -> str:
    """The page: the summary, the table of modes, then the figures inline."""
    rows = []
    for k in range(result.n_modes):
        rows.append(
            f"<tr><td>{k + 1}</td><td>{result.frequencies[k]:.4f}</td><td>{result.frequency_std[k]:.2g}</td>"
            f"<td>{100 * result.damping_ratios[k]:.3f}</td><td>{100 * result.damping_std[k]:.2g}</td>"
            + "".join(f"<td>{v:.4g}</td>" for v in result.mode_shapes[:, k])
            + "</tr>"
        )
    unit = "kg<sup>-1/2</sup>" if result.mass_normalized else "largest 1"
    header = "".join(f"<th>{html.escape(name)} [{unit}]</th>" for name in result.dofs)
    mac = result.mac
    mac_rows = "".join(
        "<tr><td>" + str(i + 1) + "</td>" + "".join(f"<td>{v:.3f}</td>" for v in mac[i]) + "</tr>"
        for i in range(result.n_modes)
    )
    notes = "".join(f"<li>{html.escape(note)}</li>" for note in result.notes)
    headings = {name: html.escape(FIGURE_HEADINGS.get(name, name)) for name in figures}
    images = "".join(
        f'<h2>{headings[name]}</h2><img alt="{headings[name]}"'
        f' src="data:image/png;base64,{base64.b64encode(data).decode("ascii")}">'
        for name, data in figures.items()
    )
    method = (
        "covariance-driven SSI, stable poles chosen on the stabilisation diagram"
        if result.kind == "ambient"
        else "H1 accelerances (Welch) and a frequency-domain modal fit of the whole record, "
        f"shapes mass-normalised from the driving point (floor {result.shaker_floor})"
    )
    if result.layout is not None:
        method += (
            f"; in plan: {len(result.floors)} channels at plan points, each floor's ux, uy, rz by least squares"
            " through the channels' location vectors (rigid floors)"
        )
    status = '<p class="miss">Missing: ' + html.escape("; ".join(result.missing)) + "</p>" if result.missing else ""
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>Identification: {html.escape(source)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 62em; color: #222; }}
#summary {{ background: #f2f6fa; border-left: 5px solid #2a6fb0; padding: 0.6em 1em; }}
table {{ border-collapse: collapse; margin: 0.8em 0; font-size: 0.9em; }}
th, td {{ border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: right; }}
img {{ max-width: 100%; border: 1px solid #ddd; }}
.miss {{ color: #b00; font-weight: bold; }}
</style></head><body>
<h1>System identification: {html.escape(result.kind)} test</h1>
<div id="summary"><p>{html.escape(result.message)}</p>
<p>Recording {html.escape(source)}: {result.duration:.1f} s at {1 / result.time_step:g} Hz,
band {result.band[0]:.3g}-{result.band[1]:.3g} Hz. Method: {html.escape(method)}.</p>{status}
<ul>{notes}</ul></div>
<h2>Modes</h2>
<table><tr><th>mode</th><th>f [Hz]</th><th>std f [Hz]</th><th>&zeta; [%]</th><th>std &zeta; [%]</th>{header}</tr>
{"".join(rows)}</table>
<p>Uncertainty: {html.escape(result.uncertainty_method)}.</p>
<h2>Auto-MAC</h2><table><tr><th></th>{"".join(f"<th>{i + 1}</th>" for i in range(result.n_modes))}</tr>
{mac_rows}</table>
{images}
</body></html>
"""
