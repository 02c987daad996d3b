"""What each figure of the seed is (title, caption, axes) and the M1 constants its builders use."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FIGURES", "FigureDef", "GAMMA", "LSD_53", "RD"]

RD = 135.0  # M1 R_d [µrad]
GAMMA = 67.5  # M1 γ [µrad/s]
LSD_53 = 124.0  # Sec. 5.3 two-sided LSD [µrad/√Hz]


@dataclass
class FigureDef:
    number: int
    title: str
    caption: str  # the paper's caption (abridged) / what the figure shows
    x_label: str
    y_label: str
    logx: bool = False
    logy: bool = True


FIGURES: dict[int, FigureDef] = {
    1: FigureDef(1, "Intensity profile, integration path and R_d(n)",
                 "The laser beam intensity profile in the uncertainty plane; the detector "
                 "integrates from y = 0 to y_int during T_int. R_d(2) = 0.74 R_d for the second "
                 "interval (R_d at the beam waist).",
                 "x or window index n", "y [R_d] or R_d(n)/R_d", logy=False),
    2: FigureDef(2, "P_fail vs jitter RMS at D_t = 0.8 R_d: tracks and drift",
                 "2 (red) and 8 (blue) tracks; dashed: inbound/outbound drift of R_d/4 per "
                 "revolution. The 0.27 % line gives the tolerable jitter 0.31 R_d = 42 µrad.",
                 "jitter RMS σ [µrad]", "P_fail"),
    3: FigureDef(3, "Beam overlap with drift",
                 "Intensity profiles of tracks n−2…n+2 along a radial cut, peak and detection "
                 "radii; the overlap shrinks with drift (middle) and becomes a gap (bottom).",
                 "radial position [µrad]", "I/I₀", logy=False),
    4: FigureDef(4, "P_fail vs scan speed (M2, HSM)",
                 "MC with 1d (black) and 2d (blue) jitter; analytic P_uc[1 − r_xx(T_rev)] (red "
                 "dashed) and the uncorrelated limit (black dashed).",
                 "scan speed γ [µrad/s]", "P_fail", logx=True),
    5: FigureDef(5, "Integration windows during a passage",
                 "(a) Detection in one of 4 windows while the beam passes: low-frequency jitter "
                 "is not detected, added high-frequency jitter is. (b) For oscillations at f_crit "
                 "or higher the SC is always swept.",
                 "t [s] / along-track y [µrad]", "offset [µrad]", logy=False),
    6: FigureDef(6, "Jittered scan patterns, ACF and PSD",
                 "(a) BLWGN and (b) 1/f² scan patterns; (c) ACFs compared with T_pass = 4 s; (d) "
                 "PSD of the 1/f² pattern against theory.",
                 "x [µrad] / τ [s] / f [Hz]", "y [µrad] / ρ / PSD [µrad²/Hz]", logy=False),
    7: FigureDef(7, "P_fail vs RMS, low-frequency jitter (M1)",
                 "D_t = 2.0, 1.5, 1.0 R_d; BLWGN f_cut = 50 mHz: LIM (blue) and NLPM (red); "
                 "analytic (black); NLPM with 1/f² noise, f_r = 50 mHz, D_t = 1.5 R_d (green).",
                 "jitter RMS σ [µrad]", "P_fail"),
    8: FigureDef(8, "P_fail vs f_cut at fixed LSD 124 µrad/√Hz, fixed R_d",
                 "1 s (blue) and 2 s (red): LIM (solid) and NLPM-1dof (dashed); HSM-1dof (dotted) "
                 "and analytic (solid black). Peak at f_crit, LIM asymptote at f_ny.",
                 "f_cut [Hz]", "P_fail", logx=True),
    9: FigureDef(9, "NLPM 1-dof vs 2-dof",
                 "As Fig. 8, NLPM-1dof (dashed) and NLPM-2dof (solid), linear scale; 2-dof equals "
                 "1-dof up to f_crit and lies above beyond.",
                 "f_cut [Hz]", "P_fail", logy=False),
    10: FigureDef(10, "Very high jitter: LSD 150 and 300 µrad/√Hz",
                  "f_cut up to 2 Hz: NLPM-1dof (triangles), NLPM-2dof (diamonds), LIM (dotted), "
                  "HSM (black dotted), analytic. Minimum near f_min = 0.8 Hz (a, 2-dof) and "
                  "0.4 Hz (b, 1-dof), rise beyond; HSM keeps falling.",
                  "f_cut [Hz]", "P_fail"),
    11: FigureDef(11, "Fixed E_crit: 1 s vs 2 s (Sec. 5.3, no figure in the paper)",
                  "With E_crit fixed (R_d = 135 µrad at 2 s, so R_d(1 s) is smaller) the longer "
                  "integration time is better; with fixed R_d (Fig. 8) the shorter.",
                  "f_cut [Hz]", "P_fail", logx=True),
}
