"""Tests of linkacq.noise: Timmer–König series, exact sampler, window means.

Statistical tolerances are k standard errors of the estimator (k = 5 unless said), computed from
the sample counts; all seeds are fixed, so the tests are deterministic.
"""

import math

import numpy as np
import pytest
from scipy import integrate, signal

from linkacq import noise
from linkacq.spectra import BLWGN, Lorentzian, PowerLaw, Spectrum, SumSpectrum, TabulatedSpectrum

K_SE = 5.0


def _acov_matrix(sp, t):
    """``C(t_i − t_j)`` evaluated once per distinct lag (numerical C is costly)."""
    lag = np.abs(t[:, None] - t[None, :])
    u, inv = np.unique(lag, return_inverse=True)
    return np.asarray(sp.autocovariance(u))[inv].reshape(lag.shape)


def _cov_se(c_ii, c_jj, c_ij, n):
    """Standard error of the sample covariance of a Gaussian pair from n independent draws."""
    return np.sqrt((c_ii * c_jj + c_ij**2) / n)


# ---------------------------------------------------------------------------------------------
# Timmer & König
# ---------------------------------------------------------------------------------------------
def test_tk_shape_and_variance():
    sp = BLWGN(1.0, 2.0, sided="one")            # σ² = 2 µrad²
    rng = np.random.default_rng(1)
    x = noise.timmer_koenig(sp, 64, 0.1, rng, size=(4000,))
    assert x.shape == (4000, 64)
    n = x.shape[0]
    v = np.mean(x[:, 0] ** 2)                    # one sample per independent series
    var = float(sp.variance())
    assert abs(v - var) < K_SE * var * math.sqrt(2.0 / n)


def test_tk_represented_band_only():
    # power above Nyquist (here 5 Hz) is dropped, not aliased: E[x²] = variance(5 Hz)
    sp = Lorentzian(1.0, 1.0, sided="one")
    rng = np.random.default_rng(2)
    x = noise.timmer_koenig(sp, 32, 0.1, rng, size=20000)
    expect = float(sp.variance(5.0))
    n = x.shape[0]
    assert abs(np.mean(x[:, 3] ** 2) - expect) < K_SE * expect * math.sqrt(2.0 / n)


def test_tk_welch_flat_band():
    sp = BLWGN(1.0, 2.0, sided="one")            # S₁ = 1 µrad²/Hz on [0, 2] Hz
    rng = np.random.default_rng(3)
    n, dt, series, nseg = 2**14, 0.1, 8, 256
    x = noise.timmer_koenig(sp, n, dt, rng, size=series)
    f, p = signal.welch(x, fs=1 / dt, window="hann", nperseg=nseg, noverlap=0,
                        return_onesided=True, axis=-1)
    p = p.mean(axis=0)
    k = series * (n // nseg)                      # independent averaged periodograms
    band = (f > 0.2) & (f < 1.8)
    # each bin ~ S χ²_{2k}/(2k): relative standard error 1/sqrt(k)
    assert np.all(np.abs(p[band] / sp.psd(f[band]) - 1.0) < K_SE / math.sqrt(k))
    assert np.all(p[f > 2.5] < 1e-3)


def test_tk_autocorrelation():
    sp = Lorentzian(1.0, 0.3, sided="one")
    rng = np.random.default_rng(4)
    x = noise.timmer_koenig(sp, 64, 0.1, rng, size=20000)
    lags = np.arange(0, 20)
    emp = np.mean(x[:, :1] * x[:, lags], axis=0)
    # the TK process is the spectrum below Nyquist: its covariance, not the Lorentzian's
    c0 = float(sp.variance(5.0))
    exact = sp.autocovariance(lags * 0.1)
    se = _cov_se(c0, c0, exact, x.shape[0])
    bias = float(sp.variance()) - c0               # dropped power bounds |C_TK − C|
    assert np.all(np.abs(emp - exact) < K_SE * se + bias)


def test_tk_no_wraparound():
    sp = Lorentzian(1.0, 0.5, sided="one")         # ρ(dt) = 0.73, ρ((n−1)dt) ≈ 2e-7
    rng = np.random.default_rng(5)
    n, dt, trials = 50, 0.1, 4000
    x = noise.timmer_koenig(sp, n, dt, rng, size=trials)
    r = np.corrcoef(x[:, 0], x[:, -1])[0, 1]
    assert abs(r - sp.autocorrelation((n - 1) * dt)) < K_SE / math.sqrt(trials)
    # without padding the first and last samples are neighbours on the FFT circle
    y = noise.timmer_koenig(sp, n, dt, np.random.default_rng(5), size=trials, pad=1)
    r1 = np.corrcoef(y[:, 0], y[:, -1])[0, 1]
    assert r1 > 0.6


# ---------------------------------------------------------------------------------------------
# JitterSampler
# ---------------------------------------------------------------------------------------------
BAND_SPECTRA = [
    BLWGN(124.0, 0.25),
    PowerLaw(10.0, 2.0, 0.01, 0.5, "two"),
    TabulatedSpectrum([0.0, 0.1, 0.3], [1.0, 1.0, 0.0]),
]


@pytest.mark.parametrize("sp", BAND_SPECTRA, ids=lambda s: type(s).__name__)
def test_sampler_implied_covariance(sp):
    js = noise.JitterSampler(sp)
    t = np.sort(np.concatenate([np.arange(0, 20, 0.37), 100 + np.arange(0, 20, 0.29), [57.123]]))
    got = js.implied_covariance(t)
    want = _acov_matrix(sp, t)
    err = np.max(np.abs(got - want)) / js.variance
    assert js.interpolation_error <= 1e-9
    # bound = interpolation bound + clipped embedding share + 1e-6 (spectra's numerical C)
    assert err <= js.interpolation_error + js.lebesgue_constant**2 * js.embedding_error + 2e-6
    if isinstance(sp, BLWGN):
        # BLWGN: i.i.d. Nyquist samples + exact sinc convolution, no circulant embedding; the
        # only lattice error is the truncated rank of the far-source tails (NYQUIST_TAIL_TOL)
        assert js._nyq is not None
        assert js.embedding_error <= 2 * noise.NYQUIST_TAIL_TOL
        assert err <= 1e-9
    else:
        assert js.embedding_error < 1e-6


@pytest.mark.parametrize("p", [2, 3])
def test_nyquist_lattice_is_the_sinc_series(p):
    """BLWGN lattice values are Σ_i ξ_i sinc(k/p − i) over ALL sources: the drawn ones by FFT
    convolution (compared with the direct sum on the same normals), the ones beyond both ends
    through the tail factor (its variance compared with a direct sum over 2·10^5 sources)."""
    sp = BLWGN(1.0, 0.25, sided="one")
    js = noise.JitterSampler(sp, oversampling=2 * p)
    assert js._nyq is not None and js._nyq.p == p
    n_c = 90
    got = js._coarse(3, n_c, np.random.default_rng(5)) / math.sqrt(js.variance)
    n = js._nyq.plan(n_c)[0]
    pad, tail = js._nyq.pad, js._nyq.tail(p * n + 1)
    rank = tail.shape[1]
    n_src = n + 2 * pad + 1
    z = np.random.default_rng(5).standard_normal((3, n_src + 2 * rank))   # the same normals
    k = np.arange(n_c)
    a = np.sinc(k[:, None] / p - np.arange(-pad, n + pad + 1)[None, :])
    want = (z[:, :n_src] @ a.T + z[:, n_src:n_src + rank] @ tail[k].T
            + z[:, n_src + rank:] @ tail[p * n - k].T)
    assert np.max(np.abs(got - want)) < 1e-12
    far = np.arange(1, 200001)
    x = pad + k / p
    direct = np.sum(np.sinc(x[:, None] + far[None, :]) ** 2, axis=1)
    direct += np.sin(np.pi * x) ** 2 / (np.pi**2 * (x + far[-1] + 0.5))   # remainder
    assert np.max(np.abs(np.sum(tail[k] ** 2, axis=1) - direct)) < 1e-10


def test_nyquist_lattice_empirical_covariance():
    sp = BLWGN(1.0, 0.25, sided="one")
    js = noise.JitterSampler(sp)
    n, n_c = 20000, 64
    x = js._coarse(n, n_c, np.random.default_rng(9)) / math.sqrt(js.variance)
    emp = x.T @ x / n
    k = np.arange(n_c)
    c = np.sinc(0.5 * (k[:, None] - k[None, :]))
    se = _cov_se(1.0, 1.0, c, n)
    assert np.all(np.abs(emp - c) < K_SE * se)


def test_sampler_ou_exact_at_irregular_times():
    sp = Lorentzian(2.0, 1.0, sided="one")
    js = noise.JitterSampler(sp)
    t = np.array([0.0, 0.05, 0.3, 2.0, 50.0, 50.1, 50.13, 50.13, 300.0])
    n = 20000
    x = js.sample(np.tile(t, (n, 1)), np.random.default_rng(6))
    emp = x.T @ x / n
    c = sp.autocovariance(t[:, None] - t[None, :])
    se = _cov_se(np.diag(c)[:, None], np.diag(c)[None, :], c, n)
    assert np.all(np.abs(emp - c) < K_SE * se)
    assert np.array_equal(x[:, 6], x[:, 7])


def test_sampler_sum_covariance_and_duplicates():
    sp = BLWGN(1.0, 0.5, sided="one") + Lorentzian(1.0, 0.2, sided="one")
    js = noise.JitterSampler(sp)
    assert js.variance == pytest.approx(float(sp.variance()))
    t = np.array([0.0, 0.4, 0.4, 1.3, 7.0, 30.0, 30.2])
    n = 6000
    x = js.sample(np.tile(t, (n, 1)), np.random.default_rng(7))
    assert np.array_equal(x[:, 1], x[:, 2])
    emp = x.T @ x / n
    c = sp.autocovariance(t[:, None] - t[None, :])
    se = _cov_se(np.diag(c)[:, None], np.diag(c)[None, :], c, n)
    assert np.all(np.abs(emp - c) < K_SE * se)


def test_sampler_cross_block_correlation():
    # Sec. 4.1: two 20-s blocks whose starts are 100 s apart; ρ(100 s) = sinc(5.5) = −0.058
    sp = BLWGN(1.0, 0.0275, sided="one")
    js = noise.JitterSampler(sp)
    block = np.arange(0.0, 20.0, 1.0)
    t = np.concatenate([block, 100.0 + block])
    rho = sp.autocorrelation(100.0)
    assert rho < -0.05
    # deterministic: the implied cross-block covariance is C(t_j − t_i) to ~1e-5 σ²
    implied = js.implied_covariance(t + 417.3)[:20, 20:] / js.variance
    want = sp.autocorrelation(t[20:][None, :] - t[:20][:, None])
    assert np.max(np.abs(implied - want)) <= (js.interpolation_error
                                             + js.lebesgue_constant**2 * js.embedding_error)
    # sampled, rows at different absolute times
    n = 8000
    rng = np.random.default_rng(8)
    x = js.sample(t + rng.uniform(0.0, 1000.0, (n, 1)), rng)
    s2 = js.variance
    r = np.mean(x[:, 0] * x[:, 20]) / s2
    assert abs(r - rho) < K_SE * math.sqrt((1 + rho**2) / n)
    cross = (x[:, :20].T @ x[:, 20:]) / n / s2
    assert abs(cross.mean() - want.mean()) < K_SE * math.sqrt(2.0 / n)


def test_sampler_1d_times_rows_and_validation():
    js = noise.JitterSampler(BLWGN(1.0, 1.0))
    x = js.sample(np.linspace(0, 3, 31), np.random.default_rng(0))
    assert x.shape == (31,)
    with pytest.raises(ValueError, match="sorted"):
        js.sample(np.array([[0.0, 2.0, 1.0]]), np.random.default_rng(0))
    with pytest.raises(ValueError, match="Generator"):
        js.sample(np.array([0.0, 1.0]), 42)


class _InfiniteBand(Spectrum):
    shape = ""

    def psd(self, f):
        return np.exp(-np.abs(np.asarray(f, float)))

    def variance(self, f_max=np.inf):
        return 1.0 - np.exp(-np.asarray(f_max, float))

    @property
    def f_max(self):
        return math.inf


def test_sampler_refuses_infinite_band():
    with pytest.raises(ValueError, match="f_max = inf"):
        noise.JitterSampler(_InfiniteBand())
    with pytest.raises(ValueError, match="f_max = inf"):
        noise.JitterSampler(SumSpectrum([BLWGN(1.0, 1.0), _InfiniteBand()]))


def test_dt_hint_keeps_statistics():
    sp = BLWGN(1.0, 0.25)
    js = noise.JitterSampler(sp, dt_hint=0.1)
    assert js.step <= 1.0 + 1e-12 and abs(js.step / 0.1 - round(js.step / 0.1)) < 1e-9
    t = np.arange(0.0, 10.0, 0.1)
    err = np.max(np.abs(js.implied_covariance(t) - sp.autocovariance(t[:, None] - t[None, :])))
    assert err / js.variance <= js.interpolation_error + js.lebesgue_constant**2 * js.embedding_error


# ---------------------------------------------------------------------------------------------
# window means
# ---------------------------------------------------------------------------------------------
def _direct_wmc(sp, w, lag):
    """(1/W²)∫₀^W∫₀^W C(lag + v − u) du dv = (1/W²)∫_{−W}^{W} (W − |s|) C(lag + s) ds."""
    pts = sorted({0.0, -lag} & {x for x in (0.0, -lag) if -w < x < w})
    val, _ = integrate.quad(lambda s: (w - abs(s)) * float(sp.autocovariance(lag + s)), -w, w,
                            points=pts or None, limit=400, epsabs=0, epsrel=1e-11)
    return val / w**2


@pytest.mark.parametrize("sp", [Lorentzian(3.0, 0.05), BLWGN(124.0, 0.25),
                                PowerLaw(10.0, 2.0, 0.01, 0.5, "two")],
                         ids=lambda s: type(s).__name__)
def test_window_mean_covariance_vs_double_integral(sp):
    w = 2.0
    lags = np.array([0.0, 0.3, 1.0, 2.0, 2.7, 5.0, 20.0, 133.3])
    got = noise.window_mean_covariance(sp, w, lags)
    want = np.array([_direct_wmc(sp, w, float(l)) for l in lags])
    tol = 2e-6 if isinstance(sp, PowerLaw) else 1e-9
    assert np.all(np.abs(got - want) <= tol * float(sp.variance()))


@pytest.mark.parametrize("sp", [Lorentzian(3.0, 0.05), BLWGN(124.0, 0.25)],
                         ids=lambda s: type(s).__name__)
def test_window_mean_covariance_large_lags(sp):
    # exact spectral form ∫ S sinc²(fW) cos(2πf lag) df on a fine grid, lags up to 1e4 W
    w = 1.0
    lags = np.array([1e2, 1e3, 1e4]) * w
    got = noise.window_mean_covariance(sp, w, lags)
    if isinstance(sp, Lorentzian):
        a = 2 * math.pi * sp.f_rolloff
        want = float(sp.variance()) * np.exp(-a * lags) * (2 * np.sinh(a * w / 2) / (a * w)) ** 2
    else:
        want = np.array([integrate.quad(lambda f: float(sp.psd(f)) * np.sinc(f * w) ** 2, 0,
                                        sp.f_cut, weight="cos", wvar=2 * math.pi * l,
                                        epsabs=1e-14, limit=2000)[0] for l in lags])
    assert np.all(np.abs(got - want) <= 1e-9 * float(sp.variance()))


def test_window_mean_covariance_vs_tk_monte_carlo():
    sp = BLWGN(1.0, 0.5, sided="one")
    w, dt, trials = 1.0, 0.02, 4000
    m = int(round(w / dt))
    x = noise.timmer_koenig(sp, 3 * m, dt, np.random.default_rng(9), size=trials)
    # midpoint-rule window means (TK samples sit at (k + ½)·dt of each window)
    means = x.reshape(trials, 3, m).mean(axis=-1)
    emp = means.T @ means / trials
    lags = w * np.abs(np.arange(3)[:, None] - np.arange(3)[None, :])
    c = noise.window_mean_covariance(sp, w, lags)
    se = _cov_se(np.diag(c)[:, None], np.diag(c)[None, :], c, trials)
    assert np.all(np.abs(emp - c) < K_SE * se)


def test_sample_window_means_covariance():
    sp = BLWGN(2.0, 0.4) + Lorentzian(1.0, 0.1)
    starts = np.array([0.0, 1.0, 2.0, 2.0, 3.5, 60.0, 61.0])
    n = 20000
    x = noise.sample_window_means(sp, 1.0, np.tile(starts, (n, 1)), np.random.default_rng(10))
    assert np.array_equal(x[:, 2], x[:, 3])
    emp = x.T @ x / n
    c = noise.window_mean_covariance(sp, 1.0, starts[:, None] - starts[None, :])
    se = _cov_se(np.diag(c)[:, None], np.diag(c)[None, :], c, n)
    assert np.all(np.abs(emp - c) < K_SE * se)


# ---------------------------------------------------------------------------------------------
# reproducibility
# ---------------------------------------------------------------------------------------------
def test_reproducible_and_no_global_rng():
    sp = BLWGN(1.0, 0.5) + Lorentzian(1.0, 0.2)
    times = np.sort(np.random.default_rng(0).uniform(0, 200, (5, 40)), axis=1)
    np.random.seed(123)
    state = np.random.get_state()[1].copy()
    js = noise.JitterSampler(sp)
    for f in (lambda r: noise.timmer_koenig(sp, 100, 0.1, r, size=3),
              lambda r: js.sample(times, r),
              lambda r: noise.sample_window_means(sp, 1.0, times[:, :8], r)):
        a = f(np.random.default_rng(42))
        b = f(np.random.default_rng(42))
        assert np.array_equal(a, b)
        assert not np.array_equal(a, f(np.random.default_rng(43)))
    assert np.array_equal(np.random.get_state()[1], state)


def test_polyphase_interpolation_matches_direct_kernel():
    """The grid (polyphase) path evaluates the kernel once per phase and row; on the same
    lattice draw it must give the per-sample kernel's values to round-off, for hints below
    and above the lattice step and for rows off the grid (direct path)."""
    sp = BLWGN(124.0, 0.25)
    for hint in (1 / 6, 0.1, 3.0):
        js = noise.JitterSampler(sp, dt_hint=hint)
        base = np.concatenate([b * 97 * hint + np.arange(40) * hint for b in range(4)])
        t = base + np.random.default_rng(0).uniform(0, 1000, (20, 1))
        t[3] = np.sort(t[3] + np.random.default_rng(1).uniform(0, 0.01, t.shape[1]))  # off grid
        a = js.sample(t, np.random.default_rng(1))
        unit, js._grid_unit = js._grid_unit, None
        b = js.sample(t, np.random.default_rng(1))
        js._grid_unit = unit
        assert np.max(np.abs(a - b)) <= 1e-11 * math.sqrt(js.variance)
        assert np.any(a != b)                    # the grid path did run
