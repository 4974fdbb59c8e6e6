"""A full disk is one line naming the path and the space needed, exit 1, nothing partial (issue 25).

On a small tmpfs (mounted where the machine allows it: root with CAP_SYS_ADMIN,
as CI runs; skipped otherwise) every command that writes meets a disk without
room for its outputs; a mid-write ENOSPC (the disk filled by another process
after the space was checked) is simulated in-process, so it runs everywhere.
"""

from __future__ import annotations

import errno
import os
import shutil
import subprocess
from pathlib import Path

import pytest
from campaign_helpers import TWO_STORY, write_campaign, write_command, write_problem, write_records

from lsss_opt.cli import main


@pytest.fixture(scope="module")
def inputs(tmp_path_factory) -> dict[str, Path]:
    from lsss_opt.lab import Ambient, load_plant, simulate_test
    from lsss_opt.recording import write_recording

    folder = tmp_path_factory.mktemp("disk_inputs")
    write_records(folder / "records")
    plant = folder / "plant.toml"
    plant.write_text(TWO_STORY)
    record = simulate_test(load_plant(plant), Ambient(ground_rms=0.02), duration=60.0, rate=200.0, seed=4)
    return {
        "problem": write_problem(folder, "soft", "elcentro-a"),
        "plant": plant,
        "ambient": write_recording(record, folder / "ambient.csv"),
        "command": write_command(folder / "command.csv"),
        "campaign": write_campaign(folder / "campaign"),
    }


@pytest.fixture
def small_disk(tmp_path):
    """A 192 KiB tmpfs holding an earlier run's files, with about 70 KiB left free."""
    mount = tmp_path / "disk"
    mount.mkdir()
    if not hasattr(os, "geteuid") or os.geteuid() != 0 or shutil.which("mount") is None:
        pytest.skip("mounting a tmpfs needs root and mount(8)")
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=192k", "tmpfs", str(mount)], capture_output=True)
    if done.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode(errors='replace').strip()}")
    try:
        stat = os.statvfs(mount)
        (mount / "filler").write_bytes(b"\0" * (stat.f_bavail * stat.f_frsize - 70 * 1024))
        yield mount
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


def _state(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
@pytest.mark.parametrize("command", ["design", "identify", "export", "simulate", "campaign"])
def test_full_disk_is_one_line_exit_1_and_nothing_partial(command, inputs, small_disk, capsys):
    out = small_disk / "out"
    argv = {
        "design": ["design", str(inputs["problem"]), "--out", str(out)],
        "identify": ["identify", str(inputs["ambient"]), "--kind", "ambient", "--floors", "a1,a2", "--out", str(out)],
        "export": ["export", str(inputs["command"]), "--format", "rpc3", "--rate", "20000", "--out", str(out) + ".rsp"],
        "simulate": ["simulate", str(inputs["plant"]), "--ambient", "--ground-rms", "0.002 g", "--duration", "60",
                     "--out", str(out) + ".csv"],
        "campaign": ["campaign", str(inputs["campaign"]), "--workers", "1", "--out", str(out)],
    }[command]  # fmt: skip
    if command in ("design", "identify"):
        out.mkdir()
        (out / "design.json" if command == "design" else out / "building.toml").write_text("an earlier run's\n")
    if command == "campaign":  # nothing fits: not even campaign.json
        stat = os.statvfs(small_disk)
        (small_disk / "filler2").write_bytes(b"\0" * (stat.f_bavail * stat.f_frsize))
    before = _state(small_disk)
    code = main([*argv, "--quiet"])
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert code == 1, captured.err
    assert len(lines) == 1 and lines[0].startswith("lsss-opt: error: cannot write "), lines
    assert str(small_disk) in lines[0] and ("needed" in lines[0] or "No space" in lines[0]), lines[0]
    assert _state(small_disk) == before  # nothing partial, no temporary, the earlier files as they were


def test_enospc_while_writing_leaves_the_earlier_outputs(inputs, tmp_path, capsys, monkeypatch):
    """The space check passed, then the disk filled: the second file's write fails half-way."""
    from lsss_opt import _atomic

    out = tmp_path / "out"
    out.mkdir()
    for name in ("building.toml", "identification.json", "report.html"):
        (out / name).write_text(f"an earlier run's {name}\n")
    before = _state(tmp_path)
    real = Path.write_bytes
    calls = []

    def filling(self, data):
        calls.append(self)
        if len(calls) == 2:
            real(self, data[: len(data) // 2])
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(self))
        return real(self, data)

    monkeypatch.setattr(_atomic.Path, "write_bytes", filling)
    code = main(["identify", str(inputs["ambient"]), "--kind", "ambient", "--floors", "a1,a2", "--out", str(out)])
    lines = capsys.readouterr().err.splitlines()
    assert code == 1 and len(lines) == 1, lines
    assert "no space left on the device" in lines[0] and "needed" in lines[0] and str(out) in lines[0], lines[0]
    assert len(calls) == 2
    assert _state(tmp_path) == before
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []
