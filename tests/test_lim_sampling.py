"""LIM window means without a per-trial Cholesky (linkacq.noise.lim, spectra.WindowMeanSpectrum).

Statistical tolerances come from the sample sizes (likelihood-ratio test of the covariance at
p = 1e-4; Monte Carlo counts within family-wise 95 % intervals of their difference); expected
values come from independent computations (numerical quadrature of the autocovariance, the
closed forms of noise.window_mean_covariance, the old Cholesky path, the whole-scan reference).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import integrate, stats

from linkacq.noise import lim as ls
from linkacq import mc
from linkacq import noise
from linkacq.scenario import Scenario
from linkacq.spectra import (BLWGN, Lorentzian, PowerLaw, Spectrum, TabulatedSpectrum,
                             WindowMeanSpectrum, window_mean_spectrum)

TABLE = TabulatedSpectrum([0.001, 0.05, 0.3, 0.35, 1.0], [400.0, 200.0, 20.0, 60.0, 0.5])
SPECTRA = {
    "lorentz": Lorentzian(30.0, 0.1),
    "blwgn": BLWGN(30.0, 0.25),
    "powerlaw": PowerLaw(30.0, -1.0, 0.01, 1.0),
    "table": TABLE,
    "sum": Lorentzian(20.0, 0.05) + PowerLaw(20.0, -2.0, 0.02, 0.5),
}


# --- (x, ∫x) transition of the OU process -----------------------------------------------------
@pytest.mark.parametrize("y", [1e-7, 1e-3, 0.0999, 0.1, 0.5, 3.0, 40.0])
def test_ou_step_moments_match_integrals_of_the_autocovariance(y):
    """Conditional moments of (x_h, ΔI) given x₀ from the unconditional covariances, each an
    integral of C(τ) = σ² e^{−a|τ|} done by quadrature: Cov(x₀, ΔI) = Cov(x_h, ΔI) = ∫₀^h C,
    Var ΔI = ∫∫ C(u − v)."""
    sigma, rate = 3.0, 2.0
    h = y / rate
    c = lambda u: sigma**2 * math.exp(-rate * abs(u))  # noqa: E731
    c_xi = integrate.quad(c, 0.0, h, epsabs=0, epsrel=1e-13)[0]
    v_ii = 2.0 * integrate.quad(lambda u: (h - u) * c(u), 0.0, h, epsabs=0, epsrel=1e-13)[0]
    rho = math.exp(-y)
    want = (rho, c_xi / sigma**2, sigma**2 * (1 - rho**2), c_xi - rho * c_xi,
            v_ii - c_xi**2 / sigma**2)
    got = ls.ou_step_moments(sigma, rate, h)
    for g, w in zip(got, want):
        assert float(g) == pytest.approx(w, rel=1e-7, abs=1e-300)
    # the conditional covariance is positive semi-definite (what the chain factorises)
    assert got[2] * got[4] - got[3] ** 2 >= -1e-12 * got[2] * got[4]


def test_ou_step_moments_series_is_continuous():
    y = np.array([0.1 * (1 - 1e-9), 0.1, 0.1 * (1 + 1e-9)])
    f = ls._f3(y)
    assert np.ptp(f) / f[1] < 1e-7
    assert ls._f3(np.array([1e-6]))[0] == pytest.approx(2e-18 / 3, rel=1e-6)


# --- WindowMeanSpectrum -------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["powerlaw", "table"])
@pytest.mark.parametrize("window", [0.4, 3.0])
def test_window_mean_spectrum_autocovariance_against_quadrature(name, window):
    sp = SPECTRA[name]
    w = WindowMeanSpectrum(sp, window)
    edges = [0.0, 0.001, 0.01, 0.02, 0.05, 0.3, 0.35, 0.5, 1.0]
    for lag in (0.0, 0.7 * window, 5.0, 40.0):
        f = lambda x: float(sp.psd(x)) * np.sinc(x * window) ** 2 * math.cos(2 * math.pi * x * lag)  # noqa: E731,E501
        want = sum(integrate.quad(f, a, b, limit=4000, epsabs=1e-12, epsrel=1e-11)[0]
                   for a, b in zip(edges[:-1], edges[1:]))
        assert abs(float(w.autocovariance(lag)) - want) <= 2e-6 * float(sp.variance())
    assert float(w.variance()) == float(w.autocovariance(0.0))
    # the partial variance rises to the total at f_max
    v = np.asarray(w.variance(np.array([0.0, 0.05, 0.5, 1.0, 5.0])))
    assert np.all(np.diff(v) >= 0) and v[0] == 0.0
    assert v[-1] == pytest.approx(float(w.variance()), rel=1e-9)


@pytest.mark.parametrize("name", ["lorentz", "blwgn"])
def test_window_mean_spectrum_closed_forms(name):
    sp = SPECTRA[name]
    w = WindowMeanSpectrum(sp, 1.3)
    lags = np.array([0.0, 0.5, 1.3, 7.0])
    assert np.array_equal(w.autocovariance(lags), noise.window_mean_covariance(sp, 1.3, lags))
    assert float(w.psd(0.2)) == pytest.approx(float(sp.psd(0.2)) * np.sinc(0.26) ** 2, rel=1e-14)
    assert w.f_max == sp.f_max


def test_window_mean_spectrum_serialises_and_maps_sums():
    w = WindowMeanSpectrum(SPECTRA["powerlaw"], 2.0)
    assert Spectrum.from_dict(w.to_dict()) == w
    s = window_mean_spectrum(SPECTRA["sum"], 2.0)
    assert [type(p.base).__name__ for p in s.parts] == ["Lorentzian", "PowerLaw"]
    with pytest.raises(ValueError, match="window"):
        WindowMeanSpectrum(SPECTRA["powerlaw"], 0.0)
    with pytest.raises(ValueError, match="window_mean_spectrum"):
        WindowMeanSpectrum(SPECTRA["sum"], 1.0)


# --- joint window means: empirical covariance ---------------------------------------------------
#: Two passages of contiguous windows (T = 1 s), one overlapping window, a negative start, a
#: far one; and an exact repeat (must give the identical mean).
STARTS = np.array([-1.5, 0.0, 1.0, 2.0, 3.0, 40.3, 41.3, 42.3, 43.3, 42.0, 230.0, 1.0])


def _lrt(x, cov):
    """Likelihood-ratio statistic of N(0, Σ₀) for zero-mean samples x (rows) and its p-value:
    N (tr S − ln det S − n) with S the whitened sample covariance, ~ χ² with n(n+1)/2 dof."""
    n_s, n = x.shape
    lc = np.linalg.cholesky(cov)
    w = np.linalg.solve(lc, x.T)
    s = w @ w.T / n_s
    stat = n_s * (np.trace(s) - np.linalg.slogdet(s)[1] - n)
    return stat, stats.chi2.sf(stat, n * (n + 1) // 2)


@pytest.mark.parametrize("name, lattice", [(n, False) for n in SPECTRA] + [("blwgn", True)],
                         ids=list(SPECTRA) + ["blwgn-lattice"])
def test_window_means_have_the_exact_covariance(name, lattice):
    sp = SPECTRA[name]
    sampler = ls.LimSampler(sp, 1.0)
    n_s = 6000 if name in ("lorentz",) else 3000
    rng = np.random.default_rng(2024)
    # BLWGN, lattice: the window-filtered lattice sampler instead of the Cholesky
    x = sampler.sample(np.broadcast_to(STARTS, (n_s, STARTS.size)), rng,
                       "sampler" if lattice else "auto")
    assert np.array_equal(x[:, 2], x[:, -1])              # repeated start: identical mean
    u = x[:, :-1]
    cov = noise.window_mean_covariance(sp, 1.0, STARTS[:-1, None] - STARTS[None, :-1])
    stat, p = _lrt(u, cov)
    assert p > 1e-4, (stat, p)
    err = sampler.covariance_error
    if name in ("lorentz",) or (name == "blwgn" and not lattice):
        assert err == 0.0
        return
    assert err > 0.0
    if name == "sum":
        return
    # the bound holds for the covariance the lattice sampler realises (computed from its
    # clipped embedding and kernel weights), up to the ~2e-6 σ² of the numerical C_m(τ)
    t = np.unique(STARTS)
    real = sampler.band.implied_covariance(t)
    exact = noise.window_mean_covariance(sp, 1.0, t[:, None] - t[None, :])
    assert np.max(np.abs(real - exact)) <= (err + 2e-6) * float(sp.variance())


def test_window_means_test_can_fail():
    """The covariance test rejects means of a slightly different window (T = 1.1 s)."""
    sp = SPECTRA["lorentz"]
    x = ls.LimSampler(sp, 1.1).sample(np.broadcast_to(STARTS[:-1], (6000, STARTS.size - 1)),
                                      np.random.default_rng(2024))
    cov = noise.window_mean_covariance(sp, 1.0, STARTS[:-1, None] - STARTS[None, :-1])
    assert _lrt(x, cov)[1] < 1e-4


def test_ou_window_means_long_windows_and_many_rows():
    """Windows much longer than the correlation time, tiny steps (a T of 40 µs over hundreds of
    seconds of gaps, the M2 case) and rows in chunks: variance of the means as exact."""
    sigma, rate = 2.0, 2 * math.pi * 1.0
    for t_int in (4e-5, 30.0):
        starts = 500.0 + t_int * np.arange(6) + np.array([0, 0, 0, 0, 0, 1e3])
        x = ls.ou_window_means(sigma, rate, t_int, np.tile(starts, (20000, 1)),
                               np.random.default_rng(5))
        cov = noise.window_mean_covariance(Lorentzian(1.0, 1.0, sided="one").scaled_to_rms(sigma),
                                           t_int, starts[:, None] - starts[None, :])
        assert _lrt(x, cov)[1] > 1e-4


def test_sampler_is_reproducible_and_validates():
    s = ls.LimSampler(SPECTRA["sum"], 1.0)
    a = s.sample(np.tile(STARTS, (5, 1)), np.random.default_rng(1))
    b = s.sample(np.tile(STARTS, (5, 1)), np.random.default_rng(1))
    assert np.array_equal(a, b)
    with pytest.raises(ValueError, match="window"):
        ls.LimSampler(SPECTRA["sum"], -1.0)
    with pytest.raises(ValueError, match="finite"):
        s.sample(np.array([[0.0, np.nan]]), np.random.default_rng(1))


# --- Monte Carlo: new path vs the Cholesky path and vs the whole-scan reference -----------------
SMALL = dict(sigma_uc=450.0, track_pitch=300.0, model="lim", level_kind="rms")
_MC_CASES = {
    "blwgn-1": dict(dof=1, psd_shape="blwgn", f_cut=0.25, rms=60.0),
    "lorentz-2": dict(dof=2, psd_shape="lorentz", f_rolloff=0.1, rms=60.0),
    "powerlaw-1": dict(dof=1, psd_shape="powerlaw", f_low=0.02, f_high=0.5,
                       powerlaw_exponent=1.0, rms=60.0),
    "table-2": dict(dof=2, psd_shape="table",
                    psd_table=[[0.005, 100.0], [0.05, 60.0], [0.2, 80.0], [0.5, 2.0]], rms=60.0),
}
#: Family-wise 95 %: each of the comparisons below at 1 − 0.05/m (Bonferroni).
_N_COMPARISONS = len(_MC_CASES) + 2
_Z = float(stats.norm.isf(0.05 / (2 * _N_COMPARISONS)))


def _differ(a, b):
    p = (a.failures + b.failures) / (a.trials + b.trials)
    se = math.sqrt(max(p * (1 - p), 1e-12) * (1 / a.trials + 1 / b.trials))
    return abs(a.p_fail - b.p_fail) <= _Z * se, (a.p_fail, b.p_fail, _Z * se)


@pytest.mark.parametrize("case", list(_MC_CASES))
def test_lim_counts_agree_with_the_cholesky_path(case):
    sc = Scenario(**SMALL, **_MC_CASES[case])
    # BLWGN: the lattice path forced (else its few windows take the Cholesky themselves)
    fast = mc.run(sc, 3000, 3, executor="serial",
                  options=mc.EngineOptions(lim_path="sampler" if case == "blwgn-1" else "auto"))
    # the Cholesky path with a numerical window covariance runs ~30 trials/s: fewer trials
    numeric = _MC_CASES[case]["psd_shape"] in ("powerlaw", "table")
    old = mc.run(sc, 300 if numeric else 3000, 4, executor="serial",
                 options=mc.EngineOptions(lim_path="cholesky"))
    ok, info = _differ(fast, old)
    assert ok, info
    assert 0.02 < old.p_fail < 0.6, old.p_fail   # a regime where the jitter matters


@pytest.mark.slow
def test_lim_blwgn_lattice_agrees_with_the_reference():
    """BLWGN through the window-filtered lattice sampler (forced) against the whole-scan
    reference (the other spectra's LIM: tests/test_engine_vs_reference.py)."""
    from linkacq import reference

    sc = Scenario(**SMALL, **dict(_MC_CASES["blwgn-1"], dof=2))
    fast = mc.run(sc, 4000, 11, executor="serial", options=mc.EngineOptions(lim_path="sampler"))
    ref = reference.run_reference(sc, 1000, 12)
    ok, info = _differ(fast, ref)
    assert ok, info
    assert 0.02 < ref.p_fail < 0.6, ref.p_fail


def test_lim_m2_many_windows_agrees_with_the_cholesky_path():
    """M2 (90 windows per passage, Lorentzian): the chain against the per-trial Cholesky."""
    from linkacq.scenario import preset

    sc = preset("M2", model="lim", dof=1, sigma_uc=120.0)
    fast = mc.run(sc, 2000, 5, executor="serial")
    old = mc.run(sc, 200, 6, executor="serial", options=mc.EngineOptions(lim_path="cholesky"))
    ok, info = _differ(fast, old)
    assert ok, info
    assert 0.02 < old.p_fail < 0.8, old.p_fail


def test_lim_path_option_is_validated():
    with pytest.raises(ValueError, match="lim_path"):
        mc.EngineOptions(lim_path="fast")
    with pytest.raises(ValueError, match="path"):
        ls.LimSampler(SPECTRA["blwgn"], 1.0).sample(STARTS[None, :], np.random.default_rng(0),
                                                   "cholesky")


@pytest.mark.parametrize("f_r", [1e-9, 1e-3, 1e5])
def test_ou_window_means_extreme_corner_frequencies(f_r):
    """Corners far below and far above 1/T (series and asymptotic branches of the moments)."""
    sp = Lorentzian(1.0, f_r, sided="one").scaled_to_rms(3.0)
    starts = np.array([10.0, 11.0, 12.0, 50.0, 51.0])
    x = ls.LimSampler(sp, 1.0).sample(np.tile(starts, (20000, 1)), np.random.default_rng(8))
    cov = noise.window_mean_covariance(sp, 1.0, starts[:, None] - starts[None, :])
    # (at 1 nHz the means differ by ~1e-3 σ over 40 s: the test then resolves the increments)
    assert _lrt(x, cov)[1] > 1e-4
