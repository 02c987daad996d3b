"""Miss probability of a target offset over 2N tracks with correlated radial jitter: the
correlation matrix, the QMC (any spectrum), transfer-operator (Markov) and linearised forms,
the full-correlation limit (see :mod:`linkacq.trackcorr`)."""

from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtr, ndtri
from scipy.stats import qmc

from .. import runtime
from ..correlated import sov_miss as _sov_miss




#: Seed of the scrambled Sobol points (a fixed rule, not a draw).
QMC_SEED = 20221115
#: Independent scramblings whose spread gives the QMC error estimate.
QMC_SCRAMBLES = 8
#: Sobol points per scrambling, 2^QMC_LOG2.
QMC_LOG2 = 10
#: Cells of the Markov transfer operator over ±MARKOV_SPAN σ.
MARKOV_CELLS = 400
MARKOV_SPAN = 8.0
#: Node counts: "fine" (library default) and "view" (the dashboard's scan-speed curve, ~16×
#: fewer QMC points and fewer cells; its error estimate says what that costs).
RESOLUTIONS = {
    "fine": dict(log2_points=QMC_LOG2, scrambles=QMC_SCRAMBLES, n_cells=MARKOV_CELLS,
                 offset_nodes=6),
    "view": dict(log2_points=8, scrambles=4, n_cells=240, offset_nodes=4),
}


def _error_factor(scrambles):
    """Standard errors of the mean over the scramblings for a 99.9 % two-sided bound
    (Student's t with scrambles − 1 degrees of freedom; 5.41 for 8)."""
    from scipy.stats import t

    return float(t.ppf(0.9995, int(scrambles) - 1))
#: Largest table in T_rev (non-Markov spectra).
TABLE_MAX_NODES = 61
#: Below this largest track correlation |ρ(k T_rev)| a table node uses the linearised form.
WEAK_RHO = 0.02
#: Largest number of tracks of the exact product.
MAX_TRACKS = 16
#: Gauss–Legendre nodes per piece of the offset average (pieces split at |R_d − k D_t|).
OFFSET_NODES = 6
#: Gauss–Legendre nodes per piece of the radius average (pieces [0, σ_uc], [σ_uc, 2σ_uc], …).
RADIUS_NODES = 8


# ------------------------------------------------------------------------------------------
# building blocks
# ------------------------------------------------------------------------------------------
def _tracks(n_tracks):
    n = int(n_tracks)
    if n < 2 or n % 2 or n > MAX_TRACKS:
        raise ValueError(f"n_tracks = {n_tracks!r} is out of range: must be an even number "
                         f"from 2 to {MAX_TRACKS} (2N tracks, Eq. 5)")
    half = n // 2
    k = np.arange(-half + 1, half + 1)
    # nearest first for x_t in [0, D/2]: 0, 1, −1, 2, −2, …  (Genz: most constraining first)
    return k[np.argsort(np.abs(k - 0.25), kind="stable")]


def track_correlation_matrix(acf, revolution_time, n_tracks):
    """Correlation matrix of the frozen radial jitters of 2N successive tracks (Eq. 9–10).

    ``R_ik = ρ(|k_i − k_k| T_rev)`` for the tracks in the order :func:`p_miss_qmc` uses
    (0, 1, −1, 2, −2, …).

    Parameters
    ----------
    acf : callable
        Normalised autocorrelation ρ(τ) (e.g. ``spectrum.autocorrelation``), τ in s.
    revolution_time : float
        Lag between adjacent tracks T_rev [s], ``>= 0``.
    n_tracks : int
        2N, even, 2 … :data:`MAX_TRACKS`.
    """
    k = _tracks(n_tracks)
    lags = np.arange(k.size) * float(revolution_time)
    rho = np.clip(np.asarray(acf(lags), dtype=float), -1.0, 1.0)
    return rho[np.abs(k[:, None] - k[None, :])]


def _check(sigma, detection_radius, pitch):
    s = float(sigma)
    if not (math.isfinite(s) and s > 0.0):
        raise ValueError(f"sigma = {sigma!r} µrad is out of range: must be finite and > 0 µrad")
    for name, v in (("detection_radius", detection_radius), ("pitch", pitch)):
        if not (math.isfinite(float(v)) and float(v) > 0.0):
            raise ValueError(f"{name} = {v!r} µrad is out of range: must be finite and > 0 µrad")
    return s, float(detection_radius), float(pitch)


def _check_target(sigma_uc, r_max):
    su = float(sigma_uc)
    if not (math.isfinite(su) and su > 0.0):
        raise ValueError(f"sigma_uc = {sigma_uc!r} µrad is out of range: must be finite and "
                         f"> 0 µrad")
    if r_max is None:
        return su, su * math.sqrt(-2.0 * math.log(1e-6))
    rm = float(r_max)
    if not (math.isfinite(rm) and rm > 0.0):
        raise ValueError(f"r_max = {r_max!r} µrad is out of range: must be finite and > 0 µrad")
    return su, rm


def _check_speed(scan_speed):
    g = np.atleast_1d(np.asarray(scan_speed, dtype=float))
    if g.size == 0 or not np.all(np.isfinite(g) & (g > 0.0)):
        raise ValueError(f"scan_speed = {scan_speed!r} µrad/s is out of range: must be finite "
                         f"and > 0 µrad/s")
    return g


def full_correlation_p_miss(x_t, sigma, detection_radius, pitch, n_tracks):
    """P(all 2N tracks miss) when every track has the same jitter (ρ = 1).

    The beam misses iff the one jitter j lies outside the union of the intervals
    ``(x_t − k D_t − R_d, x_t − k D_t + R_d)``: ``1 − Φ-mass of that union`` (the limit the
    heuristic of Sec. 4.1 gets wrong, erratum 8).
    """
    s, rd, d = _check(sigma, detection_radius, pitch)
    k = np.sort(_tracks(n_tracks))
    x = np.atleast_1d(np.asarray(x_t, dtype=float))
    lo = (x[:, None] - k * d - rd) / s  # ascending in −k: sort intervals by lower edge
    hi = (x[:, None] - k * d + rd) / s
    order = np.argsort(lo[0])
    lo, hi = lo[:, order], hi[:, order]
    covered = np.zeros(x.size)
    reach = np.full(x.size, -np.inf)
    for i in range(k.size):  # merge sorted intervals
        a = np.maximum(lo[:, i], reach)
        covered += np.clip(ndtr(hi[:, i]) - ndtr(a), 0.0, None) * (hi[:, i] > a)
        reach = np.maximum(reach, hi[:, i])
    return (1.0 - covered) if np.ndim(x_t) else float(1.0 - covered[0])


def p_miss_linearised(x_t, sigma, detection_radius, pitch, corr, n_tracks):
    """First-order (in the correlations) P(all tracks miss) at offset x_t.

    Mehler's expansion ``E[f(X) g(Y)] = Σ_n ρ^n/n! E[f He_n] E[g He_n]`` to first order, for
    every pair of tracks::

        P(x_t) ≈ Π_k P_k [1 + Σ_{i<k} R_ik c_i c_k / (P_i P_k)],   c_k = φ(b_k) − φ(a_k)

    with P_k of Eq. 4, ``a_k = (x_t − kD_t − R_d)/σ``, ``b_k = (x_t − kD_t + R_d)/σ``.  Exact at
    R = 0 (Eq. 5); error O(ρ²).

    Parameters
    ----------
    corr : ndarray
        Correlation matrix in the track order of :func:`track_correlation_matrix`.
    """
    s, rd, d = _check(sigma, detection_radius, pitch)
    k = _tracks(n_tracks)
    x = np.atleast_1d(np.asarray(x_t, dtype=float))[:, None]
    a = (x - k * d - rd) / s
    b = (x - k * d + rd) / s
    p = ndtr(a) + ndtr(-b)  # Eq. 4
    phi = lambda z: np.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi)  # noqa: E731
    c = phi(b) - phi(a)
    r = np.triu(np.asarray(corr, dtype=float), 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(p > 0, c / p, 0.0)
    corr_term = np.einsum("pi,ik,pk->p", q, r, q)
    out = np.prod(p, axis=1) * (1.0 + corr_term)
    out = np.clip(out, 0.0, 1.0)
    return out if np.ndim(x_t) else float(out[0])


def _sobol(dim, log2_n, scrambles):
    # scramble i: SeedSequence(QMC_SEED, spawn_key=(i,)) = SeedSequence(QMC_SEED).spawn(...)[i]
    return np.stack([qmc.Sobol(dim, scramble=True, rng=runtime.generator(QMC_SEED, i))
                     .random_base2(log2_n) for i in range(scrambles)])


def p_miss_qmc(x_t, sigma, detection_radius, pitch, corr, n_tracks, log2_points=QMC_LOG2,
               return_error=False, scrambles=QMC_SCRAMBLES):
    """P(all 2N tracks miss) at offsets x_t for any track correlation matrix (fixed-seed QMC).

    The miss event of Eq. 3 on every track, with the jitters jointly Gaussian
    (covariance σ² corr): Genz's separation of variables on the union of boxes, integrated with
    :data:`QMC_SCRAMBLES` scramblings of 2^``log2_points`` Sobol points from :data:`QMC_SEED`
    (the same value on every call).  The error estimate is the 99.9 % Student-t bound of the
    mean over the ``scrambles`` scramblings.

    Parameters
    ----------
    x_t : float or array_like
        Target offset from track n towards n+1 [µrad].
    sigma, detection_radius, pitch : float
        σ, R_d, D_t [µrad].
    corr : ndarray
        (2N, 2N) correlation matrix, track order of :func:`track_correlation_matrix`.
    n_tracks : int
        2N.
    """
    s, rd, d = _check(sigma, detection_radius, pitch)
    k = _tracks(n_tracks)
    x = np.atleast_1d(np.asarray(x_t, dtype=float))
    corr = np.asarray(corr, dtype=float)
    chol = np.linalg.cholesky(corr + 1e-10 * np.eye(k.size))
    centres = (x[:, None] - k * d) / s
    u = _sobol(k.size - 1, int(log2_points), int(scrambles))
    means = np.stack([_sov_miss(centres, rd / s, chol, us).mean(axis=1) for us in u])
    p = np.clip(means.mean(axis=0), 0.0, 1.0)
    err = _error_factor(scrambles) * means.std(axis=0, ddof=1) / math.sqrt(len(u))
    if not np.ndim(x_t):
        p, err = float(p[0]), float(err[0])
    return (p, err) if return_error else p


def _markov_chain(xs_sigma, rd_sigma, d_sigma, rho, k_sorted, n_cells):
    """Transfer operator of the AR(1) chain j_{k+1} = ρ j_k + sqrt(1−ρ²) σ z (units of σ).

    xs_sigma (P,) offsets, rd_sigma/d_sigma (P,) per row (several σ share one operator),
    rho (Q,) → (Q, P) miss probabilities of all tracks in k_sorted (ascending).
    """
    edges = np.linspace(-MARKOV_SPAN, MARKOV_SPAN, n_cells + 1)
    xc = 0.5 * (edges[1:] + edges[:-1])
    dx = edges[1] - edges[0]
    lo = (xs_sigma[None, :, None] - k_sorted[:, None, None] * d_sigma[None, :, None]
          - rd_sigma[None, :, None])
    hi = lo + 2.0 * rd_sigma[None, :, None]
    cover = np.clip(np.minimum(edges[1:], hi) - np.maximum(edges[:-1], lo), 0.0, None) / dx
    miss = 1.0 - np.clip(cover, 0.0, 1.0)  # (tracks, P, cells), cell-averaged indicators
    p0 = np.diff(ndtr(edges))
    out = np.empty((np.size(rho), xs_sigma.size))
    with runtime.one_blas_thread():  # small products: threads cost
        _propagate(out, p0, miss, xc, edges, np.atleast_1d(rho))
    return out


def _propagate(out, p0, miss, xc, edges, rho):
    for i, r in enumerate(rho):
        v = p0[None, :] * miss[0]
        if abs(r) >= 1.0 - 1e-12:
            for m in miss[1:]:
                v = v * m
        else:
            sd = math.sqrt(1.0 - r * r)
            trans = np.diff(ndtr((edges[None, :] - r * xc[:, None]) / sd), axis=1)
            for m in miss[1:]:
                v = (v @ trans) * m
        out[i] = v.sum(axis=1)


def p_miss_markov(x_t, sigma, detection_radius, pitch, rho, n_tracks, n_cells=MARKOV_CELLS,
                  return_error=False):
    """P(all 2N tracks miss) for Markov (Lorentzian / OU) jitter, ρ between adjacent tracks.

    Track jitters ``j_{k+1} = ρ j_k + sqrt(1 − ρ²) σ z_k`` (Eq. 10 sampled every T_rev:
    ρ(m T_rev) = ρ^m).  The chain is propagated with a transfer operator on ``n_cells`` cells
    over ±8σ (cell-averaged miss indicators).  Error estimate: the difference to the same
    chain on ``n_cells // 2`` cells (the discretisation error falls at least linearly).

    Parameters
    ----------
    rho : float or array_like
        Adjacent-track correlation in [−1, 1]; an array gives one row per value.
    """
    s, rd, d = _check(sigma, detection_radius, pitch)
    k = np.sort(_tracks(n_tracks))
    x = np.atleast_1d(np.asarray(x_t, dtype=float)) / s
    one = np.ones_like(x)
    p = _markov_chain(x, rd / s * one, d / s * one, rho, k, int(n_cells))
    if return_error:
        err = np.abs(p - _markov_chain(x, rd / s * one, d / s * one, rho, k, int(n_cells) // 2))
    shape = lambda a: (a[0, 0] if not np.ndim(x_t) and not np.ndim(rho)  # noqa: E731
                       else a[:, 0] if not np.ndim(x_t) else a[0] if not np.ndim(rho) else a)
    p = np.clip(p, 0.0, 1.0)
    return (shape(p), shape(err)) if return_error else shape(p)


def is_markov(spectrum) -> bool:
    """True for a Lorentzian spectrum (exactly Markov: ρ(τ) = exp(−2π f_r τ), Eq. 10)."""
    return getattr(spectrum, "shape", "") == "lorentzian"


