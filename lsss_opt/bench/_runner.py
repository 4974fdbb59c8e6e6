"""Benchmark runs: one (instance, solver, profile) a subprocess, each in its own
time and memory limit, judged by our own verification, not by the solver."""

from __future__ import annotations

import json
import math
import os
import re
import resource
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..solvers import backend_infos
from ._instances import family_key, instance_scale, parse_instance

__all__ = ["COLUMNS", "DENSE", "PROFILES", "REFERENCE_PRIMAL", "TOLERANCES", "Run", "run_benchmark", "summarize"]

#: Largest relative objective gap to the best verified objective that counts as a success, by profile.
TOLERANCES = {"default": 1e-4, "high": 1e-6, "low": 1e-2}
#: Tolerance profiles, mapped onto each solver's own setting names: a backend's ``INFO.profiles``
#: (:func:`lsss_opt.solvers.backend_infos`); at ``"default"``, and where it has none, its defaults.
PROFILES: dict[str, dict[str, dict[str, Any]]] = {
    profile: {info.name: dict(info.profiles[profile]) for info in backend_infos() if profile in info.profiles}
    for profile in TOLERANCES
}
#: A run's point is accurate enough to set an instance's reference objective when its
#: largest scaled constraint violation (dynamics included) is below this.
REFERENCE_PRIMAL = 1e-8
#: Columns of results.csv, in order.
COLUMNS = (
    "instance", "solver", "profile", "n_steps", "n_stories", "csi", "limits", "status", "solver_status", "success",
    "verified", "binding_limits", "plant_verified", "build_time_s", "solve_time_s", "total_time_s", "iterations",
    "objective", "gap", "max_violation", "primal_residual", "peak_memory_mib", "time_limit_s", "message",
)  # fmt: skip


#: Name of the paper's dense Eq. 23 baseline among the benchmark's "solvers".
DENSE = "dense"


def _dense_baseline(problem: Any) -> dict[str, Any]:
    """The paper's least squares (Eq. 23) with the dense G at the instance's N:
    perfect actuation, no limits, so less than the QP does; timed beside it."""
    from ..least_squares import dense_memory_bytes, solve_dense
    from ..model import newmark_models, simulate

    base, top = newmark_models(
        problem.building,
        problem.design.time_step,
        shaker_floors=problem.shaker_floors,
        moving_masses=tuple(shaker.moving_mass for shaker in problem.shakers),
    )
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


def _identity(instance: str, solver: str, profile: str) -> dict[str, Any]:
    """The columns that name a run, read off the instance name."""
    parsed = parse_instance(instance)
    return {
        "instance": instance,
        "solver": solver,
        "profile": profile,
        "n_steps": parsed.n_steps,
        "n_stories": parsed.n_stories,
        "csi": parsed.csi,
        "limits": parsed.limits,
    }


def _worker(instance: str, solver: str, profile: str, problems_dir: str, scale_factor: str) -> dict[str, Any]:
    from ..design import DesignStatus, design_command
    from ._check import judge
    from ._instances import binding_limits, build_instance

    problem = build_instance(instance, Path(problems_dir), scale_factor=float(scale_factor) if scale_factor else None)
    common = _identity(instance, solver, profile)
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
    verified, utilization = judge(problem, design)
    violation = max(0.0, max(utilization.values()) - 1.0) if utilization else math.nan
    return {
        **common,
        "status": design.status.value,
        "solver_status": design.solver_status,
        "verified": verified,
        "binding_limits": binding_limits(utilization) if verified else "",
        "plant_verified": design.status is DesignStatus.VERIFIED,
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


@dataclass(frozen=True)
class Run:
    """One benchmark run: an instance, a solver (or :data:`DENSE`), a profile and its time limit [s]."""

    instance: str
    solver: str
    profile: str = "default"
    time_limit: float = 600.0


#: Environment variables that cap a run's threads (BLAS, OpenMP, and Rayon for Clarabel's faer).
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS")


def _run_one(run: Run, problems_dir: Path, scale_factor: float, memory_mib: int, threads: int) -> dict[str, Any]:
    factor = repr(scale_factor)
    command = [sys.executable, "-m", "lsss_opt.bench._runner", run.instance, run.solver, run.profile]
    command += [str(problems_dir), factor]
    base = _identity(run.instance, run.solver, run.profile)
    start = time.perf_counter()
    try:
        done = subprocess.run(
            command,
            capture_output=True,
            text=True,
            timeout=run.time_limit,
            preexec_fn=_limit_memory(memory_mib),
            env=os.environ | {name: str(threads) for name in _THREAD_VARIABLES},
        )
    except subprocess.TimeoutExpired:
        return {
            **base,
            "status": "time_limit",
            "total_time_s": run.time_limit,
            "message": f"killed after {run.time_limit:g} s",
        }
    if done.returncode != 0:
        last = done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit code {done.returncode}"
        status = "memory_limit" if "MemoryError" in done.stderr or "bad_alloc" in done.stderr else "crashed"
        return {**base, "status": status, "total_time_s": time.perf_counter() - start, "message": last[:300]}
    return json.loads(done.stdout.strip().splitlines()[-1])


def _instance_scales(
    runs: Sequence[Run], problems_dir: Path, cache: Path | None, say: Callable[[str], None]
) -> dict[str, float]:
    """The record scale of every family the runs need, from ``cache`` where known (and kept there)."""
    known: dict[str, float] = json.loads(cache.read_text()) if cache is not None and cache.exists() else {}
    for run in runs:
        key = family_key(run.instance)
        if key not in known:
            say(f"finding the record scale of {key}...")
            known[key] = instance_scale(run.instance, problems_dir, progress=say)
            if cache is not None:
                cache.write_text(json.dumps(known, indent=1) + "\n")
    return known


def run_benchmark(
    runs: Sequence[Run],
    *,
    problems_dir: Path,
    memory_mib: int = 8192,
    threads: int = 1,
    log: Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> list[dict[str, Any]]:
    """Every run in its own subprocess, time and memory limit; the judged rows of results.csv.

    Parameters
    ----------
    runs
        What to run, in order.
    problems_dir
        The project's ``problems/`` folder.
    memory_mib
        Address-space limit of each run [MiB].
    threads
        Threads a run may use (BLAS, OpenMP, Rayon): 1 gives every solver and the
        dense baseline the same single core.
    log
        A folder: each finished row is appended to ``runs.jsonl`` there and the
        record scales kept in ``instances.json``, so an interrupted benchmark
        resumes where it stopped (rows already there are not run again).
    progress
        Called with one line a run.
    """
    for run in runs:
        parse_instance(run.instance)
    say = progress or (lambda _line: None)
    journal = log / "runs.jsonl" if log is not None else None
    done: dict[tuple[str, str, str], dict[str, Any]] = {}
    if journal is not None and journal.exists():
        for line in journal.read_text().splitlines():
            row = json.loads(line)
            done[(row["instance"], row["solver"], row["profile"])] = row
        say(f"resuming: {len(done)} runs already in {journal}")
    scales = _instance_scales(runs, problems_dir, log / "instances.json" if log is not None else None, say)
    rows = []
    for number, run in enumerate(runs, start=1):
        key = (run.instance, run.solver, run.profile)
        if key in done:
            rows.append(done[key])
            continue
        row = _run_one(run, problems_dir, scales[family_key(run.instance)], memory_mib, threads)
        row["time_limit_s"] = run.time_limit
        rows.append(row)
        if journal is not None:
            with journal.open("a") as stream:
                stream.write(json.dumps(row) + "\n")
        seconds = float(row.get("total_time_s", math.nan) or math.nan)
        say(f"[{number}/{len(runs)}] {run.instance} {run.solver} {run.profile}: {row['status']} {seconds:.2f} s")
    return _judge(rows)


def _judge(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Gap to each instance's reference objective and success.

    The reference is the lowest objective among verified runs whose point
    satisfies every constraint (dynamics included) to :data:`REFERENCE_PRIMAL`;
    a looser point can undercut the true optimum by bending the dynamics, so
    success asks :math:`|\\text{gap}|` within the profile's tolerance.
    """
    best: dict[str, float] = {}
    fallback: dict[str, float] = {}
    for row in rows:
        objective = _float(row.get("objective"))
        if not (row.get("verified") and np.isfinite(objective)):
            continue
        instance = row["instance"]
        fallback[instance] = min(fallback.get(instance, math.inf), objective)
        if _float(row.get("primal_residual")) <= REFERENCE_PRIMAL:
            best[instance] = min(best.get(instance, math.inf), objective)
    judged = []
    for row in rows:
        reference = best.get(row["instance"], fallback.get(row["instance"]))
        objective = _float(row.get("objective"))
        gap = (
            (objective - reference) / max(abs(reference), 1e-300)
            if reference is not None and np.isfinite(objective)
            else math.nan
        )
        success = bool(row.get("verified")) and np.isfinite(gap) and abs(gap) <= TOLERANCES[row["profile"]]
        judged.append({**{column: row.get(column, "") for column in COLUMNS}, "gap": gap, "success": success})
    return judged


def _float(value: Any) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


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
        times = [
            float(row["solve_time_s"]) if row["success"] else _float(row.get("time_limit_s")) or time_limit
            for row in runs
        ]
        times = [time_limit if math.isnan(t) else t for t in times]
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
                "largest_n": max(int(r["n_steps"]) for r in runs),
                "success_rate": sum(bool(r["success"]) for r in runs) / len(runs),
                "shifted_geometric_mean_s": mean,
                "time_exponent": exponent,
            }
        )
    return summary


if __name__ == "__main__":
    print(json.dumps(_worker(*sys.argv[1:6])))
