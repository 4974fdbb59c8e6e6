"""Dense Eq. 23 baseline against the sparse lifted solve, side by side.

Usage::

    python benchmarks/bench_least_squares.py [--sizes 1000,3000,6000] [--repeats 3] [--out FILE.md]

Each run is its own subprocess (so its peak memory is its own), dense and
sparse alternate within a repetition (so both see the same machine load), and
the table gives medians. The model is the paper's example (its building,
shaker and El Centro x 0.15), at 0.005 s so that N = 6,000 steps fits the
record; N is the number of steps kept.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def _systems(n_steps: int, time_step: float):
    from lsss_opt import load_problem, newmark_explicit, simulate

    problem = load_problem(ROOT / "problems" / "yu2005_elcentro.toml")
    record = problem.record.resampled(time_step)
    if record.n_samples < n_steps:
        raise SystemExit(f"record has {record.n_samples} samples at {time_step} s; asked for {n_steps}")
    building = problem.building
    base = newmark_explicit(building, -building.mass @ np.ones(building.n_floors), time_step)
    load = np.zeros(building.n_floors)
    load[problem.shaker_floor - 1] = -problem.shaker.moving_mass
    top = newmark_explicit(building, load, time_step)
    reference = simulate(base, np.concatenate([[0.0], record.acceleration[:n_steps]]))[1:]
    return top, reference


def _worker(method: str, n_steps: int, time_step: float, save: str | None) -> None:
    from lsss_opt import solve_dense, solve_sparse

    top, reference = _systems(n_steps, time_step)
    solve = solve_dense if method == "dense" else solve_sparse
    start = time.perf_counter()
    solution = solve(top, reference)
    total = time.perf_counter() - start
    if save:
        np.save(save, solution.shaker_input)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024  # Linux reports KiB
    print(
        json.dumps(
            {
                "build_s": solution.build_time,
                "solve_s": solution.solve_time,
                "total_s": total,
                "peak_rss_bytes": peak,
                "objective": solution.objective,
            }
        )
    )


def _run_one(method: str, n_steps: int, time_step: float, save: Path | None) -> dict:
    command = [sys.executable, __file__, "--worker", method, str(n_steps), str(time_step)]
    if save is not None:
        command += ["--save", str(save)]
    output = subprocess.run(command, capture_output=True, text=True, check=True)
    return json.loads(output.stdout.strip().splitlines()[-1])


def _machine() -> str:
    try:
        from threadpoolctl import threadpool_info

        blas = ", ".join(
            f"{i['internal_api']} {i.get('version')} ({i['num_threads']} threads)" for i in threadpool_info()
        )
    except ImportError:
        blas = "threadpoolctl not installed"
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}; {os.cpu_count()} cores; Python {platform.python_version()}; numpy {np.__version__}; "
        f"scipy {__import__('scipy').__version__}; BLAS: {blas}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", default="1000,3000,6000")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--time-step", type=float, default=0.005)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--worker", nargs=3, metavar=("METHOD", "N", "DT"), help=argparse.SUPPRESS)
    parser.add_argument("--save", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        _worker(args.worker[0], int(args.worker[1]), float(args.worker[2]), args.save)
        return
    sizes = [int(s) for s in args.sizes.split(",")]
    rows = []
    scratch = Path(os.environ.get("TMPDIR", "/tmp"))
    for n_steps in sizes:
        runs: dict[str, list[dict]] = {"dense": [], "sparse": []}
        for repeat in range(args.repeats):
            for method in ("dense", "sparse"):
                save = scratch / f"lsss_bench_{method}_{n_steps}.npy" if repeat == 0 else None
                result = _run_one(method, n_steps, args.time_step, save)
                runs[method].append(result)
                print(
                    f"N={n_steps} {method:6s} run {repeat + 1}/{args.repeats}: "
                    f"{result['total_s']:.3f} s, peak RSS {result['peak_rss_bytes'] / 2**20:.0f} MiB",
                    file=sys.stderr,
                    flush=True,
                )
        dense_u = np.load(scratch / f"lsss_bench_dense_{n_steps}.npy")
        sparse_u = np.load(scratch / f"lsss_bench_sparse_{n_steps}.npy")
        agreement = float(np.linalg.norm(sparse_u - dense_u) / np.linalg.norm(dense_u))
        dense_t = statistics.median(r["total_s"] for r in runs["dense"])
        sparse_t = statistics.median(r["total_s"] for r in runs["sparse"])
        rows.append(
            (
                n_steps,
                dense_t,
                max(r["peak_rss_bytes"] for r in runs["dense"]),
                sparse_t,
                max(r["peak_rss_bytes"] for r in runs["sparse"]),
                dense_t / sparse_t,
                agreement,
            )
        )
    lines = [
        f"Machine: {_machine()}",
        f"Command: python benchmarks/bench_least_squares.py --sizes {args.sizes} --repeats {args.repeats}"
        f" --time-step {args.time_step}",
        "",
        "| N steps | dense Eq. 23 median [s] | dense peak RSS [MiB] | sparse median [s] | sparse peak RSS [MiB]"
        " | speed-up | rel. difference of solutions |",
        "|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for n_steps, dense_t, dense_m, sparse_t, sparse_m, ratio, agreement in rows:
        lines.append(
            f"| {n_steps:,} | {dense_t:.3f} | {dense_m / 2**20:,.0f} | {sparse_t:.4f} | {sparse_m / 2**20:,.0f}"
            f" | {ratio:,.0f}x | {agreement:.1e} |"
        )
    text = "\n".join(lines)
    print(text)
    if args.out:
        args.out.write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
