"""A measured run against the model (:mod:`.iterate`): the run on the design
grid, its model error (floors integrated from their acceleration error), the
carried error of each tracking term, NRMS and the tracking objective."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ...metrics import floor_errors
from ...model import plan_nrms, tracked_points
from ...plan import is_plan
from ...problem import Problem
from ._measured import FLOW_CUTOFF, MeasuredRun, estimate_flow, integrate_error, resample_channels

__all__ = ["measured_run", "model_error", "nrms", "terms", "tracking_objective", "tracking_offsets"]


def measured_run(
    problem: Problem,
    recording: Any,
    mapping: dict[str, str],
    delay: float,
    estimated: bool,
    recorded: dict[str, NDArray[np.float64]],
) -> MeasuredRun:
    dt = problem.design.time_step
    n_steps = problem.ground_motion.n_samples - 1
    sampled = resample_channels(recording, mapping, delay, n_steps, dt)
    floors = {int(key[1:]): values for key, values in sampled.items() if key[0] == "a"}
    if "flow" in sampled:
        flow, source = sampled["flow"], f"measured (channel {mapping['flow']!r})"
    else:
        # Eq. 33 is linear: applied to the stroke and force errors it gives the flow
        # error, so the model keeps its own flow above the estimate's low-pass.
        stroke_error = sampled["stroke"] - recorded["stroke"]
        force_error = sampled["force"] - recorded["force"]
        flow = recorded["flow"] + estimate_flow(stroke_error, force_error, problem.shaker, dt)
        source = (
            "estimated: the model's flow plus Eq. 33 with the model's A, V, beta, k_le applied to the measured"
            " stroke and force errors (dQ = A d(dx_s)/dt + k_le dF + V/(4 beta A) d(dF)/dt, central differences"
            f" after a {FLOW_CUTOFF:g} Hz low-pass)"
        )
    return MeasuredRun(
        delay=delay,
        delay_estimated=estimated,
        floors=floors,
        stroke=sampled["stroke"],
        force=sampled["force"],
        flow=flow,
        flow_source=source,
        channels=dict(mapping),
    )


def model_error(
    run: MeasuredRun, outputs: dict[str, NDArray[np.float64]], n: int, dt: float, highpass: float
) -> dict[str, NDArray[np.float64]]:
    """Measured minus model, per output, at the run's level; floors integrated
    from their acceleration error (:func:`._measured.integrate_error`)."""
    error = {
        "stroke": run.stroke - outputs["stroke"],
        "force": run.force - outputs["force"],
        "flow": run.flow - outputs["flow"],
    }
    for floor, acceleration in run.floors.items():
        difference = acceleration - outputs[f"a{floor}"]
        velocity, displacement = integrate_error(difference, dt, highpass)
        error[f"a{floor}"] = difference
        error[f"v{floor}"] = velocity
        error[f"x{floor}"] = displacement
    return error


def tracking_offsets(
    names: Sequence[str], error: dict[str, NDArray[np.float64]], problem: Problem
) -> NDArray[np.float64]:
    """The carried error of each tracking term (N+1, n_t); zero for unmeasured floors."""
    n_samples = problem.ground_motion.n_samples
    zero = np.zeros(n_samples)

    def floor(kind: str, index: int) -> NDArray[np.float64]:
        return error.get(f"{kind}{index}", zero) if index > 0 else zero

    columns = []
    building = problem.building
    points = {point.name: point.row for point in tracked_points(problem)} if is_plan(building) else {}
    for name in names:
        if name in points:  # a plan point's displacement (ux4@c2): its location vector over the DOFs' errors
            row = points[name]
            columns.append(sum(row[j] * floor("x", j + 1) for j in np.flatnonzero(row)))
        elif name == "base_shear":
            k = np.ones(building.n_floors) @ building.stiffness
            c = np.ones(building.n_floors) @ building.damping
            columns.append(sum(k[i] * floor("x", i + 1) + c[i] * floor("v", i + 1) for i in range(building.n_floors)))
        elif name.startswith("drift"):
            i = int(name[5:])
            columns.append(floor("x", i) - floor("x", i - 1))
        else:
            columns.append(floor(name[0], int(name[1:])))
    return np.column_stack(columns)


def nrms(
    target_x: NDArray[np.float64],
    target_a: NDArray[np.float64],
    displacement: dict[int, NDArray[np.float64]],
    acceleration: dict[int, NDArray[np.float64]],
    *,
    problem: Problem | None = None,
) -> dict[str, float]:
    """Eq. 28 for the measured floors only (``x<i>`` then ``a<i>``); in plan with every DOF measured,
    each floor's worst tracked point and direction (:func:`lsss_opt.model.plan_nrms`)."""
    floors = sorted(displacement)
    if not floors:
        return {}
    if problem is not None and is_plan(problem.building) and floors == list(range(1, target_x.shape[1] + 1)):
        got_x = np.column_stack([displacement[f] for f in floors])
        got_a = np.column_stack([acceleration[f] for f in floors])
        return plan_nrms(problem, target_x[1:], got_x[1:], target_a[1:], got_a[1:])[0]
    columns = [floor - 1 for floor in floors]
    errors = floor_errors(
        target_x[1:, columns],
        np.column_stack([displacement[f] for f in floors])[1:],
        target_a[1:, columns],
        np.column_stack([acceleration[f] for f in floors])[1:],
    )
    # floor_errors numbers its columns 1..m: give them their floors back.
    out = {f"x{floor}": errors[f"x{i + 1}"] for i, floor in enumerate(floors)}
    out.update({f"a{floor}": errors[f"a{i + 1}"] for i, floor in enumerate(floors)})
    return out


def terms(tracked: Any, states: NDArray[np.float64], inputs: NDArray[np.float64]) -> NDArray[np.float64]:
    """The tracking terms' model values at steps 1..N (N, n_t)."""
    return states[1:] @ tracked.rows.T + inputs[1:, None] * tracked.feedthrough[None, :]


def tracking_objective(tracked: Any, terms: NDArray[np.float64]) -> float:
    """Weighted sum of squared normalised errors, the design's objective without regularisation."""
    return float(np.sum(tracked.weights * np.sum((terms - tracked.reference) ** 2, axis=0)))
