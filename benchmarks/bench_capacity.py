"""Capacity checks at the price of a few designs (issue 22, item 3): a design, a check and a placement comparison
of one problem side by side in one run, each against the design's time in the same run.

Usage::

    python benchmarks/bench_capacity.py [--repeats 3] [--problem problems/shear5_drift.toml]
        [--placements "4;5;4,5"] [--before TREE --before-repeats 1] [--out FILE.md]

Each measurement is its own subprocess (BLAS, OpenMP and Rayon on one thread, the tree's ``lsss_opt`` on
``PYTHONPATH``), interleaved: each repetition runs the design, the check and the placements once per tree.
``design`` is ``design_command`` at the problem's scale, ``check`` is ``check_capacity`` (default search, no
figures), ``placements`` is ``compare_placements`` of the placements given, ``report`` is the design and its
report (``design_figures`` and ``design_report_html``: what ``lsss-opt design --report`` adds). Times are the
worker's wall clock and CPU time (``time.process_time``: on a shared machine the ratios of CPU times are the
steadier); medians over repetitions, ratios to the same tree's design. ``--before`` runs another tree (e.g. a
``git worktree`` of an earlier commit) the same way, for the same numbers before and after.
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

MODES = ("design", "check", "placements", "report")


def _worker(mode: str, problem_path: str, placements: str) -> None:
    from lsss_opt import load_problem

    problem = load_problem(problem_path)
    import lsss_opt.design as design_module

    designs = [0]
    real = design_module.design_command

    def counted(*args, **kwargs):
        designs[0] += 1
        return real(*args, **kwargs)

    wall, cpu = time.perf_counter(), time.process_time()
    out: dict = {}
    if mode == "design":
        design = real(problem)
        out = {"status": design.status.value, "nrms_max": max(v for k, v in design.nrms.items() if k[0] == "x")}
    elif mode == "report":
        from lsss_opt.design import design_figures, design_report_html

        design = real(problem)
        figures = design_figures(design)
        page = design_report_html(design, problem, figures=figures)
        out = {"status": design.status.value, "figures": len(figures), "html_chars": len(page)}
    elif mode == "check":
        import lsss_opt.capacity._check as check_module
        from lsss_opt.capacity import check_capacity

        check_module.design_command = counted
        wall, cpu = time.perf_counter(), time.process_time()
        report = check_capacity(problem)
        out = {"max_scale": report.max_reproducible_scale, "stopped_by": report.stopped_by, "designs": designs[0]}
    else:
        import lsss_opt.capacity._check as check_module
        from lsss_opt.capacity import compare_placements, parse_placements

        check_module.design_command = counted
        wall, cpu = time.perf_counter(), time.process_time()
        comparison = compare_placements(problem, parse_placements(placements))
        out = {
            "max_scale": [p.report.max_reproducible_scale for p in comparison.placements],
            "designs": designs[0],
        }
    out.update(wall_s=time.perf_counter() - wall, cpu_s=time.process_time() - cpu)
    print(json.dumps(out))


def _run(tree: Path, mode: str, problem: str, placements: str) -> dict:
    result = subprocess.run(
        [sys.executable, __file__, "--worker", mode, problem, placements],
        capture_output=True,
        text=True,
        env={**os.environ, **SINGLE_THREAD, "PYTHONPATH": str(tree)},
        cwd=tree,
        timeout=3600,
        check=False,
    )
    if result.returncode != 0:
        raise RuntimeError(result.stderr)
    return json.loads(result.stdout.strip().splitlines()[-1])


def main() -> None:
    from bench_least_squares import _machine

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--problem", default=str(ROOT / "problems" / "shear5_drift.toml"))
    parser.add_argument("--placements", default="4;5;4,5")
    parser.add_argument("--modes", default=",".join(MODES))
    parser.add_argument("--before", help="another tree to run the same way (its lsss_opt on PYTHONPATH)")
    parser.add_argument("--before-repeats", type=int, default=1)
    parser.add_argument("--out")
    parser.add_argument("--worker", nargs=3, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.worker:
        _worker(*args.worker)
        return
    problem = str(Path(args.problem).resolve())
    modes = args.modes.split(",")
    trees = {"after": ROOT}
    if args.before:
        trees = {"before": Path(args.before).resolve(), **trees}
    runs: dict[tuple[str, str], list[dict]] = {}
    started = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    for repeat in range(args.repeats):
        for name, tree in trees.items():
            if name == "before" and repeat >= args.before_repeats:
                continue
            for mode in modes:
                summary = _run(tree, mode, problem, args.placements)
                runs.setdefault((name, mode), []).append(summary)
                print(f"repeat {repeat + 1}: {name:<6} {mode:<10} {json.dumps(summary)}", flush=True)
    command = " ".join(["python", "benchmarks/bench_capacity.py", *sys.argv[1:]])
    lines = [
        f"Machine: {_machine()}; load average at the end {os.getloadavg()[0]:.1f}; started {started}.",
        f"Command: `{command}`; medians of {args.repeats} (before: {args.before_repeats}).",
        "",
        "| tree | what | wall [s] | CPU [s] | CPU / design's CPU | wall / design's wall | designs | largest scale |"
        " stopped by |",
        "|---|---|---:|---:|---:|---:|---:|---|---|",
    ]
    for name in trees:
        base = runs.get((name, "design"))
        for mode in modes:
            rs = runs[(name, mode)]
            wall = statistics.median(r["wall_s"] for r in rs)
            cpu = statistics.median(r["cpu_s"] for r in rs)
            ratio_cpu = cpu / statistics.median(r["cpu_s"] for r in base) if base else float("nan")
            ratio_wall = wall / statistics.median(r["wall_s"] for r in base) if base else float("nan")
            last = rs[-1]
            best = last.get("max_scale", "")
            best = ", ".join(f"{b:.4g}" for b in best) if isinstance(best, list) else (f"{best:.4g}" if best else "")
            lines.append(
                f"| {name} | {mode} | {wall:.2f} | {cpu:.2f} | {ratio_cpu:.2f} | {ratio_wall:.2f}"
                f" | {last.get('designs', 1)} | {best} | {last.get('stopped_by', '')} |"
            )
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
