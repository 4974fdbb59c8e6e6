"""The whole design (``design_command``) of ``bench_design.py``'s cases with two source trees, side by side.

Usage::

    python benchmarks/design_side_by_side.py BEFORE_TREE [CASES] [REPEATS]

e.g. ``git worktree add --detach /tmp/before 6cd52a8`` then
``python benchmarks/design_side_by_side.py /tmp/before paper,shear20,paper-50k 3``: each run is its own
subprocess (its peak RSS its own), the trees alternate within every repetition (N = 50,000 one repetition
fewer), BLAS, OpenMP and Rayon on one thread; medians of the wall clock and of the design's own build / solve /
verify times, the peak RSS and the largest displacement NRMS (the same in both trees where the commands agree).
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

WORKER = r"""
import json, resource, sys, time
sys.path.insert(0, sys.argv[2])
from bench_design import _problem
from lsss_opt.design import design_command
problem = _problem(sys.argv[1])
start, cpu = time.perf_counter(), time.process_time()
design = design_command(problem)
wall, cpu = time.perf_counter() - start, time.process_time() - cpu
print(json.dumps({
    "wall": wall, "cpu": cpu, "status": design.status.value,
    "rss": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
    "build": design.build_time, "solve": design.solve_time, "verify": design.verify_time,
    "nrms": max(value for key, value in design.nrms.items() if key.startswith("x")),
}))
"""


def _median(runs: list[dict], key: str) -> float:
    return statistics.median(run[key] for run in runs)


def main() -> int:
    if len(sys.argv) < 2:
        print(__doc__)
        return 2
    trees = {"before": sys.argv[1], "after": str(ROOT)}
    cases = (sys.argv[2] if len(sys.argv) > 2 else "paper,shear20,paper-50k").split(",")
    repeats = int(sys.argv[3]) if len(sys.argv) > 3 else 3
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", RAYON_NUM_THREADS="1")
    results: dict[tuple[str, str], list[dict]] = {}
    for case in cases:
        for repeat in range(repeats if case != "paper-50k" else max(1, repeats - 1)):
            for name, tree in trees.items():
                command = [sys.executable, "-c", WORKER, case, str(ROOT / "benchmarks")]
                done = subprocess.run(
                    command, env=dict(env, PYTHONPATH=tree), cwd=tree, capture_output=True, text=True, check=False
                )
                lines = [text for text in done.stdout.splitlines() if text.startswith("{")]
                if not lines:
                    print(done.stderr[-800:])
                    continue
                run = json.loads(lines[-1])
                results.setdefault((case, name), []).append(run)
                print(case, name, repeat, run, flush=True)
    print("| case | tree | median wall [s] | median CPU [s] | build / solve / verify [s] | peak RSS [MiB] | max NRMS |")
    print("|---|---|---:|---:|---|---:|---:|")
    for (case, name), runs in results.items():
        parts = " / ".join(f"{_median(runs, key):.2f}" for key in ("build", "solve", "verify"))
        peak = max(run["rss"] for run in runs)
        print(
            f"| {case} | {name} | {_median(runs, 'wall'):.2f} | {_median(runs, 'cpu'):.2f} | {parts} | {peak:.0f}"
            f" | {runs[0]['nrms']:.4f} |"
        )
    for case in cases:
        before, after = results.get((case, "before")), results.get((case, "after"))
        if before and after:
            print(f"{case}: after / before wall {_median(after, 'wall') / _median(before, 'wall'):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
