"""Identification in plan (issue 20, item 6) over seeds: the eccentric four-story plan building of
``tests/_plan_data.py`` (16 corner channels), its ambient and forced tests, and the design on the
identified model against the design on the true one (the three roof shakers and both components of
``problems/plan4_eccentric.toml``, its first 4.5 s), the identified command played on the truth.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 python benchmarks/identify_plan.py [--kind forced] [--duration 300]
        [--noise 0.03] [--seeds 12 13 14] [--mass-from-shapes]

Prints a row a seed: CPU of the identification, modes found, the largest frequency error, the smallest
mass-weighted MAC, and the largest difference of a corner's x or y displacement NRMS between the two
designs. ``--mass-from-shapes`` builds the forced model on M = (Phi Phi^T)^-1 instead of diag(m, m, J).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from _plan_data import corner_channels, plan_ambient, plan_building, plan_forced  # noqa: E402

import lsss_opt  # noqa: E402
from lsss_opt.design import design_command, verify_command  # noqa: E402
from lsss_opt.identify import identified_building, identify_ambient, identify_forced, mac_matrix, plan_layout  # noqa: E402

SHAKER = {"floor": 3, "at": [-10.0, 6.0], "direction": [1, 1]}


def _window(problem, samples: int):
    x = dataclasses.replace(problem.ground_motion, acceleration=problem.ground_motion.acceleration[:samples])
    y = dataclasses.replace(problem.ground_motion_y, acceleration=problem.ground_motion_y.acceleration[:samples])
    return dataclasses.replace(problem, ground_motion=x, ground_motion_y=y)


def _corner_nrms(reference, displacement, building) -> np.ndarray:
    out = []
    for floor in range(1, 5):
        for px, py in building.corners():
            for row in ([1.0, 0.0, -py], [0.0, 1.0, px]):
                dofs = slice(3 * floor - 3, 3 * floor)
                target, got = reference[:, dofs] @ row, displacement[:, dofs] @ row
                out.append(np.sqrt(np.sum((target - got) ** 2) / np.sum(target**2)))
    return np.array(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--kind", choices=("ambient", "forced"), default="forced")
    parser.add_argument("--duration", type=float, default=300.0)
    parser.add_argument("--noise", type=float, default=0.03)
    parser.add_argument("--seeds", type=int, nargs="+", default=[12, 13, 14])
    parser.add_argument("--mass-from-shapes", action="store_true")
    args = parser.parse_args()
    building = plan_building()
    truth = building.modal_properties()
    weight = np.sqrt(np.diag(building.mass))[:, None]
    channels = corner_channels()
    true = _window(lsss_opt.load_problem(ROOT / "problems" / "plan4_eccentric.toml"), 450)
    true = dataclasses.replace(true, building=building)
    on_true = design_command(true, progress=None)
    reference = on_true.reference_displacement[1:]
    nrms_true = _corner_nrms(reference, on_true.displacement[1:], building)
    masses = None if args.mass_from_shapes else "60 t"
    for seed in args.seeds:
        start = time.process_time()
        if args.kind == "forced":
            point = (SHAKER["floor"], tuple(SHAKER["at"]), tuple(SHAKER["direction"]))
            accelerations, force, step = plan_forced(
                building, channels, point, duration=args.duration, rate=50.0, band=(0.5, 22.0), noise=args.noise,
                seed=seed,
            )  # fmt: skip
            layout = plan_layout(channels, masses=masses, plan=["20 m", "12 m"], shaker=SHAKER)
            result = identify_forced(accelerations, force, step, band=(0.5, 20.0), layout=layout)
        else:
            accelerations, step = plan_ambient(
                building, channels, duration=args.duration, rate=50.0, noise=args.noise, seed=seed
            )
            layout = plan_layout(channels, masses="60 t", plan=["20 m", "12 m"])
            result = identify_ambient(accelerations, step, band=(0.5, 20.0), layout=layout)
        cpu = time.process_time() - start
        row = (
            f"{args.kind} {args.duration:g} s noise {args.noise:g} seed {seed}: cpu {cpu:.1f} s, {result.n_modes} modes"
        )
        if result.n_modes != truth.frequencies.size:
            print(row, "; ".join(result.notes))
            continue
        error = np.max(np.abs(result.frequencies / truth.frequencies - 1))
        mac = np.min(np.diag(mac_matrix(weight * result.mode_shapes, weight * truth.shapes)))
        model, _ = identified_building(result)
        on_identified = design_command(dataclasses.replace(true, building=model), progress=None)
        played = verify_command(
            building, true.shakers, on_identified.command, true.design.time_step, shaker_floor=true.shaker_floors,
            fine_factor=true.design.fine_factor, post_roll=true.design.post_roll, pade_order=true.design.pade_order,
        )  # fmt: skip
        difference = np.max(np.abs(_corner_nrms(reference, played.displacement[1:], building) - nrms_true))
        print(f"{row}, max |df/f| {error:.2e}, min MAC {mac:.4f}, corner NRMS difference {difference:.4f}"
              f" (within limits {played.within_limits})")  # fmt: skip


if __name__ == "__main__":
    main()
