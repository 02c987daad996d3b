"""Claims and the statistics that decide them.

A :class:`Claim` is one statement of the paper with linkacq's verdict, of one of three kinds
(:data:`KINDS`), reported apart:

- ``reproduced``: an independent computation of linkacq (the model, a generator, a closed form
  evaluated with the paper's parameters) is compared with the paper's statement;
- ``consistency``: true by construction (a definition re-evaluated, a figure re-read from the
  formula that drew it, hand-picked inputs): listed, never counted as agreement;
- ``statistical``: Monte Carlo points decide; "agrees" only by an **equivalence test** — every
  95 % interval lies within a stated margin of the reference (:func:`equivalence`) — or, for an
  ordering, by separated 95 % intervals (:func:`lower`); anything else is "inconclusive".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from ..mc.results import wilson_interval

__all__ = ["DECORRELATION", "KINDS", "MARGIN_EQUAL", "MARGIN_FAIR", "Claim", "combine",
           "equivalence", "fmt", "lower", "mc_valid", "point", "pool", "ratio_equivalence",
           "wilson"]

KINDS = ("reproduced", "statistical", "consistency")

#: Equivalence margins (relative to the reference) of the statistical claims: the paper's
#: "equals", "agree very well", "close" — and its "fair agreement", "approaches", "settles at".
MARGIN_EQUAL = 0.10
MARGIN_FAIR = 0.30

#: Paper-vs-linkacq explanation of LIM below Eq. 6 (docs/conventions.md has no erratum for it: it
#: is physics the seed's Eq. 6 leaves out, not a misprint).
DECORRELATION = "window decorrelation within the passage, Sec. 4.2"

wilson = wilson_interval  # one Wilson interval for the whole project


@dataclass
class Claim:
    """One statement of the paper about a figure, with linkacq's verdict and numbers."""

    figure: int
    key: str
    paper: str
    verdict: str  # "agrees", "differs" or "inconclusive"
    numbers: dict = field(default_factory=dict)
    detail: str = ""
    #: Why a "differs" verdict differs, computed like the verdict (an erratum check of
    #: :mod:`linkacq.figures.errata` or the exact correlated-window LIM); empty if nothing
    #: computed explains it.
    explanation: str = ""
    kind: str = "reproduced"  # one of KINDS
    #: A computed check that was tried and does not explain the difference (printed).
    unexplained: str = ""

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"claim {self.key}: kind {self.kind!r} is not one of {KINDS}")

    @property
    def label(self) -> str:
        """The verdict as printed: "differs: explained (…)" where a computed explanation
        holds, "differs (… does not account for it)" where one was tried and fails."""
        if self.verdict == "differs" and self.explanation:
            return f"differs: explained ({self.explanation})"
        if self.verdict == "differs" and self.unexplained:
            return f"differs ({self.unexplained})"
        return self.verdict

    def numbers_text(self) -> str:
        return ", ".join(f"{k} = {fmt(v)}" for k, v in self.numbers.items())


def fmt(v) -> str:
    """A number as the report prints it (4 significant digits; 3 beyond 1e4 or below 1e-3)."""
    if isinstance(v, (bool, np.bool_)):
        return str(bool(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if not math.isfinite(v):
            return "n/a"
        if v == 0:
            return "0"
        if abs(v) >= 1e4 or abs(v) < 1e-3:
            return f"{v:.3g}"
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    return str(v)


def pool(d: dict, mask=None) -> tuple[float, float, float, int]:
    """Pooled (p, lo, hi, trials) of MC points (selected by mask) from their counts.

    Counts are rescaled from the table's y (p = y, failures = y·trials), so a perturbed y
    changes the pooled estimate too.
    """
    if mask is None:
        mask = np.ones(d["x"].size, bool)
    n = d["trials"][mask]
    ok = n > 0
    n = n[ok]
    k = np.round(d["y"][mask][ok] * n)
    if n.sum() <= 0:
        return (math.nan, math.nan, math.nan, 0)
    lo, hi = wilson(float(k.sum()), float(n.sum()))
    return (float(k.sum() / n.sum()), lo, hi, int(n.sum()))


def lower(a: tuple, b: tuple) -> str:
    """Is estimate a below estimate b? Each (p, lo, hi, ...): "agrees" only if a's 95 % interval
    lies below b's, "differs" if above, else "inconclusive"."""
    if not (math.isfinite(a[0]) and math.isfinite(b[0])):
        return "inconclusive"
    if a[2] < b[1]:
        return "agrees"
    if a[1] > b[2]:
        return "differs"
    return "inconclusive"


def point(d: dict, i: int) -> tuple:
    return (float(d["y"][i]), float(d["y_lo"][i]), float(d["y_hi"][i]), int(d["trials"][i]))


def mc_valid(d: dict) -> np.ndarray:
    return (d["trials"] > 0) & np.isfinite(d["y"])


def equivalence(mc: dict, ref, margin: float) -> tuple[str, dict]:
    """Equivalence test of MC points against reference values (a TOST at 95 %).

    A point agrees if its 95 % interval [lo, hi] lies inside [ref·(1 − margin),
    ref·(1 + margin)], differs if the interval lies wholly outside that band, and is
    inconclusive otherwise.  All points agree → "agrees"; any differs → "differs"; else
    "inconclusive".  No interval is widened.
    """
    ref = np.asarray(ref, float)
    ok = mc_valid(mc) & np.isfinite(ref)
    if not ok.any():
        return "inconclusive", {"points": 0}
    lo, hi, r = mc["y_lo"][ok], mc["y_hi"][ok], ref[ok]
    b_lo, b_hi = r * (1 - margin), r * (1 + margin)
    inside = (lo >= b_lo) & (hi <= b_hi)
    outside = (hi < b_lo) | (lo > b_hi)
    nums = {"points": int(ok.sum()), "equivalent": int(inside.sum()), "outside": int(outside.sum())}
    if inside.all():
        return "agrees", nums
    if outside.any():
        return "differs", nums
    return "inconclusive", nums


def ratio_equivalence(a: tuple, b: tuple, margin: float) -> tuple[str, float, float]:
    """Equivalence of two pooled estimates (p, lo, hi, trials): the 95 % interval of a/b (log
    method, Katz) inside [1 − margin, 1 + margin] → "agrees", wholly outside → "differs", else
    "inconclusive".  Returns (verdict, lo, hi) of the ratio interval."""
    pa, na, pb, nb = a[0], a[3], b[0], b[3]
    if not (math.isfinite(pa) and math.isfinite(pb)) or pa <= 0 or pb <= 0:
        return "inconclusive", math.nan, math.nan
    ka, kb = pa * na, pb * nb
    se = math.sqrt((1 - pa) / ka + (1 - pb) / kb)
    r = pa / pb
    lo, hi = r * math.exp(-1.959964 * se), r * math.exp(1.959964 * se)
    if lo >= 1 - margin and hi <= 1 + margin:
        return "agrees", lo, hi
    if hi < 1 - margin or lo > 1 + margin:
        return "differs", lo, hi
    return "inconclusive", lo, hi


def combine(vs: Iterable[str]) -> str:
    vs = list(vs)
    if any(v == "differs" for v in vs):
        return "differs"
    if vs and all(v == "agrees" for v in vs):
        return "agrees"
    return "inconclusive"


def interp_log(x, y, xq):
    good = np.isfinite(y) & (y > 0)
    return float(np.exp(np.interp(xq, x[good], np.log(y[good]))))


def crossing(x, y, level):
    """First x where y (increasing) crosses ``level`` (log-linear interpolation), nan if none."""
    y = np.asarray(y, float)
    above = np.flatnonzero(y >= level)
    if above.size == 0 or above[0] == 0:
        return math.nan
    i = above[0]
    y0, y1 = max(y[i - 1], 1e-300), y[i]
    f = (math.log(level) - math.log(y0)) / (math.log(y1) - math.log(y0))
    return float(x[i - 1] + f * (x[i] - x[i - 1]))
