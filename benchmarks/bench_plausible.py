"""A problem's default design played on plausible plants (issue 23): how many exceed a limit.

Usage::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 \\
        python benchmarks/bench_plausible.py [PROBLEM.toml ...] [--plants 30] [--seed 23] [--out FILE.md]

Designs each problem's command as ``design_command`` does by default (its wall clock
timed), then plays it on ``--plants`` plants drawn uniformly and independently (seeded)
from the box of issue 23: story stiffness x0.95-1.05, every modal damping ratio 3-6 %,
oil bulk modulus x0.8-1.1, servovalve flow gain x0.93-1.07, moving mass x0.98-1.02 and a
servovalve delay 0-2 ms. Each is played through the virtual lab
(:func:`lsss_opt.lab.simulate_test`: its own coupled model, the delay a true delay, recorded
at 4 points a design step), not the designer's verification. A delay under 0.1 ms is played
as 0.1 ms (the lab's fine grid divides the delay; a shorter one would only slow it down, its
effect being under 5 % of the 2 ms delay's). Reports the design's largest floor-displacement NRMS,
its design limits, what its own sensitivity table said beforehand (the first-order peaks on a
plausible plant, when the code has one), and the plants with a stroke, force or flow peak over the
capacity, and the worst. ``--compare`` designs each problem also with ``design.plausible_margin =
false`` (the design limits at 1 - margin only, as before issue 23), alternating, ``--repeats``
times each (median wall clock); ``--lab-check`` plays that design's sensitivity-table changes in
the lab too, one at a time.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_robust import lab_utilization  # noqa: E402

from lsss_opt import load_problem  # noqa: E402
from lsss_opt.design import design_command  # noqa: E402
from lsss_opt.problem import parse_uncertainty  # noqa: E402

#: Issue 23's box of plausible plants, in the ``[design.uncertainty]`` form.
PLAUSIBLE_BOX = {
    "stiffness": [0.95, 1.05],
    "damping": [0.03, 0.06],
    "bulk_modulus": [0.8, 1.1],
    "flow_gain": [0.93, 1.07],
    "moving_mass": [0.98, 1.02],
    "delay": ["0 ms", "2 ms"],
}
#: Shortest delay played [s] (see the module docstring).
SHORTEST_DELAY = 1e-4


def plausible_plants(problem, count: int, seed: int) -> list[dict[str, float]]:
    """``count`` plants drawn uniformly from :data:`PLAUSIBLE_BOX` (a delay under 0.1 ms as 0.1 ms)."""
    box = parse_uncertainty(PLAUSIBLE_BOX, building=problem.building, shaker=problem.shaker)
    plants = box.sample_uniform(count, seed=seed)
    for values in plants:
        values["delay"] = max(values["delay"], SHORTEST_DELAY)
    return plants


def played(problem, command, plants) -> list[dict[str, float]]:
    """Peak / capacity of stroke, force and flow on each plant (the virtual lab)."""
    return [lab_utilization(problem, command, values) for values in plants]


def _row(path: str, label: str, design, seconds: float, used: list[dict[str, float]]) -> str:
    worst = np.array([max(u.values()) for u in used])
    over = int(np.sum(worst > 1.0))
    which = max(used[int(np.argmax(worst))], key=used[int(np.argmax(worst))].get)
    nrms = max(value for key, value in design.nrms.items() if key.startswith("x"))
    ratios = ", ".join(
        f"{key.split('_')[0]} {design.design_limits[key] / design.limits[key]:.3f}" for key in design.design_limits
    )
    by_limit = {name: max(u[name] for u in used) for name in used[0]}
    table = getattr(design, "sensitivity", None)
    said = (
        "(none)"
        if table is None
        else ", ".join(f"{key.split('_')[0]} {value:.3f}" for key, value in table.projected.items())
    )
    return (
        f"| {Path(path).name} | {label} | {design.status.value} | {seconds:.2f} | {nrms:.4f} | {ratios} | {said} |"
        f" {over} of {len(used)} | {worst.max():.4f} ({which}; "
        + ", ".join(f"{name} {value:.3f}" for name, value in by_limit.items())
        + ") |"
    )


def _lab_check(problem, design) -> list[str]:
    """The design's sensitivity table beside the same changes played in the lab (a true delay)."""
    from lsss_opt.design._sensitivity import _changed_plant
    from lsss_opt.lab import Command, Plant, simulate_test

    lines = ["", f"sensitivity table of {problem.title} (model-only design) against the lab:", ""]
    lines += ["| change | table: stroke, force, flow | lab: stroke, force, flow | largest relative difference |"]
    lines += ["|---|---|---|---|"]
    step = problem.design.time_step
    for change in design.sensitivity.changes:
        building, shakers = _changed_plant(problem, change.parameter, change.value)
        plant = Plant(building=building, shaker=shakers[0], shaker_floor=problem.shaker_floor)
        recording = simulate_test(plant, Command(design.command, step), rate=4.0 / step, check_limits=False)
        lab = {
            key: float(np.max(np.abs(recording.channel(name)))) / getattr(shakers[0], name)
            for key, name in (("stroke_m", "stroke"), ("force_n", "force"), ("flow_m3_s", "flow"))
        }
        gap = max(abs(change.utilization[key] / lab[key] - 1) for key in lab)
        lines.append(
            f"| {change.label} | "
            + ", ".join(f"{change.utilization[key]:.4f}" for key in lab)
            + " | "
            + ", ".join(f"{lab[key]:.4f}" for key in lab)
            + f" | {gap:.2e} |"
        )
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "problems",
        nargs="*",
        default=[
            str(ROOT / "problems" / "yu2005_elcentro.toml"),
            str(ROOT / "problems" / "shear5_stiff_elcentro.toml"),
        ],
    )
    parser.add_argument("--plants", type=int, default=30)
    parser.add_argument("--seed", type=int, default=23)
    parser.add_argument("--repeats", type=int, default=1, help="designs timed (the median is reported)")
    parser.add_argument(
        "--compare", action="store_true", help="also design with design.plausible_margin = false, side by side"
    )
    parser.add_argument("--lab-check", action="store_true", help="the sensitivity table against the lab")
    parser.add_argument("--out", default=None)
    args = parser.parse_args()
    lines = [
        f"{args.plants} plants (seed {args.seed}) from stiffness x0.95-1.05, damping 3-6 %, bulk modulus"
        " x0.8-1.1, flow gain x0.93-1.07, moving mass x0.98-1.02, valve delay 0.1-2 ms; played in the virtual lab",
        "",
        "| problem | design | status | design wall clock [s] | largest floor NRMS | design limits / capacity"
        " | its first-order plausible peaks | plants over a capacity | worst peak / capacity |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    checks = []
    for path in args.problems:
        problem = load_problem(path)
        plants = plausible_plants(problem, args.plants, args.seed)
        modes = [("default", problem)]
        if args.compare and hasattr(problem.design, "plausible_margin"):
            off = dataclasses.replace(problem, design=dataclasses.replace(problem.design, plausible_margin=False))
            modes.insert(0, ("plausible_margin = false", off))
        timed = {label: [] for label, _ in modes}
        designs = {}
        for _ in range(max(1, args.repeats)):
            for label, one in modes:  # side by side, alternating
                start = time.perf_counter()
                designs[label] = design_command(one)
                timed[label].append(time.perf_counter() - start)
        for label, _ in modes:
            used = played(problem, designs[label].command, plants)
            lines.append(_row(path, label, designs[label], float(np.median(timed[label])), used))
        if args.lab_check and "plausible_margin = false" in designs:
            checks += _lab_check(problem, designs["plausible_margin = false"])
    text = "\n".join(lines + checks)
    print(text)
    if args.out:
        Path(args.out).write_text(text + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
