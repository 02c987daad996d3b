"""Exact LIM probabilities with correlated integration windows (Sec. 4.2, 5.3).

The seed's analytic model (Eq. 5–6) treats the windows of one passage as fully correlated
(one jitter variable per track); its window-product asymptote (Eq. 13) treats them as
independent.  For a Gaussian jitter process both are limits of one exact expression: the
window-mean radial jitters m_j of a passage are jointly Gaussian with the covariance of
:func:`linkacq.noise.window_mean_covariance`, and the LIM misses the target on track k iff
every window mean lies outside its detection interval,

    P_k(x_t) = P( ∩_j |x_t − k D_t − m_j| ≥ R_d(n_j) ),

a sum of 2^(2J) Gaussian rectangle probabilities.  With tracks uncorrelated (as in Eq. 5),
P_fail = (2/D_t) ∫_0^{D_t/2} Π_k P_k(x_t) dx_t (Eq. 6).  This is the number the LIM Monte
Carlo must reproduce whenever the tracks are uncorrelated, whatever the spectrum — and it
explains why the LIM falls below Eq. 6 as soon as the windows decorrelate partially.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.stats import multivariate_normal

from . import analytic
from .noise import window_mean_covariance

__all__ = ["lim_window_covariance", "lim_window_radii", "lim_p_fail"]

#: Largest number of windows per passage handled (2^(2J) rectangle terms per point).
MAX_WINDOWS = 8


def lim_window_covariance(spectrum, integration_time, n_per_side):
    """Covariance [µrad²] of the 2J window means of one passage (windows j = −J … J−1).

    Window j spans [t_ca + j T_int, t_ca + (j+1) T_int] (docs/conventions.md, LIM).
    """
    j = np.arange(-n_per_side, n_per_side)
    lags = (j[:, None] - j[None, :]) * float(integration_time)
    cov = np.asarray(window_mean_covariance(spectrum, float(integration_time), lags.ravel()))
    return cov.reshape(lags.shape)


def lim_window_radii(detection_radius, waist, scan_speed, integration_time, n_per_side,
                     e_crit=None):
    """R_d(n_j) of windows j = −J … J−1: n = 1 for the two touching t_ca, 2 for the next pair…"""
    one_side = analytic.window_radii(detection_radius, waist, scan_speed, integration_time,
                                     n_per_side, e_crit=e_crit)
    j = np.arange(-n_per_side, n_per_side)
    order = np.where(j >= 0, j, -j - 1)  # 0 for j ∈ {−1, 0}, 1 for {−2, 1}, …
    return np.asarray(one_side)[order]


def _track_miss(offsets, radii, dist):
    """P(all windows miss) for radial offsets ``offsets`` (target − track, µrad), vectorised."""
    n = radii.size
    total = np.zeros(offsets.shape)
    upper_side = np.array(list(itertools.product((False, True), repeat=n)))
    for pattern in upper_side:
        # window mean below c − R (pattern False) or above c + R (pattern True)
        lo = np.where(pattern, offsets[:, None] + radii, -np.inf)
        hi = np.where(pattern, np.inf, offsets[:, None] - radii)
        total += np.atleast_1d(dist.cdf(hi, lower_limit=lo))
    return np.clip(total, 0.0, 1.0)


def lim_p_fail(spectrum, detection_radius, pitch, waist, scan_speed, integration_time,
               e_crit=None, n_tracks=None, nodes=16, abseps=1e-9):
    """Exact LIM P_fail for uncorrelated tracks and correlated windows [probability].

    Parameters
    ----------
    spectrum : linkacq.spectra.Spectrum
        Per-axis radial jitter spectrum (one-sided).
    detection_radius, pitch, waist : float
        R_d, D_t, w [µrad] (R_d at ``integration_time``, fixed-R_d mode unless ``e_crit``).
    scan_speed : float
        γ [µrad/s].
    integration_time : float
        T_int [s]; J = max(1, round(T_pass/(2 T_int))) windows on each side.
    n_tracks : int, optional
        2N tracks in the product; default: :func:`linkacq.analytic.auto_tracks` at the
        window-mean RMS.
    nodes : int
        Gauss–Legendre nodes per sub-interval of the offset integral (split at the kinks
        x_t = |R_d − k D_t|).
    abseps : float
        Absolute accuracy of each Gaussian rectangle probability (Genz's algorithm, scipy).
    """
    n_windows = analytic.n_windows_in_passage(detection_radius, scan_speed, integration_time)
    if n_windows > MAX_WINDOWS:
        raise ValueError(f"{n_windows} windows per passage: the exact LIM sum is limited to "
                         f"{MAX_WINDOWS} windows (2^{MAX_WINDOWS} rectangle terms)")
    half = n_windows // 2
    cov = lim_window_covariance(spectrum, integration_time, half)
    radii = lim_window_radii(detection_radius, waist, scan_speed, integration_time, half, e_crit)
    sigma_mean = float(np.sqrt(cov[0, 0]))
    if n_tracks in (None, 0):
        n_tracks = analytic.auto_tracks(sigma_mean, float(radii.max()), pitch)
    dist = multivariate_normal(mean=np.zeros(n_windows), cov=cov, allow_singular=True,
                              abseps=abseps, releps=1e-7)
    half_pitch = 0.5 * float(pitch)
    ks = np.arange(-(n_tracks // 2) + 1, n_tracks // 2 + 1)
    kinks = np.abs(float(radii[half]) - ks * float(pitch))
    edges = np.unique(np.concatenate([[0.0, half_pitch], kinks[(kinks > 0) & (kinks < half_pitch)]]))
    gx, gw = np.polynomial.legendre.leggauss(nodes)
    total = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        x = 0.5 * (b - a) * gx + 0.5 * (a + b)
        integrand = np.ones_like(x)
        for k in ks:
            integrand *= _track_miss(x - k * float(pitch), radii, dist)
        total += 0.5 * (b - a) * np.dot(gw, integrand)
    return total / half_pitch
