"""Measured-data files: multi-channel recordings in CSV, RPC III and MAT.

One reader and one writer for everything the data acquisition records (floor
accelerations, stroke, force, flow), with every channel converted to SI at the
edge and every check done before any work::

    from lsss_opt.recording import read_recording
    recording = read_recording("ambient.csv", channels=["a1", "a2", "a3"])
    roof = recording.channel("a3")          # m/s^2

CSV names end with their unit: ``_m_s2``, ``_g`` (acceleration), ``_m``,
``_mm``, ``_in`` (displacement), ``_n``, ``_kn``, ``_kip`` (force),
``_m3_s`` (flow).
"""

from __future__ import annotations

from ._io import FORMATS, read_recording, write_recording
from ._recording import Recording
from ._units import SUFFIX_UNITS, unit_kind

__all__ = ["FORMATS", "SUFFIX_UNITS", "Recording", "read_recording", "unit_kind", "write_recording"]
