"""Autocovariance of a band-limited spectrum at the lags ``kΔ`` of a uniform lattice, by one FFT,
with a computed bound on its error (see :mod:`linkacq.spectra`).

The jitter sampler (:class:`linkacq.noise.JitterSampler`) needs ``C(kΔ)`` for ``k = 0 … L`` with
``L`` up to ~10⁵–10⁶ lags (its circulant embedding spans several trial spans).  The numerical
:meth:`~linkacq.spectra.Spectrum.autocovariance` (Filon over ~10³–10⁵ linear pieces) costs
pieces × lags: seconds per process for a power law, minutes for a long table.

Method
------
Let ``S̃`` be the piecewise-linear interpolant of ``S₁`` through its values at the uniform
frequencies ``f_j = j δf`` inside the support ``[f_a, f_b]`` (``f_b = f_max``) and at the two
ends (one-sided limits: a jump at ``f_a`` or ``f_max`` is represented exactly).  Written as hat
functions ``Λ_j`` of half width ``δf`` plus four edge pieces, its cosine transform is exact::

    C̃(τ) = δf sinc²(δf τ) Σ_{j_a<j<j_b} S_j cos(2π f_j τ) + Σ_edge ∫ L_e(f) cos(2π f τ) df,

(the Fourier transform of ``Λ_j`` is ``δf sinc²(δf τ) e^{2πi f_j τ}``).  With ``δf = 1/(N Δ)``
the sum at ``τ = kΔ`` is ``Re X_{k mod N}`` of one real FFT of length ``N`` and the edge pieces
are four Filon terms per lag (the sum is a DCT-I of ``N/2 + 1`` points) (:func:`linkacq.spectra.base._filon_cosine`): cost
``O(N log N + L)`` instead of ``O(pieces · L)``.  ``S̃ >= 0`` vanishes outside ``[f_a, f_max]``,
so ``C̃`` is itself the autocovariance of a band-limited process (the sampler's reconstruction
and embedding arguments apply unchanged).

Error bound
-----------
``|C̃(τ) − C(τ)| <= ∫ |S̃ − S₁| df =: E`` for every τ.  Where the spectrum declares its
*smooth pieces* (``_smooth_breaks()``: between consecutive breaks ``S₁`` is convex or concave —
true of power laws, the log–log and linear segments of tables, flat plateaus), ``E`` is bounded
exactly: on the union of the grid nodes and breaks, let ``P`` be the polyline through ``S₁``;
on each sub-interval ``S₁ − P`` has one sign, so ``∫|S₁ − P| = |trapezoid − ∫S₁|`` with ``∫S₁``
from the closed-form :meth:`~linkacq.spectra.Spectrum.variance`; and ``P − S̃`` is linear there,
``∫|P − S̃| <= h (|g_l| + |g_r|)/2``.  The sum, plus a round-off allowance, is
:attr:`LatticeAutocovariance.error`.  The grid ``δf`` is refined until ``E <= tol · σ²``.  For
other spectra (no declared pieces) ``E`` is *estimated* (deviation at three points per cell
times the cell width) and :attr:`LatticeAutocovariance.error_is_bound` is False.

Where the target needs an FFT longer than :data:`FFT_MAX` (frequency ranges wider than ~10⁵
of the smallest feature) the spectrum's own numerical autocovariance is used (``method =
"filon"``, error ``LINEAR_RTOL · σ²``, cost pieces × lags; the cost model counts it).
"""

from __future__ import annotations

import math
from typing import Any, List

import numpy as np
from scipy import fft as sfft

from .base import LINEAR_RTOL, Spectrum, _filon_cosine

#: Target bound of the FFT autocovariance, relative to the spectrum's variance (x L² ≈ 3.5
#: in the sampler's covariance_error: ~4e-5 σ² of the issue's 1e-3).
ACF_TOL = 1e-5
#: Largest bound accepted where the target needs an FFT longer than :data:`FFT_TARGET_MAX`.
ACF_TOL_MAX = 1e-4
#: FFT lengths N: smallest used, longest for the target tolerance, longest at all (a DCT-I of
#: N/2 + 1 points: 16 MB kept, ~50 ms at 2^22).
FFT_MIN = 4096
FFT_TARGET_MAX = 1 << 22
FFT_MAX = 1 << 22

__all__ = ["LatticeAutocovariance", "SumLatticeAutocovariance", "numeric_autocovariance",
           "ACF_TOL", "FFT_MAX"]


def numeric_autocovariance(spectrum: Spectrum) -> bool:
    """Whether ``spectrum`` has no closed-form autocovariance (the base class's Filon sum, or a
    class that says so with ``lattice_fft = True``)."""
    flag = getattr(type(spectrum), "lattice_fft", None)
    if flag is not None:
        return bool(flag)
    return type(spectrum).autocovariance is Spectrum.autocovariance


def _fast_len(n: float) -> int:
    """Smallest FFT-friendly *even* length >= n (the DCT-I of N/2 + 1 points has period N)."""
    n = int(min(max(math.ceil(n), FFT_MIN), 1 << 40))
    m = sfft.next_fast_len(n, real=True)
    while m % 2:
        m = sfft.next_fast_len(m + 1, real=True)
    return m


class LatticeAutocovariance:
    """``C(kΔ)`` of one band-limited spectrum at integer lags ``k`` (callable), with its error.

    Parameters
    ----------
    spectrum : Spectrum
        One-sided PSD [µrad²/Hz] with a finite ``f_max`` [Hz].
    step : float
        Lattice step Δ [s], ``> 0``.
    tol : float, optional
        Target bound of the error relative to the variance; default :data:`ACF_TOL`.

    Attributes
    ----------
    method : str
        ``"closed"`` (the spectrum's closed form), ``"fft"`` (this module's method) or
        ``"filon"`` (the spectrum's numerical autocovariance, where an FFT would be too long).
    error : float
        Bound (or estimate, see ``error_is_bound``) of ``|C̃(kΔ) − C(kΔ)|`` [µrad²], all k.
    error_is_bound : bool
        True where ``error`` is a proven bound.
    fft_length : int
        ``N`` of the FFT (0 unless ``method == "fft"``).
    """

    def __init__(self, spectrum: Spectrum, step: float, *, tol: float = ACF_TOL) -> None:
        if not (math.isfinite(step) and step > 0):
            raise ValueError(f"step = {step!r} s is out of range: must be > 0 s and finite")
        f_max = float(spectrum.f_max)
        if not math.isfinite(f_max):
            raise ValueError(f"{type(spectrum).__name__} has f_max = inf: the lattice "
                             "autocovariance needs a band-limited spectrum")
        self.spectrum = spectrum
        self.step = float(step)
        self.fft_length = 0
        self.error = 0.0
        self.error_is_bound = True
        self.variance = float(spectrum.variance())
        if not numeric_autocovariance(spectrum) or self.variance == 0.0:
            self.method = "closed"
            return
        breaks = getattr(spectrum, "_smooth_breaks", None)
        self._breaks = None if breaks is None else np.asarray(breaks(), float)
        self.error_is_bound = self._breaks is not None
        self._f_a = float(self._breaks[0]) if self._breaks is not None else 0.0
        self._f_b = f_max
        target = tol * self.variance
        width = self._f_b - self._f_a              # a narrow band: at least 64 grid cells in it
        n = _fast_len(max(FFT_MIN, min(64.0 / (width * self.step), 2.0 * FFT_MAX)))
        best = None
        # the bound needs only the PSD and variance on the grid: sizes are tried without their
        # DCT, which is done once for the size kept
        for _ in range(6):
            if n > FFT_MAX:
                break
            err = self._grid(n)
            if best is None or err < best[1]:
                best = (n, err)
            if err <= target or n >= FFT_MAX:
                break
            if n * math.sqrt(err / (ACF_TOL_MAX * self.variance)) > 4 * FFT_MAX:
                break                             # hopeless (too wide a band): no long FFTs
            # the bound falls ~ δf² (smooth pieces and kinks): aim 30 % below the target
            nxt = _fast_len(n * max(math.sqrt(err / (0.7 * target)), 1.5))
            if nxt > FFT_TARGET_MAX:
                # accept a looser bound (<= ACF_TOL_MAX) rather than a longer FFT
                if err <= ACF_TOL_MAX * self.variance:
                    break
                nxt = min(nxt, FFT_MAX)
            n = nxt
        if best is None or best[1] > ACF_TOL_MAX * self.variance:
            self.method = "filon"
            self.error = LINEAR_RTOL * self.variance
            self.error_is_bound = True
            self.fft_length = 0
            self._spec = None
            return
        if best[0] != self.fft_length:
            self._grid(best[0])
        self._transform()
        self.method = "fft"

    # -- construction -------------------------------------------------------------------------
    def _grid(self, n: int) -> float:
        """Grid of FFT length ``n`` (nodes, edge pieces), returns its error bound [µrad²]."""
        sp, step = self.spectrum, self.step
        df = 1.0 / (n * step)
        f_a, f_b = self._f_a, self._f_b
        ja = int(math.ceil(f_a / df))
        jb = int(math.floor(f_b / df))
        if jb - ja < 2:
            return math.inf
        j = np.arange(ja, jb + 1)
        fj = j * df
        sj = np.asarray(sp.psd(fj), float)
        s_a = float(sp.psd(np.nextafter(f_a, math.inf) if f_a > 0 else 0.0))
        s_b = float(sp.psd(np.nextafter(f_b, -math.inf)))
        if n % 2 or jb >= n // 2:
            return math.inf                       # q = 1/(f_max Δ) <= 2: no room (never for q > 2)
        self._nodes = (ja, jb, sj)
        self.fft_length = n
        self._df = df
        self._edges = (np.array([f_a, fj[0], fj[-1] - df, fj[-1]]),
                       np.array([fj[0], fj[0] + df, fj[-1], f_b]),
                       np.array([s_a, sj[0], 0.0, sj[-1]]),
                       np.array([sj[0], 0.0, sj[-1], s_b]))
        node_f = np.concatenate([[f_a], fj, [f_b]])
        node_s = np.concatenate([[s_a], sj, [s_b]])
        self.error = self._bound(node_f, node_s) if self._breaks is not None else \
            self._estimate(node_f, node_s)
        # round-off of the FFT sum and of the bound's own differences of variances
        self.error += 64.0 * np.finfo(float).eps * self.variance * math.log2(n) \
            + 4.0 * np.finfo(float).eps * self.variance * node_f.size
        return self.error

    def _transform(self) -> None:
        # Σ_j x_j cos(2π jk/N), k = 0 … N/2, is half the DCT-I of x_0 … x_{N/2} (x_0 = 0 here)
        ja, jb, sj = self._nodes
        x = np.zeros(self.fft_length // 2 + 1)
        x[ja + 1:jb] = sj[1:-1]
        self._spec = 0.5 * sfft.dct(x, type=1)
        del self._nodes

    def _bound(self, node_f: np.ndarray, node_s: np.ndarray) -> float:
        """``∫|S̃ − S₁|`` bounded on the smooth pieces (module docstring)."""
        sp = self.spectrum
        br = self._breaks[(self._breaks > node_f[0]) & (self._breaks < node_f[-1])]
        g = np.union1d(node_f, br)
        is_break = np.isin(g, br)
        left = np.asarray(sp.psd(g), float)       # S(g⁻) and S(g⁺): equal off the breaks
        right = left.copy()
        if br.size:
            left[is_break] = sp.psd(np.nextafter(g[is_break], -math.inf))
            right[is_break] = sp.psd(np.nextafter(g[is_break], math.inf))
        # the ends: the interpolant's own one-sided values
        right[0], left[-1] = node_s[0], node_s[-1]
        lin = np.interp(g, node_f, node_s)
        # np.interp at the (unique) end nodes gives the end values; interior nodes are exact
        h = np.diff(g)
        sl, sr = right[:-1], left[1:]
        cum = np.asarray(sp.variance(g), float)
        chord = np.abs(0.5 * h * (sl + sr) - np.diff(cum))
        poly = 0.5 * h * (np.abs(sl - lin[:-1]) + np.abs(sr - lin[1:]))
        return float(np.sum(chord) + np.sum(poly))

    def _estimate(self, node_f: np.ndarray, node_s: np.ndarray) -> float:
        """``∫|S̃ − S₁|`` estimated: largest deviation at ¼, ½, ¾ of each cell times its width."""
        sp = self.spectrum
        a, b = node_f[:-1], node_f[1:]
        h = b - a
        dev = np.zeros(h.size)
        for u in (0.25, 0.5, 0.75):
            f = a + u * h
            lin = (1.0 - u) * node_s[:-1] + u * node_s[1:]
            dev = np.maximum(dev, np.abs(np.asarray(sp.psd(f), float) - lin))
        return float(np.sum(h * dev))

    # -- values -------------------------------------------------------------------------------
    def __call__(self, k: Any) -> np.ndarray:
        """``C̃(kΔ)`` [µrad²] at integer lags ``k`` (any shape, sign irrelevant)."""
        k = np.abs(np.asarray(k, dtype=np.int64))
        if self.method != "fft":
            return np.asarray(self.spectrum.autocovariance(k * self.step), float).reshape(k.shape)
        n = self.fft_length
        r = k % n
        r = np.minimum(r, n - r)
        out = self._df * np.sinc(k / n) ** 2 * self._spec[r]
        out += _filon_cosine(*self._edges, (k * self.step).astype(float).ravel()).reshape(k.shape)
        return out

    def cost_per_lag(self) -> float:
        """Element operations per lag (for :mod:`linkacq.cost`)."""
        if self.method == "fft":
            return 10.0  # sinc², four Filon edge terms: measured ~290 ns per lag
        if self.method == "filon":
            return float(self.spectrum.autocovariance_cost())
        return 1.0

    def setup_cost(self) -> float:
        """Element operations of the construction (grid, bound and DCT, a few refinements):
        measured 5–80 ms for N = 7e4 … 8e5 (M1 / M2 power laws and tables), ~3 units per N,
        plus the bound's evaluations at every smooth-piece break (table row)."""
        breaks = 0 if getattr(self, "_breaks", None) is None else self._breaks.size
        return 4.0 * self.fft_length + 40.0 * breaks


class SumLatticeAutocovariance:
    """``C(kΔ)`` of a sum of independent band-limited components: the sum of their
    :class:`LatticeAutocovariance` (errors add)."""

    def __init__(self, parts: List[Spectrum], step: float, *, tol: float = ACF_TOL) -> None:
        self.parts = [LatticeAutocovariance(p, step, tol=tol) for p in parts]
        self.step = float(step)

    @property
    def error(self) -> float:
        """Bound of the error [µrad²] (sum of the parts')."""
        return float(sum(p.error for p in self.parts))

    @property
    def error_is_bound(self) -> bool:
        return all(p.error_is_bound for p in self.parts)

    @property
    def methods(self) -> List[str]:
        return [p.method for p in self.parts]

    def __call__(self, k: Any) -> np.ndarray:
        return sum(p(k) for p in self.parts)

    def cost_per_lag(self) -> float:
        return float(sum(p.cost_per_lag() for p in self.parts))

    def setup_cost(self) -> float:
        return float(sum(p.setup_cost() for p in self.parts))


# --------------------------------------------------------------------------------------------
# a jump at the low end of the support: split off a slow part (JitterSampler, coarse lattice)
# --------------------------------------------------------------------------------------------
#: The slow part of :func:`split_low_jump` spans ``[f_a, SPLIT_TOP · f_a]``; its weight is 1 up
#: to ``SPLIT_KNEE · f_a`` and falls as a raised cosine to 0 at the top; its nodes are a
#: geometric grid of ratio ``1 + 1/SPLIT_CELLS`` (plus the spectrum's own breaks).
SPLIT_KNEE = 2.0
SPLIT_TOP = 8.0
SPLIT_CELLS = 32
#: ... and reaches at least ``f_max / SPLIT_TOP_OF_BAND``.
SPLIT_TOP_OF_BAND = 64.0


class PiecewiseLinearSpectrum(Spectrum):
    """PSD linear in ``f`` between the points ``(f_i, s_i)``, zero outside ``[f_0, f_n]``
    (one-sided, µrad²/Hz); its autocovariance is the exact Filon sum over the pieces.

    Built by :func:`split_low_jump` (the slow part of a spectrum); not a scenario shape.
    """

    shape = ""
    lattice_fft = True  # many pieces: spectra.lattice's FFT path (bound: linear between nodes)

    def __init__(self, f: np.ndarray, s: np.ndarray) -> None:
        self._f = np.asarray(f, float)
        self._s = np.asarray(s, float)
        self._cum = np.concatenate([[0.0], np.cumsum(0.5 * np.diff(self._f)
                                                     * (self._s[1:] + self._s[:-1]))])

    @property
    def f_max(self) -> float:
        return float(self._f[-1])

    def psd(self, f: Any) -> Any:
        x = np.abs(np.asarray(f, float))
        inside = (x >= self._f[0]) & (x <= self._f[-1])
        return np.where(inside, np.interp(x, self._f, self._s), 0.0)

    def variance(self, f_max: Any = np.inf) -> Any:
        x = np.clip(np.asarray(f_max, float), self._f[0], self._f[-1])
        i = np.clip(np.searchsorted(self._f, x, side="right") - 1, 0, self._f.size - 2)
        d = x - self._f[i]
        slope = (self._s[i + 1] - self._s[i]) / (self._f[i + 1] - self._f[i])
        out = self._cum[i] + self._s[i] * d + 0.5 * slope * d * d
        return out[()] if np.ndim(out) == 0 else out

    def autocovariance(self, tau: Any) -> Any:
        t = np.abs(np.asarray(tau, float))
        out = _filon_cosine(*self._pieces(), t)
        return out[()] if np.ndim(out) == 0 else out

    def autocovariance_cost(self) -> float:
        return float(self._f.size - 1)

    def _pieces(self):
        return self._f[:-1], self._f[1:], self._s[:-1], self._s[1:]

    def _smooth_breaks(self) -> np.ndarray:
        return self._f

    def _params(self):
        return {"f": self._f.tolist(), "psd": self._s.tolist()}


class RemainderSpectrum(Spectrum):
    """``S₁ − S_slow`` (>= 0 by construction, see :func:`split_low_jump`): the fast part.

    Between the breaks of ``S₁`` and the nodes of ``S_slow`` it is ``S₁`` minus a linear
    function, so convex or concave where ``S₁`` is: the lattice bound applies unchanged.
    """

    shape = ""
    lattice_fft = True  # numerical: spectra.lattice's FFT path (its autocovariance is a check)

    def __init__(self, full: Spectrum, slow: PiecewiseLinearSpectrum) -> None:
        self.full, self.slow = full, slow

    @property
    def f_max(self) -> float:
        return float(self.full.f_max)

    def psd(self, f: Any) -> Any:
        return np.maximum(np.asarray(self.full.psd(f), float) - self.slow.psd(f), 0.0)

    def variance(self, f_max: Any = np.inf) -> Any:
        return np.asarray(self.full.variance(f_max), float) - self.slow.variance(f_max)

    def autocovariance(self, tau: Any) -> Any:
        return np.asarray(self.full.autocovariance(tau), float) - self.slow.autocovariance(tau)

    def autocovariance_cost(self) -> float:
        return self.full.autocovariance_cost() + self.slow.autocovariance_cost()

    def _smooth_breaks(self) -> np.ndarray:
        return np.union1d(self.full._smooth_breaks(), self.slow._f)

    def _pieces(self):
        """The full spectrum's linear pieces refined at the slow part's nodes, minus it
        (clipped at 0: within the full pieces' own 1e-6 relative accuracy)."""
        cached = self.__dict__.get("_pieces_cache")
        if cached is not None:
            return cached
        a, b, sa, sb = self.full._pieces()
        cut = self.slow._f
        nodes = np.union1d(np.union1d(a, b), cut[(cut > a[0]) & (cut < b[-1])])
        lo, hi = nodes[:-1], nodes[1:]
        k = np.searchsorted(a, 0.5 * (lo + hi), side="right") - 1
        ok = (k >= 0) & (0.5 * (lo + hi) < b[np.maximum(k, 0)])
        lo, hi, k = lo[ok], hi[ok], k[ok]
        slope = (sb[k] - sa[k]) / (b[k] - a[k])
        mid = 0.5 * (lo + hi)
        # the slow part on this sub-piece: linear (its nodes are among the cuts), one-sided ends
        s_lo = np.interp(lo, self.slow._f, self.slow._s) * (lo >= cut[0]) * (lo < cut[-1])
        s_hi = np.interp(hi, self.slow._f, self.slow._s) * (hi > cut[0]) * (hi <= cut[-1])
        s_lo = np.where((mid > cut[0]) & (mid < cut[-1]), s_lo, 0.0)
        s_hi = np.where((mid > cut[0]) & (mid < cut[-1]), s_hi, 0.0)
        out = (lo, hi, np.maximum(sa[k] + slope * (lo - a[k]) - s_lo, 0.0),
               np.maximum(sa[k] + slope * (hi - a[k]) - s_hi, 0.0))
        self.__dict__["_pieces_cache"] = out
        return out

    def _params(self):
        return {"full": self.full.to_dict(), "slow": self.slow.to_dict()}


def split_window_mean(spectrum: Spectrum):
    """:func:`split_low_jump` for the LIM's window-mean spectrum ``S₁ sinc²(fT)``
    (:class:`~linkacq.spectra.window.WindowMeanSpectrum`): the base is split and each part
    filtered, ``(S_slow sinc², S_fast sinc²)``, or ``None``."""
    from .window import WindowMeanSpectrum

    if not isinstance(spectrum, WindowMeanSpectrum):
        return None
    parts = split_low_jump(spectrum.base)
    if parts is None:
        return None
    return (WindowMeanSpectrum(parts[0], spectrum.window),
            WindowMeanSpectrum(parts[1], spectrum.window))


def split_low_jump(spectrum: Spectrum):
    """``(slow, fast)`` with ``slow + fast = spectrum`` (both >= 0), or ``None``.

    Where ``S₁`` jumps from 0 to ``S₁(f_a⁺) > 0`` at the low end ``f_a > 0`` of its support (a
    table whose first row is not at 0 Hz), the circulant embedding of the lattice covariance
    leaks negative eigenvalues around ``±f_a`` (their share ~1e-3 of σ² for a 1/f floor, falling
    only like 1/M).  The slow part takes the jump: a piecewise-linear PSD ``S_slow <= S₁`` on
    ``[f_a, f_top]``, ``f_top = max(8 f_a, f_max/64)``, whose nodes (a geometric grid of cells
    f/32 wide and the spectrum's breaks) carry
    ``w(f_i) (S₁(f_i) − e)`` with ``w`` = 1 up to 2 f_a falling as a raised cosine to 0 at
    ``f_top``, and ``e`` the largest excess of the chord over ``S₁`` in the neighbouring cells
    (on a cell where ``S₁`` is convex, ``chord − S₁`` is concave and vanishes at the ends, so its
    maximum is at most ``2 (trapezoid − ∫S₁)/h``; 0 where ``S₁`` is concave).  The fast part
    ``S₁ − S_slow`` is then ``<= 2e`` near ``f_a`` (no jump) and rises smoothly to ``S₁``.
    The slow part's lattice is coarse (Δ ~ 1/(32 f_a)), so a circulant of ~100× its span stays
    cheap and leaks little.
    """
    breaks = getattr(spectrum, "_smooth_breaks", None)
    if breaks is None or not numeric_autocovariance(spectrum):
        return None
    br = np.asarray(breaks(), float)
    f_a, f_max = float(br[0]), float(spectrum.f_max)
    # the fast part's rise must be wide against the embedding kernel's resolution 1/(8 T) of
    # short rows (M2: T ~ 1 s): at least f_max/64 (the slow lattice stays ≥ 16× coarser)
    top, knee = max(SPLIT_TOP * f_a, f_max / SPLIT_TOP_OF_BAND), SPLIT_KNEE * f_a
    if not f_a > 0 or 4.0 * top > f_max:
        return None
    if not float(spectrum.psd(np.nextafter(f_a, math.inf))) > 0:
        return None
    n_geo = math.ceil(math.log(top / f_a) / math.log1p(1.0 / SPLIT_CELLS))   # cells f/32 wide
    g = np.union1d(f_a * np.exp(np.linspace(0.0, math.log(top / f_a), n_geo + 1)),
                   br[(br > f_a) & (br < top)])
    g[-1] = top
    right = np.asarray(spectrum.psd(np.nextafter(g, math.inf)), float)   # S(g⁺)
    left = np.asarray(spectrum.psd(np.nextafter(g, -math.inf)), float)   # S(g⁻)
    h = np.diff(g)
    excess = 0.5 * h * (right[:-1] + left[1:]) - np.diff(np.asarray(spectrum.variance(g), float))
    e = np.maximum(2.0 * excess / h, 0.0) * (1.0 + 1e-9) + 1e-15 * right[:-1]
    lo_ok = right[:-1] - e          # bound of the cell's left node
    hi_ok = left[1:] - e            # bound of its right node
    bad = (lo_ok < 0) | (hi_ok < 0)
    lo_ok[bad] = 0.0
    hi_ok[bad] = 0.0
    v = np.full(g.size, np.inf)
    v[:-1] = np.minimum(v[:-1], lo_ok)
    v[1:] = np.minimum(v[1:], hi_ok)
    u = np.clip((g - knee) / (top - knee), 0.0, 1.0)
    w = 0.5 * (1.0 + np.cos(np.pi * u))
    slow = PiecewiseLinearSpectrum(g, np.maximum(w * v, 0.0))
    return slow, RemainderSpectrum(spectrum, slow)
