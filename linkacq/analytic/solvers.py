"""Requirements solved for one parameter: tolerable σ, drift and track pitch (Eq. 6–7).
"""

from __future__ import annotations

import math

from scipy import optimize

from ._util import _positive
from .pfail import p_fail
from .tracks import far_field_limit

__all__ = [
    "tolerable_drift",
    "tolerable_pitch",
    "tolerable_sigma",
]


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
