"""System identification of a building from measured records (issue 9, item 3).

Two tests a lab runs before the earthquake test:

- **ambient** (output only): covariance-driven stochastic subspace identification
  (SSI-cov) over model orders, stable poles chosen automatically on the
  stabilisation diagram; shapes mass-normalised with floor masses the user gives;
- **forced** (shaker force known): H1 FRFs with coherence, a modal fit of the
  whole record in the frequency domain, shapes mass-normalised from the
  driving point (no masses needed).

::

    from lsss_opt.identify import identify
    from lsss_opt.recording import read_recording
    result = identify(read_recording("forced.csv"), kind="forced", floors=["a1", "a2", "a3"], force="force")
    result.frequencies, result.damping_ratios, result.mode_shapes   # Hz, -, kg^-1/2
    write_identification(result, "identified")   # building.toml, identification.json, report.html

In plan (issue 20): accelerometers at two or more points a floor, each naming its floor, point and
direction; the floors' (ux, uy, rz) by least squares, and a plan building to design on::

    layout = plan_layout(channels, masses="60 t", plan=["20 m", "12 m"])   # [{name, floor, at, direction}]
    result = identify(recording, kind="ambient", layout=layout)           # shapes over ux1, uy1, rz1, ...
    building, notes = identified_building(result)                          # a lsss_opt.plan.PlanBuilding
"""

from __future__ import annotations

from .._lazy import lazy_attributes

TYPE_CHECKING = False  # typing's costs import time; type checkers read this constant alike

_EXPORTS: dict[str, str] = {
    "ForcedFit": "_frf",
    "FrequencyResponse": "_frf",
    "ModalIdentification": "_result",
    "PlanChannel": "_plan",
    "PlanLayout": "_plan",
    "building_toml": "_output",
    "StabilityCriteria": "_stabilization",
    "StabilizationDiagram": "_stabilization",
    "identify": "_identify",
    "identify_ambient": "_identify",
    "identify_forced": "_identify",
    "identified_building": "_model",
    "mac_matrix": "_stabilization",
    "plan_layout": "_plan",
    "write_identification": "_output",
}

__all__ = [
    "ForcedFit",
    "FrequencyResponse",
    "ModalIdentification",
    "PlanChannel",
    "PlanLayout",
    "StabilityCriteria",
    "StabilizationDiagram",
    "building_toml",
    "identified_building",
    "identify",
    "identify_ambient",
    "identify_forced",
    "mac_matrix",
    "plan_layout",
    "write_identification",
]

__getattr__, __dir__ = lazy_attributes(__name__, _EXPORTS)

if TYPE_CHECKING:
    from ._frf import ForcedFit, FrequencyResponse
    from ._identify import identify, identify_ambient, identify_forced
    from ._model import identified_building
    from ._output import building_toml, write_identification
    from ._plan import PlanChannel, PlanLayout, plan_layout
    from ._result import ModalIdentification
    from ._stabilization import StabilityCriteria, StabilizationDiagram, mac_matrix
