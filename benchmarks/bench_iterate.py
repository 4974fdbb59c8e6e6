"""Cost of an iteration's solve against a design's, on the same problem.

Usage::

    OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 RAYON_NUM_THREADS=1 python benchmarks/bench_iterate.py [--repeats 3]
    OPENBLAS_NUM_THREADS=1 ... python benchmarks/bench_iterate.py --history [--updates 4]

``--history`` plays the loop instead (design, then ``--updates`` iterations,
every run on the true plant with the lab's limit check on) and prints every
floor's displacement NRMS of every run on the true plant (noise-free, true
timing) against the true plant's own base-excited response (the real goal) and
against the problem model's, beside what a design made on the true plant for
its own response reaches (without the valve delay's Padé states, which the
designer's solvers stop short on): aiming at the fitted building's response
(the default), at the problem model's (``target="problem"``), and without the
plant re-estimate.

The paper's example (El Centro x 0.15 and x 0.3, 3,619 samples at 0.01 s):
``design_command`` is timed, its command is played on the virtual lab's
true plant (story stiffnesses -8 %, damping x 1.5, bulk modulus -25 %, flow
gain -10 %, a 3 ms valve delay, 2 % noise, recorder 0.3 s early, 200 Hz),
and ``iterate_command`` is timed on that recording. Reported: the solver time
(setup + solve, every refinement round) of each, the whole call of each, and
their ratios; medians of the repeats, measured side by side in one run.
"""

from __future__ import annotations

import argparse
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import scipy

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from lsss_opt import Building, load_problem  # noqa: E402
from lsss_opt.design import design_command, iterate_command  # noqa: E402
from lsss_opt.lab import Command, Plant, simulate_test  # noqa: E402


def _plant(problem):
    b, s = problem.building, problem.shaker
    return Plant(
        Building(b.mass, b.damping * 1.5, b.stiffness * 0.92, "true plant"),
        s.with_values(bulk_modulus=0.75 * s.bulk_modulus, flow_gain=0.9 * s.flow_gain, delay=0.003),
        problem.shaker_floor,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--history", action="store_true", help="the per-floor NRMS history of the loop")
    parser.add_argument("--updates", type=int, default=4)
    args = parser.parse_args()
    base = load_problem(ROOT / "problems" / "yu2005_elcentro.toml")
    print(
        f"machine: {platform.processor() or platform.machine()}, Python {platform.python_version()},"
        f" numpy {np.__version__}, scipy {scipy.__version__}"
    )
    if args.history:
        _history(base, args.updates)
        return
    print(
        "| record scale | design solve [s] | iterate solve [s] | ratio | Clarabel design solve [s] | ratio"
        " | design call [s] | iterate call [s] | ratio | of which plant fit [s] | solvers (design/iterate) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for scale in (0.15, 0.3):
        problem = base.at_scale(scale)
        plant = _plant(problem)
        design_solve, iterate_solve, design_call, iterate_call, fit_time = [], [], [], [], []
        clarabel_solve = []
        solvers: set[str] = set()
        for repeat in range(args.repeats):
            start = time.perf_counter()
            design = design_command(problem)
            design_call.append(time.perf_counter() - start)
            design_solve.append(design.solve_time)
            # A Clarabel design beside the default chain's (hpipm first), for the backend's share.
            clarabel_solve.append(design_command(problem, solver="clarabel").solve_time)
            level = 1.0 if scale < 0.2 else 0.5  # x 0.3 exceeds the true plant's force at full level
            recording = simulate_test(
                plant,
                Command(level * design.command, problem.design.time_step),
                noise=0.02,
                start_delay=0.3,
                seed=repeat,
            )
            start = time.perf_counter()
            result = iterate_command(problem, design.command, recording, floors=["a1", "a2", "a3"], run_scale=level)
            iterate_call.append(time.perf_counter() - start)
            iterate_solve.append(result.solve_time)
            fit_time.append(result.plant_fit.fit_time)
            assert result.playable, result.message
            solvers.add(f"{design.solver}/{result.design.solver}")
        ds, it = statistics.median(design_solve), statistics.median(iterate_solve)
        dc, ic = statistics.median(design_call), statistics.median(iterate_call)
        ft, cs = statistics.median(fit_time), statistics.median(clarabel_solve)
        print(
            f"| {scale} | {ds:.2f} | {it:.2f} | {it / ds:.2f} | {cs:.2f} | {it / cs:.2f} | {dc:.2f} | {ic:.2f}"
            f" | {ic / dc:.2f} | {ft:.2f} | {', '.join(sorted(solvers))} |"
        )


def _true_nrms(problem, plant, command):
    """Every floor's displacement NRMS of the true plant's response (noise-free, true timing) against the
    true plant's own base-excited response (the real goal) and against the problem model's."""
    import dataclasses

    from lsss_opt.design import verify_command
    from lsss_opt.metrics import floor_errors
    from lsss_opt.model import reference_outputs

    played = verify_command(
        plant.building, plant.shaker, command, problem.design.time_step, shaker_floor=plant.shaker_floor
    )
    n = problem.building.n_floors
    out = {}
    for name, source in (("own", dataclasses.replace(problem, building=plant.building)), ("problem", problem)):
        reference = reference_outputs(source)
        errors = floor_errors(
            reference[1:, :n], played.displacement[1:], reference[1:, 2 * n :], played.acceleration[1:]
        )
        out[name] = {key: value for key, value in errors.items() if key[0] == "x"}
    return out


def _row(values: dict[str, float]) -> str:
    return ", ".join(f"{value:.4f}" for value in values.values())


#: The loops --history plays: (label, iterate_command keywords).
VARIANTS = (
    ("re-estimate, target fitted (default)", {"model_update": True, "target": "fitted"}),
    ("re-estimate, --target problem", {"model_update": True, "target": "problem"}),
    ("no re-estimate (problem's model)", {"model_update": False}),
)


def _history(base, updates: int) -> None:
    """Markdown rows: per record scale, variant and run, the true plant's every-floor NRMS against its own
    base-excited response and against the problem model's, with each update's status."""
    import dataclasses

    print(
        "| El Centro | loop | run | status | against the true building's own response: x1, x2, x3"
        " | against the problem model's response: x1, x2, x3 |"
    )
    print("|---|---|---|---|---|---|")
    for scale, level, flow, margin in ((0.15, 1.0, None, 0.02), (0.3, 0.5, "flow", 0.05)):
        problem = base.at_scale(scale)
        problem = dataclasses.replace(problem, design=dataclasses.replace(problem.design, margin=margin))
        plant = _plant(problem)
        truth = dataclasses.replace(problem, building=plant.building, shaker=plant.shaker.with_values(delay=0.0))
        best = {key: value for key, value in design_command(truth).nrms.items() if key[0] == "x"}
        print(f"| x {scale} (margin {margin}) | a design on the true plant (its own response) | | | {_row(best)} | |")
        design = design_command(problem)
        for label, keywords in VARIANTS:
            command, run_level, status = design.command, level, "design"
            for k in range(updates + 1):
                recording = simulate_test(
                    plant, Command(run_level * command, problem.design.time_step), noise=0.02, start_delay=0.3, seed=k
                )
                values = _true_nrms(problem, plant, command)
                trial = "" if run_level == 1.0 else f" (played at {run_level:.0%}; full-scale truth)"
                print(
                    f"| x {scale} | {label} | {k}{trial} | {status} | {_row(values['own'])}"
                    f" | {_row(values['problem'])} |"
                )
                if k == updates:
                    break
                result = iterate_command(
                    problem,
                    command,
                    recording,
                    floors=["a1", "a2", "a3"],
                    flow=flow,
                    run_scale=run_level,
                    iteration=k + 1,
                    **keywords,
                )
                assert result.playable, result.message
                command, run_level, status = result.command, 1.0, result.status.value


if __name__ == "__main__":
    main()
