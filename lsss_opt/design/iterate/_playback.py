"""The design model's playback of a command, for comparing with a measured run
(:mod:`.iterate`, :mod:`._plant_fit`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ...discretize import exact_discretization, simulate
from ...model import DesignModel
from ._measured import ANTI_ALIAS_FRACTION, ANTI_ALIAS_ORDER, lowpass

__all__ = ["RECORDED_FACTOR", "as_recorded", "fine_outputs", "model_outputs"]

#: Grid refinement of the model's playback compared with the recording.
RECORDED_FACTOR = 4


def model_outputs(model: DesignModel, command: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """The design model's outputs for a command at the samples (the QP's own discretisation)."""
    states = simulate(model.system, command)
    values = states @ model.output_matrix.T + command[:, None] * model.feedthrough[:, 0][None, :]
    return {name: values[:, index] for index, name in enumerate(model.output_names)}


def as_recorded(
    model: DesignModel,
    command: NDArray[np.float64],
    time_step: float,
    names: tuple[str, ...] | None = None,
) -> dict[str, NDArray[np.float64]]:
    """The model's outputs (``names``, default all) as the recording's channels are
    read: computed on a grid :data:`RECORDED_FACTOR` times finer (first-order hold,
    exact), low-passed like them, then taken at the samples.

    Compared with a measured channel this way, content above the design band
    is treated alike in both; compared with the model's samples, the
    acceleration's content above the design step's Nyquist frequency (the
    actuator's force steps) aliases into slow errors that integrate into
    displacement errors of a third of the target (tried on the paper's example).
    """
    names = model.output_names if names is None else names
    values = fine_outputs(model, command, time_step, names)
    values = lowpass(values, time_step / RECORDED_FACTOR, ANTI_ALIAS_FRACTION * 0.5 / time_step, ANTI_ALIAS_ORDER)
    return {name: values[::RECORDED_FACTOR, index] for index, name in enumerate(names)}


def fine_outputs(
    model: DesignModel, command: NDArray[np.float64], time_step: float, names: tuple[str, ...]
) -> NDArray[np.float64]:
    """The model's outputs ``names`` on a grid :data:`RECORDED_FACTOR` times finer than the
    samples (the command linearly interpolated, first-order hold, exact), unfiltered:
    (N x RECORDED_FACTOR + 1, len(names)) [SI]."""
    a, b = model.continuous  # type: ignore[misc]
    fine_step = time_step / RECORDED_FACTOR
    fine = exact_discretization(a, b, fine_step, hold="foh")
    n_steps = command.size - 1
    fine_command = np.interp(
        np.arange(n_steps * RECORDED_FACTOR + 1) * fine_step, np.arange(n_steps + 1) * time_step, command
    )
    states = simulate(fine, fine_command)
    rows = [model.output_names.index(name) for name in names]
    return states @ model.output_matrix[rows].T + fine_command[:, None] * model.feedthrough[rows, 0][None, :]
