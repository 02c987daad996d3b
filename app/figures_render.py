"""Render the reproduction figures (PNG) from the CSVs that ``linkacq figures`` writes.

    python -m app.figures_render DIR [N ...]

reads ``DIR/figN.csv`` (tidy tables of :mod:`linkacq.figures`) and writes ``DIR/figN.png`` with
HoloViews on the matplotlib backend.  The element builders of :mod:`app.plots` are reused
(``sweep_overlay`` for the analytic P_fail curves, ``mc_overlay`` for Monte Carlo points with
their 95 % intervals, ``beam_overlay`` for the intensity map with the windows' R_d(n),
``psd_overlay`` / ``acf_overlay`` for the spectrum panels); what they do not cover (several
coloured MC series, line profiles, scan patterns) is built here.  Nothing is computed here
beyond arranging the CSV data: every number comes from :mod:`linkacq.figures`.
"""

from __future__ import annotations

import math
import os
import sys

import holoviews as hv
import numpy as np

from app import plots
from app.curves import P_FLOOR, ViewData
from linkacq.figures import FIGURES, Table
from linkacq.figures import series as S

hv.extension("matplotlib", logo=False)

#: Colours (Tol bright) by series prefix, in the paper's colour words where it has them.
BLUE, RED, GREEN, BLACK, GREY, PURPLE, YELLOW, CYAN = ("#4477AA", "#EE6677", "#228833", "#000000",
                                                       "#888888", "#AA3377", "#CCBB44", "#66CCEE")
FIG_SIZE = 220


def _color(name: str) -> str:
    n = name.lower()
    if n.startswith("exact lim"):
        return BLUE if "1 s" in n else (RED if "2 s" in n else PURPLE)
    if "2 dof" in n or "2-dof" in n:
        return BLUE if "1 s" in n or "hsm" in n else RED
    if n.startswith(("hsm", "mc hsm 1")) or "analytic" in n or "uncorrelated" in n:
        return BLACK
    if "1/f" in n:
        return GREEN
    if "2 s" in n or S.TRACKS_2 in n or "approximation" in n:
        return RED
    if "1 s" in n or S.TRACKS_8 in n or "lim" in n:
        return BLUE
    if "nlpm" in n:
        return RED
    if "exact" in n:
        return PURPLE
    if "drift" in n:
        return BLUE
    return GREY


def _dashed(name: str) -> bool:
    n = name.lower()
    return any(s in n for s in ("drift", "approximation", "window product", "uncorrelated",
                                 "exact lim"))


def _recolor(overlay):
    """Colour the Curves of a :func:`app.plots.sweep_overlay` by their legend names."""
    def style(el):
        lab = el.label or ""
        return el.opts(color=_color(lab), linestyle="--" if _dashed(lab) else "-",
                       linewidth=1.8, backend="matplotlib")
    return overlay.map(style, hv.Curve)


def _sweep(t: Table, view: str, names, panel=None, x_label="", vlines=None, hlines=None):
    vd = ViewData(view=view, x_label=x_label, y_label="P_fail")
    for name in names:
        d = t.get(name, panel)
        if d["x"].size:
            vd.curves[name] = (d["x"], d["y"])
    vd.vlines.update(vlines or {})
    vd.hlines.update(hlines or {})
    return _recolor(plots.sweep_overlay(vd, backend="matplotlib"))


MARKERS = {"lim": "^", "nlpm-1dof": "v", "nlpm-2dof": "D", "nlpm": "v", "hsm": "o", "mc hsm 1": "D",
           "mc hsm 2": "^"}


def _marker(name):
    n = name.lower()
    for k, m in MARKERS.items():
        if n.startswith(k):
            return m
    return "o"


def _mc(t: Table, name: str, panel=None, view="fcut"):
    """One MC series via :func:`app.plots.mc_overlay`, relabelled and coloured."""
    d = t.get(name, panel)
    ok = (d["trials"] > 0) & np.isfinite(d["y"])
    pts = [dict(x=float(x), p_fail=float(p), ci_low=float(lo), ci_high=float(hi), trials=int(n))
           for x, p, lo, hi, n in zip(d["x"][ok], d["y"][ok], d["y_lo"][ok], d["y_hi"][ok],
                                       d["trials"][ok])]
    if not pts:
        return None
    bars, sc = plots.mc_overlay(view, pts, backend="matplotlib")
    c = _color(name)
    return hv.Overlay([bars.relabel("").opts(color=c, backend="matplotlib"),
                       sc.relabel(name).opts(color=c, marker=_marker(name), s=36,
                                             backend="matplotlib")])


#: Multi-panel figures: per-panel size and aspect (width/height) so that a row of panels is not
#: squashed flat, and the legend outside the axes (it covered the Monte Carlo points).
PANEL_SIZE, PANEL_ASPECT = 170, 1.15
LEGEND_FONT = {"legend": 5.5, "title": 8, "labels": 7, "ticks": 6}


def _box_aspect(plot, element):
    """Hook: a fixed axes box (height/width = 1/PANEL_ASPECT).  HoloViews' numeric ``aspect``
    becomes a *data* aspect computed from the linear span of log axes (≈ 9.5 for the P_fail
    panels), which squashed the multi-panel plots flat."""
    ax = plot.handles["axis"]
    ax.set_aspect("auto")
    ax.set_box_aspect(1.0 / PANEL_ASPECT)


def _hide_operating_point(plot, element):
    """Hook: no legend entry for the (empty) operating point of app.plots.sweep_overlay."""
    leg = plot.handles["axis"].get_legend()
    if leg is None:
        return
    handles, labels = plot.handles["axis"].get_legend_handles_labels()
    keep = [(h, lab) for h, lab in zip(handles, labels) if lab and lab != "operating point"]
    if keep and len(keep) < len(labels):
        plot.handles["axis"].legend(*zip(*keep), loc="upper center", bbox_to_anchor=(0.5, -0.18),
                                    ncol=2, fontsize=LEGEND_FONT["legend"], frameon=False)


def _compose(base, layers, title, logx=False, logy=True, legend="bottom_left", ylim=None,
             panel=False):
    ov = base
    for layer in layers:
        if layer is not None:
            ov = ov * layer
    opts = dict(title=title, logx=logx, logy=logy, show_grid=True, legend_position=legend,
                fig_size=FIG_SIZE, aspect=1.3, fontsize={"legend": 6, "title": 9, "labels": 8, "ticks": 7})
    if panel:  # one panel of a multi-panel figure: legend below the axes, small font
        opts.update(fig_size=PANEL_SIZE, legend_position="bottom", legend_cols=2,
                    fontsize=LEGEND_FONT, hooks=[_box_aspect, _hide_operating_point])
        opts.pop("aspect")
        if ylim is None:  # from the points, not from the analytic curve's 1e-10 floor
            ys = [v for layer in layers if layer is not None
                  for el in layer.traverse(lambda e: e, [hv.Scatter])
                  for v in np.asarray(el.dimension_values(1), float) if v > 0]
            if ys and logy:
                opts["ylim"] = (max(min(ys) / 30.0, 1e-9), 1.0)
    if ylim:
        opts["ylim"] = ylim
    return ov.opts(**opts, backend="matplotlib")


def _mark_x(t, name, panel):
    d = t.get(name, panel)
    return float(d["x"][0]) if d["x"].size else math.nan


# ------------------------------------------------------------------------------------------
def fig1(t: Table):
    a = t.get(S.INTENSITY, "a", sort=False)
    xs, ys = np.unique(a["x"]), np.unique(a["y"])
    img = a["z"].reshape(xs.size, ys.size)  # rows x, columns y (meshgrid 'ij')
    b = t.get(S.RD_N, "b")
    y_int = float(t.get(S.INTEGRATION_PATH, "a")["y"].max())
    edges = list(np.arange(0, 6) * y_int)
    stair_y = np.repeat(np.arange(0, 7) * y_int, 2)[1:-1]
    stair_x = np.repeat(b["y"], 2)
    vd = ViewData(view="beam", x_label="along track y [R_d]", y_label="lateral x [R_d]")
    vd.extra = {"image": (ys, xs, img), "window_edges": edges}
    vd.curves["+R_d(n)"] = (stair_y, stair_x)
    vd.curves["−R_d(n)"] = (stair_y, -stair_x)
    beam = plots.beam_overlay(vd, backend="matplotlib")
    path = t.get(S.INTEGRATION_PATH, "a")
    arrow = hv.Curve((path["y"], path["x"]), label="integration path (x = R_d)").opts(
        color=RED, linewidth=3)
    target = hv.Points(([0.0], [1.0]), label="receiving SC").opts(color="white", s=60,
                                                                    edgecolor="black")
    left = (beam * arrow * target).opts(title="(a) intensity I/I₀, windows and ±R_d(n)",
                                        fig_size=FIG_SIZE, legend_position="bottom_right")
    c = t.get(S.RD_N_FINE, "c")
    circ = t.get(S.CIRCLE, "c")
    fine = (hv.Curve((c["x"], c["y"]), label=S.RD_N_FINE)
            .opts(color=YELLOW, linewidth=2)
            * hv.Curve((circ["x"], circ["y"]), label="circle of radius R_d (HSM)")
            .opts(color=BLACK, linestyle=":"))
    left = (left * fine).opts(legend_position="bottom_right")
    right = hv.Curve((b["x"], b["y"]), "window n", "R_d(n)/R_d", label="y_int = w/2 (M1)").opts(
        color=BLUE, marker="o", title=f"(b) R_d(n): R_d(2) = {b['y'][1]:.4f} R_d",
        fig_size=FIG_SIZE, show_grid=True)
    return hv.Layout([left, right]).cols(2)


def fig2(t: Table):
    names = [S.TRACKS_2, S.TRACKS_8, S.DRIFT_OUT, S.DRIFT_IN]
    base = _sweep(t, "rms", names, x_label="jitter RMS σ [µrad]", hlines={"0.27 %": 0.0027})
    return _compose(base, [], "P_fail vs σ, D_t = 0.8 R_d (R_d = 135 µrad)", legend="bottom_right")


def fig3(t: Table):
    panels = []
    for row in t.panels():
        layers = []
        for name in t.series_names(row):
            if name.startswith("track"):
                d = t.get(name, row)
                layers.append(hv.Curve((d["x"], d["y"]), "r", "I/I₀").opts(color=BLUE))
        peaks = np.unique(t.get(S.PEAK, row)["x"])
        edges = np.unique(t.get(S.DETECTION_RADIUS, row)["x"])
        for p in peaks:
            layers.append(hv.VLine(p).opts(color=BLACK, linewidth=1.2))
        for e in edges:
            layers.append(hv.VLine(e).opts(color=GREY, linewidth=0.8, linestyle="--"))
        # overlap (green) / gap (red) between tracks 0 and +1
        d = float(np.median(np.diff(peaks)))
        rd = float(edges.max() - peaks.max())
        lo, hi = sorted((d - rd, rd))
        color = GREEN if rd > d - rd else RED
        layers.append(hv.VSpan(lo, hi).opts(facecolor=color, alpha=0.35))
        panels.append(hv.Overlay(layers).opts(title=f"{row}: overlap 2R_d − D_t' = "
                                              f"{2 * rd - d:.1f} µrad", fig_size=FIG_SIZE,
                                              aspect=3, xlabel="radial position [µrad]"))
    return hv.Layout(panels).cols(1)


def fig4(t: Table):
    names = [S.P_UC, S.HEURISTIC,
             S.AR1_CHAIN]
    base = _sweep(t, "gamma", names, x_label="scan speed γ [µrad/s]",
                  vlines={"γ_min": _mark_x(t, S.GAMMA_MIN, "mark")})
    return _compose(base, [_mc(t, S.MC_HSM_1DOF, view="gamma"),
                           _mc(t, S.MC_HSM_2DOF, view="gamma")],
                    "M2, Lorentzian f_r = 1 Hz, HSM", logx=True)


def fig5(t: Table):
    a = []
    for name, style in ((S.LOW_JITTER, "--"), (S.HIGH_JITTER, "-")):
        d = t.get(S.sc_offset(name), "a")
        a.append(hv.Curve((d["x"], d["y"]), "t [s]", "SC offset from track [µrad]",
                          label=name).opts(color=BLUE, linestyle=style))
    r = t.get(S.WINDOW_RADII, "a")
    for x, rad in zip(r["x"], r["y"]):
        a.append(hv.Curve(([x - 0.5, x + 0.5], [rad, rad]), "t [s]", "SC offset from track [µrad]"
                          ).opts(color=RED, linewidth=2.5))
    for e in (-1.0, 0.0, 1.0):
        a.append(hv.VLine(e).opts(color=GREY, linestyle=":"))
    lo = t.get("window energy / E_crit, low-frequency jitter", "a-energy")
    hi = t.get("window energy / E_crit, with high-frequency jitter", "a-energy")
    title = ("(a) 4 windows (red: R_d(n)); windows detecting: low "
             f"{int(np.sum(lo['y'] >= 1))}, high {int(np.sum(hi['y'] >= 1))}")
    pa = hv.Overlay(a).opts(title=title, fig_size=FIG_SIZE, legend_position="top_left",
                            fontsize={"title": 8})
    b = []
    for name in t.series_names("b"):
        d = t.get(name, "b")
        b.append(hv.Curve((d["x"], d["y"]), "along-track y [µrad]", "beam offset [µrad]",
                          label=name).opts(color=BLUE if "= 1" in name else GREY))
    rd = float(t.get(S.beam_path(1), "b")["x"].max())
    b.append(hv.Points(([0.0], [0.0]), label="SC").opts(color=BLACK, s=50))
    b.append(hv.HSpan(-rd, rd).opts(facecolor=GREEN, alpha=0.15))
    pb = hv.Overlay(b).opts(title="(b) passage region |y| ≤ R_d", fig_size=FIG_SIZE,
                            legend_position="bottom_left")
    fr = t.get(S.SWEEP_FRACTION, "b-fraction")
    pc = (hv.Curve((fr["x"], fr["y"]), "f / f_crit", S.SWEEP_FRACTION)
          .opts(color=BLUE, marker="o", ms=3) * hv.VLine(1.0).opts(color=RED, linestyle="--")
          ).opts(title="(b') swept for every phase from f = f_crit on", fig_size=FIG_SIZE,
                 show_grid=True)
    return hv.Layout([pa, pb, pc]).cols(3)


def fig6(t: Table):
    pats = []
    for panel, name in (("a", S.PATTERN_BLWGN), ("b", S.PATTERN_LORENTZ)):
        n = t.get(S.NOMINAL_SPIRAL, panel, sort=False)
        j = t.get(name, panel, sort=False)
        pats.append((hv.Path([np.column_stack([n["x"], n["y"]])], ["x", "y"],
                             label="nominal").opts(color=GREY, linewidth=0.6)
                     * hv.Path([np.column_stack([j["x"], j["y"]])], ["x", "y"], label=name)
                     .opts(color=BLUE if panel == "a" else GREEN, linewidth=0.8))
                    .opts(title=f"({panel}) {name}", aspect="equal", fig_size=FIG_SIZE,
                          legend_position="top_right", xlabel="x [µrad]", ylabel="y [µrad]"))
    lz = t.get(S.acf_theory(S.LORENTZ), "c")
    tp = _mark_x(t, S.T_PASS, "c")
    # (app.plots.acf_overlay draws a log-τ view; here the paper's linear τ with the T_pass band)
    layers = [hv.Curve((lz["x"], lz["y"]), "tau", "rho", label=S.acf_theory(S.LORENTZ))
              .opts(color=GREEN), hv.VSpan(0, tp).opts(facecolor=RED, alpha=0.15),
              hv.VLine(tp).opts(color=RED, linestyle="--")]
    for name, c in ((S.acf_theory(S.BLWGN), BLUE), (S.acf_generated(S.BLWGN), BLUE),
                    (S.acf_generated(S.LORENTZ), GREEN)):
        d = t.get(name, "c")
        el = (hv.Scatter((d["x"], d["y"]), "tau", "rho", label=name).opts(color=c, s=8)
              if "generated" in name else
              hv.Curve((d["x"], d["y"]), "tau", "rho", label=name).opts(color=c))
        layers.append(el)
    pc = hv.Overlay(layers).opts(title="(c) ACFs; red band: T_pass = 4 s", xlabel="τ [s]", ylabel="ρ(τ)",
                                 fig_size=FIG_SIZE, legend_position="top_right", logx=False,
                                 fontsize={"legend": 6, "title": 8})
    th = t.get(S.PSD_THEORY, "d")
    w = t.get(S.PSD_WELCH, "d")
    vd = ViewData(view="spectrum", x_label="f [Hz]", y_label="PSD [µrad²/Hz]")
    vd.curves["PSD S₁(f)"] = (th["x"], th["y"])
    vd.vlines["f_r"] = 0.05
    psd = plots.psd_overlay(vd, backend="matplotlib")
    pd_ = (hv.Curve((w["x"], w["y"]), "f", "psd", label="Welch of the 1/f² pattern")
           .opts(color=GREEN, alpha=0.8) * psd).opts(
        title="(d) PSD of the 1/f² pattern (theory: blue)", fig_size=FIG_SIZE,
        legend_position="bottom_left", logx=True, logy=True, xlabel="f [Hz]",
        ylabel="PSD [µrad²/Hz]")
    return hv.Layout(pats + [pc, pd_]).cols(2)


def fig7(t: Table):
    out = []
    for panel in t.panels():
        base = _sweep(t, "rms", [S.EQ6], panel, x_label="jitter RMS σ [µrad]")
        layers = [_mc(t, n, panel, "rms") for n in (S.LIM_BLWGN, S.NLPM_BLWGN, S.NLPM_LORENTZ)
                  if t.has(n, panel)]
        if t.has(S.EXACT_LIM, panel):
            layers.append(_exact_points(t, S.EXACT_LIM, panel))
        out.append(_compose(base, layers, panel, panel=True))
    return hv.Layout(out).cols(3).opts(fig_inches=(12, 4.6), sublabel_format="",
                                       backend="matplotlib")


def _exact_points(t, name, panel=None):
    """The exact correlated-window LIM: open markers (a dashed line where several points)."""
    d = t.get(name, panel)
    ok = np.isfinite(d["y"]) & (d["y"] > 0)
    if not ok.any():
        return None
    c = _color(name)
    pts = hv.Scatter((d["x"][ok], d["y"][ok]), "x", "p_fail", label=name).opts(
        color="none", edgecolor=c, marker="s", s=40, linewidth=1.4, backend="matplotlib")
    if ok.sum() < 2:
        return pts
    return hv.Curve((d["x"][ok], d["y"][ok]), "x", "p_fail").opts(
        color=c, linestyle="--", linewidth=1.2, backend="matplotlib") * pts


def _fcut_panel(t, panel, title, mc_names, curve_names, logy=True, marks="mark", t_ints=(1, 2),
                multi=False, exact=()):
    vl = {"f_crit": _mark_x(t, S.F_CRIT, marks)} if t.has(S.F_CRIT, marks) else {}
    for ti in t_ints:
        if t.has(S.f_ny(ti), marks):
            vl[f"f_ny {ti} s"] = _mark_x(t, S.f_ny(ti), marks)
    for dof in (1, 2):
        if t.has(S.f_min(dof), marks):
            vl[f"f_min {dof} dof"] = _mark_x(t, S.f_min(dof), marks)
    names = [n for n in curve_names if t.has(n, panel)]
    base = _sweep(t, "fcut", names, panel, x_label="f_cut [Hz]", vlines=vl)
    layers = [_mc(t, n, panel) for n in mc_names if t.has(n, panel)]
    layers += [_exact_points(t, n, panel) for n in exact if t.has(n, panel)]
    ov = _compose(base, layers, title, logx=logy, logy=logy, legend="bottom_left", panel=multi)
    if not logy:
        ov = ov.opts(logy=False, ylim=(0, None), backend="matplotlib")
    return ov


def fig8(t: Table):
    mc = [S.lim(1), S.lim(2), S.nlpm(1, 1), S.nlpm(1, 2), S.HSM_1DOF]
    curves = [S.ANALYTIC_FCRIT, S.window_product(4, 1), S.window_product(2, 2)]
    exact = [n for n in t.series_names() if n.startswith(S.EXACT_LIM)]
    return _fcut_panel(t, None, "M1, LSD 124 µrad/√Hz, fixed R_d", mc, curves, exact=exact)


def fig9(t: Table):
    mc = [S.nlpm(1, 1), S.nlpm(2, 1), S.nlpm(1, 2), S.nlpm(2, 2), S.HSM_1DOF]
    log = _fcut_panel(t, None, "NLPM 1-dof vs 2-dof (log)", mc, [S.ANALYTIC_FCRIT])
    lin = _fcut_panel(t, None, "NLPM 1-dof vs 2-dof (linear, as the paper)", mc,
                      [S.ANALYTIC_FCRIT], logy=False)
    return hv.Layout([lin, log]).cols(2)


def fig10(t: Table):
    out = []
    for panel, lsd in (("a", 150), ("b", 300)):
        mc = [n for n in t.series_names(panel) if t.get(n, panel)["trials"].max() > 0]
        curves = [n for n in t.series_names(panel) if n.startswith(("analytic", "window"))]
        out.append(_fcut_panel(t, panel, f"({panel}) LSD {lsd} µrad/√Hz", mc, curves,
                               marks=f"mark-{panel}", multi=True)
                   .opts(logx=False, backend="matplotlib"))
    return hv.Layout(out).cols(2).opts(fig_inches=(10, 5.2), sublabel_format="",
                                       backend="matplotlib")


def fig11(t: Table):
    out = []
    for mode in ("fixed_ecrit", "fixed_rd"):
        names = [n for n in t.series_names(mode)]
        layers = [_mc(t, n, mode) for n in names]
        layers = [x for x in layers if x is not None]
        if not layers:
            continue
        ov = layers[0]
        for x in layers[1:]:
            ov = ov * x
        out.append(ov.opts(title=f"NLPM, {mode.replace('_', ' ')}", logx=True, logy=True,
                           show_grid=True, fig_size=FIG_SIZE, xlabel="f_cut [Hz]",
                           ylabel="P_fail", legend_position="bottom_left"))
    return hv.Layout(out).cols(2)


RENDERERS = {1: fig1, 2: fig2, 3: fig3, 4: fig4, 5: fig5, 6: fig6, 7: fig7, 8: fig8, 9: fig9,
             10: fig10, 11: fig11}


def render(out_dir: str, numbers=None) -> list[str]:
    """Render ``figN.png`` for every ``figN.csv`` in ``out_dir``; return the problems."""
    problems = []
    for n in numbers or RENDERERS:
        csv_path = os.path.join(out_dir, f"fig{n}.csv")
        if not os.path.exists(csv_path):
            continue
        try:
            obj = RENDERERS[n](Table.from_csv(csv_path))
            obj = obj.opts(title=f"Fig. {n}: {FIGURES[n].title}", backend="matplotlib") \
                if isinstance(obj, hv.Layout) else obj
            hv.save(obj, os.path.join(out_dir, f"fig{n}.png"), fmt="png", backend="matplotlib",
                    dpi=110)
        except Exception as exc:  # keep rendering the others; the CLI reports the failure
            problems.append(f"fig{n}: {type(exc).__name__}: {exc}")
    return problems


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        print("usage: python -m app.figures_render DIR [N ...]", file=sys.stderr)
        return 2
    problems = render(argv[0], [int(a) for a in argv[1:]] or None)
    for p in problems:
        print(p, file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
