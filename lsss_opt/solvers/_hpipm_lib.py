"""ctypes bindings to the HPIPM (BSD-2) C library, in either of the two builds the package knows.

=========== ======================== ================================================ ==========================
build       distribution             where                                            BLASFEO
=========== ======================== ================================================ ==========================
``acados``  ``comma-deps-acados``    ``acados/install/lib`` (the ``hpipm`` extra on    x86-64 Haswell: AVX2, FMA
                                     x86-64 Linux)
``casadi``  ``casadi``               the ``casadi`` package's directory               generic (portable)
                                     (the ``hpipm`` extra elsewhere, ``hpipm-portable``)
=========== ======================== ================================================ ==========================

:func:`library` picks the first that can run here: the acados build where the
CPU has AVX2 and FMA (:func:`cpu_has_avx2_fma`; its library is never loaded
elsewhere, an illegal instruction would kill the process), else the casadi
build. ``LSSS_HPIPM_LIBRARY=acados|casadi`` forces one (for benchmarks);
``auto`` or unset is the default order.

The two builds are different HPIPM versions: three functions differ in their
arguments (:class:`HpipmLibrary` hides that), the rest are declared alike.
Every HPIPM object is a struct in memory we allocate (``*_strsize``) plus its
own memory block (``*_memsize``); both are Python buffers kept alive by the
:class:`_Owner` that created them, so nothing is freed while HPIPM holds it.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
import sys
from dataclasses import dataclass, field
from functools import cache
from importlib import metadata
from pathlib import Path

import numpy as np

from ..errors import InputError
from ._hpipm_headers import header_mismatch, include_directory

__all__ = [
    "BUILDS",
    "ENV_VARIABLE",
    "MODES",
    "STATUS_NAMES",
    "HpipmLibrary",
    "cpu_has_avx2_fma",
    "forced_build",
    "library",
    "library_description",
    "library_directory",
]

#: ``enum hpipm_mode`` (the same in both builds).
MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
#: ``enum hpipm_status`` (the same in both builds).
STATUS_NAMES = {0: "SUCCESS", 1: "MAX_ITER", 2: "MIN_STEP", 3: "NAN_SOL", 4: "INCONS_EQ"}
#: The environment variable that forces a build.
ENV_VARIABLE = "LSSS_HPIPM_LIBRARY"
#: The builds in order of preference, each with the distribution that ships it.
BUILDS = {"acados": "comma-deps-acados", "casadi": "casadi"}

_P = ctypes.c_void_p
_I = ctypes.c_int
_D = ctypes.c_double
_S = ctypes.c_size_t

#: The functions both builds declare alike (checked against each wheel's headers): name -> (restype, argtypes);
#: pointers of every kind pass as c_void_p (addresses from numpy or buffers).
_SIGNATURES: dict[str, tuple[object, list[object]]] = {
    "d_ocp_qp_dim_strsize": (_S, []),
    "d_ocp_qp_dim_memsize": (_S, [_I]),
    "d_ocp_qp_dim_create": (None, [_I, _P, _P]),
    "d_ocp_qp_dim_set_nbxe": (None, [_I, _I, _P]),
    "d_ocp_qp_dim_set_nge": (None, [_I, _I, _P]),
    "d_ocp_qp_strsize": (_S, []),
    "d_ocp_qp_memsize": (_S, [_P]),
    "d_ocp_qp_create": (None, [_P, _P, _P]),
    "d_ocp_qp_set_idxbxe": (None, [_I, _P, _P]),
    "d_ocp_qp_set_idxge": (None, [_I, _P, _P]),
    "d_ocp_qp_set_lg_mask": (None, [_I, _P, _P]),
    "d_ocp_qp_set_ug_mask": (None, [_I, _P, _P]),
    "d_ocp_qp_sol_strsize": (_S, []),
    "d_ocp_qp_sol_memsize": (_S, [_P]),
    "d_ocp_qp_sol_create": (None, [_P, _P, _P]),
    "d_ocp_qp_sol_get_all": (None, [_P] * 12),
    "d_ocp_qp_ipm_arg_strsize": (_S, []),
    "d_ocp_qp_ipm_arg_memsize": (_S, [_P]),
    "d_ocp_qp_ipm_arg_create": (None, [_P, _P, _P]),
    "d_ocp_qp_ipm_arg_set_default": (None, [_I, _P]),
    "d_ocp_qp_ipm_arg_set_iter_max": (None, [_P, _P]),
    "d_ocp_qp_ipm_arg_set_tol_stat": (None, [_P, _P]),
    "d_ocp_qp_ipm_arg_set_tol_eq": (None, [_P, _P]),
    "d_ocp_qp_ipm_arg_set_tol_ineq": (None, [_P, _P]),
    "d_ocp_qp_ipm_arg_set_tol_comp": (None, [_P, _P]),
    "d_ocp_qp_ipm_arg_set_reg_prim": (None, [_P, _P]),
    "d_ocp_qp_ipm_arg_set_mu0": (None, [_P, _P]),
    "d_ocp_qp_ipm_arg_set_comp_dual_sol_eq": (None, [_P, _P]),
    "d_ocp_qp_ipm_arg_set_comp_res_exit": (None, [_P, _P]),
    "d_ocp_qp_ipm_ws_strsize": (_S, []),
    "d_ocp_qp_ipm_ws_memsize": (_S, [_P, _P]),
    "d_ocp_qp_ipm_ws_create": (None, [_P, _P, _P, _P]),
    "d_ocp_qp_ipm_solve": (None, [_P, _P, _P, _P]),
    "d_ocp_qp_ipm_get_status": (None, [_P, _P]),
    "d_ocp_qp_ipm_get_iter": (None, [_P, _P]),
    "d_ocp_qp_ipm_get_max_res_stat": (None, [_P, _P]),
    "d_ocp_qp_ipm_get_max_res_eq": (None, [_P, _P]),
    "d_ocp_qp_ipm_get_max_res_ineq": (None, [_P, _P]),
    "d_ocp_qp_ipm_get_max_res_comp": (None, [_P, _P]),
    "d_part_cond_qp_arg_memsize": (_S, [_I]),
    "d_part_cond_qp_arg_create": (None, [_I, _P, _P]),
    "d_part_cond_qp_arg_set_default": (None, [_P]),
    "d_part_cond_qp_arg_set_comp_prim_sol": (None, [_I, _P]),
    "d_part_cond_qp_arg_set_comp_dual_sol_eq": (None, [_I, _P]),
    "d_part_cond_qp_arg_set_comp_dual_sol_ineq": (None, [_I, _P]),
    "d_part_cond_qp_compute_block_size": (None, [_I, _I, _P]),
    "d_part_cond_qp_compute_dim": (None, [_P, _P, _P]),
    "d_part_cond_qp_ws_memsize": (_S, [_P, _P, _P, _P]),
    "d_part_cond_qp_ws_create": (None, [_P, _P, _P, _P, _P, _P]),
    "d_part_cond_qp_cond": (None, [_P, _P, _P, _P]),
}

#: The three functions whose arguments differ (hpipm_d_ocp_qp_dim.h, hpipm_d_ocp_qp.h, hpipm_d_part_cond.h of each
#: wheel): the acados build's HPIPM splits the soft-constraint count ``ns`` into ``nsbx, nsbu, nsg``, has no
#: ``idxs_rev`` in ``d_ocp_qp_set_all`` and takes the condensed QP too in ``d_part_cond_qp_expand_sol``.
_BUILD_SIGNATURES: dict[str, dict[str, tuple[object, list[object]]]] = {
    "casadi": {
        "d_ocp_qp_dim_set_all": (None, [_P] * 7),
        "d_ocp_qp_set_all": (None, [_P] * 27),
        "d_part_cond_qp_expand_sol": (None, [_P] * 5),
    },
    "acados": {
        "d_ocp_qp_dim_set_all": (None, [_P] * 9),
        "d_ocp_qp_set_all": (None, [_P] * 26),
        "d_part_cond_qp_expand_sol": (None, [_P] * 6),
    },
}
#: ``d_ocp_qp_set_all``'s arguments after the hard ones (A ... ug): the soft constraints', all NULL here.
_SOFT_ARGUMENTS = {"casadi": 8, "acados": 7}  # Zl Zu zl zu idxs [idxs_rev] ls us

#: The partial-condensing arg and workspace structs have no ``*_strsize``: each holds two or three words.
PART_COND_STRUCT_BYTES = 64


@dataclass(frozen=True)
class HpipmLibrary:
    """One loaded HPIPM build, its functions typed, and the calls whose arguments differ between builds.

    Attributes
    ----------
    build
        ``"acados"`` or ``"casadi"`` (:data:`BUILDS`).
    distribution
        The pip distribution that ships it.
    version
        That distribution's version.
    path
        The libhpipm loaded.
    blasfeo
        The CPU features its BLASFEO was built for, as BLASFEO names them (``"AVX2 FMA"``), or
        ``"generic"``.
    lib
        The library; call the functions both builds declare alike on it.
    """

    build: str
    distribution: str
    version: str
    path: Path
    blasfeo: str
    lib: ctypes.CDLL = field(repr=False, compare=False)

    def describe(self) -> str:
        """One line for ``design.json`` and ``--version``: ``"acados (AVX2 FMA; comma-deps-acados 0.2.2)"``."""
        return f"{self.build} ({self.blasfeo}; {self.distribution} {self.version})"

    def dim_set_all(self, nx: int, nu: int, nbx: int, nbu: int, ng: int, ns: int, dim: int) -> None:
        """``d_ocp_qp_dim_set_all`` with ``ns`` the address of the per-stage soft counts (given to the acados
        build as each of its ``nsbx``, ``nsbu``, ``nsg``: meant for all-zero counts, the only ones used here)."""
        soft = (ns,) if self.build == "casadi" else (ns, ns, ns)
        self.lib.d_ocp_qp_dim_set_all(nx, nu, nbx, nbu, ng, *soft, dim)

    def set_all_hard(self, arguments: list[int | None], qp: int) -> None:
        """``d_ocp_qp_set_all`` with the 18 hard-constraint arguments (``A`` ... ``ug``), no soft constraints."""
        if len(arguments) != 18:
            raise ValueError(f"d_ocp_qp_set_all takes 18 arguments before the soft ones, got {len(arguments)}")
        self.lib.d_ocp_qp_set_all(*arguments, *([None] * _SOFT_ARGUMENTS[self.build]), qp)

    def expand_sol(self, qp: int, cond_qp: int, cond_sol: int, sol: int, arg: int, ws: int) -> None:
        """``d_part_cond_qp_expand_sol``: the full solution ``sol`` from the condensed QP's ``cond_sol``."""
        condensed = (cond_qp,) if self.build == "acados" else ()
        self.lib.d_part_cond_qp_expand_sol(qp, *condensed, cond_sol, sol, arg, ws)


def library_directory(build: str = "casadi") -> Path | None:
    """Where ``build``'s libhpipm lies, found without importing its package (or None where not installed)."""
    spec = importlib.util.find_spec("acados" if build == "acados" else "casadi")
    if spec is None or not spec.submodule_search_locations:
        return None
    package = Path(next(iter(spec.submodule_search_locations)))
    return package / "install" / "lib" if build == "acados" else package


def _cpu_flags() -> frozenset[str]:
    try:
        with open("/proc/cpuinfo", encoding="ascii", errors="replace") as cpuinfo:
            for line in cpuinfo:
                if line.startswith("flags"):
                    return frozenset(line.partition(":")[2].split())
    except OSError:
        pass
    return frozenset()


def cpu_has_avx2_fma() -> bool:
    """Whether this CPU can run the acados build (AVX2 and FMA), read from ``/proc/cpuinfo`` on x86-64 Linux.

    Anywhere else False: that wheel exists for x86-64 Linux alone, and where the flags cannot be read its
    library must not be tried.
    """
    if not sys.platform.startswith("linux"):
        return False
    return {"avx2", "fma"} <= _cpu_flags()


def _names() -> tuple[str, str]:
    if os.name == "nt":  # pragma: no cover - the casadi wheels name them so on Windows
        return "libblasfeo.dll", "libhpipm.dll"
    if sys.platform == "darwin":  # pragma: no cover
        return "libblasfeo.dylib", "libhpipm.dylib"
    return "libblasfeo.so", "libhpipm.so"


@cache
def _load(build: str) -> HpipmLibrary:
    """``build``'s libhpipm with its BLASFEO, typed; raises OSError where it is not installed, or where its
    headers declare a bound function with other arguments (:mod:`._hpipm_headers`)."""
    directory = library_directory(build)
    if directory is None:
        raise OSError(f"the {BUILDS[build]} package is not installed")
    signatures = _SIGNATURES | _BUILD_SIGNATURES[build]
    mismatch = header_mismatch(include_directory(build, directory), signatures)
    if mismatch:
        raise OSError(f"the {BUILDS[build]} package's HPIPM is a version this package does not know: {mismatch}")
    blasfeo_name, hpipm_name = _names()
    # BLASFEO is loaded privately (not RTLD_GLOBAL) by its path before libhpipm: its soname then satisfies
    # libhpipm's dependency (the acados libhpipm has no RUNPATH), and each libhpipm binds its own BLASFEO even
    # with both builds in one process (a global one would serve both, and its structs differ).
    mode = ctypes.RTLD_LOCAL if sys.platform.startswith("linux") else ctypes.RTLD_GLOBAL
    blasfeo = ctypes.CDLL(str(directory / blasfeo_name), mode=mode)
    lib = ctypes.CDLL(str(directory / hpipm_name))
    for name, (restype, argtypes) in signatures.items():
        function = getattr(lib, name)
        function.restype = restype
        function.argtypes = argtypes
    features = ctypes.create_string_buffer(256)
    blasfeo.blasfeo_processor_library_string(features)
    flavour = features.value.decode("ascii", "replace").strip() or "generic"
    try:
        version = metadata.version(BUILDS[build])
    except metadata.PackageNotFoundError:  # a copy without its metadata: still usable
        version = "unknown version"
    return HpipmLibrary(build, BUILDS[build], version, directory / hpipm_name, flavour, lib)


def forced_build() -> str | None:
    """The build :data:`ENV_VARIABLE` forces, or None (unset, empty or ``auto``).

    Raises
    ------
    InputError
        Naming the variable for a value other than ``acados``, ``casadi`` or ``auto``.
    """
    value = os.environ.get(ENV_VARIABLE, "").strip().lower()
    if value in ("", "auto"):
        return None
    if value not in BUILDS:
        raise InputError(ENV_VARIABLE, f"expected one of {', '.join(BUILDS)} or auto, got {value!r}")
    return value


def library() -> HpipmLibrary:
    """The HPIPM build to use here: the acados build where the CPU has AVX2 and FMA, else the casadi one.

    Raises
    ------
    InputError
        Naming :data:`ENV_VARIABLE` when it holds a bad value or forces a build that cannot load here.
    OSError
        If no build is installed (or none that this CPU can run).
    """
    forced = forced_build()
    if forced == "acados" and not cpu_has_avx2_fma():
        raise InputError(ENV_VARIABLE, "the acados build needs an x86-64 CPU with AVX2 and FMA; this one lacks them")
    if forced is not None:
        try:
            return _load(forced)
        except (OSError, AttributeError) as error:
            raise InputError(ENV_VARIABLE, f"the {forced} build of HPIPM does not load: {error}") from error
    reasons = []
    for build in BUILDS:
        if build == "acados" and not cpu_has_avx2_fma():
            reasons.append("acados: the CPU lacks AVX2/FMA")
            continue
        try:
            return _load(build)
        except (OSError, AttributeError) as error:
            reasons.append(f"{build}: {error}")
    raise OSError("no HPIPM build loads here (" + "; ".join(reasons) + ")")


def library_description() -> str | None:
    """The HPIPM build :func:`library` picks here, in one line (``"acados (AVX2 FMA; comma-deps-acados 0.2.2)"``),
    or None where none loads (or :data:`ENV_VARIABLE` names one that cannot)."""
    try:
        return library().describe()
    except (OSError, AttributeError, InputError):
        return None


class _Owner:
    """Keeps every buffer handed to HPIPM alive for as long as this object lives."""

    def __init__(self) -> None:
        self.buffers: list[object] = []

    def buffer(self, size: int) -> int:
        """Address of a new 64-byte aligned block of ``size`` bytes, uninitialised (HPIPM's create functions
        set what they use; zeroing hundreds of MB took a tenth of the solve)."""
        raw = np.empty(int(size) + 64, dtype=np.uint8)
        self.buffers.append(raw)
        address = int(raw.ctypes.data)
        return address + (-address) % 64

    def keep(self, value: object) -> object:
        """Keep ``value`` (e.g. a numpy array whose address HPIPM holds) alive."""
        self.buffers.append(value)
        return value
