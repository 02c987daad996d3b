"""Series (legend) names of the reproduction tables, shared by builders, claims, quoted numbers,
the renderer (``app/figures_render.py``) and the tests: a name is typed once, here.

Plain names are constants; names with a parameter (integration time, dof, window count) are
functions.  The strings are the ``series`` column of ``figN.csv``.
"""

from __future__ import annotations

# Fig. 1
INTENSITY = "intensity"
INTEGRATION_PATH = "integration path"
RD_N = "R_d(n), y_int = w/2"
RD_N_BOUNDARY = "R_d(n) boundary"
RD_N_FINE = "R_d(n), y_int = R_d/50 (T_int → 0)"
CIRCLE = "circle of radius R_d"
# Fig. 2
TRACKS_2 = "2 tracks"
TRACKS_8 = "8 tracks"
DRIFT_OUT = "drift +R_d/4 (beam outward)"
DRIFT_IN = "drift −R_d/4 (beam inward)"
P_REQ = "P_req = 0.27 %"
# Fig. 3
PEAK = "peak"
DETECTION_RADIUS = "detection radius"
# Fig. 4
P_UC = "uncorrelated limit P_uc (Eq. 6)"
HEURISTIC = "P_uc [1 − r_xx(T_rev)] (approximation)"
RHO_TREV = "r_xx(T_rev)"
AR1_CHAIN = "exact AR(1) track chain (frozen passages)"
MC_HSM_1DOF = "MC HSM 1 dof"
MC_HSM_2DOF = "MC HSM 2 dof"
GAMMA_MIN = "γ_min (Eq. 11)"
# Fig. 5
LOW_JITTER = "low-frequency jitter"
HIGH_JITTER = "with high-frequency jitter"
WINDOW_RADII = "R_d(n) of the windows"
SWEEP_FRACTION = "fraction of phases sweeping the SC"
# Fig. 6
NOMINAL_SPIRAL = "nominal spiral"
PATTERN_BLWGN = "BLWGN f_cut = 50 mHz"
PATTERN_LORENTZ = "1/f² f_r = 50 mHz"
BLWGN = "BLWGN"
LORENTZ = "1/f²"
T_PASS = "T_pass"
PSD_WELCH = "PSD 1/f² pattern (Welch)"
PSD_THEORY = "PSD theory"
# Fig. 7
EQ6 = "analytic (Eq. 6)"
LIM_BLWGN = "LIM BLWGN"
NLPM_BLWGN = "NLPM BLWGN"
NLPM_LORENTZ = "NLPM 1/f²"
#: The exact LIM with correlated windows (:mod:`linkacq.correlated`); Fig. 8: :func:`exact_lim`.
EXACT_LIM = "exact LIM (correlated windows)"
# Figs. 8–10
ANALYTIC_FCRIT = "analytic (σ up to f_crit)"
HSM_1DOF = "HSM-1dof"
F_CRIT = "f_crit"
# Fig. 11
RD_FIXED_ECRIT = "R_d at 1 s (fixed E_crit)"


def track(k: int) -> str:
    """Fig. 3: intensity profile of track n+k."""
    return f"track {k:+d}"


def sc_offset(jitter: str) -> str:
    """Fig. 5(a): the SC's offset with ``jitter`` (:data:`LOW_JITTER` / :data:`HIGH_JITTER`)."""
    return f"SC offset, {jitter}"


def window_energy(jitter: str) -> str:
    """Fig. 5(a): per-window energy over E_crit with ``jitter``."""
    return f"window energy / E_crit, {jitter}"


def beam_path(ratio: float) -> str:
    """Fig. 5(b): beam path at f = ratio · f_crit."""
    return f"beam path, f = {ratio:g} f_crit"


def acf_theory(noise: str) -> str:
    """Fig. 6(c): Wiener–Khinchin ACF of :data:`BLWGN` or :data:`LORENTZ`."""
    return f"ACF {noise} (Wiener–Khinchin)"


def acf_generated(noise: str) -> str:
    """Fig. 6(c): ACF estimated from generated series."""
    return f"ACF {noise} (generated series)"


def lim(t_int: float) -> str:
    """Figs. 8, 10: LIM Monte Carlo at integration time ``t_int`` [s]."""
    return f"LIM {t_int:g} s"


def nlpm(dof: int, t_int: float) -> str:
    """Figs. 8–10: NLPM Monte Carlo with ``dof`` jitter axes."""
    return f"NLPM-{dof}dof {t_int:g} s"


def nlpm_at(t_int: float) -> str:
    """Fig. 11: NLPM Monte Carlo (2 dof, the preset's) at ``t_int``."""
    return f"NLPM {t_int:g} s"


def exact_lim(t_int: float) -> str:
    """Fig. 8: exact correlated-window LIM at ``t_int``."""
    return f"{EXACT_LIM}, {t_int:g} s"


def window_product(n_windows: int, t_int: float) -> str:
    """Figs. 8, 10: the window-product asymptote."""
    return f"window product, {n_windows} windows ({t_int:g} s)"


def f_ny(t_int: float) -> str:
    """Mark: Nyquist frequency of ``t_int``."""
    return f"f_ny ({t_int:g} s)"


def f_min(dof: int) -> str:
    """Fig. 10 mark: f_min for ``dof``."""
    return f"f_min ({dof} dof)"
