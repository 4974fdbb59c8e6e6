"""A plan building's base excitation (both record components) and its tracked plan points (issue 20;
:mod:`lsss_opt.plan` for the DOFs and location vectors)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..discretize import exact_discretization, simulate, structural_state_space
from ..errors import InputError
from ..metrics import normalized_rms_error
from ..plan import PlanBuilding
from ..problem import Problem

__all__ = [
    "TrackedPoint",
    "plan_base_response",
    "plan_ground",
    "plan_nrms",
    "plan_state_scales",
    "plan_tracked_terms",
    "torsion_nrms",
    "tracked_points",
]

#: A tracked term whose base-excited RMS is below this share of the largest one's is not excited by the
#: record (the y direction of a building shaken by its x component alone): it is not normalised or tracked.
UNEXCITED_SHARE = 1e-9


@dataclass(frozen=True)
class TrackedPoint:
    """One tracked displacement: floor ``floor`` (1-based), plan point ``at`` [m] (label ``label``: ``c1..c4``
    the corners, ``cm`` the centre of mass, ``p1..`` points given), ``direction`` ``"x"`` or ``"y"``; ``row``
    its location vector over the DOFs (3n,)."""

    floor: int
    label: str
    at: tuple[float, float]
    direction: str
    row: NDArray[np.float64]

    @property
    def name(self) -> str:
        """``ux4@c2``."""
        return f"u{self.direction}{self.floor}@{self.label}"


def tracked_points(problem: Problem) -> tuple[TrackedPoint, ...]:
    """Every floor's tracked points (``design.track``), x then y each, floor by floor."""
    building = problem.building
    assert isinstance(building, PlanBuilding)
    points = problem.design.track or ((0.0, 0.0),)
    corners = building.corners() if building.plan is not None else ()
    labels = []
    for index, point in enumerate(points):
        if point == (0.0, 0.0):
            labels.append("cm")
        elif point in corners:
            labels.append(f"c{corners.index(point) + 1}")
        else:
            labels.append(f"p{index + 1}")
    tracked = []
    for floor in range(1, building.n_stories + 1):
        for label, point in zip(labels, points, strict=True):
            rows = building.point_rows(floor, point)
            tracked += [TrackedPoint(floor, label, point, kind, row) for kind, row in zip("xy", rows, strict=True)]
    return tuple(tracked)


def plan_ground(problem: Problem, ground: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The load per unit ground acceleration :math:`-M [r_x, r_y]` (3n, c) and the ground (N, c) [m/s^2]:
    ``ground`` the x component (the problem's, or its first samples), the y component the problem's."""
    building = problem.building
    assert isinstance(building, PlanBuilding)
    values = np.asarray(ground, dtype=float)
    influence = building.ground_influence()
    if values.ndim == 2:
        return -building.mass @ influence[:, : values.shape[1]], values
    if problem.ground_motion_y is None:
        return -building.mass @ influence[:, 0], values
    x = problem.ground_motion.acceleration
    y = problem.ground_motion_y.acceleration
    if values.size > x.size or not np.array_equal(values, x[: values.size]):
        raise InputError("ground", "a plan problem with two components takes its own record (or both columns)")
    return -building.mass @ influence, np.column_stack([values, y[: values.size]])


def plan_base_response(
    problem: Problem, ground: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Base-excitation states :math:`[u, \\dot u]` and relative accelerations at the samples under both
    components (each linearly interpolated, exact first-order hold): ``(states (N+1, 6n), acc (N+1, 3n))``."""
    building = problem.building
    n = building.n_floors
    load, values = plan_ground(problem, ground)
    a, b = structural_state_space(building, load)
    states = simulate(exact_discretization(a, b, problem.design.time_step, hold="foh"), values)
    forced = values[:, None] * b[n:, 0][None, :] if values.ndim == 1 else values @ b[n:].T
    return states, states @ a[n:].T + forced


def plan_nrms(
    problem: Problem,
    reference_displacement: NDArray[np.float64],
    displacement: NDArray[np.float64],
    reference_acceleration: NDArray[np.float64],
    acceleration: NDArray[np.float64],
) -> tuple[dict[str, float], dict[str, float]]:
    """Eq. 28 in plan. Returns the floors' (``x<i>``, ``a<i>``: the worst of the floor's tracked points and
    directions the record excites, displacement and relative acceleration) and every tracked term's
    (``ux4@c2``; NaN where the record does not excite it), from DOF histories (N, 3n)."""
    points = tracked_points(problem)
    rows = np.array([point.row for point in points])
    ref_x, got_x = reference_displacement @ rows.T, displacement @ rows.T
    ref_a, got_a = reference_acceleration @ rows.T, acceleration @ rows.T
    detail: dict[str, float] = {}
    floors: dict[str, float] = {}
    for kind, ref, got in (("x", ref_x, got_x), ("a", ref_a, got_a)):
        rms = np.sqrt(np.mean(ref**2, axis=0))
        excited = rms > UNEXCITED_SHARE * max(float(np.max(rms)), np.finfo(float).tiny)
        values = np.full(len(points), np.nan)
        values[excited] = np.atleast_1d(normalized_rms_error(ref[:, excited], got[:, excited]))
        for index, point in enumerate(points):
            if kind == "x":
                detail[point.name] = float(values[index])
        for floor in range(1, problem.building.n_stories + 1):
            on_floor = [i for i, point in enumerate(points) if point.floor == floor and excited[i]]
            floors[f"{kind}{floor}"] = float(np.max(values[on_floor])) if on_floor else float("nan")
    return floors, detail


def torsion_nrms(
    problem: Problem, reference_displacement: NDArray[np.float64], displacement: NDArray[np.float64]
) -> dict[str, float]:
    """Each floor's rotation NRMS (``rz<i>``; NaN where the record does not twist it), from DOF histories."""
    building = problem.building
    out = {}
    scale = np.sqrt(np.mean(reference_displacement**2))
    for floor in range(1, building.n_stories + 1):
        j = 3 * floor - 1
        rms = np.sqrt(np.mean(reference_displacement[:, j] ** 2))
        arm = np.hypot(*building.plan) / 2 if building.plan else 1.0
        excited = rms * arm > UNEXCITED_SHARE * max(float(scale), np.finfo(float).tiny)
        value = normalized_rms_error(reference_displacement[:, j], displacement[:, j]) if excited else np.nan
        out[f"rz{floor}"] = float(value)
    return out


def plan_tracked_terms(problem: Problem, model, reference: NDArray[np.float64]):
    """The objective's terms in plan: every tracked point's x and y displacement the record excites
    (``ux4@c2``), each normalised by its own base-excited RMS and weighted by its floor's displacement
    weight. ``reference`` is :func:`~lsss_opt.model.reference_outputs`' (samples 0..N, DOFs [u, v, a]).

    Returns
    -------
    tuple
        ``(names, rows (n_t, nz), feedthrough (n_t,) or (n_t, nu), reference (N, n_t), weights (n_t,))``.
    """
    n = problem.building.n_floors
    base = reference[1:, :n]
    dof_rows = np.array([model.rows(f"x{j + 1}")[0] for j in range(n)])
    dof_feed = np.array([model.rows(f"x{j + 1}")[1] for j in range(n)])
    points = tracked_points(problem)
    location = np.array([point.row for point in points])
    refs = base @ location.T
    mean_square = np.mean(refs**2, axis=0)
    excited = np.sqrt(mean_square) > UNEXCITED_SHARE * max(float(np.sqrt(np.max(mean_square))), np.finfo(float).tiny)
    weights = np.array([problem.design.weights.displacement[point.floor - 1] for point in points])
    keep = np.flatnonzero(excited & (weights > 0))
    if keep.size == 0:
        raise InputError("design.track", "the record excites none of the tracked points")
    feed = location[keep] @ dof_feed
    return (
        tuple(points[i].name for i in keep),
        location[keep] @ dof_rows,
        feed[:, 0] if model.n_inputs == 1 else feed,
        refs[:, keep],
        weights[keep] / (refs.shape[0] * mean_square[keep]),
    )


def plan_state_scales(building: PlanBuilding, scales: NDArray[np.float64]) -> NDArray[np.float64]:
    r"""The coupled model's state scales with each rotation's (displacement and velocity) divided by the
    floor's radius of gyration :math:`\sqrt{J/m}` [m]: a rotation of stroke / r moves the plan's edge about
    a stroke."""
    n = building.n_floors
    out = np.array(scales, dtype=float)
    masses = np.diag(building.mass)
    radius = np.sqrt(masses[2::3] / masses[0::3])
    out[2:n:3] /= radius
    out[n + 2 : 2 * n : 3] /= radius
    return out
