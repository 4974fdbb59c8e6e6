"""The workers' set-up: one thread of BLAS and Rayon each, the design modules imported once.

Imported where a Dask client is made (it needs ``distributed``), never by ``import
lsss_opt.campaign``.
"""

from __future__ import annotations

import os

from distributed import WorkerPlugin

__all__ = ["SPAWN_ENV", "THREAD_PINS", "WORKER_CONFIG", "WarmUp"]

#: The thread pools a case's libraries start, each held to one thread: a worker runs one case
#: on one thread (``threads_per_worker=1``, a worker a core), so more would oversubscribe the
#: cores the other workers use (numpy/scipy's OpenBLAS, MKL or OpenMP; clarabel's Rayon).
THREAD_PINS = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "RAYON_NUM_THREADS": "1",
}


#: The embedded cluster's environment before a worker process starts: the pins, and not Dask's
#: ``MALLOC_TRIM_THRESHOLD_=65536``, which turns off glibc's adaptive mmap threshold: a case's
#: arrays are then mapped and unmapped afresh each time, 190,000 page faults and 0.5 s of system
#: time a 4-s case measured here (None unsets it; a value already in this process's environment,
#: e.g. left by another LocalCluster started here, is kept, Dask's rule).
SPAWN_ENV: dict[str, str | None] = {**THREAD_PINS, "MALLOC_TRIM_THRESHOLD_": None}

#: Dask settings of the embedded cluster's workers. Dask's statistical profiler samples the running
#: task's stack every 10 ms, holding the GIL as it does: 10 % of a case's CPU time measured here,
#: for a dashboard a campaign never shows.
WORKER_CONFIG: dict[str, object] = {"distributed.worker.profile.enabled": False}


class WarmUp(WorkerPlugin):
    """Runs on every worker as it joins (the embedded cluster's and a user's scheduler's alike):
    the thread pins for libraries not yet loaded, then the capacity check's modules imported,
    so the first case on a worker computes rather than imports."""

    idempotent = True  # registered again by a second campaign on the same scheduler: a no-op
    name = "lsss-warm-up"

    def setup(self, worker: object) -> None:
        """Pin the thread pools (a value the worker was started with is kept) and import."""
        for key, value in THREAD_PINS.items():
            os.environ.setdefault(key, value)  # read by each library when it first loads
        # What the first check loads lazily (0.4 s of a 2-s case here), for the worker's cases to come.
        # The packages import their names on first use: the names a check calls are asked for, so that their
        # modules load here. A worker of a user's scheduler that cannot import lsss_opt is left alone: its
        # cases fail one by one with the reason in their rows, as they did before this plugin.
        try:
            from .. import capacity, design, least_squares

            _ = (capacity.check_capacity, capacity.paper_method_demands, design.design_command, design.verify_command)
            _ = least_squares.solve_sparse
        except ImportError:
            return
