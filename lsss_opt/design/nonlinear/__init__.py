"""Commands for buildings that yield: sequential convex programming on the trajectory linearisation of
the coupled nonlinear model (:func:`design_nonlinear`, :class:`NonlinearDesign`)."""

from __future__ import annotations

from ._design import EXTRAPOLATION_RATIO, design_nonlinear
from ._result import NonlinearDesign, ScpStep

__all__ = ["EXTRAPOLATION_RATIO", "NonlinearDesign", "ScpStep", "design_nonlinear"]
