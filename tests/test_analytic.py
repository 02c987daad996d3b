"""Tests of linkacq.analytic: the seed's numbers, limits, symmetries and brute-force checks."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import integrate, special

import seed_equations as seed_eq
from linkacq import analytic as A
from linkacq import spectra
from linkacq.analytic import tracks
from linkacq.scenario import preset

RD = 135.0


# --- Section 2: energy and radii -------------------------------------------------------------
def test_accumulated_energy_closed_form_matches_numerical_integral():
    w, g, x = 120.0, 67.5, 80.0
    num, _ = integrate.quad(lambda y: math.exp(-2 * (x * x + y * y) / w**2) / g, 30.0, 170.0)
    assert A.accumulated_energy(x, 30.0, 170.0, w, g) == pytest.approx(num, rel=1e-12)


def test_critical_energy_is_first_window_at_rd():
    assert A.critical_energy(RD, RD, 67.5, 1.0) == pytest.approx(
        A.accumulated_energy(RD, 0.0, 67.5, RD, 67.5), rel=1e-15)


def test_rd2_seed_value():
    # R_d = w and y_int = w/2 (M1: γ T_int = 67.5 µrad = R_d/2): R_d(2) = 0.7345 R_d
    e = A.critical_energy(RD, RD, 67.5, 1.0)
    r2 = A.window_detection_radius(2, e, RD, 67.5, 1.0)
    assert r2 == pytest.approx(seed_eq.window_radius_eq3(2, RD, RD, RD / 2), rel=1e-9)
    # the paper's 0.74 R_d is read off its intensity-profile plot (0.7345 rounds to 0.73): the
    # reproduction's rule for quoted numbers, 2 %
    assert r2 / RD == pytest.approx(0.74, rel=0.02)
    radii = A.window_radii(RD, RD, 67.5, 1.0, 3)
    assert radii[0] == pytest.approx(RD, rel=1e-12)
    assert radii[1] == pytest.approx(r2, rel=1e-12)
    assert radii[0] > radii[1] > radii[2] >= 0.0


def test_window_radius_vectorised_and_zero_when_unreachable():
    e = A.critical_energy(RD, RD, 67.5, 1.0)
    r = A.window_detection_radius(np.arange(1, 30), e, RD, 67.5, 1.0)
    assert r.shape == (29,)
    assert np.all(np.diff(r) <= 0.0)
    assert r[-1] == 0.0  # far windows collect less than E_crit even on the track
    # the radius solves Eq. 2
    y = 67.5
    assert r[1] > 0.0 and r[2] == 0.0  # M1: the third window from closest approach cannot detect
    for n in (1, 2):
        assert A.accumulated_energy(r[n - 1], (n - 1) * y, n * y, RD, 67.5) == pytest.approx(e, rel=1e-10)
    assert A.accumulated_energy(0.0, 2 * y, 3 * y, RD, 67.5) < e


def test_fixed_ecrit_relations():
    # same time: R_d itself
    assert A.detection_radius_at_fixed_energy(RD, RD, 67.5, 2.0, 2.0) == pytest.approx(RD, rel=1e-12)
    # R_d defined at 2 s: shorter windows see a smaller radius, longer a larger one
    r1 = A.detection_radius_at_fixed_energy(RD, RD, 67.5, 2.0, 1.0)
    r3 = A.detection_radius_at_fixed_energy(RD, RD, 67.5, 2.0, 3.0)
    assert r1 < RD < r3
    e = A.critical_energy(RD, RD, 67.5, 2.0)
    assert A.critical_energy(r1, RD, 67.5, 1.0) == pytest.approx(e, rel=1e-10)
    assert A.window_radii(RD, RD, 67.5, 1.0, 2, e_crit=e)[0] == pytest.approx(r1, rel=1e-12)
    # unreachable: returns 0.0, does not raise
    assert A.detection_radius_at_fixed_energy(RD, RD, 67.5, 2.0, 1e-3) == 0.0


def test_paired_window_radii():
    assert A.paired_window_radii([3.0, 2.0, 1.0], 4).tolist() == [3.0, 3.0, 2.0, 2.0]
    assert A.paired_window_radii([3.0, 2.0], 3).tolist() == [3.0, 3.0, 2.0]
    with pytest.raises(ValueError):
        A.paired_window_radii([3.0], 4)


# --- Eq. 4 and Eq. 5 -------------------------------------------------------------------------
def test_track_miss_probability_formula_and_sigma_zero_limit():
    x, k, d, s = 30.0, 1, 100.0, 20.0
    expected = 0.5 * special.erfc((x + RD - k * d) / (math.sqrt(2) * s)) \
        + 0.5 * special.erfc((RD + k * d - x) / (math.sqrt(2) * s))
    assert A.track_miss_probability(x, k, RD, d, s) == pytest.approx(expected, rel=1e-14)
    xs = np.array([0.0, 50.0, 134.9, 135.0, 200.0])
    assert A.track_miss_probability(xs, 0, RD, d, 0.0).tolist() == [0, 0, 0, 1, 1]
    # small σ approaches the indicator away from the edge
    assert A.track_miss_probability(xs[[0, 1, 4]], 0, RD, d, 1e-3) == pytest.approx([0, 0, 1])


def test_track_miss_probability_broadcasts():
    p = A.track_miss_probability(np.linspace(0, 50, 5)[:, None], np.arange(-1, 3)[None, :], RD,
                                 100.0, np.array([[10.0], [20.0], [30.0], [40.0], [50.0]]))
    assert p.shape == (5, 4)


def test_product_symmetry_about_half_pitch():
    # k = −N+1..N is mapped onto itself by k → 1 − k, so P_tot(x) = P_tot(D − x)
    d = 0.8 * RD
    x = np.linspace(-50, 150, 41)
    for n in (2, 4, 8):
        a = A.p_miss_given_offset(x, RD, d, 40.0, n)
        b = A.p_miss_given_offset(d - x, RD, d, 40.0, n)
        np.testing.assert_allclose(a, b, rtol=1e-12)


def test_product_is_product_of_eq4():
    d, s, x = 108.0, 35.0, 20.0
    direct = np.prod([A.track_miss_probability(x, k, RD, d, s) for k in range(-3, 5)])
    assert A.p_miss_given_offset(x, RD, d, s, 8) == pytest.approx(direct, rel=1e-13)
    with pytest.raises(ValueError):
        A.p_miss_given_offset(x, RD, d, s, 3)


# --- Eq. 6: quadrature, limits, monotonicity ------------------------------------------------
def _quad_p_fail(sigma, rd, d, n_tracks, radii=None):
    radii = [rd] if radii is None else radii
    half = d / 2

    def f(x):
        return np.prod([A.p_miss_given_offset(x, r, d, sigma, n_tracks) for r in radii])

    edges = sorted({abs(r - k * d) for r in radii for k in range(-n_tracks, n_tracks + 1)
                    if 0 < abs(r - k * d) < half} | {half})
    pts = sorted(set(np.clip(np.concatenate([[e + g * sigma for g in (-6, -3, -1, 0, 1, 3, 6)]
                                              for e in edges + [0.0]]), 0, half)))
    total = sum(integrate.quad(f, a, b, epsabs=0, epsrel=1e-12, limit=200)[0]
                for a, b in zip(pts[:-1], pts[1:]) if b > a)
    return total / half


@pytest.mark.parametrize("d_over_rd", [0.5, 0.8, 1.05, 1.5, 2.0, 2.5])
@pytest.mark.parametrize("s_over_rd", [0.05, 0.2, 0.5, 1.5])
def test_quadrature_matches_scipy_quad(d_over_rd, s_over_rd):
    d, s = d_over_rd * RD, s_over_rd * RD
    for n in (2, 8):
        ref = _quad_p_fail(s, RD, d, n)
        assert A.p_fail(s, RD, d, n_tracks=n) == pytest.approx(ref, rel=1e-6)


def test_window_product_matches_quad():
    radii = [RD, RD, 99.16, 99.16]
    for s in (20.0, 60.0):
        ref = _quad_p_fail(s, RD, 203.0, 6, radii=radii)
        assert A.p_fail(s, RD, 203.0, n_tracks=6, window_radii=radii) == pytest.approx(ref, rel=1e-6)


def test_scalar_in_float_out_array_in_array_out():
    assert isinstance(A.p_fail(40.0, RD, 203.0), float)
    out = A.p_fail(np.array([[10.0, 20.0], [30.0, 40.0]]), RD, 203.0, n_tracks=8)
    assert out.shape == (2, 2)
    assert out[1, 1] == pytest.approx(A.p_fail(40.0, RD, 203.0, n_tracks=8), rel=1e-12)
    # order of σ does not matter
    s = np.array([40.0, 5.0, 80.0, 20.0])
    np.testing.assert_allclose(A.p_fail(s, RD, 108.0, n_tracks=8),
                               [A.p_fail(v, RD, 108.0, n_tracks=8) for v in s], rtol=1e-13)


def test_sigma_zero_limits():
    assert A.p_fail(0.0, RD, 1.5 * RD) == 0.0
    for d in (2.5 * RD, 4.0 * RD):
        assert A.p_fail(0.0, RD, d) == pytest.approx((d - 2 * RD) / d, rel=1e-12)
        assert A.p_fail(1e-3, RD, d) == pytest.approx((d - 2 * RD) / d, rel=1e-6)
    assert A.p_fail(1e-2, RD, 1.5 * RD) < 1e-300 or A.p_fail(1e-2, RD, 1.5 * RD) == 0.0


def test_linear_onset_at_touching_tracks():
    # D_t = 2R_d: near x = R_d the two edge tracks give Q(s)(1 − Q(s)), s = |x − R_d|/σ, and
    # ∫_0^∞ Q(1 − Q) ds = 1/(2√π), so P/σ → (2/D)·1/(2√π) = 1/(√π D)
    d = 2 * RD
    for s in (1e-3, 1e-2, 0.5):
        assert A.p_fail(s, RD, d, n_tracks=8) / s == pytest.approx(1 / (math.sqrt(math.pi) * d), rel=1e-6)


def test_monotone_in_sigma_and_pitch():
    s = np.linspace(0.0, 2.0 * RD, 81)
    for d in (0.5, 1.0, 1.5, 2.0):
        p = A.p_fail(s, RD, d * RD)
        assert np.all(np.diff(p) >= -1e-9 * p[1:])
    pitches = np.linspace(0.2, 4.0, 60) * RD
    for sig in (0.0, 20.0, 70.0):
        p = [A.p_fail(sig, RD, d) for d in pitches]
        assert np.all(np.diff(p) >= -1e-12)


@settings(max_examples=25, deadline=None)
@given(d=st.floats(0.3, 1.9), s1=st.floats(0.01, 1.5), s2=st.floats(0.01, 1.5))
def test_property_monotone_in_sigma(d, s1, s2):
    lo, hi = sorted((s1, s2))
    assert A.p_fail(lo, 1.0, d) <= A.p_fail(hi, 1.0, d) * (1 + 1e-9) + 1e-300


def test_more_tracks_never_increase_p_and_fig2_divergence():
    # Fig. 2 (D_t = 0.8 R_d): the 2-track curve lies above the 8-track one, increasingly so
    d = 0.8 * RD
    s = np.array([20.0, 40.0, 60.0, 80.0])
    p2 = A.p_fail(s, RD, d, n_tracks=2)
    p8 = A.p_fail(s, RD, d, n_tracks=8)
    assert np.all(p2 > p8)
    rel = (p2 - p8) / p8
    assert np.all(np.diff(rel) > 0)
    p4 = A.p_fail(s, RD, d, n_tracks=4)
    assert np.all(p2 >= p4) and np.all(p4 >= p8)


def test_auto_tracks_converged():
    for d, s in ((0.8 * RD, 60.0), (0.3 * RD, 100.0), (1.5 * RD, 40.0)):
        n = A.auto_tracks(s, RD, d, tol=1e-6)
        assert n % 2 == 0 and n >= 2
        p_auto = A.p_fail(s, RD, d)
        p_more = A.p_fail(s, RD, d, n_tracks=n + 40)
        assert abs(p_auto - p_more) < 1e-6 * p_more
        assert A.p_fail(s, RD, d, n_tracks=n) == pytest.approx(p_auto, rel=1e-15)
    assert A.auto_tracks(0.0, RD, 203.0) == 4


def test_brute_force_monte_carlo_of_eq3_events():
    # X_t uniform on [0, D/2], independent normal jitter per track; all 2N tracks miss when
    # |X_t + X_k − k D| > R_d (Eq. 3)
    rng = np.random.default_rng(20240611)
    trials = 400_000
    for d, s, n in ((0.8 * RD, 60.0, 8), (1.5 * RD, 40.0, 4), (2.2 * RD, 30.0, 2)):
        k = np.arange(-n // 2 + 1, n // 2 + 1)
        x = rng.uniform(0.0, d / 2, size=(trials, 1))
        jit = rng.normal(0.0, s, size=(trials, k.size))
        fails = int(np.sum(np.all(np.abs(x + jit - k * d) > RD, axis=1)))
        p_mc = fails / trials
        p = A.p_fail(s, RD, d, n_tracks=n)
        se = math.sqrt(p * (1 - p) / trials)
        assert abs(p_mc - p) < 4 * se, (d, s, p_mc, p, se)


# --- drift (Eq. 7) ----------------------------------------------------------------------------
def test_drift_round_trip_and_effective_pitch():
    v = A.velocity_from_drift_per_rev(33.75, 3000.0, 67.5)
    assert A.drift_per_rev_from_velocity(v, 3000.0, 67.5) == pytest.approx(33.75, rel=1e-14)
    assert A.effective_pitch(108.0, v, 3000.0, 67.5) == pytest.approx(141.75, rel=1e-14)
    assert A.effective_pitch(108.0, -v, 3000.0, 67.5) == pytest.approx(108.0 - 33.75, rel=1e-14)
    assert A.p_fail(40.0, RD, 108.0, drift_per_rev=33.75) == pytest.approx(
        A.p_fail(40.0, RD, 141.75), rel=1e-14)
    with pytest.raises(ValueError):
        A.p_fail(40.0, RD, 108.0, drift_per_rev=-108.0)


def test_drift_example_numbers_erratum_3():
    # v_r = R_d γ/(8π R0) for a drift of R_d/4 per revolution: 0.121 µrad/s (3.3 cm/s at 270 km)
    v = A.velocity_from_drift_per_rev(RD / 4, 3000.0, 67.5)
    assert v == pytest.approx(RD * 67.5 / (8 * math.pi * 3000.0), rel=1e-14)
    assert v == pytest.approx(0.121, abs=5e-4)
    assert v * 1e-6 * 270e3 == pytest.approx(0.033, abs=5e-4)  # m/s
    # the printed 0.24 µrad/s corresponds to R_d/2 per revolution
    assert A.velocity_from_drift_per_rev(RD / 2, 3000.0, 67.5) == pytest.approx(0.24, abs=3e-3)


# --- solvers ----------------------------------------------------------------------------------
@pytest.mark.parametrize("n", [8, 2])
def test_tolerable_sigma_seed_erratum_5(n):
    """The seed's drift example (D_t' = 0.8 R_d + R_d/4 = 1.05 R_d, target 0.27 %): the σ that
    Eq. 6, re-derived with scipy's erfc/quad/brentq (tests/seed_equations.py), puts at the
    target — 0.327 R_d with 8 tracks, 0.319 with 2, where the paper prints 0.31 (erratum 5).
    rel 1e-8: both solve to ~1e-12; the quadratures differ at ~1e-12."""
    s = A.tolerable_sigma(RD, 0.8 * RD, 0.0027, n_tracks=n, drift_per_rev=RD / 4)
    assert s == pytest.approx(seed_eq.tolerable_sigma_eq6(RD, 1.05 * RD, 0.0027, n), rel=1e-8)
    assert A.p_fail(s, RD, 1.05 * RD, n_tracks=n) == pytest.approx(0.0027, rel=1e-8)


def test_tolerable_sigma_gap_and_auto_tracks():
    assert A.tolerable_sigma(RD, 2.5 * RD, 0.0027) == 0.0  # gap fraction 0.2 > target
    s = A.tolerable_sigma(RD, 203.0, 0.0027)
    assert A.p_fail(s, RD, 203.0) == pytest.approx(0.0027, rel=1e-8)
    s_touch = A.tolerable_sigma(RD, 2 * RD, 1e-4)
    assert s_touch == pytest.approx(1e-4 * math.sqrt(math.pi) * 2 * RD, rel=1e-4)
    with pytest.raises(ValueError):
        A.tolerable_sigma(RD, 203.0, 1.5)


def test_tolerable_drift():
    d = A.tolerable_drift(RD, 0.8 * RD, 40.0, 0.0027, n_tracks=8)
    assert d > 0
    assert A.p_fail(40.0, RD, 0.8 * RD, n_tracks=8, drift_per_rev=d) == pytest.approx(0.0027, rel=1e-7)
    # consistent with tolerable_sigma: at that drift the tolerable σ is 40 µrad
    assert A.tolerable_sigma(RD, 0.8 * RD, 0.0027, n_tracks=8, drift_per_rev=d) == pytest.approx(40.0, rel=1e-6)
    # impossible already without drift: nan
    assert math.isnan(A.tolerable_drift(RD, 203.0, 60.0, 0.0027))


def test_tolerable_pitch_gap_limit_round_trip_and_edges():
    # σ = 0: only the gap fails, (D_t − 2R_d)/D_t = target
    assert A.tolerable_pitch(RD, 0.0, 0.0027) == pytest.approx(2 * RD / (1 - 0.0027), rel=1e-9)
    previous = math.inf
    for sigma, drift in [(10.0, 0.0), (40.0, 0.0), (40.0, RD / 4), (62.0, -RD / 4)]:
        d = A.tolerable_pitch(RD, sigma, 0.0027, drift_per_rev=drift)
        assert A.p_fail(sigma, RD, d, drift_per_rev=drift) == pytest.approx(0.0027, rel=1e-7)
        # the inverse of tolerable_sigma: at that pitch the tolerable σ is σ
        assert A.tolerable_sigma(RD, d, 0.0027, drift_per_rev=drift) == pytest.approx(sigma, rel=1e-6)
        if drift == 0.0:
            assert d < previous         # more jitter, denser spiral
            previous = d
    # a drift outwards is paid for by the nominal pitch, one for one (Eq. 7)
    assert A.tolerable_pitch(RD, 40.0, 0.0027, drift_per_rev=RD / 4) == pytest.approx(
        A.tolerable_pitch(RD, 40.0, 0.0027) - RD / 4, rel=1e-9)
    # two tracks cannot catch a jitter of 100 R_d at any pitch
    assert math.isnan(A.tolerable_pitch(RD, 100 * RD, 0.0027, n_tracks=2))
    with pytest.raises(ValueError, match="target"):
        A.tolerable_pitch(RD, 40.0, 1.5)
    with pytest.raises(ValueError, match="sigma"):
        A.tolerable_pitch(RD, -1.0, 0.0027)


# --- Section 4 --------------------------------------------------------------------------------
def test_revolution_time_seed():
    # Eq. 8 written out again, and the paper's values (102 s, 0.164 s: half a printed unit)
    for sigma_uc, gamma, printed, half_unit in [(872.0, 67.5, 102.0, 0.5), (291.0, 1.4e4, 0.164, 5e-4)]:
        t = A.revolution_time(sigma_uc, gamma)
        assert t == pytest.approx(seed_eq.revolution_time_eq8(sigma_uc, gamma), rel=1e-12)
        assert t == pytest.approx(printed, abs=half_unit)


def test_track_correlation_seed():
    # Eq. 10 at T_rev of Eq. 8 (both written out again), and the paper's 36 % (M2) and 77 %
    # (4 × γ), printed to 2 digits
    lor = spectra.Lorentzian(lsd=math.sqrt(160.0), f_rolloff=1.0)
    for gamma, printed in [(1.4e4, 0.36), (4 * 1.4e4, 0.77)]:
        rho = A.track_correlation(lor, 291.0, gamma)
        want = seed_eq.lorentzian_acf_eq10(seed_eq.revolution_time_eq8(291.0, gamma), 1.0)
        assert rho == pytest.approx(want, rel=1e-9)
        assert rho == pytest.approx(printed, abs=0.005)
    assert A.track_correlation(lor, 872.0, 67.5) < 1e-100  # M1: negligible


def test_gamma_min_and_inverse():
    g = A.gamma_min(1.0, 291.0)
    assert g == pytest.approx(1.44e4, rel=2e-3)
    assert A.max_rolloff(g, 291.0) == pytest.approx(1.0, rel=1e-14)
    lor = spectra.Lorentzian(lsd=1.0, f_rolloff=1.0)
    assert A.track_correlation(lor, 291.0, g) == pytest.approx(math.exp(-1), rel=1e-12)


def test_correlated_track_heuristic():
    assert A.correlated_track_p_fail(0.01, 0.0) == 0.01
    assert A.correlated_track_p_fail(0.01, 1.0) == 0.0  # erratum 8: the heuristic's flaw
    assert A.correlated_track_p_fail(0.01, 0.358) == pytest.approx(0.01 * (1 - 0.358))  # Sec. 4.1


def test_time_scales_and_frequencies():
    assert A.passage_time(RD, 67.5) == pytest.approx(4.0)
    assert A.nyquist_frequency(1.0) == 0.5
    assert A.critical_frequency(67.5, RD) == pytest.approx(0.125)
    assert A.critical_frequency(1.4e4, 25.0) == pytest.approx(140.0)
    assert A.n_windows_in_passage(RD, 67.5, 1.0) == 4
    assert A.n_windows_in_passage(RD, 67.5, 2.0) == 2
    assert A.n_windows_in_passage(RD, 67.5, 10.0) == 2


def test_band_limited_sigma():
    s = spectra.BLWGN(lsd=124.0, f_cut=0.25)
    assert A.band_limited_sigma(s, 0.125) == pytest.approx(124.0 * math.sqrt(2 * 0.125), rel=1e-12)


def test_f_min_seed():
    assert A.f_min(150.0, 2 * RD, dof=2) == pytest.approx(0.8, rel=0.02)
    assert A.f_min(300.0, 2 * RD, dof=1) == pytest.approx(0.4, rel=0.02)
    f = A.f_min(150.0, 2 * RD, dof=2)
    assert spectra.BLWGN(150.0, f).rms(dof=2) == pytest.approx(2 * RD, rel=1e-12)


def test_window_product_limit():
    # two windows of equal radius: the square of Eq. 5 under the integral
    p1 = A.p_fail(40.0, RD, 203.0, n_tracks=6)
    p2 = A.p_fail(40.0, RD, 203.0, n_tracks=6, window_radii=[RD, RD])
    assert p2 < p1
    assert p2 == pytest.approx(_quad_p_fail(40.0, RD, 203.0, 6, radii=[RD, RD]), rel=1e-6)
    # M1 at T_int = 1 s: four windows R_d(1), R_d(1), R_d(2), R_d(2)
    p4 = A.window_product_p_fail(40.0, RD, 203.0, 67.5, 1.0, n_tracks=6)
    r2 = A.window_radii(RD, RD, 67.5, 1.0, 2)[1]
    assert p4 == pytest.approx(A.p_fail(40.0, RD, 203.0, n_tracks=6,
                                        window_radii=[RD, RD, r2, r2]), rel=1e-14)
    # windows tiling the passage (no scan speed needed) give the same radii for M1
    assert A.p_fail(40.0, RD, 203.0, n_tracks=6, n_windows=4) == pytest.approx(p4, rel=1e-12)


def test_mean_acquisition_time():
    t = A.mean_acquisition_time(872.0, 67.5, 203.0)
    assert t == pytest.approx(2 * math.pi * 872.0**2 / (67.5 * 203.0))
    # brute force: t(r) = π r²/(γ D) averaged over a 2-D Gaussian
    rng = np.random.default_rng(1)
    r2 = np.sum(rng.normal(0, 872.0, size=(200_000, 2)) ** 2, axis=1)
    assert np.mean(math.pi * r2 / (67.5 * 203.0)) == pytest.approx(t, rel=0.01)


@pytest.mark.parametrize("changes, branch", [
    ({}, "exceeds the tolerable"),                                   # M1: jitter
    ({"track_pitch": 150.0}, "meets the target"),
    ({"track_pitch": 300.0}, "leave a gap already without jitter"),  # D_t > 2R_d
    ({"track_pitch": 150.0, "drift_per_rev": 60.0}, "the drift widens the pitch"),
    ({"track_pitch": 150.0, "drift_per_rev": 200.0}, "the drift widens the pitch"),
])
def test_scales_verdict_says_why_and_names_the_remedies(changes, branch):
    s = A.scales(preset("M1").replace(**changes))
    text = s["verdict"]
    assert branch in text
    assert text.startswith("meets") == (s["p_fail"] <= s["target_p_fail"])
    if text.startswith("meets"):
        return
    # every remedy it names is one of the solvers' answers (each meets the target, tested above)
    if s["tolerable_sigma"] > 0:
        factor = s["tolerable_sigma"] / s["sigma_f_crit"]
        assert (f"σ up to f_crit <= {s['tolerable_sigma']:.3g} µrad "
                f"(the jitter amplitude × {factor:.3g})") in text
        # the factor is what it says: the same spectrum scaled by it has σ(f_crit) = tolerable
        sc = preset("M1").replace(**changes)
        scaled = sc.replace(lsd=sc.lsd * factor)
        assert A.scales(scaled)["sigma_f_crit"] == pytest.approx(s["tolerable_sigma"], rel=1e-9)
    if math.isfinite(s["tolerable_pitch"]):
        assert f"a track pitch <= {s['tolerable_pitch']:.4g} µrad" in text
    else:
        assert "track pitch" not in text     # drift 200 µrad/rev: no nominal pitch is enough
    assert ("a drift <=" in text) == ("drift" in branch)


# --- scenario conveniences ---------------------------------------------------------------------
def test_scales_m1():
    sc = A.scales(preset("M1"))
    assert set(A.SCALES_UNITS) >= set(sc)
    assert sc["T_rev"] == pytest.approx(seed_eq.revolution_time_eq8(872.0, 67.5), rel=1e-12)
    assert sc["T_pass"] == pytest.approx(4.0)
    assert sc["f_crit"] == pytest.approx(seed_eq.f_crit_eq12(67.5, RD))
    assert sc["f_ny"] == pytest.approx(0.5)
    assert sc["rd2"] == pytest.approx(seed_eq.window_radius_eq3(2, RD, RD, RD / 2), rel=1e-9)
    assert sc["overlap"] == pytest.approx(2 * RD - 203.0)
    assert sc["sigma_f_crit"] == pytest.approx(124.0 * math.sqrt(2 * 0.05))
    assert sc["p_fail"] == pytest.approx(A.p_fail(sc["sigma_f_crit"], RD, 203.0), rel=1e-12)
    assert sc["p_fail_window_asymptote"] < sc["p_fail"]
    assert A.p_fail(sc["tolerable_sigma"], RD, 203.0) == pytest.approx(0.0027, rel=1e-7)


def test_scales_m2_gamma_min_and_rho():
    sc = A.scales(preset("M2"))
    assert sc["gamma_min"] == pytest.approx(1.44e4, rel=2e-3)
    assert sc["rho_T_rev"] == pytest.approx(
        seed_eq.lorentzian_acf_eq10(seed_eq.revolution_time_eq8(291.0, 1.4e4), 1.0), rel=1e-9)
    assert sc["f_crit"] == pytest.approx(140.0)


def test_scales_numerical_gamma_min_matches_definition():
    s = preset("M1")
    sc = A.scales(s)
    # the numerical γ_min is where ρ(T_rev) = 1/e
    rho = A.track_correlation(s.spectrum(), s.sigma_uc, sc["gamma_min"])
    assert rho == pytest.approx(math.exp(-1), rel=1e-6)


def test_scenario_p_fail_fixed_ecrit_and_drift():
    s = preset("M1", detection_mode="fixed_ecrit", reference_integration_time=2.0,
               drift_per_rev=10.0, analytic_tracks=8)
    rd = A.detection_radius_at_fixed_energy(RD, RD, 67.5, 2.0, 1.0)
    assert A.operating_radius(s) == pytest.approx(rd)
    assert A.scenario_p_fail(s, 40.0) == pytest.approx(A.p_fail(40.0, rd, 213.0, n_tracks=8), rel=1e-14)


def test_bad_inputs_raise_value_error():
    with pytest.raises(ValueError, match="sigma"):
        A.p_fail(-1.0, RD, 203.0)
    with pytest.raises(ValueError, match="detection_radius"):
        A.p_fail(1.0, -RD, 203.0)
    with pytest.raises(ValueError, match="n_tracks"):
        A.p_fail(1.0, RD, 203.0, n_tracks=3)


# --- all tracks for σ ≫ D_t: the Poisson-summed far tracks (issue 12 a) ----------------------
def test_sigma_to_infinity_limit_of_eq6():
    """σ → ∞: P_fail → exp(−2R_d/D_t'), approached from below.

    Derivation: P_tot(x) = Π_k (1 − h(x − kD)) (Eq. 5) with h(u) = P(|u − ε| < R), ε ~ N(0, σ²)
    (Eq. 4), i.e. h = 1_[−R,R] * N(0,σ²), ∫h du = 2R and h <= 2R/(σ√(2π)).  For σ ≫ D the sum
    Σ_k log(1 − h(x − kD)) is D-periodic and smooth on the scale σ, so by Poisson summation it
    equals (1/D)∫log(1 − h) du up to terms ~ exp(−2π²σ²/D²); log(1 − h) = −h − h²/2 − …, so
    log P = −2R/D − (1/2D)∫h² − … → −2R/D.  To next order h ≈ 2R·N(0,σ²)(u), ∫h² =
    2R²/(σ√π): P ≈ exp(−2R/D)·exp(−R²/(σ D √π)) < exp(−2R/D).  With several windows each
    adds its own tracks (Eq. 13): exp(−2 Σ_w R_w / D').
    """
    d = 203.0
    limit = math.exp(-2 * RD / d)
    assert limit == pytest.approx(0.2645, abs=1e-4)
    assert A.far_field_limit(RD, d) == pytest.approx(limit, rel=1e-15)
    assert A.p_fail(1e12, RD, d) == pytest.approx(limit, rel=1e-9)
    for s in (1e4, 1e5, 1e6):
        p = A.p_fail(s, RD, d)
        assert p < limit
        assert p == pytest.approx(limit * math.exp(-RD**2 / (s * d * math.sqrt(math.pi))),
                                  rel=3 * (RD / s) ** 2 + 1e-9)
    # with drift: D_t' = D_t + d
    assert A.p_fail(1e9, RD, 150.0, drift_per_rev=53.0) == pytest.approx(limit, rel=1e-7)
    # windows: their radii add
    radii = [RD, RD, 99.16, 99.16, 40.0]
    w_limit = math.exp(-2 * sum(radii) / d)
    assert A.far_field_limit(RD, d, window_radii=radii) == pytest.approx(w_limit, rel=1e-15)
    assert A.p_fail(1e10, RD, d, window_radii=radii) == pytest.approx(w_limit, rel=1e-7)
    p = A.p_fail(np.array([1e5, 1e6, 1e7]), RD, d, window_radii=radii)
    assert np.all(p < w_limit) and np.all(np.diff(p) > 0)


@pytest.mark.parametrize("rd, d, sigma, radii", [
    (RD, 203.0, 3000.0, None),
    (RD, 203.0, 1e4, None),
    (RD, 20.0, 500.0, None),
    (RD, 203.0, 2000.0, [RD, RD, 99.16, 99.16]),
    (5.0, 203.0, 400.0, None),
])
def test_automatic_count_matches_brute_force_over_many_tracks(rd, d, sigma, radii):
    # brute force: the explicit product over far more tracks than reach the target
    # (|k| D up to R + 9σ: the omitted tracks hit with probability < 1e-19 each)
    half = math.ceil((rd + 9 * sigma) / d) + 1
    brute = A.p_fail(sigma, rd, d, n_tracks=2 * half, window_radii=radii)
    assert A.p_fail(sigma, rd, d, window_radii=radii) == pytest.approx(brute, rel=1e-6)


def test_smooth_and_monotone_across_the_switch_to_the_poisson_form():
    s = np.geomspace(50.0, 5e4, 300)
    for d in (20.0, 203.0, 600.0):
        p = A.p_fail(s, RD, d)
        assert np.all(np.diff(p) >= -1e-9 * p[1:])
        assert np.all(p < A.far_field_limit(RD, d))
        n, form = A.track_sum(s, RD, d)
        assert form == "explicit+poisson" and 2 <= n <= A.EXPLICIT_MAX_TRACKS


def test_poisson_bound_is_a_bound():
    # at σ ≈ D the bound is not yet tiny; where it is below 1e-3 the Poisson form must be
    # within the bound of the brute-force product
    d = 203.0
    for s in (200.0, 250.0, 300.0):
        b = tracks._poisson_bound(s, RD, d)
        assert 1e-12 < b < 3e-3  # where the bound is not negligible
        half = math.ceil((RD + 9 * s) / d) + 1
        brute = A.p_fail(s, RD, d, n_tracks=2 * half)
        far = float(tracks._far_p_fail(np.array([s]), np.array([RD]), d)[0])
        assert abs(far / brute - 1) <= math.expm1(b) + 1e-12


def test_tolerable_sigma_when_no_sigma_reaches_the_target():
    d = 203.0
    limit = A.far_field_limit(RD, d)
    for target in (0.5, limit):
        s = A.tolerable_sigma(RD, d, target)
        assert s == math.inf
        assert "no σ reaches the target" in A.undefined_note("tolerable_sigma", s)
    # just below the limit a (large) finite σ exists and is the crossing
    for target in (0.26, 0.2644):
        s = A.tolerable_sigma(RD, d, target)
        assert math.isfinite(s) and s > 1e3
        assert A.p_fail(s, RD, d) == pytest.approx(target, rel=1e-7)
    # a finite number of tracks tends to 1 and does cross
    assert math.isfinite(A.tolerable_sigma(RD, d, 0.5, n_tracks=8))
    # tolerable drift and pitch at a large σ agree with the limit formula exp(−2R/D')
    sigma = 1e5
    assert math.isnan(A.tolerable_drift(RD, d, sigma, 0.2))  # P(σ) = 0.264 > 0.2 at d = 0
    dr = A.tolerable_drift(RD, d, sigma, 0.3)
    assert A.p_fail(sigma, RD, d, drift_per_rev=dr) == pytest.approx(0.3, rel=1e-7)
    assert d + dr == pytest.approx(-2 * RD / math.log(0.3), rel=1e-3)
    pitch = A.tolerable_pitch(RD, sigma, 0.2)
    assert pitch == pytest.approx(-2 * RD / math.log(0.2), rel=1e-3)
