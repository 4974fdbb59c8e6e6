"""Named signals: the index map a model carries for its states, inputs and outputs
(as python-control's named signals), so that consumers ask for an index by name
and never assume an order."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from typing import Any

from .errors import InputError

__all__ = ["NamedSignals", "Signals", "nest_per_shaker", "shaker_suffix"]


class Signals:
    """An ordered set of signal names with their indices.

    ``signals["x_sa"]`` (or ``signals.index("x_sa")``) is the index of a name,
    ``"x_sa" in signals`` tests for it, ``signals.names`` is the tuple, and
    ``signals.indices(["x1", "x2"])`` gives several at once. A name not there is an
    :class:`~lsss_opt.errors.InputError` listing what is.

    Parameters
    ----------
    names
        The names, in the model's order (unique).
    kind
        ``"state"``, ``"input"`` or ``"output"``: what an error calls them.
    """

    __slots__ = ("_index", "kind", "names")

    def __init__(self, names: Iterable[str], *, kind: str = "signal") -> None:
        self.names = tuple(names)
        self.kind = kind
        self._index = {name: position for position, name in enumerate(self.names)}
        if len(self._index) != len(self.names):
            raise ValueError(f"duplicate {kind} names in {self.names}")

    def index(self, name: str) -> int:
        """The index of ``name``."""
        try:
            return self._index[name]
        except KeyError:
            raise InputError(
                self.kind, f"unknown {self.kind} {name!r}; expected one of {', '.join(self.names)}"
            ) from None

    __getitem__ = index

    def indices(self, names: Iterable[str]) -> list[int]:
        """The indices of several names, in the order given."""
        return [self.index(name) for name in names]

    def __contains__(self, name: object) -> bool:
        return name in self._index

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def __repr__(self) -> str:
        return f"Signals({self.names!r}, kind={self.kind!r})"


class NamedSignals:
    """The index maps of a model with ``state_names``, ``input_names`` and ``output_names``
    (the coupled model and the design models share them)."""

    __slots__ = ()

    @property
    def states(self) -> Signals:
        """Index map of the states."""
        return Signals(self.state_names, kind="state")  # type: ignore[attr-defined]

    @property
    def inputs(self) -> Signals:
        """Index map of the inputs."""
        return Signals(self.input_names, kind="input")  # type: ignore[attr-defined]

    @property
    def outputs(self) -> Signals:
        """Index map of the outputs."""
        return Signals(self.output_names, kind="output")  # type: ignore[attr-defined]


def nest_per_shaker(values: Mapping[str, Any]) -> dict[str, Any]:
    """``{"shaker1": {"stroke_m": ...}, ...}`` from ``{"shaker1.stroke_m": ...}`` (several shakers, as
    ``design.json`` and ``capacity.json`` key them; a story's or floor's limit likewise,
    ``{"story1": {"drift_ratio": ...}}``); one shaker's flat keys unchanged."""
    if not any(_owned(key) for key in values):
        return dict(values)
    nested: dict[str, Any] = {}
    for key, value in values.items():
        owner, dot, base = key.partition(".")
        if dot and _owned(key):
            nested.setdefault(owner, {})[base] = value
        else:
            nested[key] = value
    return nested


def _owned(key: str) -> bool:
    """Whether a key names its owner: ``shaker2.stroke_m``, ``story1.drift_ratio``, ``floor3.acceleration_m_s2``."""
    owner, dot, _ = key.partition(".")
    return bool(dot) and owner.rstrip("0123456789") in ("shaker", "story", "floor") and owner[-1:].isdigit()


def shaker_suffix(index: int, count: int) -> str:
    """How shaker ``index`` (0-based) of ``count`` tags its signals: nothing for one
    shaker (``x_sa``, ``stroke``), its 1-based number for several (``x_sa1``, ``stroke2``)."""
    return "" if count == 1 else str(index + 1)
