"""The scorecard in the reports (:mod:`lsss_opt.scorecard`): a table of the scores, one row a
floor, and the floor response spectra, target and reproduced, as small multiples, for the design,
check, iteration and campaign pages alike."""

from __future__ import annotations

import html
from typing import TYPE_CHECKING

import numpy as np

from ._html import figure_html, table_html

if TYPE_CHECKING:
    from .scorecard import FloorScore, Scorecard

__all__ = ["scorecard_html", "scorecard_table", "spectra_figure"]

#: Standard gravity [m/s^2]: spectra are shown in g.
GRAVITY = 9.80665
#: Columns of the spectra's small multiples.
SPECTRA_COLUMNS = 4
#: A share of the modal band's ordinates outside +/-20 % from which the table marks it [-].
MARK_OUTSIDE_20 = 0.2


def spectra_figure(scorecard: Scorecard, *, label: str) -> bytes:
    """Every floor's 5 %-damped pseudo-acceleration spectrum [g], target (black) and reproduced
    (orange), with +/-20 % of the target shaded and the modal band marked; roof first, four a row."""
    from ._figures import png, pyplot

    plt = pyplot()
    floors = list(reversed(scorecard.floors))
    n = len(floors)
    columns = min(n, SPECTRA_COLUMNS)
    rows = -(-n // columns)
    figure, axes = plt.subplots(rows, columns, figsize=(11, min(2.4 * rows + 0.9, 14.0)), sharex=True, squeeze=False)
    height = figure.get_figheight()
    # Fixed margins (a constrained layout of many panels is slow).
    figure.subplots_adjust(left=0.07, right=0.99, bottom=0.55 / height, top=1 - 0.62 / height, wspace=0.28, hspace=0.3)
    periods = scorecard.periods
    for axis, score in zip(axes.flat, floors, strict=False):
        target = score.spectrum_target / GRAVITY
        axis.axvspan(*scorecard.band, color="C0", alpha=0.08, lw=0)
        axis.fill_between(periods, 0.8 * target, 1.2 * target, color="k", alpha=0.12, lw=0)
        axis.plot(periods, target, color="k", lw=1.1, label="target")
        axis.plot(periods, score.spectrum_reproduced / GRAVITY, color="C1", lw=1.0, label=label)
        if score.spectrum_target_relative is not None:
            relative = score.spectrum_target_relative / GRAVITY
            axis.plot(periods, relative, color="k", lw=0.9, ls="--", label="target, relative to the base")
        axis.set_xscale("log")
        axis.set_xticks([0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10], ["0.05", "0.1", "0.2", "0.5", "1", "2", "5", "10"])
        axis.grid(True, which="both", alpha=0.25)
        axis.tick_params(labelsize=7, labelbottom=True)
        axis.set_title(
            f"floor {score.floor}: {score.outside_band[0.2]:.0%} outside \u00b120 %,"
            f" PFA ratio {score.peak_acceleration_ratio:.2f}",
            fontsize=8,
        )
    for axis in axes.flat[n:]:
        axis.set_visible(False)
    for axis in axes[:, 0]:
        axis.set_ylabel("PSA [g]", fontsize=8)
    for axis in axes[-1]:
        axis.set_xlabel("period [s]", fontsize=8)
    axes[0, 0].legend(fontsize=7, loc="upper right")
    figure.suptitle(
        f"Floor response spectra (5 % damping), roof first. Orange: {label}; black: target (absolute), shaded"
        " \u00b120 %; dashed: target relative to the base; blue: the modal band",
        fontsize=9.5,
    )
    return png(figure)


def _drift(score: FloorScore, which: str) -> str:
    """A drift cell: the ratio in % where the story height is known, else mm."""
    value = getattr(score, f"{which}_drift_{'ratio_' if score.story_height is not None else ''}reproduced")
    target = getattr(score, f"{which}_drift_{'ratio_' if score.story_height is not None else ''}target")
    if value is None or target is None:
        return "<td></td>"
    factor, places = (100.0, 3) if score.story_height is not None else (1000.0, 2)

    def shown(number: float) -> str:
        return f"{round(factor * number, places) + 0.0:.{places}f}"  # + 0.0: no "-0.000"

    return f"<td>{shown(value)} / {shown(target)}</td>"


#: A score outside its tolerance (its own class: the reports' ``over`` marks limits and thresholds).
_OFF = ' class="off" style="color: #b00; font-weight: bold"'


def _ratio_cell(value: float, low: float, high: float) -> str:
    css = _OFF if not (low <= value <= high) else ""
    return f"<td{css}>{value:.2f}</td>"


def scorecard_table(scorecard: Scorecard) -> str:
    """One row a floor, roof first: NRMS, the shares outside the bands, the peak ratios, the drifts."""
    unit = "%" if scorecard.drift_unit == "ratio" else "mm"
    header = [
        "floor",
        "NRMS displacement",
        "NRMS absolute acceleration",
        "spectrum outside \u00b110 %",
        "spectrum outside \u00b120 %",
        "outside \u00b120 % of the relative target",
        "peak floor acceleration ratio",
        "peak drift reproduced / target",
        f"peak drift [{unit}] reproduced / target",
        f"residual drift [{unit}] reproduced / target",
    ]
    rows = []
    top = max(score.floor for score in scorecard.floors)
    for score in reversed(scorecard.floors):
        share = score.outside_band[0.2]
        over = _OFF if share > MARK_OUTSIDE_20 else ""
        drift = score.peak_drift_reproduced_over_target
        rows.append(
            [
                '<td style="white-space: nowrap">'
                + f"floor {score.floor}"
                + (" (roof)" if score.floor == top and len(scorecard.floors) > 1 else "")
                + "</td>",
                f"{score.nrms_displacement:.3f}",
                f"{score.nrms_acceleration:.3f}",
                f"{score.outside_band[0.1]:.0%}",
                f"<td{over}>{share:.0%}</td>",
                f"{score.outside_band_relative[0.2]:.0%}" if score.outside_band_relative else "",
                _ratio_cell(score.peak_acceleration_ratio, 0.8, 1.2),
                "<td></td>" if drift is None else _ratio_cell(drift, 0.8, 1.2),
                _drift(score, "peak"),
                _drift(score, "residual"),
            ]
        )
    return table_html(header, rows)


def scorecard_html(
    scorecard: Scorecard | None,
    *,
    label: str,
    heading: str = "h2",
    title: str = "Fidelity as earthquake engineers score it",
    figure: bool = True,
    explain: bool = True,
) -> str:
    """The scorecard's section: what it scores (``explain``), the table, and (``figure``) the spectra
    embedded; nothing without a scorecard."""
    if scorecard is None:
        return ""
    low, high = scorecard.band
    drifts = (
        "story drifts as drift ratios (story heights from [building] story_heights)"
        if scorecard.drift_unit == "ratio"
        else "story drifts in mm: the problem gives no [building] story_heights, so no drift ratios"
    )
    summary = scorecard.summary()
    spectra = (
        figure_html(
            "Floor response spectra: target and reproduced",
            "5 %-damped pseudo-acceleration spectra of the absolute floor acceleration, 0.05-10 s, 60 periods"
            " log-spaced; exact for the motion linear between samples.",
            spectra_figure(scorecard, label=label),
            alt="floor response spectra, target and reproduced",
        )
        if figure
        else ""
    )
    low_ratio, high_ratio = summary["peak_acceleration_ratio_min"], summary["peak_acceleration_ratio_max"]
    worst = (
        f"Worst floor: {_share(summary['outside_20pct_max'])} of the band outside &plusmn;20 %, peak floor"
        f" acceleration ratio {low_ratio:.2f}-{high_ratio:.2f}."
    )
    if not explain:
        return f"""<{heading}>{html.escape(title)}</{heading}>
<p class="note">{worst}</p>
{scorecard_table(scorecard)}
{spectra}"""
    return f"""<{heading}>{html.escape(title)}</{heading}>
<p class="note">Per floor: the displacement NRMS (Eq. 28) and that of the absolute floor acceleration; the
share of the 5 %-damped floor response spectrum's ordinates within the building's modal band
({low:.3f}-{high:.3f} s) whose ratio to the target's is outside &plusmn;10 % and &plusmn;20 %; the peak floor
acceleration ratio (reproduced / target, absolute); {html.escape(drifts)}. The target's absolute
acceleration is its base-excited relative acceleration plus the record's; under the shaker the base is at
rest: the reproduced floor acceleration lacks the record's own and carries what the shaker adds at high
frequencies, both of which show at short periods. What LSSS reproduces is the motion relative to the base: the
column "of the relative target" (and the dashed spectra) score the reproduced spectrum against the target's
floor acceleration relative to the base. {worst}</p>
{scorecard_table(scorecard)}
{spectra}"""


def _share(value: float | None) -> str:
    return "" if value is None or not np.isfinite(value) else f"{value:.0%}"
