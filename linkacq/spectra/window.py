"""Spectrum of the window-filtered jitter (the LIM's window means as one stationary process).

The mean of the jitter over ``[t, t + T]`` is the value at ``t`` of the moving average
``m(t) = (1/T) ∫_t^{t+T} x(u) du``: a linear time-invariant filter of ``x`` with transfer
function ``H(f) = e^{iπfT} sinc(fT)``.  So ``m`` is stationary Gaussian with one-sided PSD
``S_m(f) = S₁(f) sinc²(fT)`` and autocovariance ``C_m(τ) = Cov(x̄[s, s+T], x̄[s+τ, s+τ+T])``
(:func:`linkacq.noise.window_mean_covariance`).  The means of all windows of a trial are joint
samples of ``m`` at the window start times, which :class:`linkacq.noise.JitterSampler` draws
for band-limited spectra (``m`` is band-limited to the same ``f_max`` as ``x``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .base import Spectrum, _check_scalar, _check_tau, _out
from .shapes import BLWGN, Lorentzian, SumSpectrum

#: Step of the sinc² grid in u = f T up to u = 1, and growth ratio of its steps beyond.  Linear
#: interpolation of g(u) = sinc²(u) on it is within ``|δu|²/8 · max|g''|`` <= 8.3e-7 (``|g''| <= 2π²/3``
#: for u <= 1, ``<= 3.3/u²`` beyond): an absolute error of the PSD <= 1e-6 · S₁(f).
_SINC_STEP = 1e-3
_SINC_RATIO = 1.0 + 1e-3


def _sinc_grid(u_max: float) -> np.ndarray:
    """Nodes in u = f T on [0, u_max]: uniform up to 1, geometric beyond."""
    lin = np.linspace(0.0, min(u_max, 1.0), int(math.ceil(min(u_max, 1.0) / _SINC_STEP)) + 1)
    if u_max <= 1.0:
        return lin
    n = int(math.ceil(math.log(u_max) / math.log(_SINC_RATIO)))
    return np.concatenate([lin, np.geomspace(1.0, u_max, n + 1)[1:]])


class WindowMeanSpectrum(Spectrum):
    """PSD ``S₁(f) sinc²(f T)`` of the jitter averaged over windows of length T [µrad²/Hz].

    Parameters
    ----------
    base : Spectrum
        One-sided per-axis PSD of the jitter [µrad²/Hz]; not a sum (use
        :func:`window_mean_spectrum`, which maps sums part by part).
    window : float
        Window (integration) length T [s], ``> 0``.

    Notes
    -----
    Autocovariance: closed forms for BLWGN and Lorentzian bases
    (:func:`linkacq.noise.window_mean_covariance`); otherwise the generic numerical path of
    :class:`~linkacq.spectra.Spectrum` (exact cosine integral of linear pieces) on the base's
    pieces refined by a grid on which ``sinc²(fT)`` is linear within 1e-6, so that
    ``|C_num(τ) − C_m(τ)| <= ~2e-6 · σ_x²`` at every τ (σ_x² the base's variance).
    """

    shape = "window_mean"

    def __new__(cls, base: Any = None, window: Any = None):
        # closed-form bases get the subclass that overrides autocovariance; the others keep
        # the base class's generic numerical path (and whatever makes it fast)
        if cls is WindowMeanSpectrum and isinstance(base, (BLWGN, Lorentzian)):
            cls = _ClosedFormWindowMean
        return super().__new__(cls)

    def __init__(self, base: Spectrum, window: float) -> None:
        if not isinstance(base, Spectrum) or isinstance(base, SumSpectrum):
            raise ValueError(f"base must be a linkacq.spectra.Spectrum other than a sum, got {base!r} "
                             "(use window_mean_spectrum for sums)")
        self.base = base
        self.window = _check_scalar("window", window, "s", lower=0.0)
        self._pieces_cache = None

    # -- Spectrum interface ------------------------------------------------------------------
    def psd(self, f: Any) -> np.ndarray:
        f = np.asarray(f, dtype=float)
        return _out(np.asarray(self.base.psd(f), dtype=float) * np.sinc(f * self.window) ** 2)

    @property
    def f_max(self) -> float:
        return self.base.f_max

    def _closed_form(self) -> bool:
        return isinstance(self.base, (BLWGN, Lorentzian))

    def variance(self, f_max: Any = np.inf) -> Any:
        f = np.asarray(f_max, dtype=float)
        if np.all(f == np.inf):
            return _out(np.full(f.shape, float(self.autocovariance(0.0))))
        if self._closed_form() and not math.isfinite(self.base.f_max):
            raise ValueError("WindowMeanSpectrum.variance(f_max) below infinity is only defined "
                             "for band-limited bases")
        a, b, sa, sb = self._pieces()
        # cumulative trapezoid over the pieces, linear inside the piece that holds f
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (sa + sb) * (b - a))])
        ff = np.clip(f, 0.0, b[-1])
        k = np.clip(np.searchsorted(a, ff, side="right") - 1, 0, a.size - 1)
        x = np.clip(ff - a[k], 0.0, b[k] - a[k])
        slope = (sb[k] - sa[k]) / (b[k] - a[k])
        part = x * (sa[k] + 0.5 * slope * x)
        return _out(np.where(ff >= b[-1], cum[-1], cum[k] + part))

    def autocovariance_cost(self) -> float:
        return 8.0 if self._closed_form() else float(len(self._pieces()[0]))

    def _pieces(self):
        if self._pieces_cache is not None:
            return self._pieces_cache
        a, b, sa, sb = self.base._pieces()
        t = self.window
        grid = _sinc_grid(float(b[-1]) * t) / t
        nodes = np.unique(np.concatenate([a, b, grid[grid <= b[-1]]]))
        lo, hi = nodes[:-1], nodes[1:]
        mid = 0.5 * (lo + hi)
        k = np.searchsorted(a, mid, side="right") - 1
        ok = (k >= 0) & (mid < b[np.maximum(k, 0)])       # sub-piece inside a base piece
        lo, hi, k = lo[ok], hi[ok], k[ok]
        slope = (sb[k] - sa[k]) / (b[k] - a[k])
        s_lo = sa[k] + slope * (lo - a[k])
        s_hi = sa[k] + slope * (hi - a[k])
        out = (lo, hi, s_lo * np.sinc(lo * t) ** 2, s_hi * np.sinc(hi * t) ** 2)
        self._pieces_cache = out
        return out

    def _params(self) -> dict[str, Any]:
        return {"base": self.base.to_dict(), "window": self.window}

    @classmethod
    def _from_params(cls, kwargs: dict[str, Any]) -> Spectrum:
        try:
            return cls(Spectrum.from_dict(kwargs["base"]), kwargs["window"])
        except (KeyError, TypeError) as exc:
            raise ValueError(f"bad parameters for shape 'window_mean': {exc}") from None

    def _scaled(self, amplitude_factor: float) -> Spectrum:
        return WindowMeanSpectrum(self.base._scaled(amplitude_factor), self.window)


class _ClosedFormWindowMean(WindowMeanSpectrum):
    """:class:`WindowMeanSpectrum` of a BLWGN or Lorentzian: closed-form autocovariance."""

    def autocovariance(self, tau: Any) -> Any:
        from ..noise import window_mean_covariance

        return _out(window_mean_covariance(self.base, self.window, _check_tau(tau)))


Spectrum._registry[WindowMeanSpectrum.shape] = WindowMeanSpectrum   # (the subclass re-registered it)


def window_mean_spectrum(base: Spectrum, window: float) -> Spectrum:
    """Spectrum of the window means of ``base`` (a sum maps part by part: the parts stay
    independent, so a Lorentzian part remains recognisable to the samplers)."""
    if isinstance(base, SumSpectrum):
        return SumSpectrum([window_mean_spectrum(p, window) for p in base.parts])
    return WindowMeanSpectrum(base, window)
