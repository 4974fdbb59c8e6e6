"""Identification benchmark: lsss_opt.identify beside the maintained libraries, on virtual-lab data.

Two records made by the virtual lab (lsss_opt.lab) from known plants:

- ambient: a 12-story shear building, 10 minutes of its 12 floor accelerations at 200 Hz,
  random floor forces and ground noise, 3 % sensor noise;
- forced: the paper's 3-story building with its shaker, 5 minutes of band-limited random
  command (0.5-25 Hz) at 200 Hz, 3 % sensor noise on every channel.

Each method runs on the same record; errors are against the plant's own modes. The
libraries have no automatic pole choice (strid and pyOMA-2 pick on an interactive
stabilisation diagram or take the frequencies to pick; sdypy-EMA likewise), so they are
given the true frequencies to pick the nearest stable pole: their best case.

Run (single-threaded, as recorded in BENCHMARKS.md)::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 RAYON_NUM_THREADS=1 python benchmarks/bench_identify.py
"""

from __future__ import annotations

import os
import platform
import statistics
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

from lsss_opt import Building, load_problem
from lsss_opt.identify import identify, identify_ambient, mac_matrix
from lsss_opt.lab import Ambient, Plant, ShakerRandom, load_plant, simulate_test

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
REPEATS = 3


def _timed(function, repeats=REPEATS):
    times, result = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        result = function()
        times.append(time.perf_counter() - start)
    return result, statistics.median(times)


def _errors(frequencies, damping, shapes, building: Building, *, mass=False):
    """Worst relative frequency and damping error, worst MAC, worst |diag(Phi^T M Phi) - 1| over the true modes."""
    truth = building.modal_properties()
    worst = [0.0, 0.0, 1.0, 0.0]
    found = 0
    for r, f0 in enumerate(truth.frequencies):
        if f0 > 25.0:
            continue
        if len(frequencies) == 0:
            continue
        k = int(np.argmin(np.abs(np.asarray(frequencies) - f0)))
        if abs(frequencies[k] / f0 - 1) > 0.05:
            continue
        found += 1
        worst[0] = max(worst[0], abs(frequencies[k] / f0 - 1))
        worst[1] = max(worst[1], abs(damping[k] / truth.damping_ratios[r] - 1))
        if shapes is not None:
            worst[2] = min(worst[2], float(mac_matrix(np.real(shapes[:, [k]]), truth.shapes[:, [r]])[0, 0]))
            if mass:
                phi = np.real(shapes[:, k])
                worst[3] = max(worst[3], abs(phi @ building.mass @ phi - 1))
    return found, int(np.sum(truth.frequencies <= 25.0)), worst


def _row(name, found, total, worst, seconds, note="", mass=False):
    mass_text = f"{worst[3]:.3f}" if mass else "-"
    return (
        f"| {name} | {found}/{total} | {100 * worst[0]:.3f} | {100 * worst[1]:.1f} | {worst[2]:.4f} | {mass_text} |"
        f" {seconds:.2f} | {note} |"
    )


def ambient_case():
    rng = np.random.default_rng(2026)
    masses = rng.uniform(2.5e4, 5.0e4, 12)
    stiffness = rng.uniform(0.8, 1.2, 12) * np.linspace(1.0, 0.6, 12) * 1.1e8
    building = Building.from_shear(masses, stiffness, 0.02)
    record = simulate_test(
        Plant(building), Ambient(ground_rms=0.02, force_rms=300.0, band=(0.2, 30.0)), duration=600.0,
        rate=200.0, noise=0.03, seed=11,
    )  # fmt: skip
    floors = [f"a{i + 1}" for i in range(12)]
    data = np.column_stack([record.channel(name) for name in floors])
    return building, data, record.time_step


def forced_case():
    plant = load_plant(PROBLEMS / "yu2005_elcentro.toml")
    record = simulate_test(plant, ShakerRandom(level=1e-4, band=(0.5, 25.0)), duration=300.0, noise=0.03, seed=12)
    return load_problem(PROBLEMS / "yu2005_elcentro.toml").building, record


def _pick(frequencies, damping, shapes, targets):
    index = [int(np.argmin(np.abs(frequencies - f))) for f in targets]
    return frequencies[index], damping[index], shapes[:, index]


def strid_ambient(data, step, targets, orders=range(2, 45, 2), block_rows=40):
    import strid

    ssid = strid.CovarianceDrivenStochasticSID(data.T, 1.0 / step)
    modes = {}
    for order in orders:
        a, c, _, _ = ssid.perform(order, block_rows)
        modes[order] = strid.Mode.find_modes_from_ss(a, c, ssid.fs)
    last = [m for m in modes[max(orders)] if 0 < m.xi < 0.2]
    f = np.array([m.f for m in last])
    z = np.array([m.xi for m in last])
    v = np.column_stack([m.v for m in last])
    return _pick(f, z, v, targets)


def pyoma_ambient(data, step, targets):
    from pyoma2.algorithms import SSI
    from pyoma2.setup import SingleSetup

    setup = SingleSetup(data, fs=1.0 / step)
    setup.add_algorithms(SSI(name="SSIcov", method="cov", br=40, ordmax=44))
    setup.run_by_name("SSIcov")
    setup.mpe("SSIcov", sel_freq=list(targets), order_in="find_min")
    result = setup["SSIcov"].result
    return np.asarray(result.Fn), np.asarray(result.Xi), np.asarray(result.Phi)


def sdypy_forced(record, targets, floors, drive):
    import sdypy.EMA as ema
    from scipy import signal

    data = np.column_stack([record.channel(name) for name in floors])
    load = -record.channel("force")
    segment = 8192
    f, s_uu = signal.welch(load, fs=record.rate, nperseg=segment)
    _, s_uy = signal.csd(load[:, None], data, fs=record.rate, nperseg=segment, axis=0)
    frf = (s_uy / s_uu[:, None]).T
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = ema.Model(frf=frf, freq=f, lower=0.6, upper=24.0, pol_order_high=60,
                          frf_form="accelerance", driving_point=drive)  # fmt: skip
        model.get_poles(show_progress=False)
        model.select_closest_poles(list(targets), f_window=0.5)
        model.get_constants(whose_poles="own", FRF_ind="all")
        shapes = np.real(model.normal_mode())
    return np.asarray(model.nat_freq), np.asarray(model.nat_xi), shapes


def pyfrf_sdypy_forced(record, targets, floors, drive):
    """pyFRF's H1 into sdypy-EMA."""
    import pyFRF
    import sdypy.EMA as ema

    data = np.column_stack([record.channel(name) for name in floors])
    load = -record.channel("force")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # pyFRF averages over repeated measurements; one record is one measurement.
        frf = pyFRF.FRF(round(record.rate), exc=load[None, None, :], resp=data.T[None, :, :], window="hann",
                        frf_type="H1", resp_type="a")  # fmt: skip
        h = frf.get_FRF()[:, 0, :]
        f = frf.get_f_axis()
        model = ema.Model(frf=h, freq=f, lower=0.6, upper=24.0, pol_order_high=60,
                          frf_form="accelerance", driving_point=drive)  # fmt: skip
        model.get_poles(show_progress=False)
        model.select_closest_poles(list(targets), f_window=0.5)
        model.get_constants(whose_poles="own", FRF_ind="all")
        shapes = np.real(model.normal_mode())
    return np.asarray(model.nat_freq), np.asarray(model.nat_xi), shapes


def main() -> None:
    machine = platform.processor() or platform.machine()
    print(f"machine: {machine}, {os.cpu_count()} cores, Python {platform.python_version()}")
    print(f"threads: OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'unset')}; median of {REPEATS}")
    header = (
        "| method | modes found | max f error [%] | max zeta error [%] | min MAC | max abs(m-1) | time [s] | note |"
    )
    rows = [header, "|---|---|---|---|---|---|---|---|"]
    building, data, step = ambient_case()
    targets = building.modal_properties().frequencies
    floors = [f"a{i + 1}" for i in range(12)]
    masses = np.diag(building.mass)
    result, seconds = _timed(lambda: identify_ambient(data, step, floors=floors, masses=masses))
    found, total, worst = _errors(result.frequencies, result.damping_ratios, result.mode_shapes, building, mass=True)
    rows.append(_row("ambient: lsss_opt identify (SSI-cov, automatic)", found, total, worst, seconds,
                     "automatic pole choice, uncertainty", mass=True))  # fmt: skip
    # The command line end to end: read the CSV, identify, write building.toml, JSON and report.html.
    with tempfile.TemporaryDirectory() as folder:
        from lsss_opt.cli import main as cli
        from lsss_opt.recording import Recording, write_recording

        csv = Path(folder) / "ambient.csv"
        recording = Recording(time_step=step, names=tuple(floors), units=("m/s^2",) * 12, data=data)
        write_recording(recording, csv, format="csv")
        masses_text = ",".join(f"{m:.1f} kg" for m in masses)
        argv = ["identify", str(csv), "--kind", "ambient", "--floors", ",".join(floors), "--masses", masses_text,
                "--out", str(Path(folder) / "out")]  # fmt: skip
        code, seconds = _timed(lambda: cli(argv))
        rows.append(f"| ambient: `lsss-opt identify`, CSV in, 3 files out (exit {code}) | | | | | | {seconds:.2f} | |")
    for name, method in (("ambient: strid SSI-cov", strid_ambient), ("ambient: pyOMA-2 SSIcov", pyoma_ambient)):
        try:
            (f, z, v), seconds = _timed(lambda method=method: method(data, step, targets))
            found, total, worst = _errors(f, z, v, building)
            rows.append(_row(name, found, total, worst, seconds, "given the true frequencies to pick"))
        except Exception as exc:  # a library failing is a result to record
            rows.append(f"| {name} | failed: {type(exc).__name__}: {str(exc)[:80]} | | | | | | |")
    building, record = forced_case()
    targets = building.modal_properties().frequencies
    floors = ["a1", "a2", "a3"]
    result, seconds = _timed(lambda: identify(record, kind="forced", floors=floors, force="force", band=(0.5, 25.0)))
    found, total, worst = _errors(result.frequencies, result.damping_ratios, result.mode_shapes, building, mass=True)
    rows.append(_row("forced: lsss_opt identify (whole-record fit)", found, total, worst, seconds,
                     "automatic, driving-point scaling", mass=True))  # fmt: skip
    for name, method in (("forced: sdypy-EMA (LSCF/LSFD) on scipy H1", sdypy_forced),
                         ("forced: pyFRF H1 + sdypy-EMA", pyfrf_sdypy_forced)):  # fmt: skip
        try:
            (f, z, v), seconds = _timed(lambda method=method: method(record, targets, floors, 2))
            found, total, worst = _errors(f, z, v, building)
            rows.append(_row(name, found, total, worst, seconds, "given the true frequencies; unit-norm shapes"))
        except Exception as exc:
            rows.append(f"| {name} | failed: {type(exc).__name__}: {str(exc)[:80]} | | | | | | |")
    print("\n".join(rows))


if __name__ == "__main__":
    main()
