"""results.csv, report.md and the plots of a benchmark."""

from __future__ import annotations

import csv
import io
import math
import os
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from ..solvers import backend_infos
from ..solvers.cvxpy_ import DISTRIBUTIONS as CVXPY_DISTRIBUTIONS
from ._runner import COLUMNS, DENSE, TOLERANCES

__all__ = ["benchmark_figures", "results_csv", "results_markdown"]


def results_csv(rows: list[dict[str, Any]]) -> str:
    """results.csv: one row a run, the fixed :data:`COLUMNS`."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(COLUMNS), lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({column: row.get(column, "") for column in COLUMNS})
    return buffer.getvalue()


def _versions() -> str:
    # every backend's package (its INFO.distribution), each once, after the core numerics
    native = [info.distribution for info in backend_infos() if not info.name.startswith("cvxpy:")]
    names = dict.fromkeys(["numpy", "scipy", *native, *CVXPY_DISTRIBUTIONS])
    found = []
    for name in names:
        try:
            found.append(f"{name} {metadata.version(name)}")
        except metadata.PackageNotFoundError:
            found.append(f"{name} (not installed)")
    return ", ".join(found)


def _machine() -> str:
    model = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                model = line.split(":", 1)[1].strip()
                break
        pages = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
        memory = f", {pages / 2**30:.0f} GiB"
    except (OSError, ValueError):
        memory = ""
    return f"{model}, {os.cpu_count()} cores{memory}, {platform.system()} {platform.release()}"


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
    dense_failed = [r for r in rows if r["solver"] == DENSE and r["status"] != "solved"]
    lines += [f"| {r['instance']} | {r['n_steps']} | {r['status']}: {r['message']} | | | |" for r in dense_failed]
    return lines


def _head_to_head(rows: list[dict[str, Any]], shift: float) -> list[str]:
    """Default profile, on the instances every solver ran: comparable means."""
    runs = [r for r in rows if r["profile"] == "default" and r["solver"] != DENSE]
    solvers = sorted({r["solver"] for r in runs})
    common = (
        set.intersection(*({r["instance"] for r in runs if r["solver"] == s} for s in solvers)) if solvers else set()
    )
    if len(solvers) < 2 or not common:
        return []
    lines = [
        "",
        f"Head to head, default profile, on the {len(common)} instances every solver ran"
        f" ({', '.join(sorted(common)[:3])}{', ...' if len(common) > 3 else ''}); failures at their time limit:",
        "",
        "| solver | success | shifted geometric mean of solve time [s] | median design time [s] |",
        "|---|---:|---:|---:|",
    ]
    for solver in solvers:
        mine = [r for r in runs if r["solver"] == solver and r["instance"] in common]
        times = [float(r["solve_time_s"]) if r["success"] else float(r.get("time_limit_s") or 600) for r in mine]
        mean = math.exp(sum(math.log(t + shift) for t in times) / len(times)) - shift
        totals = sorted(float(r["total_time_s"]) for r in mine if r["success"])
        median = f"{totals[len(totals) // 2]:.2f}" if totals else ""
        wins = sum(bool(r["success"]) for r in mine)
        lines.append(f"| {solver} | {wins}/{len(mine)} | {mean:.3f} | {median} |")
    return lines


def _failures(rows: list[dict[str, Any]]) -> list[str]:
    failed = [r for r in rows if r["solver"] != DENSE and not r["success"]]
    if not failed:
        return ["", "No run failed."]
    lines = [
        "",
        f"Every run that did not succeed ({len(failed)}), with its status:",
        "",
        "| instance | solver | profile | status | solver status | verified | gap | message |",
        "|---|---|---|---|---|---|---:|---|",
    ]
    for r in failed:
        lines.append(
            f"| {r['instance']} | {r['solver']} | {r['profile']} | {r['status']} | {r.get('solver_status', '')} |"
            f" {r.get('verified', '')} | {_number(r.get('gap'), '.1e')} | {str(r.get('message', ''))[:100]} |"
        )
    return lines


def results_markdown(
    rows: list[dict[str, Any]],
    summary: list[dict[str, Any]],
    *,
    command: str,
    shift: float,
    scales: dict[str, float] | None = None,
) -> str:
    """report.md: machine, versions, definitions, the summary, head to head,
    dense against sparse, failures, then every run."""
    from ._runner import REFERENCE_PRIMAL

    tolerances = ", ".join(f"{profile} {value:g}" for profile, value in TOLERANCES.items())
    lines = [
        "# Solver benchmark",
        "",
        f"Machine: {_machine()}; Python {platform.python_version()}.",
        f"Versions: {_versions()}.",
        f"Command: `{command}`",
        "",
        "- Success = the solver reports an optimum AND the command is verified within every limit on the designer's"
        " fine grid (CSI on: the coupled plant; CSI off: the perfect-actuation model it was designed on, by"
        f" `scipy.signal.lsim`) AND |objective gap| <= {tolerances} by profile.",
        "- Gap: relative to the lowest verified objective on the instance among runs whose point meets every"
        f" constraint, dynamics included, to {REFERENCE_PRIMAL:g} (a looser point can undercut the optimum by bending"
        " the dynamics).",
        f"- Shifted geometric mean of solve time, shift {shift:g} s, failures counted at their time limit"
        " (qpbenchmark's definition). Time exponent k of solve time ~ N^k: fitted on each instance family (building,"
        " CSI, limits), the median over families.",
        "- Loose: the record scaled so that the unconstrained optimum uses 0.1 of its most-used limit over the"
        " instance's horizon (limits in the QP, inactive). SciPy's direct KKT solve takes no inequalities: it runs"
        " on the loose instances only.",
        "- Binding: the record scaled until the second-most-used limit of the constrained design reaches 0.97 on the"
        " family's first 1,000 steps; `binding_limits` in results.csv shows what binds on each run.",
    ]
    if scales:
        lines.append(
            "- Record scale factors (over the file's 0.15), by binding family and loose instance: "
            + ", ".join(f"{key} x{value:.4g}" for key, value in sorted(scales.items()))
            + "."
        )
    lines += [
        "",
        "| solver | profile | runs | largest N | success rate | shifted geometric mean [s] | time ~ N^k, k |",
        "|---|---|---:|---:|---:|---:|---:|",
    ]
    for item in summary:
        exponent = "" if math.isnan(item["time_exponent"]) else f"{item['time_exponent']:.2f}"
        lines.append(
            f"| {item['solver']} | {item['profile']} | {item['runs']} | {item.get('largest_n', '')} |"
            f" {item['success_rate']:.0%} | {item['shifted_geometric_mean_s']:.3f} | {exponent} |"
        )
    lines += _head_to_head(rows, shift)
    speedups = _speedups(rows)
    if speedups:
        lines += ["", "Dense Eq. 23 baseline beside the QP design (default profile), same instance and N:", ""]
        lines += ["| instance | N | dense [s] | solver | QP design [s] | speed-up |", "|---|---:|---:|---|---:|---:|"]
        lines += speedups
    lines += _failures(rows)
    lines += [
        "",
        "Every run:",
        "",
        "| instance | solver | profile | status | success | binds | iterations | solve [s] | design [s] | gap |"
        " max violation | peak memory [MiB] |",
        "|---|---|---|---|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    for row in rows:
        lines.append(
            f"| {row['instance']} | {row['solver']} | {row['profile']} | {row['status']} | {row['success']} |"
            f" {row.get('binding_limits', '')} | {row.get('iterations', '')} |"
            f" {_number(row.get('solve_time_s'), '.3f')} | {_number(row.get('total_time_s'), '.2f')} |"
            f" {_number(row.get('gap'), '.1e')} | {_number(row.get('max_violation'), '.1e')} |"
            f" {_number(row.get('peak_memory_mib'), '.0f')} |"
        )
    return "\n".join(lines) + "\n"


def _building_order(building: str) -> tuple[int, int]:
    return (0, 3) if building == "paper" else (1, int(building.removeprefix("shear") or 0))


def benchmark_figures(rows: list[dict[str, Any]], summary: list[dict[str, Any]]) -> dict[str, bytes]:
    """Solve time against N (log-log, one line a solver) and success-rate bars, as PNG bytes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figures = {}
    buildings = sorted({str(r["instance"]).split("-")[0] for r in rows}, key=_building_order)
    figure, axes = plt.subplots(1, len(buildings), figsize=(3.6 * len(buildings), 4.2), squeeze=False, sharey=True)
    solvers = sorted({row["solver"] for row in rows})
    for axis, building in zip(axes[0], buildings, strict=True):
        for index, solver in enumerate(solvers):
            by_n: dict[int, list[float]] = {}
            for r in rows:
                if (
                    r["solver"] != solver
                    or r["profile"] != "default"
                    or not str(r["instance"]).startswith(building + "-")
                ):
                    continue
                if solver == DENSE and r["status"] == "solved":
                    seconds = float(r["build_time_s"]) + float(r["solve_time_s"])
                elif r["success"]:
                    seconds = float(r["solve_time_s"])
                else:
                    continue
                by_n.setdefault(int(r["n_steps"]), []).append(seconds)
            if by_n:
                steps = sorted(by_n)
                medians = [float(np.median(by_n[n])) for n in steps]
                style = "--s" if solver == DENSE else "o-"
                axis.loglog(steps, medians, style, label=solver, color="k" if solver == DENSE else f"C{index}")
        axis.set_title(building, fontsize=10)
        axis.set_xlabel("design steps N [-]")
        axis.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("solve time [s] (median over CSI on/off, loose/binding)")
    handles: dict[str, Any] = {}
    for axis in axes[0]:
        for handle, label in zip(*axis.get_legend_handles_labels(), strict=True):
            handles.setdefault(label, handle)
    figure.legend(list(handles.values()), list(handles), loc="lower center", ncol=min(len(handles), 6), fontsize=8)
    figure.suptitle("Solve time against horizon, default profile, successful runs (dense: build + solve)", fontsize=10)
    buffer = io.BytesIO()
    figure.tight_layout(rect=(0, 0.08, 1, 1))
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
