"""Gaussian beam-jitter time series with a given spectrum.

Two families of generators, both threading an explicit :class:`numpy.random.Generator`
(no global RNG state anywhere):

* :func:`timmer_koenig` — the seed's method (Sec. 5.1, Timmer & König 1995): Gaussian random
  amplitude and phase in every frequency bin of a regular grid, inverse real FFT.  A whole,
  uniformly sampled series; used by the whole-scan reference simulator and Fig. 6
  (:mod:`linkacq.noise.whole_series`).
* :class:`JitterSampler` — *exact* joint samples of ONE continuous stationary Gaussian process
  at arbitrary (sorted) times, at a cost driven by the number of requested samples, not by the
  time span in between.  This is what the fast, passage-local Monte Carlo needs: short blocks
  around each passage of the beam near the target, separated by gaps of up to hundreds of
  seconds, whose cross-block correlations (Sec. 4.1) must be those of the continuous process.
  The spectrum's independent components are sampled independently and summed:

  - Lorentzian components are Ornstein–Uhlenbeck paths, exact by their Markov recursion
    (:mod:`linkacq.noise.ou`);
  - band-limited components (finite ``f_max``) are drawn on a coarse lattice, by circulant
    embedding of the lattice covariance or, for BLWGN, from i.i.d. Nyquist samples
    (:mod:`linkacq.noise.nyquist`), and interpolated to the requested times by a windowed-sinc
    kernel with a measured error bound (:mod:`linkacq.noise.sampler`, whose docstring gives
    the method and its error bounds: ``covariance_error`` sums them, in units of σ²).

and, for the LIM detection model (means of the radial jitter over integration windows):

* :func:`window_mean_covariance` — exact covariance of two window means,
* :func:`sample_window_means` — exact joint samples of window means
  (both in :mod:`linkacq.noise.window_means`),
* :mod:`linkacq.noise.lim` — the engine's LIM path: joint window means without a per-trial
  Cholesky (the window-filtered process on the lattice, the (x, ∫x) chain for Lorentzians).

Units: time s, frequency Hz, jitter µrad, PSD µrad²/Hz (one-sided, see ``docs/conventions.md``).

Modules: ``common`` (input checks, :func:`spectrum_components`), ``whole_series``, ``ou``,
``nyquist``, ``sampler``, ``window_means``, ``lim``.
"""

from __future__ import annotations

from . import lim
from .common import spectrum_components
from .nyquist import NYQUIST_PAD, NYQUIST_TAIL_TOL
from .sampler import SLOW_EMBEDDING_FACTOR, JitterSampler
from .whole_series import timmer_koenig
from .window_means import sample_window_means, window_mean_covariance

__all__ = [
    "timmer_koenig",
    "JitterSampler",
    "window_mean_covariance",
    "sample_window_means",
    "spectrum_components",
    "NYQUIST_PAD",
    "NYQUIST_TAIL_TOL",
    "SLOW_EMBEDDING_FACTOR",
    "lim",
]
