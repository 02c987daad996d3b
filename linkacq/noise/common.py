"""Input checks and the component split shared by the jitter samplers of :mod:`linkacq.noise`."""

from __future__ import annotations

import math
from typing import Any, List

import numpy as np

from ..spectra import Spectrum, SumSpectrum

__all__ = ["check_rng", "exp_residual", "positive", "spectrum_components"]


def check_rng(rng: Any) -> np.random.Generator:
    """``rng`` if it is a :class:`numpy.random.Generator`, else ``ValueError`` (no global RNG)."""
    if not isinstance(rng, np.random.Generator):
        raise ValueError(f"rng must be a numpy.random.Generator, got {type(rng).__name__} "
                         "(no global RNG is ever used: pass np.random.default_rng(seed))")
    return rng


def positive(name: str, value: Any, unit: str) -> float:
    """``value`` as a finite float ``> 0``, else a one-line ``ValueError`` naming ``name``."""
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


def exp_residual(x: np.ndarray) -> np.ndarray:
    """``E(x) = e^{−x} − 1 + x`` accurate for all x >= 0 (series below 0.1: the direct form
    cancels).  The double integral of an OU covariance (window means, the LIM's (x, ∫x) chain)."""
    small = x < 0.1
    xs = np.where(small, x, 0.0)
    series = xs * xs * (0.5 - xs * (1 / 6 - xs * (1 / 24 - xs * (1 / 120 - xs * (1 / 720 - xs / 5040)))))
    return np.where(small, series, x + np.expm1(-np.where(small, 1.0, x)))
