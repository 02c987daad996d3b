"""One jittered realisation of the scan, for the geometry view (display only, no GUI import).

The spiral is :class:`linkacq.scan.Spiral` (exact arc length), the jitter a Timmer–König series
of :mod:`linkacq.noise`, the windows those of :func:`linkacq.analytic.scenario_windows_per_side`
(at the operating R_d, so fixed-E_crit mode included): nothing is derived here.
"""

from __future__ import annotations

import math

import numpy as np

from linkacq import analytic, noise, runtime
from linkacq.scan import Spiral, beam_position
from linkacq.scenario import Scenario


def _jitter(sc: Scenario, n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    sp = sc.spectrum()
    if sp is None:
        return np.zeros(n)
    return np.asarray(noise.timmer_koenig(sp, n, dt, rng), float)[:n]


def realisation(sc: Scenario, seed: int = 0, max_points: int = 60_000) -> dict:
    """Spiral, jittered beam path, a target drawn from N(0, σ_uc²) and the windows near it."""
    rng = runtime.generator(int(seed), 0x6E0, mix=runtime.ENTROPY)  # SeedSequence([seed, 0x6E0])
    spiral = Spiral.from_scenario(sc)
    duration = spiral.t_end
    n = int(max_points)
    dt = duration / n
    t = np.arange(n) * dt
    theta = spiral.theta_at(t)
    x0, y0 = beam_position(theta, spiral.pitch)
    jr = _jitter(sc, n, dt, rng)
    jt = _jitter(sc, n, dt, rng) if sc.dof == 2 else np.zeros(n)
    x, y = beam_position(theta, spiral.pitch, jr, jt)
    target = rng.normal(0.0, sc.sigma_uc, 2)
    # closest nominal approach and the windows of that passage (aligned to t_ca, as in the LIM)
    i_ca = int(np.argmin((x0 - target[0]) ** 2 + (y0 - target[1]) ** 2))
    t_ca = t[i_ca]
    j = analytic.scenario_windows_per_side(sc)
    windows = []
    for k in range(-j, j):
        m = (t >= t_ca + k * sc.integration_time) & (t < t_ca + (k + 1) * sc.integration_time)
        if m.sum() < 2:  # a window shorter than the display step: take the nearest samples
            i0 = int(np.clip(np.searchsorted(t, t_ca + k * sc.integration_time), 0, n - 2))
            m = np.zeros(n, bool)
            m[i0:i0 + 2] = True
        windows.append((x[m], y[m]))
    ang = np.linspace(0, 2 * math.pi, 97)
    rd = analytic.operating_radius(sc)  # R_d at T_int (fixed-E_crit mode: not the input R_d)
    circle = (target[0] + rd * np.cos(ang), target[1] + rd * np.sin(ang))
    step = max(1, n // 20_000)  # the whole spiral is drawn decimated; windows at full resolution
    return {
        "x_nom": x0[::step], "y_nom": y0[::step], "x": x[::step], "y": y[::step],
        "target": (float(target[0]), float(target[1])), "circle": circle, "windows": windows,
        "r_max": sc.r_max,
        "note": (f"Scan {duration:.4g} s, display step {dt * step:.3g} s; target drawn from "
                 f"N(0, σ_uc²) with the MC seed; {2 * j} windows of the nearest passage shown."),
    }
