"""The lifting lives in :mod:`lsss_opt.lifted` (one implementation); this name stays for old imports."""

from __future__ import annotations

from ..lifted import Lifting

__all__ = ["Lifting"]
