"""Accelerometers in plan: channels at points of rigid floors, and the floors' motion from them.

A floor i of a plan building moves with three DOFs at its centre of mass, :math:`u_{x,i}`,
:math:`u_{y,i}` [m] and :math:`r_{z,i}` [rad] (floor-major, bottom up: ``ux1, uy1, rz1, ux2, ...``).
A rigid diaphragm moves a point :math:`(p_x, p_y)` [m] from the centre of mass by

.. math::

    u_x = u_{x,i} - p_y r_{z,i}, \\qquad u_y = u_{y,i} + p_x r_{z,i},

so an accelerometer there along the unit direction :math:`(c_x, c_y)` reads
:math:`l^T u_i` with the location vector :math:`l = [c_x,\\ c_y,\\ p_x c_y - p_y c_x]`.
Stacking a floor's channels, :math:`y_i = L_i u_i`; with at least three independent channels
(two points, x and y) the floor's DOFs are the least-squares :math:`u_i = L_i^+ y_i`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import InputError

__all__ = ["PlanChannel", "PlanLayout", "mass_orthonormalized", "plan_channel_names", "plan_layout"]

#: A floor's channels resolve its three DOFs when the smallest singular value of L_i is above this
#: fraction of the largest (the rotation column is in metres: the plan's size sets its scale).
RANK_TOLERANCE = 1e-6
#: Keys a channel (and the shaker) takes.
CHANNEL_KEYS = ("name", "floor", "at", "direction")


@dataclass(frozen=True)
class PlanChannel:
    """A sensor (or the shaker) at a plan point of a floor.

    Attributes
    ----------
    name : str
        Channel name in the recording.
    floor : int
        1-based floor, bottom up.
    at : tuple of float
        (x, y) from the floor's centre of mass [m].
    direction : tuple of float
        Unit vector (cx, cy) the sensor measures along [-].
    """

    name: str
    floor: int
    at: tuple[float, float]
    direction: tuple[float, float]

    @property
    def location(self) -> NDArray[np.float64]:
        """:math:`[c_x, c_y, p_x c_y - p_y c_x]` on the floor's (ux, uy, rz) [-, -, m]."""
        (px, py), (cx, cy) = self.at, self.direction
        return np.array([cx, cy, px * cy - py * cx])


@dataclass(frozen=True)
class PlanLayout:
    """The channels of a plan test, the floors' masses, and the shaker's point (forced).

    Attributes
    ----------
    channels : tuple of PlanChannel
        In the order of the accelerations' columns.
    n_floors : int
        Floors of the building.
    masses : ndarray or None
        Floor masses [kg], bottom up.
    inertias : ndarray or None
        Floor mass moments of inertia about the centre of mass [kg m^2].
    shaker : PlanChannel or None
        Where the shaker pushes, and along what (forced).
    plan : tuple of float or None
        The plan's (width, depth) [m] where given: the identified building's corners.
    """

    channels: tuple[PlanChannel, ...]
    n_floors: int
    masses: NDArray[np.float64] | None = None
    inertias: NDArray[np.float64] | None = None
    shaker: PlanChannel | None = None
    plan: tuple[float, float] | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """Channel names, in column order."""
        return tuple(channel.name for channel in self.channels)

    @property
    def dofs(self) -> tuple[str, ...]:
        """``ux1, uy1, rz1, ux2, ...``: floor-major, bottom up."""
        return tuple(f"{dof}{floor + 1}" for floor in range(self.n_floors) for dof in ("ux", "uy", "rz"))

    @property
    def mass_diagonal(self) -> NDArray[np.float64] | None:
        """:math:`\\mathrm{diag}(m_1, m_1, J_1, m_2, \\ldots)` [kg, kg, kg m^2], or None without both."""
        if self.masses is None or self.inertias is None:
            return None
        return np.column_stack([self.masses, self.masses, self.inertias]).ravel()

    def location_matrix(self) -> NDArray[np.float64]:
        """Channels x DOFs: :math:`y = L u`."""
        matrix = np.zeros((len(self.channels), 3 * self.n_floors))
        for row, channel in enumerate(self.channels):
            matrix[row, 3 * channel.floor - 3 : 3 * channel.floor] = channel.location
        return matrix

    def floor_map(self) -> NDArray[np.float64]:
        """DOFs x channels: each floor's least squares :math:`u_i = L_i^+ y_i` (block-diagonal :math:`L^+`)."""
        matrix = self.location_matrix()
        inverse = np.zeros(matrix.shape[::-1])
        for floor in range(self.n_floors):
            rows = np.flatnonzero([channel.floor == floor + 1 for channel in self.channels])
            block = slice(3 * floor, 3 * floor + 3)
            inverse[block, rows] = np.linalg.pinv(matrix[rows, block])
        return inverse

    def shaker_vector(self) -> NDArray[np.float64]:
        """The shaker's location vector over the DOFs (zeros without a shaker)."""
        vector = np.zeros(3 * self.n_floors)
        if self.shaker is not None:
            vector[3 * self.shaker.floor - 3 : 3 * self.shaker.floor] = self.shaker.location
        return vector

    def to_dict(self) -> dict[str, Any]:
        """The layout as identification.json holds it (SI)."""

        def point(channel: PlanChannel) -> dict[str, Any]:
            return {"floor": channel.floor, "at_m": list(channel.at), "direction": list(channel.direction)}

        return {
            "n_floors": self.n_floors,
            "channels": [{"name": channel.name, **point(channel)} for channel in self.channels],
            "masses_kg": None if self.masses is None else self.masses.tolist(),
            "inertias_kg_m2": None if self.inertias is None else self.inertias.tolist(),
            "shaker": None if self.shaker is None else point(self.shaker),
            "plan_m": None if self.plan is None else list(self.plan),
        }


# ------------------------------------------------------------------------ parsing
def _quantity(value: Any, field: str, unit: str) -> float:
    if isinstance(value, str):
        from ..units import to_si  # pint: only for quantities written with units

        return to_si(value, field=field, unit=unit)
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
        raise InputError(field, f"got {value!r}; expected a number [{unit}] or a quantity such as '1 {unit}'")
    if not np.isfinite(value):
        raise InputError(field, f"got {value!r}; expected a finite number [{unit}]")
    return float(value)


def _point(value: Any, field: str) -> tuple[float, float]:
    if isinstance(value, str) or not isinstance(value, Sequence) or len(value) != 2:
        raise InputError(field, f"got {value!r}; expected [x, y] from the floor's centre of mass, e.g. ['10 m', '6 m']")
    x, y = (_quantity(part, field, "m") for part in value)
    return x, y


def _direction(value: Any, field: str) -> tuple[float, float]:
    if isinstance(value, str) and value.strip().lower() in ("x", "y"):
        return (1.0, 0.0) if value.strip().lower() == "x" else (0.0, 1.0)
    if isinstance(value, str) or not isinstance(value, Sequence) or len(value) != 2:
        raise InputError(field, f"got {value!r}; expected 'x', 'y' or a direction [cx, cy]")
    parts = []
    for part in value:
        if (
            isinstance(part, bool)
            or not isinstance(part, (int, float, np.floating, np.integer))
            or not np.isfinite(part)
        ):
            raise InputError(field, f"got {value!r}; expected 'x', 'y' or two finite numbers [cx, cy]")
        parts.append(float(part))
    norm = float(np.hypot(*parts))
    if norm == 0.0:
        raise InputError(field, f"got {value!r}, a zero direction; expected 'x', 'y' or a nonzero [cx, cy]")
    # A direction is a line in plan: any length, read as its unit vector.
    return parts[0] / norm, parts[1] / norm


def _floor(value: Any, field: str, n_floors: int | None) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InputError(field, f"got {value!r}; expected a floor number >= 1 (1 = first floor)")
    if n_floors is not None and value > n_floors:
        raise InputError(field, f"got {value}; the building has {n_floors} floors (one mass a floor)")
    return int(value)


def _channel(entry: Any, field: str, n_floors: int | None, *, named: bool = True) -> PlanChannel:
    if not isinstance(entry, Mapping):
        raise InputError(field, f"got {entry!r}; expected a table with name, floor, at and direction")
    unknown = sorted(set(entry) - set(CHANNEL_KEYS if named else CHANNEL_KEYS[1:]))
    if unknown:
        raise InputError(f"{field}: {unknown[0]}", f"unknown key; expected {', '.join(CHANNEL_KEYS[not named :])}")
    name = str(entry.get("name", "shaker"))
    where = f"{field} ({name!r})" if named else field
    if named and not (isinstance(entry.get("name"), str) and entry["name"].strip()):
        raise InputError(f"{field}: name", f"got {entry.get('name')!r}; expected the recording's channel name")
    for key in ("floor", "at", "direction"):
        if key not in entry:
            what = "a point without a floor" if key == "floor" and "at" in entry else f"no {key}"
            raise InputError(f"{where}: {key}", f"missing ({what}); expected floor, at = [x, y] and direction")
    return PlanChannel(
        name=name.strip(),
        floor=_floor(entry["floor"], f"{where}: floor", n_floors),
        at=_point(entry["at"], f"{where}: at"),
        direction=_direction(entry["direction"], f"{where}: direction"),
    )


def _per_floor(value: Any, field: str, unit: str, n_floors: int) -> NDArray[np.float64]:
    values = value if isinstance(value, Sequence) and not isinstance(value, str) else [value] * n_floors
    if len(values) != n_floors:
        raise InputError(field, f"got {len(values)} values for {n_floors} floors; expected one, or one a floor")
    result = np.array([_quantity(part, field, unit) for part in values])
    bad = np.flatnonzero(result <= 0)
    if bad.size:
        raise InputError(f"{field}[{bad[0]}]", f"got {result[bad[0]]:g} {unit}; expected > 0")
    return result


def _check_inside(at: tuple[float, float], outline: tuple[float, float], where: str) -> None:
    half_x, half_y = outline[0] / 2.0, outline[1] / 2.0
    if abs(at[0]) > half_x * (1 + 1e-12) or abs(at[1]) > half_y * (1 + 1e-12):
        raise InputError(
            where,
            f"got [{at[0]:g} m, {at[1]:g} m]; expected a point inside the plan"
            f" (|x| <= {half_x:g} m, |y| <= {half_y:g} m from the centre of mass)",
        )


def _check_resolved(channels: Sequence[PlanChannel], n_floors: int) -> None:
    """Every floor's channels resolve its (ux, uy, rz): a one-line error naming the first that does not."""
    for floor in range(1, n_floors + 1):
        rows = [channel.location for channel in channels if channel.floor == floor]
        values = np.linalg.svd(np.array(rows), compute_uv=False) if rows else np.zeros(0)
        rank = int(np.sum(values > RANK_TOLERANCE * values[0])) if rows else 0
        if rank < 3:
            raise InputError(
                f"channels: floor {floor}",
                f"has {len(rows)} channel(s) resolving {rank} of its 3 DOFs (ux, uy, rz); expected at least 3"
                " independent ones (two plan points, x and y)",
            )


def plan_layout(
    channels: Sequence[Mapping[str, Any]],
    *,
    masses: Any = None,
    inertias: Any = None,
    plan: Any = None,
    shaker: Mapping[str, Any] | None = None,
) -> PlanLayout:
    """The layout of a plan test, checked before any work.

    Parameters
    ----------
    channels
        One mapping a channel, in the accelerations' column order: ``name``, ``floor`` (1-based),
        ``at = [x, y]`` from the floor's centre of mass [m] (numbers, or quantities ``"10 m"``) and
        ``direction``: ``"x"``, ``"y"`` or ``[cx, cy]`` (any nonzero length; read as its unit vector).
    masses
        Floor masses [kg], one for all or one a floor (ambient: to mass-normalise the shapes).
    inertias
        Floor mass moments of inertia about the centre of mass [kg m^2], one or one a floor.
    plan
        ``[width, depth]`` [m] of the plan, centred on the centre of mass: a uniform rectangle's
        :math:`J = m (w^2 + d^2) / 12` where ``inertias`` are not given, and the identified
        building's corners.
    shaker
        Where the shaker pushes (forced): ``floor``, ``at`` and ``direction`` as a channel's.

    Returns
    -------
    PlanLayout
        Checked: every name once, every floor 1..n with at least three independent channels.
    """
    if isinstance(channels, (str, Mapping)) or not isinstance(channels, Sequence) or not channels:
        raise InputError("channels", f"got {channels!r}; expected a list of channel tables")
    n_floors = None
    if masses is not None:
        n_floors = len(masses) if isinstance(masses, Sequence) and not isinstance(masses, str) else None
    parsed = [_channel(entry, f"channels[{k}]", n_floors) for k, entry in enumerate(channels)]
    names = [channel.name for channel in parsed]
    twice = next((name for name in names if names.count(name) > 1), None)
    if twice is not None:
        raise InputError(f"channels: {twice!r}", "listed twice; expected each channel once")
    n_floors = n_floors or max(channel.floor for channel in parsed)
    point = None if shaker is None else _channel(shaker, "shaker", n_floors, named=False)
    outline = None if plan is None else _point(plan, "plan")
    if outline is not None and not (outline[0] > 0 and outline[1] > 0):
        raise InputError("plan", f"got {outline[0]:g} m x {outline[1]:g} m; expected a positive width and depth")
    if outline is not None:
        places = [(f"channels[{k}] ({c.name!r}): at", c) for k, c in enumerate(parsed)]
        for where, channel in places + ([("shaker: at", point)] if point is not None else []):
            _check_inside(channel.at, outline, where)
    _check_resolved(parsed, n_floors)
    floor_masses = None if masses is None else _per_floor(masses, "masses", "kg", n_floors)
    floor_inertias = None
    if inertias is not None:
        floor_inertias = _per_floor(inertias, "inertias", "kg*m**2", n_floors)
    elif outline is not None and floor_masses is not None:
        width, depth = outline
        floor_inertias = floor_masses * (width**2 + depth**2) / 12.0
    if (floor_masses is None) != (floor_inertias is None):
        missing = "inertias (or plan)" if floor_inertias is None else "masses"
        raise InputError(missing, "missing; mass-normalising plan shapes needs each floor's mass and inertia")
    return PlanLayout(tuple(parsed), n_floors, floor_masses, floor_inertias, point, outline)


def plan_channel_names(layout: PlanLayout, floors, masses, *, kind: str) -> tuple[str, ...]:
    """The channel names of a plan layout; ``floors`` and ``masses`` belong to the planar call."""
    if not isinstance(layout, PlanLayout):
        raise InputError("layout", f"got {type(layout).__name__}; expected a PlanLayout (see plan_layout)")
    if floors is not None:
        raise InputError("floors", f"given with a plan layout ({kind}); the layout names the channels")
    if masses is not None:
        raise InputError("masses", f"given with a plan layout ({kind}); expected the floors' masses in the layout")
    return layout.names


def mass_orthonormalized(shapes: NDArray, mass_diagonal: NDArray) -> tuple[NDArray, float]:
    """Löwdin's symmetric orthonormalisation :math:`\\Phi (\\Phi^T M \\Phi)^{-1/2}`: the M-orthonormal
    shapes nearest the identified ones (least squares), and the largest relative change of a shape."""
    gram = shapes.T @ (mass_diagonal[:, None] * shapes)
    values, vectors = np.linalg.eigh(0.5 * (gram + gram.T))
    if values[0] <= 0:
        raise InputError("identification", "the identified shapes are linearly dependent; expected one a DOF")
    result = shapes @ (vectors @ np.diag(1.0 / np.sqrt(values)) @ vectors.T)
    change = np.linalg.norm(result - shapes, axis=0) / np.linalg.norm(shapes, axis=0)
    return result, float(np.max(change))
