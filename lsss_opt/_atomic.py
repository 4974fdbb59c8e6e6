"""Whole files, and a run's files together: every output the package writes goes through here.

A reader never sees half a file, nor one run's file beside another run's:

- one file (:func:`replace_into`, :func:`write_atomic`) is written under a
  temporary name in its own folder and renamed over the target;
- a run's files (:func:`write_outputs`) are written into a private staging
  folder inside ``--out``, then a commit journal is written (the commit
  point), then each file is renamed into place and the owned files the run did
  not write are removed. SIGINT, SIGTERM and SIGHUP are held during those
  renames, so an interrupt leaves the old set or the new one.

Temporaries are removed on every exit the process sees (an exception, SIGINT,
SIGTERM, SIGHUP: ``lsss-opt`` turns the last two into an exit that unwinds).
A SIGKILL cannot be seen: what it leaves (a staging folder, a temporary, a
journal whose renames it cut) names its process, and the next write into the
folder (:func:`settle`) removes the leftovers of dead processes and completes
a committed journal, so the folder again holds one run's files.

Before anything is written the free space is compared with what the files
need; a full disk or an unwritable place is an :class:`OutputError` naming the
path and the space needed, after the temporaries are removed.
"""

from __future__ import annotations

import contextlib
import os
import re
from pathlib import Path

from .errors import OutputError

TYPE_CHECKING = False  # typing's costs `lsss-opt --help` start-up; type checkers read this constant alike
if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Iterator, Mapping

__all__ = [
    "OutputError",
    "check_out_file",
    "check_out_folder",
    "replace_into",
    "settle",
    "write_atomic",
    "write_outputs",
]

#: Bytes kept free beyond a write's size: filesystem metadata (folders, inodes, a journal).
SPACE_MARGIN = 64 * 1024


def _host() -> str:
    import zlib

    return f"{zlib.crc32(os.uname().nodename.encode()) & 0xFFFFFFFF:08x}"


def _tag() -> str:
    """What names this process in its temporaries: host and pid."""
    return f"lsss-{_host()}-{os.getpid()}"


#: A temporary, staging folder or journal of some process: (host, pid).
_OURS = re.compile(r"^\..*?lsss-(?P<host>[0-9a-f]{8})-(?P<pid>[0-9]+)[.-]")


def _alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _kib(size: float) -> str:
    return f"{size / 1024:.0f} KiB" if size < 1024**2 * 10 else f"{size / 1024**2:.0f} MiB"


def _free(folder: Path) -> int | None:
    try:
        stat = os.statvfs(folder)
    except (AttributeError, OSError):
        return None
    return stat.f_bavail * stat.f_frsize


def _existing(path: Path) -> Path:
    existing = path.absolute()
    while not existing.exists():
        existing = existing.parent
    return existing


def _check_space(path: Path, needed: int) -> None:
    free = _free(_existing(path))
    if free is not None and free < needed + SPACE_MARGIN:
        raise OutputError(path, f"no space left: {_kib(needed)} needed, {_kib(free)} free")


def _failed(path: Path, exc: OSError, needed: int | None) -> OutputError:
    import errno

    reason = exc.strerror or str(exc)
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        free = _free(_existing(path))
        room = f", {_kib(free)} free" if free is not None else ""
        space = f"{_kib(needed)} needed{room}" if needed is not None else reason
        return OutputError(path, f"no space left on the device ({space})")
    return OutputError(path, reason)


# ------------------------------------------------------------------- checks before work
def check_out_folder(out: str | Path, field: str = "--out") -> None:
    """Refuse an ``--out`` folder that cannot be created or written, before any work.

    A probe file is made in the deepest folder that exists, and removed.
    """
    from .errors import InputError

    out = Path(out)
    if out.exists() and not out.is_dir():
        raise InputError(field, f"{str(out)!r} exists and is not a folder")
    existing = _existing(out)
    if not existing.is_dir():
        raise InputError(field, f"{str(out)!r} cannot be created: {str(existing)!r} is a file, not a folder")
    _probe(existing, out, field)


def check_out_file(out: str | Path, field: str = "--out", *, create: bool = False) -> None:
    """Refuse an ``--out`` file whose folder is missing or unwritable, or that is a folder, before any work.

    With ``create`` a missing folder is accepted where it can be made (the writer makes it).
    """
    from .errors import InputError

    out = Path(out)
    if out.is_dir():
        raise InputError(field, f"{str(out)!r} is a folder; expected a file name")
    if create and not out.parent.exists():
        check_out_folder(out.parent, field)
        return
    if not out.parent.is_dir():
        what = "is a file, not a folder" if out.parent.exists() else "does not exist"
        raise InputError(field, f"folder {str(out.parent)!r} {what}")
    _probe(out.parent, out, field)


def _probe(folder: Path, out: Path, field: str) -> None:
    import tempfile

    from .errors import InputError

    if hasattr(os, "statvfs") and os.statvfs(folder).f_flag & os.ST_RDONLY:
        raise InputError(field, f"{str(out)!r} cannot be written: {str(folder)!r} is on a read-only filesystem")
    try:
        handle, probe = tempfile.mkstemp(dir=folder, prefix=f".{_tag()}.probe.")
    except OSError as exc:
        reason = exc.strerror or str(exc)
        raise InputError(field, f"{str(out)!r} cannot be written: {str(folder)!r} is not writable ({reason})") from None
    os.close(handle)
    os.unlink(probe)


# ------------------------------------------------------------------- interrupts held
@contextlib.contextmanager
def _held_signals() -> Iterator[None]:
    """SIGINT, SIGTERM and SIGHUP wait until the block is done (then act as they would have)."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    caught: list[int] = []
    names = [name for name in ("SIGINT", "SIGTERM", "SIGHUP") if hasattr(signal, name)]
    kept = {}
    for name in names:
        number = getattr(signal, name)
        kept[number] = signal.signal(number, lambda signum, _frame: caught.append(signum))
    try:
        yield
    finally:
        for number, handler in kept.items():
            signal.signal(number, handler)
        if caught:
            signal.raise_signal(caught[0])


# ------------------------------------------------------------------- leftovers of dead processes
def settle(folder: str | Path) -> None:
    """Complete or remove what killed processes left in ``folder``.

    A commit journal whose process is dead is carried out (its files were all
    written before it); a staging folder, temporary or probe of a dead process
    on this host is removed. Live processes' files are left alone. Writers call
    it before they write into a folder, readers of a run's files before they
    read them (so a set cut by a SIGKILL between its renames is read whole);
    where the folder cannot be written it does what it can and nothing more.
    """
    import json
    import shutil

    target = Path(folder)
    if not target.is_dir():
        return
    host = _host()
    leftovers = []
    for entry in target.iterdir():
        match = _OURS.match(entry.name)
        if match and match.group("host") == host and not _alive(int(match.group("pid"))):
            leftovers.append(entry)
    for journal in [entry for entry in leftovers if entry.name.endswith(".commit.json")]:
        try:
            plan = json.loads(journal.read_text(encoding="utf-8"))
            _apply(target, target / plan["stage"], plan["files"], plan["remove"])
        except (OSError, ValueError, KeyError, TypeError):
            pass  # an unreadable journal was never complete: its staging folder goes below
        with contextlib.suppress(OSError):
            journal.unlink(missing_ok=True)
    for entry in leftovers:
        if entry.is_dir():
            shutil.rmtree(entry, ignore_errors=True)
        else:
            with contextlib.suppress(OSError):  # a folder we may read but not write: leave it to its owner
                entry.unlink(missing_ok=True)


# ------------------------------------------------------------------- one file
def replace_into(
    path: str | Path, write: Callable[[Path], object], *, suffix: str = "", needed: int | None = None
) -> Path:
    """Call ``write(temporary)`` and rename the temporary file to ``path``.

    ``suffix`` is the temporary file's ending, for writers that choose the
    format by it (rpc3 appends ".rpc" to names it does not know). ``needed``
    [bytes], where known, is checked against the free space first. A failure
    to write (a full disk) is an :class:`OutputError`; the temporary is removed
    on every exit.
    """
    import tempfile  # here, not at the top: it costs --help a good share of its start-up

    target = Path(path)
    settle(target.parent)
    if needed is not None:
        _check_space(target, needed)
    temporary = None
    try:
        # An interrupt between the file's creation and this name's assignment would leave it: held till then.
        with _held_signals():
            handle, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.{_tag()}.", suffix=suffix)
            os.close(handle)
        write(Path(temporary))
        os.chmod(temporary, 0o666 & ~_umask())  # mkstemp makes files private; outputs are for sharing
        os.replace(temporary, target)
    except OSError as exc:
        if temporary is not None:
            Path(temporary).unlink(missing_ok=True)
        raise _failed(target, exc, needed) from None
    except BaseException:
        if temporary is not None:
            Path(temporary).unlink(missing_ok=True)
        raise
    return target


def write_atomic(path: str | Path, content: str | bytes) -> Path:
    """Write text (UTF-8, newlines as given) or bytes to ``path`` as one whole file."""
    data = content.encode("utf-8") if isinstance(content, str) else content
    return replace_into(path, lambda temporary: temporary.write_bytes(data), needed=len(data))


# ------------------------------------------------------------------- a run's files
def _apply(target: Path, stage: Path, files: Iterable[str], remove: Iterable[str]) -> None:
    for name in files:
        if (stage / name).exists():
            os.replace(stage / name, target / name)
    for name in remove:
        (target / name).unlink(missing_ok=True)
    with contextlib.suppress(OSError):
        stage.rmdir()


def _fsync(path: Path) -> None:
    descriptor = os.open(path, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def write_outputs(folder: str | Path, files: Mapping[str, str | bytes], *, owned: Iterable[str]) -> list[Path]:
    """Write a run's files into ``folder`` together and remove every other file the run owns.

    A run owns its outputs: a file of ``owned`` that this run does not write
    (a report a failed design has none of, a figure drawn only for a verified
    command) is an earlier run's, and left beside the new results it would be
    read as theirs. The files are written whole into a staging folder, then
    moved into place after a commit journal (see the module's notes): a reader
    finds the earlier run's set or this one's, never a mix.

    Parameters
    ----------
    folder
        The run's ``--out`` folder (created if needed).
    files
        File name -> content (text is written as UTF-8).
    owned
        Every file name the command writes in some run; each must be a plain
        name in ``folder``.

    Raises
    ------
    OutputError
        The disk has less room than the files need, or a write failed; the
        folder is left as it was (a folder this call created is removed).
    """
    import json
    import shutil
    import tempfile

    target = Path(folder)
    owned = set(owned)
    strays = sorted(set(files) - owned)
    if strays:
        raise ValueError(f"files {strays} are not among the run's owned outputs {sorted(owned)}")
    data = {name: content.encode("utf-8") if isinstance(content, str) else content for name, content in files.items()}
    needed = sum(len(content) for content in data.values())
    _check_space(target, needed)
    created = [] if target.is_dir() else [parent for parent in (target, *target.parents) if not parent.exists()]
    stage = journal = None
    try:
        try:
            target.mkdir(parents=True, exist_ok=True)
            settle(target)
            with _held_signals():  # as in replace_into: the folder is named before an interrupt acts
                stage = Path(tempfile.mkdtemp(dir=target, prefix=f".{_tag()}.stage."))
            for name, content in data.items():
                (stage / name).write_bytes(content)
                _fsync(stage / name)
                os.chmod(stage / name, 0o666 & ~_umask())
            plan = {"stage": stage.name, "files": list(data), "remove": sorted(owned - set(data))}
            journal = target / f".{_tag()}.commit.json"
            with _held_signals():
                # The commit point: once the journal is whole, the new set is the folder's (settle finishes it).
                write_atomic(journal, json.dumps(plan))
                _apply(target, stage, plan["files"], plan["remove"])
                journal.unlink()
        except OSError as exc:
            raise _failed(target / next(iter(data), ""), exc, needed) from None
    except BaseException:
        if journal is not None and journal.exists():  # past the commit point: finish it, never half of it
            with contextlib.suppress(OSError):
                _apply(target, stage, plan["files"], plan["remove"])
                journal.unlink()
        if stage is not None:
            shutil.rmtree(stage, ignore_errors=True)
        for parent in created:  # deepest first: nothing of this run stays behind
            with contextlib.suppress(OSError):
                parent.rmdir()
        raise
    return [target / name for name in data]


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask
