"""Beam-jitter spectra: PSD shapes, variances and autocorrelations.

Conventions (see ``docs/conventions.md``)
------------------------------------
* Units: frequency in Hz, time in s, PSD in µrad²/Hz, LSD in µrad/√Hz, angles in µrad.
* Every spectrum is stored and returned **one-sided** and **per axis**:
  ``σ² = ∫₀^∞ S₁(f) df``.  Constructors say which sidedness their level is given in:
  ``sided="two"`` (the seed paper's levels, ``S₁ = 2 S_two``) or ``sided="one"``.
  With that convention the paper's RMS ``σ = sqrt(2 ∫₀^f PSD df)`` (Eq. 15) is
  ``Spectrum.rms(f)`` of a spectrum built with ``sided="two"``.
* Autocovariance by the Wiener–Khinchin theorem (paper Eq. 9, written there for a two-sided
  PSD over (−∞, ∞)), in its one-sided form::

      C(τ) = ∫₀^∞ S₁(f) cos(2π f τ) df,      ρ(τ) = C(τ) / C(0).

* 2-dof jitter is two independent axes with the same spectrum: the total RMS is √2 times the
  per-axis RMS (``rms(..., dof=2)``).

Shapes
------
:class:`BLWGN`, :class:`Lorentzian` (the paper's "1/f² noise with roll-off"),
:class:`PowerLaw`, :class:`TabulatedSpectrum` (e.g. from :func:`load_psd_csv`) and
:class:`SumSpectrum` (``a + b``).  Closed forms are used where they exist; otherwise the
autocovariance is computed by an exact (Filon-type) cosine integration of a piecewise-linear
approximation of the PSD whose pointwise relative error is below ``1e-6``, so that
``|C_num(τ) − C(τ)| < 1e-6·C(0)`` for *every* τ (the error bound does not grow with τ).
At the lags ``kΔ`` of a lattice, :mod:`linkacq.spectra.lattice` computes the same by one DCT
with its own computed bound (the jitter sampler's embedding needs ~10⁵ lags).
"""

from __future__ import annotations

from .base import LINEAR_RTOL, SIDED_CHOICES, Spectrum, TABLE_F_MAX, TABLE_F_MIN, _FILON_BLOCK, _LSD_UNIT, _PSD_UNIT, _check_freq_array, _check_scalar, _check_sided, _check_tau, _filon_cosine, _fmt, _geometric_pieces, _out, _side_factor  # noqa: F401,E501
from .shapes import BLWGN, Lorentzian, PowerLaw, SumSpectrum  # noqa: F401,E501
from .table import TabulatedSpectrum, _NUMBER, load_psd_csv, parse_psd_csv  # noqa: F401,E501
from .window import WindowMeanSpectrum, window_mean_spectrum  # noqa: F401,E501

__all__ = [
    "BLWGN",
    "SIDED_CHOICES",
    "Lorentzian",
    "PowerLaw",
    "Spectrum",
    "SumSpectrum",
    "TabulatedSpectrum",
    "WindowMeanSpectrum",
    "load_psd_csv",
    "parse_psd_csv",
    "window_mean_spectrum",
]
