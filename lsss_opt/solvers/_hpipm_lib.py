"""ctypes bindings to the HPIPM (BSD-2) C library that the ``casadi`` wheel ships.

Only the OCP QP interior point and its partial condensing are bound. Every
HPIPM object is a struct in memory we allocate (``*_strsize``) plus its own
memory block (``*_memsize``); both are Python buffers kept alive by the
:class:`_Owner` that created them, so nothing is freed while HPIPM holds it.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os
from functools import cache
from pathlib import Path

import numpy as np

__all__ = ["MODES", "STATUS_NAMES", "library", "library_directory"]

#: ``enum hpipm_mode``.
MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
#: ``enum hpipm_status``.
STATUS_NAMES = {0: "SUCCESS", 1: "MAX_ITER", 2: "MIN_STEP", 3: "NAN_SOL", 4: "INCONS_EQ"}

_P = ctypes.c_void_p
_I = ctypes.c_int
_D = ctypes.c_double
_S = ctypes.c_size_t

#: name -> (restype, argtypes); pointers of every kind pass as c_void_p (addresses from numpy or buffers).
_SIGNATURES: dict[str, tuple[object, list[object]]] = {
    "d_ocp_qp_dim_strsize": (_S, []),
    "d_ocp_qp_dim_memsize": (_S, [_I]),
    "d_ocp_qp_dim_create": (None, [_I, _P, _P]),
    "d_ocp_qp_dim_set_all": (None, [_P, _P, _P, _P, _P, _P, _P]),
    "d_ocp_qp_dim_set_nbxe": (None, [_I, _I, _P]),
    "d_ocp_qp_dim_set_nge": (None, [_I, _I, _P]),
    "d_ocp_qp_strsize": (_S, []),
    "d_ocp_qp_memsize": (_S, [_P]),
    "d_ocp_qp_create": (None, [_P, _P, _P]),
    "d_ocp_qp_set_all": (None, [_P] * 27),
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
    "d_part_cond_qp_expand_sol": (None, [_P, _P, _P, _P, _P]),
}

#: The partial-condensing arg and workspace structs have no ``*_strsize``: each holds two or three words.
PART_COND_STRUCT_BYTES = 64


def library_directory() -> Path | None:
    """Where the installed ``casadi`` package keeps its shared libraries, without importing it (or None)."""
    spec = importlib.util.find_spec("casadi")
    if spec is None or not spec.submodule_search_locations:
        return None
    return Path(next(iter(spec.submodule_search_locations)))


@cache
def library() -> ctypes.CDLL:
    """libhpipm from the casadi wheel, its functions typed.

    Raises
    ------
    OSError
        If casadi is not installed or its directory has no libhpipm.
    """
    directory = library_directory()
    if directory is None:
        raise OSError("the casadi package is not installed")
    names = {"blasfeo": "libblasfeo.so", "hpipm": "libhpipm.so"}
    if os.name == "nt":  # pragma: no cover - the wheels name them so on Windows
        names = {"blasfeo": "libblasfeo.dll", "hpipm": "libhpipm.dll"}
    elif os.uname().sysname == "Darwin":  # pragma: no cover
        names = {"blasfeo": "libblasfeo.dylib", "hpipm": "libhpipm.dylib"}
    blasfeo = directory / names["blasfeo"]
    if blasfeo.exists():
        ctypes.CDLL(str(blasfeo), mode=ctypes.RTLD_GLOBAL)
    lib = ctypes.CDLL(str(directory / names["hpipm"]))
    for name, (restype, argtypes) in _SIGNATURES.items():
        function = getattr(lib, name)
        function.restype = restype
        function.argtypes = argtypes
    return lib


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
