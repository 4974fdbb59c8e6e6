"""Stabilisation diagram and the automatic choice of stable poles (shared by SSI-cov and LSCF).

A pole found at model order n is *stable* when the previous order has a pole
within the frequency, damping and shape tolerances. Stable poles are grouped
by hierarchical clustering on the distance

.. math::

    d_{ij} = \\frac{|f_i - f_j|}{\\max(f_i, f_j)} + (1 - \\mathrm{MAC}_{ij}),

and a cluster that holds a pole at enough orders is a physical mode: its
frequency and damping are the cluster medians, their spread the uncertainty.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["StabilityCriteria", "StabilizationDiagram", "mac_matrix", "real_shape"]


@dataclass(frozen=True)
class StabilityCriteria:
    """Tolerances between a pole and its match one model order lower.

    Attributes
    ----------
    frequency : float
        Largest relative frequency change [-].
    damping : float
        Largest relative damping change [-].
    mac : float
        Smallest MAC between the two shapes [-] (ignored where no shapes).
    max_damping : float
        Poles with a larger damping ratio are treated as noise [-].
    cluster_distance : float
        Cut of the clustering distance [-].
    min_fraction : float
        A mode's cluster must hold a stable pole at this fraction of the orders [-].
    """

    frequency: float = 0.01
    damping: float = 0.1
    mac: float = 0.98
    max_damping: float = 0.2
    cluster_distance: float = 0.02
    min_fraction: float = 0.25


@dataclass(frozen=True)
class StabilizationDiagram:
    """Poles of every model order with their stability.

    Attributes
    ----------
    orders : ndarray
        Model order of each pole [-].
    frequencies : ndarray
        Pole frequencies [Hz].
    damping_ratios : ndarray
        Pole damping ratios [-].
    stable_frequency, stable_damping, stable_shape : ndarray of bool
        Which criteria each pole meets against the previous order.
    cluster : ndarray of int
        Index of the chosen mode a pole belongs to, -1 for none.
    """

    orders: NDArray[np.int64]
    frequencies: NDArray[np.float64]
    damping_ratios: NDArray[np.float64]
    stable_frequency: NDArray[np.bool_]
    stable_damping: NDArray[np.bool_]
    stable_shape: NDArray[np.bool_]
    cluster: NDArray[np.int64]

    @property
    def stable(self) -> NDArray[np.bool_]:
        """Poles stable in frequency, damping and shape."""
        return self.stable_frequency & self.stable_damping & self.stable_shape


@dataclass(frozen=True)
class _Cluster:
    frequency: float
    damping: float
    frequency_std: float
    damping_std: float
    shape: NDArray[np.complex128] | None
    members: NDArray[np.int64]
    n_orders: int


def mac_matrix(first: NDArray, second: NDArray) -> NDArray[np.float64]:
    """Modal assurance criterion between the columns of two shape matrices [-].

    .. math::

        \\mathrm{MAC}_{ij} = \\frac{|\\phi_i^H \\psi_j|^2}{(\\phi_i^H \\phi_i)(\\psi_j^H \\psi_j)}
    """
    first = np.asarray(first)
    second = np.asarray(second)
    cross = np.abs(first.conj().T @ second) ** 2
    norms = (
        np.real(np.einsum("ij,ij->j", first.conj(), first))[:, None]
        * np.real(np.einsum("ij,ij->j", second.conj(), second))[None, :]
    )
    return cross / np.where(norms > 0, norms, np.inf)


def real_shape(shape: NDArray[np.complex128]) -> NDArray[np.float64]:
    """The real shape closest to a complex one, largest component positive.

    The shape is turned by the angle that maximises the norm of its real part,
    :math:`\\theta = \\tfrac12 \\arg(\\psi^T \\psi)`.
    """
    shape = np.asarray(shape, dtype=complex)
    turned = shape * np.exp(-0.5j * np.angle(np.sum(shape * shape)))
    real = np.real(turned)
    largest = int(np.argmax(np.abs(real)))
    return real if real[largest] >= 0 else -real


def stabilize(
    poles: list[tuple[int, NDArray[np.float64], NDArray[np.float64], NDArray[np.complex128] | None]],
    criteria: StabilityCriteria,
) -> tuple[StabilizationDiagram, list[_Cluster]]:
    """Stability flags of every pole and the clusters of stable poles, frequency ascending.

    Parameters
    ----------
    poles
        Per model order, ascending: (order, frequencies [Hz], damping ratios [-],
        shapes (channels x poles) or None).
    criteria
        Tolerances.
    """
    orders, freqs, damps, shapes = [], [], [], []
    stable_f, stable_d, stable_s = [], [], []
    previous: tuple[NDArray, NDArray, NDArray | None] | None = None
    for order, frequency, damping, shape in poles:
        count = frequency.size
        sf = np.zeros(count, bool)
        sd = np.zeros(count, bool)
        ss = np.zeros(count, bool)
        if previous is not None and previous[0].size and count:
            pf, pd, ps = previous
            relative_f = np.abs(frequency[:, None] - pf[None, :]) / frequency[:, None]
            mac = mac_matrix(shape, ps) if shape is not None and ps is not None else np.ones_like(relative_f)
            # Match each pole with the previous order's pole nearest in frequency and shape.
            best = np.argmin(relative_f + (1.0 - mac), axis=1)
            rows = np.arange(count)
            sf = relative_f[rows, best] <= criteria.frequency
            sd = np.abs(damping - pd[best]) <= criteria.damping * np.maximum(damping, 1e-4)
            ss = mac[rows, best] >= criteria.mac
        orders.append(np.full(count, order))
        freqs.append(frequency)
        damps.append(damping)
        shapes.append(shape)
        stable_f.append(sf)
        stable_d.append(sd)
        stable_s.append(ss)
        previous = (frequency, damping, shape)
    order_array = np.concatenate(orders) if orders else np.zeros(0, int)
    freq_array = np.concatenate(freqs) if freqs else np.zeros(0)
    damp_array = np.concatenate(damps) if damps else np.zeros(0)
    stable = np.concatenate(stable_f) & np.concatenate(stable_d) & np.concatenate(stable_s)
    has_shapes = shapes and shapes[0] is not None
    shape_array = np.concatenate(shapes, axis=1) if has_shapes else None
    clusters = _clusters(order_array, freq_array, damp_array, shape_array, stable, criteria, len(poles))
    labels = np.full(order_array.size, -1)
    for index, cluster in enumerate(clusters):
        labels[cluster.members] = index
    diagram = StabilizationDiagram(
        order_array,
        freq_array,
        damp_array,
        np.concatenate(stable_f),
        np.concatenate(stable_d),
        np.concatenate(stable_s),
        labels,
    )
    return diagram, clusters


def _clusters(
    orders: NDArray,
    freqs: NDArray,
    damps: NDArray,
    shapes: NDArray | None,
    stable: NDArray,
    criteria: StabilityCriteria,
    n_orders: int,
) -> list[_Cluster]:
    from scipy.cluster.hierarchy import fcluster, linkage
    from scipy.spatial.distance import squareform

    index = np.flatnonzero(stable)
    if index.size == 0:
        return []
    if index.size == 1:
        labels = np.ones(1, int)
    else:
        f = freqs[index]
        distance = np.abs(f[:, None] - f[None, :]) / np.maximum(f[:, None], f[None, :])
        if shapes is not None:
            distance = distance + (1.0 - mac_matrix(shapes[:, index], shapes[:, index]))
        np.fill_diagonal(distance, 0.0)
        distance = 0.5 * (distance + distance.T)
        tree = linkage(squareform(distance, checks=False), method="average")
        labels = fcluster(tree, t=criteria.cluster_distance, criterion="distance")
    found = []
    for label in np.unique(labels):
        members = index[labels == label]
        # One pole an order: where an order gave two, keep the one nearest the median.
        median_f = np.median(freqs[members])
        kept = []
        for order in np.unique(orders[members]):
            at_order = members[orders[members] == order]
            kept.append(at_order[np.argmin(np.abs(freqs[at_order] - median_f))])
        members = np.array(sorted(kept))
        if members.size < max(3, int(np.ceil(criteria.min_fraction * n_orders))):
            continue
        shape = None
        if shapes is not None:
            # The mean of the members' shapes, each turned onto the median member's and
            # scaled to unit norm: one order's shape can be pulled by a close neighbour.
            reference = shapes[:, members[np.argmin(np.abs(freqs[members] - np.median(freqs[members])))]]
            group = shapes[:, members] / np.linalg.norm(shapes[:, members], axis=0)
            turn = np.conj(reference) @ group
            shape = np.mean(group * np.exp(-1j * np.angle(turn)), axis=1)
        found.append(
            _Cluster(
                frequency=float(np.median(freqs[members])),
                damping=float(np.median(damps[members])),
                frequency_std=float(np.std(freqs[members], ddof=1)),
                damping_std=float(np.std(damps[members], ddof=1)),
                shape=shape,
                members=members,
                n_orders=int(members.size),
            )
        )
    found.sort(key=lambda cluster: cluster.frequency)
    return found
