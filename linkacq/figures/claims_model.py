"""Claims of Figs. 1–6 (detection radii, tolerable jitter, overlap, scan speed, windows, noise
generators), computed from each figure's table."""

from __future__ import annotations

import math

import numpy as np

from . import errata as E
from . import series as S
from .defs import RD
from .table import Table
from .verdicts import (MARGIN_FAIR, Claim, crossing, equivalence, interp_log, lower, mc_valid,
                       point)

__all__ = ["CLAIMS_MODEL"]


def _claims1(t: Table) -> list[Claim]:
    b = t.get(S.RD_N, "b")
    r2 = float(np.interp(2.0, b["x"], b["y"]))
    out = [Claim(1, "rd2", "R_d(2) = 0.74 R_d for the second window (R_d = waist)",
                 "agrees" if abs(r2 - 0.74) <= 0.0125 else "differs", {"R_d(2)/R_d": r2},
                 "Eq. 2 with y_int = γ T_int = w/2 (M1); agrees within ±0.0125",
                 kind="reproduced")]
    dec = bool(np.all(np.diff(b["y"][b["y"] > 0]) < 0))
    out.append(Claim(1, "rd-decreasing", "Later windows have smaller detection radii",
                     "agrees" if dec else "differs",
                     {"R_d(n)/R_d": [float(v) for v in b["y"][:4]]}))
    c = t.get(S.RD_N_FINE, "c")
    circ = t.get(S.CIRCLE, "c")
    dev = float(np.max(np.abs(c["y"] - circ["y"])[circ["y"] > 0.3]))
    out.append(Claim(1, "hsm-circle", "For T_int → 0 the R_d(n) approach a circle (HSM)",
                     "agrees" if dev < 0.02 else "differs", {"max |R_d(n) − circle| [R_d]": dev},
                     "agrees below 0.02 R_d"))
    return out


def _claims2(t: Table) -> list[Claim]:
    two, eight = t.get(S.TRACKS_2), t.get(S.TRACKS_8)
    up, dn = t.get(S.DRIFT_OUT), t.get(S.DRIFT_IN)
    s = eight["x"]
    ratio_lo = float(eight["y"][np.argmin(np.abs(s - 0.15 * RD))] /
                     max(two["y"][np.argmin(np.abs(s - 0.15 * RD))], 1e-300))
    ratio_hi = float(eight["y"][-1] / max(two["y"][-1], 1e-300))
    dev = abs(ratio_hi - 1) > 0.05 and abs(ratio_hi - 1) > abs(ratio_lo - 1)
    out = [Claim(2, "tracks", "2- and 8-track curves deviate with increasing jitter",
                 "agrees" if dev else "differs",
                 {"P8/P2 at 0.15 R_d": ratio_lo, "P8/P2 at 0.8 R_d": ratio_hi})]
    mask = eight["y"] > 1e-8
    up_hi = bool(np.all(up["y"][mask] > eight["y"][mask]))
    dn_lo = bool(np.all(dn["y"][mask] < eight["y"][mask]))
    out.append(Claim(2, "drift", "Outward beam drift raises P_fail, inward drift lowers it",
                     "agrees" if up_hi and dn_lo else "differs",
                     {"P(+)/P(0) at 0.4 R_d": interp_log(up["x"], up["y"], 0.4 * RD) /
                      interp_log(s, eight["y"], 0.4 * RD),
                      "P(−)/P(0) at 0.4 R_d": interp_log(dn["x"], dn["y"], 0.4 * RD) /
                      interp_log(s, eight["y"], 0.4 * RD)}))
    tol = crossing(up["x"], up["y"], 0.0027) / RD
    reading = E.erratum5(up["x"], up["y"], 0.0027, scale=RD, unit="R_d", paper=0.31)
    eps = max(0.02 * 0.31, 0.005)  # the quoted numbers' tolerance (2 % or half a last digit)
    v = "agrees" if abs(tol - 0.31) <= eps else "differs"
    expl = E.explains(reading, 0.31, 0.005)  # the reading against the printed 0.31's rounding
    out.append(Claim(2, "tolerable", "Tolerable jitter at 0.27 % with drift +R_d/4: 0.31 R_d = "
                     "42 µrad", v, {"σ_tol/R_d (8 tracks)": tol, "σ_tol [µrad]": tol * RD},
                     f"read off the curve; {reading.text}",
                     explanation=reading.text if v == "differs" and expl else "",
                     unexplained="" if expl else "erratum 5 does not account for it"))
    return out


def _claims3(t: Table) -> list[Claim]:
    ov = {}
    for row in t.panels():
        peaks = np.unique(t.get(S.PEAK, row)["x"])
        d = float(np.median(np.diff(np.sort(peaks))))
        edges = np.unique(t.get(S.DETECTION_RADIUS, row)["x"])
        rd = float(edges.max() - peaks.max())  # outermost detection line − outermost peak
        ov[row] = 2 * rd - d
    vals = list(ov.values())
    ok = len(vals) == 3 and vals[0] > vals[1] > 0 > vals[2]
    return [Claim(3, "overlap", "Overlap shrinks with drift (top → middle) and turns into a gap "
                  "(bottom)", "agrees" if ok else "differs",
                  {f"overlap [{k}] µrad": v for k, v in ov.items()},
                  "OV = 2R_d − D_t' (Eq. 7), re-read from the profiles that Eq. 7 drew",
                  kind="consistency")]


def _claims4(t: Table) -> list[Claim]:
    out = []
    uc = t.get(S.P_UC)
    heur = t.get(S.HEURISTIC)
    ex = t.get(S.AR1_CHAIN)
    for name in (S.MC_HSM_1DOF, S.MC_HSM_2DOF):
        d = t.get(name)
        ok = mc_valid(d)
        if ok.sum() < 2:
            out.append(Claim(4, f"falls-{name}", f"{name}: P_fail falls with scan speed",
                             "inconclusive", {"points": int(ok.sum())}, "no MC data",
                             kind="statistical"))
            continue
        i0, i1 = np.flatnonzero(ok)[[0, -1]]
        v = lower(point(d, i1), point(d, i0))
        out.append(Claim(4, f"falls-{name}", f"{name}: P_fail falls with scan speed "
                         "(track correlation)", v,
                         {"γ low": d["x"][i0], "P(γ low)": d["y"][i0], "γ high": d["x"][i1],
                          "P(γ high)": d["y"][i1]}, kind="statistical"))
    d = t.get(S.MC_HSM_1DOF)
    ok = mc_valid(d)
    if ok.any():
        h = np.interp(d["x"][ok], heur["x"], heur["y"])
        e = np.interp(d["x"][ok], ex["x"], ex["y"])
        sub = {k: a[ok] for k, a in d.items()}
        v, _ = equivalence(sub, h, MARGIN_FAIR)
        vx, _ = equivalence(sub, e, MARGIN_FAIR)
        expl, why = E.erratum8(vx, v)
        nums = {"MC/heuristic": [float(a) for a in d["y"][ok] / h],
                "MC/exact chain": [float(a) for a in d["y"][ok] / e],
                "MC vs exact chain": vx,
                "heuristic/exact at max γ": float(heur["y"][-1] / ex["y"][-1])}
        out.append(Claim(4, "heuristic", "P_uc[1 − r_xx(T_rev)] is in fair agreement with the "
                         "MC (1 dof)", v, nums, f"fair = every 95 % interval within "
                         f"±{MARGIN_FAIR:.0%} of the heuristic; {why}",
                         explanation=why if expl else "", kind="statistical",
                         unexplained="" if expl else "erratum 8 does not account for it"))
        i0 = np.flatnonzero(ok)[:1]
        p_uc = float(uc["y"][0])
        v, _ = equivalence({k: a[i0] for k, a in d.items()}, [p_uc], MARGIN_FAIR)
        out.append(Claim(4, "uncorrelated", "At low scan speed the MC approaches the "
                         "uncorrelated limit P_uc", v,
                         {"P_uc": p_uc, "MC at lowest γ": float(d["y"][i0[0]])},
                         f"equivalence: the 95 % interval within ±{MARGIN_FAIR:.0%} of P_uc",
                         kind="statistical"))
    return out


def _claims5(t: Table) -> list[Claim]:
    lo = t.get(S.window_energy(S.LOW_JITTER), "a-energy")
    hi = t.get(S.window_energy(S.HIGH_JITTER), "a-energy")
    n_lo, n_hi = int(np.sum(lo["y"] >= 1)), int(np.sum(hi["y"] >= 1))
    out = [Claim(5, "windows", "Low-frequency jitter is detected in no window; added "
                 "high-frequency jitter is detected in one of the 4 windows",
                 "agrees" if n_lo == 0 and n_hi >= 1 else "differs",
                 {"windows detecting (low)": n_lo, "windows detecting (high)": n_hi,
                  "max E/E_crit (low)": float(lo["y"].max()),
                  "max E/E_crit (high)": float(hi["y"].max())},
                 "hand-picked sinusoids (0.02 Hz, + 0.5 Hz)", kind="consistency")]
    fr = t.get(S.SWEEP_FRACTION, "b-fraction")
    full = fr["x"][fr["y"] >= 0.999]
    thresh = float(full.min()) if full.size else math.nan
    below = fr["y"][fr["x"] < 0.95]
    ok = math.isfinite(thresh) and abs(thresh - 1.0) <= 0.06 and bool(np.all(below < 0.999))
    out.append(Claim(5, "fcrit", "For oscillations at f_crit or higher the SC is always swept "
                     "(λ/2 = 2R_d gives f_crit = γ/4R_d)", "agrees" if ok else "differs",
                     {"lowest f/f_crit with all phases sweeping": thresh,
                      "fraction at 0.5 f_crit": float(np.interp(0.5, fr["x"], fr["y"]))},
                     "the sweep geometry that defines f_crit (Eq. 12)", kind="consistency"))
    return out


def _claims6(t: Table) -> list[Claim]:
    out = []
    tp = float(t.get(S.T_PASS, "c")["x"][0])
    for name in (S.BLWGN, S.LORENTZ):
        wk = t.get(S.acf_theory(name), "c")
        gen = t.get(S.acf_generated(name), "c")
        dev = float(np.max(np.abs(gen["y"] - np.interp(gen["x"], wk["x"], wk["y"]))))
        out.append(Claim(6, f"acf-{name}", f"Generated {name} series have the theoretical ACF",
                         "agrees" if dev < 0.08 else "differs", {"max |ACF diff|": dev},
                         "agrees below 0.08"))
    b = t.get(S.acf_theory(S.BLWGN), "c")
    rb = float(np.interp(tp, b["x"], b["y"]))
    out.append(Claim(6, "blwgn-wide", "BLWGN (50 mHz): ACF wider than T_pass = 4 s, windows fully "
                     "correlated", "agrees" if rb > 0.5 else "differs", {"ρ_BLWGN(T_pass)": rb},
                     "agrees above 0.5"))
    lz = t.get(S.acf_theory(S.LORENTZ), "c")
    rl = float(np.interp(tp, lz["x"], lz["y"]))
    reading = E.erratum7(100 * rl)
    out.append(Claim(6, "lorentz-60", "1/f² (f_r = 50 mHz): ACF decreases to 60 % during the "
                     "passage", "agrees" if abs(rl - 0.6) <= 0.05 else "differs",
                     {"ρ_1/f²(T_pass)": rl,
                      "τ where ρ = 0.6 [s]": float(np.interp(-0.6, -lz["y"], lz["x"]))},
                     f"agrees within ±0.05; {reading.text}",
                     unexplained="erratum 7 does not account for it"))
    w, th = t.get(S.PSD_WELCH, "d"), t.get(S.PSD_THEORY, "d")
    band = (w["x"] >= 0.01) & (w["x"] <= 1.0)
    med = float(np.median(np.abs(np.log10(w["y"][band] / th["y"][band]))))
    out.append(Claim(6, "psd", "PSD of the generated 1/f² pattern agrees with theory",
                     "agrees" if med < 0.1 else "differs",
                     {"median |log10(Welch/theory)| (0.01–1 Hz)": med}, "agrees below 0.1 dex"))
    return out


CLAIMS_MODEL = {1: _claims1, 2: _claims2, 3: _claims3, 4: _claims4, 5: _claims5, 6: _claims6}
