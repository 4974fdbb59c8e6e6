"""The paper's Table II, reproduced (published values in PAPER_TABLE2)."""

from __future__ import annotations

import pytest

from lsss_opt import PAPER_TABLE2, format_table2, reproduce_table2


@pytest.fixture(scope="module")
def table(paper_problem):
    return reproduce_table2(paper_problem)


@pytest.mark.parametrize("floor", [1, 2, 3])
def test_least_squares_displacements_within_0_005(table, floor):
    computed = table.column("least_squares").errors[f"x{floor}"]
    assert computed == pytest.approx(PAPER_TABLE2["least_squares"][f"x{floor}"], abs=0.005)


@pytest.mark.parametrize("floor", [1, 2, 3])
def test_least_squares_accelerations_within_0_06(table, floor):
    computed = table.column("least_squares").errors[f"a{floor}"]
    assert computed == pytest.approx(PAPER_TABLE2["least_squares"][f"a{floor}"], abs=0.06)


@pytest.mark.parametrize("method", ["tfm_x1", "tfm_x2", "tfm_x3", "tfm_drift32"])
def test_transfer_function_columns(table, method):
    column = table.column(method)
    assert column.target is not None
    assert column.errors[column.target] < 0.01
    for floor in (1, 2, 3):
        key = f"x{floor}"
        if key == column.target:
            continue
        assert column.errors[key] == pytest.approx(PAPER_TABLE2[method][key], abs=0.02), key


def test_drift_column_story_errors(table):
    # The paper's parenthesised values: story drifts under T32.
    column = table.column("tfm_drift32")
    for key in ("d2", "d1"):
        assert column.errors[key] == pytest.approx(PAPER_TABLE2["tfm_drift32"][key], abs=0.02)


def test_printout_names_record_step_and_method(table):
    text = format_table2(table)
    assert "0.02 s" in text and "0.01 s" in text
    assert "Newmark explicit" in text and "frequency domain" in text
    assert "linear interpolation" in text
    assert table.as_dict().keys() == {"tfm_x1", "tfm_x2", "tfm_x3", "tfm_drift32", "least_squares"}
    assert all(set(row) == {"x1", "x2", "x3", "a1", "a2", "a3"} for row in table.as_dict().values())
