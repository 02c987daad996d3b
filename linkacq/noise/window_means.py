"""Window means of the jitter (the LIM detection model, seed Sec. 3): their exact covariance
and exact joint samples by a per-trial Cholesky.

* :func:`window_mean_covariance` — exact covariance of two window means (closed forms for
  Lorentzian and BLWGN, linear Filon integration for other finite-band shapes),
* :func:`sample_window_means` — exact joint samples of window means (batched Cholesky).

The engine's default LIM path draws the means without a per-trial Cholesky
(:mod:`linkacq.noise.lim`).  Units: time s, jitter µrad, PSD µrad²/Hz (one-sided).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import special

from ..spectra import BLWGN, Lorentzian, PowerLaw, Spectrum, TabulatedSpectrum
from .common import check_rng, exp_residual, positive, spectrum_components

__all__ = ["sample_window_means", "window_mean_covariance"]


def _wmc_lorentzian(sp: Lorentzian, w: float, lag: np.ndarray) -> np.ndarray:
    # D(τ) = σ²/a² E(aτ), E(x) = e^{−x} − 1 + x, a = 2π f_r
    var = float(sp.variance())
    a = 2.0 * math.pi * sp.f_rolloff
    aw = a * w
    near = var / aw**2 * (exp_residual(a * (lag + w)) - 2.0 * exp_residual(a * lag) + exp_residual(a * np.abs(lag - w)))
    # lag >= W: σ² e^{−a lag} (2 sinh(aW/2)/(aW))² = σ² e^{−a(lag − W)} ((1 − e^{−aW})/(aW))²
    # (no overflow of sinh for aW > 1420, e.g. f_r = 1e5 Hz with W = 1 s)
    far = var * np.exp(-a * np.maximum(lag - w, 0.0)) * (-math.expm1(-aw) / aw) ** 2
    return np.where(lag >= w, far, near)


def _wmc_blwgn(sp: BLWGN, w: float, lag: np.ndarray) -> np.ndarray:
    # C = σ² sin(bτ)/(bτ), D(τ) = σ²/b² Φ(bτ), Φ(x) = x Si(x) + cos x − 1 = πx/2 + Φ̃(x)
    var = float(sp.variance())
    b = 2.0 * math.pi * sp.f_cut

    def phi_t(x: np.ndarray) -> np.ndarray:
        si, _ = special.sici(x)
        return x * (si - 0.5 * np.pi) + np.cos(x) - 1.0

    second = phi_t(b * (lag + w)) - 2.0 * phi_t(b * lag) + phi_t(b * np.abs(lag - w))
    second += np.pi * b * np.maximum(w - lag, 0.0)
    return var / (b * w) ** 2 * second


def _filon(nodes: np.ndarray, vals: np.ndarray, lag: np.ndarray) -> np.ndarray:
    """``∫ g(f) cos(2π f τ) df`` for piecewise-linear g (exact for the interpolant)."""
    a, b = nodes[:-1, None], nodes[1:, None]
    h = b - a
    c = 0.5 * (a + b)
    mean = 0.5 * (vals[:-1] + vals[1:])[:, None]
    half_d = 0.5 * (vals[1:] - vals[:-1])[:, None]
    flat = lag.ravel()
    out = np.empty(flat.size)
    step = max(1, 2_000_000 // nodes.size)
    for s in range(0, flat.size, step):
        t = flat[None, s:s + step]
        x = np.pi * h * t
        small = x < 0.05
        xs = np.where(small, 1.0, x)
        x2 = x * x
        sinc = np.where(small, 1.0 - x2 * (1 / 6 - x2 / 120), np.sin(x) / xs)
        j1 = np.where(small, x * (1 / 3 - x2 * (1 / 30 - x2 / 840)), (sinc - np.cos(x)) / xs)
        wc = 2.0 * np.pi * c * t
        out[s:s + step] = np.sum(h * (mean * np.cos(wc) * sinc - half_d * np.sin(wc) * j1), axis=0)
    return out.reshape(lag.shape)


def _wmc_numeric(sp: Spectrum, w: float, lag: np.ndarray) -> np.ndarray:
    """``∫₀^f_max S₁(f) sinc²(f W) cos(2π f lag) df`` by linear Filon on a fine grid.

    Grid: geometric (ratio 1.001) from f_max·1e-6 and uniform (step 1e-3/W, at most 2e5 nodes)
    plus the spectrum's corners, so the linear interpolant of ``S₁ sinc²`` is within ~1e-6.
    """
    f_max = sp.f_max
    pts = [np.geomspace(f_max * 1e-6, f_max, int(math.log(1e6) / math.log(1.001)) + 1),
           np.linspace(0.0, f_max, int(min(2e5, max(64, f_max * w * 1e3))) + 1)]
    if isinstance(sp, PowerLaw):
        pts.append(np.array([sp.f_low]))
    if isinstance(sp, TabulatedSpectrum):
        pts.append(sp.f)
    nodes = np.unique(np.concatenate(pts + [np.array([0.0, f_max])]))
    nodes = nodes[nodes <= f_max]
    vals = np.asarray(sp.psd(nodes), dtype=float) * np.sinc(nodes * w) ** 2
    # a PSD with a jump at f_max: keep the value just below it
    vals[-1] = float(sp.psd(f_max * (1 - 1e-12))) * np.sinc(f_max * w) ** 2
    return _filon(nodes, vals, lag)


def window_mean_covariance(spectrum: Spectrum, window: float, lag: Any) -> np.ndarray:
    """Covariance of the jitter's means over two windows of length ``window`` [µrad²].

    ``Cov(x̄[s, s+W], x̄[s+lag, s+lag+W]) = ∫₀^∞ S₁(f) sinc²(f W) cos(2π f lag) df``
    ``= [D(lag+W) − 2 D(lag) + D(lag−W)] / W²`` with ``D(τ) = ∫₀^|τ|∫₀^u C(v) dv du``.

    Closed forms: Lorentzian (``D = σ²/a² (e^{−aτ} − 1 + aτ)``, a = 2π f_r; factored as
    ``σ² e^{−a lag} (2 sinh(aW/2)/(aW))²`` for lag >= W) and BLWGN
    (``D = σ²/b² (x Si x + cos x − 1)``, x = bτ, b = 2π f_cut; the linear part ``πx/2`` is
    differenced analytically so that lags up to 1e4·W and beyond lose no precision).  Other
    finite-band shapes: exact cosine (Filon) integration of a piecewise-linear ``S₁ sinc²`` on a
    fine grid (relative accuracy ~1e-6).  Sums: sum of the parts.

    Parameters
    ----------
    spectrum : Spectrum
        One-sided per-axis PSD [µrad²/Hz].
    window : float
        Window length W [s], ``> 0``.
    lag : float or array_like
        Offset(s) between the window starts [s] (sign irrelevant).

    Returns
    -------
    ndarray, shape of ``lag``
    """
    w = positive("window", window, "s")
    lag = np.abs(np.asarray(lag, dtype=float))
    out = np.zeros(lag.shape)
    for c in spectrum_components(spectrum):
        if float(c.variance()) == 0.0:
            continue
        if isinstance(c, Lorentzian):
            out = out + _wmc_lorentzian(c, w, lag)
        elif isinstance(c, BLWGN):
            out = out + _wmc_blwgn(c, w, lag)
        elif math.isfinite(c.f_max):
            out = out + _wmc_numeric(c, w, lag)
        else:
            raise ValueError(f"window_mean_covariance: no method for {type(c).__name__} with "
                             "f_max = inf (only Lorentzian has a closed form)")
    return out


def sample_window_means(spectrum: Spectrum, window: float, starts: Any,
                        rng: np.random.Generator) -> np.ndarray:
    """Exact joint Gaussian samples of window means of the jitter.

    For each row the ``n × n`` covariance ``window_mean_covariance(t_i − t_j)`` is factorised
    (batched Cholesky).  Repeated starts in a row get exactly identical means (the copies are
    taken out of the factorisation).  A row whose matrix is still numerically singular (starts
    closer than round-off resolves) is factorised by a symmetric eigen-decomposition with
    negative round-off eigenvalues set to zero; no jitter is ever added to the diagonal.

    Parameters
    ----------
    spectrum : Spectrum
        One-sided per-axis PSD [µrad²/Hz].
    window : float
        Window length [s], ``> 0``.
    starts : array_like, shape (batch, n) or (n,)
        Window start times [s] (any order).
    rng : numpy.random.Generator
        Source of randomness (the only one used).

    Returns
    -------
    ndarray, shape of ``starts``
        Window means [µrad].
    """
    rng = check_rng(rng)
    s = np.asarray(starts, dtype=float)
    one_d = s.ndim == 1
    if one_d:
        s = s[None, :]
    if s.ndim != 2:
        raise ValueError(f"starts must have shape (batch, n) or (n,), got {s.shape}")
    if s.size == 0:
        return np.zeros(s.shape)[0] if one_d else np.zeros(s.shape)
    # repeated starts: decouple the copies (unit variance, no correlation) so the matrix stays
    # non-singular, then give each copy the value of its first occurrence (exactly identical)
    order = np.argsort(s, axis=1, kind="stable")
    ss = np.take_along_axis(s, order, axis=1)
    dup_sorted = np.concatenate([np.zeros((s.shape[0], 1), bool), np.diff(ss, axis=1) == 0], axis=1)
    pos = np.arange(s.shape[1])
    first_sorted = np.maximum.accumulate(np.where(dup_sorted, 0, pos), axis=1)
    dup = np.empty_like(dup_sorted)
    np.put_along_axis(dup, order, dup_sorted, axis=1)
    first = np.empty_like(order)
    np.put_along_axis(first, order, np.take_along_axis(order, first_sorted, axis=1), axis=1)
    lags = s[:, :, None] - s[:, None, :]
    lag_u, inv = np.unique(np.abs(lags).ravel(), return_inverse=True)
    cov = window_mean_covariance(spectrum, window, lag_u)[inv].reshape(lags.shape)
    if dup.any():
        cut = dup[:, :, None] | dup[:, None, :]
        cov = np.where(cut, 0.0, cov)
        cov = cov + np.where(dup[:, :, None] & np.eye(s.shape[1], dtype=bool), 1.0, 0.0)
    z = rng.standard_normal(s.shape)
    fac = np.empty_like(cov)
    try:
        fac[:] = np.linalg.cholesky(cov)
    except np.linalg.LinAlgError:
        for r in range(cov.shape[0]):
            try:
                fac[r] = np.linalg.cholesky(cov[r])
            except np.linalg.LinAlgError:
                lam, vec = np.linalg.eigh(cov[r])
                fac[r] = vec * np.sqrt(np.maximum(lam, 0.0))
    out = np.einsum("bij,bj->bi", fac, z)
    out = np.take_along_axis(out, first, axis=1)
    return out[0] if one_d else out
