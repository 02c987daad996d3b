"""Detection thresholds and the three detection models on sampled beam paths (Sec. 2, 5.1).

Energy normalisation (shared with :mod:`linkacq.analytic`): ``E = ∫ exp(−2 d(t)²/w²) dt``
[s], i.e. I₀·A·T = 1, with ``d`` the distance beam centre – target [µrad] and ``w`` the waist.

Thresholds (docs/conventions.md "Detection"):

* ``fixed_rd`` — ``E_crit`` is the energy collected at lateral distance R_d from a straight
  track over one window starting at closest approach (Eq. 1); the later-window radii R_d(n)
  follow from Eq. 2.
* ``fixed_ecrit`` — ``E_crit`` is set by R_d at the reference integration time T_ref; R_d(1)
  at T_int and the R_d(n) follow from it.  The HSM uses that effective R_d(1).

Models on sampled data (all vectorised over a leading batch axis):

* HSM — :func:`hsm_first_contact`: exact minimum distance on each step of the
  piecewise-linear relative path (segment–point distance) and the first instant within R_d.
* LIM — :func:`lim_detects`: ``|x − mean radial jitter| < R_d(n)`` per window.
* NLPM — :func:`window_energies` (composite Simpson rule per window) ``>= E_crit``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "Thresholds",
    "detection_thresholds",
    "gaussian_intensity",
    "hsm_first_contact",
    "lim_detects",
    "lim_window_orders",
    "simpson_weights",
    "window_energies",
]


@dataclass(frozen=True)
class Thresholds:
    """Detection thresholds of a scenario at its integration time.

    Attributes
    ----------
    e_crit : float
        Critical energy E_crit [s] (normalised energy, I₀·A·T = 1).
    detection_radius : float
        R_d at T_int [µrad]: the given R_d in fixed_rd mode, the effective R_d(1) at fixed E_crit.
    waist : float
        Beam waist w [µrad].
    scan_speed, integration_time : float
        γ [µrad/s] and T_int [s].
    """

    e_crit: float
    detection_radius: float
    waist: float
    scan_speed: float
    integration_time: float

    def window_radius(self, n):
        """R_d(n) [µrad] of the n-th window after closest approach (Eq. 2); 0 where unreachable."""
        from . import analytic

        r = np.asarray(analytic.window_detection_radius(np.asarray(n), self.e_crit, self.waist,
                                                        self.scan_speed, self.integration_time),
                       dtype=float)
        return np.where(np.isfinite(r) & (r > 0), r, 0.0)

    @property
    def nlpm_reach(self) -> float:
        """Largest distance d* [µrad] from which a window can still collect E_crit.

        A window's energy is at most ``T_int exp(−2 d_min²/w²)``, so no window whose closest
        beam–target distance exceeds ``d* = w sqrt(ln(T_int/E_crit)/2)`` can detect.
        """
        ratio = self.integration_time / self.e_crit
        return self.waist * math.sqrt(max(math.log(ratio), 0.0) / 2.0)


def detection_thresholds(scenario) -> Thresholds:
    """E_crit and R_d at T_int for a scenario (fixed_rd or fixed_ecrit mode, Eq. 1–2): those of
    :func:`linkacq.analytic.scenario_e_crit` and :func:`linkacq.analytic.operating_radius`."""
    from . import analytic

    return Thresholds(e_crit=float(analytic.scenario_e_crit(scenario)),
                      detection_radius=float(analytic.operating_radius(scenario)),
                      waist=float(scenario.waist), scan_speed=float(scenario.scan_speed),
                      integration_time=float(scenario.integration_time))


def gaussian_intensity(d2, waist: float):
    """Far-field intensity ``exp(−2 d²/w²)`` (I₀ = 1) for squared distances ``d2`` [µrad²]."""
    return np.exp((-2.0 / (waist * waist)) * np.asarray(d2))


def hsm_first_contact(rx, ry, times, radius: float, valid=None):
    """Hard-sphere detection on a piecewise-linear relative path.

    Parameters
    ----------
    rx, ry : ndarray, shape (batch, n)
        Beam − target position [µrad] at the sample times.
    times : ndarray, shape (batch, n)
        Sample times [s], ascending along each row.
    radius : float
        Hard-sphere radius R_d [µrad].
    valid : ndarray of bool, shape (batch, n − 1), optional
        Which steps are part of the path (False for the jump between two separate time blocks).

    Returns
    -------
    hit : ndarray of bool, shape (batch,)
        Whether the path comes strictly within ``radius`` at any instant.
    t_first : ndarray, shape (batch,)
        First instant within ``radius`` [s] (NaN where not hit).

    Notes
    -----
    Between samples both beam and target move linearly, so the relative vector is linear in
    time and its minimum norm on a step is the segment–point distance: exact for the
    interpolated path.
    """
    rx = np.asarray(rx, float)
    ry = np.asarray(ry, float)
    x0, y0 = rx[:, :-1], ry[:, :-1]
    dx, dy = rx[:, 1:] - x0, ry[:, 1:] - y0
    dd = dx * dx + dy * dy
    b = x0 * dx + y0 * dy
    with np.errstate(invalid="ignore", divide="ignore"):
        u = np.where(dd > 0, np.clip(-b / dd, 0.0, 1.0), 0.0)
    mx, my = x0 + u * dx, y0 + u * dy
    r2 = radius * radius
    close = (mx * mx + my * my) < r2
    # isolated samples (last point of a row or of a block) are covered by their own distance
    last_close = (rx[:, -1] ** 2 + ry[:, -1] ** 2) < r2
    if valid is not None:
        close &= valid
        single = (rx[:, :-1] ** 2 + ry[:, :-1] ** 2) < r2
        close |= single & ~valid
    hit_seg = close.any(axis=1)
    hit = hit_seg | last_close
    t_first = np.full(rx.shape[0], np.nan)
    rows = np.flatnonzero(hit_seg)
    if rows.size:
        i = close[rows].argmax(axis=1)
        px, py = x0[rows, i], y0[rows, i]
        qx, qy = dx[rows, i], dy[rows, i]
        a2 = qx * qx + qy * qy
        bb = px * qx + py * qy
        c = px * px + py * py - r2
        disc = np.maximum(bb * bb - a2 * c, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            uu = np.where((c < 0) | (a2 <= 0), 0.0, (-bb - np.sqrt(disc)) / a2)
        uu = np.clip(uu, 0.0, 1.0)
        t0 = times[rows, i]
        t_first[rows] = t0 + uu * (times[rows, i + 1] - t0)
    only_last = np.flatnonzero(last_close & ~hit_seg)
    t_first[only_last] = times[only_last, -1]
    return hit, t_first


def simpson_weights(m: int) -> np.ndarray:
    """Composite Simpson weights (without the step factor h/3) for ``m`` intervals (even)."""
    if m < 2 or m % 2:
        raise ValueError(f"m = {m!r}: Simpson's rule needs an even number of intervals >= 2")
    w = np.ones(m + 1)
    w[1:-1:2] = 4.0
    w[2:-1:2] = 2.0
    return w


def window_energies(intensity, m: int, window: float):
    """Energy of consecutive windows from intensity samples (composite Simpson).

    Parameters
    ----------
    intensity : ndarray, shape (..., W·m + 1)
        Intensity at ``m`` equal steps per window; consecutive windows share their edge sample.
    m : int
        Intervals per window (even).
    window : float
        Window length T_int [s].

    Returns
    -------
    ndarray, shape (..., W)
        ``∫ I dt`` over each window [s].
    """
    intensity = np.asarray(intensity)
    n = intensity.shape[-1]
    n_win = (n - 1) // m
    if n_win * m + 1 != n:
        raise ValueError(f"{n} samples do not make whole windows of {m} steps")
    wts = simpson_weights(m)
    body = intensity[..., :-1].reshape(intensity.shape[:-1] + (n_win, m))
    e = body @ wts[:m] + intensity[..., m::m] * wts[m]
    return e * (window / (3.0 * m))


def lim_window_orders(n_side: int) -> np.ndarray:
    """Window order n for the 2J LIM windows j = −J … J−1 (edges at t_ca + j T_int).

    n = 1 for the two windows touching t_ca, n = 2 for the next pair, and so on.
    """
    j = np.arange(-n_side, n_side)
    return np.where(j >= 0, j + 1, -j)


def lim_detects(offset, window_means, radii):
    """LIM decision ``|x − mean radial jitter| < R_d(n)`` per window.

    Parameters
    ----------
    offset : ndarray, shape (..., K)
        Signed radial offset x of the target from each nominal track at closest approach
        [µrad], positive outward.
    window_means : ndarray, shape (..., K, 2J)
        Mean radial jitter over each window [µrad], beam outward positive.
    radii : ndarray, shape (2J,)
        R_d(n) of each window [µrad].
    """
    return np.abs(np.asarray(offset)[..., None] - window_means) < radii
