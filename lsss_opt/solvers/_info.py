"""What the package knows about a solver backend beyond its code: one :class:`BackendInfo` each adapter exports.

The registry (:mod:`lsss_opt.solvers`) reads these facts generically, and so do
the design chain (:mod:`lsss_opt.design._solve`) and the benchmark
(:mod:`lsss_opt.bench`): a backend's install hint, where it stands in the
default chain, the settings the design tries with it and its benchmark
tolerance profiles live in its own module, nowhere else.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Literal

from ._common import not_installed as _not_installed
from ._types import SolverNotInstalledError

__all__ = ["BENCHMARK_SCOPES", "BackendInfo"]

#: Where the full benchmark (:func:`lsss_opt.bench.full_plan`) runs a backend: ``"full"`` every
#: instance at the default profile and the high and low profiles up to 6,000 steps; ``"small"``
#: the 1,000-step paper and 3-story instances at every profile; ``"equality"`` the instances
#: with loose limits at the default profile (a backend that takes no inequalities); None nowhere.
BENCHMARK_SCOPES = ("full", "small", "equality", None)


def _frozen(table: Mapping[str, Any]) -> Mapping[str, Any]:
    return MappingProxyType(dict(table))


@dataclass(frozen=True)
class BackendInfo:
    """A backend's facts, as data.

    Attributes
    ----------
    name
        The solver name users pass (``solver="clarabel"``); the adapter's ``NAME``.
    distribution
        The distribution (pip name) the backend imports, for the missing-package
        error and the benchmark's version report (e.g. ``"casadi"`` for ``hpipm``).
    extra
        The ``pip install 'lsss-opt[<extra>]'`` extra that installs it
        (``[project.optional-dependencies]``), or None for a core dependency.
    requirement
        The requirement a core dependency's hint names, where it is more than the
        distribution (``"osqp>=1"``); unused with an ``extra``.
    chain_rank
        Its place in the design's default chain, lowest first (:func:`lsss_opt.solvers.default_chain`);
        None: tried only when named.
    stagewise_only
        It solves only a QP written stage-wise (``QuadraticProgram.stages``).
    fast_settings
        Settings the design tries first, where the user has not set them.
    rescue_settings
        Settings the design tries last, when the solver's defaults give no confirmed optimum.
    profiles
        The benchmark's tolerance profiles (``"high"``, ``"low"``) in the backend's own setting names.
    benchmark
        Where the full benchmark runs it, one of :data:`BENCHMARK_SCOPES`.
    """

    name: str
    distribution: str
    extra: str | None = None
    requirement: str | None = None
    chain_rank: int | None = None
    stagewise_only: bool = False
    fast_settings: Mapping[str, Any] = field(default_factory=dict)
    rescue_settings: Mapping[str, Any] = field(default_factory=dict)
    profiles: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    benchmark: Literal["full", "small", "equality"] | None = None

    def __post_init__(self) -> None:
        # Shared by every design and benchmark run: read-only, so that no caller changes them for the others.
        object.__setattr__(self, "fast_settings", _frozen(self.fast_settings))
        object.__setattr__(self, "rescue_settings", _frozen(self.rescue_settings))
        object.__setattr__(self, "profiles", _frozen({key: _frozen(value) for key, value in self.profiles.items()}))
        if self.benchmark not in BENCHMARK_SCOPES:
            raise ValueError(f"{self.name}: benchmark {self.benchmark!r} is not one of {BENCHMARK_SCOPES}")

    @property
    def install(self) -> str:
        """The command that installs the backend's package, as its missing-package error names it."""
        if self.extra is not None:
            return f"pip install 'lsss-opt[{self.extra}]'"
        requirement = self.requirement or self.distribution
        quoted = f"'{requirement}'" if any(mark in requirement for mark in "<>=[") else requirement
        return f"pip install lsss-opt (or pip install {quoted})"

    def not_installed(self) -> SolverNotInstalledError:
        """The error raised when the backend's package does not import."""
        return _not_installed(self.name, self.distribution, self.install)
