"""``[building] from = "..."``: an identified model in a problem file (issue 9, item 4)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lsss_opt import InputError, load_problem
from lsss_opt.lab import load_plant

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"

IDENTIFIED = """\
# written by identification
[building]
model = "modal"
frequencies = [1.93, 5.71, 9.02]
mode_shapes = [[0.0021, 0.0049, 0.0047], [0.0038, 0.0021, -0.0054], [0.0047, -0.0043, 0.0025]]
damping = [0.021, 0.018, 0.025]
mass_normalized_unit = "kg"

[identification]
kind = "forced"
"""


def _problem(tmp_path: Path, building: str) -> Path:
    text = (PROBLEMS / "yu2005_elcentro.toml").read_text()
    head, rest = text.split("[building]", 1)
    rest = rest[rest.index("[ground_motion]") :].replace('file = "data/', f'file = "{PROBLEMS}/data/')
    path = tmp_path / "problem.toml"
    path.write_text(f"{head}[building]\n{building}\n{rest}")
    return path


def test_from_takes_the_building_table_of_another_file(tmp_path: Path) -> None:
    (tmp_path / "identified").mkdir()
    (tmp_path / "identified" / "building.toml").write_text(IDENTIFIED)
    problem = load_problem(_problem(tmp_path, 'from = "identified/building.toml"'))
    inline = IDENTIFIED.split("[building]\n")[1].split("[identification]")[0]
    reference = load_problem(_problem(tmp_path, inline))
    for name in ("mass", "stiffness", "damping"):
        assert np.allclose(getattr(problem.building, name), getattr(reference.building, name), rtol=1e-12)
    modes = problem.building.modal_properties()
    assert np.allclose(modes.frequencies, [1.93, 5.71, 9.02], rtol=1e-9)
    assert np.allclose(modes.damping_ratios, [0.021, 0.018, 0.025], rtol=1e-9)
    assert "identified/building.toml" in problem.building.description
    assert problem.shaker_floor == 3 and problem.ground_motion.n_samples == reference.ground_motion.n_samples


def test_from_in_a_plant_file(tmp_path: Path) -> None:
    (tmp_path / "b.toml").write_text(IDENTIFIED)
    (tmp_path / "plant.toml").write_text('[building]\nfrom = "b.toml"\n[shaker]\npreset = "nees-ucla"\n')
    plant = load_plant(tmp_path / "plant.toml")
    assert plant.building.n_floors == 3 and plant.shaker_floor == 3


@pytest.mark.parametrize(
    ("building", "other", "pattern"),
    [
        ('from = "b.toml"\nmodel = "modal"', IDENTIFIED, r"building.from: given together with model"),
        ('from = "missing.toml"', None, r"building.from: file .*missing.toml.* not found"),
        ('from = "b.toml"', "[design]\ntime_step = 1\n", r"building.from: .*b.toml has no \[building\] table"),
        ('from = "b.toml"', "[building\n", r"building.from: .*not valid TOML"),
        ("from = 3", None, r"building.from: got 3; expected the path"),
        ('from = "b.toml"', '[building]\nfrom = "c.toml"\n', r"uses 'from' itself"),
        (
            'from = "b.toml"',
            IDENTIFIED.replace("[1.93, 5.71, 9.02]", "[1.93, -5.71, 9.02]"),
            r"building.from \(b.toml\): building.frequencies",
        ),
    ],
)
def test_from_errors(tmp_path: Path, building: str, other: str | None, pattern: str) -> None:
    if other is not None:
        (tmp_path / "b.toml").write_text(other)
    with pytest.raises(InputError, match=pattern) as error:
        load_problem(_problem(tmp_path, building))
    assert "\n" not in str(error.value)
