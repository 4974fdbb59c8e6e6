"""Campaign files: buildings x records x placements, each case a capacity check.

``campaign.toml`` (paths relative to it)::

    title = "..."                 # optional
    [[buildings]]                 # a problem's [building] table, with a name
    name = "five-story"
    model = "shear"
    ...
    [[records]]                   # a problem's [ground_motion] table, with a name (default: the file's stem)
    name = "corralitos"           # its scale is where the check starts
    file = "records/RSN753_LOMAP_CLS000.AT2"
    format = "at2"
    scale = 0.05
    [[records]]                   # or every file a glob matches, each named after its file
    glob = "records/*.AT2"
    format = "at2"
    [[placements]]                # shakers as [shaker] tables; several (each with its floor) drive together
    name = "roof"
    shakers = [{ preset = "nees-ucla", floor = 5 }]
    [design]                      # optional: a problem's [design] table for every case
    time_step = "0.01 s"          # default: each record's own step
    [check]                       # optional
    threshold = 0.15              # largest displacement NRMS [-]
    scales = [0.05, 0.1, 0.2]     # capacity-curve scales [-] (default: chosen by the check)
    solver = "clarabel"

Every case's problem is built here, on the client, with its record read from
disk: a case travels to a worker with its data and needs no shared filesystem.
"""

from __future__ import annotations

import hashlib
import json
import re
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError
from ..ground_motion import load_record
from ..problem import Problem, check_one_shaker_a_floor, problem_from_mapping

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - Python 3.10
    import tomli as tomllib

__all__ = ["Campaign", "CampaignCase", "CheckSettings", "load_campaign"]

_RECORD_KEYS = {"name", "file", "glob", "format", "unit", "scale", "time_step", "columns"}
# a plan building's y component (lsss_opt.problem's plan schema), read with the case's problem
_RECORD_KEYS |= {"file_y", "format_y", "unit_y", "scale_y", "time_step_y", "columns_y", "name_y"}
_TOP_KEYS = {"title", "buildings", "records", "placements", "design", "check"}
_CHECK_KEYS = {"threshold", "scales", "solver"}


@dataclass(frozen=True)
class CheckSettings:
    """The ``[check]`` table: the same for every case.

    Attributes
    ----------
    threshold : float
        Largest acceptable per-floor displacement NRMS [-].
    scales : tuple of float or None
        Record scales of the capacity curve [-]; None lets the check choose.
    solver : str
        QP solver.
    """

    threshold: float = 0.15
    scales: tuple[float, ...] | None = None
    solver: str = "clarabel"

    def as_dict(self) -> dict[str, Any]:
        """Plain JSON types."""
        return {
            "threshold": self.threshold,
            "scales": list(self.scales) if self.scales else None,
            "solver": self.solver,
        }


@dataclass(frozen=True)
class CampaignCase:
    """One building x record x placement.

    Attributes
    ----------
    building, record, placement : str
        The names.
    problem : Problem or None
        The problem they make, record data included; None when it could not be built.
    error : str
        Why the problem could not be built (an unreadable record); empty otherwise.
    fingerprint : str
        SHA-256 of everything the case's result depends on (its tables, the
        record file's bytes, ``[design]`` and ``[check]``): a resumed campaign
        runs a case again when it changed.
    """

    building: str
    record: str
    placement: str
    problem: Problem | None
    error: str = ""
    fingerprint: str = ""

    @property
    def key(self) -> tuple[str, str, str]:
        """(building, record, placement)."""
        return (self.building, self.record, self.placement)

    @property
    def slug(self) -> str:
        """Folder name of the case under ``DIR/cases/``."""
        return "__".join(_slug(name) for name in self.key)


@dataclass(frozen=True)
class Campaign:
    """A parsed campaign file.

    Attributes
    ----------
    title : str
        Free text.
    source : Path or None
        The campaign file.
    buildings, records, placements : tuple of str
        Names, in file order (records expanded from their globs).
    design : dict
        The ``[design]`` table as given (empty when absent).
    check : CheckSettings
        The ``[check]`` table.
    cases : tuple of CampaignCase
        Every building x record x placement, buildings outermost.
    """

    title: str
    source: Path | None
    buildings: tuple[str, ...]
    records: tuple[str, ...]
    placements: tuple[str, ...]
    design: dict[str, Any]
    check: CheckSettings
    cases: tuple[CampaignCase, ...] = field(repr=False)


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip("-") or "x"


def load_campaign(path: str | Path) -> Campaign:
    """Read a campaign file and build every case's problem (records read here).

    Every error in the file names its entry (``buildings[1] 'nominal'.story_masses: ...``)
    and is raised before any case runs; a record file that cannot be read is not
    an error of the campaign but of its cases, which carry it in
    :attr:`CampaignCase.error`.
    """
    file = Path(path)
    if not file.is_file():
        raise InputError("campaign", f"file {str(file)!r} not found")
    try:
        data = tomllib.loads(file.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError("campaign", f"{file} is not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise InputError("campaign", f"{file} is not UTF-8 text") from None
    return campaign_from_mapping(data, base_dir=file.parent, source=file)


def campaign_from_mapping(data: Mapping[str, Any], *, base_dir: Path, source: Path | None = None) -> Campaign:
    """A :class:`Campaign` from an already-parsed mapping (see :func:`load_campaign`)."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise InputError(unknown[0], f"unknown key; expected one of {', '.join(sorted(_TOP_KEYS))}")
    buildings = _named_tables(data, "buildings")
    placements = _named_tables(data, "placements")
    shakers = {name: _shaker(table, label) for label, name, table in placements}
    records = _records(data, base_dir)
    design = data.get("design", {})
    if not isinstance(design, Mapping):
        raise InputError("design", f"got {design!r}; expected a table")
    check = _check(data.get("check", {}))
    cases = []
    for b_label, b_name, b_table in buildings:
        for r_label, r_name, r_table, record_error, record_step, record_digest in records:
            for p_label, p_name, _ in placements:
                fingerprint = _fingerprint(b_table, r_table, record_digest, shakers[p_name], design, check.as_dict())
                if record_error:
                    cases.append(CampaignCase(b_name, r_name, p_name, None, record_error, fingerprint))
                    continue
                mapping = {
                    "title": f"{b_name} x {r_name} x {p_name}",
                    "building": dict(b_table),
                    "ground_motion": r_table,
                    **(
                        {"shaker": shakers[p_name]}
                        if isinstance(shakers[p_name], Mapping)
                        else {"shakers": shakers[p_name]}
                    ),
                    "design": {"time_step": record_step, **design},
                }
                problem = _problem(mapping, base_dir, source, b_label, r_label, p_label)
                cases.append(CampaignCase(b_name, r_name, p_name, problem, "", fingerprint))
    return Campaign(
        title=str(data.get("title", source.stem if source else "campaign")),
        source=source,
        buildings=tuple(name for _, name, _ in buildings),
        records=tuple(record[1] for record in records),
        placements=tuple(name for _, name, _ in placements),
        design=dict(design),
        check=check,
        cases=tuple(cases),
    )


def _fingerprint(*parts: Any) -> str:
    text = json.dumps([dict(p) if isinstance(p, Mapping) else p for p in parts], sort_keys=True, default=str)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _named_tables(data: Mapping[str, Any], key: str) -> list[tuple[str, str, dict[str, Any]]]:
    entries = data.get(key)
    if not isinstance(entries, list) or not entries:
        raise InputError(key, f"missing; expected one or more [[{key}]] tables")
    out: list[tuple[str, str, dict[str, Any]]] = []
    seen: set[str] = set()
    for index, entry in enumerate(entries):
        if not isinstance(entry, Mapping):
            raise InputError(f"{key}[{index}]", f"got {entry!r}; expected a table")
        name = entry.get("name")
        if not isinstance(name, str) or not name.strip():
            raise InputError(f"{key}[{index}].name", f"got {name!r}; expected a non-empty name")
        _unique(name, seen, f"{key}[{index}].name")
        out.append((f"{key}[{index}] {name!r}", name, {k: v for k, v in entry.items() if k != "name"}))
    return out


def _unique(name: str, seen: set[str], field_name: str) -> None:
    # Two names with one folder under cases/ would overwrite each other's capacity.json.
    if name in seen or _slug(name) in {_slug(other) for other in seen}:
        raise InputError(field_name, f"{name!r} is used twice; expected unique names")
    seen.add(name)


def _shaker(table: Mapping[str, Any], label: str) -> dict[str, Any] | list[dict[str, Any]]:
    """One shaker's table (a placement of one), or the list of several (each with its ``floor``)."""
    unknown = sorted(set(table) - {"shakers"})
    if unknown:
        raise InputError(f"{label}.{unknown[0]}", "unknown key; expected name and shakers = [{ preset = ..., ... }]")
    shakers = table.get("shakers")
    if not isinstance(shakers, list) or not shakers or not all(isinstance(s, Mapping) for s in shakers):
        raise InputError(f"{label}.shakers", f"got {shakers!r}; expected a list of [shaker] tables")
    if len(shakers) == 1:
        return dict(shakers[0])
    for index, shaker in enumerate(shakers):
        if "floor" not in shaker:
            raise InputError(f"{label}.shakers[{index}].floor", "missing; with several shakers each names its floor")
    floors = [shaker["floor"] for shaker in shakers]
    in_plan = any("at" in shaker or "direction" in shaker for shaker in shakers)  # plan sites may share a floor
    if not in_plan and all(isinstance(floor, int) and not isinstance(floor, bool) for floor in floors):
        check_one_shaker_a_floor(floors, section=f"{label}.shakers")  # up front, as design and check refuse it
    return [dict(shaker) for shaker in shakers]


def _records(data: Mapping[str, Any], base_dir: Path) -> list[tuple[str, str, dict[str, Any], str, float, str]]:
    entries = data.get("records")
    if not isinstance(entries, list) or not entries:
        raise InputError("records", "missing; expected one or more [[records]] tables")
    out: list[tuple[str, str, dict[str, Any], str, float, str]] = []
    seen: set[str] = set()
    for index, entry in enumerate(entries):
        label = f"records[{index}]"
        if not isinstance(entry, Mapping):
            raise InputError(label, f"got {entry!r}; expected a table")
        unknown = sorted(set(entry) - _RECORD_KEYS)
        if unknown:
            raise InputError(f"{label}.{unknown[0]}", f"unknown key; expected one of {', '.join(sorted(_RECORD_KEYS))}")
        if ("file" in entry) == ("glob" in entry):
            raise InputError(label, "give either file = ... or glob = ..., not both or neither")
        table = {k: v for k, v in entry.items() if k not in ("name", "glob")}
        if "glob" in entry:
            pattern = entry["glob"]
            if not isinstance(pattern, str) or not pattern:
                raise InputError(f"{label}.glob", f"got {pattern!r}; expected a pattern such as 'records/*.AT2'")
            if "name" in entry:
                raise InputError(f"{label}.name", "a glob's records are named after their files; drop name")
            matches = sorted(p for p in _glob(base_dir, pattern) if p.is_file())
            if not matches:
                raise InputError(f"{label}.glob", f"{pattern!r} matched no file under {str(base_dir)!r}")
            files = [(path.stem, str(path.resolve())) for path in matches]
        else:
            if not isinstance(entry["file"], str):
                raise InputError(f"{label}.file", f"got {entry['file']!r}; expected a path")
            name = entry.get("name", Path(entry["file"]).stem)
            if not isinstance(name, str) or not name.strip():
                raise InputError(f"{label}.name", f"got {name!r}; expected a non-empty name")
            files = [(name, entry["file"])]
        for name, path in files:
            _unique(name, seen, f"{label}.name" if "glob" not in entry else f"{label}.glob")
            record_table = {**table, "file": path, "name": name}
            error, step, digest = _read_record(record_table, base_dir, f"{label} {name!r}")
            out.append((f"{label} {name!r}", name, record_table, error, step, digest))
    return out


def _glob(base_dir: Path, pattern: str) -> list[Path]:
    if Path(pattern).is_absolute():
        anchor = Path(Path(pattern).anchor)
        return list(anchor.glob(str(Path(pattern).relative_to(anchor))))
    return list(base_dir.glob(pattern))


def _read_record(table: Mapping[str, Any], base_dir: Path, label: str) -> tuple[str, float, str]:
    """Read the record once: an unreadable file is its cases' error, anything
    else wrong with the entry is the campaign file's. Returns the error, the
    record's time step [s] and the SHA-256 of the file's bytes."""
    path = Path(table["file"]) if Path(table["file"]).is_absolute() else base_dir / table["file"]
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        digest = ""
    try:
        record = load_record(
            path,
            format=table.get("format"),  # type: ignore[arg-type]
            unit=table.get("unit"),
            time_step=table.get("time_step"),
            columns=table.get("columns"),
        )
    except InputError as exc:
        if exc.field == "ground_motion.file":
            return f"record {str(path)!r} unreadable: {exc.message}", float("nan"), digest
        raise InputError(_rename(exc.field, label, "ground_motion"), exc.message) from None
    return "", record.time_step, digest


def _rename(field_name: str, label: str, section: str) -> str:
    return label + field_name[len(section) :] if field_name.startswith(section) else field_name


def _problem(
    mapping: dict[str, Any], base_dir: Path, source: Path | None, building: str, record: str, placement: str
) -> Problem:
    try:
        return problem_from_mapping(mapping, base_dir=base_dir, source=source)
    except InputError as exc:
        for label, section in (
            (building, "building"),
            (record, "ground_motion"),
            (placement, "shakers"),
            (placement, "shaker"),
        ):
            if exc.field.startswith(section):
                shown = (
                    label + ".shakers[0]"
                    if section == "shaker"
                    else label + ".shakers"
                    if section == "shakers"
                    else label
                )
                raise InputError(_rename(exc.field, shown, section), exc.message) from None
        raise


def _check(table: Any) -> CheckSettings:
    if not isinstance(table, Mapping):
        raise InputError("check", f"got {table!r}; expected a table")
    unknown = sorted(set(table) - _CHECK_KEYS)
    if unknown:
        raise InputError(f"check.{unknown[0]}", f"unknown key; expected one of {', '.join(sorted(_CHECK_KEYS))}")
    threshold = table.get("threshold", 0.15)
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float)) or not (threshold > 0):
        raise InputError("check.threshold", f"got {threshold!r}; expected a positive NRMS, e.g. 0.15")
    scales = table.get("scales")
    if scales is not None:
        if (
            not isinstance(scales, list)
            or not scales
            or any(
                isinstance(s, bool) or not isinstance(s, (int, float)) or not (np.isfinite(s) and s > 0) for s in scales
            )
        ):
            raise InputError("check.scales", f"got {scales!r}; expected a list of positive scales")
        scales = tuple(float(s) for s in scales)
    solver = table.get("solver", "clarabel")
    if not isinstance(solver, str):
        raise InputError("check.solver", f"got {solver!r}; expected a solver name such as 'clarabel'")
    from ..solvers import check_solver

    try:
        check_solver(solver)
    except InputError as exc:
        raise InputError("check.solver", exc.message) from None
    return CheckSettings(threshold=float(threshold), scales=scales, solver=solver)
