"""The capacity curve below the scale where the unconstrained optimum reaches no limit (issue 22): those
points are the optimum scaled, not designs, and they are what a design there gives.

On the five-story problem of ``tests/test_building_limits.py`` (5 s of El Centro, the shaker's limits only):
the check with and without the shortcut finds the same largest reproducible scale and the same curve at the
scales it designs; at each scale it did not design, a design made there has no active limit, is verified, and
matches the point's NRMS and utilisations.
"""

from __future__ import annotations

import pytest
from test_building_limits import _write_problem

import lsss_opt.capacity._check as check_module
from lsss_opt.capacity import check_capacity
from lsss_opt.design import design_command
from lsss_opt.problem import load_problem


@pytest.mark.slow
def test_points_below_the_free_scale_are_the_designs_there(tmp_path, monkeypatch):
    problem = load_problem(_write_problem(tmp_path))
    lines: list[str] = []
    fast = check_capacity(problem, progress=lines.append)
    skipped = [line for line in lines if "the unconstrained optimum scaled" in line]
    assert skipped, "\n".join(lines)
    free_scales = [float(line.split("scale ")[1].split(":")[0]) for line in skipped]
    points = {point.scale: point for point in fast.capacity_curve}
    for scale in free_scales:
        point = points[scale]
        design = design_command(problem.at_scale(scale))
        assert design.verified and not design.active, (scale, design.message)
        nrms = max(value for key, value in design.nrms.items() if key.startswith("x"))
        assert point.nrms_max == pytest.approx(nrms, rel=1e-4)
        for key, value in design.utilization.items():
            assert point.utilization[key] == pytest.approx(value, abs=2e-3 * max(1.0, value)), key
        assert point.binding == () and point.source == "unconstrained optimum scaled"
    # Without the shortcut: every point designed, the same answer and the same designed points.
    monkeypatch.setattr(check_module, "_free_scale", lambda *_: None)
    slow = check_capacity(problem)
    assert slow.max_reproducible_scale == fast.max_reproducible_scale
    designed = {point.scale: point for point in slow.capacity_curve}
    for scale, point in points.items():
        if scale not in free_scales:
            assert point.nrms_max == pytest.approx(designed[scale].nrms_max, rel=1e-9), scale
    # The shortcut's curve adds only the optimum scaled (no design) to the designs the search makes.
    extra = set(points) - set(designed)
    assert extra and all(points[scale].source == "unconstrained optimum scaled" for scale in extra)
