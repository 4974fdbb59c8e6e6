"""Figures the reports share, as PNG bytes (matplotlib, Agg backend, imported
when a figure is drawn): a command against the shaker's limits, and every
floor's response under top and base excitation, laid out to stay one page
high for tall buildings."""

from __future__ import annotations

import io
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._html import LIMIT_NAMES, limit_value

__all__ = ["fixed_layout", "limits_figure", "nrms_figure", "png", "pyplot", "response_figures", "thin"]

#: Floors a figure shows one row each, displacement and acceleration side by side; taller
#: buildings get one small-multiple grid per quantity.
ROWS_SIDE_BY_SIDE = 6
#: Columns of the small-multiple grid.
GRID_COLUMNS = 4
DPI = 110
#: Buckets a trace is thinned to (its minimum and maximum each): about the pixels a full-width panel has.
FULL_WIDTH_BUCKETS = 800


def fixed_layout(
    figure: Any,
    *,
    left: float = 0.85,
    right: float = 0.2,
    bottom: float = 0.55,
    top: float = 0.75,
    wspace: float = 0.2,
    hspace: float = 0.35,
) -> None:
    """Margins in inches [in] (``wspace``, ``hspace`` as matplotlib's, shares of a panel) set once: a
    constrained layout measures every tick label of every panel before it draws (half a figure's time)."""
    width, height = figure.get_figwidth(), figure.get_figheight()
    figure.subplots_adjust(
        left=left / width,
        right=1 - right / width,
        bottom=bottom / height,
        top=1 - top / height,
        wspace=wspace,
        hspace=hspace,
    )


def pyplot() -> Any:
    """matplotlib.pyplot on the Agg backend (no display needed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def png(figure: Any) -> bytes:
    """The figure as PNG bytes; the figure is closed."""
    plt = pyplot()
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI)
    plt.close(figure)
    return buffer.getvalue()


def limits_figure(
    time: NDArray[np.float64],
    command: NDArray[np.float64],
    traces: dict[str, NDArray[np.float64]],
    limits: dict[str, float],
    *,
    active: Sequence[tuple[str, float, float]] = (),
    title: str,
    active_label: str = "on the limit",
    peaks: dict[str, float] | None = None,
    peak_times: dict[str, float] | None = None,
) -> bytes:
    """The command x_c [mm] and its stroke, force and flow against their limits.

    Parameters
    ----------
    time
        Sample times [s].
    command
        :math:`x_c` [m].
    traces
        ``stroke_m`` [m], ``force_n`` [N], ``flow_m3_s`` [m^3/s] at the samples.
    limits
        Capacities, same keys and units (drawn dashed at +/-).
    active
        ``(key, start [s], end [s])`` stretches shaded on that quantity's panel.
    title
        The figure's heading.
    active_label
        Legend entry of the shading.
    peaks, peak_times
        The verification's peaks (same keys and units) and their times [s] on its
        fine grid, stated above each panel; default: the largest sample.
    """
    plt = pyplot()
    figure, axes = plt.subplots(4, 1, figsize=(10, 8.5), sharex=True)
    fixed_layout(figure, top=0.6, hspace=0.3)
    axes[0].plot(*thin(time, 1000 * command, FULL_WIDTH_BUCKETS), lw=0.7, color="C0")
    axes[0].set_ylabel("command x_c [mm]")
    for axis, key in zip(axes[1:], ("stroke_m", "force_n", "flow_m3_s"), strict=True):
        name, unit, _ = LIMIT_NAMES[key]
        scale = 1000.0 if key == "stroke_m" else limit_value(key, 1.0)
        shown_unit = "mm" if key == "stroke_m" else unit
        values = scale * traces[key]
        limit = scale * limits[key]
        over = np.abs(values) > limit * (1 + 1e-6)
        axis.plot(*thin(time, values, FULL_WIDTH_BUCKETS), lw=0.7, color="C0")
        if np.any(over):
            axis.plot(time, np.where(over, values, np.nan), lw=1.0, color="C3", label="over the limit")
        for sign in (1, -1):
            axis.axhline(sign * limit, color="C3", ls="--", lw=0.9)
        shaded = False
        for which, start, end in active:
            if which == key:
                width = max(end - start, 0.004 * (time[-1] - time[0]))  # a one-sample stretch stays visible
                axis.axvspan(start, start + width, color="C1", alpha=0.35, lw=0, label=None if shaded else active_label)
                shaded = True
        index = int(np.argmax(np.abs(values)))
        peak = scale * peaks[key] if peaks else abs(values[index])
        when = peak_times[key] if peak_times else time[index]
        if peak_times:
            index = int(np.argmin(np.abs(time - when)))
        sign = 1.0 if values[index] >= 0 else -1.0
        axis.plot(when, sign * peak, "v" if sign > 0 else "^", color="k", ms=6, zorder=5)
        axis.set_ylabel(f"{name} [{shown_unit}]")
        top = 1.15 * max(limit, peak, float(np.max(np.abs(values))))
        axis.set_ylim(-top, top)
        axis.set_title(
            f"peak {peak:.4g} {shown_unit} at {when:.2f} s: {peak / limit:.2f} of the capacity {limit:.4g} {shown_unit}"
            " (dashed)",
            loc="left",
            fontsize=8.5,
        )
        if shaded or np.any(over):
            axis.legend(fontsize=8, loc="upper right")
    for axis in axes:
        axis.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    figure.suptitle(title)
    return png(figure)


def thin(time: NDArray[np.float64], values: NDArray[np.float64], buckets: int) -> tuple[NDArray, NDArray]:
    """Each bucket's minimum and maximum, in time order: what a panel a few hundred
    pixels wide can show of thousands of samples, peaks kept (about 10 % faster to
    draw: the axes, not the lines, take the time; benchmarks/bench_reports.py)."""
    if values.size <= 4 * buckets:
        return time, values
    size = values.size // buckets
    used = size * buckets
    shaped = values[:used].reshape(buckets, size)
    lows, highs = np.argmin(shaped, axis=1), np.argmax(shaped, axis=1)
    first, second = np.minimum(lows, highs), np.maximum(lows, highs)
    offsets = np.arange(buckets) * size
    index = np.column_stack([offsets + first, offsets + second]).ravel()
    index = np.concatenate([index, np.arange(used, values.size)])
    return time[index], values[index]


#: Where a panel's label may go, as (x, y, ha, va) in axes fractions: the four corners.
_CORNERS = ((0.01, 0.95, "left", "top"), (0.99, 0.95, "right", "top"), (0.01, 0.05, "left", "bottom"),
            (0.99, 0.05, "right", "bottom"))  # fmt: skip


def _quiet_corner(axis: Any, series: Sequence[tuple[NDArray, NDArray]], width: float, height: float) -> int:
    """The corner (index into _CORNERS) whose ``width`` x ``height`` box (axes fractions) covers the fewest
    of the plotted samples: an earthquake's strong early peaks are not hidden behind a label."""
    (x0, x1), (y0, y1) = axis.get_xlim(), axis.get_ylim()  # the limits autoscaling settled on
    counts = []
    for x, y, ha, va in _CORNERS:
        left = x - width if ha == "right" else x
        bottom = y - height if va == "top" else y
        count = 0
        for times, values in series:
            u = (np.asarray(times) - x0) / (x1 - x0)
            v = (np.asarray(values) - y0) / (y1 - y0)
            count += int(np.count_nonzero((u >= left) & (u <= left + width) & (v >= bottom) & (v <= bottom + height)))
        counts.append(count)
    return int(np.argmin(counts))  # the first (upper left) among equals


def _label(axis: Any, text: str, series: Sequence[tuple[NDArray, NDArray]] = ()) -> None:
    """A panel's label, in the corner where the traces ``series`` are quietest."""
    box = axis.get_position()  # the panel's size [figure fractions]; a constrained layout only refines it
    inches = box.width * axis.figure.get_figwidth(), box.height * axis.figure.get_figheight()
    width = min(0.95, 0.55 * 7.5 / 72 * len(text) / inches[0])  # a character ~0.55 em wide
    height = min(0.5, 1.5 * 7.5 / 72 / inches[1])
    x, y, ha, va = _CORNERS[_quiet_corner(axis, series, width, height)] if series else _CORNERS[0]
    axis.text(
        x, y, text, transform=axis.transAxes, ha=ha, va=va, fontsize=7.5,
        bbox={"facecolor": "white", "alpha": 0.8, "lw": 0, "pad": 1},
    )  # fmt: skip


def response_figures(
    time: NDArray[np.float64],
    response: dict[str, NDArray[np.float64]],
    reference: dict[str, NDArray[np.float64]],
    nrms: dict[str, float],
    *,
    label: str,
    name: str = "responses",
) -> dict[str, bytes]:
    """Every floor's displacement and acceleration under the command against the
    base-excitation response.

    Parameters
    ----------
    time
        Sample times [s].
    response, reference
        ``"x"``: displacements relative to the base [m], ``"a"``: accelerations
        [m/s^2], each (N+1, n): under the command, and under base excitation.
    nrms
        ``x1..xn``, ``a1..an`` (Eq. 28) [-].
    label
        What made the response, e.g. "given command".
    name
        File-name stem.

    Returns
    -------
    dict
        ``{name}.png`` (up to six floors: one row a floor, displacement and
        acceleration side by side), or ``{name}_displacement.png`` and
        ``{name}_acceleration.png`` (small multiples, four floors a row).
    """
    plt = pyplot()
    n = response["x"].shape[1]
    kinds = (("x", "displacement", "mm", 1000.0), ("a", "acceleration", "m/s^2", 1.0))
    steps = slice(None, min(time.size, response["x"].shape[0], reference["x"].shape[0]))
    t = time[steps]

    buckets = 600 if n <= ROWS_SIDE_BY_SIDE else 300

    def draw(axis: Any, kind: str, floor: int, factor: float) -> None:
        base = thin(t, factor * reference[kind][steps, floor - 1], buckets)
        top = thin(t, factor * response[kind][steps, floor - 1], buckets)
        axis.plot(*base, color="k", lw=1.1, label="base excitation")
        axis.plot(*top, color="C1", lw=0.7, label=label)
        axis.grid(True, alpha=0.3)
        axis.tick_params(labelsize=7)
        _label(axis, f"floor {floor}: NRMS {nrms.get(f'{kind}{floor}', float('nan')):.3f}", (base, top))

    if n <= ROWS_SIDE_BY_SIDE:
        figure, axes = plt.subplots(n, 2, figsize=(11, 1.65 * n + 1.3), sharex=True, squeeze=False)
        fixed_layout(figure, left=0.75, top=0.75, wspace=0.15, hspace=0.12)
        for row, floor in enumerate(range(n, 0, -1)):
            for column, (kind, _word, unit, factor) in enumerate(kinds):
                draw(axes[row, column], kind, floor, factor)
                axes[row, column].set_ylabel(f"[{unit}]", fontsize=8)
        for column, (_, word, unit, _) in enumerate(kinds):
            axes[0, column].set_title(f"{word} relative to the base [{unit}]", fontsize=10)
            axes[-1, column].set_xlabel("time [s]")
        # No legend: the title names the colours, and a legend inside a panel covers a floor's trace.
        figure.suptitle(f"Every floor, roof first. Orange: {label}; black: base excitation")
        return {f"{name}.png": png(figure)}
    figures = {}
    rows = -(-n // GRID_COLUMNS)
    for kind, word, unit, factor in kinds:
        figure, axes = plt.subplots(
            rows,
            GRID_COLUMNS,
            figsize=(12, min(1.0 * rows + 1.2, 12.0)),
            sharex=True,
            squeeze=False,
        )
        # Fixed margins: a constrained layout of 40 panels takes tens of seconds.
        height = figure.get_figheight()
        figure.subplots_adjust(
            left=0.05, right=0.99, bottom=0.55 / height, top=1 - 0.6 / height, wspace=0.22, hspace=0.12
        )
        for index, floor in enumerate(range(n, 0, -1)):
            draw(axes.flat[index], kind, floor, factor)
        for axis in axes.flat[n:]:
            axis.set_visible(False)
        for column in range(GRID_COLUMNS):  # each column's lowest panel has the time axis, above an empty slot too
            lowest = axes[(n - 1 - column) // GRID_COLUMNS, column] if column < n else None
            if lowest is not None:
                lowest.xaxis.set_tick_params(labelbottom=True)
                lowest.set_xlabel("time [s]", fontsize=8)
        figure.suptitle(
            f"Floor {word} relative to the base [{unit}], roof first. Orange: {label}; black: base excitation"
        )
        figures[f"{name}_{word}.png"] = png(figure)
    return figures


def nrms_figure(nrms: dict[str, float], *, label: str, threshold: float | None = None) -> bytes:
    """Normalised RMS error (Eq. 28) of every floor's displacement and acceleration, floor by floor."""
    plt = pyplot()
    floors = sorted({int(key[1:]) for key in nrms if key[:1] in "xa" and key[1:].isdigit()})
    height = min(max(3.2, 0.14 * len(floors) + 1.8), 9.0)
    figure, axis = plt.subplots(figsize=(8, height))
    fixed_layout(figure, left=0.7, top=0.45)
    for kind, word, marker in (("x", "displacement", "o"), ("a", "acceleration", "s")):
        values = [nrms.get(f"{kind}{floor}", np.nan) for floor in floors]
        axis.plot(values, floors, marker=marker, ms=4, label=word)
    if threshold is not None:
        axis.axvline(threshold, color="C3", ls="--", lw=0.9, label=f"fidelity threshold {threshold:g} (displacement)")
    axis.set_xlabel("normalised RMS error (Eq. 28) [-]")
    axis.set_ylabel("floor")
    axis.set_xlim(left=0)
    axis.set_yticks(floors if len(floors) <= 20 else floors[::2])
    axis.grid(True, alpha=0.3)
    axis.legend(fontsize=8)
    axis.set_title(f"Tracking error by floor: {label}")
    return png(figure)
