"""What the paper may have done for the Table II cells we do not reproduce: every hypothesis, recomputed.

Usage::

    python benchmarks/table2_hypotheses.py

Prints, for each way of computing the transfer-function columns (time step, how the record is brought to it,
DFT padding, truncation of the command, integrator, metric, a lag of the non-causal filters' commands), the
24 transfer-function cells against the paper's and how many are within 0.02; then the least-squares column
under other weights, interpolations, steps, metrics and absolute accelerations. The reasons in
``lsss_opt/_table2_paper.py`` quote these numbers. Takes about a minute.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import scipy.fft
import scipy.interpolate
import scipy.signal

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lsss_opt import (  # noqa: E402
    PAPER_TABLE2,
    exact_discretization,
    load_problem,
    newmark_explicit,
    simulate,
    solve_sparse,
    structural_state_space,
)
from lsss_opt.transfer_function import filter_poles, padded_length, transfer_function_filter  # noqa: E402

PROBLEM = load_problem(ROOT / "problems" / "yu2005_elcentro.toml")
BUILDING = PROBLEM.building
N_FLOORS = BUILDING.n_floors
SHAKER_MASS = PROBLEM.shaker.moving_mass
BASE_LOAD = -BUILDING.mass @ np.ones(N_FLOORS)
TOP_LOAD = np.zeros(N_FLOORS)
TOP_LOAD[-1] = -SHAKER_MASS
RECORD = PROBLEM.record  # 0.02 s, scaled
COLUMNS = {"tfm_x1": (1, None), "tfm_x2": (2, None), "tfm_x3": (3, None), "tfm_drift32": (3, 2)}
KEYS = ["x3", "x2", "x1", "a3", "a2", "a1"]


def upsample(values: np.ndarray, step: float, new_step: float, kind: str) -> np.ndarray:
    """The 0.02 s record at a finer step: linear, cubic spline, band-limited (FFT) or sample-and-hold."""
    if new_step == step:
        return values
    times = np.arange(values.size) * step
    new_times = np.arange(round((values.size - 1) * step / new_step) + 1) * new_step
    if kind == "linear":
        return np.interp(new_times, times, values)
    if kind == "cubic":
        return scipy.interpolate.CubicSpline(times, values)(new_times)
    if kind == "band-limited":
        return scipy.signal.resample(values, values.size * round(step / new_step))[: new_times.size]
    if kind == "hold":
        return values[np.minimum((new_times / step + 1e-9).astype(int), values.size - 1)]
    raise ValueError(kind)


def nrms(reference: np.ndarray, response: np.ndarray, metric: str) -> np.ndarray:
    if metric == "printed":  # Eq. 28 as printed: sums of |y - y'| and |y|
        return np.sum(np.abs(reference - response), 0) / np.sum(np.abs(reference), 0)
    return np.sqrt(np.sum((reference - response) ** 2, 0) / np.sum(reference**2, 0))


def frequency_response(load: np.ndarray, signal: np.ndarray, step: float, n_fft: int):
    frequencies = scipy.fft.rfftfreq(n_fft, step)
    spectrum = (BUILDING.receptance(frequencies) @ load) * scipy.fft.rfft(signal, n_fft)[:, None]
    s2 = (2j * np.pi * frequencies[:, None]) ** 2
    return scipy.fft.irfft(spectrum, n_fft, axis=0), scipy.fft.irfft(spectrum * s2, n_fft, axis=0)


def average_acceleration(load: np.ndarray, u: np.ndarray, step: float):
    mass, damping, stiffness = BUILDING.mass, BUILDING.damping, BUILDING.stiffness
    x, v, a = (np.zeros((u.size, N_FLOORS)) for _ in range(3))
    a[0] = np.linalg.solve(mass, load * u[0])
    inverse = np.linalg.inv(stiffness + 2 / step * damping + 4 / step**2 * mass)
    for k in range(u.size - 1):
        rhs = (
            load * u[k + 1] + mass @ (4 / step**2 * x[k] + 4 / step * v[k] + a[k]) + damping @ (2 / step * x[k] + v[k])
        )
        x[k + 1] = inverse @ rhs
        a[k + 1] = 4 / step**2 * (x[k + 1] - x[k]) - 4 / step * v[k] - a[k]
        v[k + 1] = v[k] + step / 2 * (a[k] + a[k + 1])
    return x, a


def time_response(load: np.ndarray, u: np.ndarray, step: float, integrator: str):
    if integrator == "newmark":
        states = simulate(newmark_explicit(BUILDING, load, step), np.r_[0.0, u])[1:]
        return states[:, :N_FLOORS], states[:, 2 * N_FLOORS :] / step**2
    if integrator == "average-acceleration":
        return average_acceleration(load, u, step)
    a, b = structural_state_space(BUILDING, load)
    states = simulate(exact_discretization(a, b, step, hold=integrator), u)
    x, v = states[:, :N_FLOORS], states[:, N_FLOORS:]
    acceleration = np.linalg.solve(BUILDING.mass, np.outer(load, u) - BUILDING.damping @ v.T - BUILDING.stiffness @ x.T)
    return x, acceleration.T


def transfer_function_cells(
    *,
    step: float = 0.01,
    kind: str = "linear",
    responses: str = "newmark",
    padding: Callable[[int, int], int] | None = None,
    truncate: bool = True,
    causal_impulse_response: bool = False,
    lag: float = 0.0,
    metric: str = "rms",
) -> dict[str, dict[str, float]]:
    signal = upsample(RECORD.acceleration, RECORD.time_step, step, kind)
    n = signal.size
    long = scipy.fft.next_fast_len(4 * n)
    if responses == "frequency":
        base_x, base_a = (r[:n] for r in frequency_response(BASE_LOAD, signal, step, long))
    else:
        base_x, base_a = time_response(BASE_LOAD, signal, step, responses)
    table = {}
    for method, (floor, lower) in COLUMNS.items():
        poles = filter_poles(BUILDING, floor=floor, shaker_floor=3, shaker_mass=SHAKER_MASS, lower_floor=lower)
        full = padded_length(n, step, poles)
        n_fft = padding(n, full) if padding else full
        frequencies = scipy.fft.rfftfreq(n_fft, step)
        transfer = transfer_function_filter(
            BUILDING, frequencies, floor=floor, shaker_floor=3, shaker_mass=SHAKER_MASS, lower_floor=lower
        )
        if causal_impulse_response:
            impulse = scipy.fft.irfft(transfer, n_fft)
            impulse[n_fft // 2 :] = 0.0
            transfer = scipy.fft.rfft(impulse)
        if lag and floor in (1, 2) and lower is None:
            transfer = transfer * np.exp(-2j * np.pi * frequencies * lag)
        command = scipy.fft.irfft(scipy.fft.rfft(signal, n_fft) * transfer, n_fft)
        if truncate:
            command = command[:n]
        if responses == "frequency":
            top_x, top_a = (r[:n] for r in frequency_response(TOP_LOAD, command, step, max(long, command.size)))
        else:
            top_x, top_a = time_response(TOP_LOAD, command[:n], step, responses)
        ex, ea = nrms(base_x, top_x, metric), nrms(base_a, top_a, metric)
        table[method] = {f"x{i + 1}": ex[i] for i in range(N_FLOORS)} | {f"a{i + 1}": ea[i] for i in range(N_FLOORS)}
    return table


def show(label: str, table: dict[str, dict[str, float]]) -> None:
    hits = sum(abs(table[m][k] - PAPER_TABLE2[m][k]) <= 0.02 for m in COLUMNS for k in KEYS)
    print(f"{label}: {hits}/24 transfer-function cells within 0.02")
    for method in COLUMNS:
        cells = [
            f"{k} {table[method][k]:.3f}{' ' if abs(table[method][k] - PAPER_TABLE2[method][k]) <= 0.02 else '!'}"
            for k in KEYS
        ]
        print(f"    {method:<12}" + "  ".join(cells))


def least_squares_cells(step: float = 0.01, kind: str = "linear", weights=None, metric="rms", absolute=False):
    signal = upsample(RECORD.acceleration, RECORD.time_step, step, kind)
    base = simulate(newmark_explicit(BUILDING, BASE_LOAD, step), np.r_[0.0, signal])[1:]
    states = solve_sparse(newmark_explicit(BUILDING, TOP_LOAD, step), base, weights=weights).states
    n = N_FLOORS
    base_a = base[:, 2 * n :] + (signal[:, None] * step**2 if absolute else 0.0)
    ex, ea = nrms(base[:, :n], states[:, :n], metric), nrms(base_a, states[:, 2 * n :], metric)
    return f"x3 x2 x1 {ex[2]:.3f} {ex[1]:.3f} {ex[0]:.3f}   a3 a2 a1 {ea[2]:.3f} {ea[1]:.3f} {ea[0]:.3f}"


def main() -> None:
    print("paper:")
    for method in COLUMNS:
        print(f"    {method:<12}" + "  ".join(f"{k} {PAPER_TABLE2[method][k]:.3f} " for k in KEYS))
    show("newmark variant (the default): 0.01 s linear, Newmark explicit", transfer_function_cells())
    show("frequency-domain variant: 0.02 s, X = H F", transfer_function_cells(step=0.02, responses="frequency"))
    show("frequency domain at 0.01 s", transfer_function_cells(responses="frequency"))
    for integrator in ("zoh", "foh", "average-acceleration"):
        show(f"{integrator} at 0.01 s", transfer_function_cells(responses=integrator))
    show("foh at 0.02 s", transfer_function_cells(step=0.02, responses="foh"))
    show("average-acceleration at 0.02 s", transfer_function_cells(step=0.02, responses="average-acceleration"))
    show("Newmark explicit at 0.005 s", transfer_function_cells(step=0.005))
    for kind in ("cubic", "band-limited", "hold"):
        show(f"record to 0.01 s by {kind}, Newmark", transfer_function_cells(kind=kind))
        show(f"record to 0.01 s by {kind}, frequency domain", transfer_function_cells(kind=kind, responses="frequency"))
    show("no DFT padding (circular)", transfer_function_cells(padding=lambda n, full: n))
    show("padding to 2^k", transfer_function_cells(padding=lambda n, full: 1 << int(np.ceil(np.log2(n)))))
    show("command not truncated (frequency domain)", transfer_function_cells(responses="frequency", truncate=False))
    show(
        "non-causal half of the impulse response dropped, 0.02 s",
        transfer_function_cells(step=0.02, responses="frequency", causal_impulse_response=True),
    )
    show(
        "non-causal half of the impulse response dropped, 0.01 s", transfer_function_cells(causal_impulse_response=True)
    )
    show("printed Eq. 28 (sums of absolute values)", transfer_function_cells(metric="printed"))
    show("T1 and T2 commands lagged 2.5 ms, Newmark", transfer_function_cells(lag=0.0025))
    show(
        "T1 and T2 commands lagged 2.5 ms, frequency domain", transfer_function_cells(lag=0.0025, responses="frequency")
    )
    print("\nleast squares (paper: x3 x2 x1 0.043 0.040 0.116   a3 a2 a1 0.232 0.138 0.292)")
    n = N_FLOORS
    print("    as computed            ", least_squares_cells())
    print("    weights x only         ", least_squares_cells(weights=np.r_[np.ones(n), np.full(2 * n, 1e-6)]))
    print(
        "    weights [x; v; a]      ",
        least_squares_cells(weights=np.r_[np.ones(n), np.full(n, 100.0), np.full(n, 1e4)]),
    )
    for kind in ("cubic", "band-limited", "hold"):
        print(f"    record by {kind:<13}", least_squares_cells(kind=kind))
    print("    0.005 s                ", least_squares_cells(step=0.005))
    print("    printed Eq. 28         ", least_squares_cells(metric="printed"))
    print("    absolute accelerations ", least_squares_cells(absolute=True))


if __name__ == "__main__":
    main()
