"""Physics helpers of the figures that :mod:`linkacq.analytic` does not hold: the exact AR(1)
track chain (Fig. 4; a wrapper of :mod:`linkacq.trackcorr`), the RMS of a window mean
(window-product asymptote), the energy of the windows of one passage (Fig. 5) and an
empirical ACF (Fig. 6)."""

from __future__ import annotations

import math

import numpy as np

from .. import trackcorr

__all__ = ["correlated_chain_p_fail", "empirical_acf", "window_mean_sigma"]


def correlated_chain_p_fail(sigma, detection_radius, pitch, rho, n_tracks=8):
    """P_fail with Markov (AR(1)) jitter correlation ρ between successive tracks (Sec. 4.1).

    The frozen-passage Lorentzian chain of :func:`linkacq.trackcorr.p_miss_markov`, averaged
    over x_t (Eq. 6): kept here for the figures' public import path.
    """
    return trackcorr.offset_averaged_p_fail(sigma, detection_radius, pitch, int(n_tracks),
                                            rho=rho, method="markov")


def window_mean_sigma(spectrum, t_int, n=4000):
    """RMS of the mean of the jitter over one window of T_int [µrad]: ∫ S₁ sinc²(f T) df."""
    f_hi = spectrum.f_max if math.isfinite(spectrum.f_max) else 50.0 / t_int
    f = np.linspace(0.0, f_hi, n + 1)
    return math.sqrt(float(np.trapezoid(spectrum.psd(f) * np.sinc(f * t_int) ** 2, f)))


#: Windows per passage above which the exact LIM (:func:`linkacq.correlated.lim_p_fail`, 2^(2J)
#: Genz rectangle terms per offset node) is computed with a coarser quadrature: 6 nodes per
#: sub-interval and abseps 1e-5 change P_fail by < 1e-6 relative to 16 nodes / 1e-9 (M1,


def empirical_acf(x, max_lag):
    """Mean normalised autocorrelation of rows of x (biased estimator, FFT)."""
    n = x.shape[-1]
    x = x - x.mean(axis=-1, keepdims=True)
    fx = np.fft.rfft(x, 2 * n, axis=-1)
    ac = np.fft.irfft(fx * np.conj(fx), axis=-1)[..., : max_lag + 1]
    ac = ac.mean(axis=0) / np.arange(n, n - max_lag - 1, -1)
    return ac / ac[0]
