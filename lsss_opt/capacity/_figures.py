"""Figures of a capacity report, as PNG bytes (matplotlib, Agg backend,
imported when a figure is drawn)."""

from __future__ import annotations

import textwrap

import numpy as np

from .._figures import fixed_layout, limits_figure, nrms_figure, png, pyplot, response_figures
from .._html import LIMIT_NAMES, split_shaker
from ..csi import csi_corrected_filter, default_lowpass_frequency, h_csi
from ..transfer_function import transfer_function_filter
from ._envelope import MEASURED, EnvelopeDemand, capacity_lines, envelope_demand
from ._types import CapacityReport

TYPE_CHECKING = False
if TYPE_CHECKING:
    from ._placements import PlacementComparison

__all__ = ["FIGURE_TITLES", "envelope_demands", "placements_figure", "report_figures"]

#: File name -> (heading, caption) in the report.
FIGURE_TITLES = {
    "envelope.png": (
        "Performance envelope: each command's demand against the shaker's limits",
        "Dashed: the moving-mass acceleration amplitude a sinusoid may have under each limit; solid: the command's"
        " peaks drawn the same way (above the dashed line of its colour = over that limit); dots: third-octave bands.",
    ),
    "command.png": (
        "The command and what it asks of the shaker",
        "Stroke, force and flow on the continuous coupled model against their limits (dashed); shaded where the"
        " command sits on a limit; the marker is each peak.",
    ),
    "responses.png": (
        "Every floor's displacement and acceleration: top against base excitation",
        "Orange: the building under the command (coupled model); black: under the record at its base.",
    ),
    "responses_displacement.png": (
        "Every floor's displacement: top against base excitation",
        "Orange: under the command (coupled model); black: under the record at its base. Roof first.",
    ),
    "responses_acceleration.png": (
        "Every floor's acceleration: top against base excitation",
        "Orange: under the command (coupled model); black: under the record at its base. Roof first.",
    ),
    "nrms.png": ("Tracking error by floor", "Normalised RMS error (Eq. 28) of each floor's response."),
    "capacity_curve.png": (
        "Capacity curve: fidelity against record scale, and the binding limit",
        "Largest floor-displacement NRMS at each scale; the marker says which limit the command sits on.",
    ),
    "h_csi.png": (
        "Shaker-structure interaction: H_CSI (Eq. 34)",
        "Moving-mass displacement over command; dotted lines: the building's natural frequencies.",
    ),
    "filters.png": (
        "Motion-transformation filters (Eqs. 12, 25, 37)",
        "Magnitude and unwrapped phase of the transfer-function filters and the CSI-corrected one.",
    ),
}

_COLOURS = {"stroke_m": "C0", "flow_m3_s": "C1", "force_n": "C2"}


def envelope_demands(report: CapacityReport) -> dict[str, EnvelopeDemand]:
    """The envelope figure's demand data: the checked command's, then the paper's
    least-squares command's, by label."""
    dt = report.problem.design.time_step
    shaker = report.problem.shaker
    demands = {}
    if report.checked.verification is not None:
        demands[report.checked.label] = envelope_demand(
            report.checked.verification, shaker, dt, label=report.checked.label
        )
    least = report.methods.get("least_squares")  # none in plan (the paper's methods are planar)
    if least is not None:
        label = "least squares (Eq. 23)"
        demands[label] = envelope_demand(least.verification, shaker, dt, label=label)
    return demands


def _envelope(report: CapacityReport) -> bytes:
    plt = pyplot()
    shaker = report.problem.shaker
    frequencies = np.geomspace(0.04, 50.0, 400)
    capacity = capacity_lines(shaker, frequencies)
    demands = envelope_demands(report)
    figure, axes = plt.subplots(1, len(demands), figsize=(6.2 * len(demands), 5.6), sharey=True, squeeze=False)
    fixed_layout(figure, left=0.8, top=0.75, bottom=1.0, wspace=0.08)  # the note below the panels
    names = {
        "stroke_m": f"stroke +/-{shaker.stroke:.3f} m",
        "flow_m3_s": f"flow {shaker.flow * 60000:.1f} lpm (velocity Q/A)",
        "force_n": f"force {shaker.force / 1000:.2f} kN (F/m_s)",
    }
    for axis, demand in zip(axes[0], demands.values(), strict=True):
        lines = demand.lines(frequencies)
        axis.loglog(frequencies, capacity["envelope"], color="k", lw=2.2, label="shaker envelope")
        for key in ("stroke_m", "flow_m3_s", "force_n"):
            colour = _COLOURS[key]
            axis.loglog(frequencies, capacity[key], "--", color=colour, lw=1.0, label=f"limit: {names[key]}")
            use = demand.utilization[key]
            axis.loglog(
                frequencies,
                lines[key],
                "-",
                color=colour,
                lw=1.8,
                label=f"demand: {LIMIT_NAMES[key][0]} peak, {use:.2f} of the limit" + (" - OVER" if use > 1 else ""),
            )
            axis.loglog(demand.band_frequencies, demand.band_lines[key], "o", color=colour, ms=3, alpha=0.7)
        over = lines["envelope"] > capacity["envelope"] * (1 + 1e-6)
        axis.fill_between(
            frequencies, capacity["envelope"], lines["envelope"], where=over, color="C3", alpha=0.25, lw=0,
            label="demand over the envelope",
        )  # fmt: skip
        axis.set_title(demand.label, fontsize=10)
        axis.set_xlabel("frequency [Hz]")
        axis.set_ylim(1e-3, 1e3)
        axis.grid(True, which="both", alpha=0.3)
        axis.legend(fontsize=7, loc="upper left")
    axes[0, 0].set_ylabel("moving-mass acceleration amplitude [m/s^2]")
    figure.suptitle("Shaker performance envelope and each command's demand, measured the way the lines are defined")
    figure.text(0.5, 0.005, "\n".join(textwrap.wrap(MEASURED, 190)), ha="center", va="bottom", fontsize=7.5)
    return png(figure)


def _csi(report: CapacityReport) -> bytes:
    plt = pyplot()
    problem = report.problem
    frequencies = np.linspace(0.05, 40.0, 2000)
    values = h_csi(problem.building, problem.shaker, shaker_floor=problem.shaker_floor, frequencies=frequencies)
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    fixed_layout(figure, left=0.9, top=0.55, hspace=0.12)
    top.plot(frequencies, np.abs(values))
    top.set_ylabel("|H_CSI| = |X_sa / X_c| [-]")
    bottom.plot(frequencies, np.degrees(np.unwrap(np.angle(values))))
    bottom.set_ylabel("phase, unwrapped [deg]")
    bottom.set_xlabel("frequency [Hz]")
    modes = problem.building.modal_properties().frequencies
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
        for mode in modes[modes <= frequencies[-1]][:12]:
            axis.axvline(mode, color="0.7", lw=0.8, ls=":")
    figure.suptitle("Shaker-structure transfer function H_CSI (Eq. 34; the paper's Fig. 10)")
    return png(figure)


def _filters(report: CapacityReport) -> bytes:
    plt = pyplot()
    problem = report.problem
    building, shaker = problem.building, problem.shaker
    n, floor = building.n_floors, problem.shaker_floor
    frequencies = np.linspace(0.05, 30.0, 1500)
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    fixed_layout(figure, left=0.9, top=0.55, hspace=0.12)
    targets = [(1, None, "T1"), (n, None, f"T{n}")] + ([(n, n - 1, f"T{n}{n - 1}")] if n > 1 else [])
    for matched, lower, label in targets:
        values = transfer_function_filter(
            building, frequencies, floor=matched, lower_floor=lower, shaker_floor=floor, shaker_mass=shaker.moving_mass
        )
        top.semilogy(frequencies, np.abs(values), label=label)
        bottom.plot(frequencies, np.degrees(np.unwrap(np.angle(values))), label=label)
    csi = h_csi(building, shaker, shaker_floor=floor, frequencies=frequencies)
    cutoff = default_lowpass_frequency(building, shaker, shaker_floor=floor)
    roof = transfer_function_filter(
        building, frequencies, floor=floor, shaker_floor=floor, shaker_mass=shaker.moving_mass
    )
    corrected = csi_corrected_filter(roof, csi, frequencies, lowpass_frequency=cutoff)
    top.semilogy(
        frequencies, np.abs(corrected), "k--", label=f"T{floor}' = T{floor} / H_CSI (low-pass {cutoff:.1f} Hz)"
    )
    bottom.plot(frequencies, np.degrees(np.unwrap(np.angle(corrected))), "k--", label=f"T{floor}'")
    top.set_ylabel("|T| (shaker / ground acceleration) [-]")
    bottom.set_ylabel("phase, unwrapped [deg]")
    bottom.set_xlabel("frequency [Hz]")
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8)
    figure.suptitle("Motion-transformation filters (Eqs. 12, 25) and the CSI-corrected one (Eq. 37; Figs. 4, 11)")
    return png(figure)


def _curve(report: CapacityReport) -> bytes:
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(9, 4.8))
    fixed_layout(figure, left=0.8, top=0.55)
    points = [p for p in report.capacity_curve if p.nrms_max is not None]
    label = "the given command, scaled with the record" if report.checked.given else "constrained design (verified)"
    axis.plot([p.scale for p in points], [p.nrms_max for p in points], "-", color="0.5", lw=1, label=label)
    # Nested markers: a scale where several limits bind shows each.
    markers = {"stroke_m": ("o", 12), "force_n": ("s", 7), "flow_m3_s": ("^", 4)}
    for key, (marker, size) in markers.items():
        on = [p for p in points if key in {split_shaker(k)[1] for k in p.binding}]
        if on:
            axis.plot(
                [p.scale for p in on], [p.nrms_max for p in on], marker, ms=size, mfc="none", mew=1.6,
                color=_COLOURS[key], ls="none", label=f"{LIMIT_NAMES[key][0]} on its limit",
            )  # fmt: skip
    free = [p for p in points if not p.binding]
    if free:
        axis.plot([p.scale for p in free], [p.nrms_max for p in free], "o", mfc="white", color="0.3", ls="none",
                  label="no limit binding")  # fmt: skip
    failed = [p for p in report.capacity_curve if p.nrms_max is None or p.status != "verified"]
    if failed:
        top = max([p.nrms_max for p in points] + [report.nrms_threshold]) * 1.05
        axis.plot([p.scale for p in failed], [top] * len(failed), "x", color="C3", ls="none",
                  label="no verified command (infeasible, over a limit or solver)")  # fmt: skip
    axis.axhline(report.nrms_threshold, color="C3", ls="--", label=f"threshold {report.nrms_threshold}")
    if report.max_reproducible_scale is not None:
        axis.axvline(
            report.max_reproducible_scale,
            color="C2",
            ls=":",
            label=f"largest reproducible {report.max_reproducible_scale:.4g}",
        )
    if "least_squares" in report.methods:
        least = report.methods["least_squares"].max_scale
        axis.axvline(least, color="C1", ls=":", label=f"least-squares command fits up to {least:.4g}")
    axis.set_xlabel("ground-motion scale [-]")
    axis.set_ylabel("largest floor displacement NRMS [-]")
    axis.set_title("Capacity curve: fidelity against scale, marked by the limit that binds")
    values = [p.nrms_max for p in points] + [report.nrms_threshold]
    axis.set_ylim(0, 1.18 * max(values))
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8)
    return png(figure)


def report_figures(report: CapacityReport) -> dict[str, bytes]:
    """Every figure of the report, by file name (headings in :data:`FIGURE_TITLES`)."""
    several = report.problem.n_shakers > 1
    # The envelope, H_CSI and the filters of Eqs. 12 and 37 are one shaker's on a planar floor: drawn for one
    # shaker only, and not in plan (a floor there has three DOFs; the plan design report shows the plan).
    plan = hasattr(report.problem.building, "n_stories")
    single = not several and not plan
    figures = {"envelope.png": _envelope(report)} if single else {}
    checked = report.checked
    if checked.verification is not None:
        verification = checked.verification
        commands = checked.command.reshape(checked.command.shape[0], -1)
        for index in range(commands.shape[1]):
            prefix = f"shaker{index + 1}." if several else ""

            def own(values: dict, prefix: str = prefix) -> dict:
                return {key[len(prefix) :]: value for key, value in values.items() if key.startswith(prefix)}

            def column(values: np.ndarray, index: int = index) -> np.ndarray:
                return values if values.ndim == 1 else values[:, index]

            who = f"shaker {index + 1}" if several else "the shaker"
            figures[f"command{index + 1}.png" if several else "command.png"] = limits_figure(
                checked.time,
                commands[:, index],
                {
                    "stroke_m": column(verification.stroke),
                    "force_n": column(verification.force),
                    "flow_m3_s": column(verification.flow),
                },
                own(report.limits),
                active=[(a.limit[len(prefix) :], a.start, a.end) for a in checked.active if a.limit.startswith(prefix)],
                title=f"The {checked.label} and what it asks of {who} (limits dashed)",
                peaks=own(verification.peaks),
                peak_times=own(verification.peak_times),
            )
        if not plan:
            figures.update(
                response_figures(
                    checked.time,
                    {"x": verification.displacement, "a": verification.acceleration},
                    {"x": checked.reference_displacement, "a": checked.reference_acceleration},
                    checked.nrms,
                    label=checked.label,
                )
            )
        if report.problem.building.n_floors > 3 and not plan:
            figures["nrms.png"] = nrms_figure(checked.nrms, label=checked.label, threshold=report.nrms_threshold)
    figures["capacity_curve.png"] = _curve(report)
    if single:
        figures["h_csi.png"] = _csi(report)
        figures["filters.png"] = _filters(report)
    return figures


def placements_figure(comparison: PlacementComparison) -> bytes:
    """Each placement's capacity curve (its verified designs' largest floor-displacement NRMS against the
    record's scale) on one axis, with the threshold: where each crosses it is its largest reproducible scale."""
    plt = pyplot()
    figure, axis = plt.subplots(figsize=(9, 4.6), layout="constrained")
    values = [comparison.nrms_threshold]
    for index, placement in enumerate(comparison.placements):
        points = sorted(
            (p for p in placement.report.capacity_curve if p.nrms_max is not None and p.status == "verified"),
            key=lambda p: p.scale,
        )
        best = placement.report.max_reproducible_scale
        label = f"floor{'s' if len(placement.floors) > 1 else ''} {placement.label}: " + (
            "no reproducible scale" if best is None else f"reproducible to {best:.4g}"
        )
        if points:
            axis.plot([p.scale for p in points], [p.nrms_max for p in points], "o-", ms=4, color=f"C{index}",
                      label=label)  # fmt: skip
            values += [p.nrms_max for p in points]
        else:
            axis.plot([], [], "o-", color=f"C{index}", label=label + " (no verified design)")
    axis.axhline(comparison.nrms_threshold, color="0.2", ls="--", label=f"threshold {comparison.nrms_threshold}")
    axis.set_xlabel("ground-motion scale [-]")
    axis.set_ylabel("largest floor displacement NRMS [-]")
    axis.set_ylim(0, 1.15 * max(values))
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0)  # outside the curves
    return png(figure)
