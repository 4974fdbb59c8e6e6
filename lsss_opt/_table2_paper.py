"""The paper's Table II as published, and why the cells we do not reproduce differ.

Kept apart from the computation (:mod:`lsss_opt.table2`) because it is data:
the published numbers, the tolerance a cell counts as reproduced within, and
for each variant the written reason of every cell outside it. The numbers in
the reasons come from ``benchmarks/table2_hypotheses.py``, which recomputes
each hypothesis named here; ``tests/test_table2.py`` checks the claims a reason
rests on.
"""

from __future__ import annotations

#: Table II of Yu et al. (2005) as published; x = displacement, a = acceleration
#: relative to the base, floors from the bottom. ``tfm_drift32`` also gives, in
#: the paper's parentheses, errors of each story's relative response (d, r).
PAPER_TABLE2: dict[str, dict[str, float]] = {
    "tfm_x1": {"x3": 0.143, "x2": 0.077, "x1": 0.042, "a3": 0.913, "a2": 0.165, "a1": 0.074},
    "tfm_x2": {"x3": 0.082, "x2": 0.042, "x1": 0.108, "a3": 0.510, "a2": 0.056, "a1": 0.801},
    "tfm_x3": {"x3": 0.001, "x2": 0.126, "x1": 0.246, "a3": 0.002, "a2": 0.698, "a1": 1.292},
    "tfm_drift32": {
        "x3": 0.389,
        "x2": 0.528,
        "x1": 0.636,
        "a3": 1.094,
        "a2": 1.499,
        "a1": 1.700,
        "d3": 0.001,
        "d2": 0.442,
        "d1": 0.636,
        "r3": 0.009,
        "r2": 1.267,
        "r1": 1.700,
    },
    "least_squares": {"x3": 0.043, "x2": 0.040, "x1": 0.116, "a3": 0.232, "a2": 0.138, "a1": 0.292},
}

#: How the transfer-function columns are computed, the default first (see :func:`lsss_opt.table2.reproduce_table2`).
VARIANTS: tuple[str, ...] = ("newmark", "frequency-domain")

#: A computed cell within this of the paper's value counts as reproduced [-].
TOLERANCE = 0.02

_MATCHED_DISPLACEMENT = (
    "matched by construction: T_i(s) H_i3(s) m_s equals the base-excitation transfer sum_j H_ij(s) m_j on any "
    "frequency grid, so only a step between filtering and simulating can leave an error. Every such step we could"
    " name leaves at most 0.018 here and none leaves 0.042: dropping the command's part before t = 0 (0.001 to "
    "0.004), no padding, 2^k or 2N padding (no change at 3 digits), 0.02 or 0.01 or 0.005 s, Newmark explicit, "
    "exact zero- or first-order hold, average-acceleration Newmark (0.018, which spoils T3's 0.001 into 0.035), "
    "the record interpolated linearly, by spline or by hold, Table I rounded in the filter only; dropping the "
    "non-causal half of the filter's impulse response instead gives 0.32 at 0.02 s and 7.1 at 0.01 s. What does "
    "fit: the T1 and T2 commands lagging by 2.5 ms (fitted alone to each column: 2.52 ms for T1, 2.47 ms for T2),"
    " which also gives T2's floor-1 0.111 (paper 0.108) and leaves T3, whose 0.001 rules out any lag there. The "
    "paper blames 'the discrete Fourier/Laplace transformations' and does not say more; we do not add a lag we "
    "cannot derive."
)

_MATCHED_T2 = (
    "T2's matched floor, as tfm_x1.x1: none of the steps named there leaves more than 0.019 on it, and the lag that"
    " fits is the same, 2.47 ms fitted to this column alone (2.52 ms to T1's)."
)

_HIGH_FREQUENCY = (
    "set by what the record holds above its own Nyquist frequency (25 Hz): |T1| rises as f^2 from about 20 Hz"
    " (178 at 25 Hz, 1,340 at 50 Hz) and the roof answers that content. The 0.02 s record has none, so the value"
    " depends on how it is brought to 0.01 s: linear interpolation {linear}, cubic spline {cubic}, band-limited"
    " {band}, sample-and-hold {hold}. The paper's {paper} lies inside this range; it used a record or an"
    " interpolation it does not describe, and with the one record we have the cell is not determined."
)

_LEAST_SQUARES_ROOF = (
    "the least-squares command is the exact minimiser of Eq. 19 (KKT residuals checked) and its displacement cells"
    " match within 0.002, yet its roof acceleration error is 0.181 against 0.232. Not from the weighting of"
    " z = [x; dt v; dt^2 a] (x only, x and v, or unscaled [x; v; a] all give 0.181), the interpolation (0.181 to"
    " 0.189), 0.005 s (0.181) or the printed Eq. 28 (0.177); absolute accelerations give 0.275 but then 0.461 and"
    " 0.835 on floors 2 and 1, against the paper's 0.138 and 0.292. No variant we found reproduces it."
)

#: Why each cell outside :data:`TOLERANCE` differs, per variant, keyed ``"<method>.<response>"``.
REASONS: dict[str, dict[str, str]] = {
    "newmark": {
        "tfm_x1.x1": "T1's matched floor: " + _MATCHED_DISPLACEMENT,
        "tfm_x2.x2": _MATCHED_T2,
        "tfm_x1.a3": "T1's roof acceleration is "
        + _HIGH_FREQUENCY.format(linear="0.806", cubic="0.360", band="0.361", hold="3.56", paper="0.913"),
        "tfm_x1.a2": "T1's floor-2 acceleration also depends on the record's content above 25 Hz (tfm_x1.a3):"
        " linear interpolation 0.250, cubic spline 0.243, band-limited 0.256, sample-and-hold 0.534, 0.242 in the"
        " frequency domain at the record's 0.02 s. The paper's 0.165 lies below all of them; only the printed Eq. 28"
        " read literally (sums of |y - y'| and |y|, not of squares) comes near it (0.168), and that reading loses"
        " other cells (22 reproduced, not 23).",
        "tfm_x2.a1": "T2's floor-1 acceleration depends on how the responses are discretised: 0.885 with Newmark"
        " explicit at 0.01 s, 0.849 in the frequency domain at 0.01 s, 0.959 at 0.02 s, 0.814 with an exact"
        " first-order hold at 0.01 s. The paper's 0.801 is nearest the first-order hold, which loses other cells"
        " (16 of the 24 transfer-function cells, not 18).",
        "tfm_x3.a3": "T3's matched roof, in acceleration: Newmark explicit's own error at the third mode"
        " (omega_3 dt = 1.03 at 0.01 s) leaves 0.024 where the paper has 0.002; the frequency-domain variant,"
        " exact at every frequency, gives 0.000 and reproduces it.",
        "tfm_drift32.r3": "T32's matched story, in acceleration: Newmark explicit's error at the higher modes, as for"
        " T3's roof (0.069 against 0.009); the frequency-domain variant gives 0.000 and reproduces it.",
        "least_squares.a3": _LEAST_SQUARES_ROOF,
    },
    "frequency-domain": {
        "tfm_x1.x1": "T1's matched floor: " + _MATCHED_DISPLACEMENT,
        "tfm_x2.x2": _MATCHED_T2,
        "tfm_x1.a1": "T1's matched floor, in acceleration: exact here (0.000); the paper's 0.074 goes with its"
        " matched displacement's 0.042 (see tfm_x1.x1). The newmark variant gives 0.088 and reproduces it.",
        "tfm_x2.a2": "T2's matched floor, in acceleration: exact here (0.000); the paper's 0.056 goes with its"
        " matched displacement's 0.042 (see tfm_x2.x2). The newmark variant gives 0.046 and reproduces it.",
        "tfm_x1.a3": "T1's roof acceleration is "
        + _HIGH_FREQUENCY.format(linear="0.787", cubic="0.356", band="0.356", hold="3.46", paper="0.913")
        + " This variant runs at the record's 0.02 s and gives 0.356.",
        "tfm_x1.a2": "T1's floor-2 acceleration depends on the record's content above 25 Hz as tfm_x1.a3 does"
        " (0.242 at 0.02 s; the newmark variant's reason gives the range); the paper's 0.165 lies below it.",
        "tfm_x2.a1": "T2's floor-1 acceleration depends on how the responses are discretised (0.959 here at 0.02 s,"
        " 0.849 in the frequency domain at 0.01 s, 0.885 with Newmark explicit, 0.814 with an exact first-order"
        " hold); the paper's 0.801 is nearest the first-order hold, which loses other cells.",
        "tfm_x3.a2": "depends on the time step and the integrator: 0.758 here at the record's 0.02 s, 0.725 in the"
        " frequency domain at 0.01 s, 0.706 with the newmark variant (reproduced).",
        "tfm_x3.a1": "as tfm_x3.a2: 1.402 here at 0.02 s, 1.304 with the newmark variant (reproduced).",
        "tfm_drift32.a2": "as tfm_x3.a2: 1.520 here at 0.02 s, 1.497 with the newmark variant (reproduced).",
        "tfm_drift32.a1": "as tfm_x3.a2: 1.734 here at 0.02 s, 1.716 with the newmark variant (reproduced).",
        "least_squares.a3": _LEAST_SQUARES_ROOF,
        "tfm_drift32.r1": "story 1's relative acceleration is floor 1's (tfm_drift32.a1): 1.734 here, 1.716 with the"
        " newmark variant (reproduced).",
    },
}
