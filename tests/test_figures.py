"""Reproduction command: files, report contents, and verdicts that follow the data."""

from __future__ import annotations

import json
import math
import os
import pathlib
import re
import subprocess
import sys

import numpy as np
import pytest

from linkacq import analytic
from linkacq import figures as F
from linkacq.figures import claims_mc, errata, verdicts
from linkacq.figures import series as S

ROOT = pathlib.Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------------------------------------
# the whole --quick command, as CI runs it (one subprocess for the module)
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def quick_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("figs") / "out"
    env = dict(os.environ, PYTHONPATH=str(ROOT), MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, "-m", "linkacq", "figures", "--out", str(out), "--quick",
                        "--seed", "3"], capture_output=True, text=True, cwd=ROOT, env=env,
                       timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return out, r


@pytest.mark.timeout(900)
def test_quick_run_writes_every_file(quick_run):
    out, r = quick_run
    for n in F.FIGURES:
        assert (out / f"fig{n}.csv").stat().st_size > 0
        assert (out / f"fig{n}.png").stat().st_size > 1000, f"fig{n}.png missing or empty"
    assert (out / "report.md").exists() and (out / "meta.json").exists()
    assert "wrote" in r.stdout


@pytest.mark.timeout(900)
def test_quick_csvs_parse_as_tidy_tables(quick_run):
    out, _ = quick_run
    for n in F.FIGURES:
        header = (out / f"fig{n}.csv").read_text(encoding="utf-8").splitlines()[0]
        assert header.split(",") == F.COLUMNS
        t = F.Table.from_csv(out / f"fig{n}.csv")
        assert len(t) > 0 and t.series_names()


@pytest.mark.timeout(900)
def test_report_lists_every_figure_and_number(quick_run):
    out, _ = quick_run
    text = (out / "report.md").read_text(encoding="utf-8")
    tables = {n: F.Table.from_csv(out / f"fig{n}.csv") for n in F.FIGURES}
    for n in F.FIGURES:
        assert f"## Figure {n} " in text
        assert f"](fig{n}.png)" in text
    for q in F.quoted_numbers(tables):
        assert q.quantity in text
    # the quantities the brief names are all there
    for key in ("rd2", "trev-m1", "trev-m2", "fcrit-m1", "fcrit-m2", "rxx-m2", "rxx-m2x4",
                "gamma-min", "tol-rd", "tol-urad", "vr", "vr-cm", "acf60", "tpass", "fmin-a",
                "fmin-b", "fny-1", "fny-2"):
        assert key in {q.key for q in F.quoted_numbers(tables)}
    assert "runtime" in text and "Quick mode" in text


@pytest.mark.timeout(900)
def test_report_verdicts_are_those_of_the_csv_data(quick_run):
    out, _ = quick_run
    summary = json.loads((out / "claims.json").read_text(encoding="utf-8"))
    for n in F.FIGURES:
        t = F.Table.from_csv(out / f"fig{n}.csv")
        again = [dict(key=c.key, kind=c.kind, verdict=c.verdict, label=c.label)
                 for c in F.evaluate_claims(n, t)]
        assert again == [{k: c[k] for k in ("key", "kind", "verdict", "label")}
                         for c in summary["claims"][str(n)]]
        assert all(c["verdict"] in ("agrees", "differs", "inconclusive") for c in again)
        assert all(c["label"] == c["verdict"] or c["label"].startswith(c["verdict"] + ": ")
                   or c["label"].startswith(c["verdict"] + " (") for c in again)


@pytest.mark.timeout(900)
def test_quick_fig8_has_the_exact_correlated_lim(quick_run):
    out, _ = quick_run
    t = F.Table.from_csv(out / "fig8.csv")
    two = t.get(S.exact_lim(2))
    assert two["x"].size >= 5 and np.all(np.isfinite(two["y"])) and two["x"].max() <= 0.25
    one = t.get(S.exact_lim(1))
    # an independent check of the 50 mHz value (4 windows): the committed full run's Monte Carlo
    # of the same LIM point (60,000 trials, the engine, not the quadrature) brackets it
    full = F.Table.from_csv(ROOT / "docs" / "full-run" / "fig8.csv").get(S.lim(1))
    i = int(np.flatnonzero(np.isclose(full["x"], 0.05))[0])
    assert one["x"].size >= 1 and np.isclose(one["x"][0], 0.05)
    assert full["y_lo"][i] <= one["y"][0] <= full["y_hi"][i], (one["y"][0], full["y_lo"][i],
                                                               full["y_hi"][i])
    text = (out / "report.md").read_text(encoding="utf-8")
    assert "exact/Eq. 6" in text


@pytest.mark.timeout(900)
def test_quoted_errata_verdicts(quick_run):
    out, _ = quick_run
    tables = {n: F.Table.from_csv(out / f"fig{n}.csv") for n in F.FIGURES}
    q = {x.key: x for x in F.quoted_numbers(tables)}
    assert q["rd2"].verdict == "agrees"
    assert q["trev-m1"].verdict == "agrees" and q["trev-m2"].verdict == "agrees"
    assert q["tol-rd"].verdict.startswith("differs") and q["tol-rd"].erratum == 5
    assert q["vr"].verdict == "differs: explained by erratum 3"  # 2 × 0.121 = 0.242 ≈ 0.24
    # erratum 7 says the printed 60 % is not reproducible: it explains nothing
    assert q["acf60"].verdict == "differs (erratum 7 does not account for it)"
    assert not any(x.verdict == "differs: unexplained" for x in q.values())


# ---------------------------------------------------------------------------------------------
# claims flip when the data they read change (no Monte Carlo needed)
# ---------------------------------------------------------------------------------------------
CFG = F.Config(quick=True, seed=1)


def _build(n):
    return F.build_figure(n, CFG, F.MCRunner(CFG))


def _verdict(n, table, key):
    return {c.key: c.verdict for c in F.evaluate_claims(n, table)}[key]


def test_fig1_rd2_follows_the_data():
    t = _build(1)
    assert _verdict(1, t, "rd2") == "agrees"
    assert _verdict(1, t.scale(S.RD_N, 0.9, "b"), "rd2") == "differs"


def test_fig2_tolerable_jitter_is_read_off_the_curve():
    t = _build(2)
    assert _verdict(2, t, "tolerable") == "differs"  # 0.327 R_d, erratum 5
    shifted = t.scale(S.DRIFT_OUT, 0.31 / 0.327, columns=("x",))
    assert _verdict(2, shifted, "tolerable") == "agrees"
    assert _verdict(2, t, "drift") == "agrees"
    swapped = t.scale(S.DRIFT_OUT, 1e-3)
    assert _verdict(2, swapped, "drift") == "differs"


def test_fig3_overlap_follows_the_lines():
    t = _build(3)
    assert _verdict(3, t, "overlap") == "agrees"
    wide = t.scale(S.DETECTION_RADIUS, 1.6, panel="drift +3R_d/4", columns=("x",))
    assert _verdict(3, wide, "overlap") == "differs"


def test_fig5_and_fig6_claims_follow_the_data():
    t5 = _build(5)
    assert _verdict(5, t5, "windows") == "agrees"
    assert _verdict(5, t5.scale(S.window_energy(S.LOW_JITTER), 3.0, "a-energy"),
                    "windows") == "differs"
    assert _verdict(5, t5, "fcrit") == "agrees"
    t6 = _build(6)
    assert _verdict(6, t6, "lorentz-60") == "differs"  # erratum 7
    assert _verdict(6, t6.scale(S.acf_theory(S.LORENTZ), 0.6 / 0.2846, "c"),
                    "lorentz-60") == "agrees"
    assert _verdict(6, t6, "psd") == "agrees"
    assert _verdict(6, t6.scale(S.PSD_WELCH, 2.0, "d"), "psd") == "differs"


def _mc_table(series: dict, marks=True):
    """A synthetic f_cut table: {name: [(x, p, trials)]} plus the marks the claims read."""
    t = F.Table()
    for name, pts in series.items():
        for x, p, n in pts:
            lo, hi = verdicts.wilson(round(p * n), n)
            t.add(name, x, p, y_lo=lo, y_hi=hi, trials=n, failures=round(p * n))
    if marks:
        t.add(S.F_CRIT, [0.125, 0.125], [0, 1], panel="mark")
    return t


def test_fig9_dof_claims_follow_the_counts():
    n = 100_000
    f = [0.05, 0.125, 0.25, 0.5, 1.0]
    one = [(x, p, n) for x, p in zip(f, [0.02, 0.05, 0.02, 0.01, 0.005])]
    two_above = [(x, p * (1.0 if x <= 0.125 else 1.5), n) for x, p, _ in one]
    t = _mc_table({S.nlpm(1, 1): one, S.nlpm(2, 1): two_above,
                   S.nlpm(1, 2): one, S.nlpm(2, 2): two_above})
    assert _verdict(9, t, "above-1") == "agrees"
    assert _verdict(9, t, "equal-1") == "agrees"
    t2 = t.scale(S.nlpm(2, 1), 0.5)
    assert _verdict(9, t2, "above-1") == "differs"
    assert _verdict(9, t2, "equal-1") == "differs"
    few = _mc_table({S.nlpm(1, 1): [(x, p, 200) for x, p, _ in one],
                     S.nlpm(2, 1): [(x, p, 200) for x, p, _ in two_above],
                     S.nlpm(1, 2): one, S.nlpm(2, 2): two_above})
    assert _verdict(9, few, "above-1") == "inconclusive"  # overlapping intervals


def test_fig8_peak_claim_follows_the_counts():
    n = 100_000
    f = [0.05, 0.125, 0.25, 0.5, 1.0]
    peak = [(x, p, n) for x, p in zip(f, [0.015, 0.05, 0.02, 0.004, 0.002])]
    t = _mc_table({S.lim(1): peak})
    c = claims_mc.peak_claim(8, t, S.lim(1), 0.125)
    assert c.verdict == "agrees" and c.numbers["f_cut of the maximum [Hz]"] == 0.125
    late = _mc_table({S.lim(1): [(x, p, n) for x, p in zip(f, [0.015, 0.02, 0.02, 0.06, 0.002])]})
    assert claims_mc.peak_claim(8, late, S.lim(1), 0.125).verdict == "differs"


def test_fig11_fixed_ecrit_claim_follows_the_counts():
    n = 100_000
    t = F.Table()
    for mode, (p1, p2) in (("fixed_ecrit", (0.02, 0.01)), ("fixed_rd", (0.01, 0.02))):
        for x in (0.05, 0.25, 0.5):
            for name, p in ((S.nlpm_at(1), p1), (S.nlpm_at(2), p2)):
                lo, hi = verdicts.wilson(p * n, n)
                t.add(name, x, p, panel=mode, y_lo=lo, y_hi=hi, trials=n, failures=p * n)
    t.add(S.RD_FIXED_ECRIT, [0.0], [123.2], panel="radius")
    assert _verdict(11, t, "fixed_ecrit") == "agrees"
    assert _verdict(11, t, "fixed_rd") == "agrees"
    assert _verdict(11, t.scale(S.nlpm_at(1), 0.25, "fixed_ecrit"), "fixed_ecrit") == "differs"


# ---------------------------------------------------------------------------------------------
# pieces
# ---------------------------------------------------------------------------------------------
def test_correlated_chain_reduces_to_eq6_and_falls_with_rho():
    s, rd, d = 22.4, 25.0, 48.0
    p0 = F.correlated_chain_p_fail(s, rd, d, 0.0)
    ref = float(analytic.p_fail(s, rd, d, n_tracks=8))
    assert abs(p0 / ref - 1) < 2e-3
    ps = F.correlated_chain_p_fail(s, rd, d, [0.0, 0.4, 0.8, 0.95])
    assert np.all(np.diff(ps) < 0)
    assert ps[-1] > 0.0  # erratum 8: full correlation does not give zero


def test_quoted_verdict_rules():
    q = F.Quoted("k", "q", 0.31, "R_d", 0.327, "s")
    assert q.verdict == "differs: unexplained"
    assert F.Quoted("k", "q", 102.0, "s", 101.7, "s", digits=0).verdict == "agrees"
    assert F.Quoted("k", "q", 0.8, "Hz", 0.81, "s", digits=1).verdict == "agrees"
    assert F.Quoted("k", "q", 0.8, "Hz", math.nan, "s").verdict == "inconclusive"


def test_table_csv_round_trip(tmp_path):
    t = F.Table().add("a b", [1.0, 2.0], [3.0, math.nan], panel="p", trials=5)
    t.to_csv(tmp_path / "x.csv")
    u = F.Table.from_csv(tmp_path / "x.csv")
    assert u.series_names() == ["a b"] and u.panels() == ["p"]
    d = u.get("a b")
    assert d["y"][0] == 3.0 and math.isnan(d["y"][1]) and d["trials"][0] == 5


def _low_f_table(lim_over_eq6, exact_over_eq6, n=200_000):
    """Synthetic Fig. 8 data at f_cut = 50 mHz: Eq. 6, the exact LIM and LIM MC points."""
    t = F.Table()
    f = np.array([0.01, 0.05, 0.1])
    an = 0.015 * (f / 0.05)
    t.add(S.ANALYTIC_FCRIT, f, an)
    for ti in (1, 2):
        p = 0.015 * lim_over_eq6
        lo, hi = verdicts.wilson(round(p * n), n)
        t.add(S.lim(ti), 0.05, p, y_lo=lo, y_hi=hi, trials=n, failures=round(p * n))
        t.add(S.exact_lim(ti), 0.05, 0.015 * exact_over_eq6)
    t.add(S.F_CRIT, [0.125, 0.125], [0, 1], panel="mark")
    return t


def _claim(n, t, key):
    return {c.key: c for c in F.evaluate_claims(n, t)}[key]


def test_fig8_low_f_claim_is_judged_with_the_exact_correlated_lim():
    # MC = exact = 0.8 × Eq. 6: the paper's 'close' differs, explained by decorrelation
    c = _claim(8, _low_f_table(0.8, 0.8), "low-f")
    assert c.verdict == "differs" and c.explanation == F.DECORRELATION
    assert c.label == f"differs: explained ({F.DECORRELATION})"
    assert _claim(8, _low_f_table(0.8, 0.8), "lim-exact").verdict == "agrees"
    # exact = Eq. 6 and MC agrees: the paper's claim holds
    assert _claim(8, _low_f_table(1.0, 1.0), "low-f").verdict == "agrees"
    # MC off the exact value (and off Eq. 6): linkacq's check fails, nothing is explained
    c = _claim(8, _low_f_table(0.5, 0.8), "low-f")
    assert c.verdict == "differs" and not c.explanation
    assert c.label == "differs (MC vs exact LIM differs: the decorrelation is not established)"
    assert _claim(8, _low_f_table(0.5, 0.8), "lim-exact").verdict == "differs"
    # without exact values the MC is compared with Eq. 6 alone (old behaviour)
    t = _low_f_table(0.5, 0.8)
    t.cols["y"] = [math.nan if s.startswith(S.EXACT_LIM) else y
                   for s, y in zip(t.cols["series"], t.cols["y"])]
    c = _claim(8, t, "low-f")
    assert c.verdict == "differs" and not c.explanation
    assert _claim(8, t, "lim-exact").verdict == "inconclusive"


def test_fig7_lim_claim_uses_the_exact_value_where_computed():
    n = 200_000
    t = F.Table()
    s = np.linspace(5.0, 110.0, 106)
    t.add(S.EQ6, s, 1e-3 * s, panel="D_t = 1.5 R_d")
    for x, ratio in ((45.0, 0.85), (80.0, 0.95)):
        p = 1e-3 * x * ratio
        lo, hi = verdicts.wilson(round(p * n), n)
        t.add(S.LIM_BLWGN, x, p, panel="D_t = 1.5 R_d", y_lo=lo, y_hi=hi, trials=n,
              failures=round(p * n))
    t.add(S.EXACT_LIM, 45.0, 1e-3 * 45 * 0.85, panel="D_t = 1.5 R_d")
    c = _claim(7, t, "lim-analytic")
    assert c.label.startswith("differs: explained")
    assert _claim(7, t, "lim-exact").verdict == "agrees"
    moved = t.scale(S.EXACT_LIM, 1 / 0.85, panel="D_t = 1.5 R_d")
    assert _claim(7, moved, "lim-exact").verdict == "differs"
    assert not _claim(7, moved, "lim-analytic").explanation


def test_executor_spec_errors_are_one_line(tmp_path):
    for args, msg in ((["--executor", "bogus"], r"--executor bogus: executor spec"),
                      (["--dask", "serial"], r"--dask serial: give tcp://host:port"),
                      (["--dask", "local", "--executor", "process"], r"give one of them")):
        r = subprocess.run([sys.executable, "-m", "linkacq", "figures", "--out", str(tmp_path),
                            "--quick", *args], capture_output=True, text=True, cwd=ROOT,
                           timeout=120)
        assert r.returncode == 2, r.stderr
        assert re.search(msg, r.stderr), r.stderr


@pytest.mark.timeout(300)
def test_fig11_on_a_dask_local_cluster_gives_the_serial_counts():
    pytest.importorskip("distributed")
    from linkacq.distributed import make_executor

    def build(executor):
        cfg = F.Config(quick=True, seed=4, trials=64, executor=executor, workers=1)
        mc = F.MCRunner(cfg)
        try:
            return F.build_figure(11, cfg, mc), mc.errors
        finally:
            mc.close()

    serial, err = build("serial")
    assert not err
    with make_executor("local", workers=1) as ex:
        dask, err = build(ex)
    assert not err
    for c in ("panel", "series", "x", "trials", "failures"):
        assert dask.cols[c] == serial.cols[c], c
    assert sum(serial.cols["trials"]) > 0


@pytest.mark.timeout(300)
def test_resumed_run_reuses_recorded_points_and_gives_the_same_numbers(tmp_path):
    cfg = F.Config(quick=True, seed=5, trials=200, executor="serial")
    first = F.run_all(tmp_path, cfg, [11])
    csv1 = (tmp_path / "fig11.csv").read_text()
    lines = (tmp_path / F.POINTS_FILE).read_text().splitlines()
    assert first["mc_resumed"] == 0 and len(lines) == first["mc_points"] > 0
    # an interruption may leave a cut last line: that point alone is recomputed
    (tmp_path / F.POINTS_FILE).write_text("\n".join(lines[:-1] + [lines[-1][:25]]) + "\n")
    again = F.run_all(tmp_path, cfg, [11])
    assert (tmp_path / "fig11.csv").read_text() == csv1
    assert again["mc_resumed"] == first["mc_points"] - 1
    assert again["mc_elapsed_total_s"] >= again["mc_elapsed_s"]
    # another seed is another run: nothing reused; --no-resume recomputes everything
    assert F.run_all(tmp_path, F.Config(quick=True, seed=6, trials=200, executor="serial"),
                     [11])["mc_resumed"] == 0
    fresh = F.run_all(tmp_path, cfg, [11], resume=False)
    assert fresh["mc_resumed"] == 0 and (tmp_path / "fig11.csv").read_text() == csv1


def test_fig10_minimum_claim_follows_the_counts():
    """A minimum at f_min that rises beyond agrees; one clearly below the f_min point elsewhere
    differs; a flat minimum whose argmin lies off f_min, tied with the f_min point, is
    inconclusive (the tied points are reported)."""
    n = 60_000
    f = [0.25, 0.4, 0.6, 0.8, 1.0, 1.4, 2.0]
    at = _mc_table({S.nlpm(1, 1): [(x, p, n) for x, p in
                                      zip(f, [0.007, 0.0008, 0.002, 0.003, 0.004, 0.006, 0.015])]})
    assert claims_mc.min_claim(at, S.nlpm(1, 1), "", 0.405).verdict == "agrees"
    away = _mc_table({S.nlpm(1, 1): [(x, p, n) for x, p in
                                        zip(f, [0.007, 0.004, 0.002, 0.0008, 0.002, 0.006, 0.015])]})
    assert claims_mc.min_claim(away, S.nlpm(1, 1), "", 0.405).verdict == "differs"
    flat = _mc_table({S.nlpm(1, 1): [(x, p, n) for x, p in
                                        zip(f, [0.007, 0.00095, 0.0009, 0.0008, 0.001, 0.0025, 0.015])]})
    c = claims_mc.min_claim(flat, S.nlpm(1, 1), "", 0.405)
    assert c.verdict == "inconclusive"
    assert c.numbers["f_cut tied with the minimum (95 % intervals overlap) [Hz]"] == [0.4, 0.6, 0.8, 1.0]
    never = _mc_table({S.nlpm(1, 1): [(x, p, n) for x, p in
                                         zip(f, [0.007, 0.003, 0.002, 0.0015, 0.001, 0.0008, 0.0005])]})
    assert claims_mc.min_claim(never, S.nlpm(1, 1), "", 0.405).verdict == "differs"


# ---------------------------------------------------------------------------------------------
# errata as computed checks (issue 13 part 1)
# ---------------------------------------------------------------------------------------------
def test_erratum3_reading_is_twice_the_value():
    # v_r = R_d γ/(8π R0) with R_d/4 per revolution; the printed 0.24 is the R_d/2 drift
    vr = 135.0 * 67.5 / (8 * math.pi * 3000.0)  # 0.1209 µrad/s, computed here from Sec. 3.3
    q = F.Quoted("vr", "v_r", 0.24, "µrad/s", vr, "s", reading=errata.erratum3(vr, "µrad/s"))
    assert q.verdict == "differs: explained by erratum 3"
    off = 0.2  # a value whose double (0.4) is not the printed 0.24
    q = F.Quoted("vr", "v_r", 0.24, "µrad/s", off, "s", reading=errata.erratum3(off, "µrad/s"))
    assert q.verdict == "differs (erratum 3 does not account for it)"


def _rising_curve(x_cross, level=0.0027, slope=8.0):
    """A synthetic P(σ) = level · exp(slope (σ/x_cross − 1)): it crosses ``level`` at x_cross."""
    x = np.linspace(0.05, 1.5, 600) * x_cross
    return x, level * np.exp(slope * (x / x_cross - 1.0))


def test_erratum5_reading_does_not_explain_a_far_value():
    # the case: paper 0.31 against linkacq 0.95 with erratum 5 attached
    x, y = _rising_curve(0.95)
    r = errata.erratum5(x, y, 0.0027)
    assert r.lo < 0.95 < r.hi and r.lo > 0.9  # ±0.1 decade around the crossing
    q = F.Quoted("tol-rd", "σ_tol", 0.31, "R_d", 0.95, "s", reading=r)
    assert q.verdict == "differs (erratum 5 does not account for it)"
    assert "explained" not in q.verdict
    # the same reading on a curve that crosses at 0.32: ±0.1 decade covers 0.31
    x, y = _rising_curve(0.32)
    q = F.Quoted("tol-rd", "σ_tol", 0.31, "R_d", 0.32, "s", reading=errata.erratum5(x, y, 0.0027))
    assert q.verdict == "differs: explained by erratum 5"


def test_erratum7_explains_nothing():
    r = errata.erratum7(28.46)
    assert not errata.explains(r, 60.0, 1.2) and "matches" in r.text
    assert "does not match" in errata.erratum7(45.0).text
    q = F.Quoted("acf60", "ρ", 60.0, "%", 28.46, "s", reading=r, digits=0)
    assert q.verdict == "differs (erratum 7 does not account for it)"


def test_fig2_tolerable_claim_applies_the_erratum5_reading():
    t = _build(2)
    far = t.scale(S.DRIFT_OUT, 3.0, columns=("x",))  # crossing at ~0.98 R_d
    c = _claim(2, far, "tolerable")
    assert c.verdict == "differs" and not c.explanation
    assert c.label == "differs (erratum 5 does not account for it)"


def test_fig4_erratum8_explains_only_if_the_mc_follows_the_exact_chain():
    n = 200_000
    g = np.array([1e3, 1e4, 1e5])
    t = F.Table()
    t.add(S.P_UC, g, 0.2)
    t.add(S.HEURISTIC, g, [0.2, 0.1, 0.02])
    t.add(S.AR1_CHAIN, g, [0.2, 0.15, 0.1])
    for name in (S.MC_HSM_1DOF, S.MC_HSM_2DOF):
        for x, p in zip(g, [0.2, 0.15, 0.1]):  # the MC follows the exact chain
            k = round(p * n)
            lo, hi = verdicts.wilson(k, n)
            t.add(name, x, p, y_lo=lo, y_hi=hi, trials=n, failures=k)
    c = _claim(4, t, "heuristic")
    assert c.verdict == "differs" and c.label.startswith("differs: explained (erratum 8")
    off = t.scale(S.MC_HSM_1DOF, 0.5)  # the MC follows neither
    c = _claim(4, off, "heuristic")
    assert c.verdict == "differs" and c.label == "differs (erratum 8 does not account for it)"


# ---------------------------------------------------------------------------------------------
# claim kinds and equivalence tests (issue 13 part 2)
# ---------------------------------------------------------------------------------------------
def _mc_points(ps, n):
    d = {"x": np.arange(len(ps), dtype=float), "y": np.asarray(ps, float),
         "trials": np.full(len(ps), float(n))}
    lo, hi = zip(*(verdicts.wilson(round(p * n), n) for p in ps))
    d["y_lo"], d["y_hi"] = np.array(lo), np.array(hi)
    return d


def test_equivalence_needs_the_whole_interval_inside_the_margin():
    ref = np.array([0.02, 0.02])
    # on the reference with many trials: both intervals inside ±10 %
    assert verdicts.equivalence(_mc_points([0.02, 0.02], 10**6), ref, 0.1)[0] == "agrees"
    # on the reference but few trials: the interval is wider than the margin
    assert verdicts.equivalence(_mc_points([0.02, 0.02], 2000), ref, 0.1)[0] == "inconclusive"
    # 5 % off with an interval reaching past the margin: not an agreement
    assert verdicts.equivalence(_mc_points([0.021, 0.02], 30_000), ref, 0.1)[0] == "inconclusive"
    # far off: differs
    assert verdicts.equivalence(_mc_points([0.03, 0.02], 10**6), ref, 0.1)[0] == "differs"


def test_ratio_equivalence():
    a = (0.02, 0, 0, 10**6)
    assert verdicts.ratio_equivalence(a, (0.0201, 0, 0, 10**6), 0.1)[0] == "agrees"
    assert verdicts.ratio_equivalence((0.02, 0, 0, 2000), (0.02, 0, 0, 2000), 0.1)[0] == \
        "inconclusive"
    assert verdicts.ratio_equivalence(a, (0.03, 0, 0, 10**6), 0.1)[0] == "differs"


def test_fig9_equal_claim_is_an_equivalence_not_an_overlap():
    n = 4000  # intervals overlap, but are far wider than ±10 %
    f = [0.05, 0.125]
    t = _mc_table({S.nlpm(1, 1): [(x, 0.02, n) for x in f], S.nlpm(2, 1): [(x, 0.02, n) for x in f],
                   S.nlpm(1, 2): [(x, 0.02, n) for x in f], S.nlpm(2, 2): [(x, 0.02, n) for x in f]})
    assert _verdict(9, t, "equal-1") == "inconclusive"


def test_claims_by_construction_are_consistency_and_not_counted():
    kinds = {c.key: c.kind for n in (3, 5) for c in F.evaluate_claims(n, _build(n))}
    assert kinds == {"overlap": "consistency", "windows": "consistency", "fcrit": "consistency"}
    rows = [dict(kind="consistency", verdict="agrees", explanation=""),
            dict(kind="reproduced", verdict="differs", explanation=""),
            dict(kind="statistical", verdict="agrees", explanation="")]
    n = F.counts(rows, [])
    assert n["claims"]["reproduced"]["agrees"] == 0 and n["claims"]["statistical"]["agrees"] == 1
    assert n["claims"]["consistency"]["agrees"] == 1
    text = " ".join(F.headline(n))
    assert "Reproduced (an independent computation against the paper): 0 agree, 1 differ" in text
    assert "1 of 1 hold" in text


# ---------------------------------------------------------------------------------------------
# failures and trial counts (issue 13 part 5)
# ---------------------------------------------------------------------------------------------
def test_failures_name_points_render_and_claims():
    meta = {"mc_errors": ["nlpm {...}: ValueError: boom"], "render": "failed (exit 1): x"}
    claims = {4: [F.Claim(4, "error", "claim evaluation", "inconclusive", {}, "KeyError: 'x'")]}
    out = F.failures(meta, claims)
    assert out == ["Monte Carlo: nlpm {...}: ValueError: boom", "rendering failed (exit 1): x",
                   "claims of figure 4: KeyError: 'x'"]
    assert F.failures({"mc_errors": [], "render": "skipped (--no-render)"}) == []


def test_cli_exits_nonzero_when_points_or_render_fail(tmp_path, monkeypatch, capsys):
    from linkacq import cli
    from linkacq.mc import engine
    from linkacq.commands import figures as cmd

    def broken(*a, **k):
        raise RuntimeError("engine broke")

    monkeypatch.setattr(engine, "run", broken)
    rc = cli.main(["figures", "--out", str(tmp_path / "a"), "--figures", "11", "--quick",
                   "--executor", "serial", "--no-render"])
    err = capsys.readouterr().err
    assert rc == 1 and "failure(s)" in err and "engine broke" in err
    monkeypatch.undo()
    monkeypatch.setattr(cmd, "_render", lambda out: "failed (exit 1): no PNG")
    rc = cli.main(["figures", "--out", str(tmp_path / "b"), "--figures", "3"])
    err = capsys.readouterr().err
    assert rc == 1 and "rendering failed (exit 1): no PNG" in err
    assert cli.main(["figures", "--out", str(tmp_path / "c"), "--figures", "3",
                     "--no-render"]) == 0


def test_trials_are_counted_as_drawn_and_inside(tmp_path):
    from linkacq.scenario import preset

    cfg = F.Config(trials=300, executor="serial")
    mc = F.MCRunner(cfg, F.PointStore(str(tmp_path / F.POINTS_FILE)))
    sc = preset("M2").replace(model="hsm", dof=1)
    r = mc.run(sc)
    assert mc.drawn_trials == 300 and r["drawn"] == 300
    assert mc.total_trials == r["trials"] <= 300
    again = F.MCRunner(cfg, F.PointStore(str(tmp_path / F.POINTS_FILE)))
    again.run(sc)  # resumed from the store
    assert again.resumed == 1 and again.drawn_trials == 300 and again.total_trials == r["trials"]


def test_exact_lim_values_are_keyed_by_the_algorithm_version(monkeypatch, tmp_path):
    from linkacq import correlated
    from linkacq.figures import runner
    from linkacq.scenario import preset

    sc = preset("sec5.3").replace(model="lim", f_cut=0.05, integration_time=2.0)
    calls = []
    monkeypatch.setattr(correlated, "lim_p_fail", lambda *a, **k: calls.append(1) or 0.5)
    mc = F.MCRunner(F.Config(), F.PointStore(str(tmp_path / F.POINTS_FILE)))
    assert runner.exact_lim(sc, mc) == 0.5 and runner.exact_lim(sc, mc) == 0.5
    assert len(calls) == 1  # stored, then reused
    # another algorithm version: the stored value is not reused
    monkeypatch.setattr(correlated, "EXACT_LIM_VERSION", 99, raising=False)
    monkeypatch.setattr(correlated, "lim_p_fail", lambda *a, **k: calls.append(1) or 0.25)
    assert runner.exact_lim(sc, mc) == 0.25 and len(calls) == 2
