"""The virtual test lab: measured data without hardware.

A *plant* (the truth: a problem file's ``[building]`` and ``[shaker]``, which
may differ from any design model) is driven by ambient noise, a shaker test
signal or a designed command, and recorded as a data acquisition system would
record it (floor accelerations, stroke, force, flow; sensor noise, the
recorder's own rate, a start delay)::

    from lsss_opt.lab import ShakerRandom, load_plant, simulate_test
    from lsss_opt.recording import write_recording
    plant = load_plant("plant.toml")
    recording = simulate_test(plant, ShakerRandom(level=0.002, band=(0.5, 30)), duration=180, noise=0.03, seed=1)
    write_recording(recording, "forced.csv")

Names are imported on first use (PEP 562), so ``lsss-opt --help`` does not load the simulation.
"""

from __future__ import annotations

from .._lazy import lazy_attributes

TYPE_CHECKING = False  # typing's costs import time; type checkers read this constant alike

_EXPORTS: dict[str, str] = {
    "Ambient": "_signals",
    "CapacityExceeded": "_checks",
    "Command": "_signals",
    "Excitation": "_signals",
    "OverloadWarning": "_checks",
    "Plant": "_plant",
    "ShakerRandom": "_signals",
    "ShakerSweep": "_signals",
    "load_plant": "_plant",
    "simulate_test": "_simulate",
}

__all__ = [
    "Ambient",
    "CapacityExceeded",
    "Command",
    "Excitation",
    "OverloadWarning",
    "Plant",
    "ShakerRandom",
    "ShakerSweep",
    "load_plant",
    "simulate_test",
]

__getattr__, __dir__ = lazy_attributes(__name__, _EXPORTS)

if TYPE_CHECKING:
    from ._checks import CapacityExceeded, OverloadWarning
    from ._plant import Plant, load_plant
    from ._signals import Ambient, Command, Excitation, ShakerRandom, ShakerSweep
    from ._simulate import simulate_test
