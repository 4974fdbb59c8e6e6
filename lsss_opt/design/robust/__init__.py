"""The robust design: one command for every plausible plant of the problem's ``[design.uncertainty]``.

Walk: :func:`design_robust` (``_design``) stacks every scenario's design QP (``_stacked``), solves the stack,
its reduced dual (``_reduced``) or the worst-case second-order cone program (``_socp``), refines between
samples scenario by scenario and verifies on every scenario; :class:`RobustSummary` (``_result``) holds the
scenarios' outcomes.
"""

from ._design import design_robust
from ._result import RobustSummary, ScenarioOutcome

__all__ = ["RobustSummary", "ScenarioOutcome", "design_robust"]
