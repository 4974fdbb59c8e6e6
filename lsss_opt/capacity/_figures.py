"""Figures of a capacity report, as PNG bytes (matplotlib, Agg backend)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
from numpy.typing import NDArray

from ..csi import csi_corrected_filter, default_lowpass_frequency, h_csi
from ..transfer_function import transfer_function_filter
from ._check import CapacityReport

__all__ = ["report_figures"]


def _png(figure: plt.Figure) -> bytes:
    buffer = io.BytesIO()
    figure.tight_layout()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    return buffer.getvalue()


def _acceleration_spectrum(displacement: NDArray[np.float64], time_step: float) -> tuple[NDArray[np.float64], ...]:
    """Sinusoid-equivalent amplitude of the moving mass's acceleration [m/s^2] by frequency [Hz]."""
    acceleration = np.gradient(np.gradient(displacement, time_step), time_step)
    spectrum = np.abs(np.fft.rfft(acceleration)) * 2.0 / acceleration.size
    return np.fft.rfftfreq(acceleration.size, time_step), spectrum


def _envelope(report: CapacityReport) -> bytes:
    shaker = report.problem.shaker
    frequencies = np.geomspace(0.05, 50.0, 400)
    omega = 2 * np.pi * frequencies
    stroke = omega**2 * shaker.stroke
    velocity = omega * shaker.flow / shaker.piston_area
    force = np.full_like(omega, shaker.force / shaker.moving_mass)
    figure, axis = plt.subplots(figsize=(8, 4.8))
    axis.loglog(frequencies, stroke, "--", label=f"stroke +/-{shaker.stroke:.3f} m")
    axis.loglog(frequencies, velocity, "--", label=f"flow {shaker.flow * 60000:.1f} lpm (velocity Q/A)")
    axis.loglog(frequencies, force, "--", label=f"force {shaker.force / 1000:.2f} kN")
    axis.loglog(frequencies, np.minimum(np.minimum(stroke, velocity), force), "k", lw=2, label="envelope")
    dt = report.problem.design.time_step
    for name, style in (("least_squares", "C3"), ("qp", "C2")):
        if name in report.methods:
            f, amplitude = _acceleration_spectrum(report.methods[name].verification.shaker_displacement, dt)
            keep = (f > 0.05) & (f < 50)
            axis.loglog(f[keep], amplitude[keep], style, lw=0.7, alpha=0.8, label=f"demand: {name} command")
    axis.set_xlabel("frequency [Hz]")
    axis.set_ylabel("moving-mass acceleration amplitude [m/s^2]")
    axis.set_title("Shaker performance envelope and command demand spectra")
    axis.set_ylim(1e-4, 1e3)
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=8)
    return _png(figure)


def _csi(report: CapacityReport) -> bytes:
    problem = report.problem
    frequencies = np.linspace(0.05, 40.0, 2000)
    values = h_csi(problem.building, problem.shaker, shaker_floor=problem.shaker_floor, frequencies=frequencies)
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    top.plot(frequencies, np.abs(values))
    top.set_ylabel("|H_CSI| = |X_sa / X_c| [-]")
    top.set_title("Shaker-structure transfer function H_CSI (Eq. 34; the paper's Fig. 10)")
    bottom.plot(frequencies, np.degrees(np.unwrap(np.angle(values))))
    bottom.set_ylabel("phase [deg]")
    bottom.set_xlabel("frequency [Hz]")
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
        for mode in problem.building.modal_properties().frequencies:
            axis.axvline(mode, color="0.7", lw=0.8, ls=":")
    return _png(figure)


def _filters(report: CapacityReport) -> bytes:
    problem = report.problem
    building, shaker = problem.building, problem.shaker
    n, floor = building.n_floors, problem.shaker_floor
    frequencies = np.linspace(0.05, 30.0, 1500)
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True)
    targets = [(1, None, "T1"), (n, None, f"T{n}")] + ([(n, n - 1, f"T{n}{n - 1}")] if n > 1 else [])
    for matched, lower, label in targets:
        values = transfer_function_filter(
            building, frequencies, floor=matched, lower_floor=lower, shaker_floor=floor, shaker_mass=shaker.moving_mass
        )
        top.semilogy(frequencies, np.abs(values), label=label)
        bottom.plot(frequencies, np.degrees(np.angle(values)), label=label)
    csi = h_csi(building, shaker, shaker_floor=floor, frequencies=frequencies)
    cutoff = default_lowpass_frequency(building, shaker, shaker_floor=floor)
    roof = transfer_function_filter(
        building, frequencies, floor=floor, shaker_floor=floor, shaker_mass=shaker.moving_mass
    )
    corrected = csi_corrected_filter(roof, csi, frequencies, lowpass_frequency=cutoff)
    top.semilogy(
        frequencies, np.abs(corrected), "k--", label=f"T{floor}' = T{floor} / H_CSI (low-pass {cutoff:.1f} Hz)"
    )
    bottom.plot(frequencies, np.degrees(np.angle(corrected)), "k--", label=f"T{floor}'")
    top.set_ylabel("|T| (shaker / ground acceleration) [-]")
    top.set_title("Motion-transformation filters (Eqs. 12, 25) and the CSI-corrected one (Eq. 37; Figs. 4, 11)")
    bottom.set_ylabel("phase [deg]")
    bottom.set_xlabel("frequency [Hz]")
    for axis in (top, bottom):
        axis.grid(True, alpha=0.3)
        axis.legend(fontsize=8)
    return _png(figure)


def _responses(report: CapacityReport) -> bytes:
    design = report.design
    n = report.problem.building.n_floors
    figure, axes = plt.subplots(n, 1, figsize=(8, 1.8 * n + 1), sharex=True, squeeze=False)
    for row, floor in enumerate(range(n, 0, -1)):
        axis = axes[row, 0]
        axis.plot(
            design.time, 1000 * design.reference_displacement[:, floor - 1], "k--", lw=0.8, label="base excitation"
        )
        axis.plot(design.time, 1000 * design.displacement[:, floor - 1], "C0", lw=0.8, label="shaker (verified)")
        axis.set_ylabel(f"floor {floor} [mm]")
        axis.set_title(f"floor {floor}: NRMS {design.nrms[f'x{floor}']:.3f}", fontsize=9)
        axis.grid(True, alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel("time [s]")
    figure.suptitle("Floor displacements: base against top excitation (constrained design; Figs. 5-8, 14-15)")
    return _png(figure)


def _command(report: CapacityReport) -> bytes:
    design = report.design
    verification = design.verification
    figure, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    series = [
        (1000 * design.command, "command x_c [mm]", None),
        (1000 * verification.stroke, "stroke x_s [mm]", 1000 * report.limits["stroke_m"]),
        (verification.force / 1000, "force F [kN]", report.limits["force_n"] / 1000),
        (verification.flow * 60000, "oil flow Q [lpm]", report.limits["flow_m3_s"] * 60000),
    ]
    for axis, (values, label, limit) in zip(axes, series, strict=True):
        axis.plot(design.time, values, lw=0.7)
        if limit is not None:
            for sign in (1, -1):
                axis.axhline(sign * limit, color="C3", ls="--", lw=0.8)
        axis.set_ylabel(label)
        axis.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    figure.suptitle("The constrained command and what it asks of the shaker (limits dashed)")
    return _png(figure)


def _curve(report: CapacityReport) -> bytes:
    figure, axis = plt.subplots(figsize=(8, 4.5))
    points = [p for p in report.capacity_curve if p.nrms_max is not None]
    axis.plot([p.scale for p in points], [p.nrms_max for p in points], "o-", label="constrained design (verified)")
    axis.axhline(report.nrms_threshold, color="C3", ls="--", label=f"threshold {report.nrms_threshold}")
    if report.max_reproducible_scale is not None:
        axis.axvline(
            report.max_reproducible_scale,
            color="C2",
            ls=":",
            label=f"largest reproducible {report.max_reproducible_scale:.4g}",
        )
    least = report.methods["least_squares"].max_scale
    axis.axvline(least, color="C1", ls=":", label=f"least-squares command fits up to {least:.4g}")
    axis.set_xlabel("ground-motion scale [-]")
    axis.set_ylabel("largest floor displacement NRMS [-]")
    axis.set_title("Capacity curve: fidelity against scale")
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8)
    return _png(figure)


def report_figures(report: CapacityReport) -> dict[str, bytes]:
    """Every figure of the report, by file name."""
    figures = {
        "envelope.png": _envelope(report),
        "h_csi.png": _csi(report),
        "filters.png": _filters(report),
        "capacity_curve.png": _curve(report),
    }
    if report.design.verification is not None:
        figures["responses.png"] = _responses(report)
        figures["command.png"] = _command(report)
    return figures
