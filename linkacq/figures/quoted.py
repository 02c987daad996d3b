"""Every number the seed prints, beside linkacq's value, with a verdict.

A number agrees within 2 % or half a unit of its last printed digit.  A difference with an
erratum attached is "explained by erratum N" only where the erratum's reading, applied to
linkacq's computation (:mod:`linkacq.figures.errata`), gives the printed number to its
rounding (half a unit of the last digit); numbers that
are the paper's own definitions or closed forms re-evaluated are of kind "consistency".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .. import analytic, spectra
from ..scenario import preset
from . import errata as E
from . import series as S
from .defs import GAMMA, RD
from .errata import Reading
from .table import Table
from .verdicts import KINDS, crossing

__all__ = ["Quoted", "quoted_numbers"]


@dataclass
class Quoted:
    """A number the paper prints, linkacq's value, and the verdict."""

    key: str
    quantity: str
    paper: float
    unit: str
    value: float
    source: str
    #: The erratum's reading of this number (:mod:`linkacq.figures.errata`), if one is attached.
    reading: Reading | None = None
    alt: str = ""  # further context printed beside the source
    digits: int = 2  # printed precision: decimals of `paper` (sets the tolerance)
    kind: str = "reproduced"  # "reproduced" or "consistency" (verdicts.KINDS)

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ValueError(f"quoted {self.key}: kind {self.kind!r} is not one of {KINDS}")

    @property
    def erratum(self) -> int | None:
        return self.reading.erratum if self.reading else None

    @property
    def tolerance(self) -> float:
        return max(0.02 * abs(self.paper), 0.5 * 10 ** (-self.digits))

    @property
    def verdict(self) -> str:
        if not math.isfinite(self.value):
            return "inconclusive"
        if abs(self.value - self.paper) <= self.tolerance:
            return "agrees"
        if self.reading is None:
            return "differs: unexplained"
        if E.explains(self.reading, self.paper, 0.5 * 10 ** (-self.digits)):
            return f"differs: explained by erratum {self.reading.erratum}"
        return f"differs (erratum {self.reading.erratum} does not account for it)"


def quoted_numbers(tables: dict[int, Table]) -> list[Quoted]:
    """Every number the seed quotes, from the figure tables where it is read off a figure."""
    q: list[Quoted] = []
    m1, m2 = preset("M1"), preset("M2")
    lor1 = m2.spectrum()

    def add(*a, **k):
        q.append(Quoted(*a, **k))

    t1 = tables.get(1)
    if t1 is not None:
        b = t1.get(S.RD_N, "b")
        add("rd2", "R_d(2) / R_d (Sec. 2, Fig. 1)", 0.74, "", float(np.interp(2, b["x"], b["y"])),
            "Fig. 1 data (Eq. 2)", digits=2)
    add("trev-m1", "T_rev, M1 (Eq. 8)", 102.0, "s",
        float(analytic.revolution_time(m1.sigma_uc, m1.scan_speed)), "analytic.revolution_time",
        digits=0)
    add("trev-m2", "T_rev, M2 (Eq. 8)", 0.164, "s",
        float(analytic.revolution_time(m2.sigma_uc, m2.scan_speed)), "analytic.revolution_time",
        digits=3)
    add("fcrit-m1", "f_crit, M1 (Table 1, Eq. 12)", 0.125, "Hz",
        float(analytic.critical_frequency(m1.scan_speed, m1.detection_radius)),
        "analytic.critical_frequency", digits=3)
    add("fcrit-m2", "f_crit, M2 (Table 1, Eq. 12)", 140.0, "Hz",
        float(analytic.critical_frequency(m2.scan_speed, m2.detection_radius)),
        "analytic.critical_frequency", digits=0)
    t4 = tables.get(4)
    if t4 is not None:
        r = t4.get(S.RHO_TREV, "rho")
        lg = np.log(r["x"])
        add("rxx-m2", "r_xx(T_rev), M2, f_r = 1 Hz (Sec. 4.1)", 36.0, "%",
            100 * float(np.interp(math.log(m2.scan_speed), lg, r["y"])), "Fig. 4 data (Eq. 10)",
            digits=0)
        add("rxx-m2x4", "r_xx(T_rev), M2 with 4γ (Sec. 4.1)", 77.0, "%",
            100 * float(np.interp(math.log(4 * m2.scan_speed), lg, r["y"])),
            "Fig. 4 data (Eq. 10)", digits=0)
    add("rxx-m1", "r_xx(T_rev), M1, f_r = 1 Hz: 'completely negligible'", 0.0, "%",
        100 * float(analytic.track_correlation(lor1, m1.sigma_uc, m1.scan_speed)),
        "analytic.track_correlation", digits=0)
    gm = float(analytic.gamma_min(lor1.f_rolloff, m2.sigma_uc))
    add("gamma-min", "r_xx(T_rev) at γ_min (Eq. 11 requires 1/e = 0.368)", 0.368, "",
        float(analytic.track_correlation(lor1, m2.sigma_uc, gm)),
        f"analytic.gamma_min = {gm:.4g} µrad/s (M2; no number printed)", kind="consistency", digits=3)
    t2 = tables.get(2)
    if t2 is not None:
        up = t2.get(S.DRIFT_OUT)
        tol = crossing(up["x"], up["y"], 0.0027)
        two = analytic.tolerable_sigma(RD, 0.8 * RD, 0.0027, n_tracks=2, drift_per_rev=RD / 4)
        read_rd = E.erratum5(up["x"], up["y"], 0.0027, scale=RD, unit="R_d", paper=0.31)
        read_ur = E.erratum5(up["x"], up["y"], 0.0027, unit="µrad", paper=42.0)
        add("tol-rd", "tolerable jitter, D_t = 0.8 R_d, drift +R_d/4, 0.27 % (Sec. 3.3)", 0.31,
            "R_d", tol / RD, "Fig. 2 data (8 tracks)", reading=read_rd,
            alt=f"2 tracks: {two / RD:.3f} R_d", digits=2)
        add("tol-urad", "tolerable jitter in µrad (Sec. 3.3)", 42.0, "µrad", tol,
            "Fig. 2 data (8 tracks)", reading=read_ur, digits=0)
    vr = float(analytic.velocity_from_drift_per_rev(RD / 4, 3000.0, GAMMA))
    add("vr", "v_r = R_d γ/(8π R0), R0 = 3000 µrad (Sec. 3.3)", 0.24, "µrad/s", vr,
        "analytic.velocity_from_drift_per_rev", reading=E.erratum3(vr, "µrad/s"), digits=2)
    vr_cm = vr * 1e-6 * 270e3 * 100
    add("vr-cm", "relative velocity error at 270 km (Sec. 3.3)", 6.5, "cm/s", vr_cm,
        "v_r × 270 km", reading=E.erratum3(vr_cm, "cm/s"), digits=1)
    t6 = tables.get(6)
    if t6 is not None:
        lz = t6.get(S.acf_theory(S.LORENTZ), "c")
        tp = float(t6.get(S.T_PASS, "c")["x"][0])
        rho_tp = 100 * float(np.interp(tp, lz["x"], lz["y"]))
        add("acf60", "ACF of 1/f² noise (f_r = 50 mHz) during the passage (Sec. 5.2)", 60.0, "%",
            rho_tp, "Fig. 6(c) data at T_pass", reading=E.erratum7(rho_tp),
            alt=f"ρ = 0.6 is reached at τ = {float(np.interp(-0.6, -lz['y'], lz['x'])):.2f} s",
            digits=0)
        add("tpass", "T_pass = 2R_d/γ, M1 (Sec. 5.2)", 4.0, "s", tp, "Fig. 6(c) data", kind="consistency", digits=0)
    add("fny-2", "f_ny for T_int = 2 s (Sec. 5.3)", 250.0, "mHz",
        1e3 * float(analytic.nyquist_frequency(2.0)), "analytic.nyquist_frequency", kind="consistency", digits=0)
    add("fny-1", "f_ny for T_int = 1 s (Sec. 5.3)", 500.0, "mHz",
        1e3 * float(analytic.nyquist_frequency(1.0)), "analytic.nyquist_frequency", kind="consistency", digits=0)
    add("nw-1", "windows in the passage, T_int = 1 s (Sec. 5.3)", 4.0, "",
        float(analytic.n_windows_in_passage(RD, GAMMA, 1.0)), "analytic.n_windows_in_passage",
        kind="consistency", digits=0)
    add("nw-2", "windows in the passage, T_int = 2 s (Sec. 5.3)", 2.0, "",
        float(analytic.n_windows_in_passage(RD, GAMMA, 2.0)), "analytic.n_windows_in_passage",
        kind="consistency", digits=0)
    t10 = tables.get(10)
    if t10 is not None:
        add("fmin-a", "f_min, 2-dof, 150 µrad/√Hz (Sec. 5.4)", 0.8, "Hz",
            float(t10.get(S.f_min(2), "mark-a")["x"][0]), "Fig. 10 data (analytic.f_min)",
            kind="consistency", digits=1)
        add("fmin-b", "f_min, 1-dof, 300 µrad/√Hz (Sec. 5.4)", 0.4, "Hz",
            float(t10.get(S.f_min(1), "mark-b")["x"][0]), "Fig. 10 data (analytic.f_min)",
            kind="consistency", digits=1)
        add("fmin-ratio", "1-dof f_min / 2-dof f_min at equal LSD (Sec. 5.4: 'twice as high')",
            2.0, "", float(t10.get(S.f_min(1), "mark-a")["x"][0] /
                           t10.get(S.f_min(2), "mark-a")["x"][0]), "Fig. 10 data", kind="consistency", digits=1)
    add("rms-2rd", "RMS at f_min equals the beam diameter 2R_d (Sec. 5.4)", 270.0, "µrad",
        float(spectra.BLWGN(lsd=150.0, f_cut=analytic.f_min(150.0, 2 * RD, dof=2)).rms(dof=2)),
        "spectra.BLWGN.rms(dof=2) at f_min", kind="consistency", digits=0)
    return q
