"""The key-number card: the answer (P_fail for the selected model and dof, from the best
estimate, and the verdict), then the time scales, detection geometry, jitter, tolerances and
acquisition time, in words with units (no physics here: the numbers come from
:func:`linkacq.analytic.scales` and the Monte Carlo).
"""

from __future__ import annotations

from linkacq.analytic import SCALES_UNITS, undefined_note

from app import safe
from app.controls import CHOICE_LABELS, sci as _sci

__all__ = ["CARD_GROUPS", "CARD_INLINE", "answer_rows", "card_html", "mc_verdict"]

#: The key-number card: groups of (key of linkacq.analytic.scales, what it is in words).
#: Every key of scales() is in one group (tests/test_app_state.py checks it), so no internal
#: key is shown as such; units come from SCALES_UNITS.
CARD_GROUPS = {
    "Time scales": [
        ("T_rev", "revolution time at σ_uc, T_rev (Eq. 8)"),
        ("T_pass", "passage time over the detection circle, T_pass = 2R_d/γ"),
        ("f_crit", "critical jitter frequency f_crit (Eq. 12)"),
        ("f_ny", "Nyquist frequency of the windows, 1/(2T_int)"),
        ("gamma_min", "scan speed for uncorrelated tracks, γ_min"),
        ("rho_T_rev", "jitter correlation between tracks, ρ(T_rev)"),
    ],
    "Detection and geometry": [
        ("detection_radius", "detection radius of the first window, R_d(1)"),
        ("rd2", "detection radius of the second window, R_d(2) (Eq. 2)"),
        ("n_windows", "integration windows per passage"),
        ("window_radii", "detection radii of the first windows, R_d(1…4)"),
        ("effective_pitch", "effective track pitch D_t' = D_t + drift (Eq. 7)"),
        ("overlap", "overlap of neighbouring tracks, 2R_d − D_t"),
        ("overlap_effective", "overlap with drift, 2R_d − D_t'"),
        ("radial_velocity", "radial drift velocity v_r"),
        ("n_tracks", "tracks in the product of Eq. 5, 2N (0: all, Poisson-summed)"),
    ],
    "Jitter": [
        ("jitter_rms_axis", "jitter RMS per axis, whole spectrum"),
        ("jitter_rms_total", "jitter RMS over the degrees of freedom"),
        ("sigma_f_crit", "jitter RMS up to f_crit, σ (Eq. 15)"),
        ("p_fail_window_asymptote", "P_fail with uncorrelated windows (Sec. 4.2)"),
        ("p_fail_track_correlated", "P_fail with correlated tracks, P_uc[1 − ρ] (heuristic)"),
    ],
    "Tolerances at the required P_fail": [
        ("tolerable_sigma", "largest jitter RMS σ"),
        ("tolerable_drift_per_rev", "largest drift per revolution at σ"),
        ("tolerable_radial_velocity", "largest radial drift velocity at σ"),
        ("tolerable_pitch", "largest track pitch at σ"),
    ],
    "Acquisition time": [
        ("mean_acquisition_time", "mean time to reach the target without misses, "
                                  "2πσ_uc²/(γD_t') (the Acquisition time view adds misses "
                                  "and re-scans)"),
    ],
}
#: scales() keys shown inside another row (gamma_min_method with γ_min) or in the answer.
CARD_INLINE = {"gamma_min_method", "p_fail", "target_p_fail", "verdict"}


def card_html(sc, scales: dict, op: dict | None, mc_unavailable: str | None, *,
              status: str | None = None, error: str | None = None) -> str:
    """The card's HTML (escaped text only) for scenario ``sc``, its ``scales`` and the Monte
    Carlo operating point ``op`` (None while it has none)."""
    groups: dict[str, list] = {"Answer": []}
    answer = groups["Answer"]
    if status:
        answer.append(("status", "status", status))
    elif error:
        answer.append(("error", "not computed", error))
    answer += answer_rows(sc, scales, op, mc_unavailable)
    for title, items in CARD_GROUPS.items():
        rows = groups.setdefault(title, [])
        for key, words in items:
            if key not in scales:
                continue
            v = scales[key]
            text = undefined_note(key, v) or _sci(v, SCALES_UNITS.get(key, ""))
            if key == "gamma_min" and scales.get("gamma_min_method"):
                text += f" ({scales['gamma_min_method']})"
            rows.append((key, words, text))
    html = []
    for title, rows in groups.items():
        if not rows:
            continue
        html.append(f"<tr><th colspan='2'>{safe.text(title)}</th></tr>")
        html += [f"<tr><td>{safe.text(words)}</td><td class='v' data-key='{safe.text(key)}'>"
                 f"{safe.text(text)}</td></tr>" for key, words, text in rows]
    return ("<table style='border-collapse:collapse;font-size:0.92em'>" + "".join(html)
            + "</table><style>td{padding:2px 12px;border-bottom:1px solid #eee}"
            "th{text-align:left;padding:8px 12px 2px;color:#335}</style>")


def answer_rows(sc, s: dict, op: dict | None, mc_unavailable: str | None
                ) -> list[tuple[str, str, str]]:
    """P_fail for the selected detection model and dof: the Monte Carlo of this model with
    its interval as soon as it has trials, else the analytic estimate labelled as such; the
    verdict says which estimate it used."""
    model = f"{CHOICE_LABELS['model'].get(sc.model, sc.model)}, {sc.dof} dof"
    rows = [("target_p_fail", "required P_fail", _sci(sc.target_p_fail))]
    analytic_text = _sci(s.get("p_fail"))
    if op and op.get("inside"):  # as linkacq.mc.MCResult: failures / inside
        mc_text = (f"{_sci(op['p_fail'])} [95 %: {_sci(op['ci_low'])} – {_sci(op['ci_high'])}]"
                   f", {op['failures']} failures in {op['inside']} trials inside the scan"
                   + (f"; {op['outside']} of {op['trials']} targets outside the scan "
                      f"({100 * op['p_outside']:.3g} %)" if op["outside"] else ""))
        rows.insert(0, ("p_fail_mc", f"P_fail, {model}: Monte Carlo so far", mc_text))
        rows.append(("p_fail", "P_fail, analytic estimate (Eq. 6 at σ up to f_crit, "
                               "radial jitter, window-independent)", analytic_text))
        rows.append(("verdict_mc", "verdict (from the Monte Carlo)", mc_verdict(op, sc)))
        rows.append(("verdict", "analytic verdict, and what would meet the requirement",
                     s.get("verdict", "")))
    else:
        rows.insert(0, ("p_fail", f"P_fail, {model}: analytic estimate (Eq. 6 at σ up to "
                                  "f_crit; the Monte Carlo of this model is "
                                  f"{mc_unavailable or 'running'})", analytic_text))
        rows.append(("verdict", "verdict (from the analytic estimate)", s.get("verdict", "")))
    return rows


def mc_verdict(op: dict, sc) -> str:
    """Whether the Monte Carlo's 95 % interval lies below, above or across the requirement."""
    req = sc.target_p_fail
    if op["ci_high"] <= req:
        return (f"meets the requirement: P_fail ≤ {_sci(op['ci_high'])} (95 % upper bound) ≤ "
                f"{_sci(req)}")
    if op["ci_low"] > req:
        return (f"misses the requirement: P_fail ≥ {_sci(op['ci_low'])} (95 % lower bound) > "
                f"{_sci(req)}")
    return (f"not decided yet: the 95 % interval {_sci(op['ci_low'])} – {_sci(op['ci_high'])} "
            f"contains the requirement {_sci(req)}; more trials decide")
