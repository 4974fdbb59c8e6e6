"""Shared fixtures: the paper's example problem."""

from __future__ import annotations

from pathlib import Path

import pytest

from lsss_opt import Problem, load_problem

PROBLEMS = Path(__file__).resolve().parents[1] / "problems"


@pytest.fixture(scope="session")
def paper_problem() -> Problem:
    """The seed paper's example (three-story frame, El Centro x 0.15, 0.01 s)."""
    return load_problem(PROBLEMS / "yu2005_elcentro.toml")
