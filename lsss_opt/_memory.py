"""Size checks before allocating: a parameter that makes an array huge is refused with the limit and what to change."""

from __future__ import annotations

import os

from .errors import InputError

__all__ = ["MEMORY_SHARE", "available_memory", "check_samples", "sample_budget"]

#: Share of the available memory a design or a signal may be estimated to take.
MEMORY_SHARE = 0.8

#: Bytes a sample of one channel costs while a signal is built and written (the array, its temporaries) [B].
BYTES_PER_VALUE = 64
#: Largest count of samples a command handles at all, whatever the memory (2**31: int32 indices, days at kHz).
MAX_SAMPLES = 2**31


def sample_budget(n_channels: int) -> float:
    """The most samples a signal of ``n_channels`` may have: memory's share, and :data:`MAX_SAMPLES`."""
    return min(float(MAX_SAMPLES), MEMORY_SHARE * available_memory() / (max(n_channels, 1) * BYTES_PER_VALUE))


def check_samples(n_samples: float, n_channels: int, *, field: str, value: str, advice: str) -> None:
    """Refuse a signal of ``n_samples`` x ``n_channels`` that would not fit in memory.

    Parameters
    ----------
    n_samples
        Samples the request makes (a float: it may be far past any integer type).
    n_channels
        Channels, each of ``n_samples``.
    field, value
        The input that sets the size, and its value as given.
    advice
        What to change, e.g. "a --rate of at most 10 kHz" (see :func:`sample_budget`).
    """
    most = sample_budget(n_channels)
    if n_samples > most:
        needed = float(n_samples) * max(n_channels, 1) * BYTES_PER_VALUE
        budget = MEMORY_SHARE * available_memory()
        raise InputError(
            field,
            f"got {value}: {n_samples:.3g} samples x {n_channels} channel(s), about {_size(needed)} of memory;"
            f" {most:.3g} samples fit in the {_size(budget)} available (and {MAX_SAMPLES:.3g} at most):"
            f" expected {advice}",
        )


def available_memory() -> int:
    """Memory the system has available now [B] (``MemAvailable``, else the free pages; 2**62 if unknown)."""
    try:
        with open("/proc/meminfo", encoding="ascii") as stream:
            for line in stream:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 2**62


def _size(size: float) -> str:
    for unit, scale in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20)):
        if size >= scale:
            return f"{size / scale:,.1f} {unit}" if size < 2**50 else f"{size / scale:.3g} {unit}"
    return f"{size / 2**10:,.0f} KiB"
