"""The files of an identification: building.toml, identification.json, report.html."""

from __future__ import annotations

import json
from pathlib import Path

from .._atomic import write_outputs
from ..errors import InputError
from ._report import identification_figures, identification_html
from ._result import ModalIdentification

__all__ = ["IDENTIFY_OUTPUTS", "building_toml", "write_identification"]

#: Every file an identification writes in its folder; a run removes those it does not write.
IDENTIFY_OUTPUTS = ("building.toml", "identification.json", "report.html")


def building_toml(result: ModalIdentification) -> str | None:
    """building.toml text: a complete ``[building]`` table, or None (see :meth:`ModalIdentification.building_table`)."""
    table = result.building_table()
    if table is None:
        return None
    if "dofs" in table:
        return _plan_toml(result, table)
    rows = ",\n    ".join("[" + ", ".join(f"{v:.10g}" for v in row) + "]" for row in table["mode_shapes"])
    lines = [
        f"# Identified ({result.kind} test) by lsss-opt identify from floors {', '.join(result.floors)}.",
        '# Use it in a problem file as  [building]  from = "<this file>".',
        "[building]",
        'model = "modal"',
        "frequencies = [" + ", ".join(f"{f:.10g}" for f in table["frequencies"]) + "]  # Hz",
        "# One row a floor, bottom to roof; one column a mode; Phi^T M Phi = I with M in kg.",
        f"mode_shapes = [\n    {rows},\n]",
        "damping = [" + ", ".join(f"{z:.10g}" for z in table["damping"]) + "]",
        'mass_normalized_unit = "kg"',
    ]
    return "\n".join(lines) + "\n"


def _numbers(values) -> str:
    return "[" + ", ".join(f"{v:.10g}" for v in values) + "]"


def _plan_toml(result: ModalIdentification, table: dict) -> str:
    """A plan modal ``[building]``: shapes one row a DOF (ux1, uy1, rz1, ...), the masses and inertias or the unit."""
    rows = ",\n    ".join(_numbers(row) for row in table["mode_shapes"])
    lines = [
        f"# Identified ({result.kind} test, in plan) by lsss-opt identify from channels {', '.join(result.floors)}.",
        '# Use it in a problem file as  [building]  from = "<this file>".',
        "[building]",
        'model = "modal"',
        "dofs = [" + ", ".join(f'"{name}"' for name in table["dofs"]) + "]",
        "frequencies = " + _numbers(table["frequencies"]) + "  # Hz",
        "# One row a DOF (ux, uy [m], rz [rad] a floor, bottom up); one column a mode; Phi^T M Phi = I in SI.",
        f"mode_shapes = [\n    {rows},\n]",
        "damping = " + _numbers(table["damping"]),
    ]
    if "masses" in table:
        lines += [
            "masses = " + _numbers(table["masses"]) + "  # kg, a floor",
            "inertias = " + _numbers(table["inertias"]) + "  # kg m^2, a floor, about its centre of mass",
        ]
    else:
        lines.append('mass_normalized_unit = "kg"  # M = (Phi Phi^T)^-1')
    if "plan" in table:
        lines.append("plan = " + _numbers(table["plan"]) + "  # m")
    return "\n".join(lines) + "\n"


def write_identification(result: ModalIdentification, out: str | Path, *, source: str = "") -> list[Path]:
    """Write DIR/identification.json, DIR/report.html and, where a model exists, DIR/building.toml.

    building.toml needs mass-normalised shapes and one mode a floor; otherwise
    it is not written (and a stale one removed), and the JSON's notes say why.

    Returns
    -------
    list of Path
        The files written.
    """
    folder = Path(out)
    if folder.exists() and not folder.is_dir():
        raise InputError("out", f"{str(folder)!r} exists and is not a folder")
    toml = building_toml(result)
    data = result.to_dict()
    if toml is None:
        reason = (
            "no building.toml: the shapes are not mass-normalised (give the floor masses)"
            if not result.mass_normalized
            else f"no building.toml: {result.n_modes} mode(s) for {len(result.floors)} floors; a modal model"
            " needs one mode a floor"
            if result.layout is None
            else f"no building.toml: {result.n_modes} mode(s) for {len(result.dofs)} DOFs (ux, uy, rz a floor);"
            " a plan model needs one mode a DOF"
        )
        data["notes"].append(reason)
    figures = identification_figures(result)
    page = identification_html(result, figures, source=source)
    files = {} if toml is None else {"building.toml": toml}
    files.update({"identification.json": json.dumps(data, indent=2) + "\n", "report.html": page})
    # An old model next to this identification would be mistaken for its result: write_outputs removes it.
    return write_outputs(folder, files, owned=IDENTIFY_OUTPUTS)
