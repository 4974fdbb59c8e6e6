"""What the full benchmark runs: the instance family and which solver at which profile on which instance."""

from __future__ import annotations

from ..solvers import backend_info
from ._backends import benchmarked
from ._instances import parse_instance
from ._runner import DENSE, Run

__all__ = ["FAMILY", "FUZZ_KINDS", "QUICK_INSTANCES", "full_plan"]

#: ``--quick``: small instances, under 3 minutes with the default solvers on 2 cores.
QUICK_INSTANCES = ("paper-n1000-csi-binding", "shear10-n1000-nocsi-loose")

_ALL = ("csi-loose", "csi-binding", "nocsi-loose", "nocsi-binding")
#: Horizons of each building, each with CSI on and off and limits loose and binding.
_HORIZONS: dict[str, tuple[int, ...]] = {
    "paper": (1000, 3000, 6000, 20000, 50000, 100000),
    "shear3": (1000, 6000, 50000),
    "shear10": (1000, 6000, 20000),
    "shear20": (1000, 6000),
    "shear40": (1000, 3000),
}
#: The fuzz family's kinds of cases (issue 12): 1-12 stories, steps of 5 and 20 ms, weak records
#: (1e-3 of the loose scale) and binding ones, CSI on as the designer's default.
FUZZ_KINDS = tuple(
    f"shear{stories}-n{n}-csi-{limits}-dt{step}ms"
    for stories in (1, 6, 12)
    for n in (1000, 3000)
    for limits in ("weak", "binding")
    for step in (5, 20)
)
#: The full benchmark's instances, smallest horizon first.
FAMILY = tuple(
    sorted(
        (
            *(
                f"{building}-n{n}-{variant}"
                for building, horizons in _HORIZONS.items()
                for n in horizons
                for variant in _ALL
            ),
            *FUZZ_KINDS,
        ),
        key=lambda name: (parse_instance(name).n_steps, parse_instance(name).n_stories, name),
    )
)


def full_plan(solvers: list[str]) -> list[Run]:
    """The full benchmark over :data:`FAMILY` for the installed ``solvers``, each where its
    ``INFO.benchmark`` says (:func:`benchmarked`).

    Default profile: the ``"full"`` backends (Clarabel, PIQP) on every instance, the
    ``"equality"`` ones (SciPy's KKT solve, which takes no inequalities) on the loose ones,
    the dense Eq. 23 baseline up to 6,000 steps. High and low profiles for the ``"full"``
    backends up to 6,000 steps (not the 40-story building). The ``"small"`` ones (OSQP and
    the cvxpy backends) at the default profile and each profile they map (cvxpy:HIGHS at its
    defaults only) on the 1,000-step paper and 3-story instances, 120 s a run. The fuzz kinds
    (:data:`FUZZ_KINDS`) at the default profile only.
    """
    full = benchmarked("full", solvers)
    equality = benchmarked("equality", solvers)
    small = {solver: backend_info(solver).profiles for solver in benchmarked("small", solvers)}
    runs: list[Run] = []
    for name in FAMILY:
        instance = parse_instance(name)
        runs += [Run(name, solver) for solver in full]
        if instance.limits == "loose":
            runs += [Run(name, solver) for solver in equality]
        dense_variant = name.endswith("-csi-binding") or (name.startswith("paper") and name.endswith("-nocsi-loose"))
        if instance.n_steps <= 6000 and dense_variant and instance.n_stories <= 20:
            runs.append(Run(name, DENSE, time_limit=900.0))
    for name in FAMILY:
        instance = parse_instance(name)
        if instance.n_steps <= 6000 and instance.n_stories <= 20 and name not in FUZZ_KINDS:
            runs += [Run(name, s, p) for p in ("high", "low") for s in full]
    for name in FAMILY:
        instance = parse_instance(name)
        if instance.n_steps == 1000 and instance.n_stories == 3:
            runs += [Run(name, s, p, 120.0) for s, profiles in small.items() for p in ("default", *profiles)]
    return runs
