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
"""

from __future__ import annotations

import json
import math
import os
import re
from collections.abc import Iterable
from typing import Any, ClassVar

import numpy as np
from scipy import optimize, special

__all__ = [
    "BLWGN",
    "SIDED_CHOICES",
    "Lorentzian",
    "PowerLaw",
    "Spectrum",
    "SumSpectrum",
    "TabulatedSpectrum",
    "load_psd_csv",
    "parse_psd_csv",
]

#: Allowed values of every ``sided`` argument.
SIDED_CHOICES = ("one", "two")

#: Pointwise relative tolerance of the piecewise-linear PSD approximation used by the
#: numerical autocovariance.  It bounds ``|C_num(τ) − C(τ)| / C(0)`` for all τ.
LINEAR_RTOL = 1e-6

# Largest (nodes × τ) block evaluated at once by the Filon sum (memory cap, ~16 MB / array).
_FILON_BLOCK = 2_000_000

#: Frequencies a table may hold [Hz]: 0, or within the declared frequency bounds of the
#: scenario (f_cut, f_r, f_low, f_high: 1e-9 … 1e9 Hz).  Outside them the spectrum's time
#: scales (1/f) overflow the sampling and root finding of the consumers.
TABLE_F_MIN = 1e-9
TABLE_F_MAX = 1e9

_LSD_UNIT = "µrad/√Hz"
_PSD_UNIT = "µrad²/Hz"


# --------------------------------------------------------------------------------------------
# validation helpers
# --------------------------------------------------------------------------------------------
def _fmt(value: Any) -> str:
    if isinstance(value, (float, np.floating)):
        return f"{float(value):g}"
    return repr(value) if isinstance(value, str) else str(value)


def _check_scalar(
    name: str, value: Any, unit: str, *, lower: float | None = None, lower_open: bool = True
) -> float:
    """Return ``value`` as a finite float, or raise a ValueError naming parameter, unit, range."""
    u = f" {unit}" if unit else ""
    if lower is None:
        rule = "must be finite"
    else:
        rule = f"must be {'>' if lower_open else '>='} {_fmt(float(lower))}{u}"
    if isinstance(value, bool):
        raise ValueError(f"{name} = {value!r} is not a number: {rule}")  # noqa: TRY004
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {_fmt(value)} is not a number: {rule}") from None
    if not math.isfinite(x):
        extra = "" if lower is None else " and finite"
        raise ValueError(f"{name} = {_fmt(x)}{u} is out of range: {rule}{extra}")
    if lower is not None and (x <= lower if lower_open else x < lower):
        raise ValueError(f"{name} = {_fmt(x)}{u} is out of range: {rule}")
    return x


def _check_sided(sided: Any) -> str:
    if sided not in SIDED_CHOICES:
        raise ValueError(f"sided = {sided!r} is not allowed: must be 'one' or 'two'")
    return sided


def _side_factor(sided: str) -> float:
    """Factor turning a PSD of the given sidedness into the one-sided PSD."""
    return 2.0 if sided == "two" else 1.0


def _check_freq_array(name: str, f: Any) -> np.ndarray:
    """Frequencies (or τ) of a query: any shape, finite, >= 0 ([Hz] or [s])."""
    a = np.asarray(f, dtype=float)
    if not np.all(np.isfinite(a) | (a == np.inf)):
        bad = a[~(np.isfinite(a) | (a == np.inf))].flat[0]
        raise ValueError(f"{name} = {_fmt(bad)} Hz is out of range: must be >= 0 Hz")
    if np.any(a < 0):
        bad = a[a < 0].flat[0]
        raise ValueError(f"{name} = {_fmt(bad)} Hz is out of range: must be >= 0 Hz")
    return a


def _check_tau(tau: Any) -> np.ndarray:
    t = np.asarray(tau, dtype=float)
    if not np.all(np.isfinite(t)):
        bad = t[~np.isfinite(t)].flat[0]
        raise ValueError(f"tau = {_fmt(bad)} s is out of range: must be finite")
    return np.abs(t)


def _out(x: np.ndarray) -> Any:
    """0-d arrays come back as numpy scalars, others unchanged."""
    return x[()] if np.ndim(x) == 0 else x


# --------------------------------------------------------------------------------------------
# exact cosine integration of piecewise-linear PSDs (Filon–trapezoid)
# --------------------------------------------------------------------------------------------
def _filon_cosine(
    a: np.ndarray, b: np.ndarray, sa: np.ndarray, sb: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """``Σ_k ∫_{a_k}^{b_k} L_k(f) cos(2π f τ) df`` for linear pieces ``L_k`` (exact).

    With ``h = b − a``, centre ``c``, ``x = π τ h`` and ``L = S̄ + ΔS (f − c)/h``::

        ∫ L cos(2π f τ) df = h [ S̄ cos(2π c τ) sinc(x/π) − ½ ΔS sin(2π c τ) j₁(x) ],

    which is stable for all τ (no 1/τ² cancellation) and reduces to the trapezoid at τ = 0.

    Parameters
    ----------
    a, b : ndarray, shape (n,)
        Piece boundaries [Hz], ``b > a >= 0``.
    sa, sb : ndarray, shape (n,)
        One-sided PSD at the piece boundaries [µrad²/Hz].
    tau : ndarray
        Lags [s], any shape, ``>= 0``.

    Returns
    -------
    ndarray
        Autocovariance contribution [µrad²], shape of ``tau``.
    """
    # in units of the largest PSD value: near the float limit (a table of 1e308) S̄ = ½(sa + sb)
    # would overflow, while the autocovariance itself (at most σ², checked finite) does not
    scale = float(max(np.max(np.abs(sa), initial=0.0), np.max(np.abs(sb), initial=0.0))) or 1.0
    sa, sb = sa / scale, sb / scale
    h = (b - a)[:, None]
    c = (0.5 * (a + b))[:, None]
    mean = (0.5 * (sa + sb))[:, None]
    half_d = (0.5 * (sb - sa))[:, None]
    flat_tau = tau.ravel()
    out = np.empty(flat_tau.size)
    step = max(1, _FILON_BLOCK // max(1, a.size))
    for start in range(0, flat_tau.size, step):
        t = flat_tau[None, start : start + step]
        wc = 2.0 * np.pi * c * t
        x = np.pi * h * t
        sx, cx = np.sin(x), np.cos(x)
        small = x < 0.05
        xs = np.where(small, 1.0, x)
        x2 = x * x
        sinc = np.where(small, 1.0 - x2 * (1.0 / 6.0 - x2 / 120.0), sx / xs)
        j1 = np.where(small, x * (1.0 / 3.0 - x2 * (1.0 / 30.0 - x2 / 840.0)), (sinc - cx) / xs)
        term = mean * np.cos(wc) * sinc - half_d * np.sin(wc) * j1
        out[start : start + step] = np.einsum("ij,ij->j", np.broadcast_to(h, term.shape), term)
    return out.reshape(tau.shape) * scale


def _geometric_pieces(
    f0: float, f1: float, s0: float, alpha: float, rtol: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Linear pieces approximating ``S = s0 (f/f0)^alpha`` on ``[f0, f1]`` within ``rtol``.

    Linear interpolation of f^α over ``[u, r u]`` has relative error ≲ |α(α−1)|(r−1)²/8, so a
    geometric grid of ratio ``r = 1 + sqrt(8 rtol / |α(α−1)|)`` keeps it below ``rtol``.
    """
    curv = abs(alpha * (alpha - 1.0))
    log_ratio = math.log(f1 / f0)
    if curv < 1e-12:
        n = 1
    else:
        n = max(1, math.ceil(log_ratio / math.log1p(math.sqrt(8.0 * rtol / curv))))
    nodes = f0 * np.exp(np.linspace(0.0, log_ratio, n + 1))
    nodes[-1] = f1
    vals = s0 * np.exp(alpha * np.log(nodes / f0))
    return nodes[:-1], nodes[1:], vals[:-1], vals[1:]


# --------------------------------------------------------------------------------------------
# base class
# --------------------------------------------------------------------------------------------
class Spectrum:
    """Abstract one-sided, per-axis jitter PSD ``S₁(f)`` [µrad²/Hz].

    Subclasses implement :meth:`psd`, :meth:`variance`, :attr:`f_max`, ``_params`` and either a
    closed-form :meth:`autocovariance` or ``_pieces`` (a piecewise-linear approximation used by
    the numerical Wiener–Khinchin integral).  All methods are vectorised over numpy arrays.
    Instances are immutable, compare equal when their :meth:`to_dict` agree, and add with ``+``.
    """

    #: Key of this shape in :meth:`to_dict` / :meth:`from_dict`.
    shape: ClassVar[str] = ""
    _registry: ClassVar[dict[str, type[Spectrum]]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.shape:
            Spectrum._registry[cls.shape] = cls

    # -- to be provided by subclasses ---------------------------------------------------------
    def psd(self, f: Any) -> np.ndarray:
        """One-sided PSD ``S₁(f)`` [µrad²/Hz] at frequencies ``f`` [Hz] (negative f → |f|)."""
        raise NotImplementedError

    def variance(self, f_max: Any = np.inf) -> Any:
        """Per-axis variance below ``f_max``: ``∫₀^f_max S₁(f) df`` [µrad²].

        Parameters
        ----------
        f_max : float or array_like, optional
            Upper integration limit(s) [Hz], ``>= 0``; default ``inf`` (total variance).

        Returns
        -------
        float or ndarray
            Variance [µrad²], same shape as ``f_max``.
        """
        raise NotImplementedError

    @property
    def f_max(self) -> float:
        """Frequency [Hz] above which ``S₁`` is zero (``inf`` if it never is, see :meth:`bandwidth`)."""
        raise NotImplementedError

    def _params(self) -> dict[str, Any]:
        raise NotImplementedError

    def _pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Linear pieces ``(a, b, S(a), S(b))`` approximating ``S₁`` within :data:`LINEAR_RTOL`."""
        raise NotImplementedError

    def autocovariance_cost(self) -> float:
        """Element operations per lag of :meth:`autocovariance`, for cost estimates
        (:mod:`linkacq.cost`): one per linear piece where ``C(τ)`` is integrated numerically."""
        return float(len(self._pieces()[0]))

    # -- generic methods ----------------------------------------------------------------------
    def rms(self, f_max: Any = np.inf, *, dof: int = 1) -> Any:
        """RMS jitter below ``f_max`` [µrad]: ``sqrt(dof · variance(f_max))``.

        Parameters
        ----------
        f_max : float or array_like, optional
            Upper frequency limit(s) [Hz]; default ``inf``.
        dof : int, optional
            Number of independent axes with this spectrum: 1 (per axis, default) or 2 (radial
            and tangential; total RMS = √2 × per-axis RMS).
        """
        if dof not in (1, 2):
            raise ValueError(f"dof = {dof!r} is not allowed: must be 1 or 2")
        return np.sqrt(dof * self.variance(f_max))

    def autocovariance(self, tau: Any) -> Any:
        """Autocovariance ``C(τ) = ∫₀^∞ S₁(f) cos(2π f τ) df`` [µrad²] (Wiener–Khinchin, Eq. 9).

        Numerical for shapes without a closed form: exact cosine integration of a piecewise-
        linear PSD within :data:`LINEAR_RTOL`, so ``|error| <= 1e-6 · C(0)`` at every τ.

        Parameters
        ----------
        tau : float or array_like
            Lag(s) [s]; ``C`` is even in τ.

        Returns
        -------
        float or ndarray
            ``C(τ)`` [µrad²], same shape as ``tau``.
        """
        t = _check_tau(tau)
        return _out(_filon_cosine(*self._pieces(), t))

    def autocorrelation(self, tau: Any) -> Any:
        """Normalised autocorrelation ``ρ(τ) = C(τ)/C(0)`` (dimensionless, ``ρ(0) = 1``).

        Raises
        ------
        ValueError
            If the spectrum has zero variance (ρ undefined).
        """
        c0 = float(self.autocovariance(0.0))
        if not c0 > 0.0:
            raise ValueError("autocorrelation is undefined for a spectrum with zero variance")
        return _out(np.asarray(self.autocovariance(tau)) / c0)

    def bandwidth(self, fraction: float = 1.0 - 1e-6) -> float:
        """Frequency [Hz] below which ``fraction`` of the variance lies.

        Useful to choose a sampling step for spectra with ``f_max = inf`` (e.g. Lorentzian).

        Parameters
        ----------
        fraction : float, optional
            Fraction of the total variance, ``0 < fraction <= 1``; default ``1 − 1e-6``.
        """
        fraction = _check_scalar("fraction", fraction, "", lower=0.0)
        if fraction > 1.0:
            raise ValueError(f"fraction = {_fmt(fraction)} is out of range: must be in (0, 1]")
        total = float(self.variance())
        if not total > 0.0:
            raise ValueError("bandwidth is undefined for a spectrum with zero variance")
        target = fraction * total
        hi = self.f_max
        if not math.isfinite(hi):
            if fraction >= 1.0:
                return math.inf
            hi = 1.0
            while float(self.variance(hi)) < target:
                hi *= 2.0
        elif fraction >= 1.0:
            return hi
        return float(optimize.brentq(lambda f: float(self.variance(f)) - target, 0.0, hi,
                                     xtol=1e-14 * hi, rtol=1e-12))

    def correlation_width(self, level: float = float(np.exp(-1.0))) -> float:
        """Smallest lag τ > 0 [s] with ``|ρ(τ)| <= level``.

        ``ρ`` is continuous with ``ρ(0) = 1``, so this is the first crossing of ``ρ = level``.
        Found on a grid of step ``1/(50 f₉₉)`` (``f₉₉ = bandwidth(0.99)``) and refined by
        Brent's method; returns ``inf`` if not reached within ``τ ≈ 1300/f₉₉`` (e.g.
        ``level = 0`` for a Lorentzian, whose ρ never vanishes).

        Notes
        -----
        For :class:`BLWGN` (ρ = sinc(2 f_cut τ)) the 1/e width is ≈ 0.350/f_cut; the paper's
        width τ_wn = 1/(2 f_cut) (Sec. 4.2) is the first zero, ``correlation_width(0)``, also
        available as :attr:`BLWGN.tau_wn`.

        Parameters
        ----------
        level : float, optional
            Threshold, ``0 <= level < 1``; default 1/e.
        """
        level = _check_scalar("level", level, "", lower=0.0, lower_open=False)
        if level >= 1.0:
            raise ValueError(f"level = {_fmt(level)} is out of range: must be in [0, 1)")
        dt = 1.0 / (50.0 * self.bandwidth(0.99))
        c0 = float(self.autocovariance(0.0))
        done, block = 0, 256
        while done < 65536:
            steps = dt * np.arange(done + 1, done + block + 1)
            rho = np.asarray(self.autocovariance(steps)) / c0
            hit = np.flatnonzero(rho <= level)
            if hit.size:
                i = hit[0]
                hi = steps[i]
                lo = steps[i - 1] if i > 0 else dt * done
                return float(optimize.brentq(
                    lambda t: float(self.autocovariance(t)) / c0 - level, lo, hi,
                    xtol=1e-13 * hi, rtol=1e-12))
            done += block
            block *= 2
        return math.inf

    def scaled_to_rms(self, rms: float) -> Spectrum:
        """Same shape, PSD scaled so that the per-axis RMS is ``rms`` [µrad].

        Raises
        ------
        ValueError
            If ``rms`` is negative or not finite, or this spectrum has zero variance.
        """
        rms = _check_scalar("rms", rms, "µrad", lower=0.0, lower_open=False)
        current = float(self.rms())
        if not current > 0.0:
            raise ValueError("cannot scale a spectrum with zero variance to a given rms")
        return self._scaled(rms / current)

    def _scaled(self, amplitude_factor: float) -> Spectrum:
        """Copy with the LSD multiplied by ``amplitude_factor`` (PSD by its square)."""
        raise NotImplementedError

    # -- serialisation ------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict ``{"shape": ..., <constructor arguments>}`` (see :meth:`from_dict`)."""
        return {"shape": self.shape, **self._params()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Spectrum:
        """Build a spectrum from :meth:`to_dict` output (dispatch on the ``"shape"`` key)."""
        if not isinstance(d, dict) or "shape" not in d:
            raise ValueError(f"spectrum dict must have a 'shape' key, got {d!r}")
        kind = d["shape"]
        if kind not in Spectrum._registry:
            known = ", ".join(sorted(Spectrum._registry))
            raise ValueError(f"shape = {kind!r} is unknown: must be one of {known}")
        target = Spectrum._registry[kind]
        kwargs = {k: v for k, v in d.items() if k != "shape"}
        return target._from_params(kwargs)

    @classmethod
    def _from_params(cls, kwargs: dict[str, Any]) -> Spectrum:
        try:
            return cls(**kwargs)
        except TypeError as exc:
            raise ValueError(f"bad parameters for shape {cls.shape!r}: {exc}") from None

    def to_json(self) -> str:
        """:meth:`to_dict` as a JSON string."""
        return json.dumps(self.to_dict())

    # -- dunder -------------------------------------------------------------------------------
    def __add__(self, other: Any) -> SumSpectrum:
        if not isinstance(other, Spectrum):
            return NotImplemented
        return SumSpectrum([self, other])

    def __radd__(self, other: Any) -> Spectrum:
        # lets builtin sum() start from 0
        if isinstance(other, (int, float)) and other == 0:
            return self
        return NotImplemented

    def __eq__(self, other: object) -> bool:
        return type(self) is type(other) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(json.dumps(self.to_dict(), sort_keys=True))

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self._params().items())
        return f"{type(self).__name__}({args})"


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
        a, b, sa, sb = _geometric_pieces(self._f_low, self._f_high, self._s_low, -self._exp,
                                         LINEAR_RTOL)
        flat = np.array([self._s_low])
        return (np.concatenate([[0.0], a]), np.concatenate([[self._f_low], b]),
                np.concatenate([flat, sa]), np.concatenate([flat, sb]))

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


class TabulatedSpectrum(Spectrum):
    """PSD given at points, interpolated log–log, zero outside ``[f[0], f[-1]]``.

    Between neighbouring points the PSD is a power law (linear in ``log f``, ``log S``).  A
    segment that starts at ``f = 0`` or has a zero PSD at either end is interpolated
    *linearly* in ``f`` and ``S`` instead (log–log is undefined there).  The variance integrates
    the interpolant exactly; the autocovariance is numerical (error ``<= 1e-6·C(0)`` at any τ).

    Parameters
    ----------
    f : array_like, shape (n,)
        Frequencies [Hz], ``n >= 2``, finite, ``>= 0``, strictly increasing.
    psd : array_like, shape (n,)
        PSD [µrad²/Hz] at ``f``, finite, ``>= 0``, not all zero.
    sided : {"one", "two"}, optional
        Sidedness of ``psd``; default ``"one"``.

    Raises
    ------
    ValueError
        Naming the offending array, index and value.
    """

    shape = "tabulated"

    def __init__(self, f: Any, psd: Any, sided: str = "one") -> None:
        self._sided = _check_sided(sided)
        fa = self._as_1d("f", f)
        pa = self._as_1d("psd", psd)
        if fa.size != pa.size:
            raise ValueError(f"f and psd must have the same length, got {fa.size} and {pa.size}")
        if fa.size < 2:
            raise ValueError(f"f has {fa.size} point(s): a table needs at least 2")
        for name, arr, unit in (("f", fa, "Hz"), ("psd", pa, _PSD_UNIT)):
            bad = np.flatnonzero(~np.isfinite(arr))
            if bad.size:
                i = bad[0]
                raise ValueError(f"{name}[{i}] = {_fmt(arr[i])} {unit} is not finite")
            bad = np.flatnonzero(arr < 0)
            if bad.size:
                i = bad[0]
                raise ValueError(f"{name}[{i}] = {_fmt(arr[i])} {unit} is out of range: must be >= 0 {unit}")
        bad = np.flatnonzero(((fa > 0) & (fa < TABLE_F_MIN)) | (fa > TABLE_F_MAX))
        if bad.size:
            i = bad[0]
            raise ValueError(f"f[{i}] = {_fmt(fa[i])} Hz is out of range: table frequencies must "
                             f"be 0 or in [{_fmt(TABLE_F_MIN)}, {_fmt(TABLE_F_MAX)}] Hz")
        bad = np.flatnonzero(np.diff(fa) <= 0)
        if bad.size:
            i = bad[0] + 1
            raise ValueError(f"f[{i}] = {_fmt(fa[i])} Hz is not greater than f[{i - 1}] = "
                             f"{_fmt(fa[i - 1])} Hz: f must be strictly increasing")
        if not np.any(pa > 0):
            raise ValueError("psd is zero everywhere: the table must hold some power")
        self._f_in = fa
        self._p_in = pa
        self._f = fa
        with np.errstate(over="ignore"):
            self._s = _side_factor(sided) * pa
        bad = np.flatnonzero(~np.isfinite(self._s))
        if bad.size:
            i = bad[0]
            raise ValueError(f"psd[{i}] = {_fmt(pa[i])} {_PSD_UNIT} is too large: its one-sided "
                             f"value overflows double precision (allowed < "
                             f"{_fmt(np.finfo(float).max / _side_factor(sided))} {_PSD_UNIT})")
        s0, s1 = self._s[:-1], self._s[1:]
        f0, f1 = self._f[:-1], self._f[1:]
        self._is_log = (f0 > 0) & (s0 > 0) & (s1 > 0)
        with np.errstate(divide="ignore", invalid="ignore"):
            alpha = np.log(s1 / s0) / np.log(f1 / f0)
        self._alpha = np.where(self._is_log, alpha, 0.0)
        self._slope = (s1 - s0) / (f1 - f0)
        with np.errstate(over="ignore", invalid="ignore"):
            self._cum = np.concatenate([[0.0], np.cumsum(self._segment_integral(np.arange(f0.size), f1))])
        if not np.all(np.isfinite(self._cum)):
            raise ValueError(f"psd: the table's total power (variance) overflows double precision "
                             f"(PSD up to {_fmt(float(pa.max()))} {_PSD_UNIT} over "
                             f"{_fmt(float(fa[-1] - fa[0]))} Hz)")

    @staticmethod
    def _as_1d(name: str, x: Any) -> np.ndarray:
        try:
            a = np.asarray(x, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{name} must be a 1-D array of numbers, got {x!r}") from None
        if a.ndim != 1:
            raise ValueError(f"{name} must be 1-D, got an array of shape {a.shape}")
        return a

    f = property(lambda self: self._f_in.copy(), doc="Table frequencies [Hz].")
    psd_table = property(lambda self: self._p_in.copy(), doc="Table PSD [µrad²/Hz] (stated sidedness).")
    sided = property(lambda self: self._sided, doc="Sidedness of the table PSD.")

    @property
    def f_max(self) -> float:
        return float(self._f[-1])

    def _segment_integral(self, i: np.ndarray, x: np.ndarray) -> np.ndarray:
        """``∫_{f_i}^{x} S₁ df`` of the interpolant for ``f_i <= x <= f_{i+1}``."""
        f0 = self._f[i]
        s0 = self._s[i]
        d = x - f0
        lin = s0 * d + 0.5 * self._slope[i] * d * d
        with np.errstate(divide="ignore", invalid="ignore"):
            log_r = np.log(np.where(self._is_log[i], x / np.where(f0 > 0, f0, 1.0), 1.0))
        law = s0 * f0 * log_r * special.exprel((self._alpha[i] + 1.0) * log_r)
        return np.where(self._is_log[i], law, lin)

    def _locate(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        inside = (x >= self._f[0]) & (x <= self._f[-1])
        i = np.clip(np.searchsorted(self._f, x, side="right") - 1, 0, self._f.size - 2)
        return i, inside

    def psd(self, f: Any) -> Any:
        x = np.abs(np.asarray(f, dtype=float))
        i, inside = self._locate(x)
        f0 = self._f[i]
        s0 = self._s[i]
        lin = s0 + self._slope[i] * (x - f0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            law = s0 * np.exp(self._alpha[i] * np.log(x / np.where(f0 > 0, f0, 1.0)))
        val = np.where(self._is_log[i], law, lin)
        return _out(np.where(inside, val, 0.0))

    def variance(self, f_max: Any = np.inf) -> Any:
        fm = _check_freq_array("f_max", f_max)
        x = np.clip(fm, self._f[0], self._f[-1])
        i, _ = self._locate(x)
        return _out(self._cum[i] + self._segment_integral(i, x))

    def _pieces(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        # built once per table: each autocovariance call asked for them again (a 1,000-row
        # table rebuilt 90,000 geometric pieces per Monte Carlo block)
        cached = self.__dict__.get("_pieces_cache")
        if cached is not None:
            return cached
        parts = []
        for i in range(self._f.size - 1):
            f0, f1, s0, s1 = self._f[i], self._f[i + 1], self._s[i], self._s[i + 1]
            if self._is_log[i]:
                parts.append(_geometric_pieces(f0, f1, s0, self._alpha[i], LINEAR_RTOL))
            elif s0 > 0 or s1 > 0:
                parts.append((np.array([f0]), np.array([f1]), np.array([s0]), np.array([s1])))
        out = tuple(np.concatenate([p[k] for p in parts]) for k in range(4))
        self.__dict__["_pieces_cache"] = out
        return out  # type: ignore[return-value]

    def _params(self) -> dict[str, Any]:
        return {"f": self._f_in.tolist(), "psd": self._p_in.tolist(), "sided": self._sided}

    def _scaled(self, k: float) -> TabulatedSpectrum:
        return TabulatedSpectrum(self._f_in, self._p_in * k * k, self._sided)


# --------------------------------------------------------------------------------------------
# CSV input
# --------------------------------------------------------------------------------------------
_NUMBER = re.compile(r"^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$|^[+-]?(inf|nan)$", re.IGNORECASE)


def parse_psd_csv(text: str, source: str = "<text>") -> tuple[np.ndarray, np.ndarray]:
    """Parse two-column PSD text into ``(f [Hz], psd [µrad²/Hz])`` arrays.

    Format: one ``f, psd`` pair per line, separated by a comma, semicolon, tab or spaces;
    ``#`` starts a comment (whole line or trailing); blank lines are ignored; the first
    non-comment line may be a header (any non-numeric text).

    Raises
    ------
    ValueError
        With ``source`` and the 1-based line number for a malformed row (non-numeric field,
        wrong number of columns, non-finite or negative value, f not strictly increasing), or
        when there are fewer than 2 data rows.
    """
    fs: list[float] = []
    ps: list[float] = []
    lines: list[int] = []
    seen_row = False
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        if "," in line:
            fields = [x.strip() for x in line.split(",")]
        elif ";" in line:
            fields = [x.strip() for x in line.split(";")]
        else:
            fields = line.split()
        numeric = [bool(_NUMBER.match(x)) for x in fields]
        if not seen_row and not any(numeric):
            seen_row = True  # header line
            continue
        seen_row = True
        if len(fields) != 2:
            raise ValueError(f"{source}, line {lineno}: expected 2 columns (f [Hz], PSD "
                             f"[{_PSD_UNIT}]), got {len(fields)}: {raw.strip()!r}")
        for name, x, ok in zip(("f", "PSD"), fields, numeric):
            if not ok:
                raise ValueError(f"{source}, line {lineno}: {name} = {x!r} is not a number")
        fv, pv = float(fields[0]), float(fields[1])
        for name, v, unit in (("f", fv, "Hz"), ("PSD", pv, _PSD_UNIT)):
            if not math.isfinite(v):
                raise ValueError(f"{source}, line {lineno}: {name} = {_fmt(v)} {unit} is not finite")
            if v < 0:
                raise ValueError(f"{source}, line {lineno}: {name} = {_fmt(v)} {unit} is out of "
                                 f"range: must be >= 0 {unit}")
        if fs and fv <= fs[-1]:
            raise ValueError(f"{source}, line {lineno}: f = {_fmt(fv)} Hz is not greater than "
                             f"f = {_fmt(fs[-1])} Hz on line {lines[-1]}: f must be strictly increasing")
        fs.append(fv)
        ps.append(pv)
        lines.append(lineno)
    if not fs:
        raise ValueError(f"{source}: no data rows (expected lines 'f [Hz], PSD [{_PSD_UNIT}]')")
    if len(fs) < 2:
        raise ValueError(f"{source}: only 1 data row (line {lines[0]}): a PSD table needs at least 2")
    return np.array(fs), np.array(ps)


def load_psd_csv(path_or_text: Any, sided: str = "one") -> TabulatedSpectrum:
    """Load a two-column PSD table (``f [Hz], PSD [µrad²/Hz]``) as a :class:`TabulatedSpectrum`.

    Parameters
    ----------
    path_or_text : str, os.PathLike or file-like
        A path to a file, an open text file, or the CSV text itself (a ``str`` that is not an
        existing file and contains a line break is taken as text; any other is a missing
        file, even with a comma in it).
    sided : {"one", "two"}, optional
        Sidedness of the PSD column; default ``"one"``.

    Returns
    -------
    TabulatedSpectrum

    Raises
    ------
    ValueError
        Malformed content (with line number, see :func:`parse_psd_csv`) or a table that
        :class:`TabulatedSpectrum` refuses (e.g. all-zero PSD).
    FileNotFoundError
        If a path is given that does not exist.
    """
    _check_sided(sided)
    if hasattr(path_or_text, "read"):
        text = path_or_text.read()
        source = getattr(path_or_text, "name", "<file>")
    elif isinstance(path_or_text, os.PathLike):
        source = os.fspath(path_or_text)
        with open(source, encoding="utf-8-sig") as fh:
            text = fh.read()
    elif isinstance(path_or_text, str):
        if os.path.isfile(path_or_text):
            source = path_or_text
            with open(source, encoding="utf-8-sig") as fh:
                text = fh.read()
        elif "\n" in path_or_text:  # a table needs >= 2 rows: text always has a line break
            text, source = path_or_text, "<text>"
        else:
            raise FileNotFoundError(f"PSD file {path_or_text!r} does not exist")
    else:
        raise ValueError(f"path_or_text must be a path, a file or CSV text, got {type(path_or_text).__name__}")
    f, psd = parse_psd_csv(text, str(source))
    try:
        return TabulatedSpectrum(f, psd, sided=sided)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None
