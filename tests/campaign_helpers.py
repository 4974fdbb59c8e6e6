"""A small campaign for the tests: short El Centro pieces, two small buildings, coarse scales."""

from __future__ import annotations

from pathlib import Path

import numpy as np

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"
EL_CENTRO = PROBLEMS / "data" / "elcentro_1940_ns_g_dt0.02.txt"

BUILDINGS = {
    "soft": 'model = "shear"\nstory_masses = [50, 50]\nmass_unit = "t"\nstory_stiffnesses = [40, 40]\n'
    'stiffness_unit = "MN/m"\ndamping = 0.03\n',
    "stiff": 'model = "shear"\nstory_masses = [40, 60]\nmass_unit = "t"\nstory_stiffnesses = [90, 70]\n'
    'stiffness_unit = "MN/m"\ndamping = 0.04\n',
}
DESIGN = 'time_step = "0.02 s"\nquiet_tail = "1 s"\n'
SCALES = [0.1, 0.2, 0.4]
PLACEMENT = '{ preset = "nees-ucla" }'


def write_records(folder: Path) -> None:
    """Two 2-s pieces of El Centro (0-2 s and 2-4 s, restarted at 0) and one unreadable file."""
    table = np.loadtxt(EL_CENTRO)
    folder.mkdir(parents=True, exist_ok=True)
    for name, start in (("elcentro-a", 0), ("elcentro-b", 100)):
        piece = table[start : start + 100].copy()
        piece[:, 0] -= piece[0, 0]
        np.savetxt(folder / f"{name}.txt", piece, fmt="%.6f")
    (folder / "broken.txt").write_text("0.00 0.01\n0.02 0.0x3\n", encoding="utf-8")


def write_campaign(folder: Path, *, records: str = 'glob = "records/*.txt"') -> Path:
    """campaign.toml in ``folder`` (records under folder/records)."""
    write_records(folder / "records")
    parts = ['title = "test campaign"\n']
    for name, table in BUILDINGS.items():
        parts.append(f'[[buildings]]\nname = "{name}"\n{table}')
    parts.append(f'[[records]]\n{records}\nformat = "two-column"\nunit = "g"\nscale = 0.1\n')
    parts.append(f'[[placements]]\nname = "roof"\nshakers = [{PLACEMENT}]\n')
    parts.append(f"[design]\n{DESIGN}")
    # figures = false: each case's report.html without the check's figures (seconds a case in the tests)
    parts.append(f"[check]\nthreshold = 0.15\nscales = {SCALES}\nfigures = false\n")
    path = folder / "campaign.toml"
    path.write_text("\n".join(parts), encoding="utf-8")
    return path


def write_problem(folder: Path, building: str, record: str) -> Path:
    """The single problem file of one case, as a user would write it for ``lsss-opt check``."""
    path = folder / f"{building}__{record}.toml"
    path.write_text(
        f'title = "{building} x {record}"\n[building]\n{BUILDINGS[building]}\n[ground_motion]\n'
        f'file = "records/{record}.txt"\nformat = "two-column"\nunit = "g"\nscale = 0.1\n'
        f'\n[shaker]\npreset = "nees-ucla"\n\n[design]\n{DESIGN}',
        encoding="utf-8",
    )
    return path


#: A two-story plant (first mode 4.50 Hz, second 10.68 Hz), for the lab's short tests.
TWO_STORY = """[building]
model = "shear"
story_masses = [30, 25]
mass_unit = "t"
story_stiffnesses = [60, 45]
stiffness_unit = "MN/m"
damping = 0.02
"""


def write_command(path: Path, *, duration: float = 4.0, step: float = 0.01, at_rest: bool = True) -> Path:
    """A small command.csv (time_s, xc_m) [s, m]: a 1 Hz sine under a half-sine window, or held off rest."""
    time = np.arange(0.0, duration + step / 2, step)
    command = 2e-3 * np.sin(2 * np.pi * time) * (np.sin(np.pi * time / duration) if at_rest else 1.0)
    if not at_rest:
        command += 5e-3
    path.write_text("time_s,xc_m\n" + "".join(f"{t:.6g},{x:.9g}\n" for t, x in zip(time, command, strict=True)))
    return path


def write_iterate_run(folder: Path) -> dict[str, Path]:
    """A measured trial of the soft two-story building on 2 s of El Centro (``lsss-opt iterate``'s inputs):
    the problem, the run's folder with its command.csv and recording.csv (a 50 % trial on the model plant)."""
    from lsss_opt.design import design_command, write_command_csv
    from lsss_opt.lab import Command, Plant, simulate_test
    from lsss_opt.problem import load_problem
    from lsss_opt.recording import write_recording

    write_records(folder / "records")
    problem_path = write_problem(folder, "soft", "elcentro-a")
    problem = load_problem(problem_path)
    design = design_command(problem)
    run = folder / "run0"
    run.mkdir()
    (run / "command.csv").write_text(write_command_csv(design))
    plant = Plant(problem.building, problem.shaker, problem.shaker_floor)
    played = Command(0.5 * design.command, problem.design.time_step)
    recording = simulate_test(plant, played, noise=0.02, start_delay=0.3, rate=200.0, seed=4)
    write_recording(recording, run / "recording.csv")
    return {"problem": problem_path, "run": run, "command": run / "command.csv", "recording": run / "recording.csv"}
