"""Whole files only: every output the package writes goes through here.

A reader never sees half a file and an interrupted run leaves none: the file is
written under a temporary name in its own folder and renamed over the target.
"""

from __future__ import annotations

import os
from pathlib import Path

TYPE_CHECKING = False  # typing's costs `lsss-opt --help` start-up; type checkers read this constant alike
if TYPE_CHECKING:
    from collections.abc import Callable, Iterable, Mapping

__all__ = ["replace_into", "write_atomic", "write_outputs"]


def replace_into(path: str | Path, write: Callable[[Path], object], *, suffix: str = "") -> Path:
    """Call ``write(temporary)`` and rename the temporary file to ``path``.

    ``suffix`` is the temporary file's ending, for writers that choose the
    format by it (rpc3 appends ".rpc" to names it does not know).
    """
    import tempfile  # here, not at the top: it costs --help a good share of its start-up

    target = Path(path)
    handle, temporary = tempfile.mkstemp(dir=target.parent, prefix=f".{target.name}.", suffix=suffix)
    os.close(handle)
    try:
        write(Path(temporary))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o666 & ~umask)  # mkstemp makes files private; outputs are for sharing
        os.replace(temporary, target)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    return target


def write_atomic(path: str | Path, content: str | bytes) -> Path:
    """Write text (UTF-8, newlines as given) or bytes to ``path`` as one whole file."""
    data = content.encode("utf-8") if isinstance(content, str) else content
    return replace_into(path, lambda temporary: temporary.write_bytes(data))


def write_outputs(folder: str | Path, files: Mapping[str, str | bytes], *, owned: Iterable[str]) -> list[Path]:
    """Write a run's files into ``folder`` and remove every other file the run owns.

    A run owns its outputs: a file of ``owned`` that this run does not write
    (a report a failed design has none of, a figure drawn only for a verified
    command) is an earlier run's, and left beside the new results it would be
    read as theirs. Each file is written whole (:func:`write_atomic`); the
    stale ones are removed after the new ones are in place.

    Parameters
    ----------
    folder
        The run's ``--out`` folder (created if needed).
    files
        File name -> content (text is written as UTF-8).
    owned
        Every file name the command writes in some run; each must be a plain
        name in ``folder``.
    """
    target = Path(folder)
    owned = set(owned)
    strays = sorted(set(files) - owned)
    if strays:
        raise ValueError(f"files {strays} are not among the run's owned outputs {sorted(owned)}")
    target.mkdir(parents=True, exist_ok=True)
    written = [write_atomic(target / name, content) for name, content in files.items()]
    for name in sorted(owned - set(files)):
        (target / name).unlink(missing_ok=True)
    return written
