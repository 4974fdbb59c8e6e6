"""A run killed at any moment leaves the old outputs or the new ones, never a mix, and no temporaries (issue 25).

Each command runs as a subprocess into an ``--out`` that holds an earlier run's
files (of another problem: an old file kept beside a new one is a mix). It is
killed (SIGKILL, SIGINT) at points spread over its run: when a progress line
appears, or at a share of an uninterrupted run's wall time. After a SIGINT the
folder holds no temporary; after a SIGKILL (which no process can see) what is
left names the dead process and the next write into the folder
(``lsss_opt._atomic.settle``) removes it, finishing a commit that was under way;
either way the outputs are then the old set or the new, whole.

The commit window itself (between the renames of a run's files) is hit on
purpose: a process dies there by ``os._exit``.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from campaign_helpers import TWO_STORY, write_problem, write_records

from lsss_opt._atomic import _host, settle


def _cli(*argv: str) -> list[str]:
    return [sys.executable, "-m", "lsss_opt.cli", *argv]


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")}


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.fixture(scope="module")
def lab(tmp_path_factory) -> dict:
    """Inputs and one uninterrupted run of each command (its outputs and wall time), made once."""
    folder = tmp_path_factory.mktemp("kill")
    write_records(folder / "records")
    problem = write_problem(folder, "soft", "elcentro-a")
    plant = folder / "plant.toml"
    plant.write_text(TWO_STORY)
    runs = {
        "design": ["design", str(problem), "--report"],
        "simulate": ["simulate", str(plant), "--ambient", "--ground-rms", "0.002 g", "--duration", "60", "--seed", "3"],
    }
    reference: dict[str, tuple[dict[str, bytes], float]] = {}
    for name, argv in runs.items():
        out = folder / ("ref_" + name + (".csv" if name == "simulate" else ""))
        start = time.monotonic()
        subprocess.run(_cli(*argv, "--out", str(out), "--quiet"), check=True, capture_output=True)
        reference[name] = (_files(out) if out.is_dir() else {out.name: out.read_bytes()}, time.monotonic() - start)
    runs["identify"] = [
        "identify", str(folder / "ref_simulate.csv"), "--kind", "ambient", "--floors", "a1,a2", "--masses", "30 t,25 t"
    ]  # fmt: skip
    runs["export"] = ["export", str(folder / "ref_design" / "command.csv"), "--format", "rpc3", "--rate", "4000"]
    for name in ("identify", "export"):
        out = folder / ("ref_" + name + (".rsp" if name == "export" else ""))
        start = time.monotonic()
        subprocess.run(_cli(*runs[name], "--out", str(out), "--quiet"), check=True, capture_output=True)
        reference[name] = (_files(out) if out.is_dir() else {out.name: out.read_bytes()}, time.monotonic() - start)
    return {"runs": runs, "reference": reference}


#: Files whose bytes are the same run to run (the others hold times or dates).
DETERMINISTIC = {"command.csv", "building.toml", "identification.json", "ref_simulate.csv"}


def _verdict(found: dict[str, bytes], old: dict[str, bytes], new: dict[str, bytes]) -> str:
    if found == old:
        return "old"
    whole = all(data and (data == new[name] or name not in DETERMINISTIC) for name, data in found.items())
    if set(found) == set(new) and not any(old.get(name) == data for name, data in found.items()) and whole:
        return "new"
    return f"mix: {sorted(found)} (old: {sorted(n for n in found if old.get(n) == found[n])})"


def _kill_at(argv: list[str], *, signum: int, line: str | None, delay: float) -> int:
    """Start the CLI, wait for a stderr line holding ``line`` (or ``delay`` seconds), send ``signum``."""
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seen = threading.Event()

    def watch() -> None:
        for text in process.stderr:
            if line is not None and line in text:
                seen.set()
        seen.set()  # the process ended

    threading.Thread(target=watch, daemon=True).start()
    seen.wait(timeout=None if line is not None else delay)
    if process.poll() is None:
        process.send_signal(signum)
    return process.wait(timeout=120)


#: (command, signal, progress line to kill at or None, share of the reference run's wall time)
POINTS = [
    ("design", signal.SIGINT, "solving with", 0.0),
    ("design", signal.SIGKILL, "drawing the design report", 0.0),
    ("design", signal.SIGKILL, None, 0.97),
    ("identify", signal.SIGINT, None, 0.6),
    ("identify", signal.SIGKILL, None, 0.95),
    ("simulate", signal.SIGINT, None, 0.8),
    ("simulate", signal.SIGKILL, None, 0.97),
    ("export", signal.SIGINT, None, 0.85),
    ("export", signal.SIGKILL, None, 0.97),
]


@pytest.mark.slow
@pytest.mark.parametrize(("command", "signum", "line", "share"), POINTS)
def test_kill_leaves_old_or_new_never_a_mix(lab, tmp_path, command, signum, line, share):
    new, wall = lab["reference"][command]
    if command in ("design", "identify"):
        out = tmp_path / "out"
        out.mkdir()
        for name in new:  # an earlier run of another problem owned every file this run writes
            (out / name).write_text(f"an earlier run's {name}\n")
        folder = out
    else:
        out = tmp_path / next(iter(new))
        out.write_text("an earlier run's drive or recording\n")
        folder = tmp_path
        new = {out.name: next(iter(new.values()))}
    old = _files(folder)
    argv = _cli(*lab["runs"][command], "--out", str(out), *([] if line else ["--quiet"]))
    code = _kill_at(argv, signum=signum, line=line, delay=share * wall)
    if signum == signal.SIGINT:
        assert _hidden(folder) == [], f"temporaries after SIGINT (exit {code})"
    else:
        settle(folder)  # what the next run into the folder does first
        assert _hidden(folder) == []
    verdict = _verdict(_files(folder), old, new)
    assert verdict in ("old", "new"), (verdict, code)


def test_a_death_between_the_renames_is_finished_by_the_next_write(tmp_path):
    """``os._exit`` after the first of three renames: the journal was whole, so settle completes the set."""
    out = tmp_path / "out"
    out.mkdir()
    for name in ("a.txt", "b.txt", "c.txt"):
        (out / name).write_text(f"old {name}\n")
    script = (
        "import os, sys\n"
        "import lsss_opt._atomic as atomic\n"
        "real = os.replace\n"
        "count = []\n"
        "def dying(src, dst):\n"
        "    real(src, dst)\n"
        "    if not str(dst).endswith('.json'):\n"
        "        count.append(dst)\n"
        "        if len(count) == 1:\n"
        "            os._exit(9)\n"
        "atomic.os.replace = dying\n"
        "files = {'a.txt': 'new a\\n', 'b.txt': 'new b\\n'}\n"
        "atomic.write_outputs(sys.argv[1], files, owned=('a.txt', 'b.txt', 'c.txt'))\n"
    )
    done = subprocess.run([sys.executable, "-c", script, str(out)], capture_output=True, text=True)
    assert done.returncode == 9, done.stderr
    assert (out / "a.txt").read_text() == "new a\n" and (out / "b.txt").read_text() == "old b.txt\n"  # mid-commit
    assert any(name.endswith(".commit.json") for name in _hidden(out))
    settle(out)
    assert _files(out) == {"a.txt": b"new a\n", "b.txt": b"new b\n"}  # c.txt, not written by the run, removed
    assert _hidden(out) == []


def test_a_death_before_the_journal_leaves_the_old_set(tmp_path):
    """``os._exit`` while the staging folder is written: the folder keeps the old files; settle removes the stage."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "a.txt").write_text("old a\n")
    script = (
        "import os, sys\n"
        "import lsss_opt._atomic as atomic\n"
        "atomic._fsync = lambda path: os._exit(9)\n"
        "atomic.write_outputs(sys.argv[1], {'a.txt': 'new a\\n'}, owned=('a.txt',))\n"
    )
    done = subprocess.run([sys.executable, "-c", script, str(out)], capture_output=True, text=True)
    assert done.returncode == 9, done.stderr
    assert _files(out) == {"a.txt": b"old a\n"}
    assert any(".stage." in name for name in _hidden(out))
    settle(out)
    assert _files(out) == {"a.txt": b"old a\n"} and _hidden(out) == []
    live = out / f".lsss-{_host()}-{os.getpid()}.stage.x"  # a live process's files are never touched
    live.mkdir()
    settle(out)
    assert live.is_dir()


@pytest.mark.skipif(not hasattr(signal, "SIGINT"), reason="no SIGINT here")
def test_ctrl_c_during_the_renames_waits_for_them(tmp_path, monkeypatch):
    """A SIGINT that arrives between the renames is held: the new set is whole, then the interrupt acts."""
    from lsss_opt import _atomic

    out = tmp_path / "out"
    out.mkdir()
    for name in ("a.txt", "b.txt"):
        (out / name).write_text(f"old {name}\n")
    real = _atomic.os.replace
    sent = []

    def interrupted(source, target):
        if not sent and not str(target).endswith(".json"):
            sent.append(target)
            os.kill(os.getpid(), signal.SIGINT)  # as Ctrl-C would, mid-commit
        real(source, target)

    monkeypatch.setattr(_atomic.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _atomic.write_outputs(out, {"a.txt": "new a\n", "b.txt": "new b\n"}, owned=("a.txt", "b.txt"))
    assert sent and _files(out) == {"a.txt": b"new a\n", "b.txt": b"new b\n"}
    assert _hidden(out) == []
