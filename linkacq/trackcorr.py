"""Exact correlated-track failure probability for any jitter spectrum (Sec. 4.1, erratum 8).

The seed's Eq. 5 treats the radial jitters j_k of the 2N tracks k = −N+1 … N nearest the target
as independent, and Sec. 4.1 interpolates towards correlated tracks with the heuristic
``P_uc [1 − ρ(T_rev)]`` (:func:`linkacq.analytic.correlated_track_p_fail`), which vanishes at
full correlation (erratum 8).  Here the jitter is frozen during each passage (as in Eq. 3–6)
but the 2N values are *jointly* Gaussian, with the spectrum's autocorrelation (Eq. 9–10) at the
lags between the passages, ``cov(j_i, j_k) = σ² ρ(|i − k| T_rev(r))``, where
``T_rev(r) = 2π r/γ`` is the revolution time at the target's radius r (Eq. 8 is its mean over
the Rayleigh-distributed r).  All tracks miss a target at offset x_t from track n iff

    ∩_k { |x_t − k D_t − j_k| ≥ R_d }                                      (Eq. 3 per track)

so ``P(x_t, r)`` is the Gaussian probability of a union of boxes (each coordinate outside one
interval).  Three evaluations:

* :func:`p_miss_qmc` — any correlation matrix: Genz's separation of variables applied to the miss
  region itself (each j_k, given the earlier ones, must avoid one interval), integrated with
  scrambled Sobol points from a fixed seed (the same rule as :mod:`linkacq.correlated`), with
  an error estimate from the spread over independent scramblings.  Deterministic.
* :func:`p_miss_markov` — Lorentzian (Ornstein–Uhlenbeck) jitter, exactly Markov from track to
  track (ρ(k T) = ρ^k, Eq. 10): a transfer operator on a grid of cells, with an error estimate
  from the same chain on a grid of half the cells.
* :func:`p_miss_linearised` — first order in the correlations (Mehler's expansion of the
  bivariate normal): ``Π_k P_k [1 + Σ_{i<k} ρ_ik c_i c_k / (P_i P_k)]`` with P_k of Eq. 4 and
  ``c_k = φ(b_k) − φ(a_k)``, ``a_k, b_k = (x_t − kD_t ∓ R_d)/σ``; valid for |ρ| ≪ 1.

Both limits hold exactly: ρ = 0 gives Eq. 5 (and, averaged, Eq. 6); ρ = 1 (one jitter shared by
all tracks) gives the Gaussian mass outside the union of the 2N intervals.

:func:`p_fail` averages ``P(x_t, r)`` over x_t uniform on [0, D_t'/2] (Eq. 6) and over r
Rayleigh-distributed (σ_uc per axis) and truncated at the scan extent R_max (targets beyond it
are "outside the scan", docs/conventions.md).  Because P depends on r and γ only through
T_rev(r) = 2πr/γ, the offset-averaged probability is tabulated once on a grid of T_rev (or of
ρ for the Markov form) and interpolated; :func:`p_fail_vs_scan_speed` does a whole scan-speed
curve that way (σ up to f_crit(γ), Eq. 15, interpolated between a few σ nodes).

Scope and what it leaves out (say so where it is used):

* frozen passages in :func:`p_fail`: the jitter is constant during one passage, as in
  Eq. 3–6.  For the LIM, :func:`lim_p_fail` drops that assumption: the window means of all
  windows of all 2N tracks are jointly Gaussian (the exact LIM of :mod:`linkacq.correlated`
  with correlated tracks), and it agrees with the LIM Monte Carlo (scripts/validate_trackcorr.py).
  The HSM with jitter that changes within T_pass = 2R_d/γ detects more often than the frozen
  model says: with the full RMS the frozen model is an upper bound of the HSM (a beam within
  R_d at closest approach is detected), 3 % (ρ(T_pass) = 0.997) to 40 % (ρ(T_pass) = 0.91)
  above the M2 Monte Carlo; a continuous-time HSM form is not implemented.
* uniform lags k T_rev(r): for the Archimedean spiral the lag between tracks i and k is
  (k − i) T_rev at the radius midway between them, i.e. the uniform lag is exact to relative
  order N D_t / r; tracks inside the scan centre are kept (P(r < N D_t) is small).
* tangential jitter (2 dof) moves a frozen beam along its track and does not change the
  radial miss event: the model is the same for 1 and 2 dof.
"""

from __future__ import annotations

import math

import numpy as np
import threadpoolctl
from scipy import interpolate
from scipy.special import ndtr, ndtri
from scipy.stats import qmc

from . import analytic

__all__ = [
    "QMC_SEED",
    "default_tracks",
    "full_correlation_p_miss",
    "is_markov",
    "lim_p_fail",
    "offset_averaged_p_fail",
    "p_fail",
    "p_fail_vs_scan_speed",
    "p_miss_linearised",
    "p_miss_markov",
    "p_miss_qmc",
    "scales_entries",
    "scenario_p_fail",
    "track_correlation_matrix",
]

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
    seeds = np.random.SeedSequence(QMC_SEED).spawn(scrambles)
    return np.stack([qmc.Sobol(dim, scramble=True, rng=np.random.default_rng(sd))
                     .random_base2(log2_n) for sd in seeds])


def _sov_miss(centres, radius, chol, u):
    """Genz's separation of variables for "every j_i outside (c_i − R, c_i + R)".

    centres (P, n) in units of σ; radius scalar or (n,); chol (n, n); u (M, n − 1) →
    integrand values (P, M).
    """
    n = centres.shape[1]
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
            z_i = np.where(v < below, ndtri(np.maximum(below - v, 1e-300)),
                           -ndtri(np.maximum(v - below, 1e-300)))
        z[:, :, i] = np.where(w > 0, z_i, 0.0)
    return f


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
    with threadpoolctl.threadpool_limits(1, user_api="blas"):  # small products: threads cost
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


# ------------------------------------------------------------------------------------------
# averages over the offset (Eq. 6) and the target radius
# ------------------------------------------------------------------------------------------
def _offset_nodes(detection_radius, pitch, n_tracks, nodes=OFFSET_NODES):
    """Gauss–Legendre nodes and weights of the mean over x_t ∈ [0, D/2], split at |R − kD|."""
    half = 0.5 * pitch
    k = _tracks(n_tracks)
    kinks = np.abs(detection_radius - k * pitch)
    edges = np.unique(np.concatenate([[0.0, half], kinks[(kinks > 0) & (kinks < half)]]))
    g, w = np.polynomial.legendre.leggauss(int(nodes))
    xs, ws = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        xs.append(0.5 * (b - a) * g + 0.5 * (a + b))
        ws.append(0.5 * (b - a) * w / half)
    return np.concatenate(xs), np.concatenate(ws)


def offset_averaged_p_fail(sigma, detection_radius, pitch, n_tracks, *, spectrum=None,
                           revolution_time=None, rho=None, method="auto",
                           return_error=False, resolution="fine"):
    """``(2/D_t) ∫_0^{D_t/2} P(x_t) dx_t`` (Eq. 6) with correlated tracks, at one T_rev.

    Give either ``spectrum`` and ``revolution_time`` (T_rev [s], lags k T_rev), or ``rho``
    (adjacent-track correlation of a Markov chain).  ``method``: "markov" (transfer operator,
    Lorentzian or ``rho``), "qmc" (any spectrum), "linearised" (first order in ρ), "auto"
    (markov where exact, else qmc).  Array ``revolution_time`` or ``rho`` → array out.
    ``resolution``: a key of :data:`RESOLUTIONS` (node counts).
    """
    s, rd, d = _check(sigma, detection_radius, pitch)
    if resolution not in RESOLUTIONS:
        raise ValueError(f"resolution = {resolution!r} is unknown: choose "
                         f"{' or '.join(RESOLUTIONS)}")
    res = RESOLUTIONS[resolution]
    xs, ws = _offset_nodes(rd, d, n_tracks, res["offset_nodes"])
    if rho is None:
        if spectrum is None or revolution_time is None:
            raise ValueError("give spectrum and revolution_time, or rho")
        taus = np.atleast_1d(np.asarray(revolution_time, dtype=float))
        if method == "auto":
            method = "markov" if is_markov(spectrum) else "qmc"
        if method == "markov":
            if not is_markov(spectrum):
                raise ValueError(f"method = 'markov' needs a Lorentzian spectrum, got "
                                 f"{getattr(spectrum, 'shape', type(spectrum).__name__)!r}")
            rhos = np.asarray(spectrum.autocorrelation(taus), dtype=float)
        corrs = None if method == "markov" else [
            track_correlation_matrix(spectrum.autocorrelation, t, n_tracks) for t in taus]
        scalar = not np.ndim(revolution_time)
    else:
        rhos = np.atleast_1d(np.asarray(rho, dtype=float))
        scalar = not np.ndim(rho)
        if method == "auto":
            method = "markov"
        k = _tracks(n_tracks)
        lag = np.abs(k[:, None] - k[None, :])
        corrs = None if method == "markov" else [float(r) ** lag for r in rhos]
    if method == "markov":
        p, e = p_miss_markov(xs, s, rd, d, rhos, n_tracks, n_cells=res["n_cells"],
                             return_error=True)
        p, e = np.atleast_2d(p), np.atleast_2d(e)
        val, err = p @ ws, e @ ws
    elif method == "qmc":
        pe = [p_miss_qmc(xs, s, rd, d, c, n_tracks, return_error=True,
                         log2_points=res["log2_points"], scrambles=res["scrambles"])
              for c in corrs]
        val = np.array([a @ ws for a, _ in pe])
        err = np.array([b @ ws for _, b in pe])
    elif method == "linearised":
        val = np.array([p_miss_linearised(xs, s, rd, d, c, n_tracks) @ ws for c in corrs])
        err = np.full(val.shape, np.nan)  # O(ρ²): no estimate
    else:
        raise ValueError(f"method = {method!r} is unknown: choose auto, markov, qmc or linearised")
    if scalar:
        val, err = float(val[0]), float(err[0])
    return (val, err) if return_error else val


def _radius_nodes(sigma_uc, r_max, nodes=RADIUS_NODES):
    """Nodes r and weights of the Rayleigh(σ_uc) density truncated at R_max (normalised)."""
    su, rm = float(sigma_uc), float(r_max)
    edges = np.unique(np.clip(np.array([0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.5, 6.0]) * su, 0.0, rm))
    edges = np.append(edges[edges < rm], rm)
    g, w = np.polynomial.legendre.leggauss(int(nodes))
    rs, ws = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        r = 0.5 * (b - a) * g + 0.5 * (a + b)
        rs.append(r)
        ws.append(0.5 * (b - a) * w * r / su**2 * np.exp(-0.5 * (r / su) ** 2))
    r, wt = np.concatenate(rs), np.concatenate(ws)
    return r, wt / (1.0 - math.exp(-0.5 * (rm / su) ** 2))  # truncated at R_max


def default_tracks(sigma, detection_radius, pitch):
    """2N of the correlated product: the automatic count of Eq. 5 (relative tolerance 1e-6 for
    uncorrelated tracks), at least 4, at most :data:`MAX_TRACKS`."""
    n = int(analytic.auto_tracks(float(sigma), float(detection_radius), float(pitch)))
    return int(min(MAX_TRACKS, max(4, n + n % 2)))


class _Table:
    """Offset-averaged P_fail tabulated over T_rev (or ρ) at one σ, interpolated in log T_rev."""

    def __init__(self, sigma, detection_radius, pitch, n_tracks, spectrum, tau_lo, tau_hi,
                 method, n_nodes, resolution="fine"):
        self.markov = method == "markov" or (method == "auto" and is_markov(spectrum))
        if self.markov:
            # P is smooth in ρ ∈ [0, 1]: nodes dense near ρ = 1 (where it changes fastest)
            q = np.linspace(0.0, 1.0, n_nodes)
            self.fr = spectrum.f_rolloff
            self.nodes = 1.0 - q**2
            vals, errs = offset_averaged_p_fail(sigma, detection_radius, pitch, n_tracks,
                                                rho=self.nodes, method="markov",
                                                return_error=True, resolution=resolution)
            order = np.argsort(self.nodes)
            self.nodes, vals, errs = self.nodes[order], vals[order], errs[order]
        else:
            # ~6 nodes per decade of T_rev (odd count), at least n_nodes
            decades = math.log10(max(tau_hi / tau_lo, 1.0 + 1e-12))
            n = min(TABLE_MAX_NODES, max(int(n_nodes), 2 * math.ceil(3.0 * decades) + 1))
            self.nodes = np.geomspace(tau_lo, tau_hi, n)
            k = np.arange(1, _tracks(n_tracks).size)
            rho_max = np.max(np.abs(np.asarray(spectrum.autocorrelation(
                k[None, :] * self.nodes[:, None]), dtype=float)), axis=1)
            # weak correlation: the linearised form (error O(ρ²)); else the exact method
            weak = (rho_max < WEAK_RHO) & (method == "auto")
            vals, errs = np.empty(n), np.empty(n)
            if weak.any():
                vals[weak] = offset_averaged_p_fail(
                    sigma, detection_radius, pitch, n_tracks, spectrum=spectrum,
                    revolution_time=self.nodes[weak], method="linearised")
                errs[weak] = (k.size * rho_max[weak]) ** 2 * vals[weak]  # second order
            if (~weak).any():
                vals[~weak], errs[~weak] = offset_averaged_p_fail(
                    sigma, detection_radius, pitch, n_tracks, spectrum=spectrum,
                    revolution_time=self.nodes[~weak], method=method, return_error=True,
                    resolution=resolution)
            self.nodes = np.log(self.nodes)
        with np.errstate(all="ignore"):  # flat stretches: pchip's harmonic mean of 0 slopes
            self.spline = interpolate.PchipInterpolator(self.nodes, vals)
            # every other node: the interpolation error estimate (an odd count keeps both ends)
            self.coarse = interpolate.PchipInterpolator(self.nodes[::2], vals[::2])
        self.err = float(np.max(errs))

    def _x(self, tau):
        tau = np.asarray(tau, dtype=float)
        if self.markov:
            x = np.exp(-2.0 * math.pi * self.fr * tau)
        else:
            x = np.log(np.clip(tau, np.exp(self.nodes[0]), np.exp(self.nodes[-1])))
        return np.clip(x, self.nodes[0], self.nodes[-1])

    def __call__(self, tau):
        return self.spline(self._x(tau))

    def interpolation_error(self, tau, weights):
        """|fine − coarse table| of the weighted average (per row of ``tau``)."""
        x = self._x(tau)
        return np.abs((self.spline(x) - self.coarse(x)) @ weights)


def p_fail(sigma, detection_radius, pitch, spectrum, sigma_uc, scan_speed, r_max=None,
           n_tracks=None, method="auto", return_error=False, table_nodes=13,
           resolution="fine"):
    """Exact frozen-passage P_fail with correlated tracks, averaged over offset and radius.

    ``P_fail = ∫ p(r) (2/D_t) ∫_0^{D_t/2} P(x_t, r) dx_t dr`` with p(r) the Rayleigh density
    (σ_uc per axis) truncated at R_max and P(x_t, r) the probability that all 2N tracks miss
    when their jitters are jointly Gaussian with correlation ρ(|i − k| T_rev(r)),
    T_rev(r) = 2πr/γ (Eq. 8–10).  ρ = 0 gives Eq. 6; see the module docstring for the model.

    Parameters
    ----------
    sigma : float
        Radial jitter RMS σ [µrad] (the analytic model's: up to f_crit, Eq. 15).
    detection_radius : float
        R_d [µrad] (the operating radius).
    pitch : float
        D_t' [µrad] (effective pitch, Eq. 7).
    spectrum : linkacq.spectra.Spectrum
        Per-axis jitter spectrum (only its autocorrelation is used).
    sigma_uc : float
        σ_uc [µrad].
    scan_speed : float or array_like
        γ [µrad/s]; an array gives one P_fail per γ (one table serves them all).
    r_max : float, optional
        Scan extent R_max [µrad] (default: the radius holding 1 − 1e-6 of the targets).
    n_tracks : int, optional
        2N (default :func:`default_tracks`).
    method : {"auto", "markov", "qmc", "linearised"}
    return_error : bool
        Also return an error estimate: the largest error estimate of the table's nodes (QMC
        spread or grid halving) plus the change when every other node is dropped from the
        interpolation (largest over γ).
    table_nodes : int
        Nodes of the table in T_rev (or ρ); odd.
    resolution : str
        Node counts, a key of :data:`RESOLUTIONS`.
    """
    s, rd, d = _check(sigma, detection_radius, pitch)
    sigma_uc, r_max = _check_target(sigma_uc, r_max)
    n_tracks = n_tracks or default_tracks(s, rd, d)
    g = _check_speed(scan_speed)
    r, wr = _radius_nodes(sigma_uc, r_max)
    taus = 2.0 * math.pi * r[None, :] / g[:, None]  # T_rev(r) at each γ
    table = _Table(s, rd, d, n_tracks, spectrum, taus.min(), taus.max(), method, table_nodes,
                   resolution)
    out = table(taus) @ wr
    out = np.clip(out, 0.0, 1.0)
    err = table.err + float(np.max(table.interpolation_error(taus, wr)))
    if not np.ndim(scan_speed):
        out = float(out[0])
    return (out, err) if return_error else out


def scenario_p_fail(scenario, method="auto", return_error=False):
    """Exact correlated-track P_fail of a scenario.

    * LIM (``scenario.model == "lim"``): :func:`lim_p_fail` — correlated tracks and correlated
      windows, window means from the whole spectrum, R_d(n) from the scenario's E_crit.
    * HSM, NLPM: :func:`p_fail` (frozen passages) with ``σ = spectrum.rms(f_crit)`` (Eq. 15),
      R_d = :func:`linkacq.analytic.operating_radius` — the analytic model's inputs.  For the
      HSM this is an upper bound of the Monte Carlo when σ is the full RMS (a frozen beam that
      detects at closest approach also detects in continuous time), close to it where the
      jitter barely changes during a passage (ρ(T_pass) → 1).

    D_t' = D_t + drift per revolution (Eq. 7), R_max of the scenario, 2N =
    ``scenario.analytic_tracks`` or the default.  Without jitter: the σ → 0 limit of Eq. 6.
    """
    sc = scenario
    spec = sc.spectrum()
    rd = analytic.operating_radius(sc)
    has_jitter = spec is not None and float(spec.variance()) > 0.0
    if has_jitter and sc.model == "lim":
        return lim_p_fail(spec, rd, sc.effective_pitch, sc.waist, sc.scan_speed,
                          sc.integration_time, sc.sigma_uc, r_max=sc.r_max,
                          e_crit=analytic.scenario_e_crit(sc),
                          n_tracks=sc.analytic_tracks or None, return_error=return_error)
    sigma = 0.0
    if has_jitter:
        sigma = float(analytic.band_limited_sigma(spec, float(analytic.critical_frequency(
            sc.scan_speed, rd))))
    if not sigma > 0.0:
        p = float(analytic.p_fail(0.0, rd, sc.track_pitch, drift_per_rev=sc.drift_per_rev))
        return (p, 0.0) if return_error else p
    return p_fail(sigma, rd, sc.effective_pitch, spec, sc.sigma_uc, sc.scan_speed,
                  r_max=sc.r_max, n_tracks=sc.analytic_tracks or None, method=method,
                  return_error=return_error)


def scales_entries(scenario) -> dict:
    """The exact correlated-track P_fail for ``linkacq scales``, next to the heuristic.

    Keys: ``p_fail_track_correlated_exact`` (:func:`scenario_p_fail`; None where it does not
    apply), ``p_fail_track_correlated_exact_error`` (its error estimate) and
    ``p_fail_track_correlated_exact_model`` (which form was used, or why none).
    """
    sc = scenario
    lim = sc.model == "lim"
    spec = sc.spectrum()
    if spec is None or not float(spec.variance()) > 0.0:
        form = "no jitter: the σ → 0 limit of Eq. 6"
    elif lim:
        form = "correlated tracks and windows (LIM, fixed-seed QMC)"
    else:
        form = ("frozen passages, σ up to f_crit, "
                + ("Markov transfer operator (Lorentzian)" if is_markov(spec)
                   else "fixed-seed QMC"))
    try:
        p, e = scenario_p_fail(sc, return_error=True)
    except (ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
        return {"p_fail_track_correlated_exact": None,
                "p_fail_track_correlated_exact_error": None,
                "p_fail_track_correlated_exact_model": f"not computed: {exc}"}
    return {"p_fail_track_correlated_exact": float(p),
            "p_fail_track_correlated_exact_error": float(e),
            "p_fail_track_correlated_exact_model": form}


def p_fail_vs_scan_speed(sigma, detection_radius, pitch, spectrum, sigma_uc, scan_speeds,
                         r_max=None, n_tracks=None, method="auto", sigma_nodes=7,
                         table_nodes=13, resolution="fine", return_error=False):
    """Exact correlated-track P_fail for many scan speeds, σ depending on γ (e.g. Eq. 15).

    ``sigma`` has one σ per γ.  Where σ varies, the correction factor of the correlations,
    ``P_exact / P_uc`` (P_uc: Eq. 6 with the same 2N tracks), is computed at ``sigma_nodes``
    Chebyshev–Lobatto nodes of log σ (each node: one T_rev table serving every γ, see
    :func:`p_fail`) and interpolated by the Lagrange polynomial through them; the curve is
    ``P_uc(σ(γ)) × factor``.  The factor is smooth in σ and tends to 1 where the tracks
    decorrelate, where P itself spans many decades.  2N is chosen at the largest σ.

    Returns
    -------
    ndarray, or (ndarray, float) with ``return_error``
        P_fail per γ (and the largest error estimate of the nodes: QMC / grid and table
        interpolation; the σ interpolation's own error is not included).
    """
    g = np.asarray(scan_speeds, dtype=float)
    sig = np.broadcast_to(np.asarray(sigma, dtype=float), g.shape)
    lo, hi = float(sig.min()), float(sig.max())
    n_tracks = n_tracks or default_tracks(hi, detection_radius, pitch)
    kw = dict(r_max=r_max, n_tracks=n_tracks, method=method, table_nodes=table_nodes,
              resolution=resolution, return_error=True)
    if hi - lo <= 1e-9 * hi:
        out, err = p_fail(hi, detection_radius, pitch, spectrum, sigma_uc, g, **kw)
        return (np.asarray(out), err) if return_error else np.asarray(out)
    m = max(2, int(sigma_nodes))
    t = np.cos(math.pi * np.arange(m) / (m - 1))  # Chebyshev–Lobatto on [−1, 1]
    x_nodes = 0.5 * (math.log(lo) + math.log(hi)) + 0.5 * (math.log(hi) - math.log(lo)) * t
    s_nodes = np.exp(x_nodes)
    factors, err = [], 0.0
    for sn in s_nodes:
        p, e = p_fail(sn, detection_radius, pitch, spectrum, sigma_uc, g, **kw)
        p_uc = float(analytic.p_fail(sn, detection_radius, pitch, n_tracks=n_tracks))
        factors.append(np.asarray(p) / p_uc if p_uc > 0 else np.ones(g.shape))
        err = max(err, e)
    factors = np.stack(factors)  # (nodes, γ)
    x = np.log(sig)
    basis = np.ones((m, g.size))  # Lagrange basis at each γ's log σ
    for j in range(m):
        for i in range(m):
            if i != j:
                basis[j] *= (x - x_nodes[i]) / (x_nodes[j] - x_nodes[i])
    factor = np.sum(basis * factors, axis=0)
    p_uc = np.asarray(analytic.p_fail(sig, detection_radius, pitch, n_tracks=n_tracks))
    out = np.clip(p_uc * factor, 0.0, 1.0)
    return (out, err) if return_error else out


def _qmc_offset_average(xs, ws, k_dims, d_sigma, radii_sigma, corr, log2_points):
    """Σ_x w_x P(all dims miss | x) with dims centred at x − k D (units of σ), and its error."""
    chol = np.linalg.cholesky(corr + 1e-10 * np.eye(corr.shape[0]))
    centres = xs[:, None] - k_dims[None, :] * d_sigma
    u = _sobol(corr.shape[0] - 1, int(log2_points), QMC_SCRAMBLES)
    means = np.stack([_sov_miss(centres, radii_sigma, chol, us).mean(axis=1) @ ws for us in u])
    return float(means.mean()), float(_error_factor(QMC_SCRAMBLES) * means.std(ddof=1)
                                      / math.sqrt(QMC_SCRAMBLES))


def lim_p_fail(spectrum, detection_radius, pitch, waist, scan_speed, integration_time,
               sigma_uc, r_max=None, e_crit=None, n_tracks=None, table_nodes=13,
               log2_points=QMC_LOG2, return_error=False):
    """Exact LIM P_fail with correlated tracks *and* correlated windows (Sec. 4.1 + 4.2).

    The window means m_{k,j} of the 2J windows j = −J … J−1 of the 2N tracks k are jointly
    Gaussian with ``cov = window_mean_covariance(T_int, (k − i) T_rev(r) + (j − l) T_int)``
    (:func:`linkacq.noise.window_mean_covariance`); the LIM misses iff every m_{k,j} lies
    outside ``(x_t − kD_t − R_d(n_j), x_t − kD_t + R_d(n_j))`` (docs/conventions.md, LIM).
    The union-of-boxes probability in 2N·2J dimensions is :func:`p_miss_qmc`'s separation of
    variables (fixed-seed Sobol points), averaged over x_t (Eq. 6) and over the truncated
    Rayleigh radius (T_rev(r) = 2πr/γ, tabulated at ``table_nodes`` values of T_rev).
    Tracks uncorrelated (T_rev → ∞) give :func:`linkacq.correlated.lim_p_fail`; one window per
    track and frozen passages give :func:`p_fail`.

    Parameters
    ----------
    spectrum : linkacq.spectra.Spectrum
        Per-axis radial jitter spectrum.
    detection_radius, pitch, waist : float
        R_d (at T_int), D_t' (effective pitch), w [µrad].
    scan_speed : float
        γ [µrad/s].
    integration_time : float
        T_int [s]; J = max(1, round(T_pass/(2T_int))) windows per side.
    sigma_uc, r_max : float
        σ_uc and the scan extent R_max [µrad].
    e_crit : float, optional
        Critical energy (fixed-E_crit mode); default: R_d's at T_int.
    n_tracks : int, optional
        2N (default :func:`default_tracks` at the window-mean RMS, at most 6 with 4 windows).
    """
    from . import correlated
    from .noise import window_mean_covariance

    g, t_int = float(_check_speed(scan_speed)[0]), float(integration_time)
    _, rd, d = _check(1.0, detection_radius, pitch)
    sigma_uc, r_max = _check_target(sigma_uc, r_max)
    n_w = analytic.n_windows_in_passage(rd, g, t_int)
    if n_w > correlated.MAX_WINDOWS:
        raise ValueError(f"{n_w} windows per passage: the correlated-track LIM is limited to "
                         f"{correlated.MAX_WINDOWS} windows per passage")
    half = n_w // 2
    radii = correlated.lim_window_radii(rd, waist, g, t_int, half, e_crit)
    var = float(window_mean_covariance(spectrum, t_int, 0.0))
    sm = math.sqrt(var)
    if n_tracks is None:
        n_tracks = default_tracks(sm, float(radii.max()), d)
        n_tracks = min(n_tracks, max(2, 2 * (24 // (2 * n_w))))  # at most ~24 dimensions
    k = _tracks(n_tracks)
    j = np.arange(-half, half)
    jo = j[np.argsort(np.where(j >= 0, j, -j - 1), kind="stable")]  # windows nearest t_ca first
    rad = np.asarray(radii)[jo - j[0]]
    kk = np.repeat(k, jo.size)
    jj = np.tile(jo, k.size)
    rr = np.tile(rad, k.size) / sm
    r, wr = _radius_nodes(sigma_uc, r_max)
    taus = 2.0 * math.pi * r / g
    xs, ws = _offset_nodes(float(radii.max()), d, n_tracks)
    nodes = np.geomspace(taus.min(), taus.max(), int(table_nodes))
    vals, errs = [], []
    for tau in nodes:
        lag = (kk[:, None] - kk[None, :]) * tau + (jj[:, None] - jj[None, :]) * t_int
        corr = np.asarray(window_mean_covariance(spectrum, t_int, lag)) / var
        v, e = _qmc_offset_average(xs / sm, ws, kk, d / sm, rr, corr, log2_points)
        vals.append(v)
        errs.append(e)
    x = np.log(nodes)
    spline = interpolate.PchipInterpolator(x, vals)
    out = float(np.clip(spline(np.log(taus)) @ wr, 0.0, 1.0))
    coarse = interpolate.PchipInterpolator(x[::2], vals[::2])(np.log(taus)) @ wr
    err = float(max(errs)) + abs(out - float(coarse))
    return (out, err) if return_error else out
