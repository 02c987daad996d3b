"""Errata of the seed as computed checks.

Each erratum of ``docs/conventions.md`` that bears on a number or claim of the report has a
*reading*: what the erratum says the paper did to arrive at its printed value.  The reading is
applied to linkacq's computation and the result compared with the paper's number; only when
it matches is a difference "explained by erratum N" — otherwise it reads "differs (erratum N
does not account for it)".  An erratum that says a number is not reproducible (erratum 7)
explains nothing; its own value is checked against linkacq's and reported beside it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .verdicts import crossing, fmt

__all__ = ["PLOT_DECADE", "Reading", "erratum3", "erratum5", "erratum7", "erratum8", "explains"]

#: Erratum 5's reading accuracy of a log-scale P_fail axis: ±0.1 decade (a tenth of a decade,
#: a factor 1.26) — a value read off the plot lies where the curve is within that of the level.
PLOT_DECADE = 0.1


@dataclass
class Reading:
    """What an erratum's reading gives for the paper's number, from linkacq's computation.

    ``lo``/``hi``: the range of printed values the reading allows (equal for a point reading;
    nan when the erratum has no reading that gives the number).  ``text``: the reading and its
    numbers, for the report.
    """

    erratum: int
    lo: float
    hi: float
    text: str


def explains(r: Reading, paper: float, tol: float) -> bool:
    """Does the reading give the paper's number?  ``tol``: the rounding of the printed number
    (half a unit of its last digit) — the reading's range [lo, hi] must meet
    [paper − tol, paper + tol]; no further tolerance is stacked on a reading."""
    if not (math.isfinite(r.lo) and math.isfinite(r.hi)):
        return False
    return r.lo - tol <= paper <= r.hi + tol


def erratum3(value: float, unit: str) -> Reading:
    """Erratum 3: the printed drift speed is that of R_d/2 per revolution, not R_d/4 — v_r is
    proportional to the drift per revolution, so the reading is 2 × linkacq's value."""
    v = 2.0 * value
    return Reading(3, v, v, f"erratum 3 (drift R_d/2 per revolution): 2 × {fmt(value)} = "
                            f"{fmt(v)} {unit}".rstrip())


def erratum5(x, y, level: float, scale: float = 1.0, unit: str = "",
             paper: float | None = None) -> Reading:
    """Erratum 5: the printed tolerable jitter is read off the log-scale plot (Fig. 2) where the
    curve ``y(x)`` crosses ``level``: the reading allows every x where the curve lies within
    ±:data:`PLOT_DECADE` decades of the level (values divided by ``scale``).  With ``paper``
    the text also says where the curve is at the printed value (decades from the level)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    lo = crossing(x, y, level * 10 ** -PLOT_DECADE) / scale
    hi = crossing(x, y, level * 10 ** PLOT_DECADE) / scale
    text = (f"erratum 5 (read off the log plot, ±{PLOT_DECADE:g} decade at {100 * level:g} %): "
            f"{fmt(lo)} … {fmt(hi)} {unit}").rstrip()
    if paper is not None:
        good = np.isfinite(y) & (y > 0)
        p = float(np.exp(np.interp(paper * scale, x[good], np.log(y[good]))))
        text += (f"; the curve at the printed {paper:g} is at P = {fmt(p)} "
                 f"({math.log10(p / level):+.2f} decade)")
    return Reading(5, lo, hi, text)


def erratum7(value_pct: float, stated_pct: float = 29.0, tol_pct: float = 1.0) -> Reading:
    """Erratum 7: the printed 60 % is not reproducible; the erratum states ≈ 29 % for the
    Lorentzian at T_pass.  No reading gives 60 %; whether linkacq's value matches the
    erratum's is reported."""
    same = abs(value_pct - stated_pct) <= tol_pct
    return Reading(7, math.nan, math.nan,
                   f"erratum 7 records the printed value as not reproducible; its ≈ "
                   f"{stated_pct:g} % {'matches' if same else 'does not match'} linkacq's "
                   f"{fmt(value_pct)} %")


def erratum8(mc_vs_exact: str, mc_vs_heuristic: str) -> tuple[bool, str]:
    """Erratum 8: the heuristic P_uc[1 − r_xx] falls too fast; the exact correlated-track
    probability does not.  It explains a "differs" of the MC against the heuristic only if the
    MC agrees (equivalence test) with the exact track chain.  Returns (explains, text)."""
    ok = mc_vs_heuristic == "differs" and mc_vs_exact == "agrees"
    return ok, f"erratum 8 (exact track chain instead of the heuristic): MC vs exact chain {mc_vs_exact}"
