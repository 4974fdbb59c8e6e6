"""The limits a design holds, as data: one table of limit kinds that the QP rows, the
verification, the lab's overload stop, the capacity check, the campaign table and
every report read.

Each kind bounds one output of the design model a shaker, a story or a floor
(:math:`|y_\\ell(t)| \\le (1 - m) L_\\ell` at the samples and between them):

============  ====================  =========================  ===========================
kind          design-model output   report key                 capacity
============  ====================  =========================  ===========================
stroke        ``stroke<j>``         ``stroke_m``               the shaker's ``stroke`` [m]
force         ``force<j>``          ``force_n``                the shaker's ``force`` [N]
flow          ``flow<j>``           ``flow_m3_s``              the shaker's ``flow`` [m^3/s]
drift ratio   ``drift_ratio<i>``    ``story<i>.drift_ratio``   ``[limits] story_drift_ratio`` [-]
acceleration  ``a<i>``              ``floor<i>.acceleration``  ``[limits] floor_acceleration``
============  ====================  =========================  ===========================

With several shakers a shaker's key carries its number (``shaker2.stroke_m``); one
shaker's has none (``stroke_m``). A building-side key always names its story or floor.
Adding a kind is one :class:`LimitKind` in :data:`LIMIT_KINDS` (plus, for a building
limit, its output in the design model and its key in the problem parser).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._signals import shaker_suffix
from .errors import InputError
from .units import to_si

__all__ = [
    "BUILDING_KINDS",
    "LIMIT_KEYS",
    "LIMIT_KINDS",
    "LIMIT_OUTPUTS",
    "SHAKER_KINDS",
    "LimitKind",
    "LimitSettings",
    "building_limit_outputs",
    "building_traces",
    "capacities",
    "kind_of_key",
    "kind_of_output",
    "limit_key",
    "limit_outputs",
    "limit_row",
    "limit_word",
    "output_of_key",
    "oversample",
    "parse_limits",
    "parse_story_heights",
    "split_key",
]


@dataclass(frozen=True)
class LimitKind:
    """One kind of limit.

    Attributes
    ----------
    name : str
        Output name in the design model, without its number (``stroke``, ``a``).
    key : str
        Report key, without its owner (``stroke_m``).
    side : str
        ``"shaker"`` or ``"building"``.
    owner : str
        What numbers it: ``"shaker"``, ``"story"`` or ``"floor"``.
    source : str
        Where the capacity comes from: the shaker's attribute (shaker side) or the
        ``[limits]`` key of the problem (building side).
    unit : str
        SI unit of the output and its capacity.
    word : str
        What messages call it (``"stroke"``, ``"drift ratio"``).
    long_word : str
        What the capacity report calls it (``"oil flow"``).
    display_unit : str
        Unit the reports show it in.
    display_factor : float
        From SI to ``display_unit``.
    digits : str
        Format of a value in ``display_unit`` in tables.
    oversample : int
        How many times finer than the verification's grid (and the QP's inter-sample points,
        ``design.fine_factor`` a step) this kind is checked. A floor's acceleration carries the
        servo loop's fast force transients: on the five-story frame at 0.02 s design steps the
        roof's peak fell between the points of a step / 4 grid, 1 % over its limit.
    """

    name: str
    key: str
    side: str
    owner: str
    source: str
    unit: str
    word: str
    long_word: str
    display_unit: str
    display_factor: float
    digits: str
    oversample: int = 1

    def output(self, number: int, count: int) -> str:
        """Design-model output of owner ``number`` (0-based) of ``count`` (``stroke2``, ``a3``)."""
        if self.side == "shaker":
            return f"{self.name}{shaker_suffix(number, count)}"
        return f"{self.name}{number + 1}"


#: The table of limit kinds, shaker side first (the QP's rows and the reports follow its order).
LIMIT_KINDS: tuple[LimitKind, ...] = (
    LimitKind(
        name="stroke", key="stroke_m", side="shaker", owner="shaker", source="stroke", unit="m",
        word="stroke", long_word="stroke", display_unit="m", display_factor=1.0, digits=".3f",
    ),
    LimitKind(
        name="force", key="force_n", side="shaker", owner="shaker", source="force", unit="N",
        word="force", long_word="force", display_unit="kN", display_factor=1e-3, digits=".1f",
    ),
    LimitKind(
        name="flow", key="flow_m3_s", side="shaker", owner="shaker", source="flow", unit="m**3/s",
        word="flow", long_word="oil flow", display_unit="lpm", display_factor=60000.0, digits=".0f",
    ),
    LimitKind(
        name="drift_ratio", key="drift_ratio", side="building", owner="story", source="story_drift_ratio", unit="",
        word="drift ratio", long_word="drift ratio", display_unit="-", display_factor=1.0, digits=".5f",
    ),
    LimitKind(
        name="a", key="acceleration_m_s2", side="building", owner="floor", source="floor_acceleration",
        unit="m/s**2", word="acceleration", long_word="acceleration", display_unit="g",
        display_factor=1.0 / 9.80665, digits=".3f", oversample=4,
    ),
)  # fmt: skip
SHAKER_KINDS = tuple(kind for kind in LIMIT_KINDS if kind.side == "shaker")
BUILDING_KINDS = tuple(kind for kind in LIMIT_KINDS if kind.side == "building")
_BY_NAME = {kind.name: kind for kind in LIMIT_KINDS}
_BY_KEY = {kind.key: kind for kind in LIMIT_KINDS}

#: The limited outputs of one shaker (several: ``stroke1, force1, flow1, stroke2, ...``).
LIMIT_OUTPUTS = tuple(kind.name for kind in SHAKER_KINDS)
#: A shaker's output name -> its report key.
LIMIT_KEYS = {kind.name: kind.key for kind in SHAKER_KINDS}


@dataclass(frozen=True)
class LimitSettings:
    """The problem's building-side limits (``[limits]``) and the story heights they need.

    Attributes
    ----------
    story_drift_ratio : tuple of float or None
        Largest :math:`|x_i - x_{i-1}| / h_i` of each story, bottom first [-] (story 1:
        floor 1 against the ground); None for none.
    floor_acceleration : tuple of float or None
        Largest absolute acceleration of each floor, bottom first [m/s^2]; None for none.
        In the forced test the ground is still, so a floor's absolute acceleration is the
        models' floor output ``a<i>`` (the coupled model's :math:`\\ddot x_i` of Eq. 2 with
        :math:`\\ddot x_g = 0`, the shaker's reaction the only load).
    story_heights : tuple of float
        :math:`h_i` of every story, bottom first [m] (``[building] story_heights``);
        empty when not given.
    """

    story_drift_ratio: tuple[float, ...] | None = None
    floor_acceleration: tuple[float, ...] | None = None
    story_heights: tuple[float, ...] = ()

    def value(self, source: str) -> tuple[float, ...] | None:
        """The capacities a building-side kind's ``source`` names, one an owner [SI], or None."""
        return getattr(self, source)

    @property
    def any(self) -> bool:
        """Whether any building-side limit is set."""
        return any(self.value(kind.source) is not None for kind in BUILDING_KINDS)


def _kind_count(kind: LimitKind, *, n_shakers: int, n_floors: int) -> int:
    return n_shakers if kind.side == "shaker" else n_floors


def limit_outputs(n_shakers: int, settings: LimitSettings | None = None, n_floors: int = 0) -> tuple[str, ...]:
    """Names of the limited outputs: shaker by shaker (``stroke``, ``force``, ``flow``; numbered for
    several), then the building's set in ``settings``, story by story or floor by floor."""
    names = [kind.output(i, n_shakers) for i in range(n_shakers) for kind in SHAKER_KINDS]
    return (*names, *building_limit_outputs(settings, n_floors))


def building_limit_outputs(settings: LimitSettings | None, n_floors: int) -> tuple[str, ...]:
    """The building-side limited outputs ``settings`` sets (``drift_ratio1``, ..., ``a1``, ...)."""
    if settings is None:
        return ()
    return tuple(
        kind.output(i, n_floors)
        for kind in BUILDING_KINDS
        if settings.value(kind.source) is not None
        for i in range(n_floors)
    )


def capacities(shakers: Sequence[Any], settings: LimitSettings | None, n_floors: int) -> dict[str, float]:
    """Capacity of each limited output [SI], keyed by design-model output (:func:`limit_outputs`)."""
    count = len(shakers)
    values = {
        kind.output(i, count): float(getattr(shaker, kind.source))
        for i, shaker in enumerate(shakers)
        for kind in SHAKER_KINDS
    }
    for name in building_limit_outputs(settings, n_floors):
        kind = kind_of_output(name)
        values[name] = float(settings.value(kind.source)[int(name[len(kind.name) :]) - 1])  # type: ignore[index]
    return values


def oversample(settings: LimitSettings | None) -> int:
    """How many times finer than ``design.fine_factor`` the limits in use are checked (the largest
    :attr:`LimitKind.oversample` of the shaker's and of the building's that ``settings`` sets)."""
    kinds = (*SHAKER_KINDS, *(kind for kind in BUILDING_KINDS if settings and settings.value(kind.source)))
    return max(kind.oversample for kind in kinds)


def kind_of_output(output: str) -> LimitKind:
    """The kind an output name bounds (``stroke2`` -> stroke, ``a3`` -> floor acceleration)."""
    base = output.rstrip("0123456789")
    if base not in _BY_NAME:
        raise KeyError(output)
    return _BY_NAME[base]


def limit_key(output: str) -> str:
    """Report key of a limited output: ``stroke`` -> ``stroke_m`` (one shaker), ``stroke2`` ->
    ``shaker2.stroke_m`` (several), ``drift_ratio1`` -> ``story1.drift_ratio``, ``a3`` ->
    ``floor3.acceleration_m_s2``."""
    kind = kind_of_output(output)
    number = output[len(kind.name) :]
    return kind.key if not number else f"{kind.owner}{number}.{kind.key}"


def output_of_key(key: str) -> str:
    """The design-model output of a report key (the inverse of :func:`limit_key`)."""
    owner, dot, base = key.partition(".")
    kind = _BY_KEY[base if dot else key]
    return kind.name + (owner[len(kind.owner) :] if dot else "")


def split_key(key: str) -> tuple[str, str]:
    """``("shaker 2 ", "stroke_m")`` for ``"shaker2.stroke_m"``, ``("story 1 ", "drift_ratio")`` for
    ``"story1.drift_ratio"``, ``("", key)`` for one shaker's ``"stroke_m"``."""
    prefix, dot, base = key.partition(".")
    match = re.fullmatch(r"(shaker|story|floor)(\d+)", prefix) if dot else None
    if match:
        return f"{match.group(1)} {match.group(2)} ", base
    return "", key


def kind_of_key(key: str) -> LimitKind:
    """The kind of a report key (``shaker2.force_n`` -> force)."""
    return _BY_KEY[split_key(key)[1]]


def limit_word(key: str, *, long: bool = False) -> str:
    """``"stroke"`` for ``"stroke_m"``, ``"shaker 2 stroke"``, ``"story 1 drift ratio"``, ``"floor 3 acceleration"``
    (``long``: the capacity report's words, ``"oil flow"``)."""
    prefix, base = split_key(key)
    kind = _BY_KEY[base]
    return prefix + (kind.long_word if long else kind.word)


def limit_row(
    name: str, row_of: Any, settings: LimitSettings | None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(C_row, D_row)`` of a limited output from a model's ``row_of(output)``: its own row, or for
    story i's drift ratio :math:`(x_i - x_{i-1}) / h_i` from the floors' rows (:math:`x_0 = 0`)."""
    kind = kind_of_output(name)
    if kind.name != "drift_ratio":
        return row_of(name)
    story = int(name[len(kind.name) :])
    c_row, d_row = (np.array(value, dtype=float) for value in row_of(f"x{story}"))
    if story > 1:
        c_below, d_below = row_of(f"x{story - 1}")
        c_row, d_row = c_row - c_below, d_row - d_below
    height = settings.story_heights[story - 1]  # type: ignore[union-attr]
    return c_row / height, d_row / height


def building_traces(
    displacement: NDArray[np.float64], acceleration: NDArray[np.float64], settings: LimitSettings | None
) -> dict[str, NDArray[np.float64]]:
    """The building-side limited outputs from floor traces, keyed by design-model output.

    ``displacement`` and ``acceleration`` are (T, n) floor displacements [m] and
    absolute accelerations [m/s^2] (a forced test: the ground still). The drift ratio
    of story i is :math:`(x_i - x_{i-1}) / h_i` [-], :math:`x_0 = 0`.
    """
    n = displacement.shape[1]
    traces: dict[str, NDArray[np.float64]] = {}
    for name in building_limit_outputs(settings, n):
        kind = kind_of_output(name)
        i = int(name[len(kind.name) :]) - 1
        if kind.name == "drift_ratio":
            below = displacement[:, i - 1] if i > 0 else 0.0
            traces[name] = (displacement[:, i] - below) / settings.story_heights[i]  # type: ignore[union-attr]
        else:
            traces[name] = acceleration[:, i]
    return traces


def parse_story_heights(value: Any, n_floors: int) -> tuple[float, ...]:
    """``[building] story_heights``: one length for every story (``"3.5 m"``) or one a story,
    bottom first, each > 0 [m]."""
    field = "building.story_heights"
    values = value if isinstance(value, list) else [value] * n_floors
    if len(values) != n_floors:
        raise InputError(field, f"got {len(values)} heights for {n_floors} stories; expected one a story or one value")
    heights = []
    for index, one in enumerate(values):
        name = field if not isinstance(value, list) else f"{field}[{index}]"
        height = to_si(one, field=name, unit="m")
        if not height > 0:
            raise InputError(name, f"got {one!r}; expected a length > 0 such as '3.5 m'")
        heights.append(height)
    return tuple(heights)


def parse_limits(table: Any, story_heights: tuple[float, ...], n_floors: int) -> LimitSettings:
    """``[limits]``: ``story_drift_ratio`` (a number > 0 [-], needs ``[building] story_heights``) and
    ``floor_acceleration`` (a quantity > 0 such as ``"0.3 g"``), each one value for every story (floor)
    or a list of one a story (floor), bottom first."""
    if not isinstance(table, Mapping):
        raise InputError("limits", f"got {table!r}; expected a [limits] table")
    allowed = {kind.source for kind in BUILDING_KINDS}
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise InputError(f"limits.{unknown[0]}", f"unknown key; expected one of {', '.join(sorted(allowed))}")
    values = {}
    for kind in BUILDING_KINDS:
        if kind.source in table:
            values[kind.source] = _per_owner(table[kind.source], kind, n_floors)
    if "story_drift_ratio" in values and not story_heights:
        raise InputError(
            "limits.story_drift_ratio",
            f"got {table['story_drift_ratio']!r} without story heights; expected [building] story_heights",
        )
    return LimitSettings(**values, story_heights=story_heights)


def _per_owner(value: Any, kind: LimitKind, n_floors: int) -> tuple[float, ...]:
    """One capacity a story or floor [SI] from one value or a list of one an owner."""
    field = f"limits.{kind.source}"
    if isinstance(value, list) and len(value) > n_floors:
        raise InputError(
            f"{field}[{n_floors}]",
            f"a limit on {kind.owner} {n_floors + 1}, which does not exist; expected at most {n_floors} values"
            f" (the building has {n_floors} {'stories' if kind.owner == 'story' else 'floors'})",
        )
    if isinstance(value, list) and len(value) != n_floors:
        raise InputError(field, f"got {len(value)} values for {n_floors} {kind.owner}s; expected one or one each")
    items = value if isinstance(value, list) else [value] * n_floors
    out = []
    for index, one in enumerate(items):
        name = f"{field}[{index}]" if isinstance(value, list) else field
        if kind.unit:
            text = re.sub(r"\b[gG]\b", "standard_gravity", one) if isinstance(one, str) else one
            number = to_si(text, field=name, unit=kind.unit)
            example = "'0.3 g'"
        elif isinstance(one, bool) or not isinstance(one, (int, float)):
            raise InputError(name, f"got {one!r}; expected a number > 0 such as 0.002")
        else:
            number, example = float(one), "0.002"
        if not 0 < number < np.inf:
            raise InputError(name, f"got {one!r}; expected a {kind.word} > 0 such as {example}")
        out.append(number)
    return tuple(out)
