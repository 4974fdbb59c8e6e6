"""The front doors: ambient (output-only) and forced (shaker) identification over arrays and recordings."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import InputError
from ._checks import MIN_PERIODS, _accelerations, _band, _check_length, _masses, _n_modes, _time_step
from ._driving import driven_modes, driving_constants, driving_point_shapes, floor_load, shaker_floor_number
from ._frf import fit_forced, h1_estimate, synthesize
from ._physical import cross_spectra, physical_modes, without_twins
from ._plan import PlanLayout, plan_channel_names
from ._result import ModalIdentification
from ._ssi import output_correlations, ssi_cov_poles
from ._stabilization import StabilityCriteria, real_shape, stabilize

if TYPE_CHECKING:
    from ..recording import Recording

__all__ = ["identify", "identify_ambient", "identify_forced"]

#: SSI-cov lags span this many periods of the lowest mode [-] ...
LAG_PERIODS = 0.75
#: ... within this many rows of the block Toeplitz matrix.
MAX_TOEPLITZ = 1200
#: Lags of the first SSI-cov pass, which finds the lowest mode [samples].
FIRST_PASS_LAGS = 24
#: A record too short is told the length its lowest mode needs, found down to this many periods [-].
FIRST_PASS_PERIODS = 10


# ------------------------------------------------------------------- SSI-cov
def _ssi(
    data: NDArray,
    time_step: float,
    band: tuple[float, float],
    criteria: StabilityCriteria,
    max_order: int | None,
    *,
    first_only: bool = False,
):
    """SSI-cov over model orders on the (decimated) outputs.

    Returns the diagram, its clusters, and the lowest pole stable in frequency
    alone (the record-length check uses it: a record too short for the lowest
    mode's damping may still show its frequency). ``first_only``: that pole alone.
    """
    from scipy import signal

    factor = int(np.floor(1.0 / (time_step * 2.5 * band[1])))
    outputs = data - data.mean(axis=0)
    if factor >= 2:
        # Only the band matters: decimating (FIR, zero phase) shrinks every later step.
        outputs = signal.decimate(outputs, factor, axis=0, ftype="fir", zero_phase=True)
    step = time_step * max(factor, 1)
    n_channels = outputs.shape[1]
    largest = max_order if max_order is not None else 2 * n_channels + 20
    orders = np.arange(2, largest + 1, 2)
    fewest = int(np.ceil(largest / n_channels)) + 2

    # Lags past a quarter of the record are estimated from too few products (and past its length, none).
    most = min(max(fewest, FIRST_PASS_LAGS, MAX_TOEPLITZ // n_channels), outputs.shape[0] // 8)
    if most < fewest:
        raise InputError(
            "recording",
            f"has {data.shape[0]} samples ({data.shape[0] * time_step:g} s); SSI-cov of {n_channels} channel(s) up"
            f" to model order {largest} needs at least {8 * fewest * max(factor, 1)}: record longer",
        )
    correlations = output_correlations(outputs, 2 * most)

    def run(block_rows: int, rules: StabilityCriteria):
        poles = ssi_cov_poles(
            correlations, step, orders=orders, block_rows=block_rows, band=band, max_damping=criteria.max_damping
        )
        return stabilize(poles, rules)

    # Lags of LAG_PERIODS periods of the lowest mode: shorter ones blur its damping, longer
    # ones add estimation noise that turns into spurious stable poles. A first pass with
    # short lags, stable in frequency only, finds that mode.
    _, first = run(min(max(fewest, FIRST_PASS_LAGS), most), replace(criteria, damping=np.inf, mac=0.0))
    if first_only:
        return None, None, (first[0].frequency if first else None)
    lowest = first[0].frequency if first else max(band[0], MIN_PERIODS / (data.shape[0] * time_step))
    wanted = int(np.ceil(LAG_PERIODS / (lowest * step)))
    block_rows = max(fewest, min(wanted, most))
    diagram, clusters = run(block_rows, criteria)
    return diagram, clusters, (first[0].frequency if first else None)


def _check_record_length(frequencies, duration, lowest, deeper) -> None:
    """:func:`_check_length`; on a record too short, its advice from the lowest mode ``deeper()`` finds."""
    try:
        _check_length(frequencies, duration, lowest)
    except InputError:
        # The default band starts at a quarter of what the record supports: the lowest mode may lie below it,
        # and the advice (the length needed) must be the lowest mode's.
        below = deeper()
        if below is not None and (lowest is None or below < lowest):
            _check_length(frequencies, duration, below)
        raise


def _lowest_below(data, step, searched, rules, max_order) -> float | None:
    """The lowest pole stable in frequency down to FIRST_PASS_PERIODS periods of the record."""
    low = FIRST_PASS_PERIODS / (data.shape[0] * step)
    if low >= searched[0]:
        return None
    return _ssi(data, step, (low, searched[1]), rules, max_order, first_only=True)[2]


def _choose(clusters, n_modes: int | None) -> tuple[list, tuple[str, ...]]:
    """The modes kept: every cluster, or the n_modes most stable; what is missing."""
    chosen = list(clusters)
    if n_modes is not None and len(chosen) > n_modes:
        chosen = sorted(chosen, key=lambda cluster: -cluster.n_orders)[:n_modes]
        chosen.sort(key=lambda cluster: cluster.frequency)
    missing: tuple[str, ...] = ()
    if n_modes is not None and len(chosen) < n_modes:
        missing = tuple(f"mode {k + 1} of {n_modes}" for k in range(len(chosen), n_modes))
    return chosen, missing


def _spectra(data: NDArray, time_step: float, band: tuple[float, float]):
    """First singular value of the output PSD matrix (Welch, Hann, half overlap) up to the band's top."""
    frequencies, cross = cross_spectra(data, time_step, band)
    return frequencies, np.linalg.svd(cross, compute_uv=False)[:, 0]


# ------------------------------------------------------------------- ambient
def identify_ambient(
    accelerations: ArrayLike,
    time_step: float,
    *,
    floors: Sequence[str] | None = None,
    masses: ArrayLike | None = None,
    n_modes: int | None = None,
    band: tuple[float, float] | None = None,
    criteria: StabilityCriteria | None = None,
    max_order: int | None = None,
    layout: PlanLayout | None = None,
) -> ModalIdentification:
    """Output-only identification by covariance-driven SSI with a stabilisation diagram.

    Parameters
    ----------
    accelerations
        Absolute floor accelerations, samples x floors, bottom to roof [m/s^2].
    time_step
        Sampling step [s].
    floors
        Channel names, bottom to roof (for reports).
    masses
        Floor masses [kg]; the shapes are then scaled to :math:`\\phi^T M \\phi = 1`
        with :math:`M = \\mathrm{diag}(masses)`. Without them, output-only shapes
        have no scale (largest component 1).
    n_modes
        Modes expected; fewer found are reported in :attr:`ModalIdentification.missing`.
    band
        Frequencies searched [Hz]; default from a quarter of 200 periods of the record to 0.4 x the rate.
    criteria
        Stability tolerances and clustering.
    max_order
        Largest model order (default 2 x channels + 20).
    layout
        A plan test (:func:`~lsss_opt.identify.plan_layout`): each channel's floor, point and
        direction, and the floors' masses and inertias, instead of ``floors`` and ``masses``. The
        shapes are then over the floors' (ux, uy, rz), each floor's by least squares through its
        channels' location vectors (:math:`u_i = L_i^+ y_i`), mass-normalised with
        :math:`M = \\mathrm{diag}(m_1, m_1, J_1, \\ldots)`.

    Returns
    -------
    ModalIdentification
        Frequencies, damping, shapes, the spread of the stable poles over model
        orders as uncertainty, and the stabilisation diagram.
    """
    if layout is not None:
        floors = plan_channel_names(layout, floors, masses, kind="ambient")
    data, names = _accelerations(accelerations, floors)
    step = _time_step(time_step)
    searched = _band(band, step, data.shape[0])
    floor_masses = _masses(masses, data.shape[1]) if layout is None else layout.mass_diagonal
    requested = _n_modes(n_modes)
    rules = criteria or StabilityCriteria()
    diagram, clusters, lowest = _ssi(data, step, searched, rules, max_order)
    to_dofs = None if layout is None else layout.floor_map()
    modes, notes = physical_modes(clusters, data, step, searched, masses=floor_masses, to_dofs=to_dofs)
    chosen, missing = _choose(modes, requested)
    frequencies = np.array([cluster.frequency for cluster in chosen])
    duration = data.shape[0] * step
    deeper = (lambda: _lowest_below(data, step, searched, rules, max_order)) if band is None else (lambda: None)
    _check_record_length(frequencies, duration, lowest, deeper)
    shapes = np.column_stack([real_shape(c.shape) for c in chosen]) if chosen else np.zeros((data.shape[1], 0))
    if to_dofs is not None:
        shapes = to_dofs @ shapes
    if floor_masses is not None:
        shapes = shapes / np.sqrt(np.einsum("ij,i,ij->j", shapes, floor_masses, shapes))
    else:
        shapes = shapes / np.max(np.abs(shapes), axis=0) if chosen else shapes
    return ModalIdentification(
        kind="ambient",
        floors=names,
        frequencies=frequencies,
        damping_ratios=np.array([c.damping for c in chosen]),
        mode_shapes=shapes,
        mass_normalized=floor_masses is not None,
        frequency_std=np.array([c.frequency_std for c in chosen]),
        damping_std=np.array([c.damping_std for c in chosen]),
        uncertainty_method="standard deviation of the stable poles over the model orders of the stabilisation diagram",
        n_requested=requested,
        missing=missing,
        time_step=step,
        duration=duration,
        band=searched,
        diagram=_relabel(diagram, clusters, chosen),
        spectra=_spectra(data, step, searched),
        masses=floor_masses if layout is None else layout.masses,
        notes=tuple(notes),
        layout=layout,
    )


def _relabel(diagram, clusters, chosen):
    """Cluster labels of the chosen modes only, numbered as the modes."""
    labels = np.full(diagram.cluster.size, -1)
    for mode, cluster in enumerate(chosen):
        labels[cluster.members] = mode
    return replace(diagram, cluster=labels)


# -------------------------------------------------------------------- forced
def _unexplained_poles(data, load, step, fit, band, rules, max_order) -> list[tuple[float, float]]:
    """Stable SSI-cov poles of what the fitted model leaves unexplained, away from its modes.

    A mode the shaker barely drives can hide beside strong ones in the first
    SSI-cov pass; the response minus the fitted model's shows it.
    """
    response = np.fft.rfft(data - data.mean(axis=0), axis=0)
    spectrum = np.fft.rfft(load - load.mean())
    bins = np.fft.rfftfreq(load.size, step)
    inside = (bins >= band[0]) & (bins <= band[1])
    residual = np.where(inside[:, None], response - synthesize(fit, bins) * spectrum[:, None], 0.0)
    _, clusters, _ = _ssi(np.fft.irfft(residual, n=load.size, axis=0), step, band, rules, max_order)
    known = fit.frequencies
    return [
        (c.frequency, c.damping)
        for c in clusters
        if np.min(np.abs(known - c.frequency) / known) > 2 * rules.frequency
        and band[0] * 1.1 < c.frequency < band[1] * 0.9
    ]


def _fit_with_residual_poles(data, load, step, frequencies, damping, *, band, rules, max_order, notes: list[str]):
    """The modal fit from the SSI-cov poles, refitted (twice at most) with the poles its residual shows."""
    fit = fit_forced(data, load, step, frequencies=frequencies, damping_ratios=damping, band=band)
    for _ in range(2):
        extra = _unexplained_poles(data, load, step, fit, band, rules, max_order)
        if not extra:
            break
        notes.append("pole(s) at " + ", ".join(f"{f:.3f}" for f, _ in extra) + " Hz found in the fit's residual")
        fit = fit_forced(
            data,
            load,
            step,
            frequencies=np.concatenate([fit.frequencies, [f for f, _ in extra]]),
            damping_ratios=np.concatenate([fit.damping_ratios, [z for _, z in extra]]),
            band=band,
        )
    return fit


def identify_forced(
    accelerations: ArrayLike,
    force: ArrayLike,
    time_step: float,
    *,
    shaker_floor: int | None = None,
    floors: Sequence[str] | None = None,
    n_modes: int | None = None,
    band: tuple[float, float] | None = None,
    criteria: StabilityCriteria | None = None,
    max_order: int | None = None,
    segment: int | None = None,
    layout: PlanLayout | None = None,
) -> ModalIdentification:
    """Input-output identification of a shaker test: H1 FRFs and a modal fit.

    Parameters
    ----------
    accelerations
        Absolute floor accelerations, samples x floors, bottom to roof [m/s^2].
    force
        The shaker's force channel [N]: :math:`m_s` times the moving mass's
        absolute acceleration. The floor feels its reaction, so the load is
        :math:`-F`.
    time_step
        Sampling step [s].
    shaker_floor
        1-based floor the shaker stands on, among ``floors`` (default the roof).
    floors, n_modes, band, criteria, max_order
        As in :func:`identify_ambient`.
    segment
        Welch segment of the H1 estimate [samples] (default: 8 averages).
    layout
        A plan test (:func:`~lsss_opt.identify.plan_layout`): the channels' floors, points and
        directions and the shaker's, instead of ``floors`` and ``shaker_floor``; the shapes are then
        over the floors' (ux, uy, rz), :math:`\\phi_r = L^+ A_r / \\sqrt{l_s^T L^+ A_r}`.
        The layout's masses and inertias, if any, do not scale them; they make the plan building's
        mass matrix (:func:`~lsss_opt.identify.identified_building`).

    Returns
    -------
    ModalIdentification
        Mass-normalised shapes from the driving point (no masses needed);
        uncertainty from the fit's Jacobian.
    """
    if layout is not None:
        floors = plan_channel_names(layout, floors, None, kind="forced")
        if shaker_floor is not None:
            raise InputError("shaker_floor", "given with a plan layout; expected the shaker's point in the layout")
        if layout.shaker is None:
            raise InputError("shaker", "missing; a forced plan test needs the shaker's floor, at and direction")
    data, names = _accelerations(accelerations, floors)
    step = _time_step(time_step)
    load = floor_load(force, data.shape[0])
    searched = _band(band, step, data.shape[0])
    requested = _n_modes(n_modes)
    floor = layout.shaker.floor if layout is not None else shaker_floor_number(shaker_floor, data.shape[1])
    if segment is None:
        segment = int(2 ** np.floor(np.log2(data.shape[0] / 4.5)))
    rules = criteria or StabilityCriteria()
    duration = data.shape[0] * step
    diagram, clusters, lowest = _ssi(data, step, searched, rules, max_order)
    chosen, _ = _choose(clusters, None)
    frequencies = np.array([c.frequency for c in chosen])
    damping = np.array([c.damping for c in chosen])
    notes: list[str] = []
    fit = None
    if chosen:
        fit = _fit_with_residual_poles(
            data, load, step, frequencies, damping, band=searched, rules=rules, max_order=max_order, notes=notes
        )
    constants, driving, driving_std = driving_constants(fit, floor, layout)
    kept = np.arange(0) if fit is None else driven_modes(fit, driving, driving_std, notes)
    if layout is not None and layout.mass_diagonal is not None and kept.size:
        # Masses known: two fitted poles of one shape (a mode split by the shaker's coupling) are one mode.
        trial = constants[:, kept] / np.sqrt(driving[kept])
        kept = kept[without_twins(trial, driving[kept], fit.frequencies[kept], layout.mass_diagonal, notes)]
    rows = data.shape[1] if layout is None else 3 * layout.n_floors
    kept, shapes = driving_point_shapes(fit, kept, constants, driving, requested, n_rows=rows)
    missing: tuple[str, ...] = ()
    if requested is not None and len(kept) < requested:
        missing = tuple(f"mode {k + 1} of {requested}" for k in range(len(kept), requested))
    if fit is not None:
        _check_length(np.sort(fit.frequencies[kept]), duration, lowest)
    frf = h1_estimate(data, load, step, segment=min(segment, data.shape[0]))
    return ModalIdentification(
        kind="forced",
        floors=names,
        frequencies=fit.frequencies[kept] if fit is not None else np.zeros(0),
        damping_ratios=fit.damping_ratios[kept] if fit is not None else np.zeros(0),
        mode_shapes=shapes,
        mass_normalized=True,
        frequency_std=fit.frequency_std[kept] if fit is not None else np.zeros(0),
        damping_std=fit.damping_std[kept] if fit is not None else np.zeros(0),
        uncertainty_method="standard errors of the frequency-domain fit, s^2 (J^T J)^-1",
        n_requested=requested,
        missing=missing,
        time_step=step,
        duration=duration,
        band=searched,
        diagram=_relabel(diagram, clusters, chosen),
        spectra=_spectra(data, step, searched),
        frf=frf,
        fit=fit,
        shaker_floor=int(floor),
        notes=tuple(notes),
        layout=layout,
    )


# ------------------------------------------------------------------ recording
def identify(
    recording: Recording,
    *,
    kind: str,
    floors: Sequence[str] | None = None,
    force: str | None = None,
    masses: ArrayLike | None = None,
    n_modes: int | None = None,
    band: tuple[float, float] | None = None,
    shaker_floor: int | None = None,
    layout: PlanLayout | None = None,
) -> ModalIdentification:
    """Identify a building's modes from a recording: the one front door.

    Parameters
    ----------
    recording
        A :class:`~lsss_opt.recording.Recording` (see :func:`~lsss_opt.recording.read_recording`).
    kind
        ``"ambient"`` (output only) or ``"forced"`` (shaker force known).
    floors
        Acceleration channels, bottom to roof.
    force
        The force channel (forced): m_s times the moving mass's acceleration [N].
    masses
        Floor masses [kg] (ambient: to mass-normalise the shapes; forced: not needed, refused).
    n_modes
        Modes expected.
    band
        Frequencies searched [Hz].
    shaker_floor
        1-based floor of the shaker among ``floors`` (forced; default the roof).
    layout
        A plan test instead of ``floors``, ``masses`` and ``shaker_floor``: its channels at plan
        points, the floors' masses and inertias, the shaker's point (see :func:`plan_layout`).
    """
    if kind not in ("ambient", "forced"):
        raise InputError("kind", f"got {kind!r}; expected 'ambient' or 'forced'")
    if layout is not None:
        floors = list(plan_channel_names(layout, floors, masses, kind=kind))
        if shaker_floor is not None:
            raise InputError("shaker_floor", "given with a plan layout; expected the shaker's point in the layout")
    elif floors is None:
        raise InputError("floors", "missing; expected the floor channels, bottom to roof (or a plan layout)")
    if isinstance(floors, str):
        floors = [part.strip() for part in floors.split(",")]
    floors = list(floors)
    if not floors:
        raise InputError("floors", "empty; expected the floor channels, bottom to roof")
    if len(set(floors)) != len(floors):
        twice = next(name for name in floors if floors.count(name) > 1)
        raise InputError(f"floors: channel {twice!r}", "listed twice; expected each floor once")
    for name in floors:
        if recording.kind(name) != "acceleration":
            raise InputError(f"floors: channel {name!r}", f"is a {recording.kind(name)}; expected an acceleration")
    accelerations = np.column_stack([recording.channel(name) for name in floors])
    if kind == "ambient":
        if force is not None:
            raise InputError("force", "given for an ambient identification; expected it only with kind 'forced'")
        return identify_ambient(
            accelerations,
            recording.time_step,
            floors=None if layout else floors,
            masses=masses,
            n_modes=n_modes,
            band=band,
            layout=layout,
        )
    if force is None:
        raise InputError("force", "missing; a forced identification needs the shaker's force channel")
    if force in floors:
        raise InputError(f"force: channel {force!r}", "is also a floor channel; expected the shaker's force")
    if recording.kind(force) != "force":
        raise InputError(f"force: channel {force!r}", f"is a {recording.kind(force)}; expected a force")
    if masses is not None:
        raise InputError(
            "masses", "given for a forced identification; the driving point scales the shapes, expected none"
        )
    return identify_forced(
        accelerations,
        recording.channel(force),
        recording.time_step,
        shaker_floor=shaker_floor,
        floors=None if layout else floors,
        n_modes=n_modes,
        band=band,
        layout=layout,
    )
