"""One jittered realisation of the scan, for the geometry view (display only, no GUI import).

Uses :mod:`linkacq.scan` (spiral) and :mod:`linkacq.noise` (Timmer–König series) when they are
available; the fallbacks below only exist so that the view draws while those modules land and
are not used for any probability.
"""

from __future__ import annotations

import math

import numpy as np

from linkacq.scenario import Scenario


def _spiral(sc: Scenario, t: np.ndarray):
    """Nominal beam position (x, y) and polar angle θ at times t: exact arc length, r = D_t θ/2π."""
    a = sc.track_pitch / (2.0 * math.pi)
    s = sc.scan_speed * t
    # arc length s(θ) = a/2 (θ√(1+θ²) + asinh θ); invert on a dense monotone table
    th_max = sc.r_max / a
    th = np.linspace(0.0, th_max * 1.001, 200_000)
    s_tab = 0.5 * a * (th * np.sqrt(1.0 + th * th) + np.arcsinh(th))
    theta = np.interp(s, s_tab, th)
    r = a * theta
    return r * np.cos(theta), r * np.sin(theta), theta


def _scan_duration(sc: Scenario) -> float:
    a = sc.track_pitch / (2.0 * math.pi)
    th = sc.r_max / a
    return 0.5 * a * (th * math.sqrt(1.0 + th * th) + math.asinh(th)) / sc.scan_speed


def _jitter(sc: Scenario, n: int, dt: float, rng: np.random.Generator) -> np.ndarray:
    sp = sc.spectrum()
    if sp is None:
        return np.zeros(n)
    try:
        from linkacq import noise

        return np.asarray(noise.timmer_koenig(sp, n, dt, rng), float)[:n]
    except ImportError:
        # display-only stand-in: Gaussian Fourier amplitudes with variance S₁(f) df / 2 per quadrature
        f = np.fft.rfftfreq(n, dt)
        df = 1.0 / (n * dt)
        amp = np.sqrt(np.asarray(sp.psd(np.maximum(f, df * 1e-3)), float) * df / 2.0)
        amp[0] = 0.0
        z = amp * (rng.standard_normal(f.size) + 1j * rng.standard_normal(f.size))
        return np.fft.irfft(z, n) * n


def realisation(sc: Scenario, seed: int = 0, max_points: int = 60_000) -> dict:
    """Spiral, jittered beam path, a target drawn from N(0, σ_uc²) and the windows near it."""
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 0x6E0]))
    duration = _scan_duration(sc)
    t_pass = 2.0 * sc.detection_radius / sc.scan_speed
    n = int(max_points)
    dt = duration / n
    t = np.arange(n) * dt
    x0, y0, theta = _spiral(sc, t)
    jr = _jitter(sc, n, dt, rng)
    jt = _jitter(sc, n, dt, rng) if sc.dof == 2 else np.zeros(n)
    cos, sin = np.cos(theta), np.sin(theta)
    x = x0 + jr * cos - jt * sin
    y = y0 + jr * sin + jt * cos
    target = rng.normal(0.0, sc.sigma_uc, 2)
    # closest nominal approach and the windows of that passage (aligned to t_ca, as in the LIM)
    i_ca = int(np.argmin((x0 - target[0]) ** 2 + (y0 - target[1]) ** 2))
    t_ca = t[i_ca]
    j = max(1, int(round(t_pass / (2.0 * sc.integration_time))))
    windows = []
    for k in range(-j, j):
        m = (t >= t_ca + k * sc.integration_time) & (t < t_ca + (k + 1) * sc.integration_time)
        if m.sum() < 2:  # a window shorter than the display step: take the nearest samples
            i0 = int(np.clip(np.searchsorted(t, t_ca + k * sc.integration_time), 0, n - 2))
            m = np.zeros(n, bool)
            m[i0:i0 + 2] = True
        windows.append((x[m], y[m]))
    ang = np.linspace(0, 2 * math.pi, 97)
    circle = (target[0] + sc.detection_radius * np.cos(ang),
              target[1] + sc.detection_radius * np.sin(ang))
    step = max(1, n // 20_000)  # the whole spiral is drawn decimated; windows at full resolution
    return {
        "x_nom": x0[::step], "y_nom": y0[::step], "x": x[::step], "y": y[::step],
        "target": (float(target[0]), float(target[1])), "circle": circle, "windows": windows,
        "r_max": sc.r_max,
        "note": (f"Scan {duration:.4g} s, display step {dt * step:.3g} s; target drawn from "
                 f"N(0, σ_uc²) with the MC seed; {2 * j} windows of the nearest passage shown."),
    }
