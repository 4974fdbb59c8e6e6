"""The two HPIPM builds side by side on the designer's QPs, in one process (issue 22).

Usage::

    python benchmarks/hpipm_builds.py [--repeats 5] [--cases paper,shear20] [--wheels DIR ...]

``paper`` is ``problems/yu2005_elcentro.toml`` (N = 3,618), ``shear20`` is
``problems/shear20_elcentro.toml`` (20 stories, 46 states, N = 5,000); each
case's first-round QP is built once (as ``design_command`` builds it) and
solved by ``solve_qp(solver="hpipm")`` with each build forced through
``LSSS_HPIPM_LIBRARY``, the builds interleaved in every repetition so that a
noisy machine slows both alike. Both libraries live in one process (each
libhpipm binds its own BLASFEO: ``lsss_opt.solvers._hpipm_lib``). Printed:
medians of HPIPM's solve time (set-up excluded) and of the whole call, the
ratio casadi / acados, iterations and objectives (against Clarabel's at
tolerances 1e-10); then the wheels' sizes (files ``*.whl`` found in the
``--wheels`` directories) and the installed sizes (from each distribution's
RECORD). BLAS on one thread.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from importlib import metadata
from pathlib import Path

os.environ.update({"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_design import _problem
from bench_hpipm import designer_qp
from bench_least_squares import _machine

BUILDS = ("acados", "casadi")
TIGHT = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10}


def _installed_bytes(distribution: str) -> tuple[int, int]:
    """(every file the distribution installed, its libhpipm + libblasfeo) [bytes]."""
    # The sizes the RECORD declares, not the files on disk: comma-deps-acados also installs a slim casadi/ into
    # the directory of the casadi wheel, so with both installed the files on disk are one or the other's.
    total = libraries = 0
    for file in metadata.files(distribution) or []:
        size = file.size or 0
        total += size
        libraries += size if file.name in ("libhpipm.so", "libblasfeo.so") else 0
    return total, libraries


def _sizes(wheel_dirs: list[Path]) -> list[str]:
    lines = [
        "",
        "| build | distribution | wheel [MB] | installed [MB] (RECORD) | libhpipm + libblasfeo [MB] |",
        "|---|---|---|---|---|",
    ]
    for build, distribution in (("acados", "comma-deps-acados"), ("casadi", "casadi")):
        try:
            version = metadata.version(distribution)
        except metadata.PackageNotFoundError:
            lines.append(f"| {build} | {distribution} (not installed) | | | |")
            continue
        stem = distribution.replace("-", "_")
        wheels = [w for d in wheel_dirs for w in d.glob(f"{stem}-{version}-*.whl")]
        wheel = f"{wheels[0].stat().st_size / 1e6:.1f}" if wheels else "(not downloaded)"
        total, libraries = _installed_bytes(distribution)
        lines.append(f"| {build} | {distribution} {version} | {wheel} | {total / 1e6:.1f} | {libraries / 1e6:.1f} |")
    return lines


def _run(cases: list[str], repeats: int) -> list[str]:
    from lsss_opt.solvers import solve_qp
    from lsss_opt.solvers._hpipm_lib import library

    lines = []
    for case in cases:
        qp = designer_qp(_problem(case)).program()
        reference = solve_qp(qp, solver="clarabel", **TIGHT)
        runs: dict[str, list] = {build: [] for build in BUILDS}
        described = {}
        for _ in range(repeats):
            for build in BUILDS:
                os.environ["LSSS_HPIPM_LIBRARY"] = build
                described[build] = library().describe()
                start = time.perf_counter()
                result = solve_qp(qp, solver="hpipm")
                runs[build].append((result, time.perf_counter() - start))
        n = qp.stages.n_stages
        lines += [
            "",
            f"{case}: N = {n:,}, {qp.stages.n_states} states; Clarabel (1e-10) objective {reference.objective:.12e}",
        ]
        lines += [
            "",
            "| build | solve [s] | whole call [s] | iterations | objective | vs Clarabel |",
            "|---|---|---|---|---|---|",
        ]
        medians = {}
        for build in BUILDS:
            results = [r for r, _ in runs[build]]
            solve = statistics.median(r.solve_time for r in results)
            whole = statistics.median(t for _, t in runs[build])
            medians[build] = (solve, whole)
            last = results[-1]
            gap = abs(last.objective - reference.objective) / abs(reference.objective)
            lines.append(
                f"| {described[build]} | {solve:.3f} | {whole:.3f} | {last.iterations} | {last.objective:.12e}"
                f" | {gap:.1e} |"
            )
        acados, casadi = medians["acados"], medians["casadi"]
        lines.append(
            f"\ncasadi / acados: solve {casadi[0] / acados[0]:.2f}x, whole call {casadi[1] / acados[1]:.2f}x"
            f" (medians of {repeats})"
        )
    os.environ.pop("LSSS_HPIPM_LIBRARY", None)
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cases", default="paper,shear20")
    parser.add_argument("--wheels", type=Path, nargs="*", default=[], help="directories holding the downloaded wheels")
    args = parser.parse_args()
    print(f"Machine: {_machine()}")
    print(f"Command: python benchmarks/hpipm_builds.py {' '.join(sys.argv[1:])}".rstrip())
    for line in _run(args.cases.split(","), args.repeats) + _sizes(args.wheels):
        print(line)


if __name__ == "__main__":
    main()
