"""Speed of the virtual lab and of the recording files.

Usage::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 python benchmarks/bench_lab.py [--repeats 3] [--out FILE.md]

Cases (a 12-story shear building, 40 t and 80 MN/m a story, 2 % damping, the
NEES@UCLA shaker on the roof): 10 minutes of ambient ground noise at 200 Hz
(the building alone, then with the shaker mounted), 3 minutes of band-limited
random shaker command (no valve delay; then a 1.5 ms delay, simulated as a true
delay), and the same forced test played by ``scipy.signal.lsim`` on the
coupled model on the same fine grid, side by side; then writing and reading
10 minutes of 12 channels at 200 Hz in each file format. Medians of the repeats.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy
import scipy.signal as signal

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lsss_opt import Building, Shaker  # noqa: E402
from lsss_opt.csi import coupled_model  # noqa: E402
from lsss_opt.lab import Ambient, Plant, ShakerRandom, simulate_test  # noqa: E402
from lsss_opt.recording import Recording, read_recording, write_recording  # noqa: E402


def _timed(function) -> float:
    start = time.perf_counter()
    function()
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", help="also write the table to this file")
    args = parser.parse_args()
    building = Building.from_shear([40e3] * 12, [80e6] * 12, 0.02)
    shaker = Shaker.preset("nees-ucla")
    plant = Plant(building, shaker)
    delayed = Plant(building, shaker.with_values(delay=0.0015))
    ambient = Ambient(ground_rms=0.01, band=(0.2, 30.0))
    forced = ShakerRandom(level=1e-4, band=(0.5, 25.0))
    # The lab's fine grid for the forced test at 200 Hz: 1/(20 * 25 Hz) -> a fifth of the recorder's step.
    fine_step = 1 / 200 / 5
    model = coupled_model(building, shaker, shaker_floor=12)
    fine = np.arange(round(180 / fine_step)) * fine_step
    command = 1e-4 * np.sin(2 * np.pi * 3.0 * fine)
    rng = np.random.default_rng(0)
    data = rng.standard_normal((120_000, 12)) * 0.01
    recording = Recording(time_step=0.005, names=tuple(f"a{i}" for i in range(1, 13)), units=("m/s^2",) * 12, data=data)
    folder = Path(tempfile.mkdtemp())
    cases = {
        "lab: ambient 600 s, 200 Hz, building alone": lambda: simulate_test(
            plant, ambient, duration=600, rate=200, noise=0.03, seed=1
        ),
        "lab: ambient 600 s, 200 Hz, shaker mounted": lambda: simulate_test(
            plant, Ambient(ground_rms=0.01, band=(0.2, 30.0), with_shaker=True), duration=600, noise=0.03, seed=1
        ),
        "lab: forced random 180 s, 200 Hz": lambda: simulate_test(plant, forced, duration=180, noise=0.03, seed=2),
        "lsim of the coupled model, same 180 s fine grid": lambda: signal.lsim(
            model.state_space(), command, fine, interp=True
        ),
        "lab: forced random 180 s, 200 Hz, 1.5 ms valve delay": lambda: simulate_test(
            delayed, forced, duration=180, noise=0.03, seed=2
        ),
    }
    for suffix in ("csv", "rsp", "mat"):
        path = folder / f"rec.{suffix}"
        cases[f"write 600 s x 12 channels, .{suffix}"] = lambda path=path: write_recording(recording, path)
        cases[f"read 600 s x 12 channels, .{suffix}"] = lambda path=path: read_recording(path)
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.repeats):
        for name, case in cases.items():  # side by side: every case once a repetition
            times[name].append(_timed(case))
    lab = statistics.median(times["lab: forced random 180 s, 200 Hz"])
    reference = statistics.median(times["lsim of the coupled model, same 180 s fine grid"])
    lines = [
        f"Machine: {platform.processor() or platform.machine()}; Python {platform.python_version()};"
        f" numpy {np.__version__}; scipy {scipy.__version__}",
        "",
        "| case | median [s] | runs |",
        "|---|---:|---:|",
    ]
    lines += [f"| {name} | {statistics.median(values):.3f} | {len(values)} |" for name, values in times.items()]
    lines += ["", f"lab forced test / lsim on the same grid: {lab / reference:.2f}x the time"]
    text = "\n".join(lines)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n")


if __name__ == "__main__":
    main()
