"""A run killed at any moment leaves the old outputs or the new ones, never a mix, and no temporaries (issue 25).

Each command runs as a subprocess into an ``--out`` that holds an earlier run's
files under the names it writes (an old file kept beside a new one is a mix).
It is killed with SIGINT and with SIGKILL the moment a temporary or staging
folder of its write phase shows in the folder (the watcher looks every 0.5 ms;
if the writes are done before it sees one, the run completes: the new set), and
``design`` with SIGINT mid-solve too, at its first progress line. After a SIGINT the folder holds no
temporary; after a SIGKILL (which no process can see) what is left names the
dead process and the next write into the folder or read from it
(``lsss_opt._atomic.settle``) removes it, finishing a commit that was under
way. Either way the outputs are then the old set, or the new one whole (every
file parses to its end, none is an old one).

The commit window itself (between the renames of a run's files) is hit on
purpose below: a process dies there by ``os._exit``.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from campaign_helpers import TWO_STORY, write_command, write_iterate_run, write_problem, write_records

from lsss_opt._atomic import _host, settle


def _cli(*argv: str) -> list[str]:
    return [sys.executable, "-m", "lsss_opt.cli", *argv]


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir() if p.is_file() and not p.name.startswith(".")}


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


@pytest.fixture(scope="module")
def lab(tmp_path_factory) -> dict[str, list[str]]:
    """Each command's arguments (without --out) on small inputs, and the files it writes."""
    from lsss_opt.lab import Ambient, load_plant, simulate_test
    from lsss_opt.recording import write_recording

    folder = tmp_path_factory.mktemp("kill")
    write_records(folder / "records")
    problem = write_problem(folder, "soft", "elcentro-a")
    plant = folder / "plant.toml"
    plant.write_text(TWO_STORY)
    ambient = simulate_test(load_plant(plant), Ambient(ground_rms=0.02), duration=60.0, rate=200.0, seed=3)
    record = write_recording(ambient, folder / "ambient.csv")
    command = write_command(folder / "command.csv", duration=10.0)
    trial = write_iterate_run(folder / "iterate")
    iterate = ["iterate", str(trial["problem"]), "--command", str(trial["command"]), "--measured"]
    return {
        "design": ["design", str(problem), "--report"],
        "identify": ["identify", str(record), "--kind", "ambient", "--floors", "a1,a2", "--masses", "30 t,25 t"],
        "simulate": ["simulate", str(plant), "--ambient", "--ground-rms", "0.002 g", "--duration", "120"],
        "export": ["export", str(command), "--format", "rpc3", "--rate", "20000", "--force"],
        "iterate": [*iterate, str(trial["recording"]), "--floors", "a1,a2", "--run-scale", "0.5"],
    }


#: The files each command writes in --out (a folder), or the one it writes (--out a file).
OUTPUTS = {
    "design": ("design.json", "command.csv", "report.html"),
    "identify": ("building.toml", "identification.json", "report.html"),
    "simulate": ("run.csv",),
    "export": ("drive.rsp",),
    "iterate": ("command.csv", "iteration.json", "report.html", "drive_002.drv"),
}


def _whole(path: Path) -> bool:
    """The file parses to its end, as its reader reads it."""
    from lsss_opt.recording import read_recording

    text = path.read_bytes()
    if path.suffix == ".json":
        return isinstance(json.loads(text), dict)
    if path.suffix == ".html":
        return text.rstrip().endswith(b"</html>")
    if path.suffix == ".toml":
        import tomllib

        return "building" in tomllib.loads(text.decode())
    if path.name == "command.csv":
        rows = text.decode().splitlines()
        return len(rows) > 2 and all(row.count(",") == rows[0].count(",") for row in rows)
    return read_recording(path).n_samples > 0


def _verdict(folder: Path, old: dict[str, bytes], names: tuple[str, ...]) -> str:
    found = _files(folder)
    if found == old:
        return "old"
    kept = sorted(name for name in found if old.get(name) == found[name])
    if set(found) == set(names) and not kept and all(_whole(folder / name) for name in found):
        return "new"
    return f"mix: {sorted(found)}, of them old: {kept}"


def _writing(name: str) -> bool:
    # A staging folder or a temporary of the outputs; not --out's probe, made and removed before any work.
    return name.startswith(".") and ".probe." not in name


def _kill(argv: list[str], folder: Path, *, signum: int, at: str) -> tuple[int, bool]:
    """Send ``signum`` when the first progress line appears (``at="progress"``) or when the write phase
    shows a temporary in ``folder`` (``at="write"``); the exit code, and whether the signal was sent."""
    process = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    os.set_blocking(process.stderr.fileno(), False)
    while process.poll() is None:
        if at == "progress" and process.stderr.read(1):
            break
        if at == "write" and any(_writing(entry.name) for entry in os.scandir(folder)):
            break
        time.sleep(0.0005)  # the write phase lasts milliseconds
    sent = process.poll() is None
    if sent:
        process.send_signal(signum)
    code = process.wait(timeout=120)
    process.stderr.close()
    return code, sent


#: (command, signal, when): every command killed both ways in its write phase, design also mid-solve.
POINTS = [
    ("design", signal.SIGINT, "progress"),
    *((command, signum, "write") for command in OUTPUTS for signum in (signal.SIGINT, signal.SIGKILL)),
    ("simulate", signal.SIGTERM, "write"),  # unwinds as SIGINT does (exit 143)
]


@pytest.mark.slow
@pytest.mark.parametrize(("command", "signum", "at"), POINTS)
def test_kill_leaves_old_or_new_never_a_mix(lab, tmp_path, command, signum, at):
    names = OUTPUTS[command]
    if command in ("design", "identify", "iterate"):
        folder = out = tmp_path / "out"
        out.mkdir()
        for name in names:  # an earlier run (of another problem) owned every file this run writes
            (out / name).write_text(f"an earlier run's {name}\n")
    else:
        folder, out = tmp_path, tmp_path / names[0]
        out.write_text("an earlier run's drive or recording\n")
    old = _files(folder)
    quiet = [] if at == "progress" else ["--quiet"]
    code, sent = _kill(_cli(*lab[command], "--out", str(out), *quiet), folder, signum=signum, at=at)
    print(f"{command} {signum!r} at {at}: {'sent' if sent else 'done before'}, exit {code}, left {_hidden(folder)}")
    if signum != signal.SIGKILL:
        assert _hidden(folder) == [], f"temporaries after {signum!r} (exit {code})"
        assert code in (-signum, 128 + signum) or not sent, code
    else:
        settle(folder)  # what the next run writing into the folder or reading from it does first
        assert _hidden(folder) == []
    verdict = _verdict(folder, old, names)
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
            # As Ctrl-C would, mid-commit. raise_signal delivers it to this (the main) thread at once:
            # os.kill(getpid()) may hand it to another thread (xdist's), seen only after the renames.
            signal.raise_signal(signal.SIGINT)
        real(source, target)

    monkeypatch.setattr(_atomic.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        _atomic.write_outputs(out, {"a.txt": "new a\n", "b.txt": "new b\n"}, owned=("a.txt", "b.txt"))
    assert sent and _files(out) == {"a.txt": b"new a\n", "b.txt": b"new b\n"}
    assert _hidden(out) == []
