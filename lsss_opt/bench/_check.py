"""The benchmark's check of a CSI-off design against the model it was designed on.

The designer always verifies a command on the coupled (CSI) plant: that is
what a lab needs. A design made with CSI off (perfect actuation) can exceed a
limit there through no fault of the solver, so to judge the *solver* the
benchmark plays its moving-mass acceleration through the continuous
perfect-actuation model with ``scipy.signal.lsim`` on the designer's fine grid,
independently of the solver's own states.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from ..design import CommandDesign, DesignStatus
from ..design.verify import LIMIT_KEYS, PEAK_TOLERANCE
from ..model import perfect_actuation_model
from ..problem import Problem

__all__ = ["judge", "model_check"]


def model_check(problem: Problem, design: CommandDesign) -> tuple[bool, dict[str, float]]:
    r"""Fine-grid peaks of a perfect-actuation design on its own continuous model.

    The input is the moving mass's absolute acceleration, recovered from the
    predicted force (:math:`F = m_s \ddot x_{sa}`), first-order hold between
    samples, held after the end for the design's post-roll.

    Returns
    -------
    within, utilization
        Whether every peak is within its limit (to ``PEAK_TOLERANCE``), and each
        peak over its limit [-], keyed like :attr:`CommandDesign.utilization`.
    """
    model = perfect_actuation_model(problem)
    shaker, dt = problem.shaker, problem.design.time_step
    acceleration = np.asarray(design.predicted["force"]) / shaker.moving_mass
    fine = problem.design.fine_factor
    post_steps = int(np.ceil(problem.design.post_roll / dt))
    n_fine = (acceleration.size - 1 + post_steps) * fine + 1
    fine_time = np.arange(n_fine) * (dt / fine)
    fine_input = np.interp(fine_time, np.arange(acceleration.size) * dt, acceleration)
    a, b = model.continuous
    states = signal.lsim((a, b, np.eye(a.shape[0]), np.zeros((a.shape[0], 1))), fine_input, fine_time, interp=True)[2]
    limits = {"stroke": shaker.stroke, "force": shaker.force, "flow": shaker.flow}
    utilization = {}
    for name, limit in limits.items():
        index = model.output_names.index(name)
        trace = states @ model.output_matrix[index] + fine_input * model.feedthrough[index, 0]
        utilization[LIMIT_KEYS[name]] = float(np.max(np.abs(trace))) / limit
    within = all(value <= 1 + PEAK_TOLERANCE for value in utilization.values())
    return within, utilization


def judge(problem: Problem, design: CommandDesign) -> tuple[bool, dict[str, float]]:
    """Whether a design counts as verified for the benchmark, and its utilisation [-].

    CSI on: the designer's own verification on the coupled plant. CSI off: the
    solver's answer must be accurate (not ``inaccurate`` or a failure) and
    within every limit on the perfect-actuation model (:func:`model_check`);
    the coupled plant's verdict is reported beside it, not judged.
    """
    if problem.design.csi:
        return design.status is DesignStatus.VERIFIED, dict(design.utilization)
    if design.status not in (DesignStatus.VERIFIED, DesignStatus.LIMITS_EXCEEDED) or not design.predicted:
        return False, dict(design.utilization)
    return model_check(problem, design)
