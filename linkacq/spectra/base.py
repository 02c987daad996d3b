"""Spectrum base class and the numerics every shape shares: argument checks, the exact cosine
integral of piecewise-linear PSDs (Filon), geometric pieces of power laws (see :mod:`linkacq.spectra`)."""

from __future__ import annotations

import json
import math
from typing import Any, ClassVar

import numpy as np
from scipy import optimize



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
    def __add__(self, other: Any) -> "SumSpectrum":  # noqa: F821 -- defined in .shapes
        if not isinstance(other, Spectrum):
            return NotImplemented
        from .shapes import SumSpectrum  # the subclass lives with the other shapes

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


