"""The largest reproducible scale from a few designs: a bracketing search on the fidelity-vs-scale curve.

The coupled model is linear and every design is held to limits proportional to the shaker's capacities, so the
design at record scale :math:`s` is :math:`s` times the design of the unit record with its limits divided by
:math:`s`: the largest displacement NRMS is a curve :math:`n(s)` that is flat at the unconstrained optimum's
value below the scale where a limit is first reached, and grows as the limits tighten against the record. The
largest reproducible scale is where :math:`n(s)` crosses the fidelity threshold :math:`T`. The search brackets
that crossing from what the check already knows (the free scale, where the optimum reaches no limit, and the
constrained design at the problem's scale), steps up by extrapolating the curve where no failing scale is known,
then interpolates inside the bracket (three points where the curve is monotone there, else two) and straddles
the estimate (one scale just below it, one just above), so that the bracket shrinks to its tolerance in a few
designs rather than by halving it.

Only the answer's width is the bisection's (:data:`~._check.BISECTION_TOLERANCE`); every point it returns is a
design the caller made (``evaluate``), verified on its own.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["largest_scale", "search_scale"]

#: Largest factor a step up the curve takes [-].
MAX_STEP = 2.0
#: Smallest step a straddle leaves between the estimate and a bracket's end, a share of the tolerance [-].
STRADDLE = 0.4
#: A curve value this share of (threshold - flat) above the flat value is on the constrained part [-].
CONSTRAINED = 0.05
#: Evaluations the search makes at most (today's doublings and bisection took up to 15).
MAX_EVALUATIONS = 14


def search_scale(scale: float, low: float, high: float) -> float:
    """``scale`` at 4 significant digits (a scale a person reads), more where that would leave (low, high)."""
    for digits in (4, 5, 6, 8, 12):
        rounded = float(f"{scale:.{digits}g}")
        if low < rounded < high:
            return rounded
    return scale


def _bracket(known: dict[float, float | None], threshold: float) -> tuple[float | None, float | None]:
    """The largest passing scale and the smallest failing scale above it (None where there is none)."""
    passing = [s for s, v in known.items() if v is not None and v <= threshold]
    low = max(passing) if passing else None
    failing = [s for s, v in known.items() if not (v is not None and v <= threshold) and (low is None or s > low)]
    return low, (min(failing) if failing else None)


def _step_up(known: dict[float, float | None], low: float, threshold: float, flat: float, tolerance: float) -> float:
    """Where to look for a failing scale above ``low`` (every known scale passes): the two largest passing
    scales on the constrained part of the curve extrapolated to the threshold (a convex curve is crossed
    beyond it, so the step tends to overshoot, which is what a bracket needs), a doubling otherwise."""
    level = flat + CONSTRAINED * (threshold - flat)
    constrained = sorted((s, v) for s, v in known.items() if v is not None and v > level and s <= low)
    target = MAX_STEP * low
    if len(constrained) >= 2:
        (s1, v1), (s2, v2) = constrained[-2:]
        if v2 > v1:
            target = s2 + (s2 - s1) * (threshold - v2) / (v2 - v1)
    target = max(target * (1 + 0.5 * tolerance), low * (1 + (1 - STRADDLE / 2) * tolerance))
    return min(target, MAX_STEP * low)


def _interpolate(known: dict[float, float | None], low: float, high: float, threshold: float) -> float:
    """The threshold's crossing in (low, high): the quadratic through the three verified points nearest the
    bracket where it is monotone there, else the line through its ends, else the middle (an unverified end)."""
    v_low, v_high = known[low], known[high]
    if v_low is None or v_high is None or v_high <= v_low:
        return 0.5 * (low + high)
    line = low + (high - low) * (threshold - v_low) / (v_high - v_low)
    others = sorted(
        (abs(s - 0.5 * (low + high)), s, v) for s, v in known.items() if v is not None and s not in (low, high)
    )
    if not others:
        return line
    _, s3, v3 = others[0]
    xs, ys = (low, high, s3), (v_low, v_high, v3)
    # Newton's form of the quadratic through the three points, solved for the threshold by bisection on
    # (low, high) where it is monotone there (its vertex outside the bracket).
    d01 = (ys[1] - ys[0]) / (xs[1] - xs[0])
    d12 = (ys[2] - ys[1]) / (xs[2] - xs[1])
    curvature = (d12 - d01) / (xs[2] - xs[0])

    def quadratic(s: float) -> float:
        return ys[0] + d01 * (s - xs[0]) + curvature * (s - xs[0]) * (s - xs[1])

    slopes = [d01 + curvature * (2 * s - xs[0] - xs[1]) for s in (low, high)]
    if min(slopes) <= 0:
        return line
    a, b = low, high
    for _ in range(60):
        middle = 0.5 * (a + b)
        a, b = (middle, b) if quadratic(middle) <= threshold else (a, middle)
    return 0.5 * (a + b)


def largest_scale(
    evaluate: Callable[[float], float | None],
    known: dict[float, float | None],
    *,
    threshold: float,
    flat: float,
    tolerance: float,
    hint: float | None = None,
) -> float | None:
    """The largest scale [-] whose design is reproducible, to ``tolerance`` (relative width of the last bracket).

    Parameters
    ----------
    evaluate
        The design at a scale: its largest displacement NRMS [-], None where it is not verified (it fails).
        Called only at scales not in ``known``; ``known`` is updated with each answer.
    known
        Scale -> NRMS (None: not verified) of what is known already (the problem's own scale, the free scale).
    threshold
        The fidelity threshold [-].
    flat
        The unconstrained optimum's NRMS [-], the curve's value below the first limit.
    tolerance
        Relative width the bracket is shrunk to [-].
    hint
        A guess of the answer [-] (another placement's on the same building and record): straddled first where
        it is inside the bracket (or above every passing scale when no failing one is known). The answer is
        the bracket's either way; a good guess saves the steps that would find it.

    Returns
    -------
    float or None
        The largest passing scale of the last bracket; None where no scale tried passes.
    """

    def ask(scale: float) -> None:
        if scale not in known:
            known[scale] = evaluate(scale)

    guesses = [] if hint is None else [hint * (1 - STRADDLE * tolerance), hint * (1 + STRADDLE * tolerance)]
    for _ in range(MAX_EVALUATIONS):
        low, high = _bracket(known, threshold)
        guesses = [g for g in guesses if (low is None or g > low) and (high is None or g < high)]
        if guesses and low is not None and (high is None or high - low > tolerance * low):
            # Below the guess first; above it next if that passes (else the guess is dropped: it was too high).
            ask(search_scale(guesses.pop(0), low, float("inf") if high is None else high))
            continue
        if low is None:
            # Nothing passes: halve below the smallest failing scale.
            assert high is not None, "the search starts from at least one scale"
            ask(search_scale(high / MAX_STEP, 0.0, high))
            continue
        if high is None:
            ask(search_scale(_step_up(known, low, threshold, flat, tolerance), low, float("inf")))
            continue
        if high - low <= tolerance * low:
            return low
        estimate = _interpolate(known, low, high, threshold)
        width = high - low
        # Straddle the estimate: a scale just below it first (the interpolation of a convex curve falls short of
        # the crossing), or just above it where the one below is already known to pass; never within a
        # twentieth of the bracket's ends, so that a poor estimate still shrinks it.
        half = STRADDLE * tolerance * estimate
        guard = 0.05 * width
        below, above = estimate - half, estimate + half
        trial = below if below > low + guard else above
        if trial >= high - guard:
            trial = max(low + guard, min(estimate, high - guard))
        ask(search_scale(trial, low, high))
    low, _ = _bracket(known, threshold)
    return low
