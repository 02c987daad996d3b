"""Claims of Figs. 7–11 (Monte Carlo against the analytic model, the exact correlated-window LIM
and each other): statistical, decided by equivalence tests and separated 95 % intervals."""

from __future__ import annotations

import math

import numpy as np

from . import series as S
from .defs import RD
from .table import Table
from .verdicts import (DECORRELATION, MARGIN_EQUAL, MARGIN_FAIR, Claim, combine, equivalence,
                       lower, mc_valid, point, pool, ratio_equivalence)

__all__ = ["CLAIMS_MC", "eq6_and_exact", "exact_at", "exact_claim", "min_claim", "peak_claim"]


def Stat(*args, **kw) -> Claim:  # noqa: N802 - a Claim of kind "statistical"
    return Claim(*args, kind="statistical", **kw)


def _claims7(t: Table) -> list[Claim]:
    out = []
    lim_v, lim_n = [], {}
    nl_cmp = []
    lim_e, lim_u = [], []
    for panel in t.panels():
        a = t.get(S.EQ6, panel)
        d = t.get(S.LIM_BLWGN, panel)
        ref = np.exp(np.interp(d["x"], a["x"], np.log(np.maximum(a["y"], 1e-300))))
        v, why, note, nums = eq6_and_exact(d, ref, exact_at(t, S.EXACT_LIM, d["x"], panel))
        lim_v.append(v)
        lim_e.append(why)
        lim_u.append(note)
        for k, x in nums.items():
            lim_n[f"{k} [{panel}]"] = x
        nl = t.get(S.NLPM_BLWGN, panel)
        nl_cmp.append((panel, lower(pool(nl), pool(d)), pool(nl)[0], pool(d)[0]))
    v7 = combine(lim_v)
    why = DECORRELATION if v7 == "differs" and all(
        e for v, e in zip(lim_v, lim_e) if v == "differs") else ""
    out.append(Stat(7, "lim-analytic", "LIM results agree very well with the analytic model",
                     v7, lim_n, f"where the MC is equivalent (±{MARGIN_EQUAL:.0%}) to the exact "
                     "correlated-window LIM, the exact value decides (Eq. 6 within "
                     f"{MARGIN_EQUAL:.0%}); elsewhere every MC point's 95 % interval must lie "
                     f"within ±{MARGIN_EQUAL:.0%} of Eq. 6", why,
                     unexplained="; ".join(dict.fromkeys(u for u in lim_u if u))))
    out.append(exact_claim(7, t, [(S.LIM_BLWGN, S.EXACT_LIM, p) for p in t.panels()
                                   if t.has(S.EXACT_LIM, p)]))
    out.append(Stat(7, "nlpm-lim", "NLPM slightly below LIM (pooled over the RMS points)",
                     combine([c[1] for c in nl_cmp]),
                     {f"NLPM/LIM [{c[0]}]": c[2] / c[3] if c[3] else math.nan for c in nl_cmp}))
    panel = "D_t = 1.5 R_d"
    g = t.get(S.NLPM_LORENTZ, panel)
    a = t.get(S.EQ6, panel)
    ref = np.exp(np.interp(g["x"], a["x"], np.log(np.maximum(a["y"], 1e-300))))
    ok = mc_valid(g)
    pooled = pool(g, ok)
    p_ref = float(np.sum(ref[ok] * g["trials"][ok]) / max(g["trials"][ok].sum(), 1))
    v = "inconclusive" if not ok.any() else ("agrees" if pooled[2] < p_ref else
                                             ("differs" if pooled[1] > p_ref else "inconclusive"))
    out.append(Stat(7, "lorentz-below", "1/f² noise (NLPM) is significantly below the analytic "
                     "prediction", v, {"NLPM 1/f² / analytic": [float(x) for x in g["y"] / ref]}))
    return out


def eq6_and_exact(mc: dict, eq6: np.ndarray, exact: np.ndarray | None,
                  margin=MARGIN_EQUAL) -> tuple[str, str, str, dict]:
    """The paper's "LIM ≈ Eq. 6" judged with the exact correlated-window LIM beside it.

    ``exact`` (nan where not computed) is :func:`linkacq.correlated.lim_p_fail` at the MC
    points.  Where the MC is equivalent to it (:func:`equivalence`, ``margin``) the exact value
    stands for the LIM: the claim agrees if it is within ``margin`` of Eq. 6 at every point, and
    otherwise differs, explained by the window decorrelation that Eq. 6 (one jitter value per
    passage) leaves out.  Without an exact value, or where the MC is not equivalent to it, the
    MC is tested against Eq. 6 directly and a difference stays unexplained.
    Returns (verdict, explanation, unexplained note, numbers).
    """
    v6, _ = equivalence(mc, eq6, margin)
    nums = {"MC/Eq. 6": [float(x) for x in mc["y"] / eq6]}
    have = np.isfinite(exact) if exact is not None else np.zeros(mc["x"].size, bool)
    if not have.any():
        return v6, "", "", nums
    sub = {k: a[have] for k, a in mc.items()}
    vx, _ = equivalence(sub, exact[have], margin)
    ratio = exact[have] / eq6[have]
    nums.update({"exact/Eq. 6": [float(x) for x in ratio],
                 "MC/exact": [float(x) for x in sub["y"] / exact[have]], "MC vs exact": vx})
    if vx == "agrees":
        if np.all(np.abs(ratio - 1.0) <= margin):
            return "agrees", "", "", nums
        return "differs", DECORRELATION, "", nums
    return v6, "", f"MC vs exact LIM {vx}: the decorrelation is not established", nums


def exact_at(t: Table, name, x, panel=None) -> np.ndarray:
    """Exact-LIM values of series ``name`` at the points x (nan where not computed there)."""
    e = t.get(name, panel)
    out = np.full(np.shape(x), np.nan)
    for i, xi in enumerate(np.atleast_1d(x)):
        j = np.flatnonzero(np.isclose(e["x"], xi, rtol=1e-6, atol=0))
        if j.size:
            out[i] = e["y"][j[0]]
    return out


def exact_claim(fig, t: Table, pairs, margin=MARGIN_EQUAL) -> Claim:
    """linkacq's own check: LIM MC = exact correlated-window LIM wherever both exist."""
    vs, nums = [], {}
    for mc_name, ex_name, panel in pairs:
        d = t.get(mc_name, panel)
        ex = exact_at(t, ex_name, d["x"], panel)
        m = np.isfinite(ex) & mc_valid(d)
        if not m.any():
            continue
        v, _ = equivalence({k: a[m] for k, a in d.items()}, ex[m], margin)
        vs.append(v)
        key = mc_name + (f" [{panel}]" if panel else "")
        nums[f"{key} MC/exact"] = [float(a) for a in d["y"][m] / ex[m]]
    return Stat(fig, "lim-exact", "(linkacq) LIM MC equals the exact LIM with correlated "
                 "windows (linkacq.correlated)", combine(vs) if vs else "inconclusive", nums,
                 f"every MC point's 95 % interval within ±{margin:.0%} of the exact value")


def peak_claim(fig, t, name, f_crit, panel=None):
    d = t.get(name, panel)
    ok = mc_valid(d)
    if ok.sum() < 3:
        return Stat(fig, f"peak-{name}", f"{name} peaks at f_cut ≈ f_crit", "inconclusive",
                     {"points": int(ok.sum())})
    idx = np.flatnonzero(ok)
    i = idx[np.argmax(d["y"][idx])]
    near = f_crit / 1.6 <= d["x"][i] <= f_crit * 1.6
    sep = [lower(point(d, j), point(d, i)) for j in (idx[0], idx[-1]) if j != i]
    if near:
        v = "agrees" if all(s == "agrees" for s in sep) else "inconclusive"
    else:
        # a peak elsewhere decides only if it stands clearly above the f_crit point
        jc = idx[np.argmin(np.abs(np.log(d["x"][idx] / f_crit)))]
        v = "differs" if lower(point(d, jc), point(d, i)) == "agrees" else "inconclusive"
    return Stat(fig, f"peak-{name}", f"{name} peaks at f_cut ≈ f_crit = {f_crit:g} Hz", v,
                 {"f_cut of the maximum [Hz]": d["x"][i], "P_max": d["y"][i]})


def _claims8(t: Table) -> list[Claim]:
    out = []
    f_crit = float(t.get(S.F_CRIT, "mark")["x"][0])
    an = t.get(S.ANALYTIC_FCRIT)
    # low frequency: LIM ≈ analytic (Eq. 6), judged with the exact correlated-window LIM
    v_lo, e_lo, u_lo, nums = [], [], [], {}
    for ti in (1, 2):
        d = t.get(S.lim(ti))
        m = d["x"] <= 0.05 + 1e-9
        dm = {k: a[m] for k, a in d.items()}
        ref = np.exp(np.interp(dm["x"], an["x"], np.log(an["y"])))
        v, why, note, n = eq6_and_exact(dm, ref, exact_at(t, S.exact_lim(ti), dm["x"]))
        v_lo.append(v)
        e_lo.append(why)
        u_lo.append(note)
        for k, x in n.items():
            nums[f"{k} ({ti} s, f_cut ≤ 50 mHz)"] = x
    v8 = combine(v_lo)
    why = DECORRELATION if v8 == "differs" and all(
        e for v, e in zip(v_lo, e_lo) if v == "differs") else ""
    out.append(Stat(8, "low-f", "MC close to the analytic prediction at low cut-off "
                     "frequencies", v8, nums, "the exact correlated-window LIM decides where "
                     f"the MC is equivalent to it (±{MARGIN_EQUAL:.0%}; Eq. 6 within "
                     f"{MARGIN_EQUAL:.0%}); Eq. 6 is its full-correlation limit", why,
                     unexplained="; ".join(dict.fromkeys(u for u in u_lo if u))))
    out.append(exact_claim(8, t, [(S.lim(ti), S.exact_lim(ti), None)
                                   for ti in (1, 2)]))
    for name in (S.lim(1), S.lim(2), S.nlpm(1, 1), S.nlpm(1, 2)):
        out.append(peak_claim(8, t, name, f_crit))
    # LIM asymptote at f_ny
    v_as, nums = [], {}
    for ti, nw in ((1, 4), (2, 2)):
        d = t.get(S.lim(ti))
        a = t.get(S.window_product(nw, ti))
        f_ny = 0.5 / ti
        m = d["x"] >= f_ny - 1e-9
        if not mc_valid({k: x[m] for k, x in d.items()}).any():
            v_as.append("inconclusive")
            continue
        ref = np.exp(np.interp(d["x"][m], a["x"], np.log(a["y"])))
        v, _ = equivalence({k: x[m] for k, x in d.items()}, ref, MARGIN_FAIR)
        v_as.append(v)
        nums[f"LIM {ti} s / {nw}-window product (f ≥ f_ny)"] = [float(x) for x in d["y"][m] / ref]
    out.append(Stat(8, "asymptote", "LIM approaches the window-product asymptote (2 windows for "
                     "2 s, 4 for 1 s) from f_ny on", combine(v_as), nums))
    # NLPM keeps decreasing beyond f_ny while LIM flattens (1 s: f_ny = 0.5 Hz)
    lim, nl = t.get(S.lim(1)), t.get(S.nlpm(1, 1))
    ny_l, end_l = np.flatnonzero(np.isclose(lim["x"], 0.5)), np.flatnonzero(np.isclose(lim["x"], 1.0))
    ny_n, end_n = np.flatnonzero(np.isclose(nl["x"], 0.5)), np.flatnonzero(np.isclose(nl["x"], 1.0))
    if ny_l.size and end_l.size and ny_n.size and end_n.size:
        v = lower(point(nl, end_n[0]), point(nl, ny_n[0]))
        nums = {"NLPM(1 Hz)/NLPM(0.5 Hz)": nl["y"][end_n[0]] / max(nl["y"][ny_n[0]], 1e-300),
                "LIM(1 Hz)/LIM(0.5 Hz)": lim["y"][end_l[0]] / max(lim["y"][ny_l[0]], 1e-300)}
    else:
        v, nums = "inconclusive", {"note": "no NLPM point at 1 Hz (quick mode)"}
    out.append(Stat(8, "nlpm-falls", "Beyond f_ny the NLPM keeps decreasing (1 s)", v, nums))
    # 1 s below 2 s above f_crit (NLPM, fixed R_d)
    n1, n2 = t.get(S.nlpm(1, 1)), t.get(S.nlpm(1, 2))
    common = np.intersect1d(n1["x"][n1["x"] > f_crit * 1.01], n2["x"])
    p1, p2 = pool(n1, np.isin(n1["x"], common)), pool(n2, np.isin(n2["x"], common))
    out.append(Stat(8, "1s-below-2s", "Above f_crit P_fail(1 s) < P_fail(2 s) at fixed R_d",
                     lower(p1, p2), {"f_cut [Hz]": [float(x) for x in common],
                                      "pooled NLPM 1 s": p1[0], "pooled NLPM 2 s": p2[0]}))
    # NLPM 1 s closer to HSM than NLPM 2 s
    h = t.get(S.HSM_1DOF)
    common = [x for x in h["x"] if x > f_crit * 1.01]
    if common:
        sel = lambda d: np.isin(d["x"], common)  # noqa: E731
        ph, p1, p2 = pool(h, sel(h)), pool(n1, sel(n1)), pool(n2, sel(n2))
        v = combine([lower(ph, p1), lower(p1, p2)])
        nums = {"pooled HSM": ph[0], "pooled NLPM 1 s": p1[0], "pooled NLPM 2 s": p2[0]}
    else:
        v, nums = "inconclusive", {}
    out.append(Stat(8, "hsm-limit", "HSM lies below the NLPM and NLPM 1 s is closer to it than "
                     "NLPM 2 s (f > f_crit)", v, nums))
    return out


def _claims9(t: Table) -> list[Claim]:
    out = []
    f_crit = float(t.get(S.F_CRIT, "mark")["x"][0])
    for ti in (1, 2):
        d1, d2 = t.get(S.nlpm(1, ti)), t.get(S.nlpm(2, ti))
        xs = np.intersect1d(d1["x"], d2["x"])
        s1, s2 = (lambda m: np.isin(d1["x"], xs) & m(d1["x"])), (lambda m: np.isin(d2["x"], xs) & m(d2["x"]))
        below = lambda x: x <= f_crit * 1.01  # noqa: E731
        above = lambda x: x > f_crit * 1.01  # noqa: E731
        a, b = pool(d1, s1(below)), pool(d2, s2(below))
        v, r_lo, r_hi = ratio_equivalence(b, a, MARGIN_EQUAL)
        out.append(Stat(9, f"equal-{ti}", f"{ti} s: 2-dof equals 1-dof up to f_crit", v,
                         {"pooled 1-dof (f ≤ f_crit)": a[0], "pooled 2-dof (f ≤ f_crit)": b[0],
                          "2-dof/1-dof 95 % interval": [r_lo, r_hi]},
                         f"equivalence: the ratio's 95 % interval within ±{MARGIN_EQUAL:.0%} of 1"))
        a, b = pool(d1, s1(above)), pool(d2, s2(above))
        out.append(Stat(9, f"above-{ti}", f"{ti} s: 2-dof lies above 1-dof beyond f_crit",
                         lower(a, b), {"pooled 1-dof (f > f_crit)": a[0],
                                        "pooled 2-dof (f > f_crit)": b[0]}))
    return out


def min_claim(t, name, panel, f_expect):
    d = t.get(name, panel)
    ok = mc_valid(d)
    idx = np.flatnonzero(ok & (d["x"] >= 0.2))
    if idx.size < 3:
        return Stat(10, f"min-{panel}-{name}", f"({panel}) {name}: minimum near f_min = "
                     f"{f_expect:.3g} Hz", "inconclusive", {"points": int(idx.size)})
    i = idx[np.argmin(d["y"][idx])]
    rises = lower(point(d, i), point(d, idx[-1])) if i != idx[-1] else "differs"
    near = f_expect / 1.8 <= d["x"][i] <= f_expect * 1.8
    zero_min = d["y"][i] * d["trials"][i] < 1  # no failure at the minimum: location uncertain
    # the grid point nearest f_min, and the points whose 95 % interval overlaps the minimum's
    jf = idx[np.argmin(np.abs(np.log(d["x"][idx] / f_expect)))]
    tied = idx[d["y_lo"][idx] <= d["y_hi"][i]]
    if near and rises == "agrees":
        v = "agrees"
    elif (rises == "differs" or lower(point(d, i), point(d, jf)) == "agrees") and not zero_min:
        v = "differs"          # no rise, or a minimum clearly below the point at f_min
    else:
        v = "inconclusive"
    return Stat(10, f"min-{panel}-{name}", f"({panel}) {name}: minimum near f_min = "
                 f"{f_expect:.3g} Hz, rising beyond", v,
                 {"f_cut of the minimum [Hz]": d["x"][i], "P_min": d["y"][i],
                  "f_cut tied with the minimum (95 % intervals overlap) [Hz]":
                      [float(x) for x in d["x"][tied]],
                  "P at 2 Hz": d["y"][idx[-1]]})


def _claims10(t: Table) -> list[Claim]:
    out = []
    fa = float(t.get(S.f_min(2), "mark-a")["x"][0])
    fb = float(t.get(S.f_min(1), "mark-b")["x"][0])
    out.append(min_claim(t, S.nlpm(2, 1), "a", fa))
    out.append(min_claim(t, S.nlpm(1, 1), "b", fb))
    for panel in ("a", "b"):
        h = t.get(S.HSM_1DOF, panel)
        ok = mc_valid(h)
        if ok.sum() >= 2:
            idx = np.flatnonzero(ok)
            v = lower(point(h, idx[-1]), point(h, idx[0]))
            nums = {"HSM first": h["y"][idx[0]], "HSM last": h["y"][idx[-1]],
                    "f first [Hz]": h["x"][idx[0]], "f last [Hz]": h["x"][idx[-1]]}
        else:
            v, nums = "inconclusive", {}
        out.append(Stat(10, f"hsm-{panel}", f"({panel}) HSM keeps decreasing with f_cut", v, nums))
        lim = t.get(S.lim(1), panel)
        ok = mc_valid(lim) & (lim["x"] >= 0.8)
        a = t.get(S.window_product(4, 1), panel)
        if ok.any():
            ref = np.exp(np.interp(lim["x"][ok], a["x"], np.log(a["y"])))
            v, _ = equivalence({k: x[ok] for k, x in lim.items()}, ref, MARGIN_FAIR)
            nums = {"LIM/asymptote (f ≥ 0.8 Hz)": [float(x) for x in lim["y"][ok] / ref]}
        else:
            v, nums = "inconclusive", {}
        out.append(Stat(10, f"lim-{panel}", f"({panel}) LIM settles at the window-product "
                         "asymptote", v, nums))
    return out


def _claims11(t: Table) -> list[Claim]:
    r1 = float(t.get(S.RD_FIXED_ECRIT, "radius")["y"][0])
    out = [Claim(11, "radius", "Fixed E_crit implies a smaller R_d for 1 s than for 2 s "
                 "(135 µrad)", "agrees" if r1 < RD else "differs", {"R_d(1 s) [µrad]": r1},
                 "fixed E_crit means a smaller radius for a shorter window", kind="consistency")]
    for mode, better, text in (("fixed_ecrit", ("2", "1"), "with fixed E_crit the longer "
                                "integration time (2 s) is better"),
                               ("fixed_rd", ("1", "2"), "with fixed R_d the shorter (1 s) is "
                                "better")):
        a, b = t.get(S.nlpm_at(float(better[0])), mode), t.get(S.nlpm_at(float(better[1])), mode)
        m = a["x"] > 0.125 * 1.01
        pa, pb = pool(a, m), pool(b, m)
        out.append(Stat(11, mode, f"Above f_crit {text}", lower(pa, pb),
                         {f"pooled {better[0]} s": pa[0], f"pooled {better[1]} s": pb[0]}))
    return out


CLAIMS_MC = {7: _claims7, 8: _claims8, 9: _claims9, 10: _claims10, 11: _claims11}
