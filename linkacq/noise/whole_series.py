"""The seed's whole-series generator (Sec. 5.1, Timmer & König 1995).

Gaussian random amplitude and phase in every frequency bin of a regular grid, inverse real FFT:
a whole, uniformly sampled series, used by the whole-scan reference simulator
(:mod:`linkacq.reference`), Fig. 6 and the dashboard's geometry view.  Units: time s, frequency
Hz, jitter µrad, PSD µrad²/Hz (one-sided, see ``docs/conventions.md``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import fft as sfft

from ..spectra import Spectrum
from .common import check_rng, positive

__all__ = ["timmer_koenig"]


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
    rng = check_rng(rng)
    if isinstance(n, bool) or int(n) != n or n < 1:
        raise ValueError(f"n = {n!r} is out of range: must be an integer >= 1")
    if isinstance(pad, bool) or int(pad) != pad or pad < 1:
        raise ValueError(f"pad = {pad!r} is out of range: must be an integer >= 1")
    n, pad = int(n), int(pad)
    dt = positive("dt", dt, "s")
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
