"""Start-up time: ``import lsss_opt`` and ``lsss-opt --help``, against a bare interpreter and an older tree.

Usage::

    python benchmarks/bench_startup.py [--repeats 15] [--baseline DIR]

Each command runs ``--repeats`` times in a fresh interpreter, the commands interleaved so that all see the
same machine load; the table gives medians of the wall time. ``--baseline`` points at another checkout's
root (e.g. ``git archive <commit> | tar -x -C DIR``) to measure its package side by side. The import-time
column is the sum of ``python -X importtime -c "import lsss_opt"``'s self times (median over the repeats).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
#: Runs start here, not in a checkout: `python -c` puts the working folder first on sys.path.
NEUTRAL = tempfile.gettempdir()


def _wall(command: list[str], env: dict[str, str]) -> float:
    start = time.perf_counter()
    subprocess.run(command, env=env, cwd=NEUTRAL, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def _import_time(root: Path) -> float:
    env = {**os.environ, "PYTHONPATH": str(root)}
    result = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", "import lsss_opt"],
        env=env,
        cwd=NEUTRAL,
        capture_output=True,
        text=True,
    )
    total = 0
    for line in result.stderr.splitlines():
        if line.startswith("import time:") and "|" in line:
            self_time = line.split(":", 1)[1].split("|")[0].strip()
            if self_time.isdigit():
                total += int(self_time)
    return total / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--baseline", type=Path, help="root of another checkout to measure beside this one")
    args = parser.parse_args()
    trees = {"this tree": ROOT} | ({"baseline": args.baseline.resolve()} if args.baseline else {})
    commands: dict[str, tuple[list[str], dict[str, str]]] = {
        "python -c pass": ([sys.executable, "-c", "pass"], dict(os.environ))
    }
    for label, root in trees.items():
        env = {**os.environ, "PYTHONPATH": str(root)}
        commands[f"import lsss_opt ({label})"] = ([sys.executable, "-c", "import lsss_opt"], env)
        commands[f"lsss-opt --help ({label})"] = ([sys.executable, "-m", "lsss_opt.cli", "--help"], env)
    times: dict[str, list[float]] = {name: [] for name in commands}
    imports: dict[str, list[float]] = {label: [] for label in trees}
    for _ in range(args.repeats):
        for name, (command, env) in commands.items():
            times[name].append(_wall(command, env))
        for label, root in trees.items():
            imports[label].append(_import_time(root))
    machine = platform.processor() or platform.machine()
    print(f"machine: {machine}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"load average at the end: {', '.join(f'{x:.1f}' for x in os.getloadavg())}")
    print(f"medians of {args.repeats} runs, interleaved\n")
    print("| command | wall time [s] |")
    print("|---|---|")
    for name, values in times.items():
        print(f"| `{name}` | {statistics.median(values):.3f} |")
    print()
    print("| tree | `-X importtime` total for `import lsss_opt` [s] |")
    print("|---|---|")
    for label, values in imports.items():
        print(f"| {label} | {statistics.median(values):.3f} |")


if __name__ == "__main__":
    main()
