"""Reproduction of the seed paper's figures: data, quoted numbers and computed claims.

``linkacq figures --out DIR`` (see :mod:`linkacq.commands.figures`) calls :func:`run_all`, which
builds, for every figure of the seed (numbered by order of appearance, Figs. 1–10, plus Fig. 11
for the fixed-E_crit comparison of Sec. 5.3, which the paper states without a figure), a tidy
:class:`Table` of the plotted data and writes it as ``figN.csv``; :func:`finish` then reads the
CSVs back, evaluates the claims and quoted numbers and writes ``report.md`` / ``claims.json``.

Modules, by responsibility:

- :mod:`.table` — the tidy table (``figN.csv``); :mod:`.series` — the series (legend) names;
- :mod:`.runner` — configuration, the Monte Carlo runner, its point store (``points.jsonl``),
  the exact correlated-window LIM values and :func:`run_all`;
- :mod:`.defs` (what each figure is), :mod:`.builders` (one builder per figure),
  :mod:`.physics` (helpers not in :mod:`linkacq.analytic`);
- :mod:`.verdicts` (claim kinds, equivalence tests), :mod:`.claims_model` (Figs. 1–6),
  :mod:`.claims_mc` (Figs. 7–11), :mod:`.claims` (:data:`CLAIMS`);
- :mod:`.errata` (each erratum as a computed check), :mod:`.quoted` (every printed number);
- :mod:`.report` (``report.md``, ``claims.json``, counts, failures), :mod:`.docs` (the
  generated blocks of the repository's docs).

Table columns (:data:`COLUMNS`): ``panel`` (sub-figure), ``series`` (legend name), ``x``, ``y``,
``z`` (image values), ``y_lo``/``y_hi`` (95 % Wilson interval of Monte Carlo points),
``trials`` (inside the scan) and ``failures`` (0 for analytic rows).

Randomness: every Monte Carlo point's seed is derived from the run seed and the point's
scenario (``SeedSequence([seed, crc32(spec)])``), so a point shared by two figures is computed
once and identical in both; the sample paths of Figs. 5–6 use generators derived the same way.
"""

from __future__ import annotations

from . import series
from .builders import BUILDERS, build_figure
from .claims import CLAIMS, evaluate_claims
from .defs import FIGURES, FigureDef
from .physics import correlated_chain_p_fail
from .quoted import Quoted, quoted_numbers
from .report import counts, failures, finish, headline, write_report
from .runner import (DEFAULT_TRIALS, POINTS_FILE, QUICK_TRIALS, QUICK_TRIALS_FIG10, Config,
                     MCRunner, PointStore, run_all)
from .series import EXACT_LIM
from .table import COLUMNS, Table
from .verdicts import DECORRELATION, KINDS, Claim

__all__ = [
    "BUILDERS", "CLAIMS", "COLUMNS", "DECORRELATION", "DEFAULT_TRIALS", "EXACT_LIM", "FIGURES",
    "KINDS", "POINTS_FILE", "QUICK_TRIALS", "QUICK_TRIALS_FIG10", "Claim", "Config", "FigureDef",
    "MCRunner", "PointStore", "Quoted", "Table", "build_figure", "correlated_chain_p_fail",
    "counts", "evaluate_claims", "failures", "finish", "headline", "quoted_numbers", "run_all",
    "series", "write_report",
]
