"""Exact LIM with correlated windows: limits, brute force, and the Monte Carlo it explains."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from linkacq import analytic, correlated, montecarlo, spectra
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


def test_track_miss_sum_matches_brute_force_sampling():
    s = spectra.BLWGN(lsd=124, f_cut=0.1, sided="two")
    cov = correlated.lim_window_covariance(s, 1.0, 2)
    radii = correlated.lim_window_radii(R, R, GAMMA, 1.0, 2)
    offsets = np.array([30.0, 90.0, 150.0])
    dist = multivariate_normal(mean=np.zeros(4), cov=cov, abseps=1e-9, releps=1e-7)
    exact = correlated._track_miss(offsets, radii, dist)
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
    res = montecarlo.run(scenario, 30_000, seed=5, executor="serial")
    n = res.trials - res.outside_scan
    se = np.sqrt(exact * (1 - exact) / n)
    assert abs(res.p_fail - exact) <= 4 * se, (res.p_fail, exact, se)
    assert res.p_fail < eq6 - 4 * np.sqrt(eq6 * (1 - eq6) / n)
