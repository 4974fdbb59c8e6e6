"""The trial-run iteration: the next command from a measured run.

Walk: :func:`iterate_command` (``_iterate``) reads the run's channels and checks the run (``_run``), aligns and
compares it with the model (``_steps``, ``_errors``, ``_measured``, ``_playback``), fits the plant to it
(``_plant_fit``), aims at the fitted building's response (``_target``), and updates the command on the design
pipeline (``_update``, ``_solve``, ``_peaks``); :class:`IterationResult` (``_result``) holds it, ``_report``
writes it.
"""

from ._iterate import (
    CONVERGED_TOLERANCE,
    DEFAULT_CHANGE_PENALTY,
    DEFAULT_CHANGE_SMOOTHING,
    iterate_command,
)
from ._report import iteration_html, iteration_json
from ._result import IterationResult, IterationStatus

__all__ = [
    "CONVERGED_TOLERANCE",
    "DEFAULT_CHANGE_PENALTY",
    "DEFAULT_CHANGE_SMOOTHING",
    "IterationResult",
    "IterationStatus",
    "iterate_command",
    "iteration_html",
    "iteration_json",
]
