"""Fidelity as earthquake engineers score it: floor response spectra, peak ratios and story drifts.

A reproduced motion is judged by more than one RMS number. For each floor this
module gives the 5 %-damped pseudo-acceleration response spectrum of the
reproduced absolute floor acceleration against the target's (the floor response
spectrum nonstructural components are designed to), the share of spectral
ordinates outside a tolerance band, the peak floor acceleration ratio, and the
peak and residual story drifts (the quantities damage is judged by).

The spectra are exact for a floor motion linear between its samples (the
first-order-hold discretisation of each oscillator, Nigam and Jennings' 1969
recursion written as a state-space step), checked against closed forms and
``scipy.signal.lsim`` in the tests.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ._spectra import DEFAULT_PERIODS, SPECTRUM_DAMPING, pseudo_acceleration_spectrum
from .errors import InputError

if TYPE_CHECKING:
    from .problem import Problem

#: Tolerance bands of the spectral ordinates, as fractions of the target's [-].
BANDS = (0.10, 0.20)

__all__ = [
    "DEFAULT_PERIODS",
    "FloorScore",
    "Scorecard",
    "pseudo_acceleration_spectrum",
    "score_floors",
    "score_problem",
]


@dataclass(frozen=True)
class FloorScore:
    """One floor's fidelity.

    Attributes
    ----------
    floor : int
        Floor number, 1 at the first floor above the base [-].
    nrms_displacement, nrms_acceleration : float
        Normalised RMS error (Eq. 28) of the floor displacement relative to the base and of the
        absolute floor acceleration [-].
    spectrum_target, spectrum_reproduced : ndarray
        5 %-damped pseudo-acceleration spectra of the absolute floor acceleration (P,) [m/s^2].
    outside_band : dict
        Band -> share of the ordinates in the modal period band whose ratio reproduced / target
        is outside 1 +/- band [-] (``{0.1: 0.05, 0.2: 0.0}``).
    peak_acceleration_ratio : float
        max |a_reproduced| / max |a_target| of the absolute floor acceleration [-].
    peak_drift_target, peak_drift_reproduced : float or None
        Largest |x_i - x_{i-1}| of the story below the floor [m]; None where the floor below is not scored.
    residual_drift_target, residual_drift_reproduced : float or None
        That story's drift at the end of the record [m].
    story_height : float or None
        Height of the story below the floor [m], when known; then the ``*_ratio`` properties apply.
    spectrum_target_relative : ndarray or None
        The spectrum of the target's floor acceleration relative to the base (P,) [m/s^2]: what LSSS
        reproduces (under the shaker the base is at rest, so the reproduced relative and absolute
        accelerations are one); None where the scorecard was given absolute accelerations only.
    outside_band_relative : dict
        ``outside_band`` of the reproduced spectrum against ``spectrum_target_relative`` [-] (empty without it).
    """

    floor: int
    spectrum_target: NDArray[np.float64]
    spectrum_reproduced: NDArray[np.float64]
    outside_band: dict[float, float]
    peak_acceleration_ratio: float
    peak_drift_target: float | None
    peak_drift_reproduced: float | None
    residual_drift_target: float | None
    residual_drift_reproduced: float | None
    story_height: float | None = None
    nrms_displacement: float = float("nan")
    nrms_acceleration: float = float("nan")
    spectrum_target_relative: NDArray[np.float64] | None = None
    outside_band_relative: dict[float, float] = field(default_factory=dict)

    def _ratio(self, drift: float | None) -> float | None:
        return None if self.story_height is None or drift is None else drift / self.story_height

    @property
    def peak_drift_ratio_target(self) -> float | None:
        """Peak story drift over story height of the target [-]."""
        return self._ratio(self.peak_drift_target)

    @property
    def peak_drift_ratio_reproduced(self) -> float | None:
        """Peak story drift over story height of the reproduced motion [-]."""
        return self._ratio(self.peak_drift_reproduced)

    @property
    def residual_drift_ratio_target(self) -> float | None:
        """Residual story drift over story height of the target [-]."""
        return self._ratio(self.residual_drift_target)

    @property
    def residual_drift_ratio_reproduced(self) -> float | None:
        """Residual story drift over story height of the reproduced motion [-]."""
        return self._ratio(self.residual_drift_reproduced)

    @property
    def peak_drift_reproduced_over_target(self) -> float | None:
        """Peak story drift reproduced / target [-]."""
        if self.peak_drift_target is None or self.peak_drift_reproduced is None or self.peak_drift_target == 0:
            return None
        return self.peak_drift_reproduced / self.peak_drift_target


def _number(value: float | None) -> float | None:
    return None if value is None or not np.isfinite(value) else float(value)


@dataclass(frozen=True)
class Scorecard:
    """The fidelity of a reproduced motion, floor by floor.

    Attributes
    ----------
    periods : ndarray
        Oscillator periods of the spectra (P,) [s].
    band : tuple of float
        (shortest, longest) period [s] the ``outside_band`` shares are counted over: the building's modes.
    floors : tuple of FloorScore
        Bottom to roof.
    """

    periods: NDArray[np.float64]
    band: tuple[float, float]
    floors: tuple[FloorScore, ...]

    @property
    def drift_unit(self) -> str:
        """``"ratio"`` where every scored story has its height, else ``"m"``."""
        return "ratio" if self.floors and all(f.story_height is not None for f in self.floors) else "m"

    def summary(self) -> dict[str, float | None]:
        """The worst floor of each score, plain JSON types: the largest shares outside +/-10 % and
        +/-20 % [-], the smallest and largest peak floor acceleration ratio [-], the largest peak
        drift reproduced / target [-], the largest displacement and absolute acceleration NRMS [-]."""
        shares = {band: [f.outside_band[band] for f in self.floors] for band in BANDS}
        relative = {
            band: [f.outside_band_relative[band] for f in self.floors if f.outside_band_relative] for band in BANDS
        }
        ratios = [f.peak_acceleration_ratio for f in self.floors]
        drifts = [v for f in self.floors if (v := f.peak_drift_reproduced_over_target) is not None]
        return {
            **{f"outside_{round(100 * band)}pct_max": _number(max(values)) for band, values in shares.items()},
            **{
                f"relative_outside_{round(100 * band)}pct_max": _number(max(values)) if values else None
                for band, values in relative.items()
            },
            "peak_acceleration_ratio_min": _number(min(ratios)),
            "peak_acceleration_ratio_max": _number(max(ratios)),
            "peak_drift_over_target_max": _number(max(drifts)) if drifts else None,
            "nrms_displacement_max": _number(max(f.nrms_displacement for f in self.floors)),
            "nrms_absolute_acceleration_max": _number(max(f.nrms_acceleration for f in self.floors)),
        }

    def to_dict(self) -> dict[str, object]:
        """Plain JSON types; spectra in m/s^2, drifts in m (and as ratios where story heights are known)."""
        return {
            "periods_s": [float(p) for p in self.periods],
            "modal_band_s": [float(b) for b in self.band],
            "spectrum_damping": SPECTRUM_DAMPING,
            "spectrum_of": "absolute floor acceleration (target: the base-excited relative acceleration plus the"
            " record's; reproduced: under the shaker, the base at rest); the *_relative entries score the"
            " reproduced spectrum against the target's floor acceleration relative to the base (what LSSS"
            " reproduces: a shaker cannot add the record's own acceleration)",
            "drift_unit": self.drift_unit,
            "summary": self.summary(),
            "floors": [_floor_dict(score) for score in self.floors],
        }


def _floor_dict(score: FloorScore) -> dict[str, object]:
    entry: dict[str, object] = {
        "floor": score.floor,
        "nrms_displacement": _number(score.nrms_displacement),
        "nrms_absolute_acceleration": _number(score.nrms_acceleration),
        "spectrum_target_m_s2": [float(v) for v in score.spectrum_target],
        "spectrum_reproduced_m_s2": [float(v) for v in score.spectrum_reproduced],
        "outside_band": {f"{band:g}": share for band, share in score.outside_band.items()},
        "spectrum_target_relative_m_s2": None
        if score.spectrum_target_relative is None
        else [float(v) for v in score.spectrum_target_relative],
        "outside_band_relative": {f"{band:g}": share for band, share in score.outside_band_relative.items()},
        "peak_acceleration_ratio": _number(score.peak_acceleration_ratio),
        "peak_drift_target_m": _number(score.peak_drift_target),
        "peak_drift_reproduced_m": _number(score.peak_drift_reproduced),
        "residual_drift_target_m": _number(score.residual_drift_target),
        "residual_drift_reproduced_m": _number(score.residual_drift_reproduced),
    }
    if score.story_height is not None:
        entry.update(
            story_height_m=score.story_height,
            peak_drift_ratio_target=score.peak_drift_ratio_target,
            peak_drift_ratio_reproduced=score.peak_drift_ratio_reproduced,
            residual_drift_ratio_target=score.residual_drift_ratio_target,
            residual_drift_ratio_reproduced=score.residual_drift_ratio_reproduced,
        )
    return entry


def _history(values: ArrayLike, field: str, shape: tuple[int, ...] | None) -> NDArray[np.float64]:
    array = np.asarray(values, dtype=float)
    array = array[:, None] if array.ndim == 1 else array
    if array.ndim != 2 or array.shape[0] < 2 or not np.all(np.isfinite(array)):
        raise InputError(field, f"got shape {np.shape(values)}; expected (N, floors) finite samples")
    if shape is not None and array.shape != shape:
        raise InputError(field, f"got shape {array.shape}; expected {shape} like the target displacement")
    return array


def _nrms(target: NDArray[np.float64], reproduced: NDArray[np.float64]) -> NDArray[np.float64]:
    """Eq. 28 a column; NaN for an identically zero target."""
    norm = np.sqrt(np.sum(target**2, axis=0))
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(norm > 0, np.sqrt(np.sum((target - reproduced) ** 2, axis=0)) / norm, np.nan)


def _checked_floors(floors: Sequence[int] | None, n: int) -> list[int]:
    numbers = list(range(1, n + 1)) if floors is None else [int(f) for f in floors]
    if len(numbers) != n or len(set(numbers)) != n or any(f < 1 for f in numbers) or numbers != sorted(numbers):
        raise InputError("floors", f"got {list(floors or [])!r}; expected {n} increasing floor numbers >= 1")
    return numbers


def _drifts(x: NDArray[np.float64], numbers: list[int]) -> tuple[NDArray[np.float64], list[bool]]:
    """Each column's story drift (the floor below from its column, the base at 0) and whether it is known."""
    below = np.zeros_like(x)
    known = []
    for column, floor in enumerate(numbers):
        if floor == 1:
            known.append(True)
        elif floor - 1 in numbers:
            below[:, column] = x[:, numbers.index(floor - 1)]
            known.append(True)
        else:
            known.append(False)
    return x - below, known


def score_floors(
    target_displacement: ArrayLike,
    target_acceleration: ArrayLike,
    reproduced_displacement: ArrayLike,
    reproduced_acceleration: ArrayLike,
    time_step: float,
    *,
    modal_periods: Sequence[float],
    story_heights: Sequence[float] | None = None,
    periods: ArrayLike | None = None,
    floors: Sequence[int] | None = None,
    target_relative_acceleration: ArrayLike | None = None,
) -> Scorecard:
    """Score a reproduced motion against its target, floor by floor.

    Parameters
    ----------
    target_displacement, reproduced_displacement
        Floor displacements relative to the base, (N, n) bottom to roof [m].
    target_acceleration, reproduced_acceleration
        Absolute floor accelerations, (N, n) [m/s^2]: the target's is the base-excited relative
        acceleration plus the ground's; under a shaker on a fixed base, relative and absolute are one.
    time_step
        Sample spacing [s].
    modal_periods
        The building's natural periods [s]; the ``outside_band`` shares count the spectral ordinates
        between the shortest and the longest of them.
    story_heights
        Story heights bottom up [m], one a column (the story below each scored floor) for the drift
        ratios; None: drifts in metres only.
    periods
        Oscillator periods of the spectra [s] (default 0.05-10 s, 60 log-spaced).
    floors
        The floor number of each column (default 1..n); a story's drift needs the floor below scored too.
    target_relative_acceleration
        The target's floor acceleration relative to the base, (N, n) [m/s^2]: its spectra are scored
        against the reproduced ones too (``outside_band_relative``); None: not scored.
    """
    x_target = _history(target_displacement, "target_displacement", None)
    shape = x_target.shape
    a_target = _history(target_acceleration, "target_acceleration", shape)
    x_reproduced = _history(reproduced_displacement, "reproduced_displacement", shape)
    a_reproduced = _history(reproduced_acceleration, "reproduced_acceleration", shape)
    modes = np.asarray(modal_periods, dtype=float).reshape(-1)
    if modes.size == 0 or not np.all(np.isfinite(modes) & (modes > 0)):
        raise InputError("modal_periods", f"got {list(modes)!r}; expected the building's natural periods [s] > 0")
    n = shape[1]
    numbers = _checked_floors(floors, n)
    heights = None
    if story_heights is not None:
        heights = np.asarray(story_heights, dtype=float).reshape(-1)
        if heights.size != n or not np.all(np.isfinite(heights) & (heights > 0)):
            raise InputError("story_heights", f"got {list(heights)!r}; expected {n} positive heights [m]")
    chosen = DEFAULT_PERIODS if periods is None else np.asarray(periods, dtype=float).reshape(-1)
    histories = [a_target, a_reproduced]
    if target_relative_acceleration is not None:
        histories.append(_history(target_relative_acceleration, "target_relative_acceleration", shape))
    spectra = pseudo_acceleration_spectrum(np.hstack(histories), time_step, periods=chosen)
    spectra_target, spectra_reproduced = spectra[:, :n], spectra[:, n : 2 * n]
    spectra_relative = spectra[:, 2 * n :] if target_relative_acceleration is not None else None
    band = (float(np.min(modes)), float(np.max(modes)))
    inside = (chosen >= band[0] * (1 - 1e-9)) & (chosen <= band[1] * (1 + 1e-9))
    if not inside.any():  # a band narrower than the grid's spacing: its nearest ordinate
        distance = np.abs(np.log(chosen / np.sqrt(band[0] * band[1])))
        inside = distance == np.min(distance)
    drifts_target, known = _drifts(x_target, numbers)
    drifts_reproduced, _ = _drifts(x_reproduced, numbers)
    nrms_x, nrms_a = _nrms(x_target, x_reproduced), _nrms(a_target, a_reproduced)
    scores = []
    for i in range(n):
        ratio = spectra_reproduced[inside, i] / spectra_target[inside, i]
        relative_ratio = (
            None if spectra_relative is None else spectra_reproduced[inside, i] / spectra_relative[inside, i]
        )
        drift = known[i]
        scores.append(
            FloorScore(
                floor=numbers[i],
                spectrum_target=spectra_target[:, i],
                spectrum_reproduced=spectra_reproduced[:, i],
                outside_band={band_: float(np.mean(np.abs(ratio - 1.0) > band_)) for band_ in BANDS},
                peak_acceleration_ratio=float(np.max(np.abs(a_reproduced[:, i])) / np.max(np.abs(a_target[:, i]))),
                peak_drift_target=float(np.max(np.abs(drifts_target[:, i]))) if drift else None,
                peak_drift_reproduced=float(np.max(np.abs(drifts_reproduced[:, i]))) if drift else None,
                residual_drift_target=float(drifts_target[-1, i]) if drift else None,
                residual_drift_reproduced=float(drifts_reproduced[-1, i]) if drift else None,
                story_height=None if heights is None else float(heights[i]),
                nrms_displacement=float(nrms_x[i]),
                nrms_acceleration=float(nrms_a[i]),
                spectrum_target_relative=None if spectra_relative is None else spectra_relative[:, i],
                outside_band_relative={}
                if relative_ratio is None
                else {band_: float(np.mean(np.abs(relative_ratio - 1.0) > band_)) for band_ in BANDS},
            )
        )
    return Scorecard(periods=chosen, band=band, floors=tuple(scores))


def score_problem(
    problem: Problem,
    *,
    target_displacement: ArrayLike,
    target_acceleration: ArrayLike,
    ground_acceleration: ArrayLike,
    displacement: ArrayLike,
    acceleration: ArrayLike,
    floors: Sequence[int] | None = None,
) -> Scorecard:
    """:func:`score_floors` of a reproduction of ``problem``'s record: the target's absolute floor
    acceleration is its base-excited relative acceleration plus ``ground_acceleration`` (the record
    at the same samples [m/s^2]); the band of the shares is the building's modal periods; the
    story heights those of ``[building] story_heights`` where given (drifts in metres otherwise).

    Parameters
    ----------
    target_displacement, target_acceleration
        The base-excited response, relative to the base (N, n) [m], [m/s^2].
    displacement, acceleration
        The reproduced floor motion under the shaker, the base at rest (N, n) [m], [m/s^2].
    floors
        Floor numbers of the columns (default every floor, bottom to roof).
    """
    ground = np.asarray(ground_acceleration, dtype=float).reshape(-1)
    relative = np.asarray(target_acceleration, dtype=float)
    relative = relative[:, None] if relative.ndim == 1 else relative
    if ground.size != relative.shape[0]:
        raise InputError("ground_acceleration", f"got {ground.size} samples; expected {relative.shape[0]}")
    numbers = list(range(1, relative.shape[1] + 1)) if floors is None else [int(f) for f in floors]
    heights = problem.limits.story_heights
    return score_floors(
        target_displacement,
        relative + ground[:, None],
        displacement,
        acceleration,
        problem.design.time_step,
        modal_periods=1.0 / problem.building.modal_properties().frequencies,
        story_heights=[heights[f - 1] for f in numbers] if heights else None,
        floors=numbers,
        target_relative_acceleration=relative,
    )
