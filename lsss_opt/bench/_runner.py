"""Benchmark runs: one (instance, solver, profile) a subprocess, each in its own
time and memory limit, judged by our own verification, not by the solver."""

from __future__ import annotations

import json
import math
import re
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["COLUMNS", "DENSE", "PROFILES", "TOLERANCES", "run_benchmark", "summarize"]

#: Tolerance profiles, mapped onto each solver's own setting names.
PROFILES: dict[str, dict[str, dict[str, Any]]] = {
    "default": {},
    "high": {
        "clarabel": {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10},
        "piqp": {"eps_abs": 1e-10, "eps_rel": 1e-10},
        "osqp": {"eps_abs": 1e-8, "eps_rel": 1e-8},
    },
    "low": {
        "clarabel": {"tol_gap_abs": 1e-5, "tol_gap_rel": 1e-5, "tol_feas": 1e-6},
        "piqp": {"eps_abs": 1e-5, "eps_rel": 1e-5},
        "osqp": {"eps_abs": 1e-4, "eps_rel": 1e-4},
    },
}
#: Largest relative objective gap to the best verified objective that counts as a success.
TOLERANCES = {"default": 1e-4, "high": 1e-6, "low": 1e-2}
#: Columns of results.csv, in order.
COLUMNS = (
    "instance", "solver", "profile", "n_steps", "n_stories", "csi", "limits", "status", "solver_status", "success",
    "verified", "build_time_s", "solve_time_s", "total_time_s", "iterations", "objective", "gap", "max_violation",
    "primal_residual", "peak_memory_mib", "message",
)  # fmt: skip


#: Name of the paper's dense Eq. 23 baseline among the benchmark's "solvers".
DENSE = "dense"


def _dense_baseline(problem: Any) -> dict[str, Any]:
    """The paper's least squares (Eq. 23) with the dense G at the instance's N:
    perfect actuation, no limits, so less than the QP does; timed beside it."""
    from ..discretize import newmark_explicit, simulate
    from ..least_squares import dense_memory_bytes, solve_dense

    building, dt = problem.building, problem.design.time_step
    base = newmark_explicit(building, -building.mass @ np.ones(building.n_floors), dt)
    load = np.zeros(building.n_floors)
    load[problem.shaker_floor - 1] = -problem.shaker.moving_mass
    top = newmark_explicit(building, load, dt)
    n_steps = problem.ground_motion.n_samples - 1
    if dense_memory_bytes(top, n_steps) > 12 * 2**30:
        return {
            "status": "too_large",
            "message": f"dense G would need {dense_memory_bytes(top, n_steps) / 2**30:.0f} GiB",
        }
    reference = simulate(base, np.concatenate([[0.0], problem.ground_motion.acceleration[:n_steps]]))[1:]
    solution = solve_dense(top, reference, max_bytes=12 * 2**30)
    return {
        "status": "solved",
        "solver_status": "lstsq",
        "build_time_s": solution.build_time,
        "solve_time_s": solution.solve_time,
        "message": "baseline: the paper's dense Eq. 23 (perfect actuation, no limits)",
    }


def _worker(instance: str, solver: str, profile: str, problems_dir: str) -> dict[str, Any]:
    from ..design import design_command
    from ._instances import build_instance, parse_instance

    parsed = parse_instance(instance)
    problem = build_instance(instance, Path(problems_dir))
    common = {
        "instance": instance,
        "solver": solver,
        "profile": profile,
        "n_steps": parsed.n_steps,
        "n_stories": parsed.n_stories,
        "csi": parsed.csi,
        "limits": parsed.limits,
    }
    if solver == DENSE:
        start = time.perf_counter()
        row = _dense_baseline(problem)
        return {
            **common,
            **row,
            "verified": False,
            "total_time_s": time.perf_counter() - start,
            "peak_memory_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        }
    settings = PROFILES[profile].get(solver, {})
    start = time.perf_counter()
    # scipy's direct KKT solve takes no inequalities: it solves the loose instances without their (inactive) limits.
    design = design_command(problem, solver=solver, enforce_limits=solver != "scipy", **settings)
    total = time.perf_counter() - start
    violation = max(0.0, max(design.utilization.values()) - 1.0) if design.utilization else math.nan
    return {
        **common,
        "status": design.status.value,
        "solver_status": design.solver_status,
        "verified": design.verified,
        "build_time_s": design.build_time,
        "solve_time_s": design.solve_time,
        "total_time_s": total,
        "iterations": design.iterations,
        "objective": design.objective,
        "max_violation": violation,
        "primal_residual": design.residuals.get("primal", math.nan),
        "peak_memory_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
        "message": design.message,
    }


def _limit_memory(megabytes: int) -> Callable[[], None]:
    def apply() -> None:
        limit = megabytes * 2**20
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    return apply


def _run_one(
    instance: str, solver: str, profile: str, problems_dir: Path, time_limit: float, memory_mib: int
) -> dict[str, Any]:
    command = [sys.executable, "-m", "lsss_opt.bench._runner", instance, solver, profile, str(problems_dir)]
    base = {"instance": instance, "solver": solver, "profile": profile}
    try:
        done = subprocess.run(
            command, capture_output=True, text=True, timeout=time_limit, preexec_fn=_limit_memory(memory_mib)
        )
    except subprocess.TimeoutExpired:
        return {**base, "status": "time_limit", "message": f"killed after {time_limit:g} s"}
    if done.returncode != 0:
        last = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit code {done.returncode}"
        status = "memory_limit" if "MemoryError" in done.stderr else "crashed"
        return {**base, "status": status, "message": last[:300]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def run_benchmark(
    instances: Sequence[str],
    solvers: Sequence[str],
    profiles: Sequence[str],
    *,
    problems_dir: Path,
    time_limit: float = 600.0,
    memory_mib: int = 8192,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Every (instance, solver, profile), each in its own subprocess; rows of results.csv."""
    from ._instances import parse_instance

    for name in instances:
        parse_instance(name)
    say = progress or (lambda _line: None)
    rows = []
    total = len(instances) * sum(1 if solver == DENSE else len(profiles) for solver in solvers)
    for instance in instances:
        for solver in solvers:
            for profile in profiles:
                if solver == DENSE and profile != "default":
                    continue
                row = _run_one(instance, solver, profile, problems_dir, time_limit, memory_mib)
                rows.append(row)
                seconds = row.get("total_time_s", math.nan)
                say(f"[{len(rows)}/{total}] {instance} {solver} {profile}: {row['status']} {seconds:.2f} s")
    return _judge(rows)


def _judge(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    best: dict[str, float] = {}
    for row in rows:
        if row.get("verified") and np.isfinite(row.get("objective", math.nan)):
            best[row["instance"]] = min(best.get(row["instance"], math.inf), row["objective"])
    judged = []
    for row in rows:
        reference = best.get(row["instance"])
        objective = row.get("objective", math.nan)
        gap = (
            (objective - reference) / max(abs(reference), 1e-300)
            if reference is not None and np.isfinite(objective)
            else math.nan
        )
        success = bool(row.get("verified")) and np.isfinite(gap) and gap <= TOLERANCES[row["profile"]]
        judged.append({**{column: row.get(column, "") for column in COLUMNS}, "gap": gap, "success": success})
    return judged


def summarize(rows: list[dict[str, Any]], *, shift: float = 1.0, time_limit: float = 600.0) -> list[dict[str, Any]]:
    """Per solver and profile: success rate, shifted geometric mean of solve time
    (qpbenchmark's: failures count at the time limit; shift stated), and the
    exponent of solve time against N: fitted on the successful runs of each
    instance family (same building, CSI and limits), the median over families."""
    summary = []
    keys = sorted({(row["solver"], row["profile"]) for row in rows})
    for solver, profile in keys:
        if solver == DENSE:
            continue  # a baseline of a smaller problem: timed, not judged
        runs = [row for row in rows if row["solver"] == solver and row["profile"] == profile]
        times = [float(row["solve_time_s"]) if row["success"] else time_limit for row in runs]
        mean = math.exp(sum(math.log(t + shift) for t in times) / len(times)) - shift
        good = [row for row in runs if row["success"] and float(row["solve_time_s"]) > 0]
        # Fit within each family (the instance name less its -n<N>): only N varies there.
        families: dict[str, list[dict[str, Any]]] = {}
        for row in good:
            families.setdefault(re.sub(r"-n\d+", "", str(row["instance"])), []).append(row)
        slopes = [
            float(
                np.polyfit(
                    np.log([int(r["n_steps"]) for r in family]), np.log([float(r["solve_time_s"]) for r in family]), 1
                )[0]
            )
            for family in families.values()
            if len({int(r["n_steps"]) for r in family}) >= 2
        ]
        exponent = float(np.median(slopes)) if slopes else math.nan
        summary.append(
            {
                "solver": solver,
                "profile": profile,
                "runs": len(runs),
                "success_rate": sum(bool(r["success"]) for r in runs) / len(runs),
                "shifted_geometric_mean_s": mean,
                "time_exponent": exponent,
            }
        )
    return summary


if __name__ == "__main__":
    print(json.dumps(_worker(*sys.argv[1:5])))
