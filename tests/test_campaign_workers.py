"""The embedded cluster's workers as a case runs on them: thread pools pinned, glibc's malloc left
adaptive, Dask's profiler off, the capacity check's modules imported before the first case."""

from __future__ import annotations

import os
import sys

import pytest

from lsss_opt.campaign._run import _connect
from lsss_opt.campaign._warm import THREAD_PINS

pytestmark = pytest.mark.slow  # a LocalCluster of one worker process: 1-5 s (the load)


def _worker_state() -> dict:
    import dask

    names = (*THREAD_PINS, "MALLOC_TRIM_THRESHOLD_")
    return {
        "env": {name: os.environ.get(name) for name in names},
        "profile": dask.config.get("distributed.worker.profile.enabled"),
        "warm": all(
            f"lsss_opt.{name}" in sys.modules
            for name in ("capacity._check", "design.designer", "design.verify", "least_squares")
        ),
    }


def test_embedded_workers_are_pinned_and_warm(monkeypatch):
    monkeypatch.delenv("MALLOC_TRIM_THRESHOLD_", raising=False)
    for name in THREAD_PINS:  # restored after the test: Dask's nanny sets them in this process too
        monkeypatch.delenv(name, raising=False)
    client, cluster = _connect(None, 1)
    try:
        (state,) = client.run(_worker_state).values()
    finally:
        client.close()
        cluster.close()
    assert state["env"] == {**THREAD_PINS, "MALLOC_TRIM_THRESHOLD_": None}
    assert state["profile"] is False
    assert state["warm"]
