"""Radial drift and the effective track pitch (Sec. 3.3, Eq. 7).
"""

from __future__ import annotations

import math

import numpy as np

from ._util import _out

__all__ = [
    "drift_per_rev_from_velocity",
    "effective_pitch",
    "velocity_from_drift_per_rev",
]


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
