"""Generated blocks of the repository's docs, from a committed run's ``claims.json`` and
``meta.json`` (``docs/full-run/``): no number about the reproduction is typed in by hand.

A block is the text between ``<!-- generated: NAME -->`` and ``<!-- end generated -->`` in
README.md, docs/reproduction.md and docs/full-run/README.md; :func:`update` rewrites every
block from the run, :func:`stale` lists the files whose committed blocks differ from what the
run gives (``tests/test_figures_docs.py`` fails on them).  ``python scripts/gen_docs.py``
rewrites them; ``--check`` only reports.
"""

from __future__ import annotations

import json
import os
import re

import numpy as np

from . import series as S
from .report import headline
from .table import Table
from .verdicts import MARGIN_EQUAL, equivalence, fmt, interp_log

__all__ = ["BLOCKS", "DOC_FILES", "RUN_DIR", "render_blocks", "stale", "update"]

#: The committed run the docs quote, relative to the repository root.
RUN_DIR = "docs/full-run"
#: Files with generated blocks, relative to the repository root.
DOC_FILES = ("README.md", "docs/reproduction.md", "docs/full-run/README.md", "docs/deploy.md",
             "docs/performance.md")
#: Recorded runs whose output is longer: README shows their last line (the record has them all;
#: docs/performance.md shows bench_matrix's, docs/deploy.md container-check's table).
LONG_OUTPUT_LINES = 12

_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
_BLOCK = re.compile(r"(<!-- generated: ([\w-]+) -->\n)(.*?)(<!-- end generated -->)", re.S)


def _n(x: float) -> str:
    return f"{x:,.0f}" if abs(x) >= 100 else f"{x:.1f}"


def _run_line(meta: dict) -> str:
    drawn = meta.get("mc_trials_drawn")
    drawn_text = f"{drawn:,} trials drawn, " if drawn is not None else ""
    return (f"seed {meta['seed']}, {meta['trials_per_point']:,} trials per Monte Carlo point, "
            f"{meta['mc_points']} points ({drawn_text}{meta['mc_trials']:,} with the target "
            f"inside the scan)")


def _summary(claims: dict, meta: dict) -> str:
    lines = [f"Run: {_run_line(meta)}. Its report: {_time_line(meta)}.", ""]
    lines += [f"- {s}" for s in headline(claims["counts"])]
    if claims.get("failures"):
        lines += ["", f"**{len(claims['failures'])} failure(s)**: the run is incomplete."]
    return "\n".join(lines)


def _time_line(meta: dict) -> str:
    out = (f"{_n(meta['elapsed_s'])} s in all (Monte Carlo {_n(meta['mc_elapsed_s'])} s for "
           f"{meta['mc_points'] - meta.get('mc_resumed', 0)} new points, exact correlated-window "
           f"LIM {_n(meta.get('exact_s', 0.0))} s) on {meta['cpu_count']} CPUs")
    if meta.get("mc_resumed"):
        out += (f"; {meta['mc_resumed']} points resumed from `points.jsonl`, the Monte Carlo "
                f"of all {meta['mc_points']} points took {_n(meta['mc_elapsed_total_s'])} s "
                "when they were made")
    return out


def _claims_table(claims: dict, meta: dict, figures=None) -> str:
    lines = ["| figure | claim (paper) | kind | linkacq numbers | verdict |",
             "|---|---|---|---|---|"]
    for n, rows in claims["claims"].items():
        if figures and int(n) not in figures:
            continue
        for c in rows:
            nums = c.get("numbers", "").replace("|", "/")
            lines.append(f"| {n} | {c['paper']} | {c['kind']} | {nums} | {c['label']} |")
    return "\n".join(lines)


def _quoted_table(claims: dict, meta: dict) -> str:
    lines = ["| quantity | kind | paper | linkacq | verdict |", "|---|---|---|---|---|"]
    for q in claims["quoted"]:
        unit = f" {q['unit']}" if q.get("unit") else ""
        lines.append(f"| {q['quantity']} | {q['kind']} | {q['paper']:g}{unit} | "
                     f"{q['value']:.4g}{unit} | {q['verdict']} |")
    return "\n".join(lines)


def _resumed_note(meta: dict) -> str:
    if meta.get("mc_resumed") and meta["mc_resumed"] == meta["mc_points"]:
        return " (every point resumed from `points.jsonl`: no Monte Carlo in this run)"
    return ""


def _runtime_row(claims: dict, meta: dict) -> str:
    return ("| run | machine | wall time |\n|---|---|---|\n"
            f"| default, all figures{_resumed_note(meta)} ([`docs/full-run/`](full-run/README.md)): "
            f"{_run_line(meta)} | {meta['cpu_count']} CPUs ({meta['machine']}), "
            f"{meta['workers']} workers | {_time_line(meta)} |")


def _readme(claims: dict, meta: dict) -> str:
    c = claims["counts"]["claims"]
    return (f"A full-statistics run of every figure is in "
            f"[`docs/full-run/`](docs/full-run/README.md): {_run_line(meta)}; the Monte Carlo "
            f"of its points took {_n(meta['mc_elapsed_total_s'])} s (summed over the points, "
            f"{meta['cpu_count']} CPUs). Its verdicts: "
            f"reproduced {c['reproduced']['agrees']} agree / {c['reproduced']['differs']} differ; "
            f"statistical {c['statistical']['agrees']} agree / {c['statistical']['differs']} "
            f"differ / {c['statistical']['inconclusive']} inconclusive; "
            f"{c['consistency']['agrees']} consistency checks (not counted).")


def _readme_exact(claims: dict, meta: dict, root: str = "") -> str:
    """README's example of the exact correlated-window LIM, from the run's fig8.csv (M1,
    f_cut 50 mHz, T_int 1 s) with the equivalence test of the MC against it."""
    t = Table.from_csv(os.path.join(root or _ROOT, RUN_DIR, "fig8.csv"))
    mc, ex, an = t.get(S.lim(1)), t.get(S.exact_lim(1)), t.get(S.ANALYTIC_FCRIT)
    i = int(np.flatnonzero(np.isclose(mc["x"], 0.05))[0])
    j = int(np.flatnonzero(np.isclose(ex["x"], 0.05))[0])
    eq6 = interp_log(an["x"], an["y"], 0.05)
    v, _ = equivalence({k: a[i:i + 1] for k, a in mc.items()}, ex["y"][j:j + 1], MARGIN_EQUAL)
    return (f"(e.g. M1, f_cut 50 mHz, T_int 1 s, in the committed full run: exact "
            f"{fmt(ex['y'][j])}, Eq. 6 {fmt(eq6)}, MC {fmt(mc['y'][i])} with 95 % interval "
            f"[{fmt(mc['y_lo'][i])}, {fmt(mc['y_hi'][i])}]; the MC's equivalence to the exact "
            f"value within ±{MARGIN_EQUAL:.0%}: {v}).")


#: Recorded benchmark runs (scripts/bench_record.py), relative to the repository root.
BENCH_DIR = "benchmarks/results"


def _benchmarks(claims: dict, meta: dict, root: str = "") -> str:
    """README's benchmark table: each recorded run's command, machine, commit and output."""
    d = os.path.join(root or _ROOT, BENCH_DIR)
    names = sorted(f for f in os.listdir(d) if f.endswith(".json")) if os.path.isdir(d) else []
    lines = ["| script and arguments | run (commit, date, CPUs, load before → after) | "
             "what it printed |", "|---|---|---|"]
    for f in names:
        with open(os.path.join(d, f), encoding="utf-8") as fh:
            r = json.load(fh)
        cmd = " ".join([r["script"], *r["args"]]).replace("|", "/")
        run = (f"{r['commit']}, {r['date']}, {r['cpus']} CPUs, load {r['load_before']} → "
               f"{r['load_after']}, {r['wall_s']} s")
        printed = [line.strip().replace("|", "/") for line in r["output"] if line.strip()]
        if len(printed) > LONG_OUTPUT_LINES:
            printed = [printed[-1], f"(all {len(printed)} lines: {BENCH_DIR}/{f})"]
        out = "<br>".join(printed)
        lines.append(f"| `{cmd}` | {run} | {out} |")
    if not names:
        lines.append("| (none recorded: `python scripts/bench_record.py NAME -- ARGS`) | | |")
    return "\n".join(lines)


def _record(name: str, root: str = "") -> dict | None:
    path = os.path.join(root or _ROOT, BENCH_DIR, f"{name}.json")
    if not os.path.isfile(path):
        return None
    with open(path, encoding="utf-8") as fh:
        return json.load(fh)


def _deploy_timings(claims: dict, meta: dict, root: str = "") -> str:
    """docs/deploy.md's timings: the table `scripts/container-check` printed, as recorded."""
    r = _record("container-check", root)
    if r is None:
        return "(not recorded: `sudo python scripts/bench_record.py container-check`)"
    rows = []
    out = r["output"]
    start = next((i for i, line in enumerate(out) if line.startswith("container-check: OK")), None)
    for line in (out[start + 1:] if start is not None else []):
        m = re.match(r"^\s+(.+?)\s+([0-9.]+)s$", line)
        if m:
            rows.append(f"| {m.group(1)} | {m.group(2)} s |")
    size = next((line.split("image size ", 1)[1] for line in out if "image size " in line), None)
    head = (f"Recorded run: `{' '.join([r['script'], *r['args']])}` at {r['commit']}, "
            f"{r['date']}, {r['cpus']} CPUs, load {r['load_before']} → {r['load_after']}, "
            f"{r['wall_s']} s in all.")
    tail = [f"", f"Image size: {size}."] if size else []
    return "\n".join([head, "", "| step | time |", "|---|---|", *rows, *tail])


def _matrix(claims: dict, meta: dict, root: str = "") -> str:
    """docs/performance.md's matrix: what `benchmarks/bench_matrix.py` printed, as recorded."""
    r = _record("bench_matrix", root)
    if r is None:
        return "(not recorded: `python scripts/bench_record.py bench_matrix -- ARGS`)"
    head = (f"Recorded run: `{' '.join([r['script'], *r['args']])}` at {r['commit']}, "
            f"{r['date']}, {r['cpus']} CPUs, load {r['load_before']} → {r['load_after']}, "
            f"{r['wall_s']} s in all.")
    return "\n".join([head, "", "```", *r["output"], "```"])


#: name → function(claims.json, meta.json) → the block's markdown.
BLOCKS = {
    "full-run-summary": _summary,
    "full-run-claims": _claims_table,
    "full-run-fig10": lambda c, m: _claims_table(c, m, figures={10}),
    "full-run-quoted": _quoted_table,
    "full-run-runtime": _runtime_row,
    "readme-full-run": _readme,
    "readme-exact-lim": _readme_exact,
    "benchmarks": _benchmarks,
    "deploy-timings": _deploy_timings,
    "bench-matrix": _matrix,
}


def _load(root):
    run = os.path.join(root, RUN_DIR)
    with open(os.path.join(run, "claims.json"), encoding="utf-8") as fh:
        claims = json.load(fh)
    with open(os.path.join(run, "meta.json"), encoding="utf-8") as fh:
        meta = json.load(fh)
    return claims, meta


def render_blocks(text: str, claims: dict, meta: dict) -> str:
    """``text`` with every generated block rewritten; an unknown block name is an error."""
    def sub(m):
        name = m.group(2)
        if name not in BLOCKS:
            raise ValueError(f"generated block {name!r}: not one of {', '.join(BLOCKS)}")
        return m.group(1) + BLOCKS[name](claims, meta).rstrip("\n") + "\n" + m.group(4)

    return _BLOCK.sub(sub, text)


def _each(root):
    claims, meta = _load(root)
    for rel in DOC_FILES:
        path = os.path.join(root, rel)
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
        yield rel, path, text, render_blocks(text, claims, meta)


def stale(root) -> list[str]:
    """Files (relative to ``root``) whose generated blocks differ from the committed run."""
    return [rel for rel, _, old, new in _each(root) if old != new]


def update(root) -> list[str]:
    """Rewrite the generated blocks from the committed run; return the files changed."""
    changed = []
    for rel, path, old, new in _each(root):
        if old != new:
            with open(path, "w", encoding="utf-8") as fh:
                fh.write(new)
            changed.append(rel)
    return changed
