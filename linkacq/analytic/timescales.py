"""Time scales and frequencies of the scan (Sec. 4, Eq. 8, 11, 12, 15).

T_rev (Eq. 8), the track correlation ρ(T_rev) (Eq. 8–10), γ_min (Eq. 11), T_pass,
f_ny, f_crit (Eq. 12), the band-limited σ (Eq. 15), f_min and the mean acquisition time.
"""

from __future__ import annotations

import math

import numpy as np

from ._util import _out, _positive, _SQRT_HALF_PI

__all__ = [
    "band_limited_sigma",
    "critical_frequency",
    "f_min",
    "gamma_at_correlation_width",
    "gamma_min",
    "max_rolloff",
    "mean_acquisition_time",
    "nyquist_frequency",
    "passage_time",
    "revolution_time",
    "track_correlation",
]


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


def gamma_at_correlation_width(tau_e, sigma_uc):
    """Scan speed [µrad/s] at which T_rev (Eq. 8) equals the 1/e correlation time τ_e [s].

    ``γ = sqrt(π/2) 2π σ_uc / τ_e``: γ_min of Eq. 11 for any spectrum, with τ_e the first 1/e
    crossing of its ACF (for the Lorentzian τ_e = 1/(2π f_r), which gives :func:`gamma_min`).
    """
    return _out(_SQRT_HALF_PI * 2.0 * math.pi * np.asarray(sigma_uc, dtype=float)
                / np.asarray(tau_e, dtype=float))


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
