"""The linear integration model (LIM): window means of the jitter at each passage.

For every track of a trial, the 2J windows of the passage are aligned on the nominal closest
approach (`linkacq.mc.passages.closest_approach`); their jitter means come jointly for all
windows of all tracks from :func:`linkacq.noise.lim.window_means` (samples of the
window-filtered process at the window starts; an exact (x, ∫x) chain for Lorentzian parts; no
per-trial Cholesky except for BLWGN with few windows), and a window detects when the offset
minus its mean lies within its R_d(n) (:func:`linkacq.detection.lim_detects`).  Engine option
``lim_path="cholesky"``: the per-trial Cholesky of :func:`linkacq.noise.sample_window_means`.
"""

from __future__ import annotations

import math

import numpy as np

from .. import detection
from .passages import closest_approach, valid_first
from .plan import LIM_COV_BYTES, Plan

__all__ = ["LIM_COV_BYTES", "simulate"]


def simulate(plan: Plan, p0, vel, theta, rng):
    """LIM detection flags and times of B trials with passage angles ``theta`` (B, K)."""
    b = p0.shape[0]
    th_ca, t_ca, x = closest_approach(plan, theta, p0, vel)
    t_int = plan.thresholds.integration_time
    j_side = plan.lim_side
    valid = (theta > -math.pi) & (np.abs(x) <= plan.disk) & (th_ca <= plan.spiral.theta_end)
    valid, t_ca, x = valid_first(valid, t_ca, x)
    n_valid = valid.sum(axis=1)
    kb = max(int(n_valid.max()), 1)
    valid, t_ca, x = valid[:, :kb], t_ca[:, :kb], x[:, :kb]
    # invalid slots repeat the last valid passage (identical means, masked below)
    last = np.take_along_axis(t_ca, np.maximum(n_valid - 1, 0)[:, None], axis=1)
    t_ca = np.where(valid, t_ca, last)
    offs = np.arange(-j_side, j_side) * t_int
    starts = t_ca[:, :, None] + offs
    win_ok = valid[:, :, None] & (starts >= 0.0) & (starts + t_int <= plan.t_end)
    flat = np.maximum(starts.reshape(b, -1), 0.0)
    if plan.spectrum is None:
        means = np.zeros_like(flat)
    elif plan.options.lim_path != "cholesky":
        from ..noise.lim import window_means

        means = window_means(plan.spectrum, t_int, flat, rng, plan.options.lim_path)
    else:
        from .. import noise

        # one n×n covariance (and its factor) per trial: bound the working set, since a
        # short T_int gives hundreds of windows per trial (M2: 90 per passage)
        n = flat.shape[1]
        rows = max(1, int(plan.options.lim_cov_bytes // (3 * 8 * n * n)))
        means = np.concatenate([noise.sample_window_means(plan.spectrum, t_int, flat[i:i + rows], rng)
                                for i in range(0, b, rows)]) if b else flat
    det = detection.lim_detects(x, means.reshape(starts.shape), plan.lim_radii) & win_ok
    hit = det.reshape(b, -1).any(axis=1)
    t_first = np.where(det, starts + t_int, np.inf).reshape(b, -1).min(axis=1)
    return hit, np.where(hit, t_first, np.nan)
