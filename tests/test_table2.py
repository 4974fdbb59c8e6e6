"""The paper's Table II, every cell: reproduced within 0.02, or not reproduced with a written reason.

The paper's values are written out here again (not read from PAPER_TABLE2) so that a typo in the package's
copy fails a test.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.fft

from lsss_opt import PAPER_TABLE2, format_table2, newmark_explicit, reproduce_table2, simulate, solve_sparse
from lsss_opt.metrics import normalized_rms_error
from lsss_opt.table2 import TOLERANCE, compare_with_paper, table2_json
from lsss_opt.transfer_function import filter_poles, padded_length, transfer_function_filter

REASON = "reason"

#: (cell, the paper's value, the default variant's verdict, the frequency-domain variant's verdict):
#: a verdict is the tolerance the cell is reproduced within, or REASON where it is not.
CELLS = [
    ("tfm_x1.x3", 0.143, 0.02, 0.02),
    ("tfm_x1.x2", 0.077, 0.02, 0.02),
    ("tfm_x1.x1", 0.042, REASON, REASON),
    ("tfm_x1.a3", 0.913, REASON, REASON),
    ("tfm_x1.a2", 0.165, REASON, REASON),
    ("tfm_x1.a1", 0.074, 0.02, REASON),
    ("tfm_x2.x3", 0.082, 0.02, 0.02),
    ("tfm_x2.x2", 0.042, REASON, REASON),
    ("tfm_x2.x1", 0.108, 0.02, 0.02),
    ("tfm_x2.a3", 0.510, 0.02, 0.02),
    ("tfm_x2.a2", 0.056, 0.02, REASON),
    ("tfm_x2.a1", 0.801, REASON, REASON),
    ("tfm_x3.x3", 0.001, 0.02, 0.02),
    ("tfm_x3.x2", 0.126, 0.02, 0.02),
    ("tfm_x3.x1", 0.246, 0.02, 0.02),
    ("tfm_x3.a3", 0.002, REASON, 0.02),
    ("tfm_x3.a2", 0.698, 0.02, REASON),
    ("tfm_x3.a1", 1.292, 0.02, REASON),
    ("tfm_drift32.x3", 0.389, 0.02, 0.02),
    ("tfm_drift32.x2", 0.528, 0.02, 0.02),
    ("tfm_drift32.x1", 0.636, 0.02, 0.02),
    ("tfm_drift32.a3", 1.094, 0.02, 0.02),
    ("tfm_drift32.a2", 1.499, 0.02, REASON),
    ("tfm_drift32.a1", 1.700, 0.02, REASON),
    ("least_squares.x3", 0.043, 0.02, 0.02),
    ("least_squares.x2", 0.040, 0.02, 0.02),
    ("least_squares.x1", 0.116, 0.02, 0.02),
    ("least_squares.a3", 0.232, REASON, REASON),
    ("least_squares.a2", 0.138, 0.02, 0.02),
    ("least_squares.a1", 0.292, 0.02, 0.02),
    # The drift column's values in parentheses: story drifts (d) and story relative accelerations (r).
    ("tfm_drift32.d3", 0.001, 0.02, 0.02),
    ("tfm_drift32.d2", 0.442, 0.02, 0.02),
    ("tfm_drift32.d1", 0.636, 0.02, 0.02),
    ("tfm_drift32.r3", 0.009, REASON, 0.02),
    ("tfm_drift32.r2", 1.267, 0.02, 0.02),
    ("tfm_drift32.r1", 1.700, 0.02, REASON),
]
IDS = [cell[0] for cell in CELLS]


@pytest.fixture(scope="module")
def tables(paper_problem):
    return {variant: reproduce_table2(paper_problem, variant=variant) for variant in ("newmark", "frequency-domain")}


def _check_cell(table, key, paper, verdict):
    method, response = key.split(".")
    assert PAPER_TABLE2[method][response] == paper  # the package's copy of the paper
    computed = table.column(method).errors[response]
    cell = {cell.key: cell for cell in compare_with_paper(table)}[key]
    if verdict == REASON:
        # Listed as not reproduced, so it is not, and it says why: on screen and in the JSON.
        assert abs(computed - paper) > TOLERANCE
        assert not cell.reproduced and cell.reason and len(cell.reason) > 60
        assert f"{key} (ours {computed:.3f}, paper {paper:.3f}):" in format_table2(table)
        assert table2_json(table)["reasons"][key] == cell.reason
    else:
        assert computed == pytest.approx(paper, abs=verdict)
        assert cell.reproduced and cell.reason is None
        assert key not in table2_json(table)["reasons"]


@pytest.mark.parametrize(("key", "paper", "verdict", "_"), CELLS, ids=IDS)
def test_cell_default_variant(tables, key, paper, verdict, _):
    _check_cell(tables["newmark"], key, paper, verdict)


@pytest.mark.parametrize(("key", "paper", "_", "verdict"), CELLS, ids=IDS)
def test_cell_frequency_domain_variant(tables, key, paper, _, verdict):
    _check_cell(tables["frequency-domain"], key, paper, verdict)


def test_every_published_cell_is_listed():
    published = {f"{method}.{response}" for method, values in PAPER_TABLE2.items() for response in values}
    assert set(IDS) == published and len(IDS) == 36


def test_default_reproduces_more_cells_and_says_so(tables):
    text = format_table2(tables["newmark"])
    assert "variant: newmark (the default)" in text
    assert "Reproduced within 0.02: 23 of the 30 cells, and 5 of the drift column's 6" in text
    assert "Reproduced within 0.02: 18 of the 30 cells" in format_table2(tables["frequency-domain"])
    data = json.loads(json.dumps(table2_json(tables["newmark"])))
    assert data["variant"] == "newmark" and data["tolerance"] == 0.02
    assert set(data["reasons"]) == {key for key, reproduced in data["reproduced"].items() if not reproduced}
    assert data["errors"]["least_squares"]["x3"] == pytest.approx(0.043, abs=0.002)


def test_printout_names_record_step_and_method(tables):
    text = format_table2(tables["newmark"])
    assert "time step 0.01 s" in text and "Newmark explicit" in text and "linear interpolation" in text
    text = format_table2(tables["frequency-domain"])
    assert "time step 0.02 s" in text and "X = H(s) F(s)" in text
    assert tables["newmark"].as_dict().keys() == {"tfm_x1", "tfm_x2", "tfm_x3", "tfm_drift32", "least_squares"}


def test_unknown_variant_is_an_input_error(paper_problem):
    with pytest.raises(ValueError, match="variant"):
        reproduce_table2(paper_problem, variant="laplace")


# The claims the reasons rest on, recomputed.


def _lagged_newmark_errors(problem, floor, lag):
    """Errors of tfm_x<floor> with its command delayed by ``lag`` [s], as the newmark variant computes them."""
    building, n = problem.building, problem.building.n_floors
    motion = problem.record.resampled(problem.design.time_step)
    dt, signal = motion.time_step, motion.acceleration
    shaker_mass = problem.shaker.moving_mass
    poles = filter_poles(building, floor=floor, shaker_floor=3, shaker_mass=shaker_mass)
    n_fft = padded_length(signal.size, dt, poles)
    frequencies = scipy.fft.rfftfreq(n_fft, dt)
    transfer = transfer_function_filter(building, frequencies, floor=floor, shaker_floor=3, shaker_mass=shaker_mass)
    delay = np.exp(-2j * np.pi * frequencies * lag)
    command = scipy.fft.irfft(scipy.fft.rfft(signal, n_fft) * transfer * delay, n_fft)[: signal.size]
    load = np.zeros(n)
    load[2] = -shaker_mass
    base = simulate(newmark_explicit(building, -building.mass @ np.ones(n), dt), np.r_[0.0, signal])[1:]
    top = simulate(newmark_explicit(building, load, dt), np.r_[0.0, command])[1:]
    return normalized_rms_error(base[:, :n], top[:, :n])


def test_a_2_5_ms_lag_of_the_t1_and_t2_commands_fits_the_matched_floors(paper_problem):
    # The reason of tfm_x1.x1 / tfm_x2.x2: the lag fits both 0.042s and predicts T2's floor-1 0.108.
    t1 = _lagged_newmark_errors(paper_problem, 1, 0.0025)
    t2 = _lagged_newmark_errors(paper_problem, 2, 0.0025)
    assert t1[0] == pytest.approx(0.042, abs=0.002) and t2[1] == pytest.approx(0.042, abs=0.002)
    assert t2[0] == pytest.approx(0.108, abs=0.005)
    assert _lagged_newmark_errors(paper_problem, 1, 0.0)[0] < 0.01  # and without it, the match is close


def test_t1_roof_acceleration_is_set_by_content_above_25_hz(tables):
    # The record at 0.02 s has nothing above 25 Hz; interpolated to 0.01 s it has some, and |T1| grows as f^2.
    coarse = tables["frequency-domain"].column("tfm_x1").errors["a3"]
    fine = tables["newmark"].column("tfm_x1").errors["a3"]
    assert coarse < 0.5 * fine
    assert tables["frequency-domain"].column("tfm_x1").time_step == 0.02


def test_least_squares_roof_acceleration_does_not_depend_on_the_weights(paper_problem):
    # The reason of least_squares.a3: weighting z = [x; dt v; dt^2 a] differently leaves 0.181.
    building, n = paper_problem.building, paper_problem.building.n_floors
    motion = paper_problem.record.resampled(0.01)
    load = np.zeros(n)
    load[2] = -paper_problem.shaker.moving_mass
    base = simulate(newmark_explicit(building, -building.mass @ np.ones(n), 0.01), np.r_[0.0, motion.acceleration])
    top = newmark_explicit(building, load, 0.01)
    roof = 3 * n - 1  # dt^2 times the roof's acceleration
    errors = []
    unscaled = np.r_[np.ones(n), np.full(n, 100.0), np.full(n, 1e4)]  # [x; v; a] for dt = 0.01 s
    for weights in (np.ones(3 * n), np.r_[np.ones(n), np.full(2 * n, 1e-6)], unscaled):
        states = solve_sparse(top, base[1:], weights=weights).states
        errors.append(normalized_rms_error(base[1:, roof], states[:, roof]))
    assert errors == pytest.approx([0.181] * 3, abs=0.002)
