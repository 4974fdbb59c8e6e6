"""A campaign on a LocalCluster against the same cases as single ``lsss-opt check`` runs.

3 buildings x 4 records x 1 placement: the 12 problem files are run one after the
other as ``lsss-opt check`` (what a user does without campaigns), then the campaign
file as ``lsss-opt campaign --workers 2``, in the same invocation, each a fresh
process as a user starts it. Both are single-threaded per process
(OPENBLAS/OMP/RAYON_NUM_THREADS=1). Prints a Markdown table and writes
``WORK/results.json``.

    python benchmarks/bench_campaign.py --work /tmp/bench-campaign
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import shutil
import subprocess
import sys
import time
from pathlib import Path

# Single-threaded BLAS in this process too (the in-process serial run), before numpy loads.
for _name in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "RAYON_NUM_THREADS"):
    os.environ.setdefault(_name, "1")

import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # this checkout's lsss_opt, as the subprocesses get it
DATA = ROOT / "problems" / "data"

BUILDINGS = {
    "three-story": ([60, 50, 40], [120, 100, 80], 0.04),
    "four-story": ([50, 50, 50, 40], [100, 90, 80, 70], 0.03),
    "five-story": ([50, 50, 50, 50, 50], [84, 84, 84, 84, 84], 0.03),
}
SCALES = "0.05,0.1,0.2,0.4"
DESIGN = 'time_step = "0.02 s"\nquiet_tail = "2 s"\n'


def _records(folder: Path) -> list[str]:
    """Four 8-s records: three windows of El Centro 1940 N-S and the start of Loma Prieta TRI000."""
    folder.mkdir(parents=True, exist_ok=True)
    table = np.loadtxt(DATA / "elcentro_1940_ns_g_dt0.02.txt")
    names = []
    for index, start in enumerate((0, 400, 800)):
        piece = table[start : start + 400].copy()
        piece[:, 0] -= piece[0, 0]
        name = f"elcentro-{index + 1}"
        np.savetxt(folder / f"{name}.txt", piece, fmt="%.6f")
        names.append(name)
    lines = (DATA / "RSN808_LOMAP_TRI000.AT2").read_text().splitlines()
    values = np.array([float(v) for line in lines[4:] for v in line.split()])[:1600]
    np.savetxt(folder / "lomaprieta-tri.txt", np.column_stack([np.arange(values.size) * 0.005, values]), fmt="%.8g")
    names.append("lomaprieta-tri")
    return names


def _building(name: str) -> str:
    masses, stiffnesses, damping = BUILDINGS[name]
    return (
        f'model = "shear"\nstory_masses = {masses}\nmass_unit = "t"\nstory_stiffnesses = {stiffnesses}\n'
        f'stiffness_unit = "MN/m"\ndamping = {damping}\n'
    )


def _record(name: str) -> str:
    return f'file = "records/{name}.txt"\nformat = "two-column"\nunit = "g"\nscale = 0.05\n'


def _write(work: Path) -> tuple[Path, dict[tuple[str, str], Path]]:
    records = _records(work / "records")
    problems = {}
    for building in BUILDINGS:
        for record in records:
            path = work / f"{building}__{record}.toml"
            path.write_text(
                f'title = "{building} x {record}"\n[building]\n{_building(building)}\n[ground_motion]\n'
                f'{_record(record)}\n[shaker]\npreset = "nees-ucla"\n\n[design]\n{DESIGN}',
                encoding="utf-8",
            )
            problems[(building, record)] = path
    parts = ['title = "benchmark campaign: 3 buildings x 4 records x 1 placement"\n']
    parts += [f'[[buildings]]\nname = "{b}"\n{_building(b)}' for b in BUILDINGS]
    parts += [f'[[records]]\nname = "{r}"\n{_record(r)}' for r in records]
    parts.append('[[placements]]\nname = "roof"\nshakers = [{ preset = "nees-ucla" }]\n')
    parts.append(f"[design]\n{DESIGN}\n[check]\nthreshold = 0.15\nscales = [{SCALES}]\n")
    campaign = work / "campaign.toml"
    campaign.write_text("\n".join(parts), encoding="utf-8")
    return campaign, problems


def _cli(*args: str) -> float:
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", RAYON_NUM_THREADS="1")
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "lsss_opt.cli", *args], capture_output=True, text=True, env=env)
    elapsed = time.perf_counter() - start
    if result.returncode != 0:
        raise SystemExit(f"lsss-opt {' '.join(args)} failed ({result.returncode}): {result.stderr[-2000:]}")
    return elapsed


def _external(work: Path, workers: int) -> tuple[str, list[subprocess.Popen]]:
    """A scheduler and workers on 127.0.0.1, each in its own session (so that the kernel's
    per-session CPU sharing, autogroup, treats them as separate jobs, as separate machines are)."""
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    address = f"tcp://127.0.0.1:{port}"
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", RAYON_NUM_THREADS="1")
    dask = str(Path(sys.executable).parent / "dask")
    log = (work / "dask.log").open("w")
    processes = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                                  stdout=log, stderr=log, env=env, start_new_session=True)]  # fmt: skip
    for _ in range(workers):
        processes.append(subprocess.Popen([dask, "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                           "--no-dashboard"], stdout=log, stderr=log, env=env,
                                          start_new_session=True))  # fmt: skip
    from dask.distributed import Client

    with Client(address, timeout="60s", set_as_default=False) as client:
        client.wait_for_workers(workers, timeout=120)
    return address, processes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--work", type=Path, required=True, help="scratch folder (emptied)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=1, help="in-process serial and campaign runs, alternated")
    parser.add_argument(
        "--external", action="store_true",
        help="run the campaign on 'dask scheduler' + N 'dask worker' processes, each in its own session",
    )  # fmt: skip
    parser.add_argument("--skip-cli", action="store_true", help="skip the 12 'lsss-opt check' runs")
    args = parser.parse_args()
    shutil.rmtree(args.work, ignore_errors=True)
    args.work.mkdir(parents=True)
    campaign, problems = _write(args.work)

    singles: dict[tuple[str, str], tuple[float, float | None]] = {}
    start = time.perf_counter()
    for key, path in problems.items() if not args.skip_cli else ():
        out = args.work / "checks" / path.stem
        seconds = _cli("check", str(path), "--out", str(out), "--scales", SCALES, "--threshold", "0.15")
        scale = json.loads((out / "capacity.json").read_text())["max_reproducible_scale"]
        singles[key] = (seconds, scale)
        print(f"check {path.stem}: {seconds:.1f} s, max_reproducible_scale {scale}", file=sys.stderr, flush=True)
    serial = time.perf_counter() - start
    # The same checks in this one process (imports paid once, no figures): the compute alone,
    # alternated with the campaign --repeats times so that both see the same machine load.
    from lsss_opt.capacity import check_capacity
    from lsss_opt.problem import load_problem

    scales = [float(s) for s in SCALES.split(",")]
    cluster = _external(args.work, args.workers) if args.external else None
    in_process_runs, campaign_runs, loads = [], [], []
    for repeat in range(args.repeats):
        start = time.perf_counter()
        for key, path in problems.items():
            report = check_capacity(load_problem(path), scales=scales, nrms_threshold=0.15)
            if args.skip_cli:
                singles[key] = (float("nan"), report.max_reproducible_scale)
            assert report.max_reproducible_scale == singles[key][1], key
        in_process_runs.append(time.perf_counter() - start)
        out = args.work / "campaign"
        shutil.rmtree(out, ignore_errors=True)
        where = ["--scheduler", cluster[0]] if args.external else ["--workers", str(args.workers)]
        campaign_runs.append(_cli("campaign", str(campaign), "--out", str(out), *where))
        loads.append(os.getloadavg()[0])
        print(f"repeat {repeat + 1}: in one process {in_process_runs[-1]:.1f} s, campaign {campaign_runs[-1]:.1f} s,"
              f" load {loads[-1]:.1f}", file=sys.stderr, flush=True)  # fmt: skip
    if cluster is not None:
        for process in cluster[1]:
            os.killpg(process.pid, 9)
            process.wait()
    in_process = float(np.median(in_process_runs))
    campaign_seconds = float(np.median(campaign_runs))
    with (args.work / "campaign" / "campaign.csv").open(newline="") as stream:
        rows = {(r["building"], r["record"]): r for r in csv.DictReader(stream)}
    differences = []
    for key, (_, scale) in singles.items():
        got = rows[key]["max_reproducible_scale"]
        value = float(got) if got else None
        differences.append(0.0 if value == scale else (abs(value - scale) if None not in (value, scale) else np.inf))
    in_worker = sum(float(r["seconds"]) for r in rows.values())
    result = {
        "machine": f"{platform.processor() or platform.machine()}; {os.cpu_count()} cores;"
        f" Python {platform.python_version()}",
        "cases": len(singles),
        "serial_check_runs_s": serial,
        "campaign_s": campaign_seconds,
        "ratio": campaign_seconds / serial if not args.skip_cli else None,
        "external": args.external,
        "serial_in_process_s": in_process,
        "ratio_to_in_process": campaign_seconds / in_process,
        "in_process_runs_s": in_process_runs,
        "campaign_runs_s": campaign_runs,
        "load_averages": loads,
        "sum_of_case_seconds_in_workers": in_worker,
        "identical_max_reproducible_scale": sum(d == 0.0 for d in differences),
        "largest_difference": max(differences),
        "per_case": {f"{b}__{r}": {"check_s": s, "scale": m, "campaign_scale": rows[(b, r)]["max_reproducible_scale"],
                                   "binding": rows[(b, r)]["binding_limit"]} for (b, r), (s, m) in singles.items()},
    }  # fmt: skip
    (args.work / "results.json").write_text(json.dumps(result, indent=2) + "\n")
    print(f"Machine: {result['machine']}; load average {os.getloadavg()[0]:.1f} at the end\n")
    print("| run | wall time [s] |\n|---|---:|")
    if not args.skip_cli:
        print(f"| 12 x `lsss-opt check` one after the other | {serial:.1f} |")
    mode = "--scheduler (external, a session a worker)" if args.external else f"--workers {args.workers}"
    print(f"| `lsss-opt campaign {mode}` (median of {args.repeats}) | {campaign_seconds:.1f} |")
    print(f"| the 12 checks one after the other in one process, no start-up or figures (median of {args.repeats})"
          f" | {in_process:.1f} |")  # fmt: skip
    if not args.skip_cli:
        print(f"| ratio campaign / `lsss-opt check` runs | {campaign_seconds / serial:.2f} |")
    print(f"| ratio campaign / checks in one process | {campaign_seconds / in_process:.2f} |")
    print(f"\nmax_reproducible_scale identical in {result['identical_max_reproducible_scale']} of {len(singles)} cases"
          f" (largest difference {result['largest_difference']:.3g}); sum of the cases' own seconds in the workers"
          f" {in_worker:.1f} s")  # fmt: skip


if __name__ == "__main__":
    main()
