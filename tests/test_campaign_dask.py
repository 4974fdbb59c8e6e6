"""Campaigns on Dask: the embedded LocalCluster and an external scheduler, a lost
worker, --resume; every result against single capacity checks run here."""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from campaign_helpers import SCALES, write_campaign, write_problem

from lsss_opt.campaign import COLUMNS, load_campaign, read_rows, run_campaign
from lsss_opt.capacity import check_capacity
from lsss_opt.problem import load_problem

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[1]
RESULT_COLUMNS = [column for column in COLUMNS if column != "seconds"]


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def _dask(*args, log):
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    return subprocess.Popen(
        [str(Path(sys.executable).parent / "dask"), *args],
        stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True,
    )  # fmt: skip


def _stop(process):
    if process.poll() is None:
        os.killpg(process.pid, signal.SIGKILL)  # the process and its children (a worker's nanny): a machine lost
    process.wait(timeout=30)


def _wait_for_workers(address, count, deadline=90.0):
    from dask.distributed import Client

    with Client(address, timeout="30s", set_as_default=False) as client:
        client.wait_for_workers(count, timeout=deadline)


def _results(rows):
    return [{column: row[column] for column in RESULT_COLUMNS} for row in rows]


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    return tmp_path_factory.mktemp("campaign")


@pytest.fixture(scope="module")
def external(folder):
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, started first so
    that they come up while the single checks run; all killed at the end."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    log = (folder / "dask.log").open("w")
    processes = [_dask("scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard", log=log)]
    try:
        for index in range(2):
            processes.append(
                _dask("worker", address, "--host", "127.0.0.1", "--nthreads", "1", "--no-dashboard",
                      "--name", f"worker-{index}", log=log)
            )  # fmt: skip
        yield address, processes
    finally:
        for process in processes:
            _stop(process)
        log.close()


@pytest.fixture(scope="module")
def campaign_file(folder):
    return write_campaign(folder)


@pytest.fixture(scope="module")
def single_checks(folder, external):
    """max_reproducible_scale of each case from its own problem file, as ``lsss-opt check`` reads it."""
    scales = {}
    for building in ("soft", "stiff"):
        for record in ("elcentro-a", "elcentro-b"):
            problem = load_problem(write_problem(folder, building, record))
            report = check_capacity(problem, scales=SCALES, nrms_threshold=0.15)
            scales[(building, record)] = report.max_reproducible_scale
    return scales


@pytest.fixture(scope="module")
def local_run(campaign_file, folder, single_checks):
    lines = []
    # One worker process: the embedded cluster's answers are what this checks (two workers' pinning and speed are
    # tests/test_campaign_workers.py's and the benchmark's); a second process is a second import of the package.
    result = run_campaign(load_campaign(campaign_file), folder / "local", workers=1, progress=lines.append)
    return result, lines


def test_local_cluster_matches_single_checks(local_run, single_checks, folder):
    result, lines = local_run
    rows = {(r["building"], r["record"]): r for r in read_rows(folder / "local" / "campaign.csv")}
    assert len(rows) == 6 and result.ran == 6
    for key, scale in single_checks.items():
        assert rows[key]["status"] == ("reproducible" if scale is not None else "not reproducible")
        assert rows[key]["max_reproducible_scale"] == scale  # same problem, same solver: identical
        assert rows[key]["error"] == ""
    # The grid's scales only (no search between them): each answer is one of them; each names the limit that
    # stops it.
    assert all(scale is None or scale in SCALES for scale in single_checks.values())
    assert {rows[key]["binding_limit"] for key in single_checks} <= {"stroke", "force", "flow", "none"}
    for building in ("soft", "stiff"):
        broken = rows[(building, "broken")]
        assert broken["status"] == "error" and "broken.txt" in broken["error"] and "line 2" in broken["error"]
    # Per case, its capacity.json, with the same answer as the row.
    page = (folder / "local" / "campaign.html").read_text()
    for key, scale in single_checks.items():
        data = json.loads((folder / "local" / "cases" / f"{key[0]}__{key[1]}__roof" / "capacity.json").read_text())
        assert data["max_reproducible_scale"] == scale and data["case"]["building"] == key[0]
        # and its report, linked from the campaign's page (issue 24)
        report = folder / "local" / "cases" / f"{key[0]}__{key[1]}__roof" / "report.html"
        assert "Fidelity as earthquake engineers score it" in report.read_text()
        assert f'href="cases/{key[0]}__{key[1]}__roof/report.html"' in page
    # Progress on the futures: done, running and failed as they change.
    assert any("6/6 cases done, 0 running, 2 failed" in line for line in lines)
    assert any("/6 cases done, " in line and "6/6" not in line and " 0 running" not in line for line in lines)


def test_resume_repeats_no_finished_case(local_run, campaign_file, folder, external):
    out = folder / "resumed"
    shutil.copytree(folder / "local", out)
    csv_path = out / "campaign.csv"
    lines = csv_path.read_text().splitlines(keepends=True)
    kept = lines[:5]  # header + four finished cases
    csv_path.write_text("".join(kept) + lines[5][:20])  # and a line cut short by the interruption
    _wait_for_workers(external[0], 2)
    again = run_campaign(load_campaign(campaign_file), out, scheduler=external[0], resume=True)
    assert again.ran == 2
    after = csv_path.read_text().splitlines(keepends=True)
    # The finished cases are kept as they were (their seconds too: not run again).
    assert all(line in after for line in kept[1:])
    assert _results(again.rows) == _results(read_rows(folder / "local" / "campaign.csv"))
    # Resuming a finished campaign runs nothing and starts no cluster.
    start = time.monotonic()
    assert run_campaign(load_campaign(campaign_file), out, resume=True).ran == 0
    assert time.monotonic() - start < 10.0
    # Without --resume an earlier campaign is not overwritten.
    with pytest.raises(ValueError, match="--resume"):
        run_campaign(load_campaign(campaign_file), out)


def test_unexpected_error_is_retried_then_a_row_resume_runs_again(campaign_file, folder, external):
    campaign = load_campaign(campaign_file)
    # Not a Problem: check_capacity fails with AttributeError, which is no input error of the case.
    odd = dataclasses.replace(campaign.cases[1], problem="not a problem")
    campaign = dataclasses.replace(campaign, cases=(odd,))
    _wait_for_workers(external[0], 2)
    result = run_campaign(campaign, folder / "odd", scheduler=external[0], retries=1)
    (row,) = result.rows
    assert row["status"] == "error" and row["error"].startswith("AttributeError after 1 Dask retries")
    assert row["error"].endswith("(not final: --resume runs it again)")
    assert run_campaign(campaign, folder / "odd", scheduler=external[0], retries=0, resume=True).ran == 1


def test_external_scheduler_survives_a_lost_worker(local_run, campaign_file, folder, external):
    address, processes = external
    _wait_for_workers(address, 2)
    out = folder / "external"
    campaign = subprocess.Popen(
        [sys.executable, "-m", "lsss_opt.cli", "campaign", str(campaign_file), "--out", str(out),
         "--scheduler", address],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)),
    )  # fmt: skip
    from dask.distributed import Client

    try:
        # Kill a worker while it runs a case, once the first case computed on the cluster is in
        # (the two broken-record rows are written before anything runs).
        csv_path = out / "campaign.csv"
        busy = None
        with Client(address, timeout="30s", set_as_default=False) as client:
            deadline = time.monotonic() + 180
            while time.monotonic() < deadline and campaign.poll() is None and busy is None:
                if csv_path.exists() and len(read_rows(csv_path)) >= 3:
                    workers = client.scheduler_info()["workers"]
                    running = [
                        a for a, tasks in client.processing().items() if any("lsss-case" in str(t) for t in tasks)
                    ]
                    busy = workers[running[0]]["name"] if running else None
                time.sleep(0.05)
        assert busy is not None and len(read_rows(csv_path)) < 6
        _stop(processes[1 + int(str(busy).rsplit("-", 1)[1])])
        stdout, stderr = campaign.communicate(timeout=240)
    finally:
        _stop(campaign)
    assert campaign.returncode == 0, stderr
    assert "6 cases (6 run now), 2 failed" in stdout
    assert _results(read_rows(csv_path)) == _results(read_rows(folder / "local" / "campaign.csv"))
