"""Which stable poles are modes of the building: the checks after the stabilisation diagram.

A pole can be stable over model orders and still not be a mode: the edge of
the excitation's band, the sensors' noise colour or a split cluster of a true
mode give stable poles too. A mode of a building with one lateral degree of
freedom a floor must also

- stand out of the response spectrum: its *modal spectrum*
  :math:`P_k(f) = \\psi_k^H G_{yy}(f) \\psi_k / \\psi_k^H \\psi_k`
  (the output PSD matrix seen through the pole's shape) peaks at its frequency,
  at least :data:`MIN_PROMINENCE` times its median over
  :math:`f_k (1 \\pm` :data:`PROMINENCE_WINDOW` :math:`)`;
- have a physical damping ratio, at most :data:`MAX_PHYSICAL_DAMPING`;
- have a shape of its own: mass-orthogonal to the other modes
  (:math:`|\\phi_i^T M \\phi_j| / \\sqrt{\\phi_i^T M \\phi_i \\, \\phi_j^T M \\phi_j}`
  at most :data:`MAX_MASS_COSINE`) where the masses are known, else a MAC to
  every other mode at most :data:`MAX_MAC_BETWEEN_MODES`; of two poles that
  share a shape the one standing out less goes;
- be one of at most as many modes as there are floor channels.

In plan the shapes are judged over the floors' (ux, uy, rz), each floor's from its channels by
least squares (``to_dofs``), with the masses and inertias; at most as many modes as channels and
as DOFs.

Each pole dropped is said in a note.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from ._stabilization import mac_matrix, real_shape

__all__ = ["cross_spectra", "physical_modes", "without_twins"]

#: A mode's modal spectrum at its frequency over its median around it [-].
MIN_PROMINENCE = 2.0
#: Half-width of that neighbourhood, a fraction of the frequency [-] ...
PROMINENCE_WINDOW = 0.2
#: ... resolved by this many bins of the spectrum [-].
PROMINENCE_BINS = 16
#: Largest damping ratio of a building mode in an ambient test [-].
MAX_PHYSICAL_DAMPING = 0.1
#: Largest mass-weighted cosine between two modes' shapes [-] (true modes: 0).
MAX_MASS_COSINE = 0.4
#: Largest MAC between two modes' shapes without the masses [-].
MAX_MAC_BETWEEN_MODES = 0.9


def cross_spectra(
    data: NDArray, time_step: float, band: tuple[float, float], *, segment: int | None = None
) -> tuple[NDArray[np.float64], NDArray[np.complex128]]:
    """Output PSD matrix :math:`G_{yy}(f)` (Welch, Hann, half overlap) up to 1.1 x the band's top.

    ``segment`` [samples] defaults to 4 periods of the band's bottom (at most an eighth of the record).
    Returns the frequencies [Hz] and (frequencies, channels, channels) [unit^2/Hz].
    """
    if segment is None:
        segment = int(min(data.shape[0] // 8, 2 ** np.ceil(np.log2(4.0 / (time_step * max(band[0], 0.05))))))
    segment = max(min(segment, data.shape[0]), 16)
    hop = max(segment // 2, 1)
    window = np.hanning(segment)
    starts = np.arange(0, data.shape[0] - segment + 1, hop)
    frequencies = np.fft.rfftfreq(segment, time_step)
    keep = frequencies <= band[1] * 1.1
    cross = np.zeros((int(keep.sum()), data.shape[1], data.shape[1]), dtype=complex)
    centred = data - data.mean(axis=0)
    for start in starts:
        spectrum = np.fft.rfft(centred[start : start + segment] * window[:, None], axis=0)[keep]
        cross += np.einsum("fi,fj->fij", spectrum, np.conj(spectrum))
    cross *= 2.0 * time_step / (np.sum(window**2) * max(starts.size, 1))
    return frequencies[keep], cross


def _prominence(frequencies: NDArray, cross: NDArray, frequency: float, shape: NDArray) -> float:
    weight = shape / np.linalg.norm(shape)
    modal = np.real(np.einsum("i,fij,j->f", np.conj(weight), cross, weight))
    near = np.abs(frequencies - frequency) <= PROMINENCE_WINDOW * frequency
    if near.sum() < 3:
        return np.inf  # too coarse a spectrum to judge: the pole keeps the benefit of the doubt
    at = modal[int(np.argmin(np.abs(frequencies - frequency)))]
    return float(at / max(np.median(modal[near]), np.finfo(float).tiny))


def _judging_spectra(data: NDArray, time_step: float, band: tuple[float, float], clusters: list):
    """The PSD matrix fine enough to judge the lowest pole's peak: PROMINENCE_BINS bins across its window."""
    lowest = min((cluster.frequency for cluster in clusters), default=band[1])
    wanted = PROMINENCE_BINS / (2 * PROMINENCE_WINDOW * lowest * time_step)
    segment = int(min(data.shape[0] // 4, 2 ** np.ceil(np.log2(wanted))))
    return cross_spectra(data, time_step, band, segment=segment)


def physical_modes(
    clusters: list,
    data: NDArray,
    time_step: float,
    band: tuple[float, float],
    *,
    masses: NDArray | None,
    to_dofs: NDArray | None = None,
) -> tuple[list, list[str]]:
    """The clusters that are building modes (frequency ascending) and a note for each one dropped.

    Parameters
    ----------
    clusters
        Stable-pole clusters (frequency, damping, complex shape), from the stabilisation diagram.
    data
        The floor accelerations they came from, samples x floors: a building with one lateral degree
        of freedom a floor has at most as many modes as floors.
    time_step, band
        Its sampling step [s] and the band searched [Hz].
    masses
        Floor masses [kg] (plan: the DOFs' diagonal masses and inertias), or None.
    to_dofs
        Plan: DOFs x channels, each floor's least squares :math:`L_i^+`; None for one channel a floor.
    """
    n_channels = data.shape[1]
    most = n_channels if to_dofs is None else min(n_channels, to_dofs.shape[0])

    def judged(cluster) -> NDArray:
        shape = real_shape(cluster.shape)
        return shape if to_dofs is None else to_dofs @ shape

    frequencies, cross = _judging_spectra(data, time_step, band, clusters)
    notes: list[str] = []
    standing = []
    for cluster in clusters:
        prominence = _prominence(frequencies, cross, cluster.frequency, cluster.shape)
        if prominence < MIN_PROMINENCE:
            notes.append(
                f"pole at {cluster.frequency:.3f} Hz dropped: stable over the model orders but no peak in the"
                f" response spectrum there ({prominence:.2g} x its surroundings; a mode stands {MIN_PROMINENCE:g} x"
                " above): the edge of the excitation's band or noise, not a mode"
            )
        elif cluster.damping > MAX_PHYSICAL_DAMPING:
            notes.append(
                f"pole at {cluster.frequency:.3f} Hz dropped: damping ratio {cluster.damping:.3f}, above the"
                f" {MAX_PHYSICAL_DAMPING:g} a building mode has"
            )
        else:
            standing.append((prominence, cluster))
    # Strongest first: of two poles sharing a shape, the weaker goes.
    standing.sort(key=lambda item: -item[0])
    kept: list = []
    for _, cluster in standing:
        twin, measure = _twin(judged(cluster), [judged(other) for other in kept], masses)
        if twin is not None:
            notes.append(
                f"pole at {cluster.frequency:.3f} Hz dropped: its shape is that of the mode at"
                f" {kept[twin].frequency:.3f} Hz ({measure}); a building's modes have shapes of their own"
            )
        elif len(kept) == most:
            shown = f"{n_channels} floor channel(s)" if to_dofs is None else f"{n_channels} channels over {most} DOFs"
            notes.append(
                f"pole at {cluster.frequency:.3f} Hz dropped: {shown} show at most {most} mode(s) and {most} stand"
                " out more"
            )
        else:
            kept.append(cluster)
    kept.sort(key=lambda cluster: cluster.frequency)
    return kept, notes


def without_twins(
    shapes: NDArray, strengths: NDArray, frequencies: NDArray, masses: NDArray, notes: list[str]
) -> NDArray[np.intp]:
    """Indices of the modes (columns of ``shapes``) kept when two share a shape: the stronger stays.

    The check of :func:`physical_modes` for modes that did not come through it (a forced fit in plan,
    where the floors' masses and inertias are known): a building's modes are mass-orthogonal.
    """
    kept: list[int] = []
    for index in np.argsort(-np.asarray(strengths), kind="stable"):
        twin, measure = _twin(shapes[:, index], [shapes[:, k] for k in kept], masses)
        if twin is None:
            kept.append(int(index))
            continue
        notes.append(
            f"pole at {frequencies[index]:.3f} Hz dropped: its shape is that of the mode at"
            f" {frequencies[kept[twin]]:.3f} Hz ({measure}), which the shaker drives more; a building's"
            " modes have shapes of their own"
        )
    return np.array(sorted(kept), dtype=np.intp)


def _twin(shape: NDArray, others: list[NDArray], masses: NDArray | None) -> tuple[int | None, str]:
    for index, other in enumerate(others):
        if masses is not None:
            cosine = abs(shape @ (masses * other)) / np.sqrt((shape @ (masses * shape)) * (other @ (masses * other)))
            if cosine > MAX_MASS_COSINE:
                return index, f"mass-weighted cosine {cosine:.2f}, above {MAX_MASS_COSINE:g}"
        else:
            mac = float(mac_matrix(shape[:, None], other[:, None])[0, 0])
            if mac > MAX_MAC_BETWEEN_MODES:
                return index, f"MAC {mac:.2f}, above {MAX_MAC_BETWEEN_MODES:g}"
    return None, ""
