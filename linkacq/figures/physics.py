"""Physics helpers of the figures that :mod:`linkacq.analytic` does not hold: the exact AR(1)
track chain (Fig. 4), the RMS of a window mean (window-product asymptote), the energy of the
windows of one passage (Fig. 5) and an empirical ACF (Fig. 6)."""

from __future__ import annotations

import math

import numpy as np
from scipy import special

__all__ = ["correlated_chain_p_fail", "empirical_acf", "window_mean_sigma"]


def correlated_chain_p_fail(sigma, detection_radius, pitch, rho, n_tracks=8, n_grid=601,
                            n_offsets=32):
    """P_fail with Markov (AR(1)) jitter correlation ρ between successive tracks (Sec. 4.1).

    The exact counterpart of the heuristic ``P_uc [1 − ρ]`` (erratum 8) for a Lorentzian
    spectrum, whose jitter sampled once per track (frozen during each passage) is an AR(1)
    chain ``X_{k+1} = ρ X_k + sqrt(1 − ρ²) σ Z`` (Ornstein–Uhlenbeck, Eq. 10).  The miss
    probability of 2N tracks at offset x_t is propagated with a transfer operator on a grid of
    ``n_grid`` cells over ±8σ (cell-averaged miss indicators), then averaged over x_t uniform in
    [0, D_t/2] (Eq. 6).  ρ = 0 gives Eq. 5–6 (checked in the tests to 1e-3).

    Parameters
    ----------
    sigma : float
        Per-axis jitter RMS σ [µrad].
    detection_radius : float
        R_d [µrad].
    pitch : float
        D_t [µrad].
    rho : float or array_like
        Correlation between successive tracks, in [0, 1).
    n_tracks : int
        2N tracks, k = −N+1 … N.
    """
    rho = np.atleast_1d(np.asarray(rho, float))
    half = int(n_tracks) // 2
    ks = np.arange(-half + 1, half + 1)
    edges = np.linspace(-8 * sigma, 8 * sigma, n_grid + 1)
    xc = 0.5 * (edges[1:] + edges[:-1])
    dx = edges[1] - edges[0]
    g, wg = np.polynomial.legendre.leggauss(n_offsets)
    xt = 0.25 * pitch * (g + 1.0)
    wt = 0.5 * wg  # weights of the mean over [0, D/2]
    # cell-averaged miss indicator of track k at offset x_t: 1 − |cell ∩ [kD − x_t − R, kD − x_t + R]|/dx
    lo = ks[:, None, None] * pitch - xt[None, :, None] - detection_radius
    hi = lo + 2.0 * detection_radius
    cover = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None) / dx
    miss = 1.0 - np.clip(cover, 0.0, 1.0)  # (tracks, offsets, cells)
    p0 = np.diff(special.ndtr(edges / sigma))  # stationary cell masses
    out = np.empty(rho.size)
    for i, r in enumerate(rho):
        s = sigma * math.sqrt(max(1.0 - r * r, 1e-12))
        # transition x_i -> cell j: mass of N(r x_i, s²) in cell j
        cdf = special.ndtr((edges[None, :] - r * xc[:, None]) / s)
        trans = np.diff(cdf, axis=1)
        v = p0[None, :] * miss[0]
        for k in range(1, ks.size):
            v = (v @ trans) * miss[k]
        out[i] = float(np.sum(v.sum(axis=1) * wt))
    return out if out.size > 1 else float(out[0])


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
