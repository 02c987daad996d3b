"""JitterSampler: exact joint samples of one continuous stationary Gaussian process.

:class:`JitterSampler` draws ONE stationary Gaussian jitter process (one axis) at arbitrary
(sorted) times, at a cost driven by the number of requested samples, not by the time span in
between: the fast, passage-local Monte Carlo's short blocks around each passage of the beam near
the target, separated by gaps of up to hundreds of seconds, whose cross-block correlations
(Sec. 4.1) must be those of the continuous process.  Units: time s, frequency Hz, jitter µrad,
PSD µrad²/Hz (one-sided, see ``docs/conventions.md``).

How :class:`JitterSampler` is exact
-----------------------------------
The spectrum is split into its independent components (``SumSpectrum.parts``); the components
are sampled independently and summed, which is exact for a sum of independent processes.

* **Lorentzian** components are Ornstein–Uhlenbeck processes, exact by their Markov recursion
  along the sorted times (:func:`linkacq.noise.ou.ou_path`, Eq. 10).  Cost O(n).
* **Band-limited** components (finite ``f_max``: BLWGN, PowerLaw, Tabulated; all of them are
  merged into one band-limited process) are determined by their values on a uniform coarse
  lattice ``jΔ`` with ``Δ = 1/(q f_max)`` (oversampling ``q = 4`` by default):

  (a) the lattice values over each row's span are drawn by circulant embedding
      (Dietrich–Newsam / Wood–Chan) of the Toeplitz covariance ``c_k = C(kΔ)``;
  (b) they are interpolated to the requested times with the compact kernel
      ``h(u) = sinc(u) · exp(β (sqrt(1 − (u/K)²) − 1))``, ``|u| < K`` (u in units of Δ), a
      sinc windowed by the "exponential of semicircle" window (a close, cheap relative of the
      Kaiser window).  For a process band-limited to ``f_max`` the untruncated reconstruction
      ``x(t) = Σ_j x(jΔ) h_∞(t − jΔ)`` is exact whenever the kernel's Fourier transform is 1 on
      ``[−f_max, f_max]`` and 0 beyond ``1/Δ − f_max``; the window makes the truncation to
      ``2K`` taps an approximation with a *measured* error (below).

  Error bound of the interpolation.  Write the reconstruction at time ``t`` of a unit phasor of
  frequency ``f`` as ``e^{2πift}(1 + E_t(f))``.  Then for any two requested times the sampler's
  covariance differs from ``C(s − t)`` by at most ``(2ε + ε²) σ²`` with
  ``ε = max_{t, |f|<=f_max} |E_t(f)|``.  The constructor evaluates ``ε`` on a grid of offsets and
  frequencies, picks the smallest ``K`` with ``2ε + ε² <= tol`` and stores the bound as
  :attr:`JitterSampler.interpolation_error`.  With ``q = 4`` and ``tol = 1e-9``, ``K = 14``
  (28 taps).  ``β = π K (1 − 2 f_max Δ)`` puts the window's main-lobe half width at the
  distance from the sinc's cut-off ``1/(2Δ)`` to the passband edge.

  Error of the embedding.  The coarse covariance of an oversampled band-limited process has a
  spectral gap, and a spectrum with a jump (BLWGN, a hard ``f_high``) makes the circulant's
  eigenvalues oscillate (Gibbs) around zero in the gap.  The embedding keeps the exact lags
  ``|k| < n_c`` and tapers the free lags smoothly to zero (raised cosine), which lowers the
  negative eigenvalues about fourfold; the circulant size ``M`` is doubled (from ``4 n_c``) until
  the clipped negative share of the variance is at most ``embedding_tol`` or ``M`` reaches
  ``max_embedding_factor · n_c``; the remaining negative eigenvalues are set to zero and their share is
  recorded in :attr:`JitterSampler.embedding_error` (a bound on the absolute covariance error
  of the coarse samples, in units of σ²; after interpolation it is amplified at most by the
  square of the kernel's Lebesgue constant, ``lebesgue_constant`` ≈ 1.6).  For spectra that end continuously at ``f_max`` it is
  ~1e-16; for BLWGN it decreases only like ~1/M (~1e-5 at the default cap ``M <= 8 n_c``: 9.3e-6 for ``n_c = 2304`` at
  BLWGN 0.25 Hz, 5.0e-6 at ``16 n_c`` for twice the lattice work; see the tests
  and ``benchmarks/bench_noise.py``).

  Lattice autocovariance.  ``c_k = C(kΔ)`` of numerical spectra (power laws, tables) comes from
  :mod:`linkacq.spectra.lattice`: one DCT of the piecewise-linear interpolant of the PSD on a
  uniform frequency grid, exact for the interpolant, with a proven bound ``∫|S̃ − S|`` (target
  1e-5 σ²) recorded as :attr:`JitterSampler.autocovariance_error`.  A table whose support starts
  with a jump (first row above 0 Hz) is split (``split_low_jump``): the jump goes to a slow part
  sampled on its own coarse lattice (a child sampler, circulant up to
  ``SLOW_EMBEDDING_FACTOR`` spans) at this lattice's points and added before the interpolation;
  the fast rest starts at ~0 and embeds with little leakage.  :attr:`JitterSampler.covariance_error`
  sums every bound (interpolation, embedding, autocovariance, slow part) in units of σ².

  BLWGN (all band-limited components flat up to one ``f_c``, and ``Δ = Δ_N/p``, ``p >= 2`` an
  integer, with the Nyquist step ``Δ_N = 1/(2 f_c)``) needs no embedding at all: its lattice
  values come from i.i.d. Nyquist samples (:mod:`linkacq.noise.nyquist`), exact to ~1e-15 σ²
  (the neglected tail variance, recorded in ``embedding_error``).

  Cost per row: O(M log M) for the FFT, ``M`` growing linearly with the row's span (gaps
  included) with a small constant (``Δ`` is 1 s for ``f_max = 0.25 Hz``), plus O(2K n) for the
  interpolation.  Rows whose times lie on the ``dt_hint`` grid (the Monte Carlo's) take only
  ``n_ph = Δ/dt_hint`` distinct lattice offsets: their kernel weights are evaluated once per
  phase and row (polyphase table) and applied as a batched matrix product over the lattice
  steps actually touched; it equals the per-sample kernel to round-off (time offsets within
  1e-10 Δ of the grid, see the tests), so the error bounds above are unchanged
  (:mod:`linkacq.noise.interpolation`).
* Other components with infinite bandwidth cannot be sampled exactly: ``ValueError``.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Dict, List, Tuple

import numpy as np
from scipy import fft as sfft

from ..spectra import Lorentzian, Spectrum, SumSpectrum
from ..spectra.lattice import split_low_jump, split_window_mean
from .common import check_rng, positive, spectrum_components
from .interpolation import MAX_GRID_PHASES, interp_direct, interp_polyphase, kernel, kernel_error
from .nyquist import NyquistLattice, nyquist_lattice
from .ou import ou_path

#: Largest circulant of the slow part's lattice (a jump at the low end of the support, see
#: :func:`linkacq.spectra.lattice.split_low_jump`), in lattice spans: its lattice is 10–100×
#: coarser than the fast part's, so a longer circulant (less leakage of the jump) is cheap; 32
#: (measured: M1/M2 table cells' covariance_error 4–6e-4 σ²; 128: 2–5e-4 σ² for ~1.5× the
#: normals per trial, which dominate the sampler's cost).
SLOW_EMBEDDING_FACTOR = 32

__all__ = ["JitterSampler", "SLOW_EMBEDDING_FACTOR", "bucket", "bucket_array"]


# --------------------------------------------------------------------------------------------
# lattice sizes
# --------------------------------------------------------------------------------------------
def _even_fast_len(m: int) -> int:
    """Smallest even FFT-friendly length ``>= m``."""
    m = sfft.next_fast_len(int(m))
    while m % 2:
        m = sfft.next_fast_len(m + 1)
    return m


def bucket(n: int) -> int:
    """``n`` rounded up to ``{8..15} · 2^p`` (at most 1/8 waste; few distinct embeddings)."""
    n = max(int(n), 16)
    p = max(0, n.bit_length() - 4)
    return -(-n // (1 << p)) << p


def bucket_array(n: np.ndarray) -> np.ndarray:
    """Vectorised :func:`bucket`."""
    n = np.maximum(np.asarray(n, np.int64), 16)
    p = np.maximum(0, np.floor(np.log2(n)).astype(np.int64) + 1 - 4)
    return -(-n // (1 << p)) << p


class _SumCovariance:
    """Autocovariance of a list of band-limited components (callable on τ [s])."""

    def __init__(self, parts: List[Spectrum]) -> None:
        self.parts = parts

    def __call__(self, tau: np.ndarray) -> np.ndarray:
        return sum(np.asarray(p.autocovariance(tau), dtype=float) for p in self.parts)


class JitterSampler:
    """Exact joint samples of one stationary zero-mean Gaussian process (one axis) at arbitrary times.

    See the module docstring for the method and its error bounds.

    Parameters
    ----------
    spectrum : Spectrum
        One-sided per-axis PSD [µrad²/Hz].  Components (``SumSpectrum.parts``) must be
        :class:`~linkacq.spectra.Lorentzian` or have a finite ``f_max``.
    dt_hint : float, optional
        Typical step [s] of the requested times.  If given, the coarse lattice step ``Δ`` is
        lowered to the nearest value ``<= 1/(q f_max)`` that is commensurate with it (``dt_hint``
        a multiple of ``Δ`` or ``Δ`` a multiple of ``dt_hint``), so that requested times on a
        common grid fall on lattice points more often.  Never changes the statistics.
    tol : float, optional
        Target bound on the interpolation's covariance error, relative to σ²; default 1e-9.
    oversampling : float, optional
        ``q = 1/(Δ f_max)``, ``> 2``; default 4.
    embedding_tol : float, optional
        Target share of clipped (negative) circulant eigenvalues; default 1e-6.
    max_embedding_factor : int, optional
        Largest circulant size tried before clipping, as a multiple of the lattice span
        ``n_c``: ``M <= max_embedding_factor · n_c``; default 8 (``M`` starts at ``max(4 n_c, 1024)``, and
        may always grow to 4096).

    Attributes
    ----------
    variance : float
        Process variance σ² [µrad²].
    step : float or None
        Coarse lattice step Δ [s] (``None`` without band-limited component).
    half_width : int
        Kernel half width ``K`` [lattice steps] (taps per sample: ``2K``).
    interpolation_error : float
        Measured bound ``2ε + ε²`` on the interpolation's covariance error / σ².
    embedding_error : float
        Largest clipped negative-eigenvalue share of the variance met so far (0 if none); for
        the BLWGN Nyquist lattice, the neglected variance of its tail factors (<= 2e-14).
    lebesgue_constant : float
        ``L = max_t Σ_j |h(t − jΔ)|`` of the kernel: the sampler's covariance error is at most
        ``(interpolation_error + L² · embedding_error) · σ²`` (plus the error of the spectrum's
        own ``autocovariance``, ~1e-6 σ² where it is numerical).
    """

    def __init__(self, spectrum: Spectrum, dt_hint: float | None = None, tol: float = 1e-9, *,
                 oversampling: float = 4.0, embedding_tol: float = 1e-6,
                 max_embedding_factor: int = 8) -> None:
        comps = spectrum_components(spectrum)
        self.spectrum = spectrum
        self.tol = positive("tol", tol, "")
        q = positive("oversampling", oversampling, "")
        if q <= 2.0:
            raise ValueError(f"oversampling = {q:g} is out of range: must be > 2")
        self.embedding_tol = positive("embedding_tol", embedding_tol, "")
        self.max_embedding_factor = max(4, int(max_embedding_factor))
        self._ou: List[Tuple[float, float]] = []          # (σ, 2π f_r)
        band: List[Spectrum] = []
        for c in comps:
            if float(c.variance()) == 0.0:
                continue
            if isinstance(c, Lorentzian):
                self._ou.append((math.sqrt(float(c.variance())), 2.0 * math.pi * c.f_rolloff))
            elif math.isfinite(c.f_max):
                band.append(c)
            else:
                raise ValueError(
                    f"cannot sample {type(c).__name__} exactly: its spectrum never vanishes "
                    "(f_max = inf) and it is not a Lorentzian (Ornstein–Uhlenbeck); give it an "
                    "upper cut-off frequency")
        # a jump at the low end of a numerical component's support goes to a slow part on a
        # coarse lattice of its own (spectra.lattice.split_low_jump: embedding error ~1e-3 -> ~1e-6)
        self._children: List["JitterSampler"] = []
        slow: List[Spectrum] = []
        for i, c in enumerate(band):
            parts = split_low_jump(c) or split_window_mean(c)
            if parts is not None:
                slow.append(parts[0])
                band[i] = parts[1]
        self.variance = float(sum(s * s for s, _ in self._ou) + sum(float(c.variance()) for c in band)
                              + sum(float(c.variance()) for c in slow))
        self._clipped = 0.0                               # largest clipped circulant share
        self._embeddings: Dict[int, Tuple[np.ndarray, float]] = {}
        # autocovariance at lags k·step, k = 0, 1, …: shared by every embedding size (a
        # tabulated spectrum costs one Filon sum per linear piece and lag; each embedding
        # recomputing its own lags made 50 trials of a 1,000-row table take 5 s)
        self._lag_cov = np.empty(0)
        self.step = None
        self.half_width = 0
        self.interpolation_error = 0.0
        self.lebesgue_constant = 1.0
        self._band_cov = None
        self._grid_unit: float | None = None
        self._grid_phases = 1
        self._nyq: NyquistLattice | None = None
        if band:
            f_max = max(c.f_max for c in band)
            step = 1.0 / (q * f_max)
            if dt_hint is not None:
                dt_hint = positive("dt_hint", dt_hint, "s")
                # (a ratio within 1e-9 of a whole number is that number: no step lost to
                # round-off when dt_hint divides the natural step exactly)
                step = dt_hint / math.ceil(dt_hint / step * (1.0 - 1e-9)) if dt_hint >= step \
                    else dt_hint * math.floor(step / dt_hint * (1.0 + 1e-9))
            self.step = step
            if dt_hint is not None:
                # grid of the hinted times: Δ/n_ph (n_ph phases per lattice step, see _grid_rows)
                self._grid_phases = max(1, int(round(step / dt_hint))) if dt_hint < step else 1
                self._grid_unit = step / self._grid_phases
            self._band_cov = _SumCovariance(band)
            self._band_parts = band
            if slow:
                # the slow part is sampled on its own coarse lattice at this lattice's points
                # (commensurate: dt_hint = Δ) and added to them before the interpolation
                self._children.append(JitterSampler(
                    slow[0] if len(slow) == 1 else SumSpectrum(slow), step, tol,
                    oversampling=q, embedding_tol=embedding_tol,
                    max_embedding_factor=SLOW_EMBEDDING_FACTOR))
            band_frac = f_max * step                      # passband edge in cycles/step (<1/2)
            self._beta_coef = math.pi * (1.0 - 2.0 * band_frac)
            for k in range(4, 65):
                eps = kernel_error(k, self._beta_coef * k, band_frac)
                if 2.0 * eps + eps * eps <= self.tol or k == 64:
                    break
            self.half_width = k
            self._beta = self._beta_coef * k
            self._nyq = nyquist_lattice(band, step, math.sqrt(self.variance
                                        - sum(s * s for s, _ in self._ou)))
            self.interpolation_error = 2.0 * eps + eps * eps
            u0 = np.linspace(0.0, 1.0, 65)[:-1, None] - np.arange(-k + 1, k + 1)
            self.lebesgue_constant = float(np.max(np.sum(np.abs(kernel(u0, k, self._beta)), axis=1)))

    # -- band-limited part ---------------------------------------------------------------------
    def _embedding(self, n_c: int) -> Tuple[np.ndarray, float]:
        """``(sqrt(λ/M), clipped share)`` of a circulant embedding exact for lags ``< n_c``."""
        if n_c in self._embeddings:
            return self._embeddings[n_c]
        m = _even_fast_len(max(4 * n_c, 1024))
        best = None
        while True:
            k = np.arange(m // 2 + 1)
            lag_c = self._lag_cov
            if lag_c.size < k.size:                       # lags are prefixes: extend only
                lag_c = np.concatenate([lag_c, self.lag_autocovariance(k[lag_c.size:])])
                self._lag_cov = lag_c
            c = lag_c[:k.size]
            x = np.clip((k - (n_c - 1)) / max(m // 2 - (n_c - 1), 1), 0.0, 1.0)
            c = c * 0.5 * (1.0 + np.cos(np.pi * x))       # free lags tapered to zero
            row = np.concatenate([c, c[-2:0:-1]])
            lam = sfft.rfft(row).real
            wt = np.full(lam.size, 2.0)
            wt[0] = wt[-1] = 1.0
            total = float(np.sum(wt * np.abs(lam)))
            neg = float(-np.sum(wt * np.minimum(lam, 0.0))) / total if total > 0 else 0.0
            # the leakage is not monotone in M where the spectrum has a soft step (a ramp the
            # taper's kernel starts to resolve): keep the best size tried
            if best is None or neg < best[0]:
                best = (neg, lam, m)
            if neg <= self.embedding_tol or 2 * m > max(self.max_embedding_factor * n_c, 4096):
                break
            m = _even_fast_len(2 * m)
        neg, lam, m = best
        full = np.concatenate([lam, lam[-2:0:-1]])
        out = (np.sqrt(np.maximum(full, 0.0) / m), neg)
        self._embeddings[n_c] = out
        return out

    # -- lattice autocovariance (band "band", issue 14) ----------------------------------------
    @functools.cached_property
    def lag_table(self):
        """:class:`~linkacq.spectra.lattice.SumLatticeAutocovariance` of the band-limited
        components at the lattice lags ``kΔ``: closed forms where they exist, else one FFT of
        the piecewise-linear interpolant of the PSD (error bound ``lag_table.error`` [µrad²])."""
        from ..spectra.lattice import SumLatticeAutocovariance

        if self._band_cov is None:
            return None
        return SumLatticeAutocovariance(self._band_parts, self.step)

    def lag_autocovariance(self, k: Any) -> np.ndarray:
        """Autocovariance [µrad²] of the band-limited part at lags ``kΔ`` (integer ``k``)."""
        return self.lag_table(k)

    @property
    def autocovariance_error(self) -> float:
        """Bound on the error of the lattice autocovariance [σ²] (0 for closed forms)."""
        if self._band_cov is None or not self.variance > 0:
            return 0.0
        return self.lag_table.error / self.variance

    @property
    def embedding_error(self) -> float:
        """Bound on the lattice covariance error met so far [σ²]: the largest clipped share of
        the circulant embeddings, or the Nyquist lattice's neglected tail variance."""
        return max(self._clipped, self._nyq.tail_error) if self._nyq is not None else self._clipped

    @property
    def covariance_error(self) -> float:
        """Bound on ``|Cov_sampled(s, t) − C(s − t)|`` at any two sample times [σ², per-axis
        variance]: ``(interpolation_error + L² embedding_error) σ²_band/σ² + L² autocovariance_error``
        (``L`` = ``lebesgue_constant``).  0 without band-limited part (OU components are exact).
        ``embedding_error`` is the largest met so far (it depends on the rows' lattice spans)."""
        if self._band_cov is None or not self.variance > 0:
            return 0.0
        slow = sum(ch.variance for ch in self._children)
        fast = float(sum(float(c.variance()) for c in self._band_parts))
        lam2 = self.lebesgue_constant ** 2
        # the slow part's lattice values (its own bound) enter the interpolation like the rest
        return float((self.interpolation_error * (fast + slow) + lam2 * self.embedding_error * fast
                      + lam2 * sum(ch.covariance_error * ch.variance for ch in self._children))
                     / self.variance + lam2 * self.autocovariance_error)

    def _coarse(self, n_rows: int, n_c: int, rng: np.random.Generator) -> np.ndarray:
        """``(n_rows, n_c)`` exact lattice samples (two rows per complex FFT)."""
        if self._nyq is not None:
            return self._nyq.sample(n_rows, n_c, rng)
        amp, neg = self._embedding(n_c)
        self._clipped = max(self._clipped, neg)
        m = amp.size
        pairs = (n_rows + 1) // 2
        out = np.empty((2 * pairs, n_c))
        chunk = max(1, (1 << 23) // m)                    # ≈ 128 MB of complex work space
        for s in range(0, pairs, chunk):
            e = min(pairs, s + chunk)
            # the (re, im) pairs of one draw viewed as complex: same stream as before, no
            # complex temporaries; in-place scaling and FFT (one thread: workers fill the cores)
            z = rng.standard_normal((e - s, 2 * m)).view(np.complex128)
            z *= amp
            y = sfft.fft(z, axis=-1, overwrite_x=True, workers=1)[:, :n_c]
            out[2 * s:2 * e:2] = y.real
            out[2 * s + 1:2 * e:2] = y.imag
        return out[:n_rows]

    def _band(self, t: np.ndarray, rng: np.random.Generator, timing: Dict[str, float] | None
              ) -> np.ndarray:
        import time as _time

        k_half = self.half_width
        s = t / self.step
        j0 = np.floor(s)
        u = s - j0
        j0 = j0.astype(np.int64)
        lo = j0[:, :1] - k_half + 1                      # first lattice index per row
        base = j0 - lo
        # + 1: room for the polyphase path's window of 2K + 1 values (round-off of floor)
        need = base[:, -1] + k_half + 2
        grid = self._grid_rows(t, s)
        if grid is not None:
            # the polyphase path places the last sample by the grid index, not by floor(s):
            # where round-off puts s just below a lattice point (807.9999999999999) its window
            # reaches one lattice point further than floor(s) says (an IndexError before)
            g_on, n_ph = grid
            i_last = np.rint((t[g_on, -1] - t[g_on, 0]) / self._grid_unit).astype(np.int64)
            shift = (u[g_on, 0] + (i_last % n_ph) / n_ph >= 1.0).astype(np.int64)
            need[g_on] = np.maximum(need[g_on], base[g_on, 0] + i_last // n_ph + shift
                                    + k_half + 2)
        # each row gets a lattice of its own span (bucketed: few distinct cached embeddings);
        # padding every row to the longest span of the call doubled the lattice work of the
        # Monte Carlo, whose spans range from ~10 to ~40 track periods
        sizes = np.array([bucket(x) for x in need]) if need.size < 64 else bucket_array(need)
        out = np.empty_like(t)
        fft_s = 0.0
        t_start = _time.perf_counter()
        for n_c in np.unique(sizes):
            rows = np.flatnonzero(sizes == n_c)
            t0 = _time.perf_counter()
            coarse = self._coarse(rows.size, int(n_c), rng)
            for child in self._children:                  # + the slow part at the lattice points
                coarse += child.sample((lo[rows] + np.arange(int(n_c))) * self.step, rng)
            fft_s += _time.perf_counter() - t0
            on = np.zeros(rows.size, bool) if grid is None else grid[0][rows]
            if not on.all():
                off = rows[~on]
                out[off] = interp_direct(coarse[~on], base[off], u[off], k_half, self._beta)
            if on.any():
                g_rows = rows[on]
                out[g_rows] = interp_polyphase(coarse[on], base[g_rows, 0], u[g_rows, 0], t[g_rows],
                                               grid[1], self._grid_unit, k_half, self._beta)
        if timing is not None:
            timing["fft"] = timing.get("fft", 0.0) + fft_s
            timing["interpolation"] = (timing.get("interpolation", 0.0)
                                       + _time.perf_counter() - t_start - fft_s)
        return out

    def _grid_rows(self, t: np.ndarray, s: np.ndarray):
        """Rows whose times lie on ``t_row0 + i g`` with ``g = Δ / n_ph`` (``n_ph`` integer).

        With a ``dt_hint`` the lattice step is commensurate with it, so the Monte Carlo's
        sample times (multiples of the hint from a per-row start) take only ``n_ph`` distinct
        fractional lattice offsets per row; the kernel is then evaluated ``n_ph`` times per
        row instead of ``2K`` times per sample.  Returns ``(on, n_ph)`` or ``None``.
        """
        if self._grid_unit is None or t.shape[1] < 2:
            return None
        g, n_ph = self._grid_unit, self._grid_phases
        if n_ph > max(t.shape[1], MAX_GRID_PHASES):
            # a lattice step of many hints (jitter far slower than the sampling, f_cut 1e-9 Hz:
            # 1e9 phases): a table of n_ph phases per row would outweigh 2K weights per sample
            return None
        i = np.rint((t - t[:, :1]) / g)
        # offsets within 1e-10 lattice steps of the grid (float round-off of the times):
        # the kernel is evaluated at the row's grid phase, an error far below ``tol``
        on = np.all(np.abs((s - s[:, :1]) - i * (g / self.step)) <= 1e-10, axis=1)
        return (on, n_ph) if on.any() else None

    # -- lattice access (the Monte Carlo's NLPM window screening) -------------------------------
    @property
    def lattice_only(self) -> bool:
        """Whether the process is band-limited only (no OU part): then :meth:`lattice_flat`
        and :meth:`kernel_weights` reproduce :meth:`sample` exactly."""
        return self._band_cov is not None and not self._ou and not self._children

    # (public views of the decomposition, read by linkacq.mc: issue 14 "Structure")
    @property
    def has_band(self) -> bool:
        """Whether the process has a band-limited (non-OU) part."""
        return self._band_cov is not None

    @property
    def slow_parts(self) -> Tuple["JitterSampler", ...]:
        """Samplers of the slow parts (a jump at the low end of a numerical component's
        support, :func:`linkacq.spectra.lattice.split_low_jump`), each on its own coarse
        lattice, added at this sampler's lattice points."""
        return tuple(self._children)

    @property
    def nyquist_lattice(self) -> bool:
        """Whether the band-limited part is drawn on the exact BLWGN Nyquist lattice."""
        return self._nyq is not None

    @property
    def ou_components(self) -> Tuple[Tuple[float, float], ...]:
        """The Ornstein–Uhlenbeck (Lorentzian) parts as (σ [µrad], λ = 2π f_r [1/s])."""
        return tuple(self._ou)

    def lattice_flat(self, n: Any, rng: np.random.Generator, *, by_phase: bool = True
                     ) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Joint lattice values ``x(t_r + kΔ)``, ``k = 0 … n_r − 1``, of independent rows
        (Nyquist lattices only), unpadded and stored by phase.

        The jitter at any time ``t_r + sΔ`` of row r is ``Σ_j x_j h(s − j)``
        (:meth:`kernel_weights`), as :meth:`sample` computes it (same lattice construction and
        error bounds).  Returns ``(flat, start, plane)``: lattice point ``k < n_r`` of row r is
        ``flat[start_r + (k mod p) plane_r + k // p]`` (``p`` = ``lattice_phases``);
        ``by_phase=False``: in natural order, ``flat[start_r + k]`` (same random stream).
        """
        if self._nyq is None:
            raise ValueError("lattice_flat: only for the BLWGN (Nyquist) lattice")
        rng = check_rng(rng)
        n = np.asarray(n, np.int64)
        sizes = bucket_array(n)
        groups = []
        total = 0
        for n_c in np.unique(sizes):
            rows = np.flatnonzero(sizes == n_c)
            stride = self._nyq.p * (self._nyq.plan(int(n_c))[0] + 1)
            groups.append((int(n_c), rows, stride, total))
            total += rows.size * stride
        flat = np.empty(total)
        start = np.zeros(n.size, np.int64)
        plane = np.zeros(n.size, np.int64)
        for n_c, rows, stride, off in groups:
            block = flat[off:off + rows.size * stride].reshape(rows.size, stride)
            self._nyq.sample(rows.size, n_c, rng, out=block, phase_major=by_phase)
            start[rows] = off + stride * np.arange(rows.size)
            plane[rows] = stride // self._nyq.p
        return flat, start, plane

    @property
    def lattice_phases(self) -> int:
        """``p = Δ_N/Δ`` of the Nyquist lattice (1 without it)."""
        return self._nyq.p if self._nyq is not None else 1

    def kernel_weights(self, frac: Any) -> np.ndarray:
        """Interpolation weights ``h(φ − j)`` for taps ``j = −K+1 … K`` (last axis) at lattice
        offsets ``φ ∈ [0, 1)`` (any shape)."""
        k = self.half_width
        taps = np.arange(-k + 1, k + 1)
        return kernel(np.asarray(frac, float)[..., None] - taps, k, self._beta)

    # -- public --------------------------------------------------------------------------------
    def sample(self, times: Any, rng: np.random.Generator, *,
               timing: Dict[str, float] | None = None) -> np.ndarray:
        """Joint samples of the process at ``times``.

        Parameters
        ----------
        times : array_like, shape (batch, n) or (n,)
            Times [s], each row sorted ascending (duplicates give identical values).  Rows are
            independent realisations; within a row the samples are jointly exact.
        rng : numpy.random.Generator
            Source of randomness (the only one used).
        timing : dict, optional
            If given, seconds spent in the lattice FFT (``"fft"``) and in the interpolation
            (``"interpolation"``) are added to it (for benchmarks).

        Returns
        -------
        ndarray, same shape as ``times``
            Jitter [µrad].
        """
        rng = check_rng(rng)
        t = np.asarray(times, dtype=float)
        one_d = t.ndim == 1
        if one_d:
            t = t[None, :]
        if t.ndim != 2:
            raise ValueError(f"times must have shape (batch, n) or (n,), got {t.shape}")
        if not np.all(np.isfinite(t)):
            raise ValueError("times must be finite [s]")
        if t.shape[1] > 1 and np.any(np.diff(t, axis=1) < 0):
            r = int(np.flatnonzero(np.any(np.diff(t, axis=1) < 0, axis=1))[0])
            raise ValueError(f"times row {r} is not sorted ascending")
        out = np.zeros_like(t)
        if t.size == 0:
            return out[0] if one_d else out
        if self._band_cov is not None:
            out += self._band(t, rng, timing)
        for sigma, rate in self._ou:
            out += ou_path(t, sigma, rate, rng)
        return out[0] if one_d else out

    def implied_covariance(self, times: Any) -> np.ndarray:
        """Covariance matrix [µrad²] that :meth:`sample` realises at the times of one row.

        Computed deterministically from the coarse lattice covariance actually used (the
        clipped circulant) and the kernel weights; the OU part is exact (its ``C(τ)``).
        Compare with ``spectrum.autocovariance(t_i − t_j)``.
        """
        t = np.asarray(times, dtype=float).ravel()
        cov = np.zeros((t.size, t.size))
        for sigma, rate in self._ou:
            cov += sigma * sigma * np.exp(-rate * np.abs(t[:, None] - t[None, :]))
        if self._band_cov is None:
            return cov
        k_half = self.half_width
        s = t / self.step
        j0 = np.floor(s).astype(np.int64)
        lo = j0[0] - k_half + 1
        n_c = bucket(int(j0[-1] - lo) + k_half + 2)      # the lattice sample() uses
        if self._nyq is not None:
            toep = self._nyq.covariance(n_c)
        else:
            amp, neg = self._embedding(n_c)
            self._clipped = max(self._clipped, neg)
            lag_cov = sfft.ifft(amp ** 2 * amp.size).real[:n_c]      # realised c_k after clipping
            toep = lag_cov[np.abs(np.arange(n_c)[:, None] - np.arange(n_c)[None, :])]
            for child in self._children:
                toep = toep + child.implied_covariance((lo + np.arange(n_c)) * self.step)
        taps = np.arange(-k_half + 1, k_half + 1)
        idx = (j0 - lo)[:, None] + taps[None, :]
        wts = kernel(s[:, None] - (j0[:, None] + taps[None, :]), k_half, self._beta)
        weights = np.zeros((t.size, n_c))
        np.add.at(weights, (np.repeat(np.arange(t.size), taps.size), idx.ravel()), wts.ravel())
        return cov + weights @ toep @ weights.T
