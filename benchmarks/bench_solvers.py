"""The full solver benchmark (issue 5) on both cores: the plan of ``lsss-opt bench``
split into two halves run side by side, then one report.

Half A holds what the summary compares (Clarabel, PIQP and SciPy at the default
profile, the dense Eq. 23 baseline), in the plan's order; half B the high and
low profiles and the generic solvers (OSQP, the cvxpy backends). Every run is
single-threaded (BLAS, OpenMP, Rayon), so the two halves do not compete for a
core. The record scale of every family is found first, once, and shared.

    python benchmarks/bench_solvers.py --out benchmarks/results/solvers

writes DIR/results.csv, DIR/report.md and the plots through ``lsss-opt bench
--resume`` on the merged journal (nothing is run twice). Run it again with the
same --out to resume an interrupted benchmark.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

from lsss_opt._resources import problems_dir
from lsss_opt.bench import FAMILY, full_plan, run_benchmark
from lsss_opt.bench._instances import family_key, instance_scale
from lsss_opt.solvers import available_solvers

_MAIN_SOLVERS = ("clarabel", "piqp", "scipy", "dense")


def _half(name: str, out: Path) -> None:
    runs = full_plan(available_solvers())
    main = [r for r in runs if r.profile == "default" and r.solver in _MAIN_SOLVERS]
    part = main if name == "A" else [r for r in runs if r not in main]
    folder = out / f"half-{name}"
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "instances.json").write_text((out / "instances.json").read_text())
    run_benchmark(part, problems_dir=problems_dir(), log=folder, progress=lambda line: print(line, flush=True))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder for the results")
    parser.add_argument("--half", choices=("A", "B"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    out = Path(args.out)
    if args.half:
        _half(args.half, out)
        return 0
    out.mkdir(parents=True, exist_ok=True)
    cache = out / "instances.json"
    known = json.loads(cache.read_text()) if cache.exists() else {}
    for name in FAMILY:
        key = family_key(name)
        if key not in known:
            print(f"record scale of {key}...", flush=True)
            known[key] = instance_scale(name, problems_dir())
            cache.write_text(json.dumps(known, indent=1) + "\n")
    halves = [
        subprocess.Popen(
            [sys.executable, __file__, "--out", str(out), "--half", half],
            stdout=(out / f"half-{half}.log").open("a"),
            stderr=subprocess.STDOUT,
        )
        for half in ("A", "B")
    ]
    codes = [half.wait() for half in halves]
    if any(codes):
        print(f"a half failed (exit codes {codes}); see {out}/half-*.log", file=sys.stderr)
        return 1
    lines = []
    for half in ("A", "B"):
        journal = out / f"half-{half}" / "runs.jsonl"
        lines += journal.read_text().splitlines() if journal.exists() else []
    (out / "runs.jsonl").write_text("\n".join(lines) + "\n")
    return subprocess.call(["lsss-opt", "bench", "--out", str(out), "--resume"])


if __name__ == "__main__":
    raise SystemExit(main())
