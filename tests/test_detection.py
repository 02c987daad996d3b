"""Thresholds and the detection models on sampled data."""

import math

import numpy as np
import pytest
from scipy import integrate, special

from linkacq import analytic, detection
from linkacq.scenario import Scenario


def test_fixed_rd_thresholds_match_eq1():
    sc = Scenario()
    thr = detection.detection_thresholds(sc)
    w, g, t = 135.0, 67.5, 1.0
    e = math.exp(-2) * integrate.quad(lambda y: math.exp(-2 * y * y / w**2), 0, g * t)[0] / g
    assert math.isclose(thr.e_crit, e, rel_tol=1e-9)
    assert thr.detection_radius == 135.0
    assert math.isclose(float(thr.window_radius(1)), 135.0, rel_tol=1e-9)


def test_fixed_ecrit_thresholds():
    sc = Scenario(detection_mode="fixed_ecrit", reference_integration_time=2.0)
    thr = detection.detection_thresholds(sc)
    assert math.isclose(thr.e_crit, analytic.critical_energy(135.0, 135.0, 67.5, 2.0))
    assert math.isclose(thr.detection_radius,
                        analytic.detection_radius_at_fixed_energy(135.0, 135.0, 67.5, 2.0, 1.0))
    assert thr.detection_radius < 135.0


def test_nlpm_reach_is_where_a_stationary_beam_just_collects_ecrit():
    thr = detection.detection_thresholds(Scenario())
    d = thr.nlpm_reach
    assert math.isclose(thr.integration_time * math.exp(-2 * d * d / thr.waist**2), thr.e_crit,
                        rel_tol=1e-12)


def test_lim_window_orders():
    assert list(detection.lim_window_orders(2)) == [2, 1, 1, 2]


def _seg_min_bruteforce(px, py, n=200001):
    u = np.linspace(0, 1, n)
    return np.min(np.hypot(px[0] + u * (px[1] - px[0]), py[0] + u * (py[1] - py[0])))


def test_hsm_segment_minimum_is_exact():
    rng = np.random.default_rng(1)
    for _ in range(50):
        px, py = rng.normal(0, 10, 2), rng.normal(0, 10, 2)
        dmin = _seg_min_bruteforce(px, py)
        if dmin < 0.5:
            continue  # brute force is too coarse relative to a tiny minimum
        t = np.array([[0.0, 1.0]])
        hit_lo, _ = detection.hsm_first_contact(px[None], py[None], t, dmin * 0.999)
        hit_hi, tf = detection.hsm_first_contact(px[None], py[None], t, dmin * 1.001)
        assert not hit_lo[0] and hit_hi[0]
        # first-contact time solves |p(t)| = R
        u = tf[0]
        r = math.hypot(px[0] + u * (px[1] - px[0]), py[0] + u * (py[1] - py[0]))
        assert r == pytest.approx(dmin * 1.001, rel=1e-6) or u == 0.0


def test_hsm_straight_pass_first_contact_time():
    # beam moves along y at speed 10 past a target at lateral offset 3; R = 5 → contact at y=-4
    t = np.linspace(0, 2, 3)[None]
    y = -10 + 10 * t
    x = np.full_like(y, 3.0)
    hit, tf = detection.hsm_first_contact(x, y, t, 5.0)
    assert hit[0] and tf[0] == pytest.approx(0.6)


def test_hsm_invalid_steps_are_skipped():
    x = np.array([[10.0, -10.0]])
    y = np.zeros_like(x)
    t = np.array([[0.0, 1.0]])
    assert detection.hsm_first_contact(x, y, t, 1.0)[0][0]
    assert not detection.hsm_first_contact(x, y, t, 1.0, valid=np.array([[False]]))[0][0]


def test_simpson_window_energy_exact_for_cubic_and_converged_for_gaussian_pass():
    m, T = 4, 2.0
    t = np.linspace(0, 3 * T, 3 * m + 1)
    e = detection.window_energies(t**3, m, T)
    exact = [((k + 1) ** 4 - k**4) * T**4 / 4 for k in range(3)]
    assert np.allclose(e, exact)
    # straight pass at R_d, window starting at closest approach: Eq. 1 (M1 numbers)
    w, g, rd = 135.0, 67.5, 135.0
    tt = np.linspace(0, 1.0, m + 1)
    inten = detection.gaussian_intensity(rd**2 + (g * tt) ** 2, w)
    e1 = detection.window_energies(inten, m, 1.0)[0]
    assert e1 == pytest.approx(analytic.critical_energy(rd, w, g, 1.0), rel=1e-4)


def test_nlpm_sampling_converged_for_jittered_path():
    """The engine's steps per window integrate a strongly jittered window to < 1 % of E_crit (a radius change of ≈ 0.3 µrad).

    The path is a sinusoid at f_cut with the per-axis RMS of the jitter on both axes (its speed
    exceeds the RMS speed of band-limited noise by √3), at random offsets and phases.
    """
    from linkacq import mc

    sc = Scenario(psd_shape="blwgn", lsd=150.0, f_cut=0.8, dof=2, model="nlpm")
    plan = mc.plan_for(sc)
    m, T, e_crit = plan.steps_per_window, sc.integration_time, plan.thresholds.e_crit
    amp, f = math.sqrt(2) * plan.sigma, sc.f_cut

    def energy(n, x0, y0, ph):
        tt = np.linspace(0, T, m * n + 1)
        x = x0 + amp * np.sin(2 * math.pi * f * tt + ph)
        y = y0 + 67.5 * tt + amp * np.cos(2 * math.pi * f * tt + 2 * ph)
        inten = detection.gaussian_intensity(x * x + y * y, 135.0)
        return detection.window_energies(inten[None], m * n, T)[0, 0]

    rng = np.random.default_rng(0)
    for x0, y0, ph in zip(rng.uniform(-300, 300, 30), rng.uniform(-300, 300, 30),
                          rng.uniform(0, 6.3, 30)):
        assert abs(energy(1, x0, y0, ph) - energy(64, x0, y0, ph)) < 1e-2 * e_crit


def test_lim_detects():
    x = np.array([[10.0, -200.0]])
    means = np.array([[[0.0, 9.0], [0.0, -150.0]]])
    radii = np.array([5.0, 60.0])
    out = detection.lim_detects(x, means, radii)
    assert out.tolist() == [[[False, True], [False, True]]]


def test_simpson_rejects_odd():
    with pytest.raises(ValueError):
        detection.simpson_weights(3)
