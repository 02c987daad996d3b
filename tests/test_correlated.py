"""Exact LIM with correlated windows: limits, brute force, and the Monte Carlo it explains."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.stats import multivariate_normal, norm

from linkacq import analytic, correlated, mc, spectra
from linkacq.scenario import preset

R, D, GAMMA = 135.0, 203.0, 67.5


def test_fully_correlated_windows_reduce_to_eq6():
    """Eq. 6 is the full-correlation limit.  The approach is slow, ~sqrt(1 − ρ): the window
    means then differ by δ ~ σ sqrt(2(1 − ρ)) and the miss region shrinks by ~δ/σ."""
    s = spectra.BLWGN(lsd=124 * np.sqrt(1000), f_cut=5e-5, sided="two")  # width ≫ T_pass
    cov = correlated.lim_window_covariance(s, 2.0, 1)
    assert 1 - cov[0, 1] / cov[0, 0] < 1e-7
    sigma_m = np.sqrt(cov[0, 0])
    exact = correlated.lim_p_fail(s, R, D, R, GAMMA, 2.0)
    assert exact == pytest.approx(analytic.p_fail(sigma_m, R, D), rel=1e-3)
    assert exact <= analytic.p_fail(sigma_m, R, D)  # any decorrelation only helps


def test_window_radii_follow_the_lim_convention():
    radii = correlated.lim_window_radii(R, R, GAMMA, 1.0, 2)
    r1, r2 = analytic.window_radii(R, R, GAMMA, 1.0, 2)
    assert np.allclose(radii, [r2, r1, r1, r2])  # windows j = −2, −1, 0, 1


def test_track_miss_integral_matches_brute_force_sampling():
    s = spectra.BLWGN(lsd=124, f_cut=0.1, sided="two")
    cov = correlated.lim_window_covariance(s, 1.0, 2)
    radii = correlated.lim_window_radii(R, R, GAMMA, 1.0, 2)
    offsets = np.array([30.0, 90.0, 150.0])
    exact = correlated._track_miss_qmc(offsets, radii, cov, 1e-6)[0]
    n = 400_000
    m = np.random.default_rng(11).multivariate_normal(np.zeros(4), cov, size=n)
    for off, p in zip(offsets, exact):
        miss = np.all(np.abs(off - m) >= radii, axis=1).mean()
        se = np.sqrt(max(p * (1 - p), 1.0 / n) / n)
        assert abs(miss - p) <= 4 * se + 1e-6, (off, miss, p)


def test_lim_monte_carlo_matches_exact_correlated_windows_not_eq6():
    """The LIM Monte Carlo falls below Eq. 6 as soon as the windows of a passage decorrelate
    partially (BLWGN at f_cut = 0.1 Hz < f_crit, window-mean correlation ≈ 0.77); the exact
    correlated-window probability accounts for it (the figure-8 'LIM below analytic')."""
    scenario = preset("M1", integration_time=2.0, model="lim", psd_shape="blwgn", lsd=124.0,
                      f_cut=0.1)
    exact = correlated.lim_p_fail(scenario.spectrum(), R, D, R, GAMMA, 2.0)
    cov = correlated.lim_window_covariance(scenario.spectrum(), 2.0, 1)
    eq6 = analytic.p_fail(np.sqrt(cov[0, 0]), R, D)
    res = mc.run(scenario, 30_000, seed=5, executor="serial")
    n = res.trials - res.outside_scan
    se = np.sqrt(exact * (1 - exact) / n)
    assert abs(res.p_fail - exact) <= 4 * se, (res.p_fail, exact, se)
    assert res.p_fail < eq6 - 4 * np.sqrt(eq6 * (1 - eq6) / n)


# --- determinism and accuracy of the exact LIM (issue 13, part 4) ---------------------------

def _outside(c, r, mean, sd):
    """P(N(mean, sd²) ∉ (c − r, c + r))."""
    return norm.cdf((c - r - mean) / sd) + norm.sf((c + r - mean) / sd)


def _equicorrelated_miss(c, radii, sigma, rho):
    """P(all m_j outside their interval) for equicorrelated m_j = σ(√ρ t + √(1−ρ) e_j): one
    1-D integral over the common factor t (an independent closed form, scipy.integrate.quad)."""
    sd = sigma * np.sqrt(1.0 - rho)

    def f(t):
        return norm.pdf(t) * np.prod([_outside(c, r, sigma * np.sqrt(rho) * t, sd) for r in radii])

    return quad(f, -12.0, 12.0, epsabs=1e-13, epsrel=1e-12, limit=400)[0]


def test_miss_integral_is_exact_for_independent_windows():
    """Uncorrelated windows: P_k is the product of the 1-D miss probabilities, and the QMC
    integrand is then constant, so the rule must give it with a zero error estimate (rtol 1e-9:
    the 1e-12 relative ridge added to the covariance before its Cholesky factorisation)."""
    radii = np.array([120.0, 135.0, 135.0, 120.0])
    sigma = 60.0
    offsets = np.array([0.0, 70.0, 140.0, 300.0])
    p, err = correlated._track_miss_qmc(offsets, radii, sigma**2 * np.eye(4), 1e-9)
    want = [np.prod(_outside(c, radii, 0.0, sigma)) for c in offsets]
    assert np.allclose(p, want, rtol=1e-9, atol=0.0)
    assert np.all(err < 1e-14)


@pytest.mark.parametrize("rho", [0.5, 0.9])
def test_miss_integral_matches_equicorrelated_closed_form(rho):
    """Correlated windows (4 of them): within the stated error estimate (4.07 standard errors over
    the scramblings, a 99.9 % bound), plus 1e-9 for the quadrature of the reference."""
    radii = np.array([110.0, 135.0, 135.0, 110.0])
    sigma = 60.0
    cov = sigma**2 * (rho * np.ones((4, 4)) + (1 - rho) * np.eye(4))
    offsets = np.array([0.0, 60.0, 135.0, 220.0])
    ref = [_equicorrelated_miss(c, radii, sigma, rho) for c in offsets]
    for abseps in (1e-3, 1e-6):
        p, err = correlated._track_miss_qmc(offsets, radii, cov, abseps)
        for c, pi, ei, ri in zip(offsets, p, err, ref):
            assert abs(pi - ri) <= ei + 1e-9, (abseps, c, pi, ei, ri)
    # a reachable target is met; 1e-6 is not always reached at 2^16 points per scrambling
    assert np.all(correlated._track_miss_qmc(offsets, radii, cov, 1e-3)[1] <= 1e-3)


def test_two_window_miss_matches_conditional_quadrature():
    """Two windows (scipy's exact bivariate rectangles): against P(m_1 ∉ I_1) · P(m_2 ∉ I_2 | m_1)
    integrated over m_1 with quad."""
    s = spectra.BLWGN(lsd=124, f_cut=0.1, sided="two")
    cov = correlated.lim_window_covariance(s, 2.0, 1)
    radii = correlated.lim_window_radii(R, R, GAMMA, 2.0, 1)
    offsets = np.array([20.0, 100.0, 160.0])
    dist = multivariate_normal(mean=np.zeros(2), cov=cov, allow_singular=True)
    got = correlated._track_miss(offsets, radii, dist)
    s1 = np.sqrt(cov[0, 0])
    beta = cov[0, 1] / cov[0, 0]
    sd2 = np.sqrt(cov[1, 1] - beta * cov[0, 1])
    for c, g in zip(offsets, got):
        def f(m1):
            return norm.pdf(m1, scale=s1) * _outside(c, radii[1], beta * m1, sd2)
        ref = (quad(f, -12 * s1, c - radii[0], epsabs=1e-14, epsrel=1e-12)[0]
               + quad(f, c + radii[0], 12 * s1, epsabs=1e-14, epsrel=1e-12)[0])
        assert g == pytest.approx(ref, abs=1e-10), (c, g, ref)


def _four_window_scenario():
    return preset("M1", integration_time=1.0, model="lim", psd_shape="blwgn", lsd=124.0,
                  f_cut=0.1)


def _four_window_p_fail():
    """M1 at T_int = 1 s (4 windows), 2 tracks, 3 nodes per sub-interval (6 and 10 nodes move
    P_fail by < 2e-6), abseps 1e-5: (P_fail, error estimate)."""
    assert analytic.n_windows_in_passage(R, GAMMA, 1.0) == 4
    return correlated.lim_p_fail(_four_window_scenario().spectrum(), R, D, R, GAMMA, 1.0,
                                 n_tracks=2, nodes=3, abseps=1e-5, return_error=True)


@pytest.fixture(scope="module")
def four_window():
    return _four_window_p_fail()


def _four_window_misses():
    """P_k and its error at a few offsets of the 4-window case (the integral alone: cheap)."""
    cov = correlated.lim_window_covariance(_four_window_scenario().spectrum(), 1.0, 2)
    radii = correlated.lim_window_radii(R, R, GAMMA, 1.0, 2)
    p, err = correlated._track_miss_qmc(np.array([10.0, 80.0, 150.0]), radii, cov, 1e-5)
    return [float(v) for v in p] + [float(v) for v in err]


def test_exact_lim_is_the_same_on_every_call_and_in_another_process(four_window):
    """scipy's multivariate normal CDF is a randomised QMC; the exact LIM must not be a draw
    (the figures' point store reuses it): bit-identical results on a second call, and the miss
    integral bit-identical in a fresh process."""
    assert _four_window_p_fail() == four_window
    code = ("import sys; sys.path.insert(0, 'tests'); import test_correlated as t; "
            "print(repr(t._four_window_misses()))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                         cwd=Path(__file__).resolve().parents[1], check=True)
    assert out.stdout.strip() == repr(_four_window_misses())
    p, err = four_window
    assert 0 < err < 1e-3 * p  # the stated error estimate is small against MC errors (~1 %)


def test_four_window_exact_lim_matches_brute_force_sampling(four_window):
    """The whole assembly (offsets, tracks, window radii, the product) against sampling it:
    x_t uniform on [0, D_t/2], independent tracks k = 0, 1, jointly Gaussian window means per
    track (numpy), a miss iff every window of every track misses (Eq. 6 with correlated
    windows).  4 standard errors of the sampling plus the stated error estimate."""
    cov = correlated.lim_window_covariance(_four_window_scenario().spectrum(), 1.0, 2)
    radii = correlated.lim_window_radii(R, R, GAMMA, 1.0, 2)
    n = 400_000
    rng = np.random.default_rng(2022)
    x = rng.uniform(0.0, D / 2, n)
    m = rng.multivariate_normal(np.zeros(4), cov, size=(n, 2))
    offsets = x[:, None, None] - np.array([0.0, D])[None, :, None]
    miss = np.all(np.abs(offsets - m) >= radii, axis=(1, 2)).mean()
    p, err = four_window
    se = np.sqrt(p * (1 - p) / n)
    assert abs(miss - p) <= 4 * se + err, (miss, p, se, err)
