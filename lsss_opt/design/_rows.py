"""The design QP's rows beside its dynamics: each limited output's rows at the samples and over the
post-roll (one loop over the model's limited outputs, :mod:`lsss_opt.limits`), the command's rate
bound, and the shakers at rest at the end; the COO assembly they share."""

from __future__ import annotations

import hashlib
from collections import OrderedDict

import numpy as np
import scipy.sparse as sp
from numpy.typing import NDArray

from ..errors import InputError
from ..lifted import Lifting
from ..model import DesignModel

__all__ = [
    "BASE_MEMORY",
    "BYTES_PER_NONZERO",
    "LimitRows",
    "Triplets",
    "auto_segment",
    "equality_rows",
    "estimate_memory",
    "post_roll_maps",
    "rate_rows",
    "scaled_offset",
    "state_groups",
    "terminal_rows",
]


class Triplets:
    """COO entries gathered in numpy batches, summed into one sparse matrix."""

    def __init__(self) -> None:
        self.rows: list[NDArray[np.int64]] = []
        self.cols: list[NDArray[np.int64]] = []
        self.data: list[NDArray[np.float64]] = []

    def add(self, rows: NDArray[np.int64], cols: NDArray[np.int64], data: NDArray[np.float64]) -> None:
        rows, cols, data = np.broadcast_arrays(rows, cols, data)
        keep = data != 0.0
        self.rows.append(rows[keep].ravel())
        self.cols.append(cols[keep].ravel())
        self.data.append(data[keep].ravel())

    def matrix(self, shape: tuple[int, int]) -> sp.csc_array:
        if not self.data:
            return sp.csc_array(shape)
        return sp.csc_array(
            (np.concatenate(self.data), (np.concatenate(self.rows), np.concatenate(self.cols))), shape=shape
        )


class LimitRows:
    """Every limited output's rows at steps 1..N, gathered block by block, then with their post-roll rows.

    ``design_limits`` and ``divisors`` [SI] are keyed by the model's limited outputs: the bounds are
    :math:`\\pm` design limit / divisor on the rows divided by the divisor.
    """

    def __init__(self, model: DesignModel, design_limits: dict[str, float], divisors: dict[str, float]) -> None:
        self.model = model
        self.design_limits = design_limits
        self.divisors = divisors
        self.triplets = {name: Triplets() for name in design_limits}

    @classmethod
    def for_limits(
        cls, model: DesignModel, limits: dict[str, float] | None, limit_scales: dict[str, float] | None, margin: float
    ) -> LimitRows:
        """The rows of every limited output of the model (none when ``limits`` is None): design limits
        ``limits`` x (1 - ``margin``) [SI], divisors ``limit_scales`` (default: the design limits)."""
        limited = model.limit_outputs if limits is not None else ()
        design_limits = {name: limits[name] * (1.0 - margin) for name in limited} if limits else {}
        return cls(model, design_limits, {name: (limit_scales or design_limits)[name] for name in limited})

    def add(
        self,
        steps: NDArray[np.int64],
        columns: NDArray[np.int64],
        state_map: NDArray[np.float64],
        input_position: slice,
        local_scale: NDArray[np.float64],
    ) -> None:
        """The rows of steps ``steps`` whose states are ``state_map`` on ``columns`` (a block each)."""
        for name, triplets in self.triplets.items():
            row, d = self.model.rows(name)
            coefficients = row @ state_map
            coefficients[input_position] += d
            triplets.add((steps - 1)[:, None], columns, (coefficients * local_scale / self.divisors[name])[None, :])

    def add_groups(self, groups: list[tuple], scale: NDArray[np.float64]) -> None:
        """The rows of every step, group by group (:func:`state_groups`; ``scale`` the variables')."""
        for steps, starts, local, state_map, input_position in groups:
            columns = starts[:, None] + local[None, :]
            self.add(steps, columns, state_map, input_position, scale[columns[0]])

    def blocks(
        self,
        n_variables: int,
        n_steps: int,
        post: NDArray[np.float64],
        last_columns: NDArray[np.int64],
        last_scale: NDArray[np.float64],
        offsets: dict[str, NDArray[np.float64]] | None,
    ) -> tuple[list[sp.csc_array], list[NDArray[np.float64]], list[NDArray[np.float64]]]:
        """``(matrices, lower, upper)``: each output's rows over 1..N, then over the post-roll (the command
        held, rows on the last block ``last_columns`` with its scales ``last_scale``)."""
        nz = self.model.system.n_states
        n_post = post.shape[0] - 1
        blocks, lower, upper = [], [], []
        for name, triplets in self.triplets.items():
            divisor = self.divisors[name]
            bound = self.design_limits[name] / divisor
            offset = scaled_offset(offsets, name, n_steps, n_post, divisor)
            blocks.append(triplets.matrix((n_steps, n_variables)))
            lower.append(-bound - offset[:n_steps])
            upper.append(bound - offset[:n_steps])
            if n_post:
                row, d = self.model.rows(name)
                coefficients = np.einsum("i,jik->jk", row, post[1:])
                coefficients[:, nz:] += d[None, :]
                on_last = sp.csc_array(coefficients * last_scale[None, :] / divisor)
                blocks.append(sp.hstack([sp.csc_array((n_post, last_columns[0])), on_last], format="csc"))
                lower.append(-bound - offset[n_steps:])
                upper.append(bound - offset[n_steps:])
        return blocks, lower, upper


def rate_rows(
    all_inputs: NDArray[np.int64], n_variables: int, factors: NDArray[np.float64], bound: float
) -> tuple[list[sp.csc_array], list[NDArray[np.float64]], list[NDArray[np.float64]]]:
    """One command's rate bound each: :math:`|f_j (\\hat u_k - \\hat u_{k-1})| \\le` ``bound``, k = 1..N,
    on the scaled inputs' columns ``all_inputs`` (N + 1, nu); ``factors`` the input scale over
    :math:`\\Delta t` and the rows' divisor."""
    n_steps = all_inputs.shape[0] - 1
    k = np.arange(1, n_steps + 1)
    blocks, lower, upper = [], [], []
    for j, factor in enumerate(factors):
        triplets = Triplets()
        triplets.add(
            np.concatenate([k - 1, k - 1]),
            np.concatenate([all_inputs[k, j], all_inputs[k - 1, j]]),
            np.concatenate([np.full(n_steps, factor), np.full(n_steps, -factor)]),
        )
        blocks.append(triplets.matrix((n_steps, n_variables)))
        lower.append(np.full(n_steps, -bound))
        upper.append(np.full(n_steps, bound))
    return blocks, lower, upper


def terminal_rows(
    model: DesignModel, state_scale: NDArray[np.float64]
) -> tuple[NDArray[np.intp], NDArray[np.intp], NDArray[np.float64]]:
    """The shakers at rest at the end, on the scaled last block (rows, columns, values).

    For every shaker, stroke and stroke velocity zero (the moving mass centred
    and still on its floor); every actuator state and every input zero. The
    building is left free: stopping every mode of a tall building through one
    roof actuator is nearly rank-deficient (interior-point solvers stall on it),
    and the base-excitation response it tracks is not at rest either; the
    verification's post-roll checks what follows the last sample. The states
    come from the model's names (:meth:`~lsss_opt.model.DesignModel.rest_pairs`,
    :meth:`~lsss_opt.model.DesignModel.actuator_states`).
    """
    nz = model.system.n_states
    rows: list[int] = []
    columns: list[int] = []
    values: list[float] = []
    pairs = model.rest_rows() if model.shaker_locations else []  # a plan building's: x_sa - L^T x
    for row, (shaker_state, floor_state) in enumerate(model.rest_pairs() if not pairs else []):
        size = max(state_scale[shaker_state], state_scale[floor_state])
        rows += [row, row]
        columns += [shaker_state, floor_state]
        values += [state_scale[shaker_state] / size, -state_scale[floor_state] / size]
    for row, (states, coefficients) in enumerate(pairs):
        size = max(abs(c) * state_scale[s] for s, c in zip(states, coefficients, strict=True))
        rows += [row] * len(states)
        columns += states
        values += [c * state_scale[s] / size for s, c in zip(states, coefficients, strict=True)]
    first = len(pairs) or len(model.rest_pairs())
    zero = [*model.actuator_states(), *(nz + j for j in range(model.n_inputs))]  # actuator states, then the inputs
    for row, column in enumerate(zero, start=first):
        rows.append(row)
        columns.append(column)
        values.append(1.0)
    return np.array(rows), np.array(columns), np.array(values)


def scaled_offset(
    offsets: dict[str, NDArray[np.float64]] | None, name: str, n_steps: int, n_post: int, divisor: float
) -> NDArray[np.float64]:
    """An output's offsets at steps 1..N+P over its rows' divisor; with N values, zero in the post-roll
    (as :func:`~lsss_opt.design.verify_command` takes them, so the QP holds what the verification checks)."""
    if offsets is None or name not in offsets:
        return np.zeros(n_steps + n_post)
    offset = np.asarray(offsets[name], dtype=float)
    if offset.shape not in ((n_steps,), (n_steps + n_post,)) or not np.all(np.isfinite(offset)):
        expected = f"{n_steps}" if not n_post else f"{n_steps} or {n_steps + n_post}"
        raise InputError(f"limit_offsets.{name}", f"got shape {offset.shape}; expected {expected} finite values")
    if offset.size == n_steps and n_post:
        offset = np.concatenate([offset, np.zeros(n_post)])
    return offset / divisor


def post_roll_maps(system, post_steps: int) -> NDArray[np.float64]:
    """:math:`M_j` with :math:`z(N + j) = M_j [z_N; u_N]`, j = 0..P, the inputs held at
    :math:`u_N` (a first-order hold of a constant is a zero-order hold: :math:`B_0 + B_1`);
    shape (P + 1, nz, nz + nu)."""
    nz, nu = system.n_states, system.n_inputs
    maps = np.zeros((post_steps + 1, nz, nz + nu))
    maps[0, :, :nz] = np.eye(nz)
    hold = system.input_matrix_start + system.input_matrix_end
    for j in range(1, post_steps + 1):
        maps[j, :, :nz] = system.state_matrix @ maps[j - 1, :, :nz]
        if nu == 1:
            maps[j, :, nz] = system.state_matrix @ maps[j - 1, :, nz] + hold[:, 0]
        else:
            maps[j, :, nz:] = system.state_matrix @ maps[j - 1, :, nz:] + hold
    return maps


def state_groups(lifting: Lifting) -> list[tuple]:
    """Every step's state as map @ block columns: (steps, block starts, local columns, map, its inputs' slice)."""
    nz, nu = lifting.n_states, lifting.n_inputs
    groups = []
    for position in range(1, lifting.segment):
        steps, starts = lifting.interior(position)
        if steps.size:
            local = np.arange(nz + nu * (position + 1))
            own = slice(nz + nu * position, nz + nu * (position + 1))
            groups.append((steps, starts, local, lifting.interior_map(position), own))
    steps, starts = lifting.nodes()
    groups.append((steps, starts, np.arange(nz + nu), np.hstack([np.eye(nz), np.zeros((nz, nu))]), slice(nz, nz + nu)))
    return groups


#: Equality rows kept for reuse (:func:`equality_rows`): the last few designs' (a design's plausible-margin
#: passes and a capacity curve's scales share them; 12-90 MB each at N = 3,600-5,000).
_EQUALITY_CACHE: OrderedDict[bytes, tuple[sp.csc_array, NDArray[np.int64]]] = OrderedDict()
_EQUALITY_CACHE_SIZE = 2


def _equality_key(
    model: DesignModel, lifting: Lifting, state_scale: NDArray[np.float64], scale: NDArray[np.float64], end: bool
) -> bytes:
    """Every number the equality rows are made of: the discrete system, the layout, the scales and the rest
    rows' states (from the model's names)."""
    digest = hashlib.blake2b(digest_size=20)
    system = model.system
    for array in (system.state_matrix, system.input_matrix_start, system.input_matrix_end, state_scale, scale):
        digest.update(np.ascontiguousarray(array, dtype=float).tobytes())
        digest.update(repr(np.shape(array)).encode())
    rest = (model.rest_pairs(), tuple(model.actuator_states()), model.n_inputs) if end else ()
    digest.update(repr((lifting.n_steps, lifting.segment, end, rest)).encode())
    return digest.digest()


def equality_rows(
    model: DesignModel,
    lifting: Lifting,
    state_scale: NDArray[np.float64],
    scale: NDArray[np.float64],
    *,
    end_at_rest: bool,
) -> tuple[sp.csc_array, NDArray[np.int64]]:
    """The equalities on the scaled variables: at rest at the start, the node dynamics, at rest at the end
    when asked; and the rows that define the node states (the start and the dynamics).

    The rows do not depend on the record at unit record amplitude, nor on the limits: a design made again at
    other design limits (the plausible-plant margin) or at another record scale (a capacity curve) gets the
    same rows, kept from the last designs (keyed by every number they are made of, so a changed model,
    layout or scale builds them anew). The arrays returned are shared: not to be changed in place."""
    key = _equality_key(model, lifting, state_scale, scale, end_at_rest)
    if key in _EQUALITY_CACHE:
        _EQUALITY_CACHE.move_to_end(key)
        return _EQUALITY_CACHE[key]
    built = _equality_rows(model, lifting, state_scale, scale, end_at_rest=end_at_rest)
    _EQUALITY_CACHE[key] = built
    while len(_EQUALITY_CACHE) > _EQUALITY_CACHE_SIZE:
        _EQUALITY_CACHE.popitem(last=False)
    return built


def _equality_rows(
    model: DesignModel,
    lifting: Lifting,
    state_scale: NDArray[np.float64],
    scale: NDArray[np.float64],
    *,
    end_at_rest: bool,
) -> tuple[sp.csc_array, NDArray[np.int64]]:
    nz, nu = lifting.n_states, lifting.n_inputs
    equalities = Triplets()
    n_rows = 0
    equalities.add(np.arange(nz + nu), np.arange(nz + nu), np.ones(nz + nu))
    n_rows += nz + nu
    # Each dynamics row in units of its own state's scale: unit coefficient on z(k+1).
    inverse_state = 1.0 / state_scale
    # Segments of one length share their coefficients (only the columns move): one batch a length, the same
    # numbers as segment by segment (lifting.dynamics()).
    lengths = lifting.lengths
    for length in np.unique(lengths):
        segments = np.flatnonzero(lengths == length)
        previous, current = lifting.segment_maps(int(length))
        rows = (n_rows + nz * segments)[:, None, None] + np.arange(nz)[None, :, None]
        for starts, block in ((lifting.block_start[segments], previous), (lifting.block_start[segments + 1], current)):
            columns = starts[:, None] + np.arange(block.shape[1])[None, :]  # (segments, width)
            values = (block * inverse_state[:, None])[None, :, :] * scale[columns][:, None, :]
            equalities.add(rows, columns[:, None, :], values)
    n_rows += nz * lifting.n_segments
    defining = np.concatenate([np.arange(nz), np.arange(nz + nu, n_rows)])
    if end_at_rest:
        rows, columns, values = terminal_rows(model, state_scale)
        equalities.add(n_rows + rows, lifting.block_start[-1] + columns, values)
        n_rows += int(rows.max()) + 1
    return equalities.matrix((n_rows, lifting.n_variables)), defining.astype(np.int64)


def auto_segment(n_states: int) -> int:
    """Segment length that was fastest here for both small and large models:
    about a third of the state count, at least 4 (3,618 steps: 4-12 all alike
    for 11 states; 5,000 steps with 45 states: 16 took 8.5 s, 4 took 12 s, 1 took 40 s)."""
    return max(4, round(n_states / 3))


def estimate_memory(n_steps: int, n_states: int, *, segment: int | None = None, post_steps: int = 0) -> int:
    """Peak memory of a design [bytes], estimated from the QP's size before it is built.

    The QP's non-zeros (dynamics, limit rows, Hessian blocks) times the bytes
    each costs across our assembly, the solver's copy and its factorisation
    (:data:`BYTES_PER_NONZERO`, measured here on the paper's example at
    N = 3,618 and 50,000 and on 20 stories at N = 5,000), plus the per-step arrays (responses,
    verification on the fine grid) and the interpreter.
    """
    length = segment or auto_segment(n_states)
    width = n_states + length / 2.0 + 1.0
    nonzeros = n_steps * (
        n_states * (2.0 * n_states + length + 1.0) / length  # dynamics rows, one block a segment
        + 3.0 * width  # stroke, force and flow rows
        + (n_states + length + 1.0) ** 2 / (2.0 * length)  # the Hessian's upper triangle, one block a segment
    )
    nonzeros += post_steps * 3.0 * (n_states + 1.0)
    per_step = 8.0 * (12.0 * n_states + 40.0)
    return int(BYTES_PER_NONZERO * nonzeros + per_step * n_steps + BASE_MEMORY)


#: Bytes a QP non-zero costs at the peak of a design (assembly, solver copy, factorisation): with 140 the
#: estimate was 678 MiB for 20 stories at N = 5,000 (Clarabel's peak RSS 668 MiB, PIQP's 667) and 1,309 MiB
#: for the paper's example at N = 50,000 (1,291 and 906 MiB); 328 MiB at N = 3,618 (240 MiB).
BYTES_PER_NONZERO = 140.0
#: The interpreter and the imported packages [bytes].
BASE_MEMORY = 250 * 2**20
