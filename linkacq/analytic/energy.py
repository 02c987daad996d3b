"""Energy collected next to a track and the radius of detection (Sec. 2, Eq. 1–2).

The energy normalisation (``I0·A_ap·T_l = 1``) is described in :mod:`linkacq.analytic`.
The scenario-level quantities here are the one definition of E_crit and of the
operating radius R_d(1) at T_int (fixed-E_crit mode included) that every engine uses.
"""

from __future__ import annotations

import numpy as np
from scipy import special

from ._util import _out, _SQRT2, _SQRT_HALF_PI

__all__ = [
    "accumulated_energy",
    "critical_energy",
    "detection_radius_at_fixed_energy",
    "operating_radius",
    "scenario_e_crit",
    "window_detection_radius",
]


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
