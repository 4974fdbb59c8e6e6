"""The identification result and its files (identification.json, building.toml)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._frf import ForcedFit, FrequencyResponse
from ._plan import PlanLayout, mass_orthonormalized
from ._stabilization import StabilizationDiagram, mac_matrix

__all__ = ["ModalIdentification"]


@dataclass(frozen=True)
class ModalIdentification:
    """Modes identified from a recording.

    Attributes
    ----------
    kind : str
        ``"ambient"`` (output only, SSI-cov) or ``"forced"`` (shaker force known).
    floors : tuple of str
        Channel of each floor, bottom to roof (plan: every channel, in the layout's order).
    frequencies : ndarray
        Natural frequencies [Hz], ascending.
    damping_ratios : ndarray
        Modal damping ratios [-].
    mode_shapes : ndarray
        Floors x modes (plan: :attr:`dofs` x modes, the rz rows [kg^-1/2 m^-1]);
        mass-normalised [kg^-1/2] (:math:`\\Phi^T M \\Phi = I`) when
        :attr:`mass_normalized`, else unit largest component [-].
    mass_normalized : bool
        Whether the shapes are scaled to unit modal mass.
    frequency_std : ndarray
        Uncertainty of each frequency [Hz] (see :attr:`uncertainty_method`).
    damping_std : ndarray
        Uncertainty of each damping ratio [-].
    uncertainty_method : str
        How the two were found.
    n_requested : int or None
        Modes asked for (``--modes``); None for every stable mode.
    missing : tuple of str
        The modes asked for and not found, described.
    time_step : float
        Sampling step of the recording [s].
    duration : float
        Length of the recording [s].
    band : tuple of float
        Frequencies searched [Hz].
    diagram : StabilizationDiagram
        Poles of every model order (SSI-cov).
    spectra : tuple
        (frequencies [Hz], first singular value of the output PSD matrix [(m/s^2)^2/Hz],
        the same from the identified model or None).
    frf : FrequencyResponse or None
        H1 accelerances with coherence (forced).
    fit : ForcedFit or None
        The forced fit (poles, modal constants, residuals).
    shaker_floor : int or None
        1-based floor of the shaker (forced).
    masses : ndarray or None
        Floor masses given [kg].
    notes : tuple of str
        What the user should know (choices made, modes dropped and why).
    layout : PlanLayout or None
        A plan test's channels (floor, point, direction), masses, inertias and shaker; None for
        one channel a floor.
    """

    kind: str
    floors: tuple[str, ...]
    frequencies: NDArray[np.float64]
    damping_ratios: NDArray[np.float64]
    mode_shapes: NDArray[np.float64]
    mass_normalized: bool
    frequency_std: NDArray[np.float64]
    damping_std: NDArray[np.float64]
    uncertainty_method: str
    n_requested: int | None
    missing: tuple[str, ...]
    time_step: float
    duration: float
    band: tuple[float, float]
    diagram: StabilizationDiagram
    spectra: tuple[Any, ...]
    frf: FrequencyResponse | None = None
    fit: ForcedFit | None = None
    shaker_floor: int | None = None
    masses: NDArray[np.float64] | None = None
    notes: tuple[str, ...] = field(default=())
    layout: PlanLayout | None = None

    @property
    def dofs(self) -> tuple[str, ...]:
        """The rows of :attr:`mode_shapes`: the floors' channels, or in plan ``ux1, uy1, rz1, ...``."""
        return self.floors if self.layout is None else self.layout.dofs

    @property
    def n_modes(self) -> int:
        """Number of modes identified."""
        return int(self.frequencies.size)

    @property
    def complete(self) -> bool:
        """True unless fewer modes were found than asked for."""
        return not self.missing

    @property
    def mac(self) -> NDArray[np.float64]:
        """Auto-MAC of the identified shapes [-]."""
        return mac_matrix(self.mode_shapes, self.mode_shapes)

    @property
    def message(self) -> str:
        """One line: what was identified, or what is missing."""
        found = ", ".join(f"{f:.3f}" for f in self.frequencies)
        line = f"{self.kind}: {self.n_modes} mode(s) identified at {found} Hz"
        if self.missing:
            line += f"; asked for {self.n_requested}: missing " + "; ".join(self.missing)
        return line

    def to_dict(self) -> dict[str, Any]:
        """The content of identification.json (SI units, shapes row a floor, column a mode)."""
        return {
            "kind": self.kind,
            "n_modes": self.n_modes,
            "n_requested": self.n_requested,
            "complete": self.complete,
            "missing": list(self.missing),
            "floors": list(self.floors),
            "shaker_floor": self.shaker_floor,
            "frequencies_hz": self.frequencies.tolist(),
            "damping_ratios": self.damping_ratios.tolist(),
            "mode_shapes": self.mode_shapes.tolist(),
            "mass_normalized": self.mass_normalized,
            "mode_shape_unit": "kg^-1/2" if self.mass_normalized else "1 (largest component 1)",
            "masses_kg": None if self.masses is None else self.masses.tolist(),
            "frequency_std_hz": self.frequency_std.tolist(),
            "damping_std": self.damping_std.tolist(),
            "uncertainty_method": self.uncertainty_method,
            "mac": np.round(self.mac, 6).tolist(),
            "time_step_s": self.time_step,
            "duration_s": self.duration,
            "band_hz": list(self.band),
            "notes": list(self.notes),
            **({} if self.layout is None else {"dofs": list(self.dofs), "plan": self.layout.to_dict()}),
        }

    def building_table(self) -> dict[str, Any] | None:
        """The ``[building]`` table of a modal model, or None when there is none.

        A model needs mass-normalised shapes and one mode a floor (a square
        shape matrix defines the mass matrix, :math:`M = (\\Phi\\Phi^T)^{-1}`).
        """
        if not self.mass_normalized or self.n_modes != len(self.dofs):
            return None
        if self.layout is not None:
            return self._plan_table()
        return {
            "model": "modal",
            "frequencies": self.frequencies.tolist(),
            "mode_shapes": self.mode_shapes.tolist(),
            "damping": self.damping_ratios.tolist(),
            "mass_normalized_unit": "kg",
        }

    def _plan_table(self) -> dict[str, Any]:
        """A plan modal model: one row a DOF (``dofs``); with the floors' masses and inertias the shapes
        made orthonormal to diag(m, m, J) (:func:`~lsss_opt.identify.identified_building`), else
        ``mass_normalized_unit`` (the shapes define M)."""
        layout = self.layout
        table: dict[str, Any] = {"model": "modal", "dofs": list(self.dofs), "frequencies": self.frequencies.tolist()}
        shapes = self.mode_shapes
        if layout.mass_diagonal is not None:
            shapes, _ = mass_orthonormalized(shapes, layout.mass_diagonal)
        table.update({"mode_shapes": shapes.tolist(), "damping": self.damping_ratios.tolist()})
        if layout.mass_diagonal is not None:
            table.update({"masses": layout.masses.tolist(), "inertias": layout.inertias.tolist()})
        else:
            table["mass_normalized_unit"] = "kg"
        if layout.plan is not None:
            table["plan"] = list(layout.plan)
        return table
