"""The report writer: ``report.md`` and ``claims.json`` from the CSVs of a run, with the counts
and the headline computed from the claims (no fixed text about what was found)."""

from __future__ import annotations

import json
import os

from .claims import evaluate_claims
from .defs import FIGURES
from .errata import PLOT_DECADE
from .quoted import Quoted, quoted_numbers
from .runner import POINTS_FILE
from .table import Table
from .verdicts import KINDS, MARGIN_EQUAL, MARGIN_FAIR, Claim, fmt

__all__ = ["counts", "failures", "finish", "headline", "write_report"]

VERDICTS = ("agrees", "differs", "inconclusive")


def _claim_row(c: Claim) -> dict:
    return dict(key=c.key, paper=c.paper, kind=c.kind, verdict=c.verdict, label=c.label,
                numbers=c.numbers_text(),
                explanation=c.explanation, unexplained=c.unexplained if c.verdict == "differs" else "")


def _quoted_row(x: Quoted) -> dict:
    return dict(key=x.key, quantity=x.quantity, kind=x.kind, paper=x.paper, unit=x.unit,
                value=x.value, verdict=x.verdict, erratum=x.erratum,
                reading=x.reading.text if x.reading else "")


def counts(claims: list[dict], quoted: list[dict]) -> dict:
    """Verdict counts by kind, from the rows of ``claims.json`` (``claims``: all figures' rows
    in one list): ``{"claims": {kind: {verdict: n, "explained": n}}, "quoted": {...}}``."""
    out = {"claims": {k: {v: 0 for v in (*VERDICTS, "explained")} for k in KINDS},
           "quoted": {k: {v: 0 for v in (*VERDICTS, "explained", "not accounted",
                                         "unexplained")} for k in KINDS if k != "statistical"}}
    for c in claims:
        d = out["claims"][c["kind"]]
        d[c["verdict"]] += 1
        d["explained"] += c["verdict"] == "differs" and bool(c["explanation"])
    for q in quoted:
        d = out["quoted"][q["kind"]]
        v = q["verdict"]
        d["agrees" if v == "agrees" else "inconclusive" if v == "inconclusive" else "differs"] += 1
        d["explained"] += v.startswith("differs: explained")
        d["not accounted"] += "does not account" in v
        d["unexplained"] += v == "differs: unexplained"
    return out


def headline(n: dict) -> list[str]:
    """The report's summary sentences from :func:`counts`."""
    r, s, c = (n["claims"][k] for k in ("reproduced", "statistical", "consistency"))
    qr, qc = n["quoted"]["reproduced"], n["quoted"]["consistency"]
    return [
        f"Reproduced (an independent computation against the paper): {r['agrees']} agree, "
        f"{r['differs']} differ ({r['explained']} explained), {r['inconclusive']} inconclusive.",
        f"Statistical (Monte Carlo, equivalence tests): {s['agrees']} agree, {s['differs']} "
        f"differ ({s['explained']} explained), {s['inconclusive']} inconclusive.",
        f"Consistency checks (true by construction; listed, not counted): {c['agrees']} of "
        f"{c['agrees'] + c['differs'] + c['inconclusive']} hold.",
        f"Quoted numbers: {qr['agrees']} of {sum(qr[v] for v in VERDICTS)} agree, "
        f"{qr['differs']} differ ({qr['explained']} explained by their erratum, "
        f"{qr['not accounted']} not accounted for by their erratum, {qr['unexplained']} without "
        f"an erratum), {qr['inconclusive']} inconclusive; {qc['agrees']} of "
        f"{sum(qc[v] for v in VERDICTS)} consistency numbers hold (not counted).",
    ]


def failures(meta: dict, claims: dict[int, list[Claim]] | None = None) -> list[str]:
    """What failed in a run, one line each: Monte Carlo points / exact-LIM values, the
    rendering, claim evaluations.  ``linkacq figures`` exits nonzero when this is not empty."""
    out = [f"Monte Carlo: {e}" for e in meta.get("mc_errors", [])]
    render = str(meta.get("render", ""))
    if render.startswith("failed"):
        out.append(f"rendering {render}")
    for n, cl in (claims or {}).items():
        out += [f"claims of figure {n}: {c.detail}" for c in cl if c.key == "error"]
    return out


def _trials_line(meta: dict) -> str:
    drawn = meta.get("mc_trials_drawn")
    drawn_text = f"{drawn:,} trials drawn, " if drawn is not None else ""
    return (f"- mode: **{'quick' if meta['quick'] else 'full'}**, seed {meta['seed']}, "
            f"{meta['trials_per_point']:,} trials drawn per Monte Carlo point "
            f"({meta['mc_points']} points: {drawn_text}{meta['mc_trials']:,} with the target "
            "inside the scan, the P_fail denominator)")


def write_report(out_dir, tables: dict[int, Table], claims: dict[int, list[Claim]],
                 quoted: list[Quoted], meta: dict) -> str:
    """Write ``report.md`` into ``out_dir`` and return its text."""
    lines = ["# linkacq reproduction report", "",
             "Seed: Hechenblaikner, *Impact of spectral noise shape and correlations of laser "
             "beam jitter on acquiring optical links in space* (Appl. Opt. 2022). Figures are "
             "numbered by order of appearance in the seed; Fig. 11 is the fixed-E_crit "
             "comparison that Sec. 5.3 states without a figure.", "",
             _trials_line(meta),
             f"- runtime: {meta['elapsed_s']:.1f} s in all, Monte Carlo {meta['mc_elapsed_s']:.1f} s"
             f" ({meta['workers']} workers, {meta['cpu_count']} CPUs on {meta['machine']}, "
             f"executor {meta.get('executor', 'process')}), exact correlated-window LIM "
             f"{meta.get('exact_s', 0.0):.1f} s",
             *([f"- resumed: {meta['mc_resumed']} of the {meta['mc_points']} Monte Carlo points "
                f"came from `{POINTS_FILE}` of earlier runs; the Monte Carlo of all points took "
                f"{meta['mc_elapsed_total_s']:.1f} s of wall time when they were made"]
              if meta.get("mc_resumed") else []),
             f"- rendering: {meta.get('render', 'not run')}", ""]
    if meta["quick"]:
        lines += ["> **Quick mode**: few points and trials. Verdicts that the 95 % intervals "
                  "cannot decide are labelled *inconclusive*; run without `--quick` for the "
                  "paper's statistics (≥ 6E4 trials per point).", ""]
    failed = failures(meta, claims)
    if failed:
        lines += ["> **Failures** (points left empty, their claims inconclusive; "
                  "`linkacq figures` exits with status 1):", ""]
        lines += [f"> - `{e[:300]}`" for e in failed[:20]]
        lines.append("")
    rows = [_claim_row(c) for cl in claims.values() for c in cl]
    n = counts(rows, [_quoted_row(x) for x in quoted])
    lines += [*headline(n), "",
              "Kinds: **reproduced** — an independent computation of linkacq against the "
              "paper's statement; **statistical** — Monte Carlo points decide: *agrees* only "
              "if every 95 % interval lies within the stated margin of the reference "
              f"(±{MARGIN_EQUAL:.0%} for the paper's 'equals', 'very well', 'close'; "
              f"±{MARGIN_FAIR:.0%} for 'fair', 'approaches', 'settles at'), an ordering only "
              "by separated 95 % intervals, otherwise *inconclusive*; **consistency** — true "
              "by construction (a definition, a closed form, a figure re-read from its formula, "
              "hand-picked inputs): listed, not counted. A difference is *explained* only by a "
              "computed check (an erratum's reading applied to linkacq's value, or the exact "
              "correlated-window LIM); a check that was tried and fails is printed as "
              "'differs (… does not account for it)'.", ""]
    for k in tables:
        fd = FIGURES[k]
        lines += [f"## Figure {k} — {fd.title}", "",
                  f"![Figure {k}](fig{k}.png)", "",
                  f"*Paper:* {fd.caption}", "",
                  f"Data: [`fig{k}.csv`](fig{k}.csv) ({len(tables[k])} rows; x: {fd.x_label}, "
                  f"y: {fd.y_label}).", "",
                  "| claim (paper) | kind | linkacq numbers | verdict |", "|---|---|---|---|"]
        for c in claims[k]:
            nums = c.numbers_text() + (f" — {c.detail}" if c.detail else "")
            lines.append(f"| {c.paper} | {c.kind} | {nums.replace('|', '/')} | **{c.label}** |")
        lines.append("")
    lines += ["## Numbers quoted in the paper", "",
              "Tolerance: 2 % or half a unit of the last printed digit, whichever is larger. "
              "An erratum's reading is applied to linkacq's computation (erratum 5: a value "
              f"read off the log-scale plot, ±{PLOT_DECADE:g} decade in P_fail); the difference "
              "is explained only if the reading gives the printed number to its rounding (half a unit of "
              "the last digit).", "",
              "| quantity | kind | paper | linkacq | verdict | source / erratum reading |",
              "|---|---|---|---|---|---|"]
    for x in quoted:
        unit = f" {x.unit}" if x.unit else ""
        src = "; ".join(s for s in (x.source, x.alt, x.reading.text if x.reading else "") if s)
        lines.append(f"| {x.quantity} | {x.kind} | {x.paper:g}{unit} | {fmt(x.value)}{unit} | "
                     f"**{x.verdict}** | {src} |")
    lines += ["", "## Runtime per figure", "", "| figure | build [s] | MC points |", "|---|---|---|"]
    for k in tables:
        lines.append(f"| {k} | {meta['figure_s'].get(str(k), 0):.1f} | "
                     f"{meta['figure_mc'].get(str(k), 0)} |")
    text = "\n".join(lines) + "\n"
    with open(os.path.join(out_dir, "report.md"), "w", encoding="utf-8") as fh:
        fh.write(text)
    return text


def finish(out_dir, meta: dict) -> tuple[str, dict]:
    """Read the CSVs back, evaluate claims and quoted numbers, write ``report.md``,
    ``meta.json`` and ``claims.json`` (rows, counts and the list of failures)."""
    tables = {n: Table.from_csv(os.path.join(out_dir, f"fig{n}.csv")) for n in meta["figures"]}
    claims = {n: evaluate_claims(n, t) for n, t in tables.items()}
    quoted = quoted_numbers(tables)
    text = write_report(out_dir, tables, claims, quoted, meta)
    with open(os.path.join(out_dir, "meta.json"), "w", encoding="utf-8") as fh:
        json.dump(meta, fh, indent=1)
    rows = {str(n): [_claim_row(c) for c in cl] for n, cl in claims.items()}
    qrows = [_quoted_row(x) for x in quoted]
    summary = {"claims": rows, "quoted": qrows,
               "counts": counts([r for cl in rows.values() for r in cl], qrows),
               "failures": failures(meta, claims)}
    with open(os.path.join(out_dir, "claims.json"), "w", encoding="utf-8") as fh:
        json.dump(summary, fh, indent=1, default=float)
    return text, summary
