"""The capacity check's search for the largest reproducible scale (lsss_opt.capacity._search), on curves whose
crossing is known in closed form: flat at the unconstrained NRMS below the first limit, then growing as a power
of the excess scale (concave to convex), from several starting scales, with and without another placement's
answer as a hint. No designs: the search is a function of the curve alone."""

from __future__ import annotations

import pytest

from lsss_opt.capacity._search import largest_scale

FLAT, THRESHOLD, ONSET, GAIN = 0.05, 0.15, 0.2, 0.4


def _curve(power: float):
    return lambda scale: FLAT + GAIN * max(0.0, scale - ONSET) ** power


def _crossing(power: float) -> float:
    return ONSET + ((THRESHOLD - FLAT) / GAIN) ** (1.0 / power)


@pytest.mark.parametrize("power", [0.7, 1.5, 3.0])
@pytest.mark.parametrize("start", [0.05, 0.3, 3.0])
@pytest.mark.parametrize("hint", [None, "near", "far"])
def test_search_brackets_the_crossing_to_one_percent(power, start, hint):
    curve, crossing = _curve(power), _crossing(power)
    asked: list[float] = []

    def evaluate(scale: float) -> float | None:
        asked.append(scale)
        return curve(scale)

    known = {start: curve(start), 0.15: FLAT}  # the problem's own scale and the free scale
    guess = {None: None, "near": 1.002 * crossing, "far": 3.0 * crossing}[hint]
    best = largest_scale(evaluate, known, threshold=THRESHOLD, flat=FLAT, tolerance=0.01, hint=guess)
    assert best is not None and curve(best) <= THRESHOLD
    assert 0.99 * crossing <= best <= crossing
    failing = min(s for s, v in known.items() if v > THRESHOLD)
    assert failing - best <= 0.01 * best  # the bracket's width
    assert len(asked) <= (3 if hint == "near" else 8), asked
    assert len(set(asked)) == len(asked)  # no scale designed twice


def test_unverified_designs_fail_and_nothing_passing_halves_down():
    # Above 0.5 nothing is verified (None); the problem's own scale fails: the search steps down, then brackets.
    def evaluate(scale: float) -> float | None:
        return None if scale > 0.5 else _curve(1.0)(scale)

    known = {2.0: None}
    best = largest_scale(evaluate, known, threshold=THRESHOLD, flat=FLAT, tolerance=0.01)
    assert best is not None and 0.99 * _crossing(1.0) <= best <= _crossing(1.0)
    nothing = largest_scale(lambda _scale: None, {1.0: None}, threshold=THRESHOLD, flat=FLAT, tolerance=0.01)
    assert nothing is None
