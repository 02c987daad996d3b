"""Gaussian beam-jitter time series with a given spectrum.

Two families of generators, both threading an explicit :class:`numpy.random.Generator`
(no global RNG state anywhere):

* :func:`timmer_koenig` — the seed's method (Sec. 5.1, Timmer & König 1995): Gaussian random
  amplitude and phase in every frequency bin of a regular grid, inverse real FFT.  A whole,
  uniformly sampled series; used by the whole-scan reference simulator and Fig. 6.
* :class:`JitterSampler` — *exact* joint samples of ONE continuous stationary Gaussian process
  at arbitrary (sorted) times, at a cost driven by the number of requested samples, not by the
  time span in between.  This is what the fast, passage-local Monte Carlo needs: short blocks
  around each passage of the beam near the target, separated by gaps of up to hundreds of
  seconds, whose cross-block correlations (Sec. 4.1) must be those of the continuous process.

and, for the LIM detection model (means of the radial jitter over integration windows):

* :func:`window_mean_covariance` — exact covariance of two window means,
* :func:`sample_window_means` — exact joint samples of window means.

Units: time s, frequency Hz, jitter µrad, PSD µrad²/Hz (one-sided, see ``docs/conventions.md``).

How :class:`JitterSampler` is exact
-----------------------------------
The spectrum is split into its independent components (``SumSpectrum.parts``); the components
are sampled independently and summed, which is exact for a sum of independent processes.

* **Lorentzian** components are Ornstein–Uhlenbeck processes (``C(τ) = σ² exp(−2π f_r|τ|)``,
  Eq. 10), which are Markov: along the sorted times ``x₀ ~ N(0, σ²)``,
  ``x_{i+1} = ρ_i x_i + sqrt(1 − ρ_i²) σ z_i`` with ``ρ_i = exp(−2π f_r (t_{i+1} − t_i))`` is
  exact for any steps, gaps included.  Cost O(n).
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

  BLWGN (all band-limited components flat up to one ``f_c``, and ``Δ = Δ_N/p`` with the
  Nyquist step ``Δ_N = 1/(2 f_c)``, ``p >= 2`` an integer; q = 4 gives p = 2) needs no
  embedding at all: its Nyquist samples ``ξ_i = x(iΔ_N)`` are i.i.d. N(0, σ²) (zeros of the
  sinc covariance) and ``x(t) = Σ_i ξ_i sinc(t/Δ_N − i)`` exactly (Shannon).  A row draws the
  ``ξ`` over its span plus ``NYQUIST_PAD`` on each side; the lattice values of phase
  ``r/p`` are their linear convolution with ``sinc(· + r/p)`` (real FFT, no truncation), and
  the infinitely many sources beyond both ends enter through a pivoted-Cholesky factor of
  their (closed-form, digamma) covariance, of rank ~15, truncated where the neglected
  variance is <= ``NYQUIST_TAIL_TOL`` = 1e-14 σ² (recorded in ``embedding_error``).  Cost:
  ``n_c/p + 2·pad + 2·rank`` normals per row instead of ``M`` ≈ 8 n_c, and the lattice
  covariance is exact to ~1e-15 σ² instead of the circulant's ~1e-5.

  Cost per row: O(M log M) for the FFT, ``M`` growing linearly with the row's span (gaps
  included) with a small constant (``Δ`` is 1 s for ``f_max = 0.25 Hz``), plus O(2K n) for the
  interpolation.  Rows whose times lie on the ``dt_hint`` grid (the Monte Carlo's) take only
  ``n_ph = Δ/dt_hint`` distinct lattice offsets: their kernel weights are evaluated once per
  phase and row (polyphase table) and applied as a batched matrix product over the lattice
  steps actually touched; it equals the per-sample kernel to round-off (time offsets within
  1e-10 Δ of the grid, see the tests), so the error bounds below are unchanged.
* Other components with infinite bandwidth cannot be sampled exactly: ``ValueError``.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Dict, List, Tuple

import numpy as np
from scipy import fft as sfft
from scipy import special

from .spectra import BLWGN, Lorentzian, PowerLaw, Spectrum, SumSpectrum, TabulatedSpectrum
from .spectra.lattice import split_low_jump, split_window_mean

#: Nyquist construction (BLWGN): sources drawn beyond each end of a row's lattice span
#: [Nyquist steps], and the largest neglected variance of the tail sources beyond them [σ²].
NYQUIST_PAD = 8
NYQUIST_TAIL_TOL = 1e-14
#: Largest circulant of the slow part's lattice (a jump at the low end of the support, see
#: :func:`linkacq.spectra.lattice.split_low_jump`), in lattice spans: its lattice is 10–100×
#: coarser than the fast part's, so a longer circulant (less leakage of the jump) is cheap; 32
#: (measured: M1/M2 table cells' covariance_error 4–6e-4 σ²; 128: 2–5e-4 σ² for ~1.5× the
#: normals per trial, which dominate the sampler's cost).
SLOW_EMBEDDING_FACTOR = 32

__all__ = [
    "timmer_koenig",
    "JitterSampler",
    "window_mean_covariance",
    "sample_window_means",
    "spectrum_components",
]


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------
def _check_rng(rng: Any) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__} "
                         "(no global RNG is ever used: pass np.random.default_rng(seed))")
    return rng


def _positive(name: str, value: Any, unit: str) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a number: must be > 0 {unit}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"{name} = {x:g} {unit} is out of range: must be > 0 {unit} and finite")
    return x


def spectrum_components(spectrum: Spectrum) -> List[Spectrum]:
    """Independent components of ``spectrum`` (``SumSpectrum.parts``, recursively flattened)."""
    if not isinstance(spectrum, Spectrum):
        raise ValueError(f"spectrum must be a linkacq.spectra.Spectrum, got {spectrum!r}")
    if isinstance(spectrum, SumSpectrum):
        out: List[Spectrum] = []
        for p in spectrum.parts:
            out.extend(spectrum_components(p))
        return out
    return [spectrum]


# --------------------------------------------------------------------------------------------
# Timmer & König (seed Sec. 5.1)
# --------------------------------------------------------------------------------------------
def timmer_koenig(spectrum: Spectrum, n: int, dt: float, rng: np.random.Generator,
                  size: Any = (), pad: int = 2) -> np.ndarray:
    """Gaussian time series with one-sided PSD ``S₁`` by the Timmer & König (1995) method.

    A series of ``N >= pad·n`` samples (``N`` an FFT-friendly even length) is synthesised on the
    frequency grid ``f_k = k/(N dt)``, ``k = 0 … N/2``: every bin gets independent N(0, 1) real
    and imaginary parts (Gaussian amplitude, uniform phase) scaled so that its contribution to
    the series variance is the spectrum's power *in that bin*, ``P_k = ∫_bin S₁ df`` (bins
    ``[f_k − Δf/2, f_k + Δf/2]``, the DC bin ``[0, Δf/2]`` and the Nyquist bin
    ``[f_N − Δf/2, f_N]`` are real-valued).  Hence the expected series variance is exactly
    ``spectrum.variance(1/(2 dt))``, the power of the represented band; power above the Nyquist
    frequency is dropped (not aliased).  The first ``n`` samples are returned, so the periodicity
    of the FFT series (period ``N dt``) produces no wrap-around correlation within them.

    Parameters
    ----------
    spectrum : Spectrum
        One-sided, per-axis jitter PSD [µrad²/Hz].
    n : int
        Number of samples returned, ``>= 1``.
    dt : float
        Sampling step [s], ``> 0``.
    rng : numpy.random.Generator
        Source of randomness (the only one used).
    size : int or tuple of int, optional
        Leading batch shape (e.g. trials); default ``()``.
    pad : int, optional
        Oversize factor of the synthesised series, ``>= 1``; default 2.

    Returns
    -------
    ndarray, shape ``size + (n,)``
        Jitter [µrad], zero mean.
    """
    rng = _check_rng(rng)
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n = {n!r} is out of range: must be an integer >= 1")
    if isinstance(pad, bool) or int(pad) != pad or pad < 1:
        raise ValueError(f"pad = {pad!r} is out of range: must be an integer >= 1")
    n, pad = int(n), int(pad)
    dt = _positive("dt", dt, "s")
    size = (int(size),) if np.ndim(size) == 0 and size != () else tuple(int(s) for s in size)
    big = sfft.next_fast_len(max(2, pad * n), real=True)
    big += big % 2
    df = 1.0 / (big * dt)
    nf = big // 2 + 1
    edges = np.concatenate([[0.0], (np.arange(nf - 1) + 0.5) * df, [0.5 / dt]])
    power = np.diff(np.asarray(spectrum.variance(edges), dtype=float))
    power = np.maximum(power, 0.0)
    # interior bins: x_j gets sqrt(P)(a cos + b sin): X = (N/2) sqrt(P) (a − i b)
    amp = np.empty(nf)
    amp[1:-1] = 0.5 * big * np.sqrt(power[1:-1])
    amp[[0, -1]] = big * np.sqrt(power[[0, -1]])
    z = rng.standard_normal(size + (nf, 2))
    spec = amp * (z[..., 0] - 1j * z[..., 1])
    spec[..., 0] = amp[0] * z[..., 0, 0]
    spec[..., -1] = amp[-1] * z[..., -1, 0]
    return sfft.irfft(spec, n=big, axis=-1)[..., :n]


# --------------------------------------------------------------------------------------------
# interpolation kernel
# --------------------------------------------------------------------------------------------
def _kernel(u: np.ndarray, half_width: int, beta: float) -> np.ndarray:
    """Windowed sinc ``sinc(u) exp(β(sqrt(1 − (u/K)²) − 1))`` for ``|u| < K``, else 0."""
    x2 = (u / half_width) ** 2
    win = np.exp(beta * (np.sqrt(np.maximum(1.0 - x2, 0.0)) - 1.0))
    return np.where(x2 < 1.0, np.sinc(u) * win, 0.0)


#: Most lattice phases a row's polyphase weight table may have beyond its number of samples.
_MAX_GRID_PHASES = 4096


@functools.lru_cache(maxsize=4096)  # pure; the same few (K, β, band) recur for every sampler
def _kernel_error(half_width: int, beta: float, band: float) -> float:
    """``ε = max |E_t(f)|`` over offsets ``t/Δ ∈ [0, 1)`` and ``|f Δ| <= band`` (grid)."""
    u0 = np.linspace(0.0, 1.0, 33)[:-1]
    fr = np.linspace(0.0, band, 65)
    taps = np.arange(-half_width + 1, half_width + 1)
    d = u0[:, None] - taps[None, :]                              # t/Δ − j
    w = _kernel(d, half_width, beta)                             # (offsets, taps)
    ph = np.exp(-2j * np.pi * fr[:, None, None] * d[None, :, :])  # (f, offsets, taps)
    resp = np.einsum("ot,fot->fo", w, ph)
    return float(np.max(np.abs(resp - 1.0)))


# --------------------------------------------------------------------------------------------
# exact sampler
# --------------------------------------------------------------------------------------------
def _even_fast_len(m: int) -> int:
    """Smallest even FFT-friendly length ``>= m``."""
    m = sfft.next_fast_len(int(m))
    while m % 2:
        m = sfft.next_fast_len(m + 1)
    return m


def _bucket(n: int) -> int:
    """``n`` rounded up to ``{8..15} · 2^p`` (at most 1/8 waste; few distinct embeddings)."""
    n = max(int(n), 16)
    p = max(0, n.bit_length() - 4)
    return -(-n // (1 << p)) << p


def _bucket_array(n: np.ndarray) -> np.ndarray:
    """Vectorised :func:`_bucket`."""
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
        self.tol = _positive("tol", tol, "")
        q = _positive("oversampling", oversampling, "")
        if q <= 2.0:
            raise ValueError(f"oversampling = {q:g} is out of range: must be > 2")
        self.embedding_tol = _positive("embedding_tol", embedding_tol, "")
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
        self.embedding_error = 0.0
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
        self._nyq: Dict[str, Any] | None = None
        self._nyq_plans: Dict[int, Tuple[int, int, np.ndarray]] = {}
        self.tail_error = 0.0
        if band:
            f_max = max(c.f_max for c in band)
            step = 1.0 / (q * f_max)
            if dt_hint is not None:
                dt_hint = _positive("dt_hint", dt_hint, "s")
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
                eps = _kernel_error(k, self._beta_coef * k, band_frac)
                if 2.0 * eps + eps * eps <= self.tol or k == 64:
                    break
            self.half_width = k
            self._beta = self._beta_coef * k
            self._nyq = self._nyquist_setup(band, step)
            self.interpolation_error = 2.0 * eps + eps * eps
            u0 = np.linspace(0.0, 1.0, 65)[:-1, None] - np.arange(-k + 1, k + 1)
            self.lebesgue_constant = float(np.max(np.sum(np.abs(_kernel(u0, k, self._beta)), axis=1)))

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
        from .spectra.lattice import SumLatticeAutocovariance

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

    # -- BLWGN: i.i.d. Nyquist samples, sinc-interpolated to the lattice ----------------------
    def _nyquist_setup(self, band: List[Spectrum], step: float) -> Dict[str, Any] | None:
        """Parameters of the Nyquist construction, or ``None`` where it does not apply.

        Applies when every band-limited component is a BLWGN of one cut-off ``f_c`` and the
        lattice step is ``Δ = Δ_N / p`` for an integer ``p >= 2`` (``Δ_N = 1/(2 f_c)``).
        """
        if not all(isinstance(c, BLWGN) for c in band):
            return None
        f_c = band[0].f_cut
        if any(c.f_cut != f_c for c in band):
            return None
        p = 1.0 / (2.0 * f_c * step)
        if abs(p - round(p)) > 1e-9 * p or round(p) < 2:
            return None
        return {"p": int(round(p)), "pad": NYQUIST_PAD, "sigma": math.sqrt(self.variance
                - sum(s * s for s, _ in self._ou)), "tails": {}}

    def _nyquist_tail(self, n_pts: int) -> np.ndarray:
        """Low-rank factor ``U`` (rows ``k = 0 … n_pts−1``) of the one-sided tail covariance.

        The sources beyond the drawn ones, ``ξ_{−P−n}``, ``n >= 1``, contribute at lattice point
        ``k`` (Nyquist position ``x = P + k/p`` from the first missing source)
        ``Σ_n ξ sinc(x + n)``, whose covariance (σ = 1) is
        ``sin(πx) sin(πy)/π² · Σ_{n>=1} 1/((x+n)(y+n)) = sin(πx) sin(πy)/π² · (ψ(1+x) − ψ(1+y))/(x − y)``
        (``ψ'(1+x)`` on the diagonal).  Pivoted Cholesky until the largest residual variance is
        <= ``NYQUIST_TAIL_TOL``: the neglected part is a PSD matrix whose entries are at most that.
        The factor depends on ``n_pts`` only (never on which rows were drawn before), so the
        random streams are the same in every process (reproducibility contract).
        """
        nyq = self._nyq
        n_pts = int(n_pts)
        if n_pts in nyq["tails"]:
            return nyq["tails"][n_pts]
        p, pad = nyq["p"], nyq["pad"]
        k = np.arange(n_pts)
        x = pad + k / p
        # sin(πx) from the integer phase: exactly 0 on the Nyquist points
        s = np.sin(np.pi * (k % p) / p) * np.where(((k // p) + pad) % 2, -1.0, 1.0) / np.pi
        psi = special.psi(1.0 + x)
        res = s * s * special.polygamma(1, 1.0 + x)
        cols: List[np.ndarray] = []
        u = np.zeros((n_pts, 0))
        while res.max() > NYQUIST_TAIL_TOL and len(cols) < 200:
            j = int(np.argmax(res))
            with np.errstate(invalid="ignore", divide="ignore"):
                h = (psi - psi[j]) / (x - x[j])
            h[j] = float(special.polygamma(1, 1.0 + x[j]))
            col = (s * s[j] * h - u @ u[j]) / math.sqrt(res[j])
            cols.append(col)
            u = np.column_stack(cols)
            res = res - col * col
            res[j] = 0.0
        nyq["tails"][n_pts] = u
        # two independent tails; recorded as the lattice covariance error (embedding_error)
        self.tail_error = max(self.tail_error, 2.0 * float(max(res.max(), 0.0)))
        self.embedding_error = max(self.embedding_error, self.tail_error)
        return u

    def _nyquist_plan(self, n_c: int) -> Tuple[int, int, np.ndarray]:
        """``(N, L, Ĝ)`` for lattice rows of ``n_c`` points: sources ``ξ_i``, ``i = −P … N+P``,
        FFT length ``L`` and the transforms of the sinc kernels of the phases ``r = 1 … p−1``."""
        if n_c in self._nyq_plans:
            return self._nyq_plans[n_c]
        p, pad = self._nyq["p"], self._nyq["pad"]
        n = -(-(n_c - 1) // p)                             # Nyquist span of the row
        n_src = n + 2 * pad + 1
        d0, d1 = n + 2 * pad, n + pad                      # kernel lags d = c − a ∈ [−d0, d1]
        # only outputs whose lags c − a stay in [−d0, d1] are read: no wrap-around there
        length = sfft.next_fast_len(max(n_src, d0 + d1 + 1), real=True)
        d = np.arange(-d0, d1 + 1)
        ker = np.zeros((p - 1, length))
        for r in range(1, p):
            ker[r - 1, :d.size] = np.sinc(d + r / p)
        g_hat = sfft.rfft(ker, axis=-1)
        u = self._nyquist_tail(p * n + 1)
        # tail factors of the points of phase r >= 1, k = p j + r, j = 0 … n (phase 0: none)
        k = p * np.arange(n + 1)[None, :] + np.arange(1, p)[:, None]          # (p−1, n+1)
        tails = np.stack([np.concatenate([u[np.minimum(kr, p * n)].T, u[np.maximum(p * n - kr, 0)].T])
                          for kr in k])                                        # (p−1, 2 rank, n+1)
        out = (n, length, g_hat, tails)
        self._nyq_plans[n_c] = out
        return out

    def _coarse_nyquist(self, n_rows: int, n_c: int, rng: np.random.Generator,
                        out: np.ndarray | None = None, phase_major: bool = False) -> np.ndarray:
        """``(n_rows, n_c)`` lattice samples of a BLWGN from i.i.d. Nyquist samples.

        ``x(t) = Σ_i ξ_i sinc(t/Δ_N − i)`` with i.i.d. ``ξ_i ~ N(0, σ²)`` is exactly the BLWGN
        (Shannon; the Nyquist samples of a flat band are uncorrelated).  Lattice point ``k`` sits
        at ``k/p`` Nyquist steps: phase 0 is a source itself, phases ``r >= 1`` are the linear
        convolution of the drawn sources (``i = −P … N+P``) with ``sinc(· + r/p)`` (one real FFT
        per row and phase, no truncation), plus the sources beyond both ends drawn through
        their rank-r tail factor (:meth:`_nyquist_tail`).  Normals per row: ``n_c/p + 2P + 1 + 2r``.
        """
        p, pad, sigma = self._nyq["p"], self._nyq["pad"], self._nyq["sigma"]
        n, length, g_hat, tails = self._nyquist_plan(n_c)
        n_src = n + 2 * pad + 1
        z = rng.standard_normal((n_rows, n_src + tails.shape[1]))
        z *= sigma
        xi = z[:, :n_src]
        if out is None:
            out = np.empty((n_rows, p * (n + 1)))
        # natural order (k = p j + r) or phase planes (r (n+1) + j: contiguous writes)
        full = (out.reshape(n_rows, p, n + 1).transpose(0, 2, 1) if phase_major
                else out.reshape(n_rows, n + 1, p))
        full[:, :, 0] = xi[:, pad:pad + n + 1]
        d0 = n + 2 * pad
        chunk = max(1, (1 << 17) // length)            # rows per FFT pass: ~2 MB, in cache
        for a in range(0, n_rows, chunk):
            e = min(n_rows, a + chunk)
            xi_hat = sfft.rfft(xi[a:e], n=length, axis=-1, workers=1)
            for r in range(1, p):
                y = xi_hat * g_hat[r - 1] if r < p - 1 else np.multiply(xi_hat, g_hat[r - 1], out=xi_hat)
                conv = sfft.irfft(y, n=length, axis=-1, workers=1, overwrite_x=True)
                # + sources i < −P and i > N + P (tail factor)
                blk = full[a:e, :, r]
                blk[:] = conv[:, d0 + pad:d0 + pad + n + 1]
                blk += z[a:e, n_src:] @ tails[r - 1]
        return out[:, :n_c]

    def _nyquist_lattice_cov(self, n_c: int) -> np.ndarray:
        """Covariance [µrad²] of the ``n_c`` lattice values that :meth:`_coarse_nyquist` realises."""
        p, pad, sigma = self._nyq["p"], self._nyq["pad"], self._nyq["sigma"]
        n = self._nyquist_plan(n_c)[0]
        u = self._nyquist_tail(p * n + 1)
        k = np.arange(n_c)
        a = np.sinc(k[:, None] / p - np.arange(-pad, n + pad + 1)[None, :])
        a[k % p == 0] = 0.0
        a[k % p == 0, pad + k[k % p == 0] // p] = 1.0      # phase 0: the source itself
        ul, ur = u[k], u[p * n - k]
        return sigma * sigma * (a @ a.T + ul @ ul.T + ur @ ur.T)

    def _coarse(self, n_rows: int, n_c: int, rng: np.random.Generator) -> np.ndarray:
        """``(n_rows, n_c)`` exact lattice samples (two rows per complex FFT)."""
        if self._nyq is not None:
            return self._coarse_nyquist(n_rows, n_c, rng)
        amp, neg = self._embedding(n_c)
        self.embedding_error = max(self.embedding_error, neg)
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
        sizes = np.array([_bucket(x) for x in need]) if need.size < 64 else _bucket_array(need)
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
                out[off] = self._interp_direct(coarse[~on], base[off], u[off])
            if on.any():
                g_rows = rows[on]
                out[g_rows] = self._interp_polyphase(coarse[on], base[g_rows, 0],
                                                     u[g_rows, 0], t[g_rows], grid[1])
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
        if n_ph > max(t.shape[1], _MAX_GRID_PHASES):
            # a lattice step of many hints (jitter far slower than the sampling, f_cut 1e-9 Hz:
            # 1e9 phases): a table of n_ph phases per row would outweigh 2K weights per sample
            return None
        i = np.rint((t - t[:, :1]) / g)
        # offsets within 1e-10 lattice steps of the grid (float round-off of the times):
        # the kernel is evaluated at the row's grid phase, an error far below ``tol``
        on = np.all(np.abs((s - s[:, :1]) - i * (g / self.step)) <= 1e-10, axis=1)
        return (on, n_ph) if on.any() else None

    def _interp_polyphase(self, coarse: np.ndarray, base0: np.ndarray, u0: np.ndarray,
                          t: np.ndarray, n_ph: int) -> np.ndarray:
        """Kernel interpolation for grid rows: one weight table of ``n_ph`` phases per row.

        Sample ``i`` of a row is at lattice position ``s_0 + i/n_ph``: phase ``p = i mod n_ph``
        (offset ``frac(u_0 + p/n_ph)``) and lattice step ``m = i // n_ph`` from the first
        sample.  Samples with the same ``m`` share one window of ``2K + 1`` lattice values
        (one more than the taps, for the phases that wrap past the next lattice point), so
        the work is a batched (windows × 2K+1) @ (2K+1 × n_ph) product per row: ~2K
        multiply-adds per sample and only one gathered window per lattice step, with no
        (batch, n, 2K) temporaries.
        """
        k_half = self.half_width
        rows, n = t.shape
        g = self._grid_unit
        i = np.rint((t - t[:, :1]) / g).astype(np.int64)
        p = i % n_ph
        m = i // n_ph
        # phase offsets and whether they wrap past the next lattice point (integers: exact)
        up = u0[:, None] + np.arange(n_ph) / n_ph           # (rows, n_ph) in [0, 2)
        shift = (up >= 1.0).astype(np.int64)
        up = up - shift
        taps = np.arange(-k_half + 1, k_half + 1)
        w = _kernel(up[:, :, None] - taps, k_half, self._beta)   # (rows, n_ph, 2K)
        w_ext = np.zeros((rows, 2 * k_half + 1, n_ph))
        r_idx = np.arange(rows)[:, None, None]
        cols = taps[None, None, :] + k_half - 1 + shift[:, :, None]       # 0 .. 2K
        w_ext[r_idx, cols, np.arange(n_ph)[None, :, None]] = w
        # distinct lattice steps per row -> window slots
        new = np.ones((rows, n), bool)
        new[:, 1:] = m[:, 1:] != m[:, :-1]
        slot = np.cumsum(new, axis=1) - 1
        n_slots = int(slot[:, -1].max()) + 1
        mvals = np.zeros((rows, n_slots), np.int64)
        mvals[:] = m[:, -1:]                                # padding: repeat the last step
        rr, cc = np.nonzero(new)
        mvals[rr, slot[rr, cc]] = m[rr, cc]
        start = base0[:, None] + mvals - k_half + 1         # window start in the row's lattice
        win = np.lib.stride_tricks.sliding_window_view(coarse, 2 * k_half + 1, axis=1)
        out = np.empty((rows, n))
        chunk = max(1, (1 << 20) // max(1, n_slots * (2 * k_half + 1)))   # ≈ 8 MB gathers
        for r0 in range(0, rows, chunk):
            r1 = min(rows, r0 + chunk)
            vals = win[np.arange(r0, r1)[:, None], start[r0:r1]]          # (c, slots, 2K+1)
            y = np.matmul(vals, w_ext[r0:r1])                              # (c, slots, n_ph)
            flat = (slot[r0:r1] * n_ph + p[r0:r1]) + (np.arange(r1 - r0) * (n_slots * n_ph))[:, None]
            out[r0:r1] = y.reshape(-1)[flat]
        return out

    def _interp_direct(self, coarse: np.ndarray, base: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Kernel interpolation evaluating the 2K weights of every sample (any times)."""
        k_half = self.half_width
        taps = np.arange(-k_half + 1, k_half + 1)
        sign = 1.0 - 2.0 * (taps & 1)
        out = np.empty(u.shape)
        rows = max(1, (1 << 21) // max(1, u.shape[1] * taps.size))   # ≈ 16 MB per temporary
        for r0 in range(0, u.shape[0], rows):
            r1 = min(u.shape[0], r0 + rows)
            uu = u[r0:r1, :, None]
            d = uu - taps                                # (rows, n, 2K): distance in steps
            win = np.exp(self._beta * (np.sqrt(np.maximum(1.0 - (d / k_half) ** 2, 0.0)) - 1.0))
            # sinc(u − k) = (−1)^k sin(πu) / (π(u − k)); one sine per sample
            with np.errstate(invalid="ignore", divide="ignore"):
                w = (np.sin(np.pi * uu) * sign) / (np.pi * d)
            w[d == 0.0] = 1.0
            w *= win
            idx = base[r0:r1, :, None] + taps
            vals = np.take_along_axis(coarse[r0:r1], idx.reshape(r1 - r0, -1), axis=1)
            out[r0:r1] = np.einsum("rnk,rnk->rn", w, vals.reshape(w.shape))
        return out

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
        rng = _check_rng(rng)
        n = np.asarray(n, np.int64)
        sizes = _bucket_array(n)
        groups = []
        total = 0
        for n_c in np.unique(sizes):
            rows = np.flatnonzero(sizes == n_c)
            stride = self._nyq["p"] * (self._nyquist_plan(int(n_c))[0] + 1)
            groups.append((int(n_c), rows, stride, total))
            total += rows.size * stride
        flat = np.empty(total)
        start = np.zeros(n.size, np.int64)
        plane = np.zeros(n.size, np.int64)
        for n_c, rows, stride, off in groups:
            block = flat[off:off + rows.size * stride].reshape(rows.size, stride)
            self._coarse_nyquist(rows.size, n_c, rng, out=block, phase_major=by_phase)
            start[rows] = off + stride * np.arange(rows.size)
            plane[rows] = stride // self._nyq["p"]
        return flat, start, plane

    @property
    def lattice_phases(self) -> int:
        """``p = Δ_N/Δ`` of the Nyquist lattice (1 without it)."""
        return self._nyq["p"] if self._nyq is not None else 1

    def kernel_weights(self, frac: Any) -> np.ndarray:
        """Interpolation weights ``h(φ − j)`` for taps ``j = −K+1 … K`` (last axis) at lattice
        offsets ``φ ∈ [0, 1)`` (any shape)."""
        k = self.half_width
        taps = np.arange(-k + 1, k + 1)
        return _kernel(np.asarray(frac, float)[..., None] - taps, k, self._beta)

    # -- OU part -------------------------------------------------------------------------------
    @staticmethod
    def _ou_path(t: np.ndarray, sigma: float, rate: float, rng: np.random.Generator) -> np.ndarray:
        z = rng.standard_normal(t.shape)
        step = np.diff(t, axis=1)
        out = np.empty_like(t)
        out[:, 0] = sigma * z[:, 0]
        if t.shape[1] == 1:
            return out
        # Columns whose step is the same in every row (the Monte Carlo's blocks of constant
        # dt) form runs of a time-invariant AR(1) recursion: scipy.signal.lfilter does each run
        # in C for all rows at once; the few other columns (gaps between blocks) take one
        # explicit step each.  Steps equal to the run's step up to the round-off of the times
        # themselves (start + i dt at |t| up to ~1e4 s) count as equal: the covariance error of
        # one step is <= rate · |δh| · σ², ~1e-10 σ² in the worst case (below the sampler's tol).
        h0 = step[0, 0]
        slack = max(1e-9 * abs(h0), 16.0 * np.finfo(float).eps * float(np.max(np.abs(t))))
        regular = np.all(np.abs(step - h0) <= slack, axis=0) if h0 > 0 else \
            np.zeros(step.shape[1], bool)
        if regular.sum() < 8:
            rho = np.exp(-rate * step)
            kick = sigma * np.sqrt(-np.expm1(-2.0 * rate * step)) * z[:, 1:]
            for i in range(1, t.shape[1]):
                out[:, i] = rho[:, i - 1] * out[:, i - 1] + kick[:, i - 1]
            return out
        from scipy.signal import lfilter

        rho0 = math.exp(-rate * h0)
        kick0 = sigma * math.sqrt(-math.expm1(-2.0 * rate * h0))

        def one(c):                                         # explicit step over column c
            rho = np.exp(-rate * step[:, c])
            kick = sigma * np.sqrt(-np.expm1(-2.0 * rate * step[:, c])) * z[:, c + 1]
            out[:, c + 1] = rho * out[:, c] + kick

        edges = np.flatnonzero(np.diff(np.concatenate([[False], regular, [False]]).astype(np.int8)))
        i = 0                                               # last computed column of out
        for a, b in zip(edges[::2], edges[1::2]):           # regular step columns [a, b)
            for c in range(i, a):
                one(c)
            out[:, a + 1:b + 1] = lfilter([1.0], [1.0, -rho0], kick0 * z[:, a + 1:b + 1], axis=1,
                                          zi=(rho0 * out[:, a])[:, None])[0]
            i = b
        for c in range(i, step.shape[1]):
            one(c)
        return out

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
        rng = _check_rng(rng)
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
            out += self._ou_path(t, sigma, rate, rng)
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
        n_c = _bucket(int(j0[-1] - lo) + k_half + 2)      # the lattice sample() uses
        if self._nyq is not None:
            toep = self._nyquist_lattice_cov(n_c)
        else:
            amp, neg = self._embedding(n_c)
            self.embedding_error = max(self.embedding_error, neg)
            lag_cov = sfft.ifft(amp ** 2 * amp.size).real[:n_c]      # realised c_k after clipping
            toep = lag_cov[np.abs(np.arange(n_c)[:, None] - np.arange(n_c)[None, :])]
            for child in self._children:
                toep = toep + child.implied_covariance((lo + np.arange(n_c)) * self.step)
        taps = np.arange(-k_half + 1, k_half + 1)
        idx = (j0 - lo)[:, None] + taps[None, :]
        wts = _kernel(s[:, None] - (j0[:, None] + taps[None, :]), k_half, self._beta)
        weights = np.zeros((t.size, n_c))
        np.add.at(weights, (np.repeat(np.arange(t.size), taps.size), idx.ravel()), wts.ravel())
        return cov + weights @ toep @ weights.T


# --------------------------------------------------------------------------------------------
# window means (LIM)
# --------------------------------------------------------------------------------------------
def _e2(x: np.ndarray) -> np.ndarray:
    """``e^{−x} − 1 + x`` accurate for all x >= 0."""
    small = x < 0.1
    xs = np.where(small, x, 0.0)
    series = xs * xs * (0.5 - xs * (1 / 6 - xs * (1 / 24 - xs * (1 / 120 - xs * (1 / 720 - xs / 5040)))))
    return np.where(small, series, x + np.expm1(-np.where(small, 1.0, x)))


def _wmc_lorentzian(sp: Lorentzian, w: float, lag: np.ndarray) -> np.ndarray:
    # D(τ) = σ²/a² E(aτ), E(x) = e^{−x} − 1 + x, a = 2π f_r
    var = float(sp.variance())
    a = 2.0 * math.pi * sp.f_rolloff
    aw = a * w
    near = var / aw**2 * (_e2(a * (lag + w)) - 2.0 * _e2(a * lag) + _e2(a * np.abs(lag - w)))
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
    w = _positive("window", window, "s")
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
    rng = _check_rng(rng)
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
