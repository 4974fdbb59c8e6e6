"""The virtual test lab: measured data without hardware.

A *plant* (the truth: a problem file's ``[building]`` and ``[shaker]``, which
may differ from any design model) is driven by ambient noise, a shaker test
signal or a designed command, and recorded as a data acquisition system would
record it (floor accelerations, stroke, force, flow; sensor noise, the
recorder's own rate, a start delay)::

    from lsss_opt.lab import ShakerRandom, load_plant, simulate_test
    plant = load_plant("plant.toml")
    recording = simulate_test(plant, ShakerRandom(level=0.002, band=(0.5, 30)), duration=180, noise=0.03, seed=1)
    recording.to_csv("forced.csv")
"""

from __future__ import annotations

from ._plant import Plant, load_plant
from ._signals import Ambient, Command, Excitation, ShakerRandom, ShakerSweep
from ._simulate import CapacityExceeded, simulate_test

__all__ = [
    "Ambient",
    "CapacityExceeded",
    "Command",
    "Excitation",
    "Plant",
    "ShakerRandom",
    "ShakerSweep",
    "load_plant",
    "simulate_test",
]
