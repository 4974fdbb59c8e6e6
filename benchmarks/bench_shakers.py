"""Several shakers (issue 11, item 3): whole designs of the five-story building at N = 5,000, side by side.

Usage::

    python benchmarks/bench_shakers.py [--repeats 3] [--solvers hpipm,clarabel] [--out FILE.md]

Cases, all ``problems/shear5_two_shakers.toml`` (five stories, El Centro x 0.05, 0.01 s, N = 5,000):

- ``roof``: one NEES@UCLA shaker on the roof (22 states, one command);
- ``3,5``: two, on floors 3 and 5 (20 states, two commands).

Each run is ``design_command`` (build, every solve round, verification on the continuous coupled model) in its
own subprocess with BLAS, OpenMP and Rayon on one thread. Runs are interleaved (each repetition runs every case and
solver once); medians over repetitions, ratios to the one-shaker design with the same solver. The largest-floor
displacement NRMS and the largest utilisation are printed beside the times.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

SINGLE_THREAD = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "RAYON_NUM_THREADS": "1"}
os.environ.update(SINGLE_THREAD)  # before numpy loads BLAS, in this process as in the workers

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_least_squares import _machine  # noqa: E402

CASES = {"roof": (5,), "3,5": (3, 5)}


def _worker(case: str, solver: str) -> None:
    from lsss_opt import design_command, load_problem

    problem = load_problem(ROOT / "problems" / "shear5_two_shakers.toml")
    problem = problem.with_shakers(problem.shaker, CASES[case])
    start = time.perf_counter()
    design = design_command(problem, solver=solver)
    total = time.perf_counter() - start
    print(
        json.dumps(
            {
                "status": design.status.value,
                "n_steps": int(design.command.shape[0] - 1),
                "rounds": design.refinements + 1,
                "build_s": design.build_time,
                "solve_s": design.solve_time,
                "verify_s": design.verify_time,
                "total_s": total,
                "nrms_max": max(v for k, v in design.nrms.items() if k[0] == "x") if design.nrms else None,
                "utilization_max": max(design.utilization.values()) if design.utilization else None,
            }
        )
    )


def _run(case: str, solver: str) -> dict:
    result = subprocess.run(
        [sys.executable, __file__, "--worker", case, solver],
        capture_output=True,
        text=True,
        env={**os.environ, **SINGLE_THREAD, "PYTHONPATH": str(ROOT)},
        timeout=900,
        check=False,
    )
    if result.returncode != 0:
        raise RuntimeError(result.stderr)
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--solvers", default="hpipm,clarabel")
    parser.add_argument("--out")
    parser.add_argument("--worker", nargs=2, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        _worker(*args.worker)
        return
    solvers = args.solvers.split(",")
    runs: dict[tuple[str, str], list[dict]] = {}
    for repeat in range(args.repeats):
        for solver in solvers:
            for case in CASES:
                summary = _run(case, solver)
                runs.setdefault((case, solver), []).append(summary)
                print(f"repeat {repeat + 1}: {case:>5} {solver:<9} {summary['total_s']:.2f} s ({summary['status']})")
    lines = [
        f"Machine: {_machine()}; {args.repeats} repetitions, medians; command: `python benchmarks/bench_shakers.py"
        f" --repeats {args.repeats} --solvers {args.solvers}`.",
        "",
        "| shakers (floors) | solver | status | N | rounds | build [s] | solve [s] | verify [s] | total [s]"
        " | total / roof | largest floor NRMS | largest utilisation |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for solver in solvers:
        base = statistics.median(r["total_s"] for r in runs[("roof", solver)])
        for case in CASES:
            rs = runs[(case, solver)]

            def med(key: str, rs: list[dict] = rs) -> float:
                return statistics.median(r[key] for r in rs)

            last = rs[-1]
            lines.append(
                f"| {case} | {solver} | {last['status']} | {last['n_steps']:,} | {last['rounds']}"
                f" | {med('build_s'):.2f} | {med('solve_s'):.2f} | {med('verify_s'):.2f} | {med('total_s'):.2f}"
                f" | {med('total_s') / base:.2f}"
                f" | {last['nrms_max']:.4f} | {last['utilization_max']:.3f} |"
            )
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
