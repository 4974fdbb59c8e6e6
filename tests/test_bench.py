"""The solver benchmark: instance names, the --quick run's CSV, the summary maths."""

from __future__ import annotations

import csv
import math
import subprocess
import sys

import pytest

from lsss_opt.bench import COLUMNS, QUICK_INSTANCES, parse_instance, summarize
from lsss_opt.errors import InputError


def test_instance_names_round_trip():
    instance = parse_instance("shear20-n5000-csi-binding")
    assert (instance.n_stories, instance.n_steps, instance.csi, instance.limits) == (20, 5000, True, "binding")
    assert parse_instance("paper-n3618-nocsi-loose").n_stories == 3
    for bad in ("shear-n100-csi-loose", "paper-n10-csi-loose", "paper-n1000-csi-tight"):
        with pytest.raises(InputError, match="--instances"):
            parse_instance(bad)


def test_quick_run_writes_columns_and_verified_successes(tmp_path):
    out = tmp_path / "bench"
    done = subprocess.run(
        [sys.executable, "-m", "lsss_opt.cli", "bench", "--quick", "--out", str(out), "--solvers", "clarabel"],
        capture_output=True, text=True, timeout=600,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    with (out / "results.csv").open() as stream:
        reader = csv.DictReader(stream)
        assert tuple(reader.fieldnames) == COLUMNS
        rows = list(reader)
    assert {row["instance"] for row in rows} == set(QUICK_INSTANCES)
    assert any(row["success"] == "True" for row in rows)
    for row in rows:
        if row["success"] == "True":
            assert row["verified"] == "True" and row["status"] == "verified"
            assert float(row["max_violation"]) == 0.0
            assert float(row["gap"]) <= 1e-4
    assert "shifted geometric mean" in (out / "report.md").read_text()


def test_shifted_geometric_mean_and_exponent():
    rows = [
        {"solver": "s", "profile": "default", "success": True, "solve_time_s": t, "n_steps": n,
         "instance": f"paper-n{n}-csi-loose"}
        for t, n in ((1.0, 1000), (4.0, 2000), (16.0, 4000))
    ] + [{"solver": "s", "profile": "default", "success": False, "solve_time_s": 0.5, "n_steps": 8000,
          "instance": "paper-n8000-csi-loose"}]  # fmt: skip
    (item,) = summarize(rows, shift=1.0, time_limit=100.0)
    expected = math.exp((math.log(2) + math.log(5) + math.log(17) + math.log(101)) / 4) - 1
    assert item["shifted_geometric_mean_s"] == pytest.approx(expected)
    assert item["success_rate"] == 0.75
    assert item["time_exponent"] == pytest.approx(2.0)
