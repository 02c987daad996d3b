"""Closed-form jitter spectra: band-limited white (BLWGN), Lorentzian, power law, sums (see
:mod:`linkacq.spectra`)."""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Any

import numpy as np
from scipy import special

from .base import (
    LINEAR_RTOL, Spectrum, _LSD_UNIT, _check_freq_array, _check_scalar, _check_sided,
    _check_tau, _fmt, _geometric_pieces, _out, _side_factor,
)

# --------------------------------------------------------------------------------------------
# shapes
# --------------------------------------------------------------------------------------------
class BLWGN(Spectrum):
    """Band-limited white Gaussian noise: flat from 0 to ``f_cut``, zero above.

    ``S₁(f) = k·lsd²`` for ``0 <= f <= f_cut`` (k = 2 for ``sided="two"``, 1 for ``"one"``),
    so ``σ² = k·lsd²·f_cut`` and ``ρ(τ) = sinc(2 f_cut τ)`` (numpy ``sinc(x) = sin πx/(πx)``).

    Paper check (Sec. 5.4): ``BLWGN(150, 0.8).rms(dof=2)`` and ``BLWGN(300, 0.4).rms()`` are both
    ≈ 268 µrad ≈ 2 R_d = 270 µrad.

    Parameters
    ----------
    lsd : float
        Linear spectral density [µrad/√Hz], ``>= 0``, in the stated sidedness.
    f_cut : float
        Cut-off frequency [Hz], ``> 0``.
    sided : {"two", "one"}, optional
        Sidedness of ``lsd``; default ``"two"`` (the paper's levels).
    """

    shape = "blwgn"

    def __init__(self, lsd: float, f_cut: float, sided: str = "two") -> None:
        self._lsd = _check_scalar("lsd", lsd, _LSD_UNIT, lower=0.0, lower_open=False)
        self._f_cut = _check_scalar("f_cut", f_cut, "Hz", lower=0.0)
        self._sided = _check_sided(sided)
        self._s0 = _side_factor(sided) * self._lsd**2

    lsd = property(lambda self: self._lsd, doc="Linear spectral density [µrad/√Hz] (stated sidedness).")
    f_cut = property(lambda self: self._f_cut, doc="Cut-off frequency [Hz].")
    sided = property(lambda self: self._sided, doc="Sidedness of ``lsd``.")

    @property
    def f_max(self) -> float:
        return self._f_cut

    @property
    def tau_wn(self) -> float:
        """The paper's correlation width ``τ_wn = 1/(2 f_cut)`` [s] (Sec. 4.2): first zero of ρ."""
        return 0.5 / self._f_cut

    def psd(self, f: Any) -> Any:
        f = np.abs(np.asarray(f, dtype=float))
        return _out(np.where(f <= self._f_cut, self._s0, 0.0))

    def variance(self, f_max: Any = np.inf) -> Any:
        fm = _check_freq_array("f_max", f_max)
        return _out(self._s0 * np.minimum(fm, self._f_cut))

    def autocovariance_cost(self) -> float:
        return 1.0  # closed form

    def autocovariance(self, tau: Any) -> Any:
        t = _check_tau(tau)
        return _out(self._s0 * self._f_cut * np.sinc(2.0 * self._f_cut * t))

    def _pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        s = np.array([self._s0])
        return np.array([0.0]), np.array([self._f_cut]), s, s

    def _params(self) -> dict[str, Any]:
        return {"lsd": self._lsd, "f_cut": self._f_cut, "sided": self._sided}

    def _scaled(self, k: float) -> BLWGN:
        return BLWGN(self._lsd * k, self._f_cut, self._sided)


class Lorentzian(Spectrum):
    """"1/f² noise with roll-off ``f_r``": ``S₁(f) = S₁(0) / (1 + (f/f_r)²)``.

    ``S₁(0) = k·lsd²`` (k = 2 for ``sided="two"``), ``σ² = S₁(0)·f_r·π/2``, and the normalised
    autocorrelation is ``ρ(τ) = exp(−2π f_r |τ|)`` (paper Eq. 10).  The paper prints the shape as
    ``1/(1 + f/f_r)²``, which does not give Eq. 10; that is a typo (docs/conventions.md) and the
    Lorentzian is what is implemented.  ``f_max`` is ``inf``; use :meth:`bandwidth`.

    Parameters
    ----------
    lsd : float
        Square root of the plateau PSD ``S(0)`` [µrad/√Hz], ``>= 0``, in the stated sidedness.
    f_rolloff : float
        Roll-off frequency ``f_r`` [Hz], ``> 0``.
    sided : {"two", "one"}, optional
        Sidedness of ``lsd``; default ``"two"``.
    """

    shape = "lorentzian"

    def __init__(self, lsd: float, f_rolloff: float, sided: str = "two") -> None:
        self._lsd = _check_scalar("lsd", lsd, _LSD_UNIT, lower=0.0, lower_open=False)
        self._fr = _check_scalar("f_rolloff", f_rolloff, "Hz", lower=0.0)
        self._sided = _check_sided(sided)
        self._s0 = _side_factor(sided) * self._lsd**2

    lsd = property(lambda self: self._lsd, doc="Plateau LSD [µrad/√Hz] (stated sidedness).")
    f_rolloff = property(lambda self: self._fr, doc="Roll-off frequency [Hz].")
    sided = property(lambda self: self._sided, doc="Sidedness of ``lsd``.")

    @property
    def f_max(self) -> float:
        return math.inf

    def psd(self, f: Any) -> Any:
        f = np.asarray(f, dtype=float)
        return _out(self._s0 / (1.0 + (f / self._fr) ** 2))

    def variance(self, f_max: Any = np.inf) -> Any:
        fm = _check_freq_array("f_max", f_max)
        return _out(self._s0 * self._fr * np.arctan(fm / self._fr))

    def autocovariance_cost(self) -> float:
        return 1.0  # closed form

    def autocovariance(self, tau: Any) -> Any:
        t = _check_tau(tau)
        # Eq. 10 times C(0) = S₁(0) f_r π/2
        return _out(self._s0 * self._fr * 0.5 * np.pi * np.exp(-2.0 * np.pi * self._fr * t))

    def bandwidth(self, fraction: float = 1.0 - 1e-6) -> float:
        fraction = _check_scalar("fraction", fraction, "", lower=0.0)
        if fraction > 1.0:
            raise ValueError(f"fraction = {_fmt(fraction)} is out of range: must be in (0, 1]")
        if fraction == 1.0:
            return math.inf
        return self._fr * math.tan(0.5 * math.pi * fraction)

    def correlation_width(self, level: float = float(np.exp(-1.0))) -> float:
        level = _check_scalar("level", level, "", lower=0.0, lower_open=False)
        if level >= 1.0:
            raise ValueError(f"level = {_fmt(level)} is out of range: must be in [0, 1)")
        if level == 0.0:
            return math.inf
        return -math.log(level) / (2.0 * math.pi * self._fr)

    def _params(self) -> dict[str, Any]:
        return {"lsd": self._lsd, "f_rolloff": self._fr, "sided": self._sided}

    def _scaled(self, k: float) -> Lorentzian:
        return Lorentzian(self._lsd * k, self._fr, self._sided)


class PowerLaw(Spectrum):
    """Band-limited power law with a flat low-frequency plateau.

    In the stated sidedness::

        S(f) = lsd² (f_low/f_ref)^(−exponent)   for 0 <= f < f_low      (plateau)
        S(f) = lsd² (f/f_ref)^(−exponent)       for f_low <= f <= f_high
        S(f) = 0                                for f > f_high

    and ``S₁ = k·S`` (k = 2 for ``sided="two"``).  With the default ``f_ref = f_low`` the level
    ``lsd`` is the LSD on the plateau.  The variance is closed form; the autocovariance is
    numerical (see :meth:`Spectrum.autocovariance`).

    Parameters
    ----------
    lsd : float
        LSD at ``f_ref`` [µrad/√Hz], ``>= 0``, in the stated sidedness.
    exponent : float
        Spectral index of the PSD (2 for 1/f²), any finite real.
    f_low, f_high : float
        Plateau corner and upper cut-off [Hz], ``0 < f_low < f_high``.
    sided : {"two", "one"}, optional
        Sidedness of ``lsd``; default ``"two"``.
    f_ref : float, optional
        Reference frequency of ``lsd`` [Hz], ``> 0``; default ``f_low``.
    """

    shape = "power_law"

    def __init__(self, lsd: float, exponent: float, f_low: float, f_high: float,
                 sided: str = "two", f_ref: float | None = None) -> None:
        self._lsd = _check_scalar("lsd", lsd, _LSD_UNIT, lower=0.0, lower_open=False)
        self._exp = _check_scalar("exponent", exponent, "")
        self._f_low = _check_scalar("f_low", f_low, "Hz", lower=0.0)
        self._f_high = _check_scalar("f_high", f_high, "Hz", lower=self._f_low)
        self._sided = _check_sided(sided)
        self._f_ref = self._f_low if f_ref is None else _check_scalar("f_ref", f_ref, "Hz", lower=0.0)
        self._s_low = (_side_factor(sided) * self._lsd**2
                       * math.exp(-self._exp * math.log(self._f_low / self._f_ref)))

    lsd = property(lambda self: self._lsd, doc="LSD at ``f_ref`` [µrad/√Hz] (stated sidedness).")
    exponent = property(lambda self: self._exp, doc="PSD spectral index (S ∝ f^−exponent).")
    f_low = property(lambda self: self._f_low, doc="Plateau corner frequency [Hz].")
    f_high = property(lambda self: self._f_high, doc="Upper cut-off [Hz].")
    f_ref = property(lambda self: self._f_ref, doc="Reference frequency of ``lsd`` [Hz].")
    sided = property(lambda self: self._sided, doc="Sidedness of ``lsd``.")

    @property
    def f_max(self) -> float:
        return self._f_high

    def psd(self, f: Any) -> Any:
        f = np.abs(np.asarray(f, dtype=float))
        ratio = np.maximum(f, self._f_low) / self._f_low
        val = self._s_low * np.exp(-self._exp * np.log(ratio))
        return _out(np.where(f <= self._f_high, val, 0.0))

    def variance(self, f_max: Any = np.inf) -> Any:
        fm = _check_freq_array("f_max", f_max)
        flat = self._s_low * np.minimum(fm, self._f_low)
        top = np.clip(fm, self._f_low, self._f_high)
        log_r = np.log(top / self._f_low)
        # ∫_{f_low}^{top} s_low (f/f_low)^-n df = s_low f_low L exprel((1-n) L), L = ln(top/f_low)
        law = self._s_low * self._f_low * log_r * special.exprel((1.0 - self._exp) * log_r)
        return _out(flat + law)

    def _pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        # built once (the Monte Carlo plan's step search asks for C at one lag ~200 times)
        cached = self.__dict__.get("_pieces_cache")
        if cached is not None:
            return cached
        a, b, sa, sb = _geometric_pieces(self._f_low, self._f_high, self._s_low, -self._exp,
                                         LINEAR_RTOL)
        flat = np.array([self._s_low])
        out = (np.concatenate([[0.0], a]), np.concatenate([[self._f_low], b]),
               np.concatenate([flat, sa]), np.concatenate([flat, sb]))
        self.__dict__["_pieces_cache"] = out
        return out

    def _smooth_breaks(self) -> np.ndarray:
        """Support start, corner and end [Hz]: between them S₁ is flat or one power law (convex
        or concave), as :mod:`linkacq.spectra.lattice` requires for its error bound."""
        return np.array([0.0, self._f_low, self._f_high])

    def _params(self) -> dict[str, Any]:
        return {"lsd": self._lsd, "exponent": self._exp, "f_low": self._f_low,
                "f_high": self._f_high, "sided": self._sided, "f_ref": self._f_ref}

    def _scaled(self, k: float) -> PowerLaw:
        return PowerLaw(self._lsd * k, self._exp, self._f_low, self._f_high, self._sided,
                        self._f_ref)


class SumSpectrum(Spectrum):
    """Sum of independent jitter sources: ``S₁ = Σ S₁ᵢ``, ``C = Σ Cᵢ``, ``σ² = Σ σᵢ²``.

    Also built by ``a + b`` (nested sums are flattened) and by ``sum([a, b, ...])``.

    Parameters
    ----------
    parts : sequence of Spectrum
        At least one component spectrum.
    """

    shape = "sum"

    def __init__(self, parts: Iterable[Spectrum]) -> None:
        flat: list[Spectrum] = []
        for i, p in enumerate(parts):
            if isinstance(p, SumSpectrum):
                flat.extend(p.parts)
            elif isinstance(p, Spectrum):
                flat.append(p)
            else:
                raise ValueError(f"parts[{i}] = {p!r} is not a Spectrum")  # noqa: TRY004
        if not flat:
            raise ValueError("parts = [] is out of range: must hold at least one Spectrum")
        self._parts: tuple[Spectrum, ...] = tuple(flat)

    parts = property(lambda self: self._parts, doc="Component spectra (tuple).")

    @property
    def f_max(self) -> float:
        return max(p.f_max for p in self._parts)

    def psd(self, f: Any) -> Any:
        return _out(sum(np.asarray(p.psd(f), dtype=float) for p in self._parts))

    def variance(self, f_max: Any = np.inf) -> Any:
        _check_freq_array("f_max", f_max)
        return _out(sum(np.asarray(p.variance(f_max), dtype=float) for p in self._parts))

    def autocovariance_cost(self) -> float:
        return sum(p.autocovariance_cost() for p in self._parts)

    def autocovariance(self, tau: Any) -> Any:
        _check_tau(tau)
        return _out(sum(np.asarray(p.autocovariance(tau), dtype=float) for p in self._parts))

    def _params(self) -> dict[str, Any]:
        return {"parts": [p.to_dict() for p in self._parts]}

    @classmethod
    def _from_params(cls, kwargs: dict[str, Any]) -> SumSpectrum:
        if set(kwargs) != {"parts"}:
            raise ValueError(f"bad parameters for shape 'sum': expected only 'parts', got {sorted(kwargs)}")
        return cls([Spectrum.from_dict(d) for d in kwargs["parts"]])

    def _scaled(self, k: float) -> SumSpectrum:
        return SumSpectrum([p._scaled(k) for p in self._parts])

    def __repr__(self) -> str:
        return f"SumSpectrum({list(self._parts)!r})"


