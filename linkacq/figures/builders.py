"""Figure builders: one function per figure of the seed, returning the tidy :class:`Table` of
its plotted data (Monte Carlo points through the run's :class:`MCRunner`)."""

from __future__ import annotations

import math
from typing import Callable

import numpy as np

from .. import analytic, spectra, trackcorr
from ..scenario import preset
from . import series as S
from .defs import GAMMA, LSD_53, RD
from .physics import empirical_acf, window_mean_sigma
from .runner import QUICK_TRIALS_FIG10, Config, MCRunner, exact_lim
from .table import Table

__all__ = ["BUILDERS", "build_figure"]


def _fig1(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    w, rd = RD, RD
    y_int = GAMMA * 1.0  # M1: y_int = γ T_int = w/2
    xs = np.linspace(-2.0, 2.0, 61) * rd
    ys = np.linspace(-1.5, 3.0, 91) * rd
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    t.add(S.INTENSITY, X.ravel() / rd, Y.ravel() / rd, panel="a",
          z=np.exp(-2.0 * (X.ravel() ** 2 + Y.ravel() ** 2) / w**2))
    t.add(S.INTEGRATION_PATH, [1.0, 1.0], [0.0, y_int / rd], panel="a")
    n = np.arange(1, 7)
    e = analytic.critical_energy(rd, w, GAMMA, 1.0)
    r = analytic.window_detection_radius(n, e, w, GAMMA, y_int / GAMMA)
    t.add(S.RD_N, n, np.asarray(r) / rd, panel="b")
    # window boundaries x = ±R_d(n) over y ∈ [(n−1) y_int, n y_int] (a staircase in panel a)
    yy = np.repeat(np.arange(0, 6) * y_int, 2)[1:]
    yy = np.append(yy, 6 * y_int)
    t.add(S.RD_N_BOUNDARY, np.repeat(np.asarray(r) / rd, 2), yy / rd, panel="a")
    # HSM limit: many short windows (y_int = R_d/50) trace the circle of radius R_d
    m = np.arange(1, 51)
    y_s = rd / 50.0
    e_s = analytic.critical_energy(rd, w, GAMMA, y_s / GAMMA)
    r_s = analytic.window_detection_radius(m, e_s, w, GAMMA, y_s / GAMMA)
    t.add(S.RD_N_FINE, (m - 0.5) * y_s / rd, np.asarray(r_s) / rd,
          panel="c")
    t.add(S.CIRCLE, (m - 0.5) * y_s / rd,
          np.sqrt(np.clip(1.0 - ((m - 0.5) * y_s / rd) ** 2, 0, None)), panel="c")
    return t


def _fig2(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    pitch = 0.8 * RD
    s = np.linspace(0.02, 0.8, 157) * RD
    t.add(S.TRACKS_2, s, analytic.p_fail(s, RD, pitch, n_tracks=2))
    t.add(S.TRACKS_8, s, analytic.p_fail(s, RD, pitch, n_tracks=8))
    t.add(S.DRIFT_OUT, s, analytic.p_fail(s, RD, pitch, n_tracks=8,
                                                             drift_per_rev=RD / 4))
    t.add(S.DRIFT_IN, s, analytic.p_fail(s, RD, pitch, n_tracks=8,
                                                            drift_per_rev=-RD / 4))
    t.add(S.P_REQ, s[[0, -1]], 0.0027)
    return t


def _fig3(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    pitch = 203.0  # M1, D_t = 1.5 R_d
    u = np.linspace(-2.0, 2.0, 81) * RD
    for row, drift in (("no drift", 0.0), ("drift +R_d/4", RD / 4), ("drift +3R_d/4", 0.75 * RD)):
        d = pitch + drift  # Eq. 7
        for k in range(-2, 3):
            t.add(S.track(k), k * d + u, np.exp(-2 * u**2 / RD**2), panel=row)
            t.add(S.PEAK, [k * d, k * d], [0.0, 1.0], panel=row)
            t.add(S.DETECTION_RADIUS, [k * d - RD, k * d - RD], [0.0, 1.0], panel=row)
            t.add(S.DETECTION_RADIUS, [k * d + RD, k * d + RD], [0.0, 1.0], panel=row)
    return t


def _fig4(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    m2 = preset("M2")
    sp = m2.spectrum()
    sigma = float(sp.rms())
    g = m2.scan_speed * np.geomspace(0.1, 8.0, 41)
    p_uc = float(analytic.p_fail(sigma, m2.detection_radius, m2.track_pitch))
    rho = np.asarray(analytic.track_correlation(sp, m2.sigma_uc, g))
    t.add(S.P_UC, g, p_uc)
    t.add(S.HEURISTIC, g,
          analytic.correlated_track_p_fail(p_uc, rho))
    t.add(S.RHO_TREV, g, rho, panel="rho")
    # exact frozen-passage AR(1) chain, averaged over the truncated Rayleigh target radius
    exact = trackcorr.p_fail(sigma, m2.detection_radius, m2.track_pitch, sp, m2.sigma_uc, g,
                             r_max=m2.r_max, n_tracks=8, method="markov")
    f_r = m2.f_rolloff
    t.add(S.AR1_CHAIN, g, exact)
    factors = [0.25, 1.0, 4.0] if cfg.quick else [0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0]
    for dof, name in ((1, S.MC_HSM_1DOF), (2, S.MC_HSM_2DOF)):
        for fct in factors:
            sc = m2.replace(scan_speed=m2.scan_speed * fct, dof=dof)
            t.add_mc(name, sc.scan_speed, mc.run(sc))
    t.add(S.GAMMA_MIN, [analytic.gamma_min(f_r, m2.sigma_uc)] * 2, [1e-6, 1.0], panel="mark")
    return t


def _passage_energy(offset_t, t, t_int, w):
    """Per-window energies of a target at lateral offset(t) while the beam passes (γ t along)."""
    d2 = offset_t**2 + (GAMMA * t) ** 2
    inten = np.exp(-2 * d2 / w**2)
    edges = np.arange(-2, 3) * t_int
    out = []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (t >= a) & (t <= b)
        out.append(float(np.trapezoid(inten[m], t[m])))
    return np.array(out)


def _fig5(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    # (a) the SC jitters (equivalent picture), the beam passes in 4 windows of 1 s (M1)
    tt = np.linspace(-2.0, 2.0, 4001)
    x0 = 1.15 * RD  # nominal lateral offset, just outside R_d
    low = 0.1 * RD * np.sin(2 * math.pi * 0.02 * tt + 0.3)  # far below f_crit
    high = low - 0.55 * RD * np.cos(2 * math.pi * 0.5 * tt)  # adds jitter at f_ny = 4 f_crit
    e_crit = float(analytic.critical_energy(RD, RD, GAMMA, 1.0))
    for name, j in ((S.LOW_JITTER, low), (S.HIGH_JITTER, high)):
        off = x0 + j
        t.add(S.sc_offset(name), tt, off, panel="a")
        energies = _passage_energy(off, tt, 1.0, RD)
        t.add(S.window_energy(name), np.arange(-1.5, 2.0, 1.0), energies / e_crit,
              panel="a-energy")
    radii = analytic.paired_window_radii(analytic.window_radii(RD, RD, GAMMA, 1.0, 2), 4)
    t.add(S.WINDOW_RADII, np.arange(-1.5, 2.0, 1.0), radii[[2, 0, 1, 3]], panel="a")
    # (b) a fluctuation of frequency f in the spatial domain, λ = γ/f, amplitude 1.5 R_d;
    # fraction of phases for which the beam crosses the SC's line within the passage |y| <= R_d
    y = np.linspace(-RD, RD, 401)
    phases = np.linspace(0, 2 * math.pi, 720, endpoint=False)
    f_crit = float(analytic.critical_frequency(GAMMA, RD))
    ratios = np.round(np.linspace(0.1, 2.0, 39), 4)
    frac = []
    for q in ratios:
        k = 2 * math.pi * q * f_crit / GAMMA
        s = np.sin(k * y[None, :] + phases[:, None])
        crosses = (s.max(axis=1) >= 0) & (s.min(axis=1) <= 0)
        frac.append(float(crosses.mean()))
    t.add(S.SWEEP_FRACTION, ratios, frac, panel="b-fraction")
    for q in (0.5, 1.0):
        k = 2 * math.pi * q * f_crit / GAMMA
        t.add(S.beam_path(q), y, 1.5 * RD * np.sin(k * y + 0.5 * math.pi), panel="b")
    return t


def _fig6(cfg: Config, mc: MCRunner) -> Table:
    from .. import noise
    from ..scan import Spiral

    t = Table()
    rms = 40.0
    blw = spectra.BLWGN(lsd=1.0, f_cut=0.05).scaled_to_rms(rms)
    lor = spectra.Lorentzian(lsd=1.0, f_rolloff=0.05).scaled_to_rms(rms)
    sp = Spiral(203.0, GAMMA, 1500.0)
    dt = 0.5
    n = int(sp.t_end / dt)
    tt = np.arange(n) * dt
    th = sp.theta_at(tt)
    xn, yn = sp.position(tt)
    t.add(S.NOMINAL_SPIRAL, xn, yn, panel="a")
    t.add(S.NOMINAL_SPIRAL, xn, yn, panel="b")
    for panel, name, s in (("a", S.PATTERN_BLWGN, blw), ("b", S.PATTERN_LORENTZ, lor)):
        j = noise.timmer_koenig(s, n, dt, cfg.rng(f"fig6-{panel}"))
        from ..scan import beam_position

        x, y = beam_position(th, sp.pitch, j)
        t.add(name, x, y, panel=panel)
    # (c) ACFs: Wiener–Khinchin and estimated from generated series
    tau = np.linspace(0, 30, 121)
    t_pass = float(analytic.passage_time(RD, GAMMA))
    dtc = 0.25
    nc = 4096 if cfg.quick else 16384
    reps = 64 if cfg.quick else 256
    for name, s in ((S.BLWGN, blw), (S.LORENTZ, lor)):
        t.add(S.acf_theory(name), tau, s.autocorrelation(tau), panel="c")
        xs = noise.timmer_koenig(s, nc, dtc, cfg.rng(f"fig6-c-{name}"), size=reps)
        lag = int(round(30 / dtc))
        ac = empirical_acf(xs, lag)
        tl = np.arange(lag + 1) * dtc
        t.add(S.acf_generated(name), tl[::4], ac[::4], panel="c")
    t.add(S.T_PASS, [t_pass, t_pass], [-0.3, 1.0], panel="c")
    # (d) Welch PSD of a long generated 1/f² pattern
    nd = 2**15 if cfg.quick else 2**17
    xd = noise.timmer_koenig(lor, nd, dtc, cfg.rng("fig6-d"))
    from scipy import signal  # ~0.4 s to import: not at every CLI start (commands/figures.py)

    f, pxx = signal.welch(xd, fs=1 / dtc, nperseg=2048)
    t.add(S.PSD_WELCH, f[1:], pxx[1:], panel="d")
    t.add(S.PSD_THEORY, f[1:], lor.psd(f[1:]), panel="d")
    return t


def _fig7(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    s_grid = np.linspace(5.0, 110.0, 106)
    mc_grid = {2.0: [20.0, 40.0, 60.0, 80.0], 1.5: [30.0, 45.0, 60.0, 80.0],
               1.0: [45.0, 60.0, 80.0, 100.0]}
    if cfg.quick:
        mc_grid = {2.0: [40.0, 80.0], 1.5: [45.0, 80.0], 1.0: [60.0, 100.0]}
    for ratio, sig in mc_grid.items():
        panel = f"D_t = {ratio:g} R_d"
        pitch = ratio * RD
        t.add(S.EQ6, s_grid, analytic.p_fail(s_grid, RD, pitch), panel=panel)
        base = preset("sec5.2-blwgn", track_pitch=pitch)
        for s in sig:
            t.add_mc(S.LIM_BLWGN, s, mc.run(base.replace(rms=s, model="lim")), panel=panel)
            # exact LIM (4 windows of 1 s: 15 s a point at σ = 45 µrad, ~100 s at 80 µrad on 2
            # loaded cores — more tracks in the product): --quick only at σ = 45, D_t = 1.5 R_d
            if not cfg.quick or (ratio == 1.5 and s == 45.0):
                t.add(S.EXACT_LIM, s, exact_lim(base.replace(rms=s, model="lim"), mc), panel=panel)
            t.add_mc(S.NLPM_BLWGN, s, mc.run(base.replace(rms=s, model="nlpm")), panel=panel)
            if ratio == 1.5:
                sc = preset("sec5.2-lorentz", rms=s)
                t.add_mc(S.NLPM_LORENTZ, s, mc.run(sc), panel=panel)
    return t


def _fcut_grid(cfg, kind):
    if kind == "53":
        return ([0.05, 0.125, 0.25, 0.5, 1.0] if cfg.quick else
                [0.025, 0.05, 0.08, 0.125, 0.18, 0.25, 0.35, 0.5, 0.7, 1.0])
    return ([0.125, 0.4, 0.8] if cfg.quick else
            [0.05, 0.125, 0.25, 0.4, 0.6, 0.8, 1.0, 1.4, 2.0])


def _analytic_fcut(t, lsd, f, panel="", t_ints=(1.0, 2.0), asymptote=True):
    """Analytic (σ up to f_crit, Eq. 15) and the window-product asymptotes vs f_cut."""
    f_crit = float(analytic.critical_frequency(GAMMA, RD))
    sig = np.sqrt(2 * lsd**2 * np.minimum(f, f_crit))  # Eq. 15, two-sided level
    t.add(S.ANALYTIC_FCRIT, f, analytic.p_fail(sig, RD, 203.0), panel=panel)
    if asymptote:
        for ti in t_ints:
            n_w = analytic.n_windows_in_passage(RD, GAMMA, ti)
            sw = np.array([window_mean_sigma(spectra.BLWGN(lsd=lsd, f_cut=fc), ti) for fc in f])
            t.add(S.window_product(n_w, ti), f,
                  analytic.window_product_p_fail(sw, RD, 203.0, GAMMA, ti), panel=panel)


def _fig8(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    f = np.geomspace(0.01, 1.0, 61)
    _analytic_fcut(t, LSD_53, f)
    base = preset("sec5.3")
    fs = _fcut_grid(cfg, "53")
    for ti in (1.0, 2.0):
        for fc in fs:
            sc = base.replace(f_cut=fc, integration_time=ti)
            t.add_mc(S.lim(ti), fc, mc.run(sc.replace(model="lim")))
            if _nlpm_affordable(cfg, fc, ti):
                t.add_mc(S.nlpm(1, ti), fc, mc.run(sc.replace(model="nlpm")))
    hs = [x for x in fs if x <= 0.25] if cfg.quick else fs
    for fc in hs:
        t.add_mc(S.HSM_1DOF, fc, mc.run(base.replace(f_cut=fc, model="hsm")))
    # exact LIM with correlated windows (Sec. 4.2), up to f_ny: 2 windows (2 s) are cheap, so a
    # fine grid; 4 windows (1 s) take 15–60 s a point: the MC points only (--quick: 50 mHz only)
    for ti in (1.0, 2.0):
        f_ny = float(analytic.nyquist_frequency(ti))
        xs = [x for x in fs if x <= f_ny * (1 + 1e-9)]
        if ti == 2.0:
            xs = sorted(set(xs) | set(np.round(np.geomspace(0.01, f_ny, 9), 6)))
        elif cfg.quick:
            xs = [x for x in xs if x <= 0.05 + 1e-9][:1]
        for fc in xs:
            sc = base.replace(f_cut=float(fc), integration_time=ti, model="lim")
            t.add(S.exact_lim(ti), fc, exact_lim(sc, mc))
    _marks(t, [1.0, 2.0])
    return t


def _nlpm_affordable(cfg, f_cut, t_int, dof=1):
    """--quick: the NLPM/HSM cost grows steeply with f_cut; keep the cheap points only."""
    if not cfg.quick:
        return True
    return f_cut <= (0.5 if (t_int == 1.0 and dof == 1) else 0.25)


def _marks(t, t_ints, panel="mark"):
    t.add(S.F_CRIT, [float(analytic.critical_frequency(GAMMA, RD))] * 2, [0.0, 1.0], panel=panel)
    for ti in t_ints:
        fn = float(analytic.nyquist_frequency(ti))
        t.add(S.f_ny(ti), [fn, fn], [0.0, 1.0], panel=panel)


def _fig9(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    f = np.geomspace(0.01, 1.0, 61)
    _analytic_fcut(t, LSD_53, f, asymptote=False)
    base = preset("sec5.3")
    fs = _fcut_grid(cfg, "53")
    for ti in ((1.0,) if cfg.quick else (1.0, 2.0)):
        for fc in fs:
            sc = base.replace(f_cut=fc, integration_time=ti, model="nlpm")
            if _nlpm_affordable(cfg, fc, ti):
                t.add_mc(S.nlpm(1, ti), fc, mc.run(sc))
            if _nlpm_affordable(cfg, fc, ti, dof=2):
                t.add_mc(S.nlpm(2, ti), fc, mc.run(sc.replace(dof=2)))
    hs = [x for x in fs if x <= 0.25] if cfg.quick else fs
    for fc in hs:
        t.add_mc(S.HSM_1DOF, fc, mc.run(base.replace(f_cut=fc, model="hsm")))
    _marks(t, [1.0, 2.0])
    return t


def _fig10(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    f = np.linspace(0.02, 2.0, 100)
    fs = _fcut_grid(cfg, "54")
    t_ints = (1.0,) if cfg.quick else (1.0, 2.0)
    # --quick: only the series of the f_min claims (2-dof in a, 1-dof in b), 500 trials
    n_q = QUICK_TRIALS_FIG10 if cfg.quick else None
    for panel, lsd in (("a", 150.0), ("b", 300.0)):
        _analytic_fcut(t, lsd, f, panel=panel, t_ints=t_ints)
        base = preset("sec5.4-150" if lsd == 150 else "sec5.4-300")
        for ti in t_ints:
            for fc in fs:
                sc = base.replace(f_cut=fc, integration_time=ti, model="nlpm")
                for dof in (1, 2):
                    if cfg.quick and dof != (2 if panel == "a" else 1):
                        continue
                    t.add_mc(S.nlpm(dof, ti), fc, mc.run(sc.replace(dof=dof), n_q),
                             panel=panel)
                t.add_mc(S.lim(ti), fc, mc.run(sc.replace(model="lim", dof=1), n_q),
                         panel=panel)
        hs = [x for x in fs if x <= 0.4] if cfg.quick else fs
        for fc in hs:
            t.add_mc(S.HSM_1DOF, fc, mc.run(base.replace(f_cut=fc, model="hsm", dof=1), n_q),
                     panel=panel)
        for dof in (1, 2):
            fm = analytic.f_min(lsd, 2 * RD, dof=dof)
            t.add(S.f_min(dof), [fm, fm], [0.0, 1.0], panel=f"mark-{panel}")
    return t


def _fig11(cfg: Config, mc: MCRunner) -> Table:
    t = Table()
    fs = [0.05, 0.25] if cfg.quick else [0.05, 0.125, 0.25, 0.5, 0.7, 1.0]
    for mode in ("fixed_ecrit", "fixed_rd"):
        base = preset("sec5.3", detection_mode=mode, reference_integration_time=2.0)
        for ti in (1.0, 2.0):
            for fc in fs:
                sc = base.replace(f_cut=fc, integration_time=ti)
                if mode == "fixed_rd":
                    sc = sc.replace(reference_integration_time=None)
                t.add_mc(S.nlpm_at(ti), fc, mc.run(sc), panel=mode)
    rd1 = analytic.detection_radius_at_fixed_energy(RD, RD, GAMMA, 2.0, 1.0)
    t.add(S.RD_FIXED_ECRIT, [0.0], [rd1], panel="radius")
    return t


BUILDERS: dict[int, Callable[[Config, MCRunner], Table]] = {
    1: _fig1, 2: _fig2, 3: _fig3, 4: _fig4, 5: _fig5, 6: _fig6, 7: _fig7, 8: _fig8, 9: _fig9,
    10: _fig10, 11: _fig11,
}


def build_figure(n: int, cfg: Config, mc: MCRunner) -> Table:
    """The data table of figure ``n``."""
    return BUILDERS[n](cfg, mc)
