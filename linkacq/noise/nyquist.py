"""BLWGN lattice values from i.i.d. Nyquist samples (no circulant embedding).

BLWGN (all band-limited components flat up to one ``f_c``, and ``Δ = Δ_N/p`` with the
Nyquist step ``Δ_N = 1/(2 f_c)``, ``p >= 2`` an integer; q = 4 gives p = 2) needs no
embedding at all: its Nyquist samples ``ξ_i = x(iΔ_N)`` are i.i.d. N(0, σ²) (zeros of the
sinc covariance) and ``x(t) = Σ_i ξ_i sinc(t/Δ_N − i)`` exactly (Shannon).  A row draws the
``ξ`` over its span plus ``NYQUIST_PAD`` on each side; the lattice values of phase
``r/p`` are their linear convolution with ``sinc(· + r/p)`` (real FFT, no truncation), and
the infinitely many sources beyond both ends enter through a pivoted-Cholesky factor of
their (closed-form, digamma) covariance, of rank ~15, truncated where the neglected
variance is <= ``NYQUIST_TAIL_TOL`` = 1e-14 σ² (recorded as :attr:`NyquistLattice.tail_error`,
the :class:`~linkacq.noise.JitterSampler`'s ``embedding_error``).  Cost:
``n_c/p + 2·pad + 2·rank`` normals per row instead of ``M`` ≈ 8 n_c, and the lattice
covariance is exact to ~1e-15 σ² instead of the circulant's ~1e-5.

The lattice values are then interpolated to the requested times by the sampler's kernel
(:mod:`linkacq.noise.sampler`), exactly as the circulant's.  Units: time s, jitter µrad.
"""

from __future__ import annotations

import math
from typing import Dict, List, Tuple

import numpy as np
from scipy import fft as sfft
from scipy import special

from ..spectra import BLWGN, Spectrum

__all__ = ["NYQUIST_PAD", "NYQUIST_TAIL_TOL", "NyquistLattice", "nyquist_lattice"]

#: Nyquist construction (BLWGN): sources drawn beyond each end of a row's lattice span
#: [Nyquist steps], and the largest neglected variance of the tail sources beyond them [σ²].
NYQUIST_PAD = 8
NYQUIST_TAIL_TOL = 1e-14


def nyquist_lattice(band: List[Spectrum], step: float, sigma: float) -> "NyquistLattice | None":
    """The Nyquist construction of the lattice of step ``step`` [s], or ``None`` where it does
    not apply.

    Applies when every band-limited component is a BLWGN of one cut-off ``f_c`` and the
    lattice step is ``Δ = Δ_N / p`` for an integer ``p >= 2`` (``Δ_N = 1/(2 f_c)``); ``sigma``
    [µrad] is the standard deviation of their sum.
    """
    if not all(isinstance(c, BLWGN) for c in band):
        return None
    f_c = band[0].f_cut
    if any(c.f_cut != f_c for c in band):
        return None
    p = 1.0 / (2.0 * f_c * step)
    if abs(p - round(p)) > 1e-9 * p or round(p) < 2:
        return None
    return NyquistLattice(int(round(p)), sigma)


class NyquistLattice:
    """Lattice values of a BLWGN of standard deviation ``sigma`` [µrad] at ``p`` lattice points
    per Nyquist step (see the module docstring).

    Attributes
    ----------
    p : int
        Lattice points per Nyquist step (``Δ_N/Δ``).
    pad : int
        Sources drawn beyond each end of a row's span [Nyquist steps] (``NYQUIST_PAD``).
    sigma : float
        Standard deviation of the process [µrad].
    tail_error : float
        Largest neglected variance of the two tail factors met so far [σ²] (<= 2e-14).
    """

    def __init__(self, p: int, sigma: float, pad: int = NYQUIST_PAD) -> None:
        self.p, self.pad, self.sigma = int(p), int(pad), float(sigma)
        self.tail_error = 0.0
        self._tails: Dict[int, np.ndarray] = {}
        self._plans: Dict[int, Tuple[int, int, np.ndarray, np.ndarray]] = {}

    def tail(self, n_pts: int) -> np.ndarray:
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
        n_pts = int(n_pts)
        if n_pts in self._tails:
            return self._tails[n_pts]
        p, pad = self.p, self.pad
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
        self._tails[n_pts] = u
        # two independent tails; the lattice covariance error (the sampler's embedding_error)
        self.tail_error = max(self.tail_error, 2.0 * float(max(res.max(), 0.0)))
        return u

    def plan(self, n_c: int) -> Tuple[int, int, np.ndarray, np.ndarray]:
        """``(N, L, Ĝ, tails)`` for lattice rows of ``n_c`` points: sources ``ξ_i``,
        ``i = −P … N+P``, FFT length ``L``, the transforms of the sinc kernels of the phases
        ``r = 1 … p−1`` and their tail factors."""
        if n_c in self._plans:
            return self._plans[n_c]
        p, pad = self.p, self.pad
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
        u = self.tail(p * n + 1)
        # tail factors of the points of phase r >= 1, k = p j + r, j = 0 … n (phase 0: none)
        k = p * np.arange(n + 1)[None, :] + np.arange(1, p)[:, None]          # (p−1, n+1)
        tails = np.stack([np.concatenate([u[np.minimum(kr, p * n)].T, u[np.maximum(p * n - kr, 0)].T])
                          for kr in k])                                        # (p−1, 2 rank, n+1)
        out = (n, length, g_hat, tails)
        self._plans[n_c] = out
        return out

    def sample(self, n_rows: int, n_c: int, rng: np.random.Generator,
               out: np.ndarray | None = None, phase_major: bool = False) -> np.ndarray:
        """``(n_rows, n_c)`` lattice samples of a BLWGN from i.i.d. Nyquist samples.

        ``x(t) = Σ_i ξ_i sinc(t/Δ_N − i)`` with i.i.d. ``ξ_i ~ N(0, σ²)`` is exactly the BLWGN
        (Shannon; the Nyquist samples of a flat band are uncorrelated).  Lattice point ``k`` sits
        at ``k/p`` Nyquist steps: phase 0 is a source itself, phases ``r >= 1`` are the linear
        convolution of the drawn sources (``i = −P … N+P``) with ``sinc(· + r/p)`` (one real FFT
        per row and phase, no truncation), plus the sources beyond both ends drawn through
        their rank-r tail factor (:meth:`tail`).  Normals per row: ``n_c/p + 2P + 1 + 2r``.
        ``out`` (shape ``(n_rows, p (N + 1))``), if given, receives the values: in natural
        order, or by phase planes with ``phase_major``.
        """
        p, pad, sigma = self.p, self.pad, self.sigma
        n, length, g_hat, tails = self.plan(n_c)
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

    def covariance(self, n_c: int) -> np.ndarray:
        """Covariance [µrad²] of the ``n_c`` lattice values that :meth:`sample` realises."""
        p, pad, sigma = self.p, self.pad, self.sigma
        n = self.plan(n_c)[0]
        u = self.tail(p * n + 1)
        k = np.arange(n_c)
        a = np.sinc(k[:, None] / p - np.arange(-pad, n + pad + 1)[None, :])
        a[k % p == 0] = 0.0
        a[k % p == 0, pad + k[k % p == 0] // p] = 1.0      # phase 0: the source itself
        ul, ur = u[k], u[p * n - k]
        return sigma * sigma * (a @ a.T + ul @ ul.T + ur @ ur.T)
