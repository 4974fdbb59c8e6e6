"""Running a campaign on Dask: an embedded LocalCluster or the user's scheduler."""

from __future__ import annotations

import csv
import io
import json
import os
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._atomic import OutputError, check_out_folder, write_atomic
from ..errors import InputError, LsssError
from ._file import Campaign, CampaignCase
from ._html import campaign_html
from ._task import COLUMNS, ERROR, SCORE_COLUMNS, error_row, run_case

__all__ = ["CONNECT_TIMEOUT", "RETRIES", "CampaignResult", "read_rows", "run_campaign"]

#: Seconds to wait for a scheduler to answer before giving up.
CONNECT_TIMEOUT = 5.0
#: Dask retries of a case whose task raised an unexpected error (a deterministic
#: failure is a row, not an exception, and is not retried).
RETRIES = 2
#: Times a case may be on a worker that dies before it is given up (Dask's
#: ``distributed.scheduler.allowed-failures``; set so on the embedded cluster).
ALLOWED_FAILURES = 3

_SETTINGS_FILE = "campaign.json"

#: Ends the error of a row whose case did not fail by itself (a --resume runs it again).
NOT_FINAL = "(not final: --resume runs it again)"


@dataclass(frozen=True)
class CampaignResult:
    """What a campaign run produced.

    Attributes
    ----------
    rows : tuple of dict
        Every case's row (columns of :data:`COLUMNS`), in the campaign's case order.
    ran : int
        Cases run by this invocation (the others were already in ``campaign.csv``).
    csv_path, html_path : Path
        ``DIR/campaign.csv`` and ``DIR/campaign.html``.
    """

    rows: tuple[dict[str, Any], ...]
    ran: int
    csv_path: Path
    html_path: Path

    @property
    def failed(self) -> int:
        """Rows with status ``error``."""
        return sum(row["status"] == ERROR for row in self.rows)


def _text(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)  # round-trips exactly
    return str(value)


def _csv_line(row: dict[str, Any]) -> str:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerow([_text(row.get(column)) for column in COLUMNS])
    return buffer.getvalue()


_NUMERIC = {
    "max_reproducible_scale",
    "ls_max_scale",
    "nrms_at_max",
    "max_scale_tried",
    "max_reproducible_pga_g",
    *SCORE_COLUMNS,
    "seconds",
}
#: The columns of a ``campaign.csv`` written before the scorecard's (issue 24): its rows are kept by
#: ``--resume``, the new columns blank.
_EARLIER_COLUMNS = tuple(c for c in COLUMNS if c not in {"max_reproducible_pga_g", *SCORE_COLUMNS})


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The complete rows of a ``campaign.csv`` (numbers as floats, blanks as None);
    a line cut short by an interrupted run is left out."""
    try:
        with Path(path).open(newline="", encoding="utf-8") as stream:
            lines = list(csv.reader(stream))
    except UnicodeDecodeError:
        raise InputError("--resume", f"{path} is not UTF-8 text; expected the campaign.csv of an earlier run") from None
    rows = []
    if lines:
        header = lines[0]
        if tuple(header) not in (COLUMNS, _EARLIER_COLUMNS):
            raise InputError("--out", f"{path} is not a campaign.csv (header {','.join(header)!r})")
        for values in lines[1:]:
            if len(values) != len(header):
                continue
            row: dict[str, Any] = dict.fromkeys(COLUMNS, "") | dict(zip(header, values, strict=True))
            try:
                for key in _NUMERIC:
                    row[key] = float(row[key]) if row[key] != "" else None
            except ValueError:
                continue
            rows.append(row)
    return rows


def _settings(campaign: Campaign) -> dict[str, Any]:
    return {"design": campaign.design, "check": campaign.check.as_dict()}


def _fingerprints(campaign: Campaign) -> dict[str, str]:
    return {case.slug: case.fingerprint for case in campaign.cases}


def _client(address: str) -> Any:
    """A client of the scheduler at ``address``, or an InputError within 2 x CONNECT_TIMEOUT.

    Dask's own timeout does not cover a port that accepts the connection and never answers as a
    scheduler (another server): the client is made in a daemon thread, given up after that long.
    """
    import threading

    import dask
    from dask.distributed import Client

    timeout = f"{CONNECT_TIMEOUT:g}s"
    made: dict[str, Any] = {}

    def connect() -> None:
        with dask.config.set({"distributed.comm.timeouts.connect": timeout}):
            try:
                made["client"] = Client(address, timeout=timeout, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                made["error"] = " ".join(str(exc).split())[:200]

    thread = threading.Thread(target=connect, name="lsss-connect", daemon=True)
    thread.start()
    thread.join(2 * CONNECT_TIMEOUT)
    if "client" in made:
        return made["client"]
    reason = made.get("error", "the port accepted a connection but never answered as a Dask scheduler")
    raise InputError(
        "--scheduler",
        f"no Dask scheduler answered at {address!r} within {CONNECT_TIMEOUT:g} s ({reason}); start one"
        " with 'dask scheduler' and workers with 'dask worker ADDRESS', or leave --scheduler out",
    )


def _connect(scheduler: str | None, workers: int | None) -> tuple[Any, Any]:
    """A Dask client (and the LocalCluster it owns, if any)."""
    import logging

    import dask
    from dask.distributed import Client, LocalCluster

    from ._warm import SPAWN_ENV, THREAD_PINS, WORKER_CONFIG, WarmUp

    if scheduler is not None:
        client = _client(scheduler if "://" in scheduler else f"tcp://{scheduler}")
        client.register_plugin(WarmUp())  # on the workers there now and on those that join later
        return client, None
    n_workers = workers or os.cpu_count() or 1
    # The pins set before each worker process starts, so that numpy's OpenBLAS reads them when it
    # loads (Dask pins OpenMP, MKL and OpenBLAS by default, but not Rayon; a value in this process's
    # environment is kept, Dask's rule), and set again in the worker once it runs (``env``).
    spawn = {**dask.config.get("distributed.nanny.pre-spawn-environ", {}), **SPAWN_ENV}
    settings = {
        "distributed.scheduler.allowed-failures": ALLOWED_FAILURES,
        "distributed.nanny.pre-spawn-environ": spawn,
        **WORKER_CONFIG,
    }
    with dask.config.set(settings):
        cluster = LocalCluster(
            n_workers=n_workers,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            scheduler_port=0,
            dashboard_address="127.0.0.1:0",  # no fixed port to collide with another cluster
            silence_logs=logging.ERROR,
            env=THREAD_PINS,
        )
    client = Client(cluster, set_as_default=False)
    client.register_plugin(WarmUp())
    return client, cluster


def _check_run(
    campaign: Campaign, out: Path, *, scheduler: str | None, workers: int | None, resume: bool, retries: int
) -> tuple[dict[tuple[str, str, str], dict[str, Any]], list[str]]:
    """Every check of a run's arguments and of ``--out``, before anything is said or started.

    Returns the rows kept from an earlier ``campaign.csv`` (``--resume``) and the cases run again
    because their inputs changed.
    """
    changed: list[str] = []
    if scheduler is not None and workers is not None:
        raise InputError("--workers", "applies to the embedded LocalCluster only; the scheduler's workers are its own")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise InputError("--workers", f"got {workers!r}; expected a whole number >= 1")
    if isinstance(retries, bool) or not isinstance(retries, int) or retries < 0:
        raise InputError("--retries", f"got {retries!r}; expected a whole number >= 0")
    check_out_folder(out)
    csv_path, settings_path = out / "campaign.csv", out / _SETTINGS_FILE
    done: dict[tuple[str, str, str], dict[str, Any]] = {}
    if csv_path.exists():
        if not resume:
            raise InputError("--out", f"{str(out)!r} holds an earlier campaign.csv; pass --resume or another --out")
        try:
            earlier = json.loads(settings_path.read_text(encoding="utf-8")) if settings_path.exists() else {}
        except (ValueError, OSError):
            raise InputError("--resume", f"{settings_path} is unreadable; use another --out") from None
        if {k: earlier.get(k) for k in ("design", "check")} != json.loads(json.dumps(_settings(campaign))):
            raise InputError(
                "--resume",
                f"the campaign's [design]/[check] differ from those of the rows in {csv_path}; use another --out",
            )
        cases = {case.key: case for case in campaign.cases}
        stored = earlier.get("cases", {})
        for row in read_rows(csv_path):
            key = (row["building"], row["record"], row["placement"])
            if key not in cases:
                raise InputError(
                    "--resume",
                    f"{csv_path} has a row for {' x '.join(key)}, which is not in this campaign; use another --out",
                )
            if stored.get(cases[key].slug) != cases[key].fingerprint:
                changed.append(" x ".join(key))  # its building, record (file), shaker or settings changed
                continue
            if row["status"] == ERROR and row["error"].endswith(NOT_FINAL):
                continue  # a lost worker or an unexpected error: the case itself did not fail
            done[key] = row
    if scheduler is not None:
        _probe_scheduler(scheduler)
    return done, changed


def _probe_scheduler(scheduler: str) -> None:
    """An address a TCP connection reaches, before a Dask client is made (a client that fails to
    connect complains again when it is collected, and holds the process for seconds)."""
    import socket

    address = scheduler if "://" in scheduler else f"tcp://{scheduler}"
    protocol, _, rest = address.partition("://")
    if protocol not in ("tcp", "tls"):
        return  # another transport: Dask's client says what it needs
    host, sep, port = rest.rstrip("/").rpartition(":")
    if not sep or not port.isdigit() or not 0 < int(port) < 65536:
        raise InputError(
            "--scheduler", f"got {scheduler!r}; expected HOST:PORT with a port number, e.g. tcp://10.0.0.5:8786"
        )
    try:
        socket.create_connection((host.strip("[]") or "127.0.0.1", int(port)), timeout=CONNECT_TIMEOUT).close()
    except OSError as exc:
        reason = exc.strerror or type(exc).__name__
        raise InputError(
            "--scheduler",
            f"no Dask scheduler answered at {address!r} within {CONNECT_TIMEOUT:g} s ({reason}); start one"
            " with 'dask scheduler' and workers with 'dask worker ADDRESS', or leave --scheduler out",
        ) from None


def run_campaign(
    campaign: Campaign,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    retries: int = RETRIES,
    progress: Callable[[str], None] | None = None,
) -> CampaignResult:
    """Run every case of a campaign on Dask and write ``DIR/campaign.csv``,
    ``DIR/cases/<case>/capacity.json`` and ``report.html`` (the case's check report) and
    ``DIR/campaign.html`` (linking each case's report).

    Parameters
    ----------
    campaign
        From :func:`load_campaign`.
    out
        Folder for the results.
    scheduler
        Address of a running Dask scheduler (``tcp://host:8786``); None starts a
        ``LocalCluster`` of worker processes on this machine.
    workers
        Worker processes of the LocalCluster (default: the machine's cores).
    resume
        Keep the rows already in ``DIR/campaign.csv`` and run only the other cases.
    retries
        Dask retries of a task that raised unexpectedly.
    progress
        Called with a line: cases done, running and failed, as they change.

    Rows are appended to ``campaign.csv`` as cases finish (so an interrupted run
    loses none) and the file is rewritten in the campaign's case order at the end.
    """
    say = progress or (lambda _line: None)
    out = Path(out)
    done, changed = _check_run(campaign, out, scheduler=scheduler, workers=workers, resume=resume, retries=retries)
    csv_path = out / "campaign.csv"
    if changed:
        say(f"running again {len(changed)} case(s) whose inputs changed since: {', '.join(changed[:3])}...")
    todo = [case for case in campaign.cases if case.key not in done]
    needed = any(c.problem is not None for c in todo)
    # The user's scheduler before anything is written (a refusal writes nothing); the files before a local
    # cluster is started (a full disk stops the run at once, not after the workers are up).
    client, cluster = _connect(scheduler, None) if needed and scheduler is not None else (None, None)
    try:
        _start_files(campaign, out, done)
    except BaseException:
        if client is not None:
            client.close()
        raise
    if needed and scheduler is None:
        client, cluster = _connect(None, workers)
    unreadable = sum(case.problem is None for case in campaign.cases)
    local = f"a LocalCluster of {workers or os.cpu_count() or 1} worker processes"
    where = f"the scheduler at {scheduler}" if scheduler else local
    say(f"{len(campaign.cases)} cases ({unreadable} with an unreadable record) on {where}")
    try:
        if done:
            say(f"resuming: {len(done)} of {len(campaign.cases)} cases already in {csv_path}")
        with csv_path.open("ab", buffering=0) as stream:

            def record(
                row: dict[str, Any], capacity: dict[str, Any] | None, case: CampaignCase, report: str | None = None
            ) -> None:
                if capacity is not None:  # before the row: a row in campaign.csv means the case is complete
                    folder = out / "cases" / case.slug
                    folder.mkdir(exist_ok=True)
                    write_atomic(folder / "capacity.json", json.dumps(capacity, indent=2) + "\n")
                    if report is not None:
                        write_atomic(folder / "report.html", report)
                done[case.key] = row
                _append(stream, csv_path, _csv_line(row).encode("utf-8"))

            for case in todo:
                if case.problem is None:
                    record(error_row(case, case.error), None, case)
            runnable = [case for case in todo if case.problem is not None]
            if runnable:
                already_failed = sum(row["status"] == ERROR for row in done.values())
                _run_on_dask(
                    client,
                    runnable,
                    campaign,
                    retries,
                    record,
                    say,
                    len(campaign.cases) - len(runnable),
                    already_failed,
                )
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    rows = tuple(done[case.key] for case in campaign.cases if case.key in done)
    write_atomic(csv_path, ",".join(COLUMNS) + "\n" + "".join(_csv_line(row) for row in rows))
    html_path = out / "campaign.html"
    write_atomic(html_path, campaign_html(campaign, rows, folder=out))
    return CampaignResult(rows=rows, ran=len(todo), csv_path=csv_path, html_path=html_path)


def _start_files(campaign: Campaign, out: Path, done: dict[tuple[str, str, str], dict[str, Any]]) -> None:
    """``campaign.json`` and ``campaign.csv`` (the rows kept, complete ones only) and ``cases/``;
    a folder this made is removed again if they cannot be written."""
    import shutil

    made = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / "cases").mkdir(exist_ok=True)
        settings = {**_settings(campaign), "cases": _fingerprints(campaign)}
        write_atomic(out / _SETTINGS_FILE, json.dumps(settings, indent=2) + "\n")
        # Rewritten with the complete rows only: a line cut short by an interruption goes.
        rows = "".join(_csv_line(done[c.key]) for c in campaign.cases if c.key in done)
        write_atomic(out / "campaign.csv", ",".join(COLUMNS) + "\n" + rows)
    except (OutputError, OSError) as exc:
        if made:
            shutil.rmtree(out, ignore_errors=True)
        if isinstance(exc, OutputError):
            raise
        raise OutputError(out, exc.strerror or str(exc)) from None


def _append(stream: Any, path: Path, line: bytes) -> None:
    """Append a row whole or not at all (a full disk: the file is cut back, an OutputError names it)."""
    size = os.fstat(stream.fileno()).st_size
    try:
        view = memoryview(line)
        while view:
            view = view[stream.write(view) :]
        os.fsync(stream.fileno())
    except OSError as exc:
        os.ftruncate(stream.fileno(), size)
        raise OutputError(path, f"{exc.strerror or exc} while appending a row of {len(line)} bytes") from None


def _run_on_dask(
    client: Any,
    cases: Iterable[CampaignCase],
    campaign: Campaign,
    retries: int,
    record: Callable[[dict[str, Any], dict[str, Any] | None, CampaignCase, str | None], None],
    say: Callable[[str], None],
    already: int,
    already_failed: int,
) -> None:
    total = len(campaign.cases)
    futures = {
        client.submit(
            run_case, case, campaign.check, pure=False, retries=retries, key=f"lsss-case-{case.slug}-{i}"
        ): case
        for i, case in enumerate(cases)
    }
    pending = set(futures)
    failed = already_failed
    lost = 0
    shown = last = ""
    start = time.monotonic()
    if not client.scheduler_info().get("workers"):
        say("waiting for the scheduler's first worker (start one with 'dask worker ADDRESS')...")
    while pending:
        finished = {future for future in pending if future.done()}
        if not finished:
            time.sleep(0.25)
        pending -= finished
        for future in finished:
            case = futures[future]
            if future.status == "finished":
                result = future.result()
                row, capacity, report = result["row"], result["capacity"], result.get("report")
            elif future.status == "error":
                row, capacity, report = error_row(case, _failure(future.exception(), retries)), None, None
            else:  # cancelled: the scheduler or the connection went; nothing to say about the case
                lost += 1
                continue
            failed += row["status"] == ERROR
            record(row, capacity, case, report)
            last = f"; last: {' x '.join(case.key)}: " + (
                "error" if row["status"] == ERROR else _number(row["max_reproducible_scale"], row["binding_limit"])
            )
        keys = {future.key for future in pending}
        try:
            # A worker may hold a queued task beside the one it runs: at most a thread each runs.
            assigned = sum(key in keys for tasks in client.processing().values() for key in tasks)
            running = min(assigned, sum(client.nthreads().values()))
        except (OSError, TimeoutError):
            running = 0
        line = (
            f"campaign: {already + len(futures) - len(pending)}/{total} cases done, {running} running, {failed} failed"
        )
        if line != shown:
            say(f"{line} ({time.monotonic() - start:.0f} s{last})")
            shown, last = line, ""
        if client.status in ("closing", "closed", "failed"):
            lost += len(pending)
            break
    if lost:
        raise LsssError(
            f"lost the Dask scheduler with {lost} case(s) not run; the finished ones are in campaign.csv:"
            " run again with --resume"
        )


def _number(scale: float | None, binding: str) -> str:
    return "no reproducible scale" if scale is None else f"scale {scale:.4g} ({binding})"


def _failure(exc: BaseException | None, retries: int) -> str:
    if type(exc).__name__ == "KilledWorker":
        text = f"the case's workers died {ALLOWED_FAILURES} times (Dask's allowed-failures): {exc}"
    else:
        text = f"{type(exc).__name__} after {retries} Dask retries: {exc}"
    return f"{' '.join(text.split())[:300]} {NOT_FINAL}"
