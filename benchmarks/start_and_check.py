"""Side by side, alternating: the whole process of ``lsss-opt design`` on the bundled example and of
``lsss-opt check`` on a five-story problem (5 s of El Centro, floor accelerations limited: the problem of
``tests/test_building_limits.py``), run from two source trees (two checkouts of this repository).

Usage: ``python benchmarks/start_and_check.py BEFORE_TREE AFTER_TREE [REPEATS]`` (run from outside both trees:
``python -m`` puts the working directory first on the path). Prints medians and ratios.
"""

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

roots = {"before": sys.argv[1], "after": sys.argv[2]}
problem_dir = tempfile.mkdtemp(prefix="lsss_speed_")
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import test_building_limits as t  # noqa: E402

accel = t._write_problem(Path(problem_dir), 'floor_acceleration = "0.8155 m/s**2"')
times = {(k, job): [] for k in roots for job in ("design", "check")}
design_work = {k: [] for k in roots}
for _repeat in range(int(sys.argv[3]) if len(sys.argv) > 3 else 3):
    for name, root in roots.items():
        env = {**os.environ, "PYTHONPATH": root, "OPENBLAS_NUM_THREADS": "1"}
        for job, args in (
            ("design", ["design", f"{root}/problems/yu2005_elcentro.toml"]),
            ("check", ["check", str(accel)]),
        ):
            out = f"{problem_dir}/{name}_{job}"
            start = time.perf_counter()
            run = subprocess.run(
                [sys.executable, "-m", "lsss_opt.cli", *args, "--out", out, "--quiet"],
                env=env,
                capture_output=True,
                text=True,
                cwd=root,
            )
            times[(name, job)].append(time.perf_counter() - start)
            assert run.returncode == 0, run.stderr
            if job == "design":
                d = json.load(open(f"{out}/design.json"))
                design_work[name].append(d["build_time_s"] + d["solve_time_s"] + d["verify_time_s"])
for job in ("design", "check"):
    b, a = (statistics.median(times[(k, job)]) for k in ("before", "after"))
    print(f"{job:7s} median wall before {b:6.2f} s  after {a:6.2f} s  ratio {b / a:.2f}x")
for k in roots:
    work = statistics.median(design_work[k])
    whole = statistics.median(times[(k, "design")])
    print(f"{k}: design build+solve+verify median {work:.3f} s; whole process / that = {whole / work:.1f}x")
