"""Solver benchmarking on the command-design problem family: which solver, how
fast, how accurate, and how it scales, with success judged by our own
verification (qpbenchmark's way: not by the solver's word)."""

from __future__ import annotations

import csv
import io
import math
import platform
from importlib import metadata
from typing import Any

from ._instances import Instance, build_instance, parse_instance
from ._runner import COLUMNS, DENSE, PROFILES, TOLERANCES, run_benchmark, summarize

__all__ = [
    "COLUMNS",
    "DENSE",
    "PROFILES",
    "QUICK_INSTANCES",
    "TOLERANCES",
    "Instance",
    "benchmark_figures",
    "build_instance",
    "parse_instance",
    "results_csv",
    "results_markdown",
    "run_benchmark",
    "summarize",
]

#: ``--quick``: small instances, under 3 minutes with the default solvers on 2 cores.
QUICK_INSTANCES = ("paper-n1000-csi-binding", "shear10-n1000-nocsi-loose")


def results_csv(rows: list[dict[str, Any]]) -> str:
    """results.csv: one row a run, the fixed :data:`COLUMNS`."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(COLUMNS), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({column: row.get(column, "") for column in COLUMNS})
    return buffer.getvalue()


def _versions() -> str:
    names = ("numpy", "scipy", "clarabel", "osqp", "piqp", "cvxpy", "scs")
    found = []
    for name in names:
        try:
            found.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            found.append(f"{name} (not installed)")
    return ", ".join(found)


def _number(value: Any, spec: str) -> str:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return ""
    return "" if math.isnan(number) else format(number, spec)


def _speedups(rows: list[dict[str, Any]]) -> list[str]:
    dense = {r["instance"]: r for r in rows if r["solver"] == DENSE and r["status"] == "solved"}
    lines = []
    for row in rows:
        baseline = dense.get(row["instance"])
        if baseline is None or row["solver"] == DENSE or row["profile"] != "default" or not row["success"]:
            continue
        dense_time = float(baseline["build_time_s"]) + float(baseline["solve_time_s"])
        design_time = float(row["total_time_s"])
        lines.append(
            f"| {row['instance']} | {row['n_steps']} | {dense_time:.2f} | {row['solver']} | {design_time:.2f} |"
            f" {dense_time / design_time:.1f}x |"
        )
    return lines


def results_markdown(rows: list[dict[str, Any]], summary: list[dict[str, Any]], *, command: str, shift: float) -> str:
    """report.md: machine, versions, the summary, then every run (failures included)."""
    tolerances = ", ".join(f"{profile} {value:g}" for profile, value in TOLERANCES.items())
    lines = [
        "# Solver benchmark",
        "",
        f"Machine: {platform.processor() or platform.machine()}, Python {platform.python_version()}; {_versions()}.",
        f"Command: `{command}`",
        "",
        "Success = optimum reported AND verified within every limit (fine grid) AND objective gap to the best verified"
        f" objective on the instance <= {tolerances} by profile. Shifted geometric mean of solve time with shift"
        f" {shift:g} s, failures counted at the time limit.",
        "",
        "| solver | profile | runs | success rate | shifted geometric mean [s] | time ~ N^k, k |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for item in summary:
        exponent = "" if math.isnan(item["time_exponent"]) else f"{item['time_exponent']:.2f}"
        lines.append(
            f"| {item['solver']} | {item['profile']} | {item['runs']} | {item['success_rate']:.0%} |"
            f" {item['shifted_geometric_mean_s']:.3f} | {exponent} |"
        )
    speedups = _speedups(rows)
    if speedups:
        lines += ["", "Dense Eq. 23 baseline beside the QP design (default profile), same instance and N:", ""]
        lines += ["| instance | N | dense [s] | solver | QP design [s] | speed-up |", "|---|---:|---:|---|---:|---:|"]
        lines += speedups
    lines += [
        "",
        "| instance | solver | profile | status | success | solve [s] | gap | max violation | message |",
        "|---|---|---|---|---|---:|---:|---:|---|",
    ]
    for row in rows:
        lines.append(
            f"| {row['instance']} | {row['solver']} | {row['profile']} | {row['status']} | {row['success']} |"
            f" {_number(row.get('solve_time_s'), '.3f')} | {_number(row.get('gap'), '.1e')} |"
            f" {_number(row.get('max_violation'), '.1e')} | {str(row.get('message', ''))[:80]} |"
        )
    return "\n".join(lines) + "\n"


def benchmark_figures(rows: list[dict[str, Any]], summary: list[dict[str, Any]]) -> dict[str, bytes]:
    """Solve time against N (log-log, one line a solver) and success-rate bars, as PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = {}
    figure, axis = plt.subplots(figsize=(8, 5))
    for solver in sorted({row["solver"] for row in rows}):
        good = sorted(
            (int(r["n_steps"]), float(r["solve_time_s"]))
            for r in rows
            if r["solver"] == solver and r["success"] and r["profile"] == "default"
        )
        if good:
            axis.loglog(*zip(*good, strict=True), "o-", label=solver)
    axis.set_xlabel("design steps N [-]")
    axis.set_ylabel("solve time [s]")
    axis.set_title("Solve time against horizon (default profile, successful runs)")
    axis.grid(True, which="both", alpha=0.3)
    axis.legend(fontsize=8)
    buffer = io.BytesIO()
    figure.tight_layout()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    figures["solve_time_vs_n.png"] = buffer.getvalue()
    figure, axis = plt.subplots(figsize=(8, 4.5))
    labels = [f"{s['solver']}\n{s['profile']}" for s in summary]
    axis.bar(range(len(summary)), [100 * s["success_rate"] for s in summary])
    axis.set_xticks(range(len(summary)), labels, fontsize=7)
    axis.set_ylabel("success rate [%]")
    axis.set_title("Success rate by solver and profile")
    buffer = io.BytesIO()
    figure.tight_layout()
    figure.savefig(buffer, format="png", dpi=110)
    plt.close(figure)
    figures["success_rate.png"] = buffer.getvalue()
    return figures
