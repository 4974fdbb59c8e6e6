"""Ambient identification finds the building's modes and no others (issue 25).

Buildings of 2 to 12 stories, recorded by the virtual lab (its own simulation of
the true plant, ground noise and floor forces in 0.2-30 Hz, 3 % sensor noise),
identified in 0.5-25 Hz: every true mode under 0.95 x the band's top is found
within 2 %, and every mode returned is a true one (within 2 % of a mode under
the top). A mode in the last 5 % under the edge may be found or not: the band
cuts its peak. The records are the shortest the method asks for (200 periods of
the first mode and 10 %, at least 60 s).
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from lsss_opt import Building
from lsss_opt.identify import identify_ambient
from lsss_opt.lab import Ambient, Plant, simulate_test

TOP = 25.0  # [Hz]


def _building(stories: int, seed: int) -> Building:
    """Varied masses [kg] and stiffnesses, scaled so that the first mode is 2.5-3.5 Hz; damping 1.5-4 %."""
    rng = np.random.default_rng(seed)
    masses = rng.uniform(2.0e4, 6.0e4, stories)
    stiffness = rng.uniform(0.7, 1.3, stories) * np.linspace(1.0, 0.6, stories) * 1e8
    first = rng.uniform(2.5, 3.5)
    scale = (first / Building.from_shear(masses, stiffness, 0.02).modal_properties().frequencies[0]) ** 2
    return Building.from_shear(masses, stiffness * scale, rng.uniform(0.015, 0.04))


@pytest.mark.slow
@pytest.mark.parametrize("stories", range(2, 13))
def test_ambient_lab_buildings_exactly_the_modes_under_the_band_top(stories):
    building = _building(stories, seed=400 + stories)
    truth = building.modal_properties().frequencies
    duration = max(60.0, 220 / truth[0])  # 200 periods asked, 10 % over: the found frequency may be lower
    record = simulate_test(
        Plant(building),
        Ambient(ground_rms=0.01, force_rms=200.0, band=(0.2, 30.0)),
        duration=duration,
        rate=100.0,
        noise=0.03,
        seed=400 + stories,
    )
    data = np.column_stack([record.channel(f"a{i + 1}") for i in range(stories)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a numerical library's warning is the package's to say in words
        result = identify_ambient(data, record.time_step, masses=np.diag(building.mass), band=(0.5, TOP))
    found = result.frequencies
    for mode in truth[truth < 0.95 * TOP]:
        assert np.min(np.abs(found - mode)) / mode < 0.02, (mode, found, result.notes)
    under = truth[truth < TOP]
    for mode in found:
        assert np.min(np.abs(under - mode)) / mode < 0.02, (mode, under, result.notes)
    assert result.n_modes <= stories


@pytest.mark.parametrize("seed", [0, 1, 3])
def test_two_story_ambient_at_the_default_band_has_no_pole_of_the_excitation_edge(seed):
    """The issue's case: ground noise flat to 30 Hz, recorded at 200 Hz, searched to 80 Hz (the default).
    Before the checks, these records gave a third "mode" at 24.9-30.2 Hz (stable over the orders: the
    excitation's edge); now exactly the two modes, and a note saying what was dropped."""
    import tomllib
    from campaign_helpers import TWO_STORY

    from lsss_opt.problem import building_from_mapping

    building = building_from_mapping(tomllib.loads(TWO_STORY)["building"], base_dir=".")
    truth = building.modal_properties().frequencies
    record = simulate_test(
        Plant(building), Ambient(ground_rms=0.0196), duration=60.0, rate=200.0, noise=0.03, seed=seed
    )
    data = np.column_stack([record.channel("a1"), record.channel("a2")])
    result = identify_ambient(data, record.time_step, masses=np.diag(building.mass))
    assert result.band[1] == pytest.approx(80.0)
    assert result.n_modes == 2, (result.frequencies, result.notes)
    assert np.allclose(result.frequencies, truth, rtol=0.02)
    assert any("dropped" in note for note in result.notes), result.notes
