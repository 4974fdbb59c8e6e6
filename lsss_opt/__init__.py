"""lsss_opt: shaker commands for the linear shaker seismic simulation (LSSS) test.

After Yu, Whang, Conte, Stewart and Wallace (2005), "Forced vibration testing of
buildings using the linear shaker seismic simulation (LSSS) testing method",
Earthquake Engng Struct. Dyn. 34:737-761. SI units throughout.

Importing the package imports none of its modules: each name below is imported
on first use (PEP 562), so ``import lsss_opt`` and ``lsss-opt --help`` start in
a fraction of a second, and cvxpy, matplotlib and pint load only for the work
that needs them. ``from lsss_opt import X`` works as usual.
"""

from __future__ import annotations

from ._lazy import lazy_attributes
from ._moved import install as _install_moved

# Not `from typing import TYPE_CHECKING`: typing alone costs a good part of this module's import time. Type
# checkers treat a constant of this name the same way.
TYPE_CHECKING = False

__version__ = "0.1.0"

_install_moved()  # old module paths keep working, with a DeprecationWarning (lsss_opt._moved)

#: Public name -> the module that defines it.
_EXPORTS: dict[str, str] = {
    "PAPER_TABLE2": "table2",
    "SHAKER_PRESETS": "shaker",
    "Building": "building",
    "CapacityReport": "capacity",
    "CommandDesign": "design",
    "DesignSettings": "problem",
    "DesignStatus": "design",
    "DiscreteSystem": "discretize",
    "GroundMotion": "ground_motion",
    "InputError": "errors",
    "LeastSquaresSolution": "least_squares",
    "LsssError": "errors",
    "OutputError": "errors",
    "ModalProperties": "building",
    "Recording": "recording",
    "Problem": "problem",
    "Shaker": "shaker",
    "Table2": "table2",
    "TransferFunctionResult": "transfer_function",
    "check_capacity": "capacity",
    "export_drive": "export",
    "design_command": "design",
    "exact_discretization": "discretize",
    "example_problem": "_resources",
    "example_problem_path": "_resources",
    "format_table2": "table2",
    "from_array": "ground_motion",
    "iterate_command": "design",
    "load_campaign": "campaign",
    "load_problem": "problem",
    "load_record": "ground_motion",
    "newmark_explicit": "discretize",
    "normalized_rms_error": "metrics",
    "read_recording": "recording",
    "reproduce_table2": "table2",
    "run_campaign": "campaign",
    "simulate": "discretize",
    "simulate_test": "lab",
    "solve_dense": "least_squares",
    "solve_sparse": "least_squares",
    "structural_state_space": "discretize",
    "transfer_function_filter": "transfer_function",
    "transfer_function_method": "transfer_function",
    "write_recording": "recording",
}

#: Modules and subpackages reachable as attributes (``lsss_opt.design``) without importing them first.
_MODULES = frozenset(
    {
        "bench",
        "building",
        "campaign",
        "capacity",
        "cli",
        "csi",
        "design",
        "discretize",
        "errors",
        "export",
        "ground_motion",
        "identify",
        "lab",
        "least_squares",
        "lifted",
        "model",
        "metrics",
        "problem",
        "recording",
        "shaker",
        "solvers",
        "table2",
        "transfer_function",
        "units",
    }
)

__all__ = [
    "PAPER_TABLE2",
    "SHAKER_PRESETS",
    "Building",
    "CapacityReport",
    "CommandDesign",
    "DesignSettings",
    "DesignStatus",
    "DiscreteSystem",
    "GroundMotion",
    "InputError",
    "LeastSquaresSolution",
    "LsssError",
    "ModalProperties",
    "OutputError",
    "Problem",
    "Recording",
    "Shaker",
    "Table2",
    "TransferFunctionResult",
    "check_capacity",
    "design_command",
    "exact_discretization",
    "example_problem",
    "example_problem_path",
    "export_drive",
    "format_table2",
    "from_array",
    "iterate_command",
    "load_campaign",
    "load_problem",
    "load_record",
    "newmark_explicit",
    "normalized_rms_error",
    "read_recording",
    "reproduce_table2",
    "run_campaign",
    "simulate",
    "simulate_test",
    "solve_dense",
    "solve_sparse",
    "structural_state_space",
    "transfer_function_filter",
    "transfer_function_method",
    "write_recording",
]


__getattr__, __dir__ = lazy_attributes(__name__, _EXPORTS, _MODULES)


if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names come from __getattr__
    from ._resources import example_problem, example_problem_path
    from .building import Building, ModalProperties
    from .campaign import load_campaign, run_campaign
    from .capacity import CapacityReport, check_capacity
    from .design import CommandDesign, DesignStatus, design_command, iterate_command
    from .discretize import DiscreteSystem, exact_discretization, newmark_explicit, simulate, structural_state_space
    from .errors import InputError, LsssError, OutputError
    from .export import export_drive
    from .ground_motion import GroundMotion, from_array, load_record
    from .lab import simulate_test
    from .least_squares import LeastSquaresSolution, solve_dense, solve_sparse
    from .metrics import normalized_rms_error
    from .problem import DesignSettings, Problem, load_problem
    from .recording import Recording, read_recording, write_recording
    from .shaker import SHAKER_PRESETS, Shaker
    from .table2 import PAPER_TABLE2, Table2, format_table2, reproduce_table2
    from .transfer_function import TransferFunctionResult, transfer_function_filter, transfer_function_method
