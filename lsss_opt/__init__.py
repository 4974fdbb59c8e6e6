"""lsss_opt: shaker commands for the linear shaker seismic simulation (LSSS) test.

After Yu, Whang, Conte, Stewart and Wallace (2005), "Forced vibration testing of
buildings using the linear shaker seismic simulation (LSSS) testing method",
Earthquake Engng Struct. Dyn. 34:737-761. SI units throughout.
"""

from __future__ import annotations

from .building import Building, ModalProperties
from .capacity import CapacityReport, check_capacity
from .design import CommandDesign, DesignStatus, design_command
from .discretize import DiscreteSystem, exact_discretization, newmark_explicit, simulate, structural_state_space
from .errors import InputError, LsssError
from .ground_motion import GroundMotion, from_array, load_record
from .least_squares import LeastSquaresSolution, solve_dense, solve_sparse
from .metrics import normalized_rms_error
from .problem import DesignSettings, Problem, load_problem
from .shaker import SHAKER_PRESETS, Shaker
from .table2 import PAPER_TABLE2, Table2, format_table2, reproduce_table2
from .transfer_function import TransferFunctionResult, transfer_function_filter, transfer_function_method

__version__ = "0.1.0"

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
    "Problem",
    "Shaker",
    "Table2",
    "TransferFunctionResult",
    "check_capacity",
    "design_command",
    "exact_discretization",
    "example_problem",
    "format_table2",
    "from_array",
    "load_problem",
    "load_record",
    "newmark_explicit",
    "normalized_rms_error",
    "reproduce_table2",
    "simulate",
    "solve_dense",
    "solve_sparse",
    "structural_state_space",
    "transfer_function_filter",
    "transfer_function_method",
]

from ._resources import example_problem
