"""The same 8 capacity checks serially in one process and on a LocalCluster of two workers.

2 two-story buildings x 4 records (4-s windows of El Centro 1940 N-S, restarted at 0, design
step 0.02 s, 1 s of quiet tail) x 1 placement (NEES@UCLA shaker on the roof), scales 0.1, 0.2,
0.4, threshold 0.15, clarabel. In one invocation: the 8 checks one after the other in this
process (:func:`lsss_opt.campaign.run_case`, what a script without Dask does; the lazy imports of
the first check included, as the workers pay theirs), then the campaign file on
``run_campaign(..., workers=2)`` (cluster start included). Prints both wall times, their ratio,
and whether every case's row (all columns but ``seconds``) is identical.

    python benchmarks/campaign_scaling.py --work /tmp/campaign-scaling

This process is single-threaded like the workers (OPENBLAS/OMP/MKL/RAYON_NUM_THREADS=1, set
before numpy loads) unless ``--blas-threads`` says otherwise: on two cores a serial process with
two BLAS threads is the other baseline a user has.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import shutil
import sys
import time
from pathlib import Path

if __name__ == "__main__":
    _threads = "1"
    if "--blas-threads" in sys.argv:
        _threads = sys.argv[sys.argv.index("--blas-threads") + 1]
    for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "RAYON_NUM_THREADS"):
        os.environ[_name] = _threads  # before numpy loads: read once, at import

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's lsss_opt
EL_CENTRO = ROOT / "problems" / "data" / "elcentro_1940_ns_g_dt0.02.txt"

BUILDINGS = {
    "soft": 'model = "shear"\nstory_masses = [50, 50]\nmass_unit = "t"\nstory_stiffnesses = [40, 40]\n'
    'stiffness_unit = "MN/m"\ndamping = 0.03\n',
    "stiff": 'model = "shear"\nstory_masses = [40, 60]\nmass_unit = "t"\nstory_stiffnesses = [90, 70]\n'
    'stiffness_unit = "MN/m"\ndamping = 0.04\n',
}
#: Starts of the record windows [samples of 0.02 s] and their length [samples].
WINDOWS, LENGTH = (0, 150, 300, 450), 300


def write_campaign(folder: Path) -> Path:
    """The records and ``campaign.toml`` of the 8 cases in ``folder``."""
    table = np.loadtxt(EL_CENTRO)
    (folder / "records").mkdir(parents=True, exist_ok=True)
    for index, start in enumerate(WINDOWS):
        piece = table[start : start + LENGTH].copy()
        piece[:, 0] -= piece[0, 0]
        np.savetxt(folder / "records" / f"elcentro-{index + 1}.txt", piece, fmt="%.6f")
    parts = ['title = "campaign scaling"\n']
    parts += [f'[[buildings]]\nname = "{name}"\n{text}' for name, text in BUILDINGS.items()]
    parts.append('[[records]]\nglob = "records/*.txt"\nformat = "two-column"\nunit = "g"\nscale = 0.1\n')
    parts.append('[[placements]]\nname = "roof"\nshakers = [{ preset = "nees-ucla" }]\n')
    parts.append('[design]\ntime_step = "0.02 s"\nquiet_tail = "1 s"\n')
    parts.append('[check]\nthreshold = 0.15\nscales = [0.1, 0.2, 0.4, 0.8]\nsolver = "clarabel"\n')
    path = folder / "campaign.toml"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


def _result(row: dict) -> dict:
    return {key: value for key, value in row.items() if key != "seconds"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--work", type=Path, default=Path("/tmp/campaign-scaling"))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--blas-threads", default="1", help="BLAS threads of this (serial) process")
    args = parser.parse_args()
    shutil.rmtree(args.work, ignore_errors=True)
    path = write_campaign(args.work)

    from lsss_opt.campaign import load_campaign, run_campaign, run_case

    campaign = load_campaign(path)
    assert len(campaign.cases) == 8 and all(case.problem is not None for case in campaign.cases)
    print(f"uptime before: {os.popen('uptime').read().strip()}")

    start, cpu = time.perf_counter(), time.process_time()
    serial = [run_case(case, campaign.check)["row"] for case in campaign.cases]
    serial_s, serial_cpu = time.perf_counter() - start, time.process_time() - cpu

    # The workers' CPU time: they are this process's children, waited for when the cluster closes.
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    start, cpu = time.perf_counter(), time.process_time()
    result = run_campaign(campaign, args.work / "out", workers=args.workers)
    cluster_s, client_cpu = time.perf_counter() - start, time.process_time() - cpu
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    workers_cpu = after.ru_utime + after.ru_stime - children.ru_utime - children.ru_stime
    print(f"uptime after:  {os.popen('uptime').read().strip()}")

    print(f"\nmachine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, numpy {np.__version__}; serial BLAS threads {args.blas_threads}")  # fmt: skip
    print("\n| case | max_reproducible_scale | binding | serial [s] | worker [s] |\n|---|---:|---|---:|---:|")
    for one, row in zip(serial, result.rows, strict=True):
        print(f"| {one['building']} x {one['record']} | {one['max_reproducible_scale']} | {one['binding_limit']} "
              f"| {one['seconds']:.2f} | {row['seconds']:.2f} |")  # fmt: skip
    same = [_result(one) == _result(row) for one, row in zip(serial, result.rows, strict=True)]
    own = sum(r["seconds"] for r in serial)
    print(f"\nserial in one process: {serial_s:.2f} s wall, {serial_cpu:.2f} s CPU (cases' own seconds {own:.2f})")
    work = sum(r["seconds"] for r in result.rows)
    print(f"LocalCluster({args.workers}): {cluster_s:.2f} s wall, CPU {workers_cpu:.2f} s in the workers (start-up"
          f" and imports included) + {client_cpu:.2f} s in this process (cases' own seconds {work:.2f})")  # fmt: skip
    print(f"speed-up serial / cluster: {serial_s / cluster_s:.2f}x")
    print(f"every case's result identical: {all(same)} ({sum(same)}/{len(same)})")


if __name__ == "__main__":
    main()
