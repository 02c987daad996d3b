"""The FFT autocovariance at lattice lags (linkacq.spectra.lattice): against closed forms and the
Filon path, with tolerances from its own error bound (and the Filon path's 1e-6 σ²)."""

import math

import numpy as np
import pytest
from scipy import special

from linkacq import noise
from linkacq.spectra import BLWGN, LINEAR_RTOL, PowerLaw, Spectrum, TabulatedSpectrum
from linkacq.spectra.lattice import ACF_TOL, LatticeAutocovariance, SumLatticeAutocovariance

EPS = 1e-14  # absolute slack [σ²] for the closed forms' own round-off

# lags: small, around the FFT's period N and far beyond it
def _lags(n):
    return np.unique(np.concatenate([np.arange(0, 400), np.arange(400, 5000, 37),
                                     [n - 3, n - 1, n, n + 1, n + 7, 2 * n + 5, 10**6 + 17]]))


def _powerlaw_exact(sp: PowerLaw, tau):
    """C(τ) of a one-sided plateau + f^-α law (α = 1, 2) in closed form (Ci, Si)."""
    s, a, b = float(sp.psd(0.0)), sp.f_low, sp.f_high
    w = 2.0 * np.pi * np.asarray(tau, float)
    out = np.empty(w.shape)
    z = w == 0
    out[z] = float(sp.variance())
    w = w[~z]
    plateau = s * np.sin(w * a) / w
    if sp.exponent == 1.0:      # ∫ s a/f cos(wf) df = s a [Ci(wf)]
        law = s * a * (special.sici(w * b)[1] - special.sici(w * a)[1])
    elif sp.exponent == 2.0:    # ∫ s a²/f² cos(wf) df = s a² [−cos(wf)/f − w Si(wf)]
        def anti(f):
            return -np.cos(w * f) / f - w * special.sici(w * f)[0]
        law = s * a * a * (anti(b) - anti(a))
    else:
        raise ValueError
    out[~z] = plateau + law
    return out


@pytest.mark.parametrize("sp, step", [
    (PowerLaw(1.0, 1.0, 0.01, 1.0, "one"), 0.25),          # M1 band
    (PowerLaw(3.0, 2.0, 0.01, 1.0, "one"), 0.2),
    (PowerLaw(1.0, 1.0, 1.0, 1000.0, "two"), 1 / 4300.0),  # M2 band, non-integer q
    (PowerLaw(2.0, 2.0, 1.0, 1000.0, "one"), 1 / 4000.0),
])
def test_power_law_matches_its_closed_form_within_the_bound(sp, step):
    acf = LatticeAutocovariance(sp, step)
    assert acf.method == "fft" and acf.error_is_bound
    var = float(sp.variance())
    assert acf.error <= ACF_TOL * var
    k = _lags(acf.fft_length)
    got = acf(k)
    want = _powerlaw_exact(sp, k * step)
    assert np.max(np.abs(got - want)) <= acf.error + EPS * var
    # the variance itself (k = 0)
    assert abs(got[0] - var) <= acf.error + EPS * var


def test_the_bound_is_not_vacuous():
    """The bound is within a small factor of the error it bounds (else it would hide nothing)."""
    sp = PowerLaw(1.0, 1.0, 0.01, 1.0, "one")
    acf = LatticeAutocovariance(sp, 0.25)
    k = np.arange(0, 20000)
    err = np.max(np.abs(acf(k) - _powerlaw_exact(sp, k * 0.25)))
    assert err >= 0.05 * acf.error


def _resonance_table(n, lo=0.01, hi=1.0, peaks=(0.08, 0.3)):
    f = lo * (hi / lo) ** (np.arange(n) / (n - 1))
    s = 1.0 / f
    for fp in peaks:
        s = s + 30.0 / fp / (1.0 + (10.0 * (f / fp - fp / f)) ** 2)
    return TabulatedSpectrum(f, s)


@pytest.mark.parametrize("n", [120, 1000])
def test_table_matches_the_filon_path(n):
    """A resonance table (jump at f[0] and f_max): FFT path vs the Filon sum (error <= 1e-6 σ²)."""
    sp = _resonance_table(n)
    acf = LatticeAutocovariance(sp, 0.25)
    assert acf.method == "fft" and acf.error_is_bound
    var = float(sp.variance())
    assert acf.error <= ACF_TOL * var
    k = np.unique(np.concatenate([np.arange(0, 300), np.arange(300, 60000, 997),
                                  [acf.fft_length + 1, 3 * acf.fft_length + 11]]))
    got = acf(k)
    want = np.asarray(sp.autocovariance(k * 0.25))
    assert np.max(np.abs(got - want)) <= acf.error + LINEAR_RTOL * var


def test_table_of_a_lorentzian_matches_the_lorentzian():
    """A dense log table of a Lorentzian from f = 0 to F: C(τ) of the Lorentzian within the
    bound plus the table's own distance to it (∫|S_tab − S_L|, tail above F included)."""
    f_r, big_f = 0.05, 2.0
    f = np.concatenate([[0.0], np.geomspace(1e-4, big_f, 600)])
    s_l = lambda x: 1.0 / (1.0 + (x / f_r) ** 2)  # noqa: E731
    sp = TabulatedSpectrum(f, s_l(f))
    step = 0.125
    acf = LatticeAutocovariance(sp, step)
    fine = np.linspace(0.0, big_f, 2_000_001)
    gap = np.abs(np.asarray(sp.psd(fine)) - s_l(fine))
    dist = float(np.sum(0.5 * (gap[1:] + gap[:-1])) * (fine[1] - fine[0]))
    dist *= 1.01  # the trapezoid of a convex-per-cell gap on 2e6 cells: well within 1 %
    tail = f_r * (0.5 * math.pi - math.atan(big_f / f_r))
    k = np.arange(0, 4000, 3)
    want = 0.5 * math.pi * f_r * np.exp(-2 * math.pi * f_r * k * step)
    assert np.max(np.abs(acf(k) - want)) <= acf.error + dist + tail


def test_sum_of_parts_adds_values_and_bounds():
    a, b = PowerLaw(1.0, 1.0, 0.01, 1.0, "one"), BLWGN(2.0, 0.7)
    step = 0.2
    total = SumLatticeAutocovariance([a, b], step)
    assert total.methods == ["fft", "closed"]
    assert total.error == LatticeAutocovariance(a, step).error
    k = np.arange(0, 3000)
    want = _powerlaw_exact(a, k * step) + np.asarray(b.autocovariance(k * step))
    assert np.max(np.abs(total(k) - want)) <= total.error + EPS * float((a + b).variance())


class _Wrapped(Spectrum):
    """A spectrum known only through psd, variance and f_max (no smooth pieces declared)."""

    shape = ""

    def __init__(self, inner):
        self.inner = inner

    def psd(self, f):
        return self.inner.psd(f)

    def variance(self, f_max=np.inf):
        return self.inner.variance(f_max)

    @property
    def f_max(self):
        return self.inner.f_max

    def _params(self):
        return {}


def test_generic_spectrum_gets_an_estimate():
    inner = PowerLaw(1.0, 2.0, 0.01, 1.0, "one")
    acf = LatticeAutocovariance(_Wrapped(inner), 0.25)
    assert acf.method == "fft" and not acf.error_is_bound
    k = np.arange(0, 5000)
    err = np.max(np.abs(acf(k) - _powerlaw_exact(inner, k * 0.25)))
    assert err <= 2.0 * acf.error  # an estimate, but not off by more than 2×


def test_too_wide_a_band_falls_back_to_filon():
    sp = PowerLaw(1.0, 1.0, 1e-7, 1e3, "one")
    acf = LatticeAutocovariance(sp, 1 / 4000.0)
    assert acf.method == "filon"
    assert acf.error == LINEAR_RTOL * float(sp.variance())
    k = np.array([0, 1, 10, 1000])
    np.testing.assert_allclose(acf(k), sp.autocovariance(k / 4000.0), rtol=0, atol=1e-12)


def test_bad_arguments():
    with pytest.raises(ValueError, match="step"):
        LatticeAutocovariance(PowerLaw(1.0, 1.0, 0.1, 1.0), 0.0)
    from linkacq.spectra import Lorentzian
    with pytest.raises(ValueError, match="f_max = inf"):
        LatticeAutocovariance(Lorentzian(1.0, 1.0), 0.1)


@pytest.mark.parametrize("sp", [PowerLaw(10.0, 1.0, 0.01, 0.5, "two"), _resonance_table(120)])
def test_sampler_covariance_within_its_reported_bound(sp):
    """JitterSampler with the FFT lags: the covariance it realises at the Monte Carlo's kind of
    times (blocks far apart) is within ``covariance_error`` σ² of the Filon C(τ) (+1e-6 σ²)."""
    js = noise.JitterSampler(sp, dt_hint=0.3)
    assert js.lag_table.methods == ["fft"]
    t = np.concatenate([np.arange(20) * 0.3, 400.0 + np.arange(20) * 0.3])
    got = js.implied_covariance(t)
    want = np.asarray(sp.autocovariance(t[:, None] - t[None, :]))
    assert js.covariance_error <= 1e-3
    assert np.max(np.abs(got - want)) / js.variance <= js.covariance_error + LINEAR_RTOL


def test_narrow_band_table_far_from_zero():
    """A band-pass table [100, 100.5] Hz: the grid still puts enough cells inside the band."""
    sp = TabulatedSpectrum([100.0, 100.2, 100.5], [1.0, 2.0, 1.0])
    acf = LatticeAutocovariance(sp, 1 / 402.0)
    assert acf.method == "fft"
    k = np.arange(0, 3000, 7)
    want = np.asarray(sp.autocovariance(k / 402.0))
    assert np.max(np.abs(acf(k) - want)) <= acf.error + LINEAR_RTOL * float(sp.variance())


# --- a jump at the low end of the support: slow + fast parts ---------------------------------
from linkacq.spectra.lattice import split_low_jump  # noqa: E402


@pytest.mark.parametrize("sp", [_resonance_table(120), _resonance_table(1000),
                                TabulatedSpectrum([0.1, 0.5, 2.0, 100.0], [3.0, 3.0, 0.5, 1e-3])])
def test_split_parts_are_nonnegative_and_add_up(sp):
    slow, fast = split_low_jump(sp)
    f = np.concatenate([np.geomspace(float(sp.f[0]), sp.f_max, 200_001), sp.f, slow._f])
    s, a, b = np.asarray(sp.psd(f)), slow.psd(f), np.asarray(fast.psd(f))
    assert np.all(a >= 0) and np.all(a <= s) and np.all(b >= 0)
    np.testing.assert_allclose(a + b, s, rtol=1e-12, atol=0)
    assert float(slow.variance()) + float(fast.variance()) == pytest.approx(float(sp.variance()),
                                                                            rel=1e-12)
    # the fast part starts at ~0 (the jump went to the slow part)
    f_a = float(sp.f[0])
    assert float(fast.psd(f_a * (1 + 1e-12))) <= 1e-3 * float(sp.psd(f_a))


def test_split_only_where_the_support_starts_with_a_jump():
    assert split_low_jump(PowerLaw(1.0, 1.0, 0.01, 1.0)) is None          # support from 0 Hz
    assert split_low_jump(TabulatedSpectrum([0.0, 0.1, 1.0], [1.0, 1.0, 0.1])) is None
    assert split_low_jump(TabulatedSpectrum([0.1, 0.2, 1.0], [0.0, 1.0, 0.1])) is None  # from 0
    assert split_low_jump(TabulatedSpectrum([0.3, 0.5, 1.0], [1.0, 1.0, 0.1])) is None  # too high


@pytest.mark.parametrize("sp, hint, gap", [
    (_resonance_table(120), 0.3, 400.0),                                        # M1 band
    (_resonance_table(120, lo=1.0, hi=1000.0, peaks=(40.0, 300.0)), 3e-4, 0.4),  # M2 band
])
def test_sampler_with_a_slow_part_realises_the_covariance(sp, hint, gap):
    """The slow part (coarse lattice, added at the fine lattice points) and the fast part
    together realise C(τ) within the reported bound, over blocks far apart; the bound is
    the issue's (<= 1e-3 σ²) and smaller than without the split."""
    js = noise.JitterSampler(sp, dt_hint=hint)
    assert len(js.slow_parts) == 1 and js.slow_parts[0].step > 10 * js.step
    t = np.concatenate([np.arange(20) * hint, gap + np.arange(20) * hint])
    got = js.implied_covariance(t)
    want = np.asarray(sp.autocovariance(t[:, None] - t[None, :]))
    assert js.covariance_error <= 1e-3
    assert np.max(np.abs(got - want)) / js.variance <= js.covariance_error + LINEAR_RTOL
    x = js.sample(np.broadcast_to(t, (4000, t.size)), np.random.default_rng(3))
    emp = x.T @ x / x.shape[0]
    # sampling error of a covariance from 4000 rows: sd <= sqrt(2/4000) σ² (Gaussian); 5 sd
    assert np.max(np.abs(emp - want)) / js.variance <= 5 * math.sqrt(2 / 4000)


@pytest.mark.parametrize("seed", range(6))
def test_random_tables_and_steps_stay_within_the_bound(seed):
    """Random tables (log-spaced rows over 1–4 decades, random levels, first row at 0 Hz or
    not) at random lattice steps (q = 2.2 … 8, so odd and even FFT lengths are tried)."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 40))
    lo = 10.0 ** rng.uniform(-3, 1)
    f = lo * np.geomspace(1.0, 10.0 ** rng.uniform(1, 4), n)
    s = 10.0 ** rng.uniform(-2, 2, n)
    if seed % 2:
        f, s = np.concatenate([[0.0], f]), np.concatenate([[s[0]], s])
    sp = TabulatedSpectrum(f, s)
    step = 1.0 / (rng.uniform(2.2, 8.0) * f[-1])
    acf = LatticeAutocovariance(sp, step, tol=10.0 ** rng.uniform(-7, -4))
    k = np.unique(np.concatenate([np.arange(0, 200), rng.integers(0, 10**6, 200)]))
    err = np.max(np.abs(acf(k) - np.asarray(sp.autocovariance(k * step))))
    assert err <= acf.error + LINEAR_RTOL * float(sp.variance()), (acf.method, acf.fft_length)


def test_window_mean_spectrum_of_a_table_is_split_and_realises_its_covariance():
    """The LIM's window means (S₁ sinc²(fT), linkacq.spectra.WindowMeanSpectrum) of a table
    starting with a jump: split like the table, and the sampler's covariance at window starts
    is window_mean_covariance within the reported bound (+ the Filon paths' ~2e-6 σ²)."""
    from linkacq.spectra import WindowMeanSpectrum
    from linkacq.spectra.lattice import split_window_mean

    base = _resonance_table(120)
    sp = WindowMeanSpectrum(base, 1.0)
    slow, fast = split_window_mean(sp)
    f = np.geomspace(0.01, 1.0, 50_001)
    np.testing.assert_allclose(slow.psd(f) + fast.psd(f), sp.psd(f), rtol=1e-12, atol=1e-15)
    js = noise.JitterSampler(sp, dt_hint=0.5)
    assert len(js.slow_parts) == 1 and js.covariance_error <= 1e-3
    t = np.concatenate([np.arange(12) * 0.5, 300.0 + np.arange(12) * 0.5])
    got = js.implied_covariance(t)
    want = noise.window_mean_covariance(base, 1.0, t[:, None] - t[None, :])
    assert np.max(np.abs(got - want)) / js.variance <= js.covariance_error + 4 * LINEAR_RTOL
