"""Solver benchmarking on the command-design problem family: which solver, how
fast, how accurate, and how it scales, with success judged by our own
verification (qpbenchmark's way: not by the solver's word)."""

from __future__ import annotations

from ._backends import benchmarked
from ._fuzz import FuzzCase, capacity_scale, fuzz_case, fuzz_family
from ._instances import Instance, build_instance, parse_instance
from ._plan import FAMILY, QUICK_INSTANCES, full_plan
from ._report import benchmark_figures, results_csv, results_markdown
from ._runner import COLUMNS, DENSE, PROFILES, REFERENCE_PRIMAL, TOLERANCES, Run, run_benchmark, summarize

__all__ = [
    "COLUMNS",
    "DENSE",
    "FAMILY",
    "PROFILES",
    "QUICK_INSTANCES",
    "REFERENCE_PRIMAL",
    "TOLERANCES",
    "FuzzCase",
    "Instance",
    "Run",
    "benchmark_figures",
    "benchmarked",
    "build_instance",
    "capacity_scale",
    "full_plan",
    "fuzz_case",
    "fuzz_family",
    "parse_instance",
    "results_csv",
    "results_markdown",
    "run_benchmark",
    "summarize",
]
