"""The analytic model of the seed paper, Sections 2–4, as pure functions.

Everything here works on plain floats and numpy arrays in the units of ``docs/conventions.md``:
angles in µrad, time in s, frequency in Hz, scan speed γ in µrad/s, probabilities as fractions.
Nothing here imports :mod:`param` or the scenario class at import time; the convenience
functions that take a scenario (:func:`scales`, :func:`scenario_p_fail`) only read attributes.

Energy normalisation
--------------------
The paper's prefactor ``I0·A_ap·T_l`` is set to 1, so an energy is ``∫ exp(−2 d(t)²/w²) dt``
in units of (peak intensity × s), with ``d(t)`` the distance between the beam centre and the
target [µrad] and ``w`` the far-field waist [µrad].  The Monte Carlo NLPM integrates the same
quantity, so the critical energies of both agree (:func:`critical_energy`).

Equation numbers
----------------
``# Eq. N`` refers to the N-th numbered equation of the seed's LaTeX source: Eq. 1 energy of
the first window, Eq. 2 energy of window n, Eq. 3 the events A/B, Eq. 4 the per-track miss
probabilities, Eq. 5 their product over 2N tracks, Eq. 6 the offset average, Eq. 7 the
effective pitch, Eq. 8 T_rev, Eq. 9 Wiener–Khinchin, Eq. 10 the Lorentzian ACF, Eq. 11 γ_min,
Eq. 12 f_crit, Eq. 13/14 window products, Eq. 15 the band-limited σ.  ``docs/conventions.md`` calls
the product over tracks "Eq. 6" in its errata list; by this count it is Eq. 5 (see
``docs/errata.md``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import optimize, special

__all__ = [
    "EXPLICIT_MAX_TRACKS",
    "MAX_TRACKS",
    "SCALES_UNITS",
    "TRACK_TOL",
    "WINDOW_ASYMPTOTE_EXACT_MAX",
    "accumulated_energy",
    "auto_tracks",
    "band_limited_sigma",
    "correlated_track_p_fail",
    "critical_energy",
    "critical_frequency",
    "detection_radius_at_fixed_energy",
    "drift_per_rev_from_velocity",
    "effective_pitch",
    "f_min",
    "far_field_limit",
    "gamma_min",
    "max_rolloff",
    "mean_acquisition_time",
    "n_windows_in_passage",
    "scenario_window_radii",
    "scenario_windows_per_side",
    "window_asymptote",
    "windows_per_side",
    "nyquist_frequency",
    "p_fail",
    "p_miss_given_offset",
    "passage_time",
    "paired_window_radii",
    "revolution_time",
    "scales",
    "scenario_p_fail",
    "tolerable_drift",
    "tolerable_sigma",
    "track_correlation",
    "track_miss_probability",
    "track_sum",
    "velocity_from_drift_per_rev",
    "window_detection_radius",
    "window_product_p_fail",
    "window_radii",
    "window_radii_for_passage",
    "operating_radius",
    "scenario_e_crit",
]

#: Largest number 2N of tracks the automatic track count uses (as Scenario.analytic_tracks).
MAX_TRACKS = 400

#: Default relative tolerance of the automatic track count (see :func:`auto_tracks`).
TRACK_TOL = 1e-6

_SQRT2 = math.sqrt(2.0)
_SQRT_HALF_PI = math.sqrt(0.5 * math.pi)


def _positive(name: str, value: Any, unit: str, *, allow_zero: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a number ({unit})") from None
    ok = v >= 0.0 if allow_zero else v > 0.0
    if not (math.isfinite(v) and ok):
        rng = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} = {v:g} {unit} is out of range: must be finite and {rng} {unit}")
    return v


def _out(x: np.ndarray) -> Any:
    x = np.asarray(x)
    return float(x) if x.ndim == 0 else x


# ------------------------------------------------------------------------------------------
# Section 2: energy and radius of detection
# ------------------------------------------------------------------------------------------
def accumulated_energy(offset, y_start, y_end, waist, scan_speed):
    """Energy collected next to a straight track (Eq. 1 and Eq. 2).

    The target sits at lateral distance ``offset`` from the track; the along-track coordinate
    of the beam centre relative to closest approach runs from ``y_start`` to ``y_end``::

        E = (1/γ) exp(−2x²/w²) ∫ exp(−2y²/w²) dy
          = (1/γ) exp(−2x²/w²) (w/2) sqrt(π/2) [erf(√2 y_end/w) − erf(√2 y_start/w)]

    The seed writes the integral over ``dt`` (erratum 2): it is over ``dy = γ dt``, which is
    where the ``1/γ`` comes from.  Normalisation ``I0·A_ap·T_l = 1`` (module docstring).

    Parameters
    ----------
    offset : float or array_like
        Lateral distance x of the target from the track [µrad].
    y_start, y_end : float or array_like
        Along-track limits of the beam centre relative to closest approach [µrad].
    waist : float
        Far-field Gaussian waist w [µrad], ``I ∝ exp(−2 d²/w²)``.
    scan_speed : float
        Scan speed γ [µrad/s].

    Returns
    -------
    float or ndarray
        Energy [peak intensity × s].
    """
    x = np.asarray(offset, dtype=float)
    a = _SQRT2 * np.asarray(y_start, dtype=float) / waist
    b = _SQRT2 * np.asarray(y_end, dtype=float) / waist
    # erf(b) − erf(a) via erfc where both are large, to keep the difference accurate far out
    diff = np.where((a > 1.0) & (b > 1.0), special.erfc(a) - special.erfc(b),
                    special.erf(b) - special.erf(a))
    e = np.exp(-2.0 * x * x / waist**2) * 0.5 * waist * _SQRT_HALF_PI * diff / scan_speed  # Eq. 1/2
    return _out(e)


def critical_energy(detection_radius, waist, scan_speed, integration_time):
    """Critical energy E_crit of the fixed-R_d definition (Sec. 2, Eq. 1).

    The energy a target at lateral distance ``R_d`` collects in the first window, which starts
    at closest approach: ``y ∈ [0, γ T_int]``.

    Parameters
    ----------
    detection_radius : float
        R_d [µrad].
    waist : float
        w [µrad].
    scan_speed : float
        γ [µrad/s].
    integration_time : float
        T_int [s].

    Returns
    -------
    float
        E_crit [peak intensity × s].
    """
    return accumulated_energy(detection_radius, 0.0, scan_speed * integration_time, waist,
                              scan_speed)


def window_detection_radius(n, e_crit, waist, scan_speed, integration_time):
    """Radius of detection R_d(n) of window n, ``y ∈ [(n−1) y_int, n y_int]`` (Eq. 2).

    Solves ``accumulated_energy(R_d(n), (n−1) y_int, n y_int) = e_crit`` with
    ``y_int = γ T_int``.  A window in which even a target on the track (offset 0) stays below
    ``e_crit`` cannot detect at all: its radius is reported as **0.0** (not nan), which every
    consumer can treat as "never detects".

    Seed check: with ``R_d = w`` and ``y_int = w/2``, ``R_d(2) = 0.7345 R_d``.

    Parameters
    ----------
    n : int or array_like of int
        Window index, ``n >= 1`` (1 = the window starting at closest approach).
    e_crit : float
        Critical energy [peak intensity × s] (e.g. from :func:`critical_energy`).
    waist : float
        w [µrad].
    scan_speed : float
        γ [µrad/s].
    integration_time : float
        T_int [s].

    Returns
    -------
    float or ndarray
        R_d(n) [µrad], ``>= 0``.
    """
    n = np.asarray(n, dtype=float)
    if np.any(n < 1):
        raise ValueError(f"window index n = {n} must be >= 1")
    y_int = scan_speed * integration_time
    e_track = np.asarray(accumulated_energy(0.0, (n - 1.0) * y_int, n * y_int, waist, scan_speed))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = e_track / e_crit
        r2 = 0.5 * waist**2 * np.log(ratio)  # Eq. 2 solved for R_d(n)
    r = np.where(ratio > 1.0, np.sqrt(np.where(ratio > 1.0, r2, 0.0)), 0.0)
    return _out(r)


def detection_radius_at_fixed_energy(detection_radius, waist, scan_speed, reference_time,
                                     integration_time):
    """R_d(1) at ``integration_time`` for the E_crit that R_d sets at ``reference_time``.

    The "fixed E_crit" comparison of Sec. 5.1: ``E_crit = critical_energy(R_d, w, γ, T_ref)``,
    then the first-window radius at ``T_int`` from Eq. 1.  Returns **0.0** (never raises) when
    ``T_int`` is so short that even a target on the track does not reach E_crit.

    Parameters
    ----------
    detection_radius : float
        R_d at the reference integration time [µrad].
    waist : float
        w [µrad].
    scan_speed : float
        γ [µrad/s].
    reference_time : float
        T_ref [s], where R_d is defined.
    integration_time : float
        T_int [s], where the radius is wanted.

    Returns
    -------
    float
        R_d(1) at T_int [µrad], 0.0 if unreachable.
    """
    e_crit = critical_energy(detection_radius, waist, scan_speed, reference_time)
    return float(window_detection_radius(1, e_crit, waist, scan_speed, integration_time))


def window_radii(detection_radius, waist, scan_speed, integration_time, n_windows, e_crit=None):
    """Radii R_d(1), …, R_d(n_windows) of consecutive windows from closest approach (Eq. 2).

    Parameters
    ----------
    detection_radius : float
        R_d [µrad]; with ``e_crit=None`` it defines ``E_crit`` at ``integration_time``
        (fixed-R_d mode, so that ``R_d(1) = R_d``).
    waist : float
        w [µrad].
    scan_speed : float
        γ [µrad/s].
    integration_time : float
        T_int [s].
    n_windows : int
        Number of windows, ``>= 1``.
    e_crit : float, optional
        Critical energy to use instead (fixed-E_crit mode).

    Returns
    -------
    ndarray
        ``n_windows`` radii [µrad] (0.0 for windows that cannot detect).
    """
    from . import cost

    cost.check(cost.window_radii_estimate(int(n_windows)))
    if e_crit is None:
        e_crit = critical_energy(detection_radius, waist, scan_speed, integration_time)
    n = np.arange(1, int(n_windows) + 1)
    return np.atleast_1d(window_detection_radius(n, e_crit, waist, scan_speed, integration_time))


def paired_window_radii(radii_one_side, n_windows):
    """Window radii in pairs around closest approach: R(1), R(1), R(2), R(2), ….

    The LIM convention (docs/conventions.md): windows are aligned to the closest-approach instant,
    the two touching it have radius R_d(1), the next pair R_d(2), and so on.  For an odd
    ``n_windows = 2J + 1`` the extra window is one more R_d(J+1) on one side (the windows
    are then J on one side of closest approach and J+1 on the other).

    Parameters
    ----------
    radii_one_side : array_like
        R_d(1), R_d(2), … [µrad]; at least ``ceil(n_windows/2)`` of them.
    n_windows : int
        Total number of windows, ``>= 1``.

    Returns
    -------
    ndarray
        ``n_windows`` radii [µrad].
    """
    r = np.asarray(radii_one_side, dtype=float)
    n_windows = int(n_windows)
    need = (n_windows + 1) // 2
    if r.size < need:
        raise ValueError(f"need {need} one-sided radii for {n_windows} windows, got {r.size}")
    return np.repeat(r[:need], 2)[:n_windows]


# ------------------------------------------------------------------------------------------
# Section 3: multiple tracks (Eq. 3–6) and drift (Eq. 7)
# ------------------------------------------------------------------------------------------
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


def effective_pitch(pitch, radial_velocity, r0, scan_speed):
    """Effective track pitch under radial drift, ``D_t' = D_t + v_r 2π R0 / γ`` (Eq. 7).

    Parameters
    ----------
    pitch : float or array_like
        D_t [µrad].
    radial_velocity : float or array_like
        v_r [µrad/s]; positive = beam moving radially outwards (target inwards).
    r0 : float
        Radius R0 at which the drift is evaluated [µrad] (worst case: outermost track).
    scan_speed : float
        γ [µrad/s].

    Returns
    -------
    float or ndarray
        D_t' [µrad].
    """
    return _out(np.asarray(pitch, dtype=float)
                + drift_per_rev_from_velocity(radial_velocity, r0, scan_speed))  # Eq. 7


def drift_per_rev_from_velocity(radial_velocity, r0, scan_speed):
    """Drift per revolution ``d = v_r 2π R0 / γ`` [µrad] (Sec. 3.3).

    Parameters
    ----------
    radial_velocity : float or array_like
        v_r [µrad/s], positive outwards (beam).
    r0 : float
        R0 [µrad].
    scan_speed : float
        γ [µrad/s].
    """
    return _out(np.asarray(radial_velocity, dtype=float) * 2.0 * math.pi * r0 / scan_speed)


def velocity_from_drift_per_rev(drift_per_rev, r0, scan_speed):
    """Radial velocity ``v_r = d γ / (2π R0)`` [µrad/s] for a drift d [µrad] per revolution.

    Seed example (erratum 3): ``d = R_d/4`` with R_d = 135 µrad, γ = 67.5 µrad/s and
    R0 = 3000 µrad gives ``v_r = R_d γ/(8π R0) = 0.121 µrad/s`` (the seed prints 0.24).
    """
    return _out(np.asarray(drift_per_rev, dtype=float) * scan_speed / (2.0 * math.pi * r0))


# --- automatic track count -------------------------------------------------------------------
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


# --- the far tracks: Poisson-summed form (σ ≫ D_t') ------------------------------------------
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


# --- quadrature over the offset (Eq. 6) ------------------------------------------------------
#: Gauss–Legendre order on each sub-interval of the offset quadrature.
GL_ORDER = 6
#: Grading of the sub-intervals around each feature point, in units of σ.
GRADING = (1.0, 2.5, 6.0)
#: Number of equal pieces [0, D/2] is also split into.
UNIFORM_SPLITS = 1

_GL_T, _GL_W = np.polynomial.legendre.leggauss(GL_ORDER)


def _feature_points(radii, pitch, k):
    """σ-independent points of [0, D/2] where the σ→0 integrand has structure.

    The ends, the edges x = |R − kD| of every (window, track) (the integrand jumps there at
    σ = 0), and on every piece between edges the vertex of the piecewise-quadratic
    log-integrand −Σ m²/(2σ²) (m = R − |x − kD| the margins of the covering tracks), where
    the small-σ integrand peaks.
    """
    half = 0.5 * pitch
    r = np.unique(np.asarray(radii, dtype=float))[:, None]  # paired windows: each radius once
    kd = (k * pitch)[None, :]
    edges = np.concatenate([(kd - r).ravel(), (kd + r).ravel()])
    edges = edges[(edges > 0.0) & (edges < half)]
    pts = np.unique(np.concatenate([[0.0, half], edges]))
    vertices = []
    for lo, hi in zip(pts[:-1], pts[1:]):
        mid = 0.5 * (lo + hi)
        u = mid - kd  # (1, K)
        cov = np.abs(u) < r  # (W, K)
        if not cov.any():
            continue
        s = np.sign(np.broadcast_to(u, cov.shape))
        # d/dx Σ m² = 0 with m = R − s (x − kD): x* = Σ (s R + kD) / n
        xs = float(np.sum((s * r + np.broadcast_to(kd, cov.shape))[cov]) / cov.sum())
        if lo < xs < hi:
            vertices.append(xs)
    return np.unique(np.concatenate([pts, vertices]))


def _offset_nodes(features, sigma, half):
    """Gauss–Legendre nodes and weights on [0, D/2] for every σ (fixed count per σ).

    Points: the feature points and, around each interior one, ±g·σ for g in
    :data:`GRADING` (inwards only at the ends 0 and D/2), plus :data:`UNIFORM_SPLITS` equally
    spaced points, all clipped to [0, D/2] and sorted per σ; Gauss–Legendre of order
    :data:`GL_ORDER` on every piece (pieces of zero length get zero weight).
    Returns x (S, M) and w (S, M).
    """
    g = np.asarray(GRADING)
    inner = features[(features > 0.0) & (features < half)]
    fixed = np.concatenate([features, half * np.arange(1, UNIFORM_SPLITS) / UNIFORM_SPLITS])
    centres = np.concatenate([[0.0], inner, inner, [half]])
    sign = np.concatenate([[1.0], np.ones(inner.size), -np.ones(inner.size), [-1.0]])
    moving = centres[None, :, None] + (sign[:, None] * g)[None] * sigma[:, None, None]
    pts = np.concatenate([np.broadcast_to(fixed, (sigma.size, fixed.size)),
                          moving.reshape(sigma.size, -1)], axis=1)
    pts = np.sort(np.clip(pts, 0.0, half), axis=1)
    a, b = pts[:, :-1], pts[:, 1:]
    c, h = 0.5 * (a + b), 0.5 * (b - a)
    x = c[:, :, None] + h[:, :, None] * _GL_T
    w = h[:, :, None] * _GL_W
    return x.reshape(sigma.size, -1), w.reshape(sigma.size, -1)


#: A track whose every hit probability is below ½erfc(6) ≈ 1e-17 multiplies the product by
#: exactly 1.0 in double precision (half an ulp of 1 is 1.1e-16), so it is skipped.
_SKIP_Z = 6.0


def _integrand(x, sigma, radii, pitch, k):
    """Π over windows and tracks of the miss probabilities at nodes x (S, M) → (S, M).

    ``sigma`` must be sorted ascending: track k only enters the rows whose σ can reach it,
    ``σ > (d_min(k) − R)/(√2·6)``, d_min(k) its least distance from [0, D/2]; for the other
    rows its factor is exactly 1.0 in floating point.
    """
    s = 1.0 / (_SQRT2 * sigma)[:, None]
    p = np.ones(x.shape)
    half = 0.5 * pitch
    # windows come in pairs of equal radius: each distinct radius once, to its multiplicity
    uniq, mult = np.unique(np.asarray(radii, dtype=float), return_counts=True)
    k = np.asarray(k)[np.argsort(np.abs(np.asarray(k) - 0.25), kind="stable")]  # nearest first
    done = 0
    for r, m in zip(uniq[::-1], mult[::-1]):  # largest radius first
        for kk in k:
            done += 1
            if done % 64 == 0 and not p.any():
                return p  # every node is already 0: no further factor can change it
            kd = kk * pitch
            d_min = 0.0 if kk == 0 else (kd - half if kk > 0 else -kd)
            start = int(np.searchsorted(sigma, (d_min - r) / (_SQRT2 * _SKIP_Z), side="right"))
            if start >= sigma.size:
                continue
            u = x[start:] - kd
            ss = s[start:]
            f = 0.5 * (special.erfc((r + u) * ss) + special.erfc((r - u) * ss))  # Eq. 4
            p[start:] *= f if m == 1 else f**m
    return p


def _uncovered_fraction(radii, pitch, k):
    """σ = 0 limit: fraction of [0, D/2] that no (window, track) covers."""
    half = 0.5 * pitch
    pts = _feature_points(radii, pitch, k)
    pts = pts[(pts >= 0) & (pts <= half)]
    mids = 0.5 * (pts[:-1] + pts[1:])
    r = np.asarray(radii, dtype=float)[:, None, None]
    cov = (np.abs(mids[None, :, None] - k * pitch) < r).any(axis=(0, 2))
    return float(np.sum(np.diff(pts)[~cov]) / half)


def _p_fail_radii(sigma, radii, pitch, n_tracks):
    """(2/D)∫_0^{D/2} Π_windows P_tot(x; R_w) dx for an array of σ (Eq. 6, Eq. 13)."""
    radii = np.asarray([r for r in np.atleast_1d(radii) if r > 0.0], dtype=float)
    if radii.size == 0:
        return np.ones_like(sigma)  # no window can detect
    k = _track_indices(n_tracks)
    half = 0.5 * pitch
    feats = _feature_points(radii, pitch, k)
    out = np.empty_like(sigma)
    zero = sigma == 0.0
    if zero.any():
        out[zero] = _uncovered_fraction(radii, pitch, k)
    pos = ~zero
    if pos.any():
        idx = np.flatnonzero(pos)
        idx = idx[np.argsort(sigma[idx], kind="stable")]
        sp = sigma[idx]
        x, w = _offset_nodes(feats, sp, half)
        out[idx] = np.sum(w * _integrand(x, sp, radii, pitch, k), axis=1) / half  # Eq. 6
    return np.clip(out, 0.0, 1.0)


def p_fail(sigma, detection_radius, pitch, n_tracks=None, drift_per_rev=0.0, n_windows=1,
           window_radii=None, tol=TRACK_TOL):
    """Acquisition failure probability P_tot of the analytic model (Eq. 6).

    ``P_tot = (2/D_t') ∫_0^{D_t'/2} P_tot(x_t) dx_t`` with ``P_tot(x_t)`` the product of
    Eq. 5 over 2N tracks at pitch ``D_t' = D_t + drift_per_rev`` (Eq. 7): the target offset is
    uniform between a track and the middle of the (effective) gap.

    With several windows (``n_windows > 1`` or ``window_radii``) this is the uncorrelated-
    window asymptote of Sec. 4.2 (Eq. 13 applied at every x_t)::

        P = (2/D') ∫ Π_windows P_tot(x_t; R_d(window)) dx_t

    with independent jitter per window and track.  The windows come in pairs around closest
    approach, R_d(1), R_d(1), R_d(2), R_d(2), … (:func:`paired_window_radii`; an odd count
    adds one more R_d(J+1)).  Without ``window_radii`` the R_d(n) follow from Eq. 2 with the
    fixed-R_d E_crit, waist w = R_d and windows of length y_int = 2R_d/n_windows, i.e. the
    windows tile the passage T_pass = 2R_d/γ (:func:`window_radii_for_passage`; this is
    what :func:`n_windows_in_passage` windows give when T_pass/(2T_int) is whole).  Pass
    ``window_radii`` for any other geometry (:func:`window_product_p_fail` builds them from
    γ, T_int and w).

    Numerics: the x_t integral is a fixed-order composite Gauss–Legendre rule, vectorised
    over σ: pieces are split at the σ→0 discontinuities x_t = |R − k D'| and at the vertices
    of the small-σ log-integrand, graded at 1, 2.5 and 6 σ around them, order 6 on each
    piece (about 84 nodes per σ).  Measured against adaptive quad over D_t = 0.3–2.5 R_d,
    σ = 0.01–3 R_d, 2–8 tracks and multi-window products: relative error <= 6e-8 where
    P > 1e-12 and <= 6e-6 down to P = 1e-300 (the tests require 1e-6 against
    ``scipy.integrate.quad``).  With ``n_tracks=None`` the product runs over *all* tracks
    k ∈ Z to relative accuracy ``tol``: explicitly over the :func:`auto_tracks` count where
    σ is small, and for σ ≫ D_t' by the Poisson-summed form ``exp((1/D') Σ_w ∫ log P_miss
    du)`` with a computed bound on the neglected periodic terms (:func:`_poisson_bound`);
    P_fail then tends to ``exp(−2 Σ_w R_w / D_t')`` as σ → ∞ (:func:`far_field_limit`).

    Parameters
    ----------
    sigma : float or array_like
        Radial jitter RMS σ [µrad], ``>= 0`` (scalar in → float out, array in → array out).
    detection_radius : float
        R_d [µrad], ``> 0``.
    pitch : float
        Track pitch D_t [µrad], ``> 0``.
    n_tracks : int or None, optional
        2N, even (exactly those tracks); ``None`` or 0 = all tracks, to ``tol``.
    drift_per_rev : float, optional
        Radial beam drift per revolution [µrad] (positive outwards widens the pitch), Eq. 7.
    n_windows : int, optional
        Number of uncorrelated windows during the passage (1 = the paper's Eq. 6).
    window_radii : array_like, optional
        Explicit radii [µrad] of the windows (overrides ``n_windows``).
    tol : float, optional
        Relative tolerance of the automatic track count (default 1e-6).

    Returns
    -------
    float or ndarray
        P_fail, shape of ``sigma``.
    """
    sig = np.asarray(sigma, dtype=float)
    if np.any(~np.isfinite(sig)) or np.any(sig < 0.0):
        raise ValueError(f"sigma = {sigma!r} µrad is out of range: must be finite and >= 0 µrad")
    rd = _positive("detection_radius", detection_radius, "µrad")
    d = _positive("pitch", pitch, "µrad") + float(drift_per_rev)
    if not d > 0.0:
        raise ValueError(f"drift_per_rev = {drift_per_rev:g} µrad makes the effective pitch "
                         f"D_t' = {d:g} µrad non-positive: allowed > {-float(pitch):g} µrad")
    from . import cost

    if window_radii is None and int(n_windows) > 1:  # before the radii exist
        nw = int(n_windows)  # windows tiling the passage: y_int = 2R_d/n, w = R_d, γ = 1
        u = cost.detecting_windows(rd, rd, 1.0, 2.0 * rd / nw, n_max=-(-nw // 2))
        cost.check_p_fail(sig.size, nw, max(u, 1), n_tracks or 2, d, n_positive=2 * u)
    if window_radii is not None:
        radii = np.atleast_1d(np.asarray(window_radii, dtype=float))
    elif int(n_windows) > 1:
        nw = int(n_windows)
        one_side = window_radii_for_passage(rd, nw)
        radii = paired_window_radii(one_side, nw)
    else:
        radii = np.array([rd])
    # the count the product uses: the declared one, or the explicit part of the automatic one
    k_used = n_tracks or max(2, track_sum(sig, radii, d, tol)[0])
    cost.check_p_fail(sig.size, radii.size, None, k_used, d, radii)
    flat = sig.ravel()
    if n_tracks:
        out = _p_fail_radii(flat, radii, d, n_tracks)
    else:
        out = _p_fail_all_tracks(flat, radii, d, tol)
    return _out(out.reshape(sig.shape))


def _p_fail_all_tracks(sigma, radii, pitch, tol):
    """P_fail over *all* tracks k ∈ Z to relative accuracy ``tol`` (automatic track count).

    Each σ takes the Poisson form (:func:`_far_p_fail`) where its bound (:func:`_poisson_bound`)
    is below ``tol``, else the explicit product over the 2N tracks of :func:`auto_tracks`
    (up to :data:`EXPLICIT_MAX_TRACKS`; the omitted tracks change P by less than ``tol``
    relative).  Where neither holds the explicit value is an upper bound (every omitted
    factor is <= 1): accepted if below 1e-300 (0 to double precision), refused otherwise.
    """
    radii = np.asarray([r for r in np.atleast_1d(radii) if r > 0.0], dtype=float)
    if radii.size == 0:
        return np.ones_like(sigma)  # no window can detect
    out = np.empty_like(sigma)
    far = _far_rows(sigma, radii, pitch, tol)
    if far.any():
        out[far] = _far_p_fail(sigma[far], radii, pitch)
    near = ~far
    if near.any():
        s = sigma[near]
        # work ∝ distinct radii × tracks: many windows get fewer explicit tracks (their P is
        # then an upper bound, accepted below only where it is 0 to double precision)
        n = auto_tracks(s, radii, pitch, tol, max_tracks=_explicit_cap(radii))
        p = _p_fail_radii(s, radii, pitch, n)
        pos = s > 0.0
        if pos.any():
            tail = radii.size * _tail_hit_bound(n // 2, s[pos], radii.max(), pitch)
            bad = s[pos][(tail >= tol) & (p[pos] >= _P_UNDERFLOW)]
            if bad.size:
                raise ValueError(
                    f"sigma = {float(bad[0]):g} µrad: the analytic P_fail with R_d = "
                    f"{radii.max():g} µrad and D_t' = {pitch:g} µrad needs more than "
                    f"{n} tracks per window to be accurate to {tol:g}: allowed a ratio "
                    f"R_d/D_t' of a few hundred at most at this σ (fewer with many windows)")
        out[near] = p
    return np.clip(out, 0.0, 1.0)


def window_radii_for_passage(detection_radius, n_windows):
    """One-sided radii R_d(1..ceil(n/2)) for windows tiling the passage, w = R_d (Sec. 4.2).

    ``n_windows`` windows of length ``y_int = 2 R_d / n_windows`` cover ``T_pass = 2R_d/γ``;
    E_crit is the fixed-R_d one for that y_int.  Independent of γ (only y_int = γ T_int
    enters Eq. 2).
    """
    rd = float(detection_radius)
    n_windows = int(n_windows)
    y_int = 2.0 * rd / n_windows
    return window_radii(rd, rd, 1.0, y_int, (n_windows + 1) // 2)


# --- solvers ---------------------------------------------------------------------------------
def tolerable_sigma(detection_radius, pitch, target, n_tracks=None, drift_per_rev=0.0):
    """Largest jitter RMS σ [µrad] with ``p_fail(σ) <= target`` (Sec. 3.3 example).

    P_fail grows with σ from its σ→0 limit: 0 for an overlapping pitch ``D_t' < 2R_d``, the
    gap fraction ``(D_t' − 2R_d)/D_t'`` otherwise.  The crossing is bracketed by doubling σ
    from a value where P <= target and refined by Brent's method on log σ (relative
    tolerance 1e-10); monotonicity in σ is assumed (it holds for D_t' <= 2R_d, and in every
    case tested beyond).

    Seed check (erratum 5): D_t' = 1.05 R_d, target 0.27 % → 0.327 R_d (8 tracks),
    0.319 R_d (2 tracks); the seed's 0.31 R_d is read off a plot.

    Parameters
    ----------
    detection_radius : float
        R_d [µrad].
    pitch : float
        D_t [µrad].
    target : float
        Required failure probability, ``0 < target < 1``.
    n_tracks : int or None, optional
        2N; None/0 = automatic.
    drift_per_rev : float, optional
        Drift per revolution [µrad], added to the pitch (Eq. 7).

    Returns
    -------
    float
        σ [µrad]; **0.0** if the target is missed already at σ = 0 (a gap of fraction >=
        target); ``inf`` if no σ reaches the target: with all tracks (``n_tracks`` automatic)
        P_fail stays below its σ → ∞ limit exp(−2R_d/D_t') (:func:`far_field_limit`), so a
        target at or above that limit is met for every σ (:data:`UNDEFINED_NOTES`).
    """
    rd = _positive("detection_radius", detection_radius, "µrad")
    target = float(target)
    if not 0.0 < target < 1.0:
        raise ValueError(f"target = {target:g} is out of range: must be in (0, 1)")
    d = _positive("pitch", pitch, "µrad") + float(drift_per_rev)
    if not d > 0.0:
        raise ValueError(f"effective pitch D_t' = {d:g} µrad must be > 0")

    if p_fail(0.0, rd, d, n_tracks) > target:
        return 0.0
    if not n_tracks and target >= far_field_limit(rd, d):
        # all tracks: P_fail rises with σ towards exp(−2R_d/D_t') from below, so no σ reaches
        # the target (a finite 2N instead tends to 1 and always crosses it)
        return math.inf
    lo = rd * 1e-3
    while p_fail(lo, rd, d, n_tracks) > target:
        lo *= 0.1
        if lo < rd * 1e-300:
            return 0.0
    hi = lo
    while True:
        hi *= 2.0
        if p_fail(hi, rd, d, n_tracks) > target:
            break
        lo = hi
        if hi > 1e300:
            return math.inf
    # f is continuous in log σ; P > 0 for σ > 0 so the log is finite in the bracket
    return float(math.exp(optimize.brentq(_log_ratio(rd, d, n_tracks, target), math.log(lo),
                                          math.log(hi), xtol=1e-12, rtol=1e-10)))


def _log_ratio(rd, d, n_tracks, target):
    def f(log_s):
        p = p_fail(math.exp(log_s), rd, d, n_tracks)
        return math.log(max(p, 1e-300) / target)
    return f


def tolerable_drift(detection_radius, pitch, sigma, target, n_tracks=None):
    """Largest radial drift per revolution d >= 0 [µrad] with ``p_fail <= target`` (Eq. 7).

    Sign convention: a positive drift is the *beam* moving radially outwards (the target
    moving inwards) and widens the effective pitch, ``D_t' = D_t + d``, which raises P_fail;
    negative drifts narrow it and only help, so the tolerable drift is the positive one.
    Velocity: ``v_r = d γ/(2π R0)`` (:func:`velocity_from_drift_per_rev`).

    Parameters
    ----------
    detection_radius : float
        R_d [µrad].
    pitch : float
        Nominal pitch D_t [µrad].
    sigma : float
        Jitter RMS σ [µrad].
    target : float
        Required failure probability, ``0 < target < 1``.
    n_tracks : int or None, optional
        2N; None/0 = automatic.

    Returns
    -------
    float
        d [µrad per revolution]; **nan** if P_fail exceeds the target already without drift
        (no drift is tolerable, not even zero).
    """
    rd = _positive("detection_radius", detection_radius, "µrad")
    dt = _positive("pitch", pitch, "µrad")
    s = _positive("sigma", sigma, "µrad", allow_zero=True)
    target = float(target)
    if not 0.0 < target < 1.0:
        raise ValueError(f"target = {target:g} is out of range: must be in (0, 1)")

    def g(drift):
        return p_fail(s, rd, dt, n_tracks, drift_per_rev=drift) - target

    if g(0.0) > 0.0:
        return math.nan
    lo, hi = 0.0, max(0.05 * dt, 0.05 * rd)
    while g(hi) <= 0.0:
        lo, hi = hi, 2.0 * hi
        if hi > 1e9 * (rd + dt):
            return math.inf
    return float(optimize.brentq(g, lo, hi, xtol=1e-10 * (rd + dt), rtol=1e-12))


def tolerable_pitch(detection_radius, sigma, target, n_tracks=None, drift_per_rev=0.0):
    """Largest nominal track pitch D_t [µrad] with ``p_fail(σ, D_t + d) <= target`` (Eq. 5–7).

    The lever left when the jitter cannot be reduced: a denser spiral (at the price of a
    longer scan, :func:`mean_acquisition_time` ∝ 1/D_t').  P_fail grows with the effective
    pitch ``D_t' = D_t + d`` (d = ``drift_per_rev``); the crossing is bracketed by halving or
    doubling D_t from the σ = 0 answer and refined by Brent's method (tolerance 1e-10 R_d).
    At σ = 0 only the gap between the tracks fails: ``D_t' = 2R_d/(1 − target)``.

    Parameters
    ----------
    detection_radius : float
        R_d [µrad].
    sigma : float
        Jitter RMS σ [µrad], >= 0.
    target : float
        Required failure probability, ``0 < target < 1``.
    n_tracks : int or None, optional
        2N; None/0 = automatic.
    drift_per_rev : float, optional
        Drift per revolution d [µrad] (Eq. 7).

    Returns
    -------
    float
        D_t [µrad]; **nan** if no pitch down to 1e-3 R_d (and > −d) meets the target.
    """
    rd = _positive("detection_radius", detection_radius, "µrad")
    s = _positive("sigma", sigma, "µrad", allow_zero=True)
    target = float(target)
    if not 0.0 < target < 1.0:
        raise ValueError(f"target = {target:g} is out of range: must be in (0, 1)")
    drift = float(drift_per_rev)

    def g(pitch):
        return p_fail(s, rd, pitch + drift, n_tracks) - target

    # bracket from the σ = 0 answer, halving down / doubling up (small pitches are costly:
    # the automatic track count grows like σ/D_t)
    floor = max(1e-3 * rd, 1e-3 * rd - drift)
    start = max(2.0 * rd / (1.0 - target) - drift, floor)
    if g(start) <= 0.0:
        lo, hi = start, 2.0 * start
        while g(hi) <= 0.0:
            lo, hi = hi, 2.0 * hi
    else:
        hi, lo = start, 0.5 * start
        while g(lo) > 0.0:
            if lo <= floor:
                return math.nan
            hi, lo = lo, max(0.5 * lo, floor)
    return float(optimize.brentq(g, lo, hi, xtol=1e-10 * rd, rtol=1e-12))


# ------------------------------------------------------------------------------------------
# Section 4: correlations between tracks and during the passage
# ------------------------------------------------------------------------------------------
def revolution_time(sigma_uc, scan_speed):
    """Mean time between tracks ``T_rev = sqrt(π/2) σ_uc 2π/γ`` [s] (Eq. 8).

    The mean circumference at the target's (Rayleigh-distributed) radius, ``2π E[r]`` with
    ``E[r] = sqrt(π/2) σ_uc``, over γ.  Seed: 101.7 s (M1), 0.1637 s (M2).

    Parameters
    ----------
    sigma_uc : float or array_like
        Per-axis target uncertainty σ_uc [µrad].
    scan_speed : float or array_like
        γ [µrad/s].
    """
    return _out(_SQRT_HALF_PI * np.asarray(sigma_uc, dtype=float) * 2.0 * math.pi
                / np.asarray(scan_speed, dtype=float))  # Eq. 8


def track_correlation(spectrum, sigma_uc, scan_speed):
    """Jitter correlation between adjacent tracks, ``ρ(T_rev)`` (Eq. 8–10).

    ``spectrum.autocorrelation`` is the Wiener–Khinchin ACF (Eq. 9), ``exp(−2π f_r |τ|)`` for
    the Lorentzian (Eq. 10).  Seed: M2 with f_r = 1 Hz → 35.8 %; with 4γ → 77.3 %.

    Parameters
    ----------
    spectrum : linkacq.spectra.Spectrum
        Per-axis jitter spectrum.
    sigma_uc : float
        σ_uc [µrad].
    scan_speed : float or array_like
        γ [µrad/s].

    Returns
    -------
    float or ndarray
        ρ (dimensionless).
    """
    return _out(spectrum.autocorrelation(revolution_time(sigma_uc, scan_speed)))


def gamma_min(f_rolloff, sigma_uc):
    """Minimum scan speed for strong track-to-track correlation (Eq. 11) [µrad/s].

    ``γ_min = f_r sqrt(π/2) (2π)² σ_uc``: the γ at which ``ρ(T_rev) = 1/e`` for the
    Lorentzian's ACF ``exp(−2π f_r τ)``.  Seed: M2 (f_r = 1 Hz, σ_uc = 291 µrad) →
    1.44e4 µrad/s.

    Parameters
    ----------
    f_rolloff : float or array_like
        Roll-off frequency f_r [Hz].
    sigma_uc : float or array_like
        σ_uc [µrad].
    """
    return _out(np.asarray(f_rolloff, dtype=float) * _SQRT_HALF_PI * (2.0 * math.pi) ** 2
                * np.asarray(sigma_uc, dtype=float))  # Eq. 11


def max_rolloff(scan_speed, sigma_uc):
    """Largest roll-off f_r [Hz] with strong track correlation at scan speed γ (Eq. 11 inverted).

    Parameters
    ----------
    scan_speed : float or array_like
        γ [µrad/s].
    sigma_uc : float or array_like
        σ_uc [µrad].
    """
    return _out(np.asarray(scan_speed, dtype=float)
                / (_SQRT_HALF_PI * (2.0 * math.pi) ** 2 * np.asarray(sigma_uc, dtype=float)))


def correlated_track_p_fail(p_uc, rho):
    """Heuristic failure probability with track-to-track correlation, ``P_uc [1 − ρ(T_rev)]``.

    The seed's interpolation (Sec. 4.1) between the uncorrelated limit P_uc (Eq. 6) and full
    correlation.  **An approximation only** (erratum 8): it reaches 0 at ρ = 1, while the
    exact probability for fully correlated tracks does not vanish.  Negative ρ (e.g. the
    sinc ACF of BLWGN) gives values above P_uc; the result is clipped to [0, 1].

    Parameters
    ----------
    p_uc : float or array_like
        Uncorrelated failure probability.
    rho : float or array_like
        ρ(T_rev).
    """
    return _out(np.clip(np.asarray(p_uc, dtype=float) * (1.0 - np.asarray(rho, dtype=float)),
                        0.0, 1.0))


def passage_time(detection_radius, scan_speed):
    """Beam passage time ``T_pass = 2 R_d/γ`` [s] (Sec. 4.2)."""
    return _out(2.0 * np.asarray(detection_radius, dtype=float) / np.asarray(scan_speed, dtype=float))


def nyquist_frequency(integration_time):
    """Nyquist frequency of the integration windows, ``f_ny = 1/(2 T_int)`` [Hz] (Sec. 4.2)."""
    return _out(0.5 / np.asarray(integration_time, dtype=float))


def critical_frequency(scan_speed, detection_radius):
    """Critical frequency ``f_crit = γ/(4 R_d)`` [Hz] (Eq. 12).

    Above it the windows of one passage decorrelate.  Seed: 0.125 Hz (M1), 140 Hz (M2).
    """
    return _out(np.asarray(scan_speed, dtype=float) / (4.0 * np.asarray(detection_radius, dtype=float)))  # Eq. 12


def band_limited_sigma(spectrum, f_max):
    """Per-axis jitter RMS up to ``f_max`` [µrad] (Eq. 15).

    ``σ = sqrt(2 ∫_0^{f_max} PSD_two-sided df) = sqrt(∫_0^{f_max} S_one-sided df)``, i.e.
    ``spectrum.rms(f_max)``.  With ``f_max = f_crit`` it is the σ for which Eq. 6 is the
    worst-case estimate of Sec. 4.2.
    """
    return _out(spectrum.rms(f_max))  # Eq. 15


def windows_per_side(detection_radius, scan_speed, integration_time):
    """Windows on each side of closest approach, ``J = max(1, round(T_pass/(2 T_int)))``.

    The one definition of J (docs/conventions.md, LIM: windows aligned to the closest-approach
    instant, J on each side), used by the analytic model, the Monte Carlo engine, the rare-event
    estimator, the reference simulator, the cost model and the dashboard.  ``round`` is
    Python's (half to even).  Pass the operating radius R_d(1) at T_int
    (:func:`scenario_windows_per_side` does so for a scenario).  M1 (T_pass = 4 s): J = 2 at
    T_int = 1 s, 1 at 2 s.  Returns ``math.inf`` where T_pass/T_int overflows a float.
    """
    ratio = float(passage_time(detection_radius, scan_speed)) / (2.0 * float(integration_time))
    if not ratio < 1e300:  # no window count a caller could allocate; cost.py reports it
        return math.inf
    return max(1, int(round(ratio)))


def n_windows_in_passage(detection_radius, scan_speed, integration_time):
    """Number of windows during a passage, ``2 J`` (:func:`windows_per_side`)."""
    return 2 * windows_per_side(detection_radius, scan_speed, integration_time)


def window_product_p_fail(sigma, detection_radius, pitch, scan_speed, integration_time,
                          waist=None, n_windows=None, e_crit=None, n_tracks=None,
                          drift_per_rev=0.0):
    """Uncorrelated-window asymptote of Sec. 4.2 / 5.3 (Eq. 13 applied at every x_t).

    ``P = (2/D') ∫ Π_windows P_tot(x_t; R_d(n)) dx_t`` with windows in pairs around closest
    approach, radii R_d(1), R_d(1), R_d(2), R_d(2), … from Eq. 2 (see
    :func:`paired_window_radii`).  This is the limit the LIM reaches when the jitter extends
    beyond f_ny; at full correlation (Eq. 14) it is Eq. 6 itself.

    Parameters
    ----------
    sigma : float or array_like
        σ [µrad].
    detection_radius : float
        R_d [µrad]; defines E_crit at ``integration_time`` unless ``e_crit`` is given.
    pitch : float
        D_t [µrad].
    scan_speed : float
        γ [µrad/s].
    integration_time : float
        T_int [s].
    waist : float, optional
        w [µrad]; default R_d.
    n_windows : int, optional
        Default :func:`n_windows_in_passage`.
    e_crit : float, optional
        Fixed critical energy (fixed-E_crit mode).
    n_tracks : int or None, optional
        2N; None/0 = automatic.
    drift_per_rev : float, optional
        Drift per revolution [µrad] (Eq. 7).

    Returns
    -------
    float or ndarray
        P_fail.
    """
    w = detection_radius if waist is None else waist
    if n_windows is None:
        n_windows = n_windows_in_passage(detection_radius, scan_speed, integration_time)
    one_side = window_radii(detection_radius, w, scan_speed, integration_time,
                            (int(n_windows) + 1) // 2, e_crit=e_crit)
    radii = paired_window_radii(one_side, n_windows)
    return p_fail(sigma, detection_radius, pitch, n_tracks=n_tracks, drift_per_rev=drift_per_rev,
                  window_radii=radii)


#: Above this many windows :func:`window_asymptote` evaluates the product on a fixed offset
#: grid (:func:`p_fail`'s adaptive rule grows steeply with the number of distinct radii; M2
#: has 90 windows).
WINDOW_ASYMPTOTE_EXACT_MAX = 8


def window_asymptote(sigma, radii, pitch_eff, n_tracks=None, n_sigma=48, n_x=201):
    """Uncorrelated-window asymptote (Eq. 13 inside Eq. 6) of P_fail for each σ [µrad], fast.

    ``radii``: the R_d(n) of all windows of a passage [µrad] (:func:`paired_window_radii`);
    ``pitch_eff``: D_t' [µrad] (Eq. 7).  Up to :data:`WINDOW_ASYMPTOTE_EXACT_MAX` windows:
    :func:`p_fail` (adaptive, ~1e-8).  More windows: the product Π_windows P_tot(x_t; R_d(n))
    of :func:`p_miss_given_offset` on a Simpson grid of ``n_x`` offsets x_t ∈ [0, D'/2] and
    ``n_sigma`` σ-nodes, interpolated in log P (display accuracy ~1e-3; the dashboard's curve).
    """
    sigma = np.asarray(sigma, float)
    radii = np.asarray(radii, float)
    if radii.size <= WINDOW_ASYMPTOTE_EXACT_MAX:
        return np.clip(np.asarray(p_fail(sigma, radii.max(), pitch_eff, n_tracks=n_tracks,
                                         window_radii=radii), float), 0.0, 1.0)
    r_u, mult = np.unique(np.round(radii, 9), return_counts=True)
    keep = r_u > 0
    r_u, mult = r_u[keep], mult[keep]
    s_nodes = np.linspace(sigma.min(), sigma.max(), n_sigma) if sigma.size > n_sigma else sigma
    nt = n_tracks or auto_tracks(s_nodes, r_u.max(), pitch_eff)
    x = np.linspace(0.0, pitch_eff / 2.0, n_x)
    w = np.ones(n_x)
    w[1:-1:2], w[2:-1:2] = 4.0, 2.0
    w *= (x[1] - x[0]) / 3.0 * 2.0 / pitch_eff
    log_tot = np.zeros((s_nodes.size, n_x))
    with np.errstate(divide="ignore"):
        for r, m in zip(r_u, mult):
            p = p_miss_given_offset(x[None, :], r, pitch_eff, s_nodes[:, None], nt)  # Eq. 4-5
            log_tot += m * np.log(np.clip(p, 1e-300, 1.0))  # Eq. 13: product over windows
    p_nodes = np.exp(log_tot) @ w  # Eq. 6: mean over the offset
    if s_nodes is sigma:
        return np.clip(p_nodes, 0.0, 1.0)
    lp = np.interp(sigma, s_nodes, np.log(np.maximum(p_nodes, 1e-300)))
    return np.clip(np.exp(lp), 0.0, 1.0)


def f_min(lsd, target_rms, dof=1, sided="two"):
    """BLWGN cut-off [Hz] at which the total jitter RMS reaches ``target_rms`` (Sec. 5.4).

    Total RMS = ``sqrt(dof · k · lsd² · f_cut)`` (k = 2 for a two-sided level, 1 one-sided),
    so ``f_min = target_rms² / (dof · k · lsd²)``.  The seed uses ``target_rms = 2 R_d``:
    0.8 Hz for 2-dof at 150 µrad/√Hz and 0.4 Hz for 1-dof at 300 µrad/√Hz (R_d = 135 µrad;
    exactly 0.81 and 0.405 Hz).

    Parameters
    ----------
    lsd : float
        Linear spectral density [µrad/√Hz], ``> 0``.
    target_rms : float
        Total RMS to reach [µrad] (typically 2 R_d).
    dof : {1, 2}, optional
        Jitter degrees of freedom.
    sided : {"two", "one"}, optional
        Sidedness of ``lsd``.
    """
    lsd = _positive("lsd", lsd, "µrad/√Hz")
    if dof not in (1, 2):
        raise ValueError(f"dof = {dof!r} is not allowed: must be 1 or 2")
    if sided not in ("one", "two"):
        raise ValueError(f"sided = {sided!r} is not allowed: must be 'one' or 'two'")
    k = 2.0 if sided == "two" else 1.0
    return float(target_rms) ** 2 / (dof * k * lsd**2)


def mean_acquisition_time(sigma_uc, scan_speed, pitch):
    """Mean time [s] for the spiral to reach the target, ``2π σ_uc² / (γ D_t)``.

    Derivation: the spiral r = D_t θ/2π sweeps area at the rate γ·D_t (a strip of width D_t
    at speed γ), so it reaches radius r after ``t(r) = π r²/(γ D_t)``.  For a 2-D Gaussian
    target, ``E[r²] = 2 σ_uc²``, hence ``E[t] = 2π σ_uc²/(γ D_t)``.  Detection failures
    (re-scans) are not included.  Use the effective pitch D_t' for a drifting target (the
    pitch seen in the target's frame).

    Parameters
    ----------
    sigma_uc : float
        σ_uc [µrad].
    scan_speed : float
        γ [µrad/s].
    pitch : float
        D_t [µrad].
    """
    return _out(2.0 * math.pi * np.asarray(sigma_uc, dtype=float) ** 2
                / (np.asarray(scan_speed, dtype=float) * np.asarray(pitch, dtype=float)))


# ------------------------------------------------------------------------------------------
# scenario conveniences
# ------------------------------------------------------------------------------------------
def operating_radius(scenario) -> float:
    """R_d(1) [µrad] at the scenario's T_int (fixed-R_d: R_d itself; fixed-E_crit: Eq. 1)."""
    if getattr(scenario, "detection_mode", "fixed_rd") == "fixed_ecrit":
        return detection_radius_at_fixed_energy(scenario.detection_radius, scenario.waist,
                                                scenario.scan_speed, scenario.reference_time,
                                                scenario.integration_time)
    return float(scenario.detection_radius)


def scenario_e_crit(scenario) -> float:
    """E_crit [peak intensity × s] of a scenario (set by R_d at its reference time)."""
    return critical_energy(scenario.detection_radius, scenario.waist, scenario.scan_speed,
                           scenario.reference_time)


def scenario_windows_per_side(scenario) -> int:
    """J of a scenario (:func:`windows_per_side` at the operating radius R_d(1) at T_int)."""
    return windows_per_side(operating_radius(scenario), scenario.scan_speed,
                            scenario.integration_time)


def scenario_window_radii(scenario, n_per_side=None):
    """R_d(1), …, R_d(n) [µrad] of a scenario's windows after closest approach (Eq. 2).

    With the scenario's E_crit (:func:`scenario_e_crit`, so fixed-E_crit mode included);
    ``n_per_side`` defaults to J (:func:`scenario_windows_per_side`).  0.0 for windows that
    cannot detect.  :func:`paired_window_radii` lays them out on both sides.
    """
    n = scenario_windows_per_side(scenario) if n_per_side is None else n_per_side
    return window_radii(scenario.detection_radius, scenario.waist, scenario.scan_speed,
                        scenario.integration_time, n, e_crit=scenario_e_crit(scenario))


def scenario_p_fail(scenario, sigma, n_windows=1):
    """Analytic P_fail (Eq. 6) of a scenario at jitter RMS ``sigma`` [µrad].

    Uses the operating radius (:func:`operating_radius`), the effective pitch
    ``D_t + drift_per_rev`` (Eq. 7) and ``scenario.analytic_tracks`` (0 = automatic).  With
    ``n_windows > 1`` it is the uncorrelated-window asymptote (:func:`window_product_p_fail`).
    """
    from . import cost

    sig = np.asarray(sigma, dtype=float)
    cost.check_analytic(scenario, n_sigma=sig.size,
                        sigma_max=float(np.max(sig)) if sig.size else 0.0, n_windows=n_windows)
    n_tracks = scenario.analytic_tracks or None
    if int(n_windows) > 1:
        return window_product_p_fail(sigma, scenario.detection_radius, scenario.track_pitch,
                                     scenario.scan_speed, scenario.integration_time,
                                     waist=scenario.waist, n_windows=n_windows,
                                     e_crit=scenario_e_crit(scenario), n_tracks=n_tracks,
                                     drift_per_rev=scenario.drift_per_rev)
    return p_fail(sigma, operating_radius(scenario), scenario.track_pitch, n_tracks=n_tracks,
                  drift_per_rev=scenario.drift_per_rev)


#: What a non-finite (nan) tolerance of :func:`scales` / :func:`tolerable_drift` means, for
#: the CLI and the dashboard to print instead of "nan".
UNDEFINED_NOTES = {
    "tolerable_sigma": "any: no σ reaches the target (P_fail stays below its σ → ∞ limit "
                       "exp(−2R_d/D_t'))",
    "tolerable_sigma_over_rd": "any: no σ reaches the target",
    "tolerable_drift_per_rev": "none: P_fail exceeds the target already without drift",
    "tolerable_radial_velocity": "none: P_fail exceeds the target already without drift",
    "tolerable_pitch": "none: no track pitch down to 1e-3 R_d meets the target",
}


def undefined_note(key: str, value) -> str | None:
    """What to print instead of a non-finite ``value`` of ``key`` (:data:`UNDEFINED_NOTES`),
    or None (print the value)."""
    if isinstance(value, float) and not math.isfinite(value):
        return UNDEFINED_NOTES.get(key)
    return None

#: Units of the entries of :func:`scales` ("" = dimensionless).
SCALES_UNITS = {
    "T_rev": "s",
    "T_pass": "s",
    "f_crit": "Hz",
    "f_ny": "Hz",
    "gamma_min": "µrad/s",
    "gamma_min_method": "",
    "rho_T_rev": "",
    "detection_radius": "µrad",
    "rd2": "µrad",
    "n_windows": "",
    "window_radii": "µrad",  # R_d(1..J), at most the first 4
    "effective_pitch": "µrad",
    "overlap": "µrad",
    "overlap_effective": "µrad",
    "radial_velocity": "µrad/s",
    "jitter_rms_axis": "µrad",
    "jitter_rms_total": "µrad",
    "sigma_f_crit": "µrad",
    "n_tracks": "",
    "p_fail": "",
    "p_fail_window_asymptote": "",
    "p_fail_track_correlated": "",
    "target_p_fail": "",
    "tolerable_sigma": "µrad",
    "tolerable_drift_per_rev": "µrad/rev",
    "tolerable_radial_velocity": "µrad/s",
    "tolerable_pitch": "µrad",
    "mean_acquisition_time": "s",
    "verdict": "",
}


def scales(scenario) -> dict:
    """Every characteristic scale of a scenario, for the CLI and the dashboard card.

    Keys and units are in :data:`SCALES_UNITS`.  Values are floats (``None`` where undefined,
    e.g. correlations without jitter).

    * ``T_rev`` (Eq. 8), ``T_pass = 2R_d/γ``, ``f_crit`` (Eq. 12), ``f_ny = 1/(2T_int)``.
    * ``gamma_min``: Eq. 11 with f_r for a Lorentzian; for any other shape the scan speed at
      which ρ(T_rev) = 1/e, ``γ = sqrt(π/2) 2π σ_uc / τ_e`` with τ_e the first 1/e crossing of
      the numerical ACF (``spectrum.correlation_width()``) — the same definition, which for
      the Lorentzian reduces to Eq. 11 (``gamma_min_method`` says which was used).
    * ``rho_T_rev``: ρ(T_rev) at the scenario's γ; ``p_fail_track_correlated`` the heuristic
      ``P_uc [1 − ρ]`` (erratum 8: approximation).
    * ``detection_radius`` (operating R_d(1)), ``rd2`` = R_d(2) (Eq. 2), ``window_radii``,
      ``n_windows`` (:func:`n_windows_in_passage`).
    * ``overlap = 2R_d − D_t`` and ``overlap_effective = 2R_d − D_t'``; ``effective_pitch``
      D_t' (Eq. 7); ``radial_velocity`` v_r of the drift.
    * ``jitter_rms_axis`` (whole spectrum, per axis), ``jitter_rms_total`` (× √dof),
      ``sigma_f_crit`` (Eq. 15, per axis, up to f_crit).
    * ``n_tracks``: the explicit 2N of the product (0: all tracks in the Poisson-summed form,
      σ ≫ D_t', see :func:`p_fail`).
    * ``p_fail``: Eq. 6 at σ = ``sigma_f_crit`` — the worst-case estimate of Sec. 4.2;
      ``p_fail_window_asymptote``: the uncorrelated-window product at the same σ.
    * ``tolerable_sigma`` at ``target_p_fail`` (with the scenario's drift);
      ``tolerable_drift_per_rev`` at σ = ``sigma_f_crit`` and its ``tolerable_radial_velocity``
      at R0; ``tolerable_pitch``: the largest D_t meeting the target at σ = ``sigma_f_crit``
      (with the scenario's drift).
    * ``mean_acquisition_time`` = 2π σ_uc²/(γ D_t') (:func:`mean_acquisition_time`).
    * ``verdict``: one sentence — meets the target or not, why, and what would (:func:`verdict`).
    """
    from . import cost

    sc = scenario
    cost.check_scales(sc)
    spec = sc.spectrum()
    if spec is not None and not float(spec.variance()) > 0.0:
        spec = None
    rd = operating_radius(sc)
    gamma = sc.scan_speed
    t_rev = float(revolution_time(sc.sigma_uc, gamma))
    f_crit = float(critical_frequency(gamma, rd))
    n_w = 2 * scenario_windows_per_side(sc)
    radii = scenario_window_radii(sc, max(2, n_w // 2))
    d_eff = sc.effective_pitch
    n_tracks = sc.analytic_tracks or None

    out: dict = {
        "T_rev": t_rev,
        "T_pass": float(passage_time(rd, gamma)),
        "f_crit": f_crit,
        "f_ny": float(nyquist_frequency(sc.integration_time)),
        "gamma_min": None,
        "gamma_min_method": None,
        "rho_T_rev": None,
        "detection_radius": rd,
        "rd2": float(radii[1]),
        "n_windows": n_w,
        "window_radii": [float(r) for r in radii[: min(4, max(1, n_w // 2))]],
        "effective_pitch": d_eff,
        "overlap": 2.0 * rd - sc.track_pitch,
        "overlap_effective": 2.0 * rd - d_eff,
        "radial_velocity": sc.radial_velocity,
        "jitter_rms_axis": 0.0,
        "jitter_rms_total": 0.0,
        "sigma_f_crit": 0.0,
    }
    if spec is not None:
        shape = getattr(spec, "shape", "")
        if shape == "lorentzian":
            out["gamma_min"] = float(gamma_min(spec.f_rolloff, sc.sigma_uc))
            out["gamma_min_method"] = "Eq. 11 (Lorentzian f_r)"
        else:
            tau_e = spec.correlation_width()
            out["gamma_min"] = (_SQRT_HALF_PI * 2.0 * math.pi * sc.sigma_uc / tau_e
                                if math.isfinite(tau_e) and tau_e > 0 else None)
            out["gamma_min_method"] = "rho(T_rev) = 1/e (numerical ACF)"
        out["rho_T_rev"] = float(spec.autocorrelation(t_rev))
        axis = float(spec.rms())
        out["jitter_rms_axis"] = axis
        out["jitter_rms_total"] = axis * math.sqrt(sc.dof)
        out["sigma_f_crit"] = float(band_limited_sigma(spec, f_crit))
    sigma = out["sigma_f_crit"]
    if rd > 0.0:
        n_used = n_tracks or track_sum(sigma, rd, d_eff)[0]  # 0: all tracks, Poisson form
        p = float(p_fail(sigma, rd, sc.track_pitch, n_tracks=n_tracks,
                         drift_per_rev=sc.drift_per_rev))
        p_w = float(scenario_p_fail(sc, sigma, n_windows=n_w)) if n_w > 1 else p
        tol_s = tolerable_sigma(rd, sc.track_pitch, sc.target_p_fail, n_tracks,
                                drift_per_rev=sc.drift_per_rev)
        tol_d = tolerable_drift(rd, sc.track_pitch, sigma, sc.target_p_fail, n_tracks)
        tol_p = tolerable_pitch(rd, sigma, sc.target_p_fail, n_tracks,
                                drift_per_rev=sc.drift_per_rev)
    else:
        n_used, p, p_w, tol_s, tol_d, tol_p = 0, 1.0, 1.0, 0.0, math.nan, math.nan
    out.update({
        "n_tracks": int(n_used),
        "p_fail": p,
        "p_fail_window_asymptote": p_w,
        "p_fail_track_correlated": (float(correlated_track_p_fail(p, out["rho_T_rev"]))
                                    if out["rho_T_rev"] is not None else p),
        "target_p_fail": sc.target_p_fail,
        "tolerable_sigma": tol_s,
        "tolerable_drift_per_rev": tol_d,
        "tolerable_radial_velocity": float(velocity_from_drift_per_rev(
            tol_d, sc.drift_reference_radius, gamma)),
        "tolerable_pitch": tol_p,
        "mean_acquisition_time": float(mean_acquisition_time(sc.sigma_uc, gamma, d_eff)),
    })
    p_plain = None
    if rd > 0.0 and sc.drift_per_rev > 0.0:
        p_plain = float(p_fail(sigma, rd, sc.track_pitch, n_tracks=n_tracks))
    out["verdict"] = verdict(out, sc.drift_per_rev, p_plain)
    return out


def verdict(scale: dict, drift_per_rev: float = 0.0, p_without_drift: float | None = None) -> str:
    """One sentence from :func:`scales` (``scale``): does the analytic P_fail meet the target,
    why not, and which single change (σ, track pitch, drift) would meet it.
    ``p_without_drift``: P_fail at the same σ without the drift (a positive drift only)."""
    p, target = scale["p_fail"], scale["target_p_fail"]
    rd = scale["detection_radius"]
    if not rd > 0.0:
        return "misses the target: the detection radius is 0"
    if p <= target:
        return (f"meets the target: P_fail {p:.3g} <= {target:.3g} (Eq. 6 at σ up to f_crit, "
                f"the worst case of Sec. 4.2)")
    sigma, tol_s = scale["sigma_f_crit"], scale["tolerable_sigma"]
    options = []
    if tol_s > 0.0:
        # σ up to f_crit is linear in the spectrum's amplitude (LSD or RMS level)
        scale_by = f" (the jitter amplitude × {tol_s / sigma:.3g})" if sigma > 0.0 else ""
        options.append(f"σ up to f_crit <= {tol_s:.3g} µrad{scale_by}")
    if math.isfinite(scale["tolerable_pitch"]):
        options.append(f"a track pitch <= {scale['tolerable_pitch']:.4g} µrad")
    drift_helps = drift_per_rev > 0.0 and p_without_drift is not None and p_without_drift <= target
    if drift_helps:
        options.append(f"a drift <= {scale['tolerable_drift_per_rev']:.3g} µrad/rev")
        why = (f"the drift widens the pitch to D_t' = {scale['effective_pitch']:.4g} µrad "
               f"(without it P_fail = {p_without_drift:.3g})")
    elif tol_s == 0.0:
        why = (f"the tracks leave a gap already without jitter (D_t' = "
               f"{scale['effective_pitch']:.4g} > 2R_d = {2.0 * rd:.4g} µrad)")
    else:
        why = f"σ up to f_crit = {sigma:.3g} µrad exceeds the tolerable {tol_s:.3g} µrad"
    fix = " or ".join(options) if options else "no single change of σ, pitch or drift"
    return f"misses the target (P_fail {p:.3g} > {target:.3g}): {why}; met with {fix}"
