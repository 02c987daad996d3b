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

How P_k is computed, and how exactly.  With one or two windows per passage P_k is the sum of
the 2^(2J) rectangle probabilities, which scipy computes exactly (Φ; Genz's bivariate
algorithm, error ~1e-15).  With more windows a rectangle sum would need scipy's randomised
Genz–Bretz lattice rule per rectangle, which is unseeded (three calls differed in the 7th
digit) and, for the strongly correlated window means of a passage, stops at its point limit
with errors far above the requested ``abseps`` (1.5e-5 per rectangle seen at abseps 1e-9).
Instead P_k is one integral: Genz's separation of variables applied to the miss region itself
(each window mean, given the earlier ones, must lie outside one interval — a union of two
half-lines), evaluated with scrambled Sobol points from a fixed seed (:data:`QMC_SEED`), so
every call gives the same value, on every machine with the same numpy and scipy (their
generator and Sobol scrambling fix the points).  Its error is estimated as 4.07 standard
errors over :data:`QMC_SCRAMBLES` independent scramblings (Student's t, 99.9 % two-sided, if
the scrambled means are normal) and refined per offset until it is ≤ ``abseps`` or the point
limit is reached; :func:`lim_p_fail` with ``return_error=True`` returns the propagated
estimate (M1 at T_int = 1 s, 4 windows, 6 nodes, abseps 1e-5: P_fail 0.02578, error 8e-6).
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.special import ndtr, ndtri
from scipy.stats import multivariate_normal, qmc

from . import analytic, runtime
from .noise import window_mean_covariance

__all__ = ["lim_window_covariance", "lim_window_radii", "lim_p_fail"]

#: Version of the numbers :func:`lim_p_fail` gives (part of the figures' point-store key, so
#: values stored by an earlier algorithm are recomputed, not reused).  2: fixed-seed QMC miss
#: integral for more than two windows (1: scipy's unseeded rectangle sums).
EXACT_LIM_VERSION = 2

#: Largest number of windows per passage handled.
MAX_WINDOWS = 8

#: Seed of the scrambled Sobol points of the miss integral (a fixed rule, not a draw: another
#: seed moves P_fail by about the estimated error).
QMC_SEED = 20220613
#: Independent scramblings whose spread gives the error estimate.
QMC_SCRAMBLES = 16
#: Error estimate = this many standard errors of the mean over the scramblings: Student's t
#: with 15 degrees of freedom exceeds 4.07 with probability 1e-3 (two-sided).
QMC_ERROR_FACTOR = 4.07
#: Sobol points per scrambling: first 2^QMC_MIN_LOG2, doubled while the error is above abseps,
#: at most 2^QMC_MAX_LOG2.  Below ~2^13 points the scrambled means of strongly correlated
#: windows are far from normal (rare large deviations) and their spread understates the error.
QMC_MIN_LOG2, QMC_MAX_LOG2 = 13, 16
#: Elements per working array of the vectorised integral (memory bound: ~16 MB each).
_CHUNK_ELEMENTS = 2_000_000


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
    """P(all windows miss) for radial offsets ``offsets`` (target − track, µrad), vectorised.

    Sum of the 2^(2J) rectangle probabilities of ``dist`` (exact for one or two windows)."""
    n = radii.size
    total = np.zeros(offsets.shape)
    upper_side = np.array(list(itertools.product((False, True), repeat=n)))
    for pattern in upper_side:
        # window mean below c − R (pattern False) or above c + R (pattern True)
        lo = np.where(pattern, offsets[:, None] + radii, -np.inf)
        hi = np.where(pattern, np.inf, offsets[:, None] - radii)
        # exact (no draw) in one or two dimensions; a fixed generator should it ever be used
        # in more
        total += np.atleast_1d(dist.cdf(hi, lower_limit=lo, rng=runtime.generator(QMC_SEED)))
    return np.clip(total, 0.0, 1.0)


def _sobol_points(dim, log2_n):
    """QMC_SCRAMBLES scrambled Sobol sets of 2^log2_n points in [0, 1)^dim, fixed seed."""
    # scramble i: SeedSequence(QMC_SEED, spawn_key=(i,)) = SeedSequence(QMC_SEED).spawn(...)[i]
    return np.stack([qmc.Sobol(dim, scramble=True, rng=runtime.generator(QMC_SEED, i))
                     .random_base2(log2_n) for i in range(QMC_SCRAMBLES)])


def sov_miss(centres, radius, chol, u):
    """Π_i w_i of Genz's separation of variables for "every m_i outside (c_i − R_i, c_i + R_i)".

    m = L z with z standard normal; given z_<i, m_i = s_i + L_ii z_i must avoid
    (c_i − R_i, c_i + R_i), which has probability w_i = Φ(lo) + Φ(−hi); z_i is drawn from that
    union of two half-lines by a measure-preserving map of u_i.  Shapes: centres (P, n) (or
    (P, 1), one centre for every dimension), radius scalar or (n,), chol (n, n),
    u (N, n − 1) → (P, N).  Shared by the correlated windows here and the correlated tracks of
    :mod:`linkacq.trackcorr`.
    """
    n = chol.shape[0]
    centres = np.broadcast_to(np.asarray(centres, dtype=float), (np.shape(centres)[0], n))
    radius = np.broadcast_to(np.asarray(radius, dtype=float), (n,))
    z = np.zeros((centres.shape[0], u.shape[0], n))
    f = np.ones((centres.shape[0], u.shape[0]))
    for i in range(n):
        s_i = z[:, :, :i] @ chol[i, :i]
        c = centres[:, i:i + 1]
        lo = (c - radius[i] - s_i) / chol[i, i]
        hi = (c + radius[i] - s_i) / chol[i, i]
        below, above = ndtr(lo), ndtr(-hi)
        w = below + above
        f *= w
        if i == n - 1:
            break
        v = u[None, :, i] * w
        with np.errstate(divide="ignore"):
            # v < Φ(lo): z_i runs from lo down to −∞; then from +∞ down to hi.  Meeting at
            # ±∞ (where every later window misses as well) keeps the integrand continuous in u,
            # which the QMC rule needs to converge fast.
            z_i = np.where(v < below, ndtri(np.maximum(below - v, 1e-300)),
                           -ndtri(np.maximum(v - below, 1e-300)))
        z[:, :, i] = np.where(w > 0, z_i, 0.0)
    return f


def _track_miss_qmc(offsets, radii, cov, abseps):
    """P(all windows miss) and its error estimate for radial offsets ``offsets`` [µrad].

    Deterministic (fixed-seed scrambled Sobol points); the error is QMC_ERROR_FACTOR standard
    errors over QMC_SCRAMBLES scramblings, refined per offset until ≤ ``abseps`` or 2^QMC_MAX_LOG2 points.
    """
    n = radii.size
    # a relative 1e-12 ridge keeps the Cholesky factor of nearly singular covariances finite
    chol = np.linalg.cholesky(cov + 1e-12 * float(np.max(np.diag(cov))) * np.eye(n))
    p = np.zeros(offsets.size)
    err = np.full(offsets.size, np.inf)
    todo = np.arange(offsets.size)
    for log2_n in range(QMC_MIN_LOG2, QMC_MAX_LOG2 + 1):
        u = _sobol_points(n - 1, log2_n)
        rows = max(1, _CHUNK_ELEMENTS // (u.shape[1] * n))
        for start in range(0, todo.size, rows):
            idx = todo[start:start + rows]
            means = np.stack([sov_miss(offsets[idx][:, None], radii, chol, u_s).mean(axis=1)
                              for u_s in u])  # (scrambles, offsets)
            p[idx] = means.mean(axis=0)
            err[idx] = QMC_ERROR_FACTOR * means.std(axis=0, ddof=1) / np.sqrt(QMC_SCRAMBLES)
        todo = todo[err[todo] > abseps]
        if todo.size == 0:
            break
    return np.clip(p, 0.0, 1.0), err


def lim_p_fail(spectrum, detection_radius, pitch, waist, scan_speed, integration_time,
               e_crit=None, n_tracks=None, nodes=16, abseps=1e-6, return_error=False):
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
        Target absolute error of each track's miss probability P_k (more than two windows:
        the QMC integral is refined until its error estimate is ≤ abseps, at most
        2^QMC_MAX_LOG2 × QMC_SCRAMBLES points; one or two windows: exact rectangle sums).
    return_error : bool
        Also return the error estimate of P_fail from the miss integrals: at each offset
        Σ_k e_k Π_{j≠k} min(1, P_j + e_j) (e_k: the error estimate of P_k), integrated like
        P_fail; 0 for one or two windows.  The Gauss–Legendre offset quadrature's own error is
        not included.

    Returns
    -------
    float, or (float, float) with ``return_error``
        P_fail [probability] (and its error estimate).  The same on every call: no draw.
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
    if n_windows <= 2:
        dist = multivariate_normal(mean=np.zeros(n_windows), cov=cov, allow_singular=True)

        def miss(offsets):
            return _track_miss(offsets, radii, dist), np.zeros(offsets.size)
    else:
        def miss(offsets):
            return _track_miss_qmc(offsets, radii, cov, abseps)
    half_pitch = 0.5 * float(pitch)
    ks = np.arange(-(n_tracks // 2) + 1, n_tracks // 2 + 1)
    kinks = np.abs(float(radii[half]) - ks * float(pitch))
    edges = np.unique(np.concatenate([[0.0, half_pitch], kinks[(kinks > 0) & (kinks < half_pitch)]]))
    gx, gw = np.polynomial.legendre.leggauss(nodes)
    total = error = 0.0
    for a, b in zip(edges[:-1], edges[1:]):
        x = 0.5 * (b - a) * gx + 0.5 * (a + b)
        p_k, e_k = (v.reshape(ks.size, x.size) for v in miss((x[None, :] - ks[:, None]
                                                                * float(pitch)).ravel()))
        integrand = np.prod(p_k, axis=0)
        # |ΔΠ_k P_k| ≤ Σ_k e_k Π_{j≠k} min(1, P_j + e_j)
        upper = np.minimum(1.0, p_k + e_k)
        others = np.array([np.prod(np.delete(upper, k, axis=0), axis=0) for k in range(ks.size)])
        total += 0.5 * (b - a) * np.dot(gw, integrand)
        error += 0.5 * (b - a) * np.dot(gw, np.sum(e_k * others, axis=0))
    if return_error:
        return total / half_pitch, error / half_pitch
    return total / half_pitch
