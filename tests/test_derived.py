"""One definition of each derived quantity (issue 13 part 6): the windows per passage J, the
window radii R_d(n), the operating R_d at T_int (fixed-E_crit mode), f_crit, T_rev and the arc
length are the same numbers in the analytic model, every simulator, the cost model and the
dashboard.  Expected values are derived here from the paper's formulas, not read from the code.
"""

import math

import numpy as np
import pytest

from app import curves, geometry
from linkacq import analytic, cost, detection, mc, rare, reference
from linkacq.scan import Spiral
from linkacq.scenario import Scenario, preset

# M1: T_pass = 2 R_d / γ = 2·135/67.5 = 4 s
_M1_J = [(1.0, 2), (2.0, 1), (0.8, 2), (0.5, 4), (100.0, 1)]  # 4/(2·0.8) = 2.5 rounds to even


@pytest.mark.parametrize("t_int, j", _M1_J)
def test_windows_per_side_of_m1(t_int, j):
    assert analytic.windows_per_side(135.0, 67.5, t_int) == j
    assert analytic.n_windows_in_passage(135.0, 67.5, t_int) == 2 * j


def _rd_at_fixed_energy(rd, w, gamma, t_ref, t_int):
    """Eq. 1 at T_ref and T_int with the same E_crit: exp(−2R²/w²) erf(√2 γT/w) is constant."""
    e = lambda t: math.erf(math.sqrt(2.0) * gamma * t / w)  # noqa: E731
    return math.sqrt(rd * rd + 0.5 * w * w * math.log(e(t_int) / e(t_ref)))


#: fixed-E_crit scenarios whose operating R_d at T_int gives another J than the input R_d
ECRIT = {
    "short": dict(detection_mode="fixed_ecrit", reference_integration_time=1.0,
                  integration_time=0.4, model="lim", psd_shape="none", sigma_uc=300.0),
    "long": dict(detection_mode="fixed_ecrit", reference_integration_time=0.5,
                 integration_time=1.6, model="lim", psd_shape="none", sigma_uc=300.0,
                 beam_waist=200.0),
}


@pytest.mark.parametrize("name", sorted(ECRIT))
def test_every_user_takes_the_operating_radius_and_its_j(name):
    sc = Scenario(**ECRIT[name])
    rd_eff = _rd_at_fixed_energy(135.0, sc.waist, 67.5, sc.reference_time, sc.integration_time)
    assert analytic.operating_radius(sc) == pytest.approx(rd_eff, rel=1e-12)
    assert detection.detection_thresholds(sc).detection_radius == analytic.operating_radius(sc)
    j = max(1, round((2.0 * rd_eff / 67.5) / (2.0 * sc.integration_time)))
    j_nominal = max(1, round((2.0 * 135.0 / 67.5) / (2.0 * sc.integration_time)))
    assert j != j_nominal  # the scenario tells the two radii apart
    assert analytic.scenario_windows_per_side(sc) == j
    assert mc.plan_for(sc).lim_side == j
    assert rare.passage_layout(sc).j_side == j
    assert reference.ReferenceSimulator(sc).n_side == j
    assert cost._windows_per_side(sc) == j
    assert cost._scenario_windows(sc)[0] == 2 * j
    assert analytic.scales(sc)["n_windows"] == 2 * j
    # the geometry view used the input R_d for J (10 windows instead of 8 for "short")
    g = geometry.realisation(sc, seed=3, max_points=4000)
    assert len(g["windows"]) == 2 * j
    cx, cy = g["circle"]
    assert np.hypot(cx - g["target"][0], cy - g["target"][1]) == pytest.approx(rd_eff, rel=1e-9)


@pytest.mark.parametrize("sc", [preset("M1"), preset("M2"), Scenario(**ECRIT["short"]),
                                Scenario(**ECRIT["long"])], ids=["M1", "M2", "short", "long"])
def test_dashboard_window_radii_are_the_engines(sc):
    plan = mc.plan_for(sc)
    j = plan.lim_side
    orders = detection.lim_window_orders(j)
    engine = {int(n): r for n, r in zip(orders, plan.lim_radii)}
    app = curves.window_radius_list(sc)
    assert app.tolist() == [engine[n] for n in range(1, j + 1)]  # the same numbers, not close
    paired = curves.all_window_radii(sc)
    assert paired.size == 2 * j and sorted(paired.tolist()) == sorted(plan.lim_radii.tolist())


def test_dashboard_gamma_view_uses_eq8_and_eq12():
    sc = preset("M2")
    vd = curves.gamma_data(sc)
    g, p_uc = vd.curves["uncorrelated limit (Eq. 6)"]
    i = len(g) // 2
    f_crit = g[i] / (4.0 * 25.0)  # Eq. 12
    sigma = float(sc.spectrum().rms(f_crit))  # Eq. 15
    assert p_uc[i] == pytest.approx(float(analytic.p_fail(sigma, 25.0, 48.0)), rel=1e-9)
    t_rev = math.sqrt(math.pi / 2.0) * 291.0 * 2.0 * math.pi / g[i]  # Eq. 8
    rho = float(sc.spectrum().autocorrelation(t_rev))
    _, p_c = vd.curves[curves.HEURISTIC_TRACKS]
    assert p_c[i] == pytest.approx(p_uc[i] * (1.0 - rho), rel=1e-9)


def test_geometry_view_draws_the_exact_spiral():
    sc = preset("M1")
    g = geometry.realisation(sc, seed=1, max_points=3000)
    x, y = np.asarray(g["x_nom"]), np.asarray(g["y_nom"])
    sp = Spiral.from_scenario(sc)
    # r = D_t θ / 2π with θ from the exact arc length s(θ) = γ t (a/2 (θ√(1+θ²) + asinh θ))
    t = np.arange(3000) * (sp.t_end / 3000)
    a = 203.0 / (2.0 * math.pi)
    th = np.sqrt(2.0 * 67.5 * t / a)
    for _ in range(60):  # Newton on s(θ) − γt
        s = 0.5 * a * (th * np.sqrt(1 + th * th) + np.arcsinh(th))
        th = th - (s - 67.5 * t) / (a * np.sqrt(1 + th * th))
    assert np.allclose(x, a * th * np.cos(th), atol=1e-6)
    assert np.allclose(y, a * th * np.sin(th), atol=1e-6)


def test_share_outside_the_scan():
    # the default R_max = σ_uc sqrt(2 ln 1e6) holds 1 − 1e-6 of the Rayleigh-distributed R
    assert preset("M1").p_outside_scan == pytest.approx(1e-6, rel=1e-9)
    sc = Scenario(scan_radius=1500.0, model="lim", dof=1, psd_shape="blwgn", lsd=50.0)
    assert sc.p_outside_scan == pytest.approx(math.exp(-0.5 * (1500.0 / 872.0) ** 2), rel=1e-15)
    assert rare.passage_layout(sc).p_outside == sc.p_outside_scan
