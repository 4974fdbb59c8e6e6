"""What the HTML reports share: the style, human names and units of the limits
and responses, tables, and figures embedded as PNG (no network at view time)."""

from __future__ import annotations

import base64
import html
from collections.abc import Iterable, Sequence

from .limits import LIMIT_KINDS, kind_of_key, split_key

__all__ = [
    "LIMIT_NAMES",
    "STYLE",
    "figure_html",
    "figure_titles",
    "floor_nrms_table",
    "limit_header",
    "limit_text",
    "limit_unit",
    "limit_value",
    "response_name",
    "shakers_text",
    "table_html",
]

STYLE = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 68em; color: #222; padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; }
h2 { margin-top: 1.4em; border-bottom: 1px solid #ddd; }
#summary { background: #f2f6fa; border-left: 5px solid #2a6fb0; padding: 0.6em 1em; font-size: 1.05em; }
#summary li { margin: 0.35em 0; }
table { border-collapse: collapse; margin: 0.8em 0; font-size: 0.92em; }
th, td { border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.over { color: #b00; font-weight: bold; }
.ok { color: #176b2c; font-weight: bold; }
figure { margin: 1em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { color: #555; font-size: 0.88em; }
.note { color: #555; font-size: 0.88em; }
"""

#: Limit key -> (name, display unit, factor from SI to that unit): the table's (:mod:`lsss_opt.limits`).
LIMIT_NAMES: dict[str, tuple[str, str, float]] = {
    kind.key: (kind.word, kind.display_unit, kind.display_factor) for kind in LIMIT_KINDS
}


def shakers_text(problem, *, limits_word: str) -> str:
    """Every shaker, its floor and its stroke [m], force [kN] and flow [lpm] limits, for a report's first lines
    (``limits_word``: what the report calls them, e.g. ``"limits"`` or ``"capacities"``)."""
    parts = []
    for index, (shaker, floor) in enumerate(zip(problem.shakers, problem.shaker_floors, strict=True)):
        label = "shaker" if problem.n_shakers == 1 else f"shaker {index + 1}"
        parts.append(
            f"{label} {html.escape(shaker.name)} on floor {floor} ({limits_word} stroke &plusmn;{shaker.stroke:.3f} m,"
            f" force {shaker.force / 1000:.2f} kN, flow {shaker.flow * 60000:.1f} lpm)"
        )
    return "; ".join(parts)


def split_shaker(key: str) -> tuple[str, str]:
    """``("shaker 2 ", "stroke_m")`` for ``"shaker2.stroke_m"`` (several shakers; ``"story 1 "`` for a story's
    limit), ``("", key)`` otherwise (:func:`lsss_opt.limits.split_key`)."""
    return split_key(key)


def limit_header(key: str) -> str:
    """``"stroke [m]"`` for ``"stroke_m"``, ``"shaker 2 stroke [m]"`` for ``"shaker2.stroke_m"``."""
    prefix, base = split_key(key)
    name, unit, _ = LIMIT_NAMES[base]
    return f"{prefix}{name} [{unit}]"


def limit_value(key: str, value: float) -> float:
    """An SI value of a limit quantity in its display unit (kN, lpm, g)."""
    return value * kind_of_key(key).display_factor


#: Digits a limit quantity is shown with in its display unit: mm, 0.1 kN, 1 lpm, ...
LIMIT_DIGITS = {kind.key: kind.digits for kind in LIMIT_KINDS}


def limit_unit(key: str) -> str:
    """A limit quantity's display unit after a value (``" kN"``; nothing for a ratio)."""
    unit = kind_of_key(key).display_unit
    return "" if unit == "-" else f" {unit}"


def limit_text(key: str, value: float) -> str:
    """An SI value of a limit quantity as shown in tables: ``0.373``, ``65.4``, ``222``."""
    return format(limit_value(key, value), kind_of_key(key).digits)


def response_name(key: str) -> str:
    """``"floor 3 displacement"`` for ``"x3"``, ``"floor 1 acceleration"`` for ``"a1"``."""
    kinds = {"x": "displacement", "a": "acceleration", "v": "velocity"}
    if key[:1] in kinds and key[1:].isdigit():
        return f"floor {key[1:]} {kinds[key[0]]}"
    if key.startswith("drift") and key[5:].isdigit():
        return f"story {key[5:]} drift"
    return key.replace("_", " ")


def table_html(header: Sequence[str], rows: Iterable[Sequence[str]]) -> str:
    """A table; header cells are escaped, row cells are given as HTML (``<td>`` added)."""
    head = "".join(f"<th>{html.escape(cell)}</th>" for cell in header)
    body = "".join(
        "<tr>" + "".join(cell if cell.startswith("<td") else f"<td>{cell}</td>" for cell in row) + "</tr>"
        for row in rows
    )
    return f"<table><tr>{head}</tr>{body}</table>"


def figure_titles(titles: dict[str, tuple[str, str]], name: str) -> tuple[str, str]:
    """A figure's heading and caption by file name: ``command2.png`` (one a shaker) is shaker 2's
    ``command.png``, never its file name as a heading."""
    import re

    if name in titles:
        return titles[name]
    match = re.fullmatch(r"command(\d+)\.png", name)
    if match and "command.png" in titles:
        heading, caption = titles["command.png"]
        return f"Shaker {match.group(1)}: {heading[0].lower()}{heading[1:]}", caption
    stem = name.rsplit(".", 1)[0].replace("_", " ")
    return stem[:1].upper() + stem[1:], ""


def figure_html(heading: str, caption: str, data: bytes, *, alt: str) -> str:
    """A figure with its heading and caption, the PNG embedded."""
    encoded = base64.b64encode(data).decode("ascii")
    return (
        f'<h3>{html.escape(heading)}</h3><figure><img alt="{html.escape(alt)}" src="data:image/png;base64,'
        f'{encoded}"><figcaption>{html.escape(caption)}</figcaption></figure>'
    )


def floor_nrms_table(columns: dict[str, dict[str, float]], *, threshold: float | None = None) -> str:
    """Normalised RMS errors (Eq. 28) one row a floor, roof first: displacement
    then acceleration, one column each of ``columns`` (label -> ``x1..xn``,
    ``a1..an``); a displacement above ``threshold`` is marked."""
    floors = sorted(
        {int(key[1:]) for values in columns.values() for key in values if key[:1] in "xa" and key[1:].isdigit()},
        reverse=True,
    )
    header = ["floor"]
    for word in ("displacement", "acceleration"):
        header += [f"{word}: {label}" for label in columns]
    rows = []
    for floor in floors:
        cells = [f"floor {floor}" + (" (roof)" if floor == floors[0] and len(floors) > 1 else "")]
        for kind in "xa":
            for values in columns.values():
                value = values.get(f"{kind}{floor}")
                over = kind == "x" and threshold is not None and value is not None and value > threshold
                css = ' class="over"' if over else ""
                cells.append("<td></td>" if value is None else f"<td{css}>{value:.3f}</td>")
        rows.append(cells)
    return table_html(header, rows)
