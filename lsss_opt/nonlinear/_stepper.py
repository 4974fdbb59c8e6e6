"""ETDRK4 steps of a nonlinear model (Cox and Matthews 2002) and their Jacobians, batched.

A step whose hysteretic rate changes its law inside it (a story's drift velocity or its z crosses
zero: the Bouc-Wen sign term switches, the rate has a kink there) is split at the crossing,
located on the cubic Hermite interpolant of its values and slopes at the step's ends and rounded to a
grid of :data:`_SPLIT_GRID` per step, so that each piece integrates a smooth law and the
scheme keeps its order. The rate is continuous across the kink, so the split needs no jump in the
Jacobians.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.linalg import expm

from ._model import NonlinearModel

__all__ = ["Stepper", "integrate"]

_SPLIT_GRID = 1024
_CHUNK = 4096


def _phi(matrix: NDArray[np.float64]) -> list[NDArray[np.float64]]:
    """:math:`e^M, \\varphi_1(M), \\varphi_2(M), \\varphi_3(M)` from the first block row of the
    exponential of :math:`[[M, I, 0, 0], [0, 0, I, 0], [0, 0, 0, I], [0, 0, 0, 0]]`."""
    n = matrix.shape[0]
    big = np.zeros((4 * n, 4 * n))
    big[:n, :n] = matrix
    for block in range(3):
        big[block * n : (block + 1) * n, (block + 1) * n : (block + 2) * n] = np.eye(n)
    exponential = expm(big)
    return [np.ascontiguousarray(exponential[:n, block * n : (block + 1) * n]) for block in range(4)]


class Stepper:
    """ETDRK4's matrices of one model for steps of length ``substep`` [s] (and, made on demand, for
    the pieces of a split step).

    The rate depends on the state only through each hysteretic story's law coordinates, its drift
    velocity and its z (:math:`P q`, 2 nh of them), so a step carries those through its stages
    (:math:`P e^{Lh/2}`, :math:`P e^{Lh/2} e^{Lh/2}`, ...) and forms the full state once, at its end.
    """

    def __init__(self, model: NonlinearModel, substep: float) -> None:
        nw, nu, nh = model.n_states, model.n_inputs, model.hysteresis.n_hysteretic
        nq = nw + 2 * nu
        lin = np.zeros((nq, nq))
        lin[:nw, :nw] = model.a
        lin[:nw, nw : nw + nu] = model.b
        # z' = d' below yield: that part is linear and goes into L, exact; N is the rest.
        lin[model.hysteretic_states, :nw] += model.drift_velocity
        lin[nw : nw + nu, nw + nu :] = np.eye(nu)
        self.linear = lin
        self.select = np.zeros((nq, nh))
        self.select[model.hysteretic_states, np.arange(nh)] = 1.0
        self.coordinates = np.vstack([np.hstack([model.drift_velocity, np.zeros((nh, 2 * nu))]), self.select.T])
        law = model.hysteresis
        self.laws = list(zip(law.exponent.tolist(), law.beta.tolist(), law.gamma.tolist(), strict=True))
        self.exponent, self.beta, self.gamma = law.exponent, law.beta, law.gamma
        self.nq, self.nw, self.nu, self.nh = nq, nw, nu, nh
        self.substep = substep
        self._cache: dict[int, tuple[NDArray[np.float64], ...]] = {}
        self.main = self.matrices(_SPLIT_GRID)
        self.slopes = self.coordinates @ lin  # d/dt of the law coordinates, less the rate's share

    def matrices(self, grid_points: int) -> tuple[NDArray[np.float64], ...]:
        """For h = substep x grid_points / _SPLIT_GRID: (E(h), E(h/2), h/2 phi1(h/2) S, h f1 S, h f2 S, h f3 S)
        (S puts the nh rates on the z rows), then the law coordinates' maps
        ([P; P E(h/2); P E(h/2)^2] (6 nh, nq), P h/2 phi1(h/2) S, P E(h/2) h/2 phi1(h/2) S) and
        [h f1 S, 2 h f2 S, h f3 S] (nq, 3 nh)."""
        if grid_points not in self._cache:
            h = self.substep * grid_points / _SPLIT_GRID
            full, half = _phi(self.linear * h), _phi(self.linear * h / 2.0)
            f1 = full[1] - 3.0 * full[2] + 4.0 * full[3]
            f2 = full[2] - 2.0 * full[3]
            f3 = 4.0 * full[3] - full[2]
            s, p = self.select, self.coordinates
            q_half = (h / 2.0) * half[1] @ s
            matrices = (
                full[0], half[0], q_half, h * f1 @ s, h * f2 @ s, h * f3 @ s,
                np.vstack([p, p @ half[0], p @ half[0] @ half[0]]), p @ q_half, p @ half[0] @ q_half,
                np.hstack([h * f1 @ s, 2.0 * h * f2 @ s, h * f3 @ s]),
            )  # fmt: skip
            self._cache[grid_points] = tuple(np.ascontiguousarray(matrix) for matrix in matrices)
        return self._cache[grid_points]

    def rates(self, coordinates: NDArray[np.float64]) -> NDArray[np.float64]:
        """N at law coordinates, as an array."""
        return np.array(self._rates(list(coordinates)))

    def _rates(self, coordinates: list[float]) -> list[float]:
        """N at law coordinates [dv_1..dv_nh, z_1..z_nh]."""
        nh, out = self.nh, []
        for j, (n, beta, gamma) in enumerate(self.laws):
            dv, z = coordinates[j], coordinates[nh + j]
            product = dv * z
            sign = 1.0 if product > 0 else (-1.0 if product < 0 else 0.0)
            out.append(-dv * abs(z) ** n * (beta * sign + gamma))
        return out

    def step(
        self, q: NDArray[np.float64], matrices: tuple[NDArray[np.float64], ...]
    ) -> tuple[NDArray[np.float64], list[float], list[float]]:
        """One ETDRK4 step: the new state, the law coordinates at the four stages (4 x 2 nh, stage by
        stage) and at the new state."""
        e_full, _, _, _, _, _, to_coordinates, p_q_half, p_e_q_half, f_stack = matrices
        m = 2 * self.nh
        known = (to_coordinates @ q).tolist()
        c0, base, twice = known[:m], known[m : 2 * m], known[2 * m :]
        g = p_q_half.tolist()
        ge = p_e_q_half.tolist()
        n0 = self._rates(c0)
        ca = [base[i] + sum(g[i][j] * n0[j] for j in range(self.nh)) for i in range(m)]
        na = self._rates(ca)
        cb = [base[i] + sum(g[i][j] * na[j] for j in range(self.nh)) for i in range(m)]
        nb = self._rates(cb)
        cc = [
            twice[i] + sum(ge[i][j] * n0[j] + g[i][j] * (2.0 * nb[j] - n0[j]) for j in range(self.nh)) for i in range(m)
        ]
        nc = self._rates(cc)
        new = e_full @ q + f_stack @ np.array(n0 + [a + b for a, b in zip(na, nb, strict=True)] + nc)
        return new, c0 + ca + cb + cc, (self.coordinates @ new).tolist()

    def tangents(self, stages: NDArray[np.float64], matrices: tuple[NDArray[np.float64], ...]) -> NDArray[np.float64]:
        """d(new)/d(q) of :meth:`step` for a batch of steps' stage coordinates (P, 4, 2 nh): (P, nq, nq)."""
        e_full, e_half, q_half, f1, f2, f3 = matrices[:6]
        out = np.empty((stages.shape[0], self.nq, self.nq))
        for start in range(0, stages.shape[0], _CHUNK):
            jac = self.jacobian(stages[start : start + _CHUNK])
            j0, ja, jb, jc = jac[:, 0], jac[:, 1], jac[:, 2], jac[:, 3]
            da = e_half + q_half @ j0
            ja_da = ja @ da
            db = e_half + q_half @ ja_da
            jb_db = jb @ db
            dc = e_half @ da + q_half @ (2.0 * jb_db - j0)
            out[start : start + _CHUNK] = e_full + f1 @ j0 + 2.0 * f2 @ (ja_da + jb_db) + f3 @ (jc @ dc)
        return out

    def jacobian(self, coordinates: NDArray[np.float64]) -> NDArray[np.float64]:
        """dN/dq at law coordinates (..., 2 nh): (..., nh, nq)."""
        nh = self.nh
        dv, z = coordinates[..., :nh], coordinates[..., nh:]
        shape = self.beta * np.sign(dv * z) + self.gamma
        magnitude = np.abs(z)
        n = self.exponent
        slope = n * np.where(magnitude > 0, magnitude, 1.0) ** (n - 1.0) * np.sign(z)
        by_z = -dv * slope * shape
        by_velocity = -(magnitude**n) * shape
        p = self.coordinates
        return by_velocity[..., None] * p[:nh] + by_z[..., None] * p[nh:]


def integrate(
    stepper: Stepper, u: NDArray[np.float64], time_step: float, substeps: int, *, tangents: bool
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Substep states q (K m + 1, nq) from rest and, with ``tangents``, each substep's map from its
    design step's start state (K, m, nq, nq)."""
    steps = u.shape[0] - 1
    nw, nu, nq = stepper.nw, stepper.nu, stepper.nq
    fine = np.empty((steps * substeps + 1, nq))
    q = np.zeros(nq)
    q[nw : nw + nu] = u[0]
    fine[0] = q
    main = stepper.main
    pieces: list[tuple[int, int, list[float]]] = []  # (substep index, piece length in 64ths, stages)
    for k in range(steps):
        q = q.copy()
        q[nw : nw + nu] = u[k]  # the ramp starts exactly at the sample
        q[nw + nu :] = (u[k + 1] - u[k]) / time_step
        for j in range(substeps):
            index = k * substeps + j
            new, stages, after = stepper.step(q, main)
            before = stages[: 2 * stepper.nh]
            if not any(b * a < 0 for b, a in zip(before, after, strict=True)):
                if tangents:
                    pieces.append((index, _SPLIT_GRID, stages))
                q = new
            else:
                q = _split(stepper, q, np.array(before), np.array(after), index, pieces if tangents else None)
            fine[index + 1] = q
    if not tangents:
        return fine, None
    return fine, _chain(stepper, pieces, steps, substeps)


def _split(
    stepper: Stepper,
    q: NDArray[np.float64],
    before: NDArray[np.float64],
    after: NDArray[np.float64],
    index: int,
    pieces: list[tuple[int, int, list[float]]] | None,
) -> NDArray[np.float64]:
    """A step split at each law switch in it, one after the other (see the module)."""
    remaining = _SPLIT_GRID
    while True:
        fraction = _first_switch(stepper, q, before, after, remaining)
        first = round(fraction * remaining)
        lengths = [remaining] if first < 1 or first >= remaining else [first]
        q, stages, coordinates = stepper.step(q, stepper.matrices(lengths[0]))
        if pieces is not None:
            pieces.append((index, lengths[0], stages))
        remaining -= lengths[0]
        if remaining == 0:
            return q
        before = np.array(coordinates)
        end, _, end_coordinates = stepper.step(q, stepper.matrices(remaining))
        after = np.array(end_coordinates)
        if not np.any(before * after < 0):
            _, stages, _ = stepper.step(q, stepper.matrices(remaining))
            if pieces is not None:
                pieces.append((index, remaining, stages))
            return end


def _first_switch(
    stepper: Stepper, q: NDArray[np.float64], before: NDArray[np.float64], after: NDArray[np.float64], grid: int
) -> float:
    """The fraction of the step where a law coordinate first crosses zero, on the cubic Hermite
    interpolant of its values and time derivatives at the step's ends."""
    h = stepper.substep * grid / _SPLIT_GRID
    nh = stepper.nh
    rates_before = np.concatenate([np.zeros(nh), stepper.rates(before)])
    new = stepper.step(q, stepper.matrices(grid))[0]
    rates_after = np.concatenate([np.zeros(nh), stepper.rates(after)])
    slope_before = (stepper.slopes @ q + rates_before) * h
    slope_after = (stepper.slopes @ new + rates_after) * h
    best = 1.0
    for i in np.flatnonzero((before * after < 0) & (np.abs(before) > 1e-14 * np.abs(after))):
        f0, f1, d0, d1 = before[i], after[i], slope_before[i], slope_after[i]
        low, high = 0.0, 1.0
        for _ in range(40):  # bisection on the cubic: robust, and cheap on floats
            t = 0.5 * (low + high)
            h00, h10, h01, h11 = 2 * t**3 - 3 * t**2 + 1, t**3 - 2 * t**2 + t, -2 * t**3 + 3 * t**2, t**3 - t**2
            value = h00 * f0 + h10 * d0 + h01 * f1 + h11 * d1
            low, high = (t, high) if value * f0 > 0 else (low, t)
        best = min(best, 0.5 * (low + high))
    return best


def _chain(
    stepper: Stepper, pieces: list[tuple[int, int, list[float]]], steps: int, substeps: int
) -> NDArray[np.float64]:
    """Each substep's map from its design step's start, from the pieces' tangents."""
    nq = stepper.nq
    index = np.array([piece[0] for piece in pieces])
    length = np.array([piece[1] for piece in pieces])
    stages = np.array([piece[2] for piece in pieces]).reshape(len(pieces), 4, 2 * stepper.nh)
    per_piece = np.empty((len(pieces), nq, nq))
    for value in np.unique(length):
        chosen = length == value
        per_piece[chosen] = stepper.tangents(stages[chosen], stepper.matrices(int(value)))
    per_substep = np.empty((steps * substeps, nq, nq))
    whole = np.flatnonzero(np.r_[True, index[1:] != index[:-1]])  # the first piece of each substep
    per_substep[index[whole]] = per_piece[whole]
    for second in np.flatnonzero(np.r_[False, index[1:] == index[:-1]]):
        per_substep[index[second]] = per_piece[second] @ per_substep[index[second]]
    maps = per_substep.reshape(steps, substeps, nq, nq).copy()
    for j in range(1, substeps):
        maps[:, j] = maps[:, j] @ maps[:, j - 1]
    return maps
