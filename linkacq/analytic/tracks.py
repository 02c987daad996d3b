"""Per-track miss probabilities and the product over tracks (Sec. 3, Eq. 3–5).

The automatic track count and the Poisson-summed form for the far tracks (σ ≫ D_t').
"""

from __future__ import annotations

import math

import numpy as np
from scipy import special

from ._util import _out, _SQRT2

__all__ = [
    "EXPLICIT_MAX_TRACKS",
    "MAX_TRACKS",
    "TRACK_TOL",
    "auto_tracks",
    "far_field_limit",
    "p_miss_given_offset",
    "track_miss_probability",
    "track_sum",
]


#: Largest number 2N of tracks the automatic track count uses (as Scenario.analytic_tracks).
MAX_TRACKS = 400

#: Default relative tolerance of the automatic track count (see :func:`auto_tracks`).
TRACK_TOL = 1e-6


def _track_miss(u, radius, sigma):
    """½erfc((R+u)/√2σ) + ½erfc((R−u)/√2σ), u = x_t − kD; σ = 0 → indicator |u| >= R."""
    u = np.asarray(u, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        s = 1.0 / (_SQRT2 * sigma)
        p = 0.5 * (special.erfc((radius + u) * s) + special.erfc((radius - u) * s))
    return np.where(sigma > 0.0, p, (np.abs(u) >= radius).astype(float))


def track_miss_probability(x_t, k, detection_radius, pitch, sigma):
    """Probability that track ``n+k`` misses a target at offset ``x_t`` (Eq. 4).

    ``P_{n+k}(x_t) = ½ erfc((x_t + R_d − k D_t)/(√2σ)) + ½ erfc((R_d + k D_t − x_t)/(√2σ))``:
    the radial jitter of that track, normal with standard deviation σ, carries the beam more
    than R_d away on either side (events A and B of Eq. 3).  For ``σ = 0`` the exact limit is
    used: 1 if ``|x_t − k D_t| >= R_d``, else 0.  All arguments broadcast.

    Parameters
    ----------
    x_t : float or array_like
        Target offset from track n, towards track n+1 [µrad].
    k : int or array_like
        Track index relative to n.
    detection_radius : float or array_like
        R_d [µrad].
    pitch : float or array_like
        D_t [µrad].
    sigma : float or array_like
        Radial jitter RMS per track σ [µrad], ``>= 0``.

    Returns
    -------
    float or ndarray
        Miss probability.
    """
    u = np.asarray(x_t, dtype=float) - np.asarray(k) * np.asarray(pitch, dtype=float)
    return _out(_track_miss(u, np.asarray(detection_radius, dtype=float), sigma))


def _track_indices(n_tracks: int) -> np.ndarray:
    n_tracks = int(n_tracks)
    if n_tracks < 2 or n_tracks % 2:
        raise ValueError(f"n_tracks = {n_tracks} must be an even number >= 2 (2N tracks, Eq. 5)")
    half = n_tracks // 2
    return np.arange(-half + 1, half + 1)


def p_miss_given_offset(x_t, detection_radius, pitch, sigma, n_tracks):
    """P_tot(x_t): all 2N tracks n−N+1 … n+N miss a target at offset x_t (Eq. 5).

    ``P_tot(x_t) = Π_{k=−N+1}^{N} P_{n+k}(x_t)``; the seed prints the factor as ``P_n(x_t)``
    (a misprint, erratum 1: it is ``P_{n+k}(x_t)``).  Tracks are independent (uncorrelated
    jitter).  The product is symmetric under ``x_t → D_t − x_t``.

    Parameters
    ----------
    x_t : float or array_like
        Offset [µrad].
    detection_radius : float
        R_d [µrad].
    pitch : float
        D_t [µrad].
    sigma : float or array_like
        σ [µrad]; broadcasts with ``x_t``.
    n_tracks : int
        2N, even, ``>= 2``.

    Returns
    -------
    float or ndarray
        Probability.
    """
    k = _track_indices(n_tracks)
    x = np.asarray(x_t, dtype=float)[..., None]
    s = np.asarray(sigma, dtype=float)[..., None]
    p = np.prod(_track_miss(x - k * float(pitch), float(detection_radius), s), axis=-1)  # Eq. 5
    return _out(p)


def _tail_hit_bound(n_half, sigma, radius, pitch):
    """Upper bound on Σ over omitted tracks of the hit probability, for 2N = 2·n_half tracks.

    Omitted tracks k <= −N and k >= N+1 lie at distances >= m·D/2 (m = 2N, 2N+1, …) from every
    x_t in [0, D/2]; each hits with probability <= g(d) = ½erfc((d − R)/(√2σ)).  With g
    decreasing, Σ_{m>=2N} g(m h) <= g(2N h) + (1/h) ∫_{2N h}^∞ g, h = D/2, and
    ∫_a^∞ g = σ [φ(z) − z Q(z)], z = (a − R)/σ.
    """
    h = 0.5 * pitch
    a = 2.0 * n_half * h
    z = (a - radius) / sigma
    q = 0.5 * special.erfc(z / _SQRT2)
    with np.errstate(over="ignore", under="ignore"):  # z huge for tiny σ: φ(z) = 0
        phi = np.exp(-0.5 * np.minimum(z * z, 1e4)) / math.sqrt(2.0 * math.pi)
    return q + sigma * (phi - z * q) / h


def auto_tracks(sigma, detection_radius, pitch, tol=TRACK_TOL, max_tracks=MAX_TRACKS):
    """Smallest even track count 2N for which the omitted tracks change P by < ``tol``·P.

    The criterion is a rigorous bound: the relative change of ``P_tot(x_t)`` (hence of its
    average, Eq. 6) from multiplying in *all* omitted tracks k <= −N, k >= N+1 is at most the
    sum of their hit probabilities, which is bounded in closed form (``_tail_hit_bound``).
    So adding any number of further tracks changes P by less than ``tol`` relative.

    Parameters
    ----------
    sigma : float or array_like
        σ [µrad]; for an array the largest σ decides (one count for the whole curve).
    detection_radius : float or array_like
        R_d [µrad] (for several windows: the largest radius decides).
    pitch : float
        D_t (or the effective pitch D_t') [µrad].
    tol : float, optional
        Relative tolerance, default :data:`TRACK_TOL` = 1e-6.
    max_tracks : int, optional
        Upper limit (default :data:`MAX_TRACKS` = 400), returned if not converged by then.

    Returns
    -------
    int
        2N (even, >= 2).
    """
    s = float(np.max(np.asarray(sigma, dtype=float), initial=0.0))
    r = float(np.max(np.asarray(detection_radius, dtype=float), initial=0.0))
    if s == 0.0:
        # σ = 0: tracks beyond the neighbours of [0, D/2] cannot reach it
        n_half = max(1, math.ceil((r + 0.5 * pitch) / pitch))
        return int(min(2 * n_half, max_tracks))
    n_half = np.arange(1, max_tracks // 2 + 1)
    n_radii = max(1, np.size(detection_radius))  # every window has its own omitted tracks
    ok = np.flatnonzero(n_radii * _tail_hit_bound(n_half, s, r, pitch) < tol)
    return int(2 * n_half[ok[0]]) if ok.size else int(max_tracks)


#: Largest ρ = 2R/(σ√(2π)) for which the Poisson bound (:func:`_poisson_bound`) is tried.
_RHO_MAX = 0.9

#: Most explicit tracks the automatic count uses where the Poisson form does not apply yet.
EXPLICIT_MAX_TRACKS = 4000

#: Most (distinct window radius × explicit track) pairs per σ, above MAX_TRACKS tracks.
_EXPLICIT_BUDGET = 400_000

#: Below this an explicitly summed P_fail is 0 to double precision whatever the omitted tracks.
_P_UNDERFLOW = 1e-300


def _explicit_cap(radii) -> int:
    """Most explicit tracks for these window radii: :data:`EXPLICIT_MAX_TRACKS`, fewer (down
    to :data:`MAX_TRACKS`) where many distinct radii would make the product costly."""
    cap = max(MAX_TRACKS, min(EXPLICIT_MAX_TRACKS, _EXPLICIT_BUDGET // np.unique(radii).size))
    return int(cap - cap % 2)


def _poisson_bound(sigma, radius, pitch):
    """Bound B on ``max_x |S(x) − S̄|``, S(x) = Σ_{k∈Z} log P_miss(x − kD) (all tracks, Eq. 5).

    S is D-periodic; by Poisson summation ``S(x) = (1/D) Σ_m f̂(m/D) e^{2πimx/D}`` with
    ``f = log(1 − h)`` and h the hit probability of one track (Eq. 4), ``h = 1_[−R,R] * N(0,σ²)``,
    ``ĥ(ξ) = sin(2πξR)/(πξ)·e^{−2π²σ²ξ²}``, so ``|ĥ| <= 2R e^{−2π²σ²ξ²}``.  With
    ``f = −Σ_n hⁿ/n`` and ``ĥⁿ`` the n-fold convolution,
    ``|f̂(ξ)| <= 2R Σ_n ρ^{n−1} n^{−3/2} e^{−2π²σ²ξ²/n}``, ρ = 2R/(σ√(2π)) (< 1 needed), hence
    ``B = (4R/D) Σ_{n>=1} ρ^{n−1} n^{−3/2} Σ_{m>=1} e^{−c m²/n}``, c = 2π²σ²/D².  The sum over
    m is bounded by ``e^{−c/n}/(1 − e^{−3c/n})`` (m² >= 3m − 2) and the n-sum is cut where
    ρⁿ < 1e-20 with a closed-form bound on the rest.  Returns inf where ρ > 0.9.
    """
    if sigma <= 0.0:
        return math.inf
    rho = 2.0 * radius / (sigma * math.sqrt(2.0 * math.pi))
    if rho > _RHO_MAX:
        return math.inf
    c = 2.0 * math.pi**2 * sigma * sigma / (pitch * pitch)
    if rho == 0.0:
        n_max = 1
    else:
        n_max = max(1, math.ceil(-46.1 / math.log(rho)))  # ρ^n < 1e-20
    n = np.arange(1, n_max + 1, dtype=float)
    with np.errstate(under="ignore", over="ignore"):
        terms = rho ** (n - 1.0) * n**-1.5 * np.exp(-c / n) / -np.expm1(-3.0 * c / n)
        tail = rho**n_max / (1.0 - rho) * (1.0 + (n_max + 1.0) / ((1.0 - rho) * 3.0 * c))
    return float(4.0 * radius / pitch * (np.sum(terms) + tail))


#: Composite Gauss–Legendre rule on t = u/σ ∈ [0, T] for the mean of log P_miss.
_FAR_PIECE = 0.25

_FAR_ORDER = 8

_FAR_T_EXTRA = 14.0  # h(t) <= Q(t − R/σ): beyond R/σ + 14 the integrand is < 1e-44 of its peak

_FAR_T, _FAR_W = np.polynomial.legendre.leggauss(_FAR_ORDER)


def _mean_log_miss(sigma, radius, pitch):
    """``S̄ = (1/D) ∫_R log P_miss(u) du`` for an array of σ > 0 (the m = 0 term of the
    Poisson sum, see :func:`_poisson_bound`).

    ``log(1 − h) = −h + r`` with ``∫ h du = 2R`` exactly, so ``S̄ = (−2R + ∫ r du)/D`` with
    ``r = log(1 − h) + h = O(h²)``; the r integral is a composite Gauss–Legendre rule in
    t = u/σ (h is smooth on the scale σ where this form is used, R/σ < 1.13).  As σ → ∞,
    ∫ r → 0 and S̄ → −2R/D.
    """
    sigma = np.asarray(sigma, dtype=float)
    a = radius / sigma  # (S,)
    t_end = a + _FAR_T_EXTRA
    n_pieces = int(math.ceil(float(np.max(t_end)) / _FAR_PIECE))
    frac = (np.arange(n_pieces)[:, None] + 0.5 * (_FAR_T[None, :] + 1.0)).ravel() / n_pieces
    wts = np.tile(0.5 * _FAR_W, n_pieces) / n_pieces  # on [0, 1]
    t = t_end[:, None] * frac[None, :]  # (S, M)
    aa = a[:, None]
    h = 0.5 * (special.erfc((t - aa) / _SQRT2) - special.erfc((t + aa) / _SQRT2))
    h = np.clip(h, 0.0, 1.0)
    with np.errstate(divide="ignore"):
        r = np.where(h < 1e-4, -h * h * (0.5 + h * (1.0 / 3.0 + 0.25 * h)), np.log1p(-h) + h)
    integral = 2.0 * sigma * t_end * np.sum(wts * r, axis=1)  # ∫_R r du (r even in u)
    return (-2.0 * radius + integral) / pitch


def far_field_limit(detection_radius, pitch, window_radii=None):
    """σ → ∞ limit of P_fail (Eq. 6, all tracks): ``exp(−2 Σ_w R_w / D_t')``.

    Derivation: with the hit probability h of one track (Eq. 4), ``log P_tot(x) =
    Σ_k log(1 − h(x − kD))``; for σ ≫ D the sum over k is the integral ``(1/D) ∫ log(1 − h)
    du`` (Poisson, :func:`_poisson_bound`) and ``log(1 − h) → −h`` as h = O(R/σ) → 0, with
    ``∫ h du = 2R``.  Each window multiplies in its own tracks (Eq. 13), so their radii add.
    For finite σ the terms ``−h²/2 − …`` make P_fail smaller: the limit is approached from
    below.
    """
    radii = np.atleast_1d(np.asarray(detection_radius if window_radii is None else window_radii,
                                     dtype=float))
    return float(math.exp(-2.0 * float(np.sum(radii[radii > 0.0])) / float(pitch)))


def _far_rows(sigma, radii, pitch, tol):
    """Mask of the σ (array) for which the Poisson form is within ``tol`` relative."""
    uniq, mult = np.unique(radii, return_counts=True)
    bound = np.array([sum(m * _poisson_bound(float(s), float(r), pitch) for r, m in zip(uniq, mult))
                      for s in sigma])
    return np.expm1(bound) <= tol


def track_sum(sigma, detection_radius, pitch, tol=TRACK_TOL):
    """How :func:`p_fail` with the automatic track count sums over the tracks at ``sigma``.

    Returns ``(n_tracks, form)``: the explicit count 2N used for the σ that are summed
    explicitly (0 if none is) and ``form``, one of ``"explicit"``, ``"poisson"`` (every σ by
    the Poisson-summed form, all tracks) or ``"explicit+poisson"``.
    """
    sig = np.atleast_1d(np.asarray(sigma, dtype=float)).ravel()
    radii = np.atleast_1d(np.asarray(detection_radius, dtype=float))
    radii = radii[radii > 0.0]
    if radii.size == 0:
        return 0, "explicit"
    far = _far_rows(sig, radii, float(pitch), tol)
    n = auto_tracks(sig[~far], radii, pitch, tol, _explicit_cap(radii)) if (~far).any() else 0
    form = "poisson" if far.all() else ("explicit+poisson" if far.any() else "explicit")
    return int(n), form


def _far_p_fail(sigma, radii, pitch):
    """P_fail from the Poisson form: ``exp(Σ_w S̄_w)`` (relative error <= e^B − 1)."""
    uniq, mult = np.unique(radii, return_counts=True)
    total = np.zeros(np.shape(sigma))
    for r, m in zip(uniq, mult):
        total += m * _mean_log_miss(sigma, float(r), pitch)
    with np.errstate(under="ignore"):
        return np.exp(total)
