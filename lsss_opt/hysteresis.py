"""Hysteretic stories: the ``[building.hysteresis]`` table and the Bouc-Wen law.

A shear building's story i joins floor i-1 to floor i (floor 0 is the base); its drift is
:math:`d_i = x_i - x_{i-1}` [m]. A hysteretic story's restoring force is

.. math::

    f_i = \\alpha_i k_i d_i + (1 - \\alpha_i) k_i z_i, \\qquad
    \\dot z_i = \\dot d_i \\left(1 - |z_i|^{n_i} \\left(\\beta_i \\,\\mathrm{sign}(\\dot d_i z_i)
    + \\gamma_i\\right)\\right),

with :math:`k_i` the story's elastic stiffness [N/m], :math:`\\alpha_i` the post-yield ratio [-],
:math:`n_i` the exponent [-] and :math:`\\beta_i, \\gamma_i` [m^-n] (default :math:`0.5 / d_{y,i}^{n_i}`
each, so that :math:`z` saturates at the yield drift :math:`d_{y,i}` [m]). Below yield
(:math:`|z| \\ll d_y`) :math:`z \\approx d` and the story is the elastic spring :math:`k_i`: the
building's linear model is its initial-stiffness model.

Problem file::

    [building.hysteresis]
    model = "bouc-wen"
    stories = [1]              # optional: the stories that yield (1 = bottom), default all
    yield_drift = "12 mm"      # [m]; one value for all, or a list, one a listed story
    post_yield_ratio = 0.1     # alpha in [0, 1)
    exponent = 2               # n >= 1
    beta = 3472.2              # optional [m^-n]
    gamma = 3472.2             # optional [m^-n]
    amplitude = "3 mm"         # optional: RMS drift [m] of the record an identified model came from
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .building import Building
from .errors import InputError
from .units import to_si

__all__ = ["Hysteresis", "parse_hysteresis", "story_stiffnesses"]

_MODELS = ("bouc-wen",)
_KEYS = {"model", "stories", "yield_drift", "post_yield_ratio", "exponent", "beta", "gamma", "amplitude"}


@dataclass(frozen=True)
class Hysteresis:
    """The hysteretic stories of a shear building (Bouc-Wen law, see the module's equation).

    Attributes
    ----------
    model : str
        ``"bouc-wen"``.
    stories : tuple of int
        The stories that yield, 0-based (story 0 joins floor 1 to the base).
    yield_drift : ndarray
        :math:`d_y` [m], one a listed story.
    post_yield_ratio : ndarray
        :math:`\\alpha` [-], in [0, 1).
    exponent : ndarray
        :math:`n` [-], >= 1.
    beta, gamma : ndarray
        :math:`\\beta, \\gamma` [m^-n].
    amplitude : float or None
        The RMS story drift [m] of the record the model was identified from (the largest story's),
        None when not known: a design at another amplitude says it extrapolates.
    """

    model: str
    stories: tuple[int, ...]
    yield_drift: NDArray[np.float64]
    post_yield_ratio: NDArray[np.float64]
    exponent: NDArray[np.float64]
    beta: NDArray[np.float64]
    gamma: NDArray[np.float64]
    amplitude: float | None = None

    @property
    def n_hysteretic(self) -> int:
        """Number of hysteretic stories."""
        return len(self.stories)

    def rate(self, z: NDArray[np.float64], drift_velocity: NDArray[np.float64]) -> NDArray[np.float64]:
        """:math:`\\dot z` [m/s] of every hysteretic story (arrays of shape (..., n_hysteretic))."""
        z = np.asarray(z, dtype=float)
        power = np.abs(z) ** self.exponent
        return drift_velocity * (1.0 - power * (self.beta * np.sign(drift_velocity * z) + self.gamma))

    def rate_jacobian(
        self, z: NDArray[np.float64], drift_velocity: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """:math:`\\partial \\dot z / \\partial z` [1/s] and :math:`\\partial \\dot z / \\partial \\dot d` [-],
        story by story (the sign's jump at :math:`\\dot d z = 0` taken as 0)."""
        z = np.asarray(z, dtype=float)
        sign = np.sign(drift_velocity * z)
        shape = self.beta * sign + self.gamma
        n = self.exponent
        magnitude = np.abs(z)
        with np.errstate(divide="ignore", invalid="ignore"):
            slope = np.where(magnitude > 0, n * magnitude ** (n - 1.0) * np.sign(z), 0.0)
        return -drift_velocity * slope * shape, 1.0 - magnitude**n * shape

    def forces(
        self, stiffnesses: NDArray[np.float64], drifts: NDArray[np.float64], z: NDArray[np.float64]
    ) -> NDArray[np.float64]:
        """Story forces [N] of the hysteretic stories from their elastic stiffnesses [N/m], drifts [m] and
        hysteretic displacements z [m]: :math:`\\alpha k d + (1 - \\alpha) k z`."""
        k = np.asarray(stiffnesses, dtype=float)[list(self.stories)]
        return self.post_yield_ratio * k * drifts + (1.0 - self.post_yield_ratio) * k * z

    def with_amplitude(self, amplitude: float | None) -> Hysteresis:
        """The same law carrying the RMS drift [m] of the record it was identified from."""
        from dataclasses import replace

        return replace(self, amplitude=None if amplitude is None else float(amplitude))


def story_stiffnesses(building: Building, *, field: str = "building.hysteresis") -> NDArray[np.float64]:
    """The story stiffnesses [N/m] of a shear building, read back from its tridiagonal K
    (:meth:`~lsss_opt.building.Building.from_shear`); an :class:`InputError` on ``field`` for a
    building that has no stories (modal data, full matrices)."""
    stiffness = building.stiffness
    n = building.n_floors
    scale = max(float(np.max(np.abs(stiffness))), np.finfo(float).tiny)
    banded = np.triu(np.tril(stiffness, 1), -1)
    k = np.empty(n)
    for i in range(n - 1, -1, -1):
        k[i] = stiffness[i, i] - (k[i + 1] if i + 1 < n else 0.0)
    coupling_ok = all(abs(stiffness[i, i + 1] + k[i + 1]) <= 1e-9 * scale for i in range(n - 1))
    if np.max(np.abs(stiffness - banded)) > 1e-9 * scale or not coupling_ok or np.any(k <= 0):
        raise InputError(
            field,
            f"the building ({building.description or 'matrices'}) has no stories: hysteresis needs a shear building"
            " (building.model = 'shear', story_stiffnesses)",
        )
    return k


def parse_hysteresis(
    table: Any, *, n_stories: int, building_model: str | None = "shear", field: str = "building.hysteresis"
) -> Hysteresis:
    """The ``[building.hysteresis]`` table (see the module), checked before any work.

    Parameters
    ----------
    table
        The table's mapping.
    n_stories
        Stories of the building.
    building_model
        ``[building] model``; anything but ``"shear"`` (a building without stories) is refused.
    """
    if not isinstance(table, Mapping):
        raise InputError(field, f"got {table!r}; expected a [building.hysteresis] table")
    if building_model != "shear":
        raise InputError(
            field,
            f"got hysteresis on a building of model {building_model!r}, which has no stories;"
            " expected building.model = 'shear'",
        )
    unknown = sorted(set(table) - _KEYS)
    if unknown:
        raise InputError(f"{field}.{unknown[0]}", f"unknown key; expected one of {', '.join(sorted(_KEYS))}")
    model = table.get("model", "bouc-wen")
    if model not in _MODELS:
        raise InputError(f"{field}.model", f"got {model!r}; expected one of {', '.join(map(repr, _MODELS))}")
    stories = _stories(table.get("stories"), n_stories, f"{field}.stories")
    count = len(stories)
    if "yield_drift" not in table:
        raise InputError(f"{field}.yield_drift", "missing; expected the yield drift [m] (e.g. '12 mm')")
    yield_drift = _values(table["yield_drift"], count, f"{field}.yield_drift", unit="m")
    for index, value in enumerate(yield_drift):
        if not value > 0:
            name = _item(f"{field}.yield_drift", table["yield_drift"], index)
            raise InputError(name, f"got {value:g} m; expected > 0")
    alpha = _values(table.get("post_yield_ratio", 0.0), count, f"{field}.post_yield_ratio")
    for index, value in enumerate(alpha):
        if not 0.0 <= value < 1.0:
            name = _item(f"{field}.post_yield_ratio", table.get("post_yield_ratio"), index)
            raise InputError(name, f"got {value:g}; expected a ratio in [0, 1)")
    exponent = _values(table.get("exponent", 1.0), count, f"{field}.exponent")
    for index, value in enumerate(exponent):
        if not value >= 1.0:
            raise InputError(_item(f"{field}.exponent", table.get("exponent"), index), f"got {value:g}; expected >= 1")
    default = 0.5 / yield_drift**exponent
    shape = {}
    for key in ("beta", "gamma"):
        shape[key] = default if key not in table else _values(table[key], count, f"{field}.{key}")
    if np.any(shape["beta"] < 0) or np.any(shape["beta"] + shape["gamma"] <= 0):
        raise InputError(f"{field}.beta", "expected beta >= 0 and beta + gamma > 0 [m^-n] (a law that saturates)")
    amplitude = None
    if "amplitude" in table:
        amplitude = to_si(table["amplitude"], field=f"{field}.amplitude", unit="m", default_unit="m")
        if not amplitude > 0:
            raise InputError(f"{field}.amplitude", f"got {amplitude!r} m; expected an RMS drift > 0")
    return Hysteresis(model, stories, yield_drift, alpha, exponent, shape["beta"], shape["gamma"], amplitude)


def _stories(value: Any, n_stories: int, field: str) -> tuple[int, ...]:
    if value is None:
        return tuple(range(n_stories))
    if not isinstance(value, list) or not value:
        raise InputError(field, f"got {value!r}; expected a list of story numbers 1..{n_stories}")
    for item in value:
        if isinstance(item, bool) or not isinstance(item, int) or not 1 <= item <= n_stories:
            raise InputError(field, f"got {item!r}; expected story numbers 1..{n_stories} (1 = bottom)")
    if len(set(value)) != len(value):
        raise InputError(field, f"got {value!r}; expected each story once")
    return tuple(sorted(int(item) - 1 for item in value))


def _values(value: Any, count: int, field: str, *, unit: str | None = None) -> NDArray[np.float64]:
    items = value if isinstance(value, list) else [value]
    if isinstance(value, list) and len(items) != count:
        raise InputError(field, f"got {len(items)} values; expected 1 or {count}, one a hysteretic story")
    numbers = []
    for index, item in enumerate(items):
        name = f"{field}[{index}]" if isinstance(value, list) else field
        if unit is not None:
            numbers.append(to_si(item, field=name, unit=unit, default_unit=unit))
            continue
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not np.isfinite(item):
            raise InputError(name, f"got {item!r}; expected a finite number")
        numbers.append(float(item))
    array = np.asarray(numbers, dtype=float)
    return array if array.size == count else np.full(count, array[0])


def _item(field: str, value: Sequence[Any] | Any, index: int) -> str:
    return f"{field}[{index}]" if isinstance(value, list) else field
