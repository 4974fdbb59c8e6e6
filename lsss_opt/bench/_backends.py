"""Which backends the benchmark runs where: read off each backend's ``INFO.benchmark`` (:mod:`lsss_opt.solvers`)."""

from __future__ import annotations

from collections.abc import Iterable

from ..solvers import backend_infos

__all__ = ["benchmarked"]


def benchmarked(scope: str, solvers: Iterable[str]) -> list[str]:
    """The backends of ``solvers`` the benchmark runs at ``scope`` (their ``INFO.benchmark``,
    :data:`lsss_opt.solvers._info.BENCHMARK_SCOPES`), in the registry's order: ``"full"`` gives
    ``clarabel`` and ``piqp``, the ones ``--quick`` runs and the binding scales are found with."""
    wanted = set(solvers)
    return [info.name for info in backend_infos() if info.benchmark == scope and info.name in wanted]
