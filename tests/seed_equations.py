"""The seed paper's equations written out again with scipy, for expected values in tests.

Independent of ``linkacq`` (nothing is imported from it), so that a test comparing linkacq's
number with one of these checks the implementation against the paper (Hechenblaikner, Applied
Optics 2022; /work/shared/seed), not against its own earlier output.  Erratum 1 applies: the
product of Eq. 6 runs over P_{n+k}.
"""

from __future__ import annotations

import math

from scipy.integrate import quad
from scipy.optimize import brentq
from scipy.special import erfc


def p_fail_eq6(sigma, rd, pitch, n_tracks=10):
    """Eq. 5–6: P_tot = (2/D_t) ∫_0^{D_t/2} Π_{k=−N+1}^{N} P_{n+k}(x_t) dx_t, 2N = n_tracks."""
    half = n_tracks // 2
    ks = range(-half + 1, half + 1)
    s = math.sqrt(2.0) * sigma

    def p_tot(x):
        out = 1.0
        for k in ks:
            out *= 0.5 * (erfc((x + rd - k * pitch) / s) + erfc((rd + k * pitch - x) / s))
        return out

    return 2.0 / pitch * quad(p_tot, 0.0, pitch / 2.0, epsabs=0.0, epsrel=1e-13, limit=200)[0]


def tolerable_sigma_eq6(rd, pitch, target, n_tracks=10):
    """σ with Eq. 6 = target (P_tot grows with σ where the tracks overlap) [µrad]."""
    return brentq(lambda s: p_fail_eq6(s, rd, pitch, n_tracks) - target, 1e-3 * rd, rd,
                  xtol=1e-12, rtol=1e-14)


def tolerable_pitch_eq6(rd, sigma, target, n_tracks=10):
    """Largest D_t with Eq. 6 = target at σ (P_tot grows with D_t) [µrad]."""
    return brentq(lambda d: p_fail_eq6(sigma, rd, d, n_tracks) - target, 0.5 * rd, 2.0 * rd,
                  xtol=1e-12, rtol=1e-14)


def f_crit_eq12(scan_speed, rd):
    """Eq. 12: f_crit = γ / (4 R_d) [Hz]."""
    return scan_speed / (4.0 * rd)


def sigma_blwgn_eq15(lsd_two_sided, f_cut, f_max):
    """Eq. 15 for a flat two-sided LSD A up to f_cut: σ = sqrt(2 ∫_0^{f_max} A² df) [µrad]."""
    return math.sqrt(2.0 * lsd_two_sided**2 * min(f_cut, f_max))


def window_radius_eq3(n, rd, waist, y_int):
    """R_d(n) of window n from Eq. 2 (window 1 at R_d) and Eq. 3 (the same E_crit in window n):
    exp(−2R_d(n)²/w²)[erf(√2 n y/w) − erf(√2 (n−1) y/w)] = exp(−2R_d²/w²) erf(√2 y/w) [µrad]."""
    a = math.sqrt(2.0) * y_int / waist
    ratio = math.erf(a) / (math.erf(n * a) - math.erf((n - 1) * a))
    return math.sqrt(rd**2 - 0.5 * waist**2 * math.log(ratio))


def revolution_time_eq8(sigma_uc, scan_speed):
    """Eq. 8: T_rev = sqrt(π/2) σ_uc 2π / γ [s]."""
    return math.sqrt(math.pi / 2.0) * sigma_uc * 2.0 * math.pi / scan_speed


def lorentzian_acf_eq10(tau, f_rolloff):
    """Eq. 10: r_xx(τ) = exp(−2π |τ| f_r)."""
    return math.exp(-2.0 * math.pi * abs(tau) * f_rolloff)
